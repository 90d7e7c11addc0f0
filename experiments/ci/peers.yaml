# CI-sized variant of experiments/peers.yaml: the 20-interval Draco segment of
# experiments/ci/draco_segment.yaml, with the peers (issue 15). CI checks the peer rows for
# presence and convergence, not timing.
# Every value is tagged in `provenance:` as the paper's or as chosen here.
experiment: peers_ci
description: >
  Peer baselines (CI-sized) on the one-leg Draco segment: ctbench, CasADi + IPOPT on the same
  NLP, Crocoddyl on the same reach.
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
      knots: 20
      dt: 0.01
      end: rest
      q_y: 1000.0
      q_c: 1.0e-6
      q_x: 1.0
      terminal_tolerance: 1.0e-3
      q_wrench_rate: 1.0e-3
      margins:
        cop: 0.02
        friction_scale: 0.8
        min_normal_force: 10.0
        joint_position: 0.02
        torque_use: 0.9
  peers:
    solvers: [casadi, csqp, crocoddyl]
    repeats: 1
    timeout_s: 120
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
    note: "CI-sized: 20 intervals (0.2 s); the main variant has 50"
  stages.nlp.trajopt.end:
    source: chosen
    note: "Every segment ends at rest and holdable (qd_N = 0, a final torque and wrench in static equilibrium inside the CWC and torque limits; issue 11): the paper leaves the final state free, and a staged segment then hands momentum to the next. Each staged segment starts at rest"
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
    note: "Issue 15: CasADi + IPOPT on the same NLP, Crocoddyl (Box-FDDP) on the same reach; issue 26: Crocoddyl's shooting problem with the constraints hard, solved by mim-solvers' CSQP"
  stages.peers.timeout_s:
    source: chosen
    note: "CI-sized: a peer's process is killed after 2 minutes (each takes about a second here)"
  stages.peers.repeats:
    source: chosen
    note: "CI-sized: one solve each; CI checks presence and convergence, not timing"
  seeds:
    source: chosen
    note: "The segment is deterministic; one seed"
  stages.nlp.trajopt.q_wrench_rate:
    source: chosen
    note: "The CI segment's (experiments/ci/draco_segment.yaml): every peer with hard constraints (CasADi + IPOPT) poses the same wrench-rate cost, joined to the start's holding wrench (issue 21)"
  stages.nlp.trajopt.margins:
    source: chosen
    note: "The CI segment's margins (experiments/ci/draco_segment.yaml), posed the same way by CasADi (scripts/peers/casadi_transcription.py); Crocoddyl's Box-FDDP, with no hard cone, ignores them"
