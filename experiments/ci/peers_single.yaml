# CI-sized peer baseline with obstacles (issue 26): a single NLP in the main job's scene
# (experiments/peers_single.yaml: its start, obstacles and settings), shortened to 80 intervals
# toward a target above the table, so that the table's obstacle row is active (the path rounds
# its top-left corner). Solved by ctbench, CasADi + IPOPT on the same NLP, and the
# Crocoddyl family with the obstacles as residuals (CSQP: hard rows; Box-FDDP: barriers). CI
# checks the rows for presence, convergence (or the Crocoddyl family's stated stop), the
# yardstick, the obstacle counters and cost agreement, not timing.
# Every value is tagged in `provenance:` as the paper's, derived or chosen here.
experiment: peers_single_ci
description: >
  Peer baseline (CI-sized) of a Draco NLP past the main job's obstacles: ctbench's interior
  point, CasADi + IPOPT on the same NLP, Crocoddyl CSQP and Box-FDDP with obstacle residuals.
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
goal: [0.15, 0.48]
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
stages:
  nlp:
    backend: interior_point
    plan: segment
    target: [0.15, 0.48]
    trajopt:
      knots: 80
      dt: 0.01
  peers:
    solvers: [casadi, csqp, crocoddyl]
    repeats: 1
    timeout_s: 300
    max_iterations:
      csqp: 20
      crocoddyl: 20
seeds: [0]
provenance:
  robot.q_init:
    source: derived
    note: "The main job's start (experiments/draco.yaml: the paper's scene translated into the holdable workspace)"
  goal:
    source: chosen
    note: "CI-sized: a target 13 cm above the start and 2 cm above the table (the main job's goal is 3.6 s away)"
  obstacles:
    source: derived
    note: "The main job's obstacles"
  stages.nlp.target:
    source: chosen
    note: "The goal above: the path rounds the table's top-left corner, where its smooth row (the super-ellipse of obstacles.rs) is active (ctbench's smallest row value -1e-8, measured 2026-12-21)"
  stages.nlp.trajopt.knots:
    source: chosen
    note: "CI-sized: 80 intervals (0.8 s)"
  stages.nlp.trajopt.dt:
    source: paper
    note: "Fig. 6: discretisation step 0.01 s"
  stages.peers.solvers:
    source: chosen
    note: "Issue 26: every peer on an NLP with obstacles: CasADi + IPOPT on the same NLP; Crocoddyl's own reach with the obstacle rows as residuals (scripts/peers/crocoddyl_contacts.py, ObstacleResidual), hard in CSQP, quadratic barriers in Box-FDDP (which keeps only the control box hard)"
  stages.peers.repeats:
    source: chosen
    note: "CI-sized: one solve each; CI checks presence, convergence and the yardstick, not timing"
  stages.peers.timeout_s:
    source: chosen
    note: "A hang, not a slow run"
  stages.peers.max_iterations:
    source: chosen
    note: "CI-sized: 20 iterations each (the obstacle residual is Python, called per node and line-search trial: a Box-FDDP iteration on 80 intervals takes about 0.3 s here)"
  seeds:
    source: chosen
    note: "Deterministic; one seed"
