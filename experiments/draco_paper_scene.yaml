# The paper's literal Draco scene (Section 8.1): its q_init, its goal (0.51, 0.52) and its
# settings, with this project's model of the one-leg Draco. The goal cannot be held at rest
# with this model (issue 11: the whole-body COM is at least 0.23 m ahead of the sole centre
# there, against a half-length of 0.1 m), so the run must stop at the `balance` check, before
# the SRS, with status `unholdable` and the margin it computed. `stages.balance.unholdable_goal:
# warn` would run the rest anyway (a plan that passes through the goal while falling).
# Every value is tagged in `provenance:` as the paper's or as chosen here.
experiment: draco_paper_scene
description: >
  The paper's literal one-leg Draco scene (Lee, Bakolas, Sentis, Section 8.1): q_init, goal and
  settings as printed. Stops early: the goal cannot be held at rest with this model.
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
    unholdable_goal: fatal
  srs:
    samples: 1000000
    eps: 1.0e-7
    max_iterations: 100
  ellipsoid:
    probability: 0.95
  pomdp:
    eps_y: 0.019
    max_reach_tests_per_cell: 256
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
    note: "Not in the paper: the static-balance check of the goal (algorithms::balance) ends the run as `unholdable` before the SRS; the paper's goal needs the COM 0.23 m ahead of the sole centre (d_x = 0.1 m)"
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
