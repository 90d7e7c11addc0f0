# CI-sized variant of experiments/draco_segment.yaml (20 intervals).
# One trajectory segment of the one-leg Draco (paper Section 7, eq. 36): 50 intervals of
# 10 ms from the statically balanced start toward a target 3 cm above the start's output.
# Every value is tagged in `provenance:` as the paper's or as chosen here.
experiment: draco_segment_ci
description: >
  One-leg Draco (Lee, Bakolas, Sentis, Section 8.1): one contact-constrained segment by direct
  transcription, from the balanced start near q_init toward an output 3 cm above.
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
  seeds:
    source: chosen
    note: "The segment is deterministic; one seed"
  stages.nlp.trajopt.q_wrench_rate:
    source: chosen
    note: "Not the paper's: (F_{k+1} - F_k)^2 weighted 1e-3 per knot, from the start's holding wrench on (issue 21). With the main job's 1e-2 the interior point stops with a KKT matrix it cannot regularise after 26 iterations on the CI segment (measured 2026-12-20)"
  stages.nlp.trajopt.margins:
    source: chosen
    note: "Not the paper's (issue 21 study): CoP 2 cm inside the sole, friction 0.8 mu, 10 N over toe and heel, joints 0.02 rad inside their limits, torques at most 90 % of the effort limit; the balanced start keeps its CoP 2 cm inside the sole too (the start stage). The main job's larger margins (CoP 3 cm, 0.7 mu, 20 N, 85 %) leave this 3 cm rise in 0.2 s at the iteration limit (measured 2026-12-20)"
