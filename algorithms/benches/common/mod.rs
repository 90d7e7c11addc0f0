//! What the benchmarks share beyond the scenes (those are in the `fixtures` crate): a
//! single-threaded rayon pool and a bump allocator for the instruction benches.
// Each benchmark uses only some of these.
#![allow(dead_code)]

pub mod bump;

/// Makes the calling thread the only worker of rayon's global pool (`use_current_thread`), so
/// that parallel loops run inline on it (the instruction benches: see `instructions.rs`).
pub fn single_thread() {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .use_current_thread()
        .build_global()
        .unwrap();
}
