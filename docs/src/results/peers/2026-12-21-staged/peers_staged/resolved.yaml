# Resolved configuration of run 513681bb94c2-s0 (config 513681bb94c2, seed 0).
# Re-running this file reproduces the run.
experiment: peers_staged
description: |
  Peer baseline on the main job's staged Draco plan (Algorithm 2, 12 NLPs with moving hand-overs, margins, obstacles): ctbench's staged NLPs against CasADi + IPOPT on the same NLPs, segment by segment with the same hand-over, and against Crocoddyl CSQP and Box-FDDP on the same segments, 5 interleaved repeats.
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
sampling:
  variance_q: 3.141592653589793
  variance_qd: 6.283185307179586
stages:
  srs:
    samples: 1000000
    alpha: -0.001
    eps: 1e-7
    max_iterations: 100
    step_regularisation: 1e-8
    q_c: 1.0
    q_u: 1.0
    dt: 0.001
    chunk_size: 256
    limit_target: box
    jacobian: contact
    step_rule: barzilai_borwein
    stall_window: 10
    baumgarte_omega: 0.0
    baumgarte_zeta: 0.0
    histogram_bins: 40
    holdability: true
  ellipsoid:
    probability: 0.95
  pomdp:
    eps_y: 0.01
    window: !around_start_goal
      margin: 0.02
    min_samples_per_node: 1
    goal_reward: 100.0
    obstacle_penalty: 1000.0
    step_cost: 1.0
    density_gain: 0.0
    discount: 0.95
    horizon: 30
    deterministic_ratio: 0.8
    min_success: 0.2
    min_psv_samples: 5
    max_reach_tests_per_cell: 256
    reach: !short_horizon
      horizon: 0.05
    solver: pbvi
    pbvi:
      horizon: null
      tolerance: 1e-6
      max_iterations: 10000
      expansions: 8
      max_beliefs: 200
      expansion: stochastic
      seed: 0
      belief_resolution: 1e-9
    max_extraction_steps: 0
    seed: 0
    nodes: holdable
  nlp:
    backend: interior_point
    plan: staged
    trajopt:
      knots: 30
      dt: 0.01
      q_y: 1000.0
      q_c: 1e-6
      q_x: 1.0
      q_v: 0.0
      q_wrench_rate: 0.01
      terminal_tolerance: null
      waypoint_tolerance: null
      goal_shape: ball
      end: rest
      handover: moving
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
        cop: 0.03
        friction_scale: 0.7
        min_normal_force: 20.0
        joint_position: 0.02
        torque_use: 0.85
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
    timeout_s: 1200.0
