# CI-sized variant of experiments/peers_valkyrie.yaml: the 10-interval Valkyrie segment of
# experiments/ci/valkyrie_segment.yaml with the CasADi peer and the Crocoddyl family (issue 26).
# CI checks the peer rows for presence, convergence (or the Crocoddyl family's stated stop), the
# yardstick and cost agreement, not timing.
# Every value is tagged in `provenance:` as the paper's, derived or chosen here.
experiment: peers_valkyrie_ci
description: >
  Peer baseline (CI-sized) on one Valkyrie segment (two 6-D soles, floating base, 23-DoF reduced
  model): ctbench's interior point against CasADi + IPOPT on the same NLP, and Crocoddyl's
  contact forward dynamics with two 6-D contacts solved by CSQP (hard wrench cones) and Box-FDDP.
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
start: q_init
stages:
  nlp:
    backend: interior_point
    plan: segment
    target_offset: [0.004, -0.016, -0.009]
    trajopt:
      knots: 10
      dt: 0.01
      q_y: 1000.0
      q_c: 1.0e-6
      q_x: 1.0
      terminal_tolerance: 1.0e-3
  peers:
    solvers: [casadi, csqp, crocoddyl]
    repeats: 1
    timeout_s: 300
    max_iterations:
      csqp: 10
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
  start:
    source: chosen
    note: "q_init at rest: its COM is over the support centre and the eq. 38 torques hold it (the start stage checks it); balanced_start's search (written for Draco's one contact) stalls here"
  stages.nlp.target_offset:
    source: derived
    note: "A quarter of the paper's reach (goal minus start = [0.0143, -0.0606, -0.0348] m), about 2 cm: one of its ~5 segments"
  stages.nlp.trajopt.knots:
    source: chosen
    note: "10 intervals (0.1 s): CI-sized (the benchmark, experiments/valkyrie_segment.yaml, has 50)"
  stages.nlp.trajopt.dt:
    source: paper
    note: "Fig. 6: discretisation step 0.01 s"
  stages.nlp.trajopt.q_y:
    source: chosen
    note: "Output weight 1e3, as for Draco"
  stages.nlp.trajopt.q_c:
    source: chosen
    note: "Wrench weight 1e-6, as for Draco"
  stages.nlp.trajopt.q_x:
    source: chosen
    note: "State weight 1, as for Draco"
  stages.nlp.trajopt.terminal_tolerance:
    source: chosen
    note: "The hand ends within 1 mm of the target (issue 12)"
  stages.peers.solvers:
    source: chosen
    note: "CasADi + IPOPT on the same NLP (issue 26: the floating base as ctbench's chain of six one-DoF joints, the soles' 6-D contacts and 16-row wrench cones); Crocoddyl's own reach with one ContactModel6D per sole and ResidualModelContactWrenchCone (ctbench's 16 rows) hard in CSQP, as a barrier in Box-FDDP (scripts/peers/crocoddyl_contacts.py)"
  stages.peers.max_iterations:
    source: chosen
    note: "CI-sized: 10 CSQP iterations (each about 1.5 s here: its inner ADMM QP runs to its 1000-iteration cap; 200 iterations took 620 s on 2026-12-21 without converging); Box-FDDP keeps its 100"
  stages.peers.repeats:
    source: chosen
    note: "CI-sized: one solve each; CI checks presence, convergence and cost agreement, not timing"
  stages.peers.timeout_s:
    source: chosen
    note: "A hang, not a slow run: the CasADi peer takes about a minute here"
