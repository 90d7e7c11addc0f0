//! Goldfarb-Idnani against Clarabel on random feasible QPs of the paper's sizes.
//!
//! Each benchmark cycles through a pool of 64 problems, so each figure is the mean time of one
//! solve:
//! - `gi_cold`: a different `H` every solve (the Cholesky factorisation is included);
//! - `gi_cold_same_h`: one `H` for the whole pool, with different `f` and `b` (SRS or
//!   reachability within one state: the factorisation is reused);
//! - `gi_warm`: a different `H` every solve, warm-started from the active set of a neighbouring
//!   problem (the same one with `f` perturbed by 1 %);
//! - `clarabel`: Clarabel with its default tolerances (1e-8).

use algorithms::qp::{ClarabelQp, GoldfarbIdnani, QpProblem, QpSolution, QpSolver, QpStatus};
use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::hint::black_box;
use std::time::Duration;

use fixtures::qp::{random_h, random_problem};

const POOL: usize = 64;

fn bench_size(c: &mut Criterion, n: usize, m_eq: usize, m_in: usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(0xbe7c_0000 + n as u64);
    let pool: Vec<QpProblem> = (0..POOL)
        .map(|_| {
            let h = random_h(&mut rng, n);
            random_problem(&mut rng, &h, m_eq, m_in)
        })
        .collect();
    let shared_h = random_h(&mut rng, n);
    let same_h: Vec<QpProblem> = (0..POOL)
        .map(|_| random_problem(&mut rng, &shared_h, m_eq, m_in))
        .collect();
    // Warm starts: the active set of the same problem with f perturbed by 1 %.
    let mut gi = GoldfarbIdnani::default();
    let hints: Vec<Vec<usize>> = pool
        .iter()
        .map(|p| {
            let mut q = p.clone();
            let f = p
                .f()
                .map(|v| v * (1.0 + 0.01 * rng.sample::<f64, _>(StandardNormal)));
            q.set_f(f.as_slice()).unwrap();
            gi.solve(&q).unwrap().active_set
        })
        .collect();
    let mut active = 0;
    for p in &pool {
        let s = gi.solve(p).unwrap();
        assert_eq!(s.status, QpStatus::Optimal);
        active += s.active_set.len();
    }
    println!(
        "n = {n}, m_eq = {m_eq}, m_in = {m_in}: {:.1} active inequalities on average",
        active as f64 / POOL as f64
    );

    let mut group = c.benchmark_group(format!("qp_n{n}_meq{m_eq}_min{m_in}"));
    group.sample_size(20);
    group.warm_up_time(Duration::from_millis(500));
    group.measurement_time(Duration::from_secs(2));
    let mut out = QpSolution::with_dims(n, m_eq, m_in);

    let mut i = 0;
    group.bench_function("gi_cold", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            gi.solve_into(black_box(&pool[i]), &mut out).unwrap();
            black_box(out.objective)
        })
    });
    group.bench_function("gi_cold_same_h", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            gi.solve_into(black_box(&same_h[i]), &mut out).unwrap();
            black_box(out.objective)
        })
    });
    group.bench_function("gi_warm", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            gi.solve_warm_into(black_box(&pool[i]), &hints[i], &mut out)
                .unwrap();
            black_box(out.objective)
        })
    });
    let mut cl = ClarabelQp::default();
    group.bench_function("clarabel", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            black_box(cl.solve(black_box(&pool[i])).unwrap().objective)
        })
    });
    group.finish();
}

fn benches(c: &mut Criterion) {
    bench_size(c, 12, 6, 20);
    bench_size(c, 20, 10, 40);
    bench_size(c, 30, 15, 60);
}

criterion_group!(qp, benches);
criterion_main!(qp);
