# Table 1 on a scene that a balanced Draco can reach (chosen): the staged pipeline (Algorithm 2)
# against one single NLP. In the paper's scene (experiments/draco.yaml) every waypoint toward
# the goal lies ahead of the COM's support, and the staged segments end falling forward.
# Every value is tagged in `provenance:` as the paper's or as chosen here.
experiment: draco_table1
description: >
  One-leg Draco (Lee, Bakolas, Sentis, Section 8.1): the whole pipeline from a statically
  balanced q_init toward a goal 10 cm higher, around a shelf; Table 1's staged and single rows.
robot:
  name: draco_one_leg
  q_init: [0.282198, 0.343114, -0.087599, -1.007134, 2.22004, -1.125306]
contacts:
  - frame: foot_sole
    cone: planar
    friction: 0.4
    half_length: 0.1
output:
  kind: frame_position
  frame: body
  axes: [x, z]
goal: [0.25, 0.44]
obstacles:
  - shape: box
    name: shelf
    min: [0.258, 0.37]
    max: [0.31, 0.40]
start: balanced
sampling:
  variance_q: 3.141592653589793
  variance_qd: 6.283185307179586
stages:
  srs:
    samples: 1000000
    eps: 1.0e-7
    max_iterations: 100
  ellipsoid:
    probability: 0.95
  pomdp:
    eps_y: 0.01
    window: !around_start_goal
      margin: 0.04
    max_reach_tests_per_cell: 256
  nlp:
    backend: interior_point
    plan: compare
    trajopt:
      knots: 30
      dt: 0.01
      end: rest
      contact:
        chained_velocity_tolerance: 0.2
seeds: [0]
provenance:
  robot.name:
    source: paper
    note: "Section 8.1: the one-sided leg Draco; URDF written here from the lab's RBDL model parameters"
  robot.q_init:
    source: derived
    note: "The statically balanced configuration nearest to the paper's q_init (algorithms::trajopt::balanced_start, 10 % sole margin), rounded to 1e-6: the sampling mean, the POMDP start and the trajectories' start coincide"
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
    source: chosen
    note: "10 cm above and 3 cm behind the start's output, inside the balanced Draco's reach; the paper's [0.51, 0.52] is not (see experiments/draco.yaml)"
  obstacles:
    source: chosen
    note: "One shelf between start and goal, so that the waypoints detour; both NLPs keep every knot outside it (algorithms::trajopt obstacle rows: a super-ellipse of exponent 8 through the corners of the shelf grown by 2 mm) and verify checks the chords between knots against the exact box"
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
    note: "Cell half-size 1 cm over the start-goal box grown by 4 cm: 50 nodes (the paper: 40). The reach test of eq. 23 is the short-horizon eq. 14 test over 0.05 s (chosen; algorithms::waypoints::reach)"
  stages.pomdp.window:
    source: chosen
    note: "The start-goal bounding box grown by 4 cm on every side"
  stages.pomdp.max_reach_tests_per_cell:
    source: chosen
    note: "Eq. 24's reach fraction per cell and action from an evenly strided subset of 256 of the cell's samples"
  stages.nlp.plan:
    source: paper
    note: "Table 1: the staged pipeline (Algorithm 2, one NLP per waypoint) against one single NLP over the whole horizon (knots x waypoints intervals)"
  start:
    source: chosen
    note: "The statically balanced configuration nearest to q_init, at rest (at q_init itself the COM is 0.14 m ahead of the sole centre, DESIGN 4)"
  stages.nlp.trajopt.knots:
    source: chosen
    note: "30 intervals (0.3 s) per segment for 2 cm waypoint steps; the paper gives no segment length"
  stages.nlp.trajopt.end:
    source: chosen
    note: "Every segment ends at rest and holdable (qd_N = 0, a final torque and wrench in static equilibrium inside the CWC and torque limits; issue 11): the paper leaves the final state free, and a staged segment then hands momentum to the next. Each staged segment starts at rest"
  stages.nlp.trajopt.dt:
    source: paper
    note: "Fig. 6: discretisation step 0.01 s"
  stages.nlp.trajopt.contact.chained_velocity_tolerance:
    source: chosen
    note: "A chained start's contact velocity J_c qd_0 is O(dt) (phi = 0 is imposed at the position level); 0.2 m/s admits it"
  seeds:
    source: chosen
    note: "One seed for the main job; sweep with --seeds"
