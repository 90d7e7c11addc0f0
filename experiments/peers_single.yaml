# Peer baselines (issue 15) on the paper's baseline: the single NLP of the main job
# (experiments/draco.yaml: its scene, start, goal, obstacles and settings), one NLP of 360
# intervals (30 knots x the 12 waypoint segments of the main job's staged plan) from the start
# to the goal, posed here as a `segment` plan with `target:` the goal (the same call as the
# `single` plan: `solve_single` is `solve_segment` with `knots x segments` intervals and the
# goal's terminal box), so that no SRS, POMDP or reachability stage need run. Solved by ctbench
# and by CasADi + IPOPT on the same NLP, and by Crocoddyl CSQP (obstacles as hard rows) and
# Box-FDDP (obstacles as barriers) on Crocoddyl's own reach.
experiment: peers_single
description: >
  Peer baselines on the main job's single NLP (360 intervals, obstacles): ctbench's interior
  point against CasADi + IPOPT on the same NLP, Crocoddyl CSQP and Box-FDDP.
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
stages:
  nlp:
    backend: interior_point
    plan: segment
    target: [0.246, 0.518]
    trajopt:
      knots: 360
      dt: 0.01
  peers:
    solvers: [casadi, csqp, crocoddyl]
    repeats: 5
    max_iterations:
      csqp: 50
seeds: [0]
provenance:
  robot.q_init:
    source: derived
    note: "The main job's start (experiments/draco.yaml: the paper's scene translated into the holdable workspace)"
  goal:
    source: derived
    note: "The main job's goal"
  obstacles:
    source: derived
    note: "The main job's obstacles"
  stages.nlp.target:
    source: derived
    note: "The goal: the single NLP aims at it"
  stages.nlp.trajopt.knots:
    source: derived
    note: "360 = 30 knots per segment x the 12 segments of the main job's staged plan (docs/src/results/table1.md: the single NLP of 360 knots)"
  stages.nlp.trajopt.dt:
    source: paper
    note: "Fig. 6: discretisation step 0.01 s"
  stages.peers.solvers:
    source: chosen
    note: "CasADi + IPOPT on the same NLP; Crocoddyl's own reach with ctbench's smooth obstacle rows as residuals (scripts/peers/crocoddyl_contacts.py, ObstacleResidual): hard rows in CSQP, quadratic barriers in Box-FDDP (it keeps only the control box hard)"
  stages.peers.max_iterations:
    source: chosen
    note: "50 CSQP iterations (one takes about 1-10 s here with the Python obstacle residual on 360 nodes; a 10-iteration trial stopped at 5, 2026-12-21); Box-FDDP keeps its 100"
  stages.peers.repeats:
    source: chosen
    note: "Five interleaved solves per solver (issue 26: the benchmark's repeats), medians and worst reported"
  seeds:
    source: chosen
    note: "Deterministic; one seed"
