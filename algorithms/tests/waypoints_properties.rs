//! Properties of the waypoint model and planner (paper Section 5).

use algorithms::waypoints::synthetic::{
    draco_like_scene, draco_like_settings, valkyrie_like_scene,
};
use algorithms::waypoints::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A `k x k` lattice of samples filling the cell with integer coordinates `c` (isotropic).
fn lattice(c: [i64; 2], eps: f64, k: usize, out: &mut Vec<[f64; 2]>) {
    let side = 2.0 * eps;
    for i in 0..k {
        for j in 0..k {
            out.push([
                (c[0] as f64 + (i as f64 + 0.5) / k as f64) * side,
                (c[1] as f64 + (j as f64 + 0.5) / k as f64) * side,
            ]);
        }
    }
}

/// Samples on a vertical segment through the cell centre (strongly anisotropic, PSV = y).
fn vertical_line(c: [i64; 2], eps: f64, k: usize, out: &mut Vec<[f64; 2]>) {
    let side = 2.0 * eps;
    for j in 0..k {
        let jitter = if j % 2 == 0 { 0.01 } else { -0.01 } * eps;
        out.push([
            (c[0] as f64 + 0.5) * side + jitter,
            (c[1] as f64 + (j as f64 + 0.5) / k as f64) * side,
        ]);
    }
}

fn centre(c: [i64; 2], eps: f64) -> Vec<f64> {
    vec![
        (c[0] as f64 + 0.5) * 2.0 * eps,
        (c[1] as f64 + 0.5) * 2.0 * eps,
    ]
}

fn grid_settings(eps: f64, nx: i64, ny: i64) -> WaypointSettings {
    WaypointSettings {
        eps_y: eps,
        window: GridWindow::Explicit {
            min: vec![0.0, 0.0],
            max: vec![nx as f64 * 2.0 * eps, ny as f64 * 2.0 * eps],
        },
        horizon: 25,
        ..WaypointSettings::default()
    }
}

fn check_path(model: &WaypointModel, plan: &WaypointPlan) {
    let nodes = plan.nodes();
    assert_eq!(nodes.first().copied(), model.start_node);
    for w in nodes.windows(2) {
        assert!(
            model.are_neighbours(w[0], w[1]),
            "waypoints {:?} and {:?} are not neighbours",
            model.nodes[w[0]].cell,
            model.nodes[w[1]].cell
        );
    }
    for &n in &nodes {
        assert!(
            !model.nodes[n].obstacle,
            "the path enters obstacle cell {:?}",
            model.nodes[n].cell
        );
    }
    if plan.status == PlanStatus::Reached {
        assert_eq!(nodes.last().copied(), model.goal_node);
    }
}

fn check_rows(model: &WaypointModel) {
    let p = &model.pomdp;
    for a in 0..p.n_actions() {
        for s in 0..p.n_states() {
            let t = p.transition_row(a, s);
            assert!(t.iter().all(|&x| (0.0..=1.0).contains(&x)));
            assert!((t.iter().sum::<f64>() - 1.0).abs() < 1e-12, "T row {a} {s}");
            let z = p.observation_row(a, s);
            assert!(z.iter().all(|&x| (0.0..=1.0).contains(&x)), "Z entry > 1");
            assert!((z.iter().sum::<f64>() - 1.0).abs() < 1e-12, "Z row {a} {s}");
        }
    }
    p.validate().unwrap();
}

