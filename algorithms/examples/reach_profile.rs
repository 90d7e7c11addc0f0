//! Where a reachability propagation spends its time (issue 27): one Draco run from the
//! balanced start (`fixtures::draco::reach`), timed per step, for either sampler and mode.
//!
//! ```text
//! cargo run --release -p algorithms --example reach_profile -- \
//!     [--scene fig6|segment] [--sampler feasible|gaussian] [--mode boundary|randup] \
//!     [--steps N] [--cap PROPAGATIONS_PER_STEP] [--threads 2] [--repeats 3] [--seed 1]
//! ```
//!
//! `fig6`: `experiments/draco_fig6.yaml`'s settings (20 steps of 0.01 s, 1e5 propagations per
//! step); `segment`: the paper-sized segment of `benches/reachability.rs` (50 steps of 1 ms,
//! 1e5 propagations per step); `--cap 20000 --steps 30` is near the main job's first segment
//! (about 130 inputs per boundary state). Prints per repeat the wall seconds, the propagations, the
//! infeasible share, the nanoseconds per propagation and a fingerprint of the recorded
//! outputs (their sum: compare two builds' sets); run it under `perf record` for where.

use std::time::Instant;

use algorithms::reachability::{propagate, InputSampler, Mode};
use common::arg;

mod common;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene: String = arg(&args, "--scene", "fig6".to_string());
    let sampler = match arg(&args, "--sampler", "feasible".to_string()).as_str() {
        "gaussian" => InputSampler::Gaussian,
        "feasible" => InputSampler::Feasible,
        other => panic!("--sampler: feasible or gaussian, not {other}"),
    };
    let mode = match arg(&args, "--mode", "boundary".to_string()).as_str() {
        "boundary" => Mode::Boundary,
        "randup" => Mode::Randup,
        other => panic!("--mode: boundary or randup, not {other}"),
    };
    let threads: usize = arg(&args, "--threads", 2);
    let repeats: usize = arg(&args, "--repeats", 3);
    let seed: u64 = arg(&args, "--seed", 1);
    let reach = fixtures::draco::reach();
    let mut s = match scene.as_str() {
        "fig6" => fixtures::draco::fig6_settings(100_000, 20),
        "segment" => fixtures::draco::paper_segment_settings(),
        other => panic!("--scene: fig6 or segment, not {other}"),
    };
    s.steps = arg(&args, "--steps", s.steps);
    s.max_propagations_per_step = arg(&args, "--cap", s.max_propagations_per_step);
    s.input_sampler = sampler;
    s.mode = mode;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    for r in 0..repeats {
        let t0 = Instant::now();
        let res = pool
            .install(|| {
                propagate(
                    &reach.problem(),
                    std::slice::from_ref(&reach.x0),
                    &s,
                    seed,
                    None,
                )
            })
            .expect("propagate");
        let wall = t0.elapsed().as_secs_f64();
        let props: u64 = res.stats.iter().map(|st| st.propagations).sum();
        let infeasible: u64 = res.stats.iter().map(|st| st.infeasible).sum();
        let states: usize = res.stats.iter().map(|st| st.propagated_from).sum();
        // A fingerprint of the recorded outputs: equal between two builds when the sets are.
        let fingerprint: f64 = res.reached.outputs.iter().sum();
        println!(
            "repeat {r}: {wall:.3} s, {props} propagations from {states} states, infeasible {:.3}, \
             {:.0} ns/propagation, status {}, outputs {} sum {fingerprint:.15e}",
            infeasible as f64 / props.max(1) as f64,
            1e9 * wall / props.max(1) as f64,
            res.status.name(),
            res.reached.len()
        );
    }
}
