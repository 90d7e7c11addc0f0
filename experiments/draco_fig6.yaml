# Fig. 6: the computation time of the reachable sets against the number of steps, full-state
# against boundary-state propagation (Algorithm 1), with epsilon-RandUP as a modern baseline,
# at dt = 0.01 over 10 seeds. Full propagation stops cleanly at its memory budget (the paper:
# "cannot compute ... for more than two steps due to the lack of memory capacity").
# `scripts/plot_fig6.py results/draco_fig6` draws the median and spread over the seeds.
# Every value is tagged in `provenance:` as the paper's, chosen here, or derived.
experiment: draco_fig6
description: >
  One-leg Draco (Lee, Bakolas, Sentis, Section 8.1, Fig. 6): reachable sets from a statically
  balanced start by full-state propagation, boundary-state propagation and epsilon-RandUP.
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
    steps: 20
    dt: 0.01
    inputs_per_state: 100000
    max_propagations_per_step: 100000
    input_mean: hold
    input_std_fraction: 0.1
    memory_budget_mib: 2048
    boundary_set: cumulative
    concavity: 2.0
    boundary_grid: 64
    randup_epsilon: 0.0001
    keep_outputs_per_step: 5000
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
vary:
  stages.reachability.mode: [full, boundary, randup]
provenance:
  robot.name:
    source: paper
    note: "Section 8.1: the one-sided leg Draco; URDF written here from the lab's RBDL model parameters"
  robot.q_init:
    source: derived
    note: "The statically balanced configuration nearest to the paper's q_init (experiments/draco_table1.yaml): the start [q_init; 0] can be held, so propagation does not start by falling"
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
    note: "Fig. 6 compares full-state and boundary-state propagation; randup (epsilon-RandUP, Lew et al. 2022) is added here as a baseline"
  stages.reachability.steps:
    source: chosen
    note: "20 steps of 0.01 s (0.2 s); Fig. 6's axis is the number of steps, its extent is not stated"
  stages.reachability.dt:
    source: paper
    note: "Fig. 6: discretization step 0.01 s"
  stages.reachability.inputs_per_state:
    source: paper
    note: "Section 8.1: 1e5 input samples (N_u); in randup mode the number of particles"
  stages.reachability.max_propagations_per_step:
    source: chosen
    note: "Boundary mode: at most 1e5 propagations per step (N_u / N_b inputs per boundary state), the same budget as RandUP's 1e5 particles; full mode ignores it"
  stages.reachability.input_mean:
    source: chosen
    note: "The paper gives no mu_u: the torques that hold the start (static wrench split under the torque limits and the CWC)"
  stages.reachability.input_std_fraction:
    source: chosen
    note: "The paper gives no Sigma_u: 20 N m (a tenth of the 200 N m limit) around the holding torques, clipped; with the whole limit as the spread most inputs leave the CWC"
  stages.reachability.memory_budget_mib:
    source: chosen
    note: "2 GiB: one step of 1e5 states fits (14 MB); the next, 1e10 states (1.4 TB), does not"
  stages.reachability.boundary_set:
    source: paper
    note: "Algorithm 1 takes the boundary of the cumulative set"
  stages.reachability.concavity:
    source: chosen
    note: "geo's concave hull with concavity 2 (the concaveman default)"
  stages.reachability.boundary_grid:
    source: chosen
    note: "64 cells across the output set: the pre-filter of the concave hull"
  stages.reachability.randup_epsilon:
    source: chosen
    note: "0.1 mm padding of the convex hull"
  stages.reachability.keep_outputs_per_step:
    source: chosen
    note: "5000 outputs per step recorded (every boundary output, the rest strided): the Parquet and the figures stay small"
  seeds:
    source: paper
    note: "Fig. 6: 10 simulations"
