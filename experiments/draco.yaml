# The flagship experiment: the one-leg Draco of the paper's Section 8.1 (Table 1, Figs. 4-6).
# `ctbench run` without a file runs the copy of this file embedded in the binary.
# The paper's own scene cannot be held with this model (experiments/draco_paper_scene.yaml
# stops there, with the margin and its certificate); this is the closest scene the model can
# do: the paper's start, goal and obstacles translated together, by (-0.264, -0.002) m, so
# that both the start and the goal lie inside the workspace where the robot can stop. Every value is tagged in `provenance:` as the paper's, derived or
# chosen here.
experiment: draco
description: >
  One-leg Draco (Lee, Bakolas, Sentis, Section 8.1): the whole pipeline (SRS, ellipsoid, POMDP
  waypoints over holdable cells, boundary-state reachability, staged NLPs against one single
  NLP) on the paper's scene translated into the workspace where this model can stop.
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
    samples: 1000000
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
  reachability:
    mode: boundary
    steps: 30
    dt: 0.01
    handover: rest
    inputs_per_state: 100000
    max_propagations_per_step: 20000
    input_sampler: feasible
    input_std_fraction: 0.1
    keep_outputs_per_step: 1000
  nlp:
    backend: interior_point
    plan: compare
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
    note: "Cell half-size 1 cm (2 cm cells) for about 12 waypoints as in the paper (its sequence has 12 nodes); the window is small, so the grid has more nodes than the paper's 40. The reach test of eq. 23 is the short-horizon eq. 14 test over 0.05 s (chosen; algorithms::waypoints::reach)"
  stages.pomdp.max_reach_tests_per_cell:
    source: chosen
    note: "Eq. 24's reach fraction per cell and action from an evenly strided subset of 256 of the cell's samples"
  stages.reachability.mode:
    source: paper
    note: "Algorithm 1: boundary-state propagation between consecutive waypoints (Section 6.5)"
  stages.reachability.steps:
    source: chosen
    note: "30 steps of 0.01 s: the horizon of one NLP segment (trajopt knots x dt), so that reachability checks each waypoint over the time the optimiser is given; the paper's 0.05 s at dt 0.001 does not leave a robot starting at rest time to cross a 2 cm cell (measured: segment 0 unreachable)"
  stages.reachability.handover:
    source: chosen
    note: "Each segment starts from the configurations that reached the previous waypoint cell, at rest: a check from rest, stricter than the NLP's moving hand-over (trajopt handover: moving, whose windows certify each hand-over state). Handing over the moving states (the paper's Section 6.5 read literally) leaves segment 5 unreachable here"
  stages.reachability.dt:
    source: chosen
    note: "Fig. 6's dt = 0.01, the NLP's dt"
  stages.reachability.inputs_per_state:
    source: paper
    note: "Section 8.1: 1e5 input samples"
  stages.reachability.max_propagations_per_step:
    source: chosen
    note: "At most 2e4 propagations per step (N_u / N_b inputs per boundary state), to keep the main job short"
  stages.reachability.input_sampler:
    source: chosen
    note: "Inputs from each step's feasible set (issue 27; the paper samples u without saying from what). With it, the support states and the target states (algorithms::reachability) every segment of this sequence is reached (measured 2026-12-21, seed 0: first reached at steps 4 4 4 4 4 18 17 16 13 13 13 12, with the cheaper sampler 4 4 4 4 4 19 17 15 14 12 13 12, and since dead states draw no input (their share goes to the others) 4 4 4 4 4 18 17 16 13 13 13 12 again; the Gaussian of 10 % around the holding torques: 6 7 6 7 7 21 18 16 15 14 13 13), acceptance 0.955 (Gaussian 0.436); the waypoints and the plans are the same (the NLPs do not read the reachable sets) and both plans verify and meet the MuJoCo replay goals. Cost: the stage took 9.8 s wall against the Gaussian's 4.3 s (side by side, loaded 2-core AMD EPYC); with the cheaper sampler (warm-started extremes on the rows that can bind) 1.82 / 2.14 s against the Gaussian's 2.19 / 1.87 s, alternating at load 4-4.6 (docs/src/results/table1.md). Before the target states, segment 5 was not reached with this sampler (the Gaussian stayed the main job's sampler until then). input_sampler: gaussian gives the comparison"
  stages.reachability.input_std_fraction:
    source: chosen
    note: "Read by input_sampler: gaussian only (the comparison): the paper gives no Sigma_u; 20 N m around the holding torques, clipped"
  stages.reachability.keep_outputs_per_step:
    source: chosen
    note: "1000 outputs recorded per step (all boundary ones)"
  stages.nlp.plan:
    source: paper
    note: "Table 1: the staged pipeline (Algorithm 2, one NLP per waypoint) against one single NLP over the whole horizon (knots x waypoints intervals)"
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
    note: "Not the paper's: (F_{k+1} - F_k)^2 weighted 1e-2 per knot, also from the start's holding wrench into the first segment and across segment joins; with 1e-3 the single plan still jumps by 120 N at t = 0 and lifts its heel 1.06 mm in the MuJoCo replay (the margin study, docs/src/results/executable_plans.md)"
  stages.nlp.trajopt.margins:
    source: chosen
    note: "Not the paper's (its optimum rides the sole edge, the friction limit and the joint limits, and falls in MuJoCo): CoP 3 cm inside the 10 cm half-sole, friction 0.7 mu, 20 N spread over toe and heel, joints 0.02 rad inside their limits, torques at most 85 % of the effort limit; the smallest margins of the issue 21 study with which both plans meet the replay goals under the QP tracker, nominal and at +-10 % mass and friction (docs/src/results/executable_plans.md)"
  stages.nlp.trajopt.dt:
    source: paper
    note: "Fig. 6: discretisation step 0.01 s"
  seeds:
    source: chosen
    note: "One seed for the main job; sweep with --seeds"
