# CI-sized peer baseline of the staged plan (issue 26): the staged Draco plan of
# experiments/ci/draco_staged.yaml (the same scene, SRS, waypoints and NLP settings: margins,
# wrench rate, moving hand-overs), solved again by CasADi + IPOPT segment by segment with
# ctbench's hand-over (scripts/peers/casadi_transcription.py --plan staged) and scored by the
# same yardstick, and by the Crocoddyl family (CSQP, Box-FDDP) on the same segments, chained
# from their own end states, iterations capped. CI checks the peer rows for presence, convergence and cost agreement, not
# timing; the timed comparison is experiments/peers_staged.yaml.
# Every value is tagged in `provenance:` as the paper's, derived or chosen here.
experiment: peers_staged_ci
description: >
  Peer baseline (CI-sized) on the staged Draco plan: ctbench's staged NLPs against CasADi +
  IPOPT on the same NLPs, segment by segment with the same hand-over.
robot:
  name: draco_one_leg
  q_init: [0.12, 0.35, -0.961327, -0.220213, 2.066077, -0.884536]
contacts:
  - frame: foot_sole
    cone: planar
    friction: 0.4
    half_length: 0.1
output:
  kind: frame_position
  frame: body
  axes: [x, z]
goal: [0.246, 0.518]
obstacles:
  - shape: box
    name: table
    min: [0.136, 0.398]
    max: [0.196, 0.458]
  - shape: box
    name: chair
    min: [0.196, 0.328]
    max: [0.256, 0.378]
start: q_init
sampling:
  variance_q: 3.141592653589793
  variance_qd: 6.283185307179586
stages:
  srs:
    samples: 200000
    eps: 1.0e-7
    max_iterations: 100
  ellipsoid:
    probability: 0.95
  pomdp:
    eps_y: 0.01
    window: !around_start_goal
      margin: 0.02
    nodes: holdable
    max_reach_tests_per_cell: 256
  nlp:
    backend: interior_point
    plan: staged
    trajopt:
      knots: 30
      dt: 0.01
      handover: moving
      q_wrench_rate: 1.0e-2
      margins:
        cop: 0.03
        friction_scale: 0.7
        min_normal_force: 20.0
        joint_position: 0.02
        torque_use: 0.85
  peers:
    solvers: [casadi, csqp, crocoddyl]
    repeats: 1
    max_iterations:
      csqp: 5
      crocoddyl: 20
    timeout_s: 600
