//! One Draco segment (50 intervals, dt = 0.01 s, from the balanced start, body origin 2 cm
//! forward, terminal output box 1 mm): the whole `solve_segment` call (start check, guess,
//! derivative evaluations, solve) with the pure-Rust interior point, and with IPOPT under
//! `--features ipopt`.
//!
//! cargo bench -p algorithms --bench trajopt [--features ipopt]

use std::hint::black_box;

use algorithms::nlp::{InteriorPoint, NlpSolver, NlpStatus};
use algorithms::trajopt::solve_segment;
use criterion::{criterion_group, criterion_main, Criterion};

fn bench(c: &mut Criterion) {
    let seg = fixtures::draco::segment(50);
    let settings = &seg.settings;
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
                    &seg.model,
                    &seg.contacts,
                    &seg.output,
                    &[],
                    &seg.x0,
                    &seg.target,
                    settings,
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
