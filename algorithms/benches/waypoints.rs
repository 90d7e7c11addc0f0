//! The Draco waypoint stage: building the ~40-node 2-D model (including the reach tests) and
//! solving it with PBVI, and QMDP as the baseline. `waypoints_draco` runs on a synthetic
//! Draco-like sample set; `waypoints_draco_srs` on a real Draco SRS (10^5 samples, the main
//! job's `eps_y` and obstacles) with the robot's short-horizon eq. 14 reach test, a fresh oracle
//! (no cached state maps) per iteration: the whole stage as `ctbench run` executes it.

use algorithms::srs::{run_srs, SrsSettings};
use algorithms::waypoints::synthetic::{draco_like_scene, draco_like_settings};
use algorithms::waypoints::{
    plan, Obstacle, ShortHorizonOracle, WaypointModel, WaypointScene, WaypointSettings,
    WaypointSolver,
};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let (samples, oracle, scene) = draco_like_scene(20_000, 1);
    let settings = draco_like_settings();
    let mut group = c.benchmark_group("waypoints_draco");
    group.sample_size(10);
    group.bench_function("build", |b| {
        b.iter(|| WaypointModel::build(black_box(&samples), &oracle, &scene, &settings).unwrap())
    });
    for solver in [WaypointSolver::Pbvi, WaypointSolver::Qmdp] {
        let s = WaypointSettings {
            solver,
            ..settings.clone()
        };
        group.bench_function(format!("build_and_solve_{solver:?}").to_lowercase(), |b| {
            b.iter(|| {
                let m = WaypointModel::build(black_box(&samples), &oracle, &scene, &s).unwrap();
                plan(&m, &s).unwrap()
            })
        });
    }
    group.finish();
}

fn bench_real_srs(c: &mut Criterion) {
    let (model, contacts) = fixtures::draco::scene();
    let problem = fixtures::draco::srs_problem(&model, &contacts);
    let output = problem.output.clone();
    let q_init = fixtures::draco::q_init();
    let srs_settings = SrsSettings {
        samples: 100_000,
        ..SrsSettings::default()
    };
    let srs = run_srs(&problem, &srs_settings, 0).unwrap();
    let flat: Vec<f64> = srs.outputs.iter().flat_map(|y| y.iter().copied()).collect();
    let start = output.eval(&model, &mut robots::Data::new(&model), &q_init);
    let obstacle = |name: &str, min: [f64; 2], max: [f64; 2]| Obstacle::Box {
        name: name.into(),
        min: min.to_vec(),
        max: max.to_vec(),
    };
    let scene = WaypointScene {
        start: start.iter().copied().collect(),
        goal: vec![0.51, 0.52],
        obstacles: vec![
            obstacle("table", [0.40, 0.40], [0.46, 0.46]),
            obstacle("chair", [0.46, 0.33], [0.52, 0.38]),
        ],
    };
    let settings = WaypointSettings {
        eps_y: 0.019,
        ..WaypointSettings::default()
    };
    let mut group = c.benchmark_group("waypoints_draco_srs");
    group.sample_size(10);
    group.bench_function("build_and_solve_pbvi", |b| {
        b.iter(|| {
            let oracle = ShortHorizonOracle::new(&model, &contacts, &output, &srs.states, 0.05);
            let m =
                WaypointModel::build_flat(2, black_box(&flat), &oracle, &scene, &settings).unwrap();
            plan(&m, &settings).unwrap()
        })
    });
    group.finish();
}

criterion_group!(benches, bench, bench_real_srs);
criterion_main!(benches);