#[test]
fn uniform_field_gives_chebyshev_shortest_paths() {
    let eps = 0.05;
    let (nx, ny) = (8, 6);
    let mut samples = vec![];
    for i in 0..nx {
        for j in 0..ny {
            lattice([i, j], eps, 4, &mut samples);
        }
    }
    for (a, b) in [
        ([0, 0], [7, 5]),
        ([1, 4], [6, 0]),
        ([3, 0], [3, 5]),
        ([7, 2], [0, 3]),
    ] {
        let scene = WaypointScene {
            start: centre(a, eps),
            goal: centre(b, eps),
            obstacles: vec![],
        };
        for solver in [WaypointSolver::Pbvi, WaypointSolver::Qmdp] {
            let settings = WaypointSettings {
                solver,
                ..grid_settings(eps, nx, ny)
            };
            let (model, plan) = plan_waypoints(&samples, &AlwaysReach, &scene, &settings).unwrap();
            assert_eq!(model.n_nodes(), (nx * ny) as usize);
            assert_eq!(model.n_actions(), 8);
            assert!(model.nodes.iter().all(|n| n.deterministic));
            assert_eq!(plan.status, PlanStatus::Reached, "{a:?} -> {b:?}");
            check_path(&model, &plan);
            let cheb = (a[0] - b[0]).abs().max((a[1] - b[1]).abs()) as usize;
            assert_eq!(
                plan.waypoints.len() - 1,
                cheb,
                "{a:?} -> {b:?} with {solver:?}"
            );
            check_rows(&model);
        }
    }
}

#[test]
fn wall_with_a_gap_is_avoided() {
    let eps = 0.05;
    let (nx, ny) = (9, 7);
    let mut samples = vec![];
    for i in 0..nx {
        for j in 0..ny {
            lattice([i, j], eps, 3, &mut samples);
        }
    }
    // A wall at x in cell column 4, rows 0..=4 (the gap is rows 5, 6).
    let scene = WaypointScene {
        start: centre([1, 1], eps),
        goal: centre([7, 1], eps),
        obstacles: vec![Obstacle::Box {
            name: "wall".into(),
            min: vec![0.41, 0.0],
            max: vec![0.49, 0.45],
        }],
    };
    let (model, plan) =
        plan_waypoints(&samples, &AlwaysReach, &scene, &grid_settings(eps, nx, ny)).unwrap();
    let blocked: Vec<Vec<i64>> = model
        .nodes
        .iter()
        .filter(|n| n.obstacle)
        .map(|n| n.cell.clone())
        .collect();
    assert_eq!(blocked.len(), 5, "{blocked:?}");
    assert_eq!(plan.status, PlanStatus::Reached);
    check_path(&model, &plan);
    let (s, g) = (model.start_node.unwrap(), model.goal_node.unwrap());
    let free = astar(&model, s, g, true).unwrap();
    assert_eq!(
        plan.waypoints.len(),
        free.len(),
        "as short as the free grid allows"
    );
    assert!(astar(&model, s, g, false).unwrap().len() < free.len());
}

/// Two routes from the start to the goal: a straight row through cells whose samples lie on
/// vertical segments (moves to the right fail with probability 1 - min_success), and a longer
/// detour through isotropic cells. A* (which ignores the probabilities) takes the row; the
/// POMDP takes the detour. With isotropic row cells the POMDP takes the row too.
#[test]
fn the_probabilities_change_the_path() {
    let eps = 0.05;
    let row = [[1, 0], [2, 0], [3, 0]];
    let detour = [[0, 1], [0, 2], [1, 3], [2, 3], [3, 3], [4, 2], [4, 1]];
    for noisy in [true, false] {
        let mut samples = vec![];
        lattice([0, 0], eps, 4, &mut samples);
        lattice([4, 0], eps, 4, &mut samples);
        for c in row {
            if noisy {
                vertical_line(c, eps, 16, &mut samples);
            } else {
                lattice(c, eps, 4, &mut samples);
            }
        }
        for c in detour {
            lattice(c, eps, 4, &mut samples);
        }
        let scene = WaypointScene {
            start: centre([0, 0], eps),
            goal: centre([4, 0], eps),
            obstacles: vec![],
        };
        let settings = WaypointSettings {
            min_success: 0.15,
            ..grid_settings(eps, 5, 4)
        };
        let (model, plan) = plan_waypoints(&samples, &AlwaysReach, &scene, &settings).unwrap();
        check_rows(&model);
        assert_eq!(plan.status, PlanStatus::Reached);
        check_path(&model, &plan);
        let (s, g) = (model.start_node.unwrap(), model.goal_node.unwrap());
        let shortest = astar(&model, s, g, true).unwrap();
        assert_eq!(shortest.len(), 5);
        let cells: Vec<Vec<i64>> = plan.waypoints.iter().map(|w| w.cell.clone()).collect();
        if noisy {
            assert!(model.nodes[model.node_at(&centre([2, 0], eps)).unwrap()].ratio < 0.01);
            assert!(
                plan.waypoints.len() > shortest.len(),
                "the POMDP followed the shortest path {cells:?}"
            );
            assert_ne!(plan.nodes(), shortest);
            assert!(!cells.contains(&vec![2, 0]), "{cells:?}");
        } else {
            assert_eq!(plan.nodes(), shortest, "{cells:?}");
        }
    }
}

