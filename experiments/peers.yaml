# Peer baselines (issue 15): the Draco segment of experiments/draco_segment.yaml (50 intervals
# of 10 ms from the statically balanced start toward a target 3 cm above the start's output)
# solved by ctbench, by CasADi + IPOPT (the same NLP) and by Crocoddyl (the same reach), side by
# side in one run (`ctbench report` shows the table). The single NLP is in
# experiments/peers_single.yaml.
# Every value is tagged in `provenance:` as the paper's or as chosen here.
experiment: peers
description: >
  Peer baselines on the one-leg Draco segment: ctbench's interior point, CasADi + IPOPT on the
  same NLP, and Crocoddyl (contact forward dynamics) on the same reach: Box-FDDP with the cone
  as penalties, and mim-solvers' CSQP with it hard.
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
start: balanced
stages:
  nlp:
    backend: interior_point
    plan: segment
    target_offset: [0.0, 0.03]
    trajopt:
      knots: 50
      dt: 0.01
      q_y: 1000.0
      q_c: 1.0e-6
      q_x: 1.0
      terminal_tolerance: 1.0e-3
  peers:
    solvers: [casadi, csqp, crocoddyl]
    repeats: 5
seeds: [0]
provenance:
  robot.name:
    source: paper
    note: "Section 8.1: the one-sided leg Draco; URDF written here from the lab's RBDL model parameters"
  robot.q_init:
    source: paper
    note: "Section 8.1: q_init; the segment starts at the statically balanced configuration nearest to it (DESIGN 4: the COM is 0.14 m ahead of the sole centre at q_init)"
  contacts[0].friction:
    source: paper
    note: "Section 8.1: k_mu = 0.4"
  contacts[0].half_length:
    source: paper
    note: "Section 8.1: d_x = 0.1 m"
  output.frame:
    source: chosen
    note: "The paper does not say which point its 2-D output is; the body origin is the closest match to its initial output"
  start:
    source: chosen
    note: "The nearest statically balanced configuration at rest (algorithms::trajopt::balanced_start)"
  stages.nlp.target_offset:
    source: chosen
    note: "Issue 6: targets 2-5 cm away; the paper's segments end at POMDP waypoint cells. Upward (issue 11): the balanced start has its COM 1 cm behind the toe, so an output 3 cm ahead cannot be held and a segment that ends at rest there is infeasible"
  stages.nlp.trajopt.knots:
    source: chosen
    note: "50 intervals (0.5 s); the paper does not give its segment length"
  stages.nlp.trajopt.dt:
    source: paper
    note: "Fig. 6: discretisation step 0.01 s"
  stages.nlp.trajopt.q_y:
    source: chosen
    note: "The paper names Q_y, Q_c, Q_x (eqs. 34-35) without values"
  stages.nlp.trajopt.q_c:
    source: chosen
    note: "The paper names Q_y, Q_c, Q_x (eqs. 34-35) without values"
  stages.nlp.trajopt.q_x:
    source: chosen
    note: "The paper names Q_y, Q_c, Q_x (eqs. 34-35) without values"
  stages.nlp.trajopt.terminal_tolerance:
    source: chosen
    note: "Terminal output box of 1 mm beside the final cost (issue 6)"
  stages.peers.solvers:
    source: chosen
    note: "Issue 15: CasADi + IPOPT (the paper's kind of stack) and Crocoddyl (DDP family), the tools a user would otherwise pick; issue 26: Crocoddyl's shooting problem with the constraints hard, solved by mim-solvers' CSQP"
  stages.peers.repeats:
    source: chosen
    note: "Five interleaved solves per solver (ctbench, then each peer), medians reported: the machine is shared"
  seeds:
    source: chosen
    note: "The segment is deterministic; one seed"
