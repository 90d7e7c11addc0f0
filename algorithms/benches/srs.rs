//! SRS benchmarks: Goldfarb-Idnani against Clarabel on Draco's eq. 11 and eq. 14 QPs, and the
//! Draco SRS throughput.

use std::hint::black_box;
use std::time::Duration;

use algorithms::qp::{
    ClarabelQp, ClarabelQpSettings, GoldfarbIdnani, GoldfarbIdnaniSettings, QpSolution, QpSolver,
};
use algorithms::srs::{run_srs, SrsSettings};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

use fixtures::draco::{scene as draco, srs_problem as draco_problem, srs_qps as draco_srs_qps};

fn bench_qps(c: &mut Criterion) {
    let (eq11, eq14) = draco_srs_qps(64);
    for (name, set) in [("eq11", &eq11), ("eq14", &eq14)] {
        let mut g = c.benchmark_group(format!("srs_qp_{name}"));
        g.throughput(Throughput::Elements(set.len() as u64));
        g.measurement_time(Duration::from_secs(3));
        let (n, m_eq, m_in) = set[0].dims();
        let mut gi = GoldfarbIdnani::with_dims(GoldfarbIdnaniSettings::default(), n, m_eq, m_in);
        let mut sol = QpSolution::with_dims(n, m_eq, m_in);
        g.bench_function("goldfarb_idnani", |b| {
            b.iter(|| {
                for qp in set.iter() {
                    gi.solve_into(black_box(qp), &mut sol).unwrap();
                    black_box(&sol.x);
                }
            })
        });
        let mut clarabel = ClarabelQp::new(ClarabelQpSettings::default());
        g.sample_size(10);
        g.bench_function("clarabel", |b| {
            b.iter(|| {
                for qp in set.iter() {
                    black_box(clarabel.solve(black_box(qp)).unwrap());
                }
            })
        });
        g.finish();
    }
}

fn bench_srs(c: &mut Criterion) {
    let (model, contacts) = draco();
    let p = draco_problem(&model, &contacts);
    let mut g = c.benchmark_group("srs_draco");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(10));
    for samples in [10_000usize, 100_000] {
        let s = SrsSettings {
            samples,
            ..Default::default()
        };
        g.throughput(Throughput::Elements(samples as u64));
        g.bench_with_input(BenchmarkId::from_parameter(samples), &s, |b, s| {
            b.iter(|| black_box(run_srs(&p, s, 7).unwrap().counts))
        });
    }
    g.finish();
}

criterion_group!(benches, bench_qps, bench_srs);
criterion_main!(benches);