fn uniform_in_cell(c: &[i64], eps: f64, n: usize, rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
    (0..n)
        .map(|_| {
            c.iter()
                .map(|&k| (k as f64 + rng.random_range(0.0..1.0)) * 2.0 * eps)
                .collect()
        })
        .collect()
}

/// Proposition 1: uniform samples give the deterministic transition (2-D and 3-D); samples on a
/// segment do not.
#[test]
fn proposition_1_uniform_samples_are_deterministic() {
    let eps = 0.05;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    // 2-D: a 3 x 3 block, uniform random samples.
    let mut s2: Vec<[f64; 2]> = vec![];
    for i in 0..3 {
        for j in 0..3 {
            for p in uniform_in_cell(&[i, j], eps, 3000, &mut rng) {
                s2.push([p[0], p[1]]);
            }
        }
    }
    let scene = WaypointScene {
        start: centre([1, 1], eps),
        goal: centre([2, 2], eps),
        obstacles: vec![],
    };
    let settings = grid_settings(eps, 3, 3);
    let m = WaypointModel::build(&s2, &AlwaysReach, &scene, &settings).unwrap();
    let c = m.start_node.unwrap();
    assert!(m.nodes[c].ratio > 0.9, "ratio {}", m.nodes[c].ratio);
    assert!(m.nodes[c].deterministic);
    for a in 0..8 {
        let t = m.target[c][a].unwrap();
        assert_eq!(m.pomdp.transition(a, c, t), 1.0);
    }
    // The same cell with samples on a segment: not deterministic, moves across the PSV fail.
    let mut line = vec![];
    vertical_line([1, 1], eps, 50, &mut line);
    let mut s2b: Vec<[f64; 2]> = s2
        .iter()
        .copied()
        .filter(|p| m.node_at(p) != Some(c))
        .collect();
    s2b.extend(line);
    let m2 = WaypointModel::build(&s2b, &AlwaysReach, &scene, &settings).unwrap();
    let c2 = m2.start_node.unwrap();
    assert!(!m2.nodes[c2].deterministic);
    let right = m2
        .action_offsets
        .iter()
        .position(|o| o == &vec![1, 0])
        .unwrap();
    let up = m2
        .action_offsets
        .iter()
        .position(|o| o == &vec![0, 1])
        .unwrap();
    let down = m2
        .action_offsets
        .iter()
        .position(|o| o == &vec![0, -1])
        .unwrap();
    let t_right = m2
        .pomdp
        .transition(right, c2, m2.target[c2][right].unwrap());
    let t_up = m2.pomdp.transition(up, c2, m2.target[c2][up].unwrap());
    let t_down = m2.pomdp.transition(down, c2, m2.target[c2][down].unwrap());
    assert!(t_right < 0.3, "{t_right}");
    assert!(
        t_up > 0.99 && (t_up - t_down).abs() < 1e-12,
        "sign-free: {t_up} {t_down}"
    );
    check_rows(&m2);

    // 3-D: a 3 x 3 x 3 block.
    let mut s3: Vec<[f64; 3]> = vec![];
    for i in 0..3 {
        for j in 0..3 {
            for k in 0..3 {
                for p in uniform_in_cell(&[i, j, k], eps, 1500, &mut rng) {
                    s3.push([p[0], p[1], p[2]]);
                }
            }
        }
    }
    let c3 = vec![0.15, 0.15, 0.15];
    let scene3 = WaypointScene {
        start: c3.clone(),
        goal: vec![0.25, 0.25, 0.25],
        obstacles: vec![],
    };
    let settings3 = WaypointSettings {
        window: GridWindow::Explicit {
            min: vec![0.0; 3],
            max: vec![0.3; 3],
        },
        ..settings
    };
    let m3 = WaypointModel::build(&s3, &AlwaysReach, &scene3, &settings3).unwrap();
    assert_eq!(m3.n_actions(), 26);
    let c = m3.start_node.unwrap();
    assert!(m3.nodes[c].deterministic, "ratio {}", m3.nodes[c].ratio);
    for a in 0..26 {
        assert_eq!(m3.pomdp.transition(a, c, m3.target[c][a].unwrap()), 1.0);
    }
    check_rows(&m3);
}

