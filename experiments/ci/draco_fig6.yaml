# CI-sized variant of experiments/draco_fig6.yaml (Fig. 6): 5 steps of 0.01 s with 200 inputs
# per state, every mode; full propagation stops at its 16 MiB budget after step 2.
# Every value is tagged in `provenance:` as the paper's, chosen here, or derived.
experiment: draco_fig6_ci
description: >
  One-leg Draco (Lee, Bakolas, Sentis, Section 8.1, Fig. 6): full-state and boundary-state
  propagation and epsilon-RandUP, CI-sized.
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
stages:
  reachability:
    mode: boundary
    steps: 5
    dt: 0.01
    inputs_per_state: 200
    max_propagations_per_step: 2000
    input_sampler: feasible
    extreme_directions: 16
    input_mean: hold
    memory_budget_mib: 16
    boundary_set: cumulative
    concavity: 2.0
    boundary_grid: 32
    randup_epsilon: 0.0001
    keep_outputs_per_step: 500
seeds: [0]
vary:
  stages.reachability.mode: [full, boundary, randup]
provenance:
  robot.name:
    source: paper
    note: "Section 8.1: the one-sided leg Draco"
  robot.q_init:
    source: derived
    note: "The statically balanced configuration nearest to the paper's q_init (experiments/draco_table1.yaml)"
  contacts[0].friction:
    source: paper
    note: "Section 8.1: k_mu = 0.4"
  contacts[0].half_length:
    source: paper
    note: "Section 8.1: d_x = 0.1 m"
  output.frame:
    source: chosen
    note: "The body origin, as in experiments/draco.yaml"
  stages.reachability.mode:
    source: paper
    note: "Fig. 6: full against boundary propagation; randup added as a baseline"
  stages.reachability.steps:
    source: chosen
    note: "CI-sized: 5 steps"
  stages.reachability.dt:
    source: paper
    note: "Fig. 6: discretization step 0.01 s"
  stages.reachability.inputs_per_state:
    source: chosen
    note: "CI-sized: 200 (the paper: 1e5)"
  stages.reachability.max_propagations_per_step:
    source: chosen
    note: "CI-sized: 2000 propagations per boundary step"
  stages.reachability.input_sampler:
    source: chosen
    note: "Inputs from the feasible set of each step (issue 27): the paper samples u without saying from what; a Gaussian of 10 % around the holding torques covered 4.5 % of the point mass's exact set at these settings"
  stages.reachability.extreme_directions:
    source: chosen
    note: "16 output directions whose extreme feasible inputs every state gets first"
  stages.reachability.input_mean:
    source: chosen
    note: "The torques that hold the start, projected onto each step's feasible set as the sampler's centre (the paper gives no mu_u)"
  stages.reachability.memory_budget_mib:
    source: chosen
    note: "16 MiB: step 2 (4e4 states, 5.6 MB) fits, step 3 (8e6 states, 1.1 GB) does not"
  stages.reachability.boundary_set:
    source: paper
    note: "Algorithm 1: the boundary of the cumulative set"
  stages.reachability.concavity:
    source: chosen
    note: "The concaveman default"
  stages.reachability.boundary_grid:
    source: chosen
    note: "CI-sized pre-filter grid"
  stages.reachability.randup_epsilon:
    source: chosen
    note: "0.1 mm padding"
  stages.reachability.keep_outputs_per_step:
    source: chosen
    note: "500 outputs recorded per step"
  seeds:
    source: chosen
    note: "CI-sized: one seed"
