# CI-sized variant of experiments/valkyrie_reach.yaml (Figs. 7-9): 2000 samples, 3 cm cells, and
# 10-interval segments for the staged NLPs and the single NLP over the same horizon.
# Every value is tagged in `provenance:`.
experiment: valkyrie_reach_ci
description: >
  Valkyrie (Lee, Bakolas, Sentis, Section 8.2 and Appendix E): the left hand reaches from the
  paper's start to its goal with both feet flat on the floor; 23-DoF reduced model.
robot:
  name: valkyrie
  base: spatial
  locked:
    torsoYaw: 0.0
    torsoPitch: 0.0
    torsoRoll: 0.0
    lowerNeckPitch: 0.0
    neckYaw: 0.0
    upperNeckPitch: 0.0
    rightShoulderPitch: 0.2
    rightShoulderRoll: 1.1
    rightShoulderYaw: 0.0
    rightElbowPitch: 0.4
    rightForearmYaw: 1.5
  # q order: base_x, base_y, base_z, base_rz, base_ry, base_rx, leftShoulderPitch,
  # leftShoulderRoll, leftShoulderYaw, leftElbowPitch, leftForearmYaw, rightHipYaw, rightHipRoll,
  # rightHipPitch, rightKneePitch, rightAnklePitch, rightAnkleRoll, leftHipYaw, leftHipRoll,
  # leftHipPitch, leftKneePitch, leftAnklePitch, leftAnkleRoll
  q_init: [-0.4334813421, 0, 1.0184529037, 0, 0, 0, -0.7550850938, -1.1974138258, 0.0478246238, -1.7627289826, 1.5001561161, 0, 0, -0.5400094264, 1.2, -0.6599905736, 0, 0, 0, -0.5400094264, 1.2, -0.6599905736, 0]
contacts:
  - frame: leftSole
    cone: rectangle
    friction: 0.7
    half_length: 0.135
    half_width: 0.08
  - frame: rightSole
    cone: rectangle
    friction: 0.7
    half_length: 0.135
    half_width: 0.08
output:
  kind: frame_position
  frame: leftPalm
  axes: [x, y, z]
goal: [0.0134, 0.2849, 1.3085]
obstacles:
  - shape: box
    name: shelf
    min: [-0.02, 0.305, 1.30]
    max: [0.04, 0.325, 1.36]
sampling:
  variance_q: 0.003
  variance_qd: 0.04
stages:
  srs:
    samples: 2000
    eps: 1.0e-7
    max_iterations: 100
  ellipsoid:
    probability: 0.95
  pomdp:
    eps_y: 0.015
    window: !around_start_goal {margin: 0.03}
  reachability:
    mode: boundary
    steps: 10
    dt: 0.01
    handover: rest
    inputs_per_state: 100000
    max_propagations_per_step: 2000
    input_sampler: feasible
    extreme_directions: 16
    boundary_grid: 16
    keep_outputs_per_step: 1000
  nlp:
    backend: interior_point
    plan: staged
    trajopt:
      knots: 10
      dt: 0.01
      handover: moving
      q_wrench_rate: 1.0e-2
      margins:
        cop: 0.03
        friction_scale: 0.7
        min_normal_force: 20.0
        joint_position: 0.02
        torque_use: 0.85