#[test]
fn observation_follows_the_reach_fraction() {
    let eps = 0.05;
    let mut samples = vec![];
    for i in 0..3 {
        for j in 0..3 {
            lattice([i, j], eps, 4, &mut samples);
        }
    }
    // Samples can only push to the right (+x).
    let oracle = |_k: usize, d: &[f64]| d[0] > 0.0;
    let scene = WaypointScene {
        start: centre([0, 1], eps),
        goal: centre([2, 1], eps),
        obstacles: vec![],
    };
    let m = WaypointModel::build(&samples, &oracle, &scene, &grid_settings(eps, 3, 3)).unwrap();
    check_rows(&m);
    let right = m
        .action_offsets
        .iter()
        .position(|o| o == &vec![1, 0])
        .unwrap();
    let left = m
        .action_offsets
        .iter()
        .position(|o| o == &vec![-1, 0])
        .unwrap();
    let mid = m.node_at(&centre([1, 1], eps)).unwrap();
    assert_eq!(m.pomdp.observation(right, mid, OBS_ARRIVED), 1.0);
    assert_eq!(m.pomdp.observation(left, mid, OBS_ARRIVED), 0.0);
    // Nothing arrives in the leftmost column by moving right.
    let first = m.start_node.unwrap();
    assert_eq!(m.pomdp.observation(right, first, OBS_ARRIVED), 0.0);
    assert!(m.timings.reach_tests > 0);
}

#[test]
fn start_or_goal_outside_the_nodes() {
    let eps = 0.05;
    let mut samples = vec![];
    lattice([0, 0], eps, 3, &mut samples);
    lattice([1, 0], eps, 3, &mut samples);
    let settings = grid_settings(eps, 3, 3);
    let mut scene = WaypointScene {
        start: centre([2, 2], eps),
        goal: centre([1, 0], eps),
        obstacles: vec![],
    };
    let (_, p) = plan_waypoints(&samples, &AlwaysReach, &scene, &settings).unwrap();
    assert_eq!(p.status, PlanStatus::StartNotANode);
    scene.start = centre([0, 0], eps);
    scene.goal = centre([2, 2], eps);
    let (_, p) = plan_waypoints(&samples, &AlwaysReach, &scene, &settings).unwrap();
    assert_eq!(p.status, PlanStatus::GoalNotANode);
    // Disconnected goal: never arrives.
    lattice([2, 2], eps, 3, &mut samples);
    let (_, p) = plan_waypoints(&samples, &AlwaysReach, &scene, &settings).unwrap();
    assert!(
        matches!(p.status, PlanStatus::NeverArrived { .. }),
        "{:?}",
        p.status
    );
}

