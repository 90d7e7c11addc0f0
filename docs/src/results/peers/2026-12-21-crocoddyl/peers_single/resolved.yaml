# Resolved configuration of run 0d3eeff4762e-s0 (config 0d3eeff4762e, seed 0).
# Re-running this file reproduces the run.
experiment: peers_single
description: |
  Peer baselines on the main job's single NLP (360 intervals, obstacles): ctbench's interior point against CasADi + IPOPT on the same NLP, Crocoddyl CSQP and Box-FDDP.
robot:
  name: draco_one_leg
  q_init:
  - 0.12
  - 0.35
  - -0.961327
  - -0.220213
  - 2.066077
  - -0.884536
contacts:
- frame: foot_sole
  cone: planar
  friction: 0.4
  half_length: 0.1
output:
  kind: frame_position
  frame: body
  axes:
  - x
  - z
goal:
- 0.246
- 0.518
obstacles:
- shape: box
  name: table
  min:
  - 0.136
  - 0.398
  max:
  - 0.196
  - 0.458
- shape: box
  name: chair
  min:
  - 0.196
  - 0.328
  max:
  - 0.256
  - 0.378
start: q_init
stages:
  nlp:
    backend: interior_point
    plan: segment
    target:
    - 0.246
    - 0.518
    trajopt:
      knots: 360
      dt: 0.01
      q_y: 1000.0
      q_c: 1e-6
      q_x: 1.0
      q_v: 0.0
      q_wrench_rate: 0.0
      terminal_tolerance: null
      waypoint_tolerance: null
      goal_shape: ball
      end: rest
      handover: rest
      obstacles:
        enabled: true
        exponent: 8
        margin: 0.002
      contact:
        terminal_velocity: false
        pose_tolerance: 1e-6
        velocity_tolerance: 1e-6
        chained_velocity_tolerance: 0.01
        wrench_tolerance: 1e-6
      margins:
        cop: 0.0
        friction_scale: 1.0
        min_normal_force: 0.0
        joint_position: 0.0
        torque_use: 1.0
      initial_guess: hold
      nlp:
        tolerance: 1e-8
        constraint_violation_tolerance: 1e-8
        max_iterations: 1000
        hessian: exact
        lbfgs_memory: 10
        print_level: 0
      derivatives: exact
      dynamics_derivatives: analytic
      finite_differences:
        scheme: forward
        colouring: curtis_powell_reid
        gradient: finite_differences
      pattern: sparse
  peers:
    solvers:
    - casadi
    - csqp
    - crocoddyl
    repeats: 5
    timeout_s: 600.0
    max_iterations:
      csqp: 50
seeds:
- 0
provenance:
  goal:
    source: derived
    note: The main job's goal
  obstacles:
    source: derived
    note: The main job's obstacles
  robot.q_init:
    source: derived
    note: 'The main job''s start (experiments/draco.yaml: the paper''s scene translated into the holdable workspace)'
  seeds:
    source: chosen
    note: Deterministic; one seed
  stages.nlp.target:
    source: derived
    note: 'The goal: the single NLP aims at it'
  stages.nlp.trajopt.dt:
    source: paper
    note: 'Fig. 6: discretisation step 0.01 s'
  stages.nlp.trajopt.knots:
    source: derived
    note: '360 = 30 knots per segment x the 12 segments of the main job''s staged plan (docs/src/results/table1.md: the single NLP of 360 knots)'
  stages.peers.max_iterations:
    source: chosen
    note: 50 CSQP iterations (one takes about 1-10 s here with the Python obstacle residual on 360 nodes; a 10-iteration trial stopped at 5, 2026-12-21); Box-FDDP keeps its 100
  stages.peers.repeats:
    source: chosen
    note: 'Five interleaved solves per solver (issue 26: the benchmark''s repeats), medians and worst reported'
  stages.peers.solvers:
    source: chosen
    note: 'CasADi + IPOPT on the same NLP; Crocoddyl''s own reach with ctbench''s smooth obstacle rows as residuals (scripts/peers/crocoddyl_contacts.py, ObstacleResidual): hard rows in CSQP, quadratic barriers in Box-FDDP (it keeps only the control box hard)'