start: q_init
seeds: [0]
provenance:
  robot.name:
    source: paper
    note: "Section 8.2: NASA Valkyrie; valkyrie_simple.urdf (PnC), whose joint order and limits match Appendix E's limit lists"
  robot.base:
    source: paper
    note: "Section 8.2: a floating base (6 virtual joints: x, y, z, ZYX Euler angles); its unbounded limits get the SRS stand-ins +-10 m, +-pi, +-100/s (harness/src/stages/srs.rs)"
  robot.locked:
    source: derived
    note: "Section 8.2 makes one arm and the neck rigid; 47 = 2n + 1 state entries need n = 23, so the torso is locked too (DESIGN 4). Values: Appendix E's q_init read in URDF order (5 zeros = torso + 2 neck joints, then the right arm [0.2, 1.1, 0, 0.4, 1.5]: an elbow of 0.4 is inside the right elbow's range only); upperNeckPitch, missing in the paper, is 0 (chosen)"
  robot.q_init:
    source: derived
    note: "Reconstructed by robots/examples/valkyrie_q_init.rs (equality-constrained Gauss-Newton, autodiff Jacobians): pelvis level, hip yaw/roll and ankle roll 0, knees 1.2 (paper); both sole frames at z = 0 and level, side by side, symmetric about y = 0; left palm at the paper's start; COM over the support centre in x. Free: base x/y/z, hip and ankle pitches, left arm, nearest to the prior (legs -0.6/1.2/-0.6, left arm = mirror of the paper's right arm, base x weight 3, all chosen). All residuals <= 1.3e-13 (before rounding to 10 decimals). The paper's start is 0.10 m from the shoulder, nearer than the folded arm reaches for a pelvis at the origin, so the pelvis stands 0.43 m behind it (x = -0.433) with the arm raised forward; the paper's ankle +0.6 would tilt the soles by 1.2 rad in this URDF (flat soles need hip + knee + ankle = 0: ankle -0.66 here). COM y = -0.004 (inside the support polygon)"
  contacts[0].frame:
    source: chosen
    note: "leftSole / rightSole: bottom face centre of each foot's collision box (0.27 x 0.16 x 0.064 m), axes parallel to it; level at z = 0 the box bottom lies on the floor"
  contacts[0].friction:
    source: paper
    note: "Section 8.2: friction coefficient 0.7 (both feet)"
  contacts[0].half_length:
    source: paper
    note: "Section 8.2: foot size 0.135 x 0.08, read as half-sizes: the URDF's foot collision box is 0.27 x 0.16, exactly twice (read as full sizes they would be 0.0675 x 0.04)"
  contacts[0].half_width:
    source: paper
    note: "See half_length: 0.08, half the collision box's 0.16"
  output.frame:
    source: chosen
    note: "The paper's output is the left hand's Cartesian position; leftPalm (the wrist-pitch child link's origin) is the hand frame of the URDF"
  goal:
    source: paper
    note: "Section 8.2: goal [0.0134, 0.2849, 1.3085] (start [-0.0009, 0.3455, 1.3433], the output at q_init)"
  obstacles:
    source: chosen
    note: "The paper gives no Valkyrie obstacle; a thin shelf (2 cm in y) between start and goal, which the sequence passes over or under"
  sampling.variance_q:
    source: chosen
    note: "Not in the paper for Valkyrie (it says: as for Draco, pi). 0.003 rad^2 (sd 0.055) puts the hand cloud (sd about 3 cm) over the 7.5 cm from start to goal densely enough for 3 cm cells; with Draco's pi, 45 % of 2000 samples are kept (37 % no convergence, 18 % eq. 14 infeasible); from 0.1 up, the hand spreads so wide that the start's 3 cm cell holds no sample at 2000 samples"
  sampling.variance_qd:
    source: chosen
    note: "0.04 (rad/s)^2; smaller than Draco's 2 pi, as variance_q"
  stages.srs.eps:
    source: paper
    note: "Section 8.1 (same thresholds as Draco, Section 8.2): 1e-7"
  stages.srs.max_iterations:
    source: chosen
    note: "100 with a stall rule instead of the paper's 10^6 (DESIGN 2.5)"
  stages.ellipsoid.probability:
    source: chosen
    note: "0.95 (kappa = 7.815 in 3-D); the paper does not state its probability"
  stages.pomdp.window:
    source: chosen
    note: "The start-goal bounding box grown by 3 cm on every side"
  start:
    source: chosen
    note: "q_init at rest, as experiments/valkyrie_reach.yaml"
  stages.nlp.plan:
    source: paper
    note: "Section 8: the staged NLPs through the POMDP waypoints (Algorithm 2). CI-sized: the staged plan only (the single NLP over the same 40 intervals ends locally infeasible after 360 iterations and 61 s here, measured 2026-12-16; experiments/valkyrie_reach.yaml runs both)"
  stages.nlp.trajopt.knots:
    source: paper
    note: "10 intervals (0.1 s) per segment: Fig. 7's snapshots are 0.1 s apart"
  stages.nlp.trajopt.dt:
    source: paper
    note: "Fig. 6: discretisation step 0.01 s"
  seeds:
    source: chosen
    note: "One seed; sweep with --seeds"
  stages.srs.samples:
    source: chosen
    note: "CI-sized; the paper uses 10^6"
  stages.pomdp.eps_y:
    source: chosen
    note: "Cell half-size 1.5 cm (3 cm cells), for the 2000 CI samples: about 50 nodes; the reach test is the default short-horizon eq. 14 test over 0.05 s (algorithms::waypoints::reach)"
  stages.nlp.trajopt.handover:
    source: paper
    note: "Algorithm 2 hands each segment's final state, velocity included, to the next: no stop before the goal, kept viable by receding-horizon windows (algorithms::trajopt, chosen here)"
  stages.nlp.trajopt.q_wrench_rate:
    source: chosen
    note: "Not the paper's: the main job's (experiments/draco.yaml) wrench-rate weight 1e-2, from the start's holding wrench on (issue 21)"
  stages.nlp.trajopt.margins:
    source: chosen
    note: "Not the paper's: the main job's margins (experiments/draco.yaml, issue 21): CoP 3 cm inside each 0.135 x 0.08 m half-sole, friction 0.7 mu, 20 N over the four corners, joints 0.02 rad inside their limits, torques at most 85 % of the effort limit"
  stages.reachability.mode:
    source: paper
    note: "Section 6.5: sequential boundary-state reachability (Algorithm 1) between consecutive POMDP waypoint cells (issue 27)"
  stages.reachability.steps:
    source: chosen
    note: "10 steps of 0.01 s per segment: the NLP segment's horizon (trajopt knots x dt)"
  stages.reachability.dt:
    source: paper
    note: "Fig. 6: discretisation step 0.01 s, the NLP's"
  stages.reachability.handover:
    source: chosen
    note: "Each segment starts from the configurations that reached the previous cell, at rest, as the Draco main job"
  stages.reachability.inputs_per_state:
    source: paper
    note: "Section 8.1: 1e5 input samples"
  stages.reachability.max_propagations_per_step:
    source: chosen
    note: "At most 2000 propagations per step (CI-sized)"
  stages.reachability.input_sampler:
    source: chosen
    note: "Inputs from each step's feasible set (issue 27); random torques around the holding ones reached 3 of the 4 waypoint cells, 49 % of them leaving a cone or a limit"
  stages.reachability.extreme_directions:
    source: chosen
    note: "16 output directions (a Fibonacci sphere in 3-D) whose extreme feasible inputs every state gets first"
  stages.reachability.boundary_grid:
    source: chosen
    note: "A 16-cell voxel grid for the 3-D boundary rule"
  stages.reachability.keep_outputs_per_step:
    source: chosen
    note: "1000 outputs recorded per step (all boundary ones)"