seeds:
- 0
provenance:
  contacts[0].friction:
    source: paper
    note: 'Section 8.1: k_mu = 0.4'
  contacts[0].half_length:
    source: paper
    note: 'Section 8.1: d_x = 0.1 m'
  goal:
    source: derived
    note: 'The paper''s goal (0.51, 0.52) moved with its start by (-0.264, -0.002): the same 0.21 m step (+0.126, +0.168) from the start output (0.12, 0.35). Static-balance margin about 0.058 m (example draco_holdable_start); the paper''s goal itself cannot be held (margin -0.130 m, certified; experiments/draco_paper_scene.yaml)'
  obstacles:
    source: derived
    note: 'The table and chair boxes of experiments/draco_paper_scene.yaml (chosen there: the paper gives no coordinates) moved by the same (-0.264, -0.002): the table lies across the straight start-goal path, the chair beside it, as in the paper''s Fig. 4(b)'
  output.frame:
    source: chosen
    note: The paper does not say which point its 2-D output is; the body origin (0.352, 0.348) is the closest match to its initial output [0.384, 0.352]
  robot.name:
    source: paper
    note: 'Section 8.1: the one-sided leg Draco; URDF written here from the lab''s RBDL model parameters'
  robot.q_init:
    source: derived
    note: 'The most balanced configuration whose body origin is at (0.12, 0.35) with the sole where the paper''s q_init puts it and every joint 0.02 rad inside its limits (the plans'' joint margin): cargo run --release -p algorithms --example draco_holdable_start -- 0.12 0.35 0.02 (centre-of-pressure margin 0.0797 m; without the joint margin the hip sits 0.6 mrad from its -0.2 rad limit, margin 0.0798 m). The paper''s q_init [0.352, 0.348, 0, -0.95, 2.2, -1.25] cannot be held (COM 0.14 m ahead of the sole centre; margin -0.040 m); the sampling mean, the waypoints'' start and the trajectories'' start are this one state'
  sampling.variance_q:
    source: paper
    note: 'Section 8.1: Sigma_x = diag(pi 1_6, 2 pi 1_6)'
  sampling.variance_qd:
    source: paper
    note: 'Section 8.1: Sigma_x = diag(pi 1_6, 2 pi 1_6)'
  seeds:
    source: chosen
    note: One seed for the main job; sweep with --seeds
  stages.ellipsoid.probability:
    source: chosen
    note: 0.95 (kappa = 5.991 in 2-D); the paper does not state its probability
  stages.nlp.plan:
    source: paper
    note: 'Algorithm 2: the staged plan, one NLP per waypoint, as in the main job (its single NLP is experiments/peers_single.yaml)'
  stages.nlp.trajopt.dt:
    source: paper
    note: 'Fig. 6: discretisation step 0.01 s'
  stages.nlp.trajopt.handover:
    source: paper
    note: 'Algorithm 2 hands each segment''s final state, velocity included, to the next: no stop before the goal. Kept viable by receding-horizon windows (each intermediate segment is the first half of a 2-segment window that ends at the next waypoint at rest; algorithms::trajopt, chosen here). Only the plan''s last segment ends at rest'
  stages.nlp.trajopt.knots:
    source: chosen
    note: 30 intervals (0.3 s) per segment for 2 cm waypoint steps; the paper gives no segment length
  stages.nlp.trajopt.margins:
    source: chosen
    note: 'Not the paper''s (its optimum rides the sole edge, the friction limit and the joint limits, and falls in MuJoCo): CoP 3 cm inside the 10 cm half-sole, friction 0.7 mu, 20 N spread over toe and heel, joints 0.02 rad inside their limits, torques at most 85 % of the effort limit; the smallest margins of the issue 21 study with which both plans meet the replay goals under the QP tracker, nominal and at +-10 % mass and friction (docs/src/results/executable_plans.md)'
  stages.nlp.trajopt.q_wrench_rate:
    source: chosen
    note: 'Not the paper''s: (F_{k+1} - F_k)^2 weighted 1e-2 per knot, also from the start''s holding wrench into the first segment and across segment joins; with 1e-3 the single plan still jumps by 120 N at t = 0 and lifts its heel 1.06 mm in the MuJoCo replay (the margin study, docs/src/results/executable_plans.md)'
  stages.peers.repeats:
    source: chosen
    note: 'Five interleaved solves of the whole plan per solver (ctbench''s staged plan, then CasADi''s), medians and worst reported: the machine is shared'
  stages.peers.solvers:
    source: chosen
    note: 'CasADi + IPOPT on the same NLPs, segment by segment with ctbench''s hand-over (issue 26), and the Crocoddyl family (CSQP, Box-FDDP, their scripts'' iteration caps per segment: 200 and 100) on each segment as ctbench poses it (the window''s hand-over set a hard row in CSQP, a penalty in Box-FDDP), chained from their own end states whether or not a segment converged (ctbench stops after one that does not; scripts/peers/crocoddyl_reach.py, staged_chain): one yardstick and one verify for the whole chain, the row converged only when every segment is'
  stages.peers.timeout_s:
    source: chosen
    note: One CasADi pass builds 12 segments' expressions and solvers (about 2 s each here, 27.6 s in all) and solves them; one CSQP pass runs up to 200 SQP iterations per segment (about 5 min for the CI plan's 12 segments); 20 minutes is a hang, not a slow run
  stages.pomdp.eps_y:
    source: chosen
    note: Cell half-size 1 cm (2 cm cells) for about 12 waypoints as in the paper (its sequence has 12 nodes); the window is small, so the grid has more nodes than the paper's 40. The reach test of eq. 23 is the short-horizon eq. 14 test over 0.05 s (chosen; algorithms::waypoints::reach)
  stages.pomdp.max_reach_tests_per_cell:
    source: chosen
    note: Eq. 24's reach fraction per cell and action from an evenly strided subset of 256 of the cell's samples
  stages.pomdp.nodes:
    source: chosen
    note: 'Nodes from holdable SRS samples only (issue 11): every waypoint cell holds configurations where the robot can stop'
  stages.pomdp.window:
    source: chosen
    note: The start-goal bounding box grown by 2 cm on every side
  stages.srs.eps:
    source: paper
    note: 'Section 8.1: convergence threshold 1e-7'
  stages.srs.max_iterations:
    source: chosen
    note: The paper's 10^6 iterations would wreck timing; 100 with a stall rule (DESIGN 2.5)
  stages.srs.samples:
    source: paper
    note: 'Section 8.1: 10^6 state samples'
  start:
    source: derived
    note: 'q_init at rest: a holdable state (margin 0.080 m), so the pipeline starts where the robot can stand'
