# Fig. 5(b) with a yardstick (issue 27): the main job's first reachability segment propagated
# over its 30 steps without a target cell, every step's outputs recorded, so that
# `scripts/plot_fig5b.py` can draw the sampled sets over the steps against the NLP
# inner-bound extremes (`cargo run --release -p algorithms --example inner_bound`).
# Every value is tagged in `provenance:` as the paper's, chosen here, or derived.
experiment: draco_fig5b
description: >
  One-leg Draco (Lee, Bakolas, Sentis, Section 8.1, Fig. 5(b)): the reachable outputs of the
  main job's first segment from its start at rest, boundary-state propagation with inputs from
  the feasible set, 30 steps of 0.01 s.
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
start: q_init
stages:
  reachability:
    mode: boundary
    steps: 30
    dt: 0.01
    inputs_per_state: 100000
    max_propagations_per_step: 20000
    input_sampler: feasible
    interior_states: 4000
    keep_outputs_per_step: 5000
seeds: [0]
provenance:
  robot.name:
    source: paper
    note: "Section 8.1: the one-sided leg Draco; URDF written here from the lab's RBDL model parameters"
  robot.q_init:
    source: derived
    note: "The main job's start (experiments/draco.yaml, robot.q_init): its first reachability segment"
  contacts[0].friction:
    source: paper
    note: "Section 8.1: k_mu = 0.4"
  contacts[0].half_length:
    source: paper
    note: "Section 8.1: d_x = 0.1 m"
  output.frame:
    source: chosen
    note: "The body origin, as in experiments/draco.yaml"
  start:
    source: derived
    note: "q_init at rest, as in experiments/draco.yaml"
  stages.reachability.mode:
    source: paper
    note: "Algorithm 1: boundary-state propagation"
  stages.reachability.steps:
    source: chosen
    note: "The main job's 30 steps of one segment, without stopping at a waypoint cell"
  stages.reachability.dt:
    source: chosen
    note: "The main job's dt = 0.01"
  stages.reachability.inputs_per_state:
    source: paper
    note: "Section 8.1: 1e5 input samples"
  stages.reachability.max_propagations_per_step:
    source: chosen
    note: "The main job's 2e4 propagations per step"
  stages.reachability.input_sampler:
    source: chosen
    note: "The main job's: inputs from each step's feasible set (issue 27)"
  stages.reachability.interior_states:
    source: chosen
    note: "4000 newest-step states drawn at random propagated each step besides the boundary and support states (a departure from Algorithm 1, issue 27): without them the step-30 set shrinks (worst-direction coverage 0.265 against the replayed NLP bound, seed 0); with them 0.93-0.97 over seeds 0-3, at about 6x the stage's time. The main job keeps 0"
  stages.reachability.keep_outputs_per_step:
    source: chosen
    note: "5000 outputs recorded per step (every boundary output, the rest strided): enough to draw each step's set"
