//! One Draco segment (50 intervals, dt = 0.01 s, from the balanced start, body origin 2 cm
//! forward, terminal output box 1 mm): the whole `solve_segment` call (start check, guess,
//! derivative evaluations, solve) with the pure-Rust interior point, and with IPOPT under
//! `--features ipopt`.
//!
//! cargo bench -p algorithms --bench trajopt [--features ipopt]

use std::hint::black_box;

mod common;

use algorithms::nlp::{InteriorPoint, NlpSolver, NlpStatus};
use algorithms::trajopt::{
    balanced_start, solve_segment, BalanceSettings, OutputMap, TrajoptSettings,
};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::DVector;

fn bench(c: &mut Criterion) {
    let (model, contacts) = common::draco();
    let q_init = DVector::from_row_slice(&common::DRACO_Q_INIT);
    let output = OutputMap {
        frame: model.frame_id("body").unwrap(),
        axes: vec![0, 2],
    };
    let q = balanced_start(&model, &contacts, &q_init, &BalanceSettings::default())
        .unwrap()
        .q;
    let mut x0 = DVector::zeros(12);
    x0.rows_mut(0, 6).copy_from(&q);
    let target = output.value(&model, &q) + DVector::from_vec(vec![0.02, 0.0]);
    let settings = TrajoptSettings {
        knots: 50,
        terminal_tolerance: Some(1e-3),
        ..TrajoptSettings::default()
    };
    let mut solvers: Vec<(&str, Box<dyn NlpSolver>)> = vec![(
        "pure_rust",
        Box::new(InteriorPoint::new(settings.nlp.clone()).unwrap()),
    )];
    #[cfg(feature = "ipopt")]
    solvers.push((
        "ipopt",
        Box::new(algorithms::nlp::Ipopt::new(settings.nlp.clone()).unwrap()),
    ));
    let mut group = c.benchmark_group("trajopt_draco_segment_n50");
    group.sample_size(10);
    for (name, solver) in solvers.iter_mut() {
        group.bench_function(*name, |b| {
            b.iter(|| {
                let r = solve_segment(
                    &model,
                    &contacts,
                    &output,
                    &[],
                    &x0,
                    &target,
                    &settings,
                    solver.as_mut(),
                )
                .unwrap();
                assert_eq!(r.status, NlpStatus::Converged);
                black_box(r.cost)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
