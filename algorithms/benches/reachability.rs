//! Reachability benchmarks (Section 6): one Draco segment of 50 steps at dt = 0.001 in
//! boundary mode with at most 1e5 propagations per step (issues 10 and 27's goal: <= 1 s on 2
//! cores with the feasible sampler; the paper's average was 21.1 s), the same with the Gaussian
//! sampler (the default spread, 1 x the limits) side by side, the segment in RandUP mode with
//! 1e5 particles, and
//! the per-step cost at the paper's N_u = 1e5 inputs per boundary state (a few steps only).

use std::hint::black_box;
use std::time::Duration;

use algorithms::reachability::{propagate, InputSampler, Mode, ReachabilitySettings};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn bench_segment(c: &mut Criterion) {
    let reach = fixtures::draco::reach();
    let p = reach.problem();
    let x0 = &reach.x0;
    let base = fixtures::draco::paper_segment_settings();
    let mut g = c.benchmark_group("reachability_draco_segment");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(20));
    for (mode, sampler) in [
        (Mode::Boundary, InputSampler::Feasible),
        (Mode::Boundary, InputSampler::Gaussian),
        (Mode::Randup, InputSampler::Feasible),
    ] {
        let s = ReachabilitySettings {
            mode,
            input_sampler: sampler,
            ..base.clone()
        };
        let name = format!("{}_{}", mode.name(), sampler.name());
        g.throughput(Throughput::Elements(50 * 100_000));
        g.bench_with_input(BenchmarkId::from_parameter(name), &s, |b, s| {
            b.iter(|| {
                black_box(
                    propagate(&p, std::slice::from_ref(x0), s, 1, None)
                        .unwrap()
                        .stats,
                )
            })
        });
    }
    g.finish();
    // The paper's N_u = 1e5 inputs for every boundary state, no cap: 3 steps.
    let mut g = c.benchmark_group("reachability_draco_paper_nu");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(30));
    let s = ReachabilitySettings {
        steps: 3,
        max_propagations_per_step: 0,
        ..base
    };
    g.bench_function("boundary_3_steps_nu_1e5", |b| {
        b.iter(|| {
            black_box(
                propagate(&p, std::slice::from_ref(x0), &s, 1, None)
                    .unwrap()
                    .stats,
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench_segment);
criterion_main!(benches);
