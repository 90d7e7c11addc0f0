# The flagship experiment: the one-leg Draco of the paper's Section 8.1 (Table 1, Figs. 4-6).
# `ctbench run` without a file runs the copy of this file embedded in the binary.
# Every value is tagged in `provenance:` as the paper's or as chosen here.
experiment: draco
description: >
  One-leg Draco (Lee, Bakolas, Sentis, Section 8.1): the pipeline's stages on the paper's
  robot, with the paper's settings where it gives them.
robot:
  name: draco_one_leg
  q_init: [0.352, 0.348, 0.0, -0.95, 2.2, -1.25]
contacts:
  - frame: foot_sole
    cone: planar
    friction: 0.4
    half_length: 0.1
output:
  kind: frame_position
  frame: body
  axes: [x, z]
goal: [0.51, 0.52]
obstacles:
  - shape: box
    name: table
    min: [0.40, 0.40]
    max: [0.46, 0.46]
  - shape: box
    name: chair
    min: [0.46, 0.33]
    max: [0.52, 0.38]
start: balanced
sampling:
  variance_q: 3.141592653589793
  variance_qd: 6.283185307179586
stages:
  balance:
    unholdable_goal: warn
  srs:
    samples: 1000000
    eps: 1.0e-7
    max_iterations: 100
  ellipsoid:
    probability: 0.95
  pomdp:
    eps_y: 0.019
    max_reach_tests_per_cell: 256
  reachability:
    mode: boundary
    steps: 50
    dt: 0.001
    inputs_per_state: 100000
    max_propagations_per_step: 20000
    input_std_fraction: 0.1
    keep_outputs_per_step: 1000
  nlp:
    backend: interior_point
    plan: compare
    trajopt:
      knots: 50
      dt: 0.01
      contact:
        chained_velocity_tolerance: 0.2
seeds: [0]
provenance:
  stages.balance.unholdable_goal:
    source: chosen
    note: "The paper's goal (0.51, 0.52) cannot be held at rest with this model (algorithms::balance: COM 0.23 m ahead of the sole centre); recorded as a warning so that these stages still run (experiments/draco_paper_scene.yaml stops there)"
  robot.name:
    source: paper
    note: "Section 8.1: the one-sided leg Draco; URDF written here from the lab's RBDL model parameters"
  robot.q_init:
    source: paper
    note: "Section 8.1: q_init = [0.352, 0.348, 0, -0.95, 2.2, -1.25]; the COM is 0.14 m ahead of the sole centre there (DESIGN 4)"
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
    source: paper
    note: "Section 8.1: goal output [0.51, 0.52]"
  obstacles:
    source: chosen
    note: "The paper shows a table and a chair between start and goal (Fig. 4b) without coordinates; these boxes are placed here"
  sampling.variance_q:
    source: paper
    note: "Section 8.1: Sigma_x = diag(pi 1_6, 2 pi 1_6)"
  sampling.variance_qd:
    source: paper
    note: "Section 8.1: Sigma_x = diag(pi 1_6, 2 pi 1_6)"
  stages.srs.samples:
    source: paper
    note: "Section 8.1: 10^6 state samples"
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
    note: "Cell half-size, chosen for about 40 nodes as in the paper (42 here; 0.0125 gives 90). The reach test of eq. 23 is the short-horizon eq. 14 test over 0.05 s (chosen; algorithms::waypoints::reach)"
  stages.pomdp.max_reach_tests_per_cell:
    source: chosen
    note: "Eq. 24's reach fraction per cell and action from an evenly strided subset of 256 of the cell's ~6000 samples (all samples: 252,946 tests and 0.99 s; 256: 62,341 tests, 0.3 s, the same 42 nodes, 7 waypoints and value)"
  stages.reachability.mode:
    source: paper
    note: "Algorithm 1: boundary-state propagation between consecutive waypoints (Section 6.5)"
  stages.reachability.steps:
    source: paper
    note: "Section 8.1: R_y([0, 0.05], x_0) with dt = 0.001 per segment"
  stages.reachability.dt:
    source: paper
    note: "Section 8.1: dt = 0.001"
  stages.reachability.inputs_per_state:
    source: paper
    note: "Section 8.1: 1e5 input samples"
  stages.reachability.max_propagations_per_step:
    source: chosen
    note: "At most 2e4 propagations per step (N_u / N_b inputs per boundary state), to keep the main job short"
  stages.reachability.input_std_fraction:
    source: chosen
    note: "The paper gives no Sigma_u: 20 N m around the holding torques, clipped"
  stages.reachability.keep_outputs_per_step:
    source: chosen
    note: "1000 outputs recorded per step (all boundary ones)"
  stages.nlp.plan:
    source: paper
    note: "Table 1: the staged pipeline (Algorithm 2, one NLP per waypoint) against one single NLP over the whole horizon (knots x waypoints intervals)"
  start:
    source: chosen
    note: "The statically balanced configuration nearest to q_init, at rest (at q_init itself the COM is 0.14 m ahead of the sole centre, DESIGN 4)"
  stages.nlp.trajopt.knots:
    source: chosen
    note: "50 intervals (0.5 s) per segment; the paper gives no segment length"
  stages.nlp.trajopt.dt:
    source: paper
    note: "Fig. 6: discretisation step 0.01 s"
  stages.nlp.trajopt.contact.chained_velocity_tolerance:
    source: chosen
    note: "A chained start's contact velocity J_c qd_0 is O(dt) (phi = 0 is imposed at the position level); 0.2 m/s admits it"
  seeds:
    source: chosen
    note: "One seed for the main job; sweep with --seeds"
