# Resolved configuration of run b3a64aae4632-s0 (config b3a64aae4632, seed 0).
# Re-running this file reproduces the run.
experiment: peers
description: |
  Peer baselines on the one-leg Draco segment: ctbench's interior point, CasADi + IPOPT on the same NLP, and Crocoddyl (contact forward dynamics) on the same reach: Box-FDDP with the cone as penalties, and mim-solvers' CSQP with it hard.
robot:
  name: draco_one_leg
  q_init:
  - 0.352
  - 0.348
  - 0.0
  - -0.95
  - 2.2
  - -1.25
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
start: balanced
stages:
  nlp:
    backend: interior_point
    plan: segment
    target_offset:
    - 0.0
    - 0.03
    trajopt:
      knots: 50
      dt: 0.01
      q_y: 1000.0
      q_c: 1e-6
      q_x: 1.0
      q_v: 0.0
      q_wrench_rate: 0.0
      terminal_tolerance: 0.001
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
seeds:
- 0
provenance:
  contacts[0].friction:
    source: paper
    note: 'Section 8.1: k_mu = 0.4'
  contacts[0].half_length:
    source: paper
    note: 'Section 8.1: d_x = 0.1 m'
  output.frame:
    source: chosen
    note: The paper does not say which point its 2-D output is; the body origin is the closest match to its initial output
  robot.name:
    source: paper
    note: 'Section 8.1: the one-sided leg Draco; URDF written here from the lab''s RBDL model parameters'
  robot.q_init:
    source: paper
    note: 'Section 8.1: q_init; the segment starts at the statically balanced configuration nearest to it (DESIGN 4: the COM is 0.14 m ahead of the sole centre at q_init)'
  seeds:
    source: chosen
    note: The segment is deterministic; one seed
  stages.nlp.target_offset:
    source: chosen
    note: 'Issue 6: targets 2-5 cm away; the paper''s segments end at POMDP waypoint cells. Upward (issue 11): the balanced start has its COM 1 cm behind the toe, so an output 3 cm ahead cannot be held and a segment that ends at rest there is infeasible'
  stages.nlp.trajopt.dt:
    source: paper
    note: 'Fig. 6: discretisation step 0.01 s'
  stages.nlp.trajopt.knots:
    source: chosen
    note: 50 intervals (0.5 s); the paper does not give its segment length
  stages.nlp.trajopt.q_c:
    source: chosen
    note: The paper names Q_y, Q_c, Q_x (eqs. 34-35) without values
  stages.nlp.trajopt.q_x:
    source: chosen
    note: The paper names Q_y, Q_c, Q_x (eqs. 34-35) without values
  stages.nlp.trajopt.q_y:
    source: chosen
    note: The paper names Q_y, Q_c, Q_x (eqs. 34-35) without values
  stages.nlp.trajopt.terminal_tolerance:
    source: chosen
    note: Terminal output box of 1 mm beside the final cost (issue 6)
  stages.peers.repeats:
    source: chosen
    note: 'Five interleaved solves per solver (ctbench, then each peer), medians reported: the machine is shared'
  stages.peers.solvers:
    source: chosen
    note: 'Issue 15: CasADi + IPOPT (the paper''s kind of stack) and Crocoddyl (DDP family), the tools a user would otherwise pick; issue 26: Crocoddyl''s shooting problem with the constraints hard, solved by mim-solvers'' CSQP'
  start:
    source: chosen
    note: The nearest statically balanced configuration at rest (algorithms::trajopt::balanced_start)