#[test]
fn draco_like_scene_avoids_the_table_and_the_chair() {
    let (samples, oracle, scene) = draco_like_scene(20_000, 1);
    let settings = draco_like_settings();
    let (model, plan) = plan_waypoints(&samples, &oracle, &scene, &settings).unwrap();
    let cells: Vec<Vec<i64>> = plan.waypoints.iter().map(|w| w.cell.clone()).collect();
    eprintln!(
        "draco-like: {} nodes, {} obstacle nodes, {} deterministic, status {:?}, {} waypoints {:?}, value {}, timings {:?}",
        model.n_nodes(),
        model.nodes.iter().filter(|n| n.obstacle).count(),
        model.nodes.iter().filter(|n| n.deterministic).count(),
        plan.status,
        plan.waypoints.len(),
        cells,
        plan.initial_value,
        plan.timings
    );
    assert!(
        (30..=50).contains(&model.n_nodes()),
        "{} nodes",
        model.n_nodes()
    );
    assert_eq!(model.n_actions(), 8);
    check_rows(&model);
    assert_eq!(plan.status, PlanStatus::Reached);
    check_path(&model, &plan);
    let (s, g) = (model.start_node.unwrap(), model.goal_node.unwrap());
    // The obstacles are in the way: the straight shortest path crosses one.
    let blind = astar(&model, s, g, false).unwrap();
    assert!(blind.iter().any(|&n| model.nodes[n].obstacle));
    assert!(plan.waypoints.len() >= astar(&model, s, g, true).unwrap().len());
    assert!(plan.initial_value.is_finite() && plan.initial_value > 0.0);
    // QMDP, the upper bound, finds a path too.
    let q = WaypointSettings {
        solver: WaypointSolver::Qmdp,
        ..settings
    };
    let qp = algorithms::waypoints::plan(&model, &q).unwrap();
    assert_eq!(qp.status, PlanStatus::Reached);
    check_path(&model, &qp);
    assert!(qp.initial_value >= plan.initial_value - 1e-9);
}

#[test]
fn valkyrie_like_3d_scene_with_26_actions() {
    let (samples, oracle, scene, settings) = valkyrie_like_scene(20_000, 2);
    let (model, plan) = plan_waypoints(&samples, &oracle, &scene, &settings).unwrap();
    eprintln!(
        "valkyrie-like: {} nodes, {} obstacle nodes, status {:?}, {} waypoints, value {}, timings {:?}",
        model.n_nodes(),
        model.nodes.iter().filter(|n| n.obstacle).count(),
        plan.status,
        plan.waypoints.len(),
        plan.initial_value,
        plan.timings
    );
    assert_eq!(model.n_actions(), 26);
    check_rows(&model);
    assert!(model.nodes.iter().any(|n| n.obstacle));
    assert_eq!(plan.status, PlanStatus::Reached);
    check_path(&model, &plan);
    let (s, g) = (model.start_node.unwrap(), model.goal_node.unwrap());
    assert!(plan.waypoints.len() as i64 > model.cell_distance(s, g));
}