seeds: [0]
provenance:
  stages.pomdp.nodes:
    source: chosen
    note: "Nodes from holdable SRS samples only (issue 11): every waypoint cell holds configurations where the robot can stop"
  stages.pomdp.window:
    source: chosen
    note: "The start-goal bounding box grown by 2 cm on every side"
  robot.name:
    source: paper
    note: "Section 8.1: the one-sided leg Draco; URDF written here from the lab's RBDL model parameters"
  robot.q_init:
    source: derived
    note: "The most balanced configuration whose body origin is at (0.12, 0.35) with the sole where the paper's q_init puts it and every joint 0.02 rad inside its limits (the plans' joint margin): cargo run --release -p algorithms --example draco_holdable_start -- 0.12 0.35 0.02 (centre-of-pressure margin 0.0797 m; without the joint margin the hip sits 0.6 mrad from its -0.2 rad limit, margin 0.0798 m). The paper's q_init [0.352, 0.348, 0, -0.95, 2.2, -1.25] cannot be held (COM 0.14 m ahead of the sole centre; margin -0.040 m); the sampling mean, the waypoints' start and the trajectories' start are this one state"
  contacts[0].friction:
    source: paper
    note: "Section 8.1: k_mu = 0.4"
  contacts[0].half_length:
    source: paper
    note: "Section 8.1: d_x = 0.1 m"
  output.frame:
    source: chosen
    note: "The paper does not say which point its 2-D output is; the body origin (0.352, 0.348) is the closest match to its initial output [0.384, 0.352]"
  goal:
    source: derived
    note: "The paper's goal (0.51, 0.52) moved with its start by (-0.264, -0.002): the same 0.21 m step (+0.126, +0.168) from the start output (0.12, 0.35). Static-balance margin about 0.058 m (example draco_holdable_start); the paper's goal itself cannot be held (margin -0.130 m, certified; experiments/draco_paper_scene.yaml)"
  obstacles:
    source: derived
    note: "The table and chair boxes of experiments/draco_paper_scene.yaml (chosen there: the paper gives no coordinates) moved by the same (-0.264, -0.002): the table lies across the straight start-goal path, the chair beside it, as in the paper's Fig. 4(b)"
  sampling.variance_q:
    source: paper
    note: "Section 8.1: Sigma_x = diag(pi 1_6, 2 pi 1_6)"
  sampling.variance_qd:
    source: paper
    note: "Section 8.1: Sigma_x = diag(pi 1_6, 2 pi 1_6)"
  stages.srs.samples:
    source: chosen
    note: "CI-sized: 2e5 samples (the main job has the paper's 1e6); with 1e5 the POMDP's plan does not reach the goal, with 5e4 samples and 1.5 cm cells a staged segment stops at the iteration limit (measured 2026-12-20)"
  stages.srs.eps:
    source: paper
    note: "Section 8.1: convergence threshold 1e-7"
  stages.srs.max_iterations:
    source: chosen
    note: "The paper's 10^6 iterations would wreck timing; 100 with a stall rule (DESIGN 2.5)"
  stages.ellipsoid.probability:
    source: chosen
    note: "0.95 (kappa = 5.991 in 2-D); the paper does not state its probability"
  stages.pomdp.eps_y:
    source: chosen
    note: "Cell half-size 1 cm (2 cm cells) for about 12 waypoints as in the paper (its sequence has 12 nodes); the window is small, so the grid has more nodes than the paper's 40. The reach test of eq. 23 is the short-horizon eq. 14 test over 0.05 s (chosen; algorithms::waypoints::reach)"
  stages.pomdp.max_reach_tests_per_cell:
    source: chosen
    note: "Eq. 24's reach fraction per cell and action from an evenly strided subset of 256 of the cell's samples"
  stages.nlp.plan:
    source: paper
    note: "Algorithm 2: the staged plan, one NLP per waypoint (the single NLP runs in the main job)"
  start:
    source: derived
    note: "q_init at rest: a holdable state (margin 0.080 m), so the pipeline starts where the robot can stand"
  stages.nlp.trajopt.knots:
    source: chosen
    note: "30 intervals (0.3 s) per segment for 2 cm waypoint steps; the paper gives no segment length"
  stages.nlp.trajopt.handover:
    source: paper
    note: "Algorithm 2 hands each segment's final state, velocity included, to the next: no stop before the goal. Kept viable by receding-horizon windows (each intermediate segment is the first half of a 2-segment window that ends at the next waypoint at rest; algorithms::trajopt, chosen here). Only the plan's last segment ends at rest"
  stages.nlp.trajopt.q_wrench_rate:
    source: chosen
    note: "Not the paper's: (F_{k+1} - F_k)^2 weighted 1e-2 per knot, also from the start's holding wrench into the first segment and across segment joins; with 1e-3 the single plan still jumps by 120 N at t = 0 and lifts its heel 1.06 mm in the MuJoCo replay (issue 21 study, docs/results)"
  stages.nlp.trajopt.margins:
    source: chosen
    note: "Not the paper's (its optimum rides the sole edge, the friction limit and the joint limits, and falls in MuJoCo): CoP 3 cm inside the 10 cm half-sole, friction 0.7 mu, 20 N spread over toe and heel, joints 0.02 rad inside their limits, torques at most 85 % of the effort limit; the smallest margins of the issue 21 study with which both plans meet the replay goals under the QP tracker, nominal and at +-10 % mass and friction (docs/results)"
  stages.nlp.trajopt.dt:
    source: paper
    note: "Fig. 6: discretisation step 0.01 s"
  seeds:
    source: chosen
    note: "One seed for the main job; sweep with --seeds"
  stages.peers.solvers:
    source: chosen
    note: "CasADi + IPOPT on the same NLPs (issue 26), and the Crocoddyl family (CSQP, Box-FDDP) on each segment as ctbench poses it (the window's hand-over set a hard row in CSQP, a penalty in Box-FDDP), chained from their own end states whether or not a segment converged (ctbench stops; scripts/peers/crocoddyl_reach.py, staged_chain): one yardstick and one verify for the whole chain, the row converged only when every segment is"
  stages.peers.max_iterations:
    source: chosen
    note: "CI-sized caps per segment: CSQP 5 SQP iterations (uncapped it runs 200 per segment, 0.2-0.4 s each on this machine, about 5 min for the plan), Box-FDDP 20 (uncapped 4 of 12 segments converge, in 13-16 iterations); CI checks presence, stated stops and the caps, not convergence"
  stages.peers.repeats:
    source: chosen
    note: "CI-sized: one solve each; CI checks presence, convergence and cost agreement, not timing"
  stages.peers.timeout_s:
    source: chosen
    note: "The CasADi peer builds 12 segments' expressions and solvers (about 1 s each here); 10 minutes is a hang, not a slow run"
