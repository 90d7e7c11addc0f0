//! Where the Draco SRS spends its time, and whether two builds give the same result (issue 23):
//! `run_srs` on the gate's scene (`fixtures::draco::Srs`, the paper's distribution, default
//! settings: holdability on) with a chosen sample count and thread count.
//!
//! ```text
//! cargo run --release -p algorithms --example srs_profile -- \
//!     [--samples 100000] [--threads 2] [--repeats 1] [--seed 7] [--holdability true]
//! ```
//!
//! Prints per repeat the wall seconds, every counter, the projection iterations and a
//! fingerprint of the kept states and outputs (a hash of their bits: equal fingerprints mean
//! bit-identical results); run it under `valgrind --tool=callgrind` (one thread) for where.

use std::hash::{Hash, Hasher};
use std::time::Instant;

use algorithms::srs::{run_srs, SrsSettings};
use common::arg;

mod common;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let samples: usize = arg(&args, "--samples", 100_000);
    let threads: usize = arg(&args, "--threads", 2);
    let repeats: usize = arg(&args, "--repeats", 1);
    let seed: u64 = arg(&args, "--seed", 7);
    let holdability: bool = arg(&args, "--holdability", true);
    let srs = fixtures::draco::Srs::new();
    let settings = SrsSettings {
        samples,
        holdability,
        ..Default::default()
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a rayon pool");
    for repeat in 0..repeats {
        let start = Instant::now();
        let result = pool
            .install(|| run_srs(&srs.problem(), &settings, seed))
            .expect("a valid SRS run");
        let wall = start.elapsed().as_secs_f64();
        let mut hash = std::collections::hash_map::DefaultHasher::new();
        for v in result.states.iter().chain(&result.outputs) {
            for x in v.iter() {
                x.to_bits().hash(&mut hash);
            }
        }
        result.holdable.hash(&mut hash);
        result.sample_indices.hash(&mut hash);
        println!(
            "repeat {repeat}: {wall:.3} s wall, {samples} samples, {threads} threads\n  {:?}\n  \
             iterations {:?}\n  fingerprint {:016x}",
            result.counts,
            result.iterations,
            hash.finish()
        );
    }
}
