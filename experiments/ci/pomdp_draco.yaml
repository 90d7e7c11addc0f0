# CI-sized variant of the main job's first stages (experiments/draco.yaml): 4000 SRS samples,
# the ellipsoid and the waypoint POMDP.
# Every value is tagged in `provenance:` as the paper's or as chosen here.
experiment: pomdp_draco_ci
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
    samples: 4000
    eps: 1.0e-7
    max_iterations: 100
  ellipsoid:
    probability: 0.95
  pomdp:
    eps_y: 0.019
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
    source: chosen
    note: "CI-sized; the paper uses 10^6"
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
    note: "As the main job: about 40 nodes as in the paper. The reach test is the short-horizon eq. 14 test over 0.05 s (chosen; algorithms::waypoints::reach)"
  seeds:
    source: chosen
    note: "One seed for the main job; sweep with --seeds"