#[test]
fn settings_round_trip_and_validation() {
    let s = WaypointSettings::default();
    let json = serde_json::to_string(&s).unwrap();
    let back: WaypointSettings = serde_json::from_str(&json).unwrap();
    assert_eq!(s, back);
    let partial: WaypointSettings =
        serde_json::from_str(r#"{"eps_y": 0.02, "window": {"explicit": {"min": [0, 0], "max": [1, 1]}}, "solver": "qmdp"}"#)
            .unwrap();
    assert_eq!(partial.eps_y, 0.02);
    assert_eq!(partial.solver, WaypointSolver::Qmdp);
    assert!(serde_json::from_str::<WaypointSettings>(r#"{"eps": 0.02}"#).is_err());
    for bad in [
        WaypointSettings {
            eps_y: 0.0,
            ..s.clone()
        },
        WaypointSettings {
            discount: 1.5,
            ..s.clone()
        },
        WaypointSettings {
            horizon: 0,
            ..s.clone()
        },
        WaypointSettings {
            min_success: 0.0,
            ..s.clone()
        },
        WaypointSettings {
            deterministic_ratio: 2.0,
            ..s.clone()
        },
    ] {
        assert!(bad.validate().is_err());
    }
    s.validate().unwrap();
}

/// How the Draco-like result depends on `eps_y` and the discount (prints a table; run with
/// `--ignored --nocapture`).
#[test]
#[ignore]
fn sweep_eps_and_discount() {
    let (samples, oracle, scene) = draco_like_scene(20_000, 1);
    for eps in [0.01, 0.0125, 0.015, 0.02] {
        for discount in [0.9, 0.95, 0.99] {
            let settings = WaypointSettings {
                eps_y: eps,
                discount,
                ..draco_like_settings()
            };
            let (m, p) = plan_waypoints(&samples, &oracle, &scene, &settings).unwrap();
            let free = match (m.start_node, m.goal_node) {
                (Some(s), Some(g)) => astar(&m, s, g, true).map(|p| p.len()),
                _ => None,
            };
            println!(
                "eps {eps:.4} beta {discount:.2}: {:3} nodes, A* free path {free:?}, {:?}, {:2} waypoints, value {:8.3}, build {:.4} s, solve {:.4} s",
                m.n_nodes(),
                p.status,
                p.waypoints.len(),
                p.initial_value,
                p.timings.build_seconds,
                p.timings.solve_seconds
            );
        }
    }
}

#[test]
fn plans_are_deterministic_for_a_seed() {
    let (samples, oracle, scene) = draco_like_scene(5_000, 3);
    let settings = WaypointSettings {
        seed: 11,
        ..draco_like_settings()
    };
    let (m1, p1) = plan_waypoints(&samples, &oracle, &scene, &settings).unwrap();
    let (_, p2) = plan_waypoints(&samples, &oracle, &scene, &settings).unwrap();
    assert_eq!(p1.waypoints, p2.waypoints);
    assert_eq!(p1.actions, p2.actions);
    assert_eq!(p1.initial_value.to_bits(), p2.initial_value.to_bits());
    check_rows(&m1);
    check_path(&m1, &p1);
}

/// The reach tests run one cell per parallel task: the model (reach fractions, test count and
/// the POMDP's observation table) is the same on one and two threads.
#[test]
fn reach_fractions_do_not_depend_on_the_thread_count() {
    let eps = 0.05;
    let mut samples = vec![];
    for i in 0..4 {
        for j in 0..4 {
            lattice([i, j], eps, 5, &mut samples);
        }
    }
    // A sample-dependent oracle, so that the fractions lie strictly between 0 and 1.
    let oracle = |k: usize, d: &[f64]| (k % 7) as f64 / 7.0 < 0.5 + 0.5 * d[0];
    let scene = WaypointScene {
        start: centre([0, 1], eps),
        goal: centre([3, 2], eps),
        obstacles: vec![],
    };
    let build = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                WaypointModel::build(&samples, &oracle, &scene, &grid_settings(eps, 4, 4)).unwrap()
            })
    };
    let (one, two) = (build(1), build(2));
    assert_eq!(one.reach, two.reach);
    assert_eq!(one.timings.reach_tests, two.timings.reach_tests);
    assert!(one.reach.iter().flatten().any(|&f| f > 0.0 && f < 1.0));
    for a in 0..one.n_actions() {
        for s in 0..one.n_nodes() {
            assert_eq!(
                one.pomdp.observation(a, s, OBS_ARRIVED),
                two.pomdp.observation(a, s, OBS_ARRIVED)
            );
        }
    }
}
