//! The SRS hot path allocates nothing per sample, projection iteration or QP: the allocations
//! of a run grow with the number of samples only through the kept states (and their outputs)
//! and the per-chunk summaries, counted here with a counting global allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use algorithms::srs::{run_srs, SrsSettings};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: every call is forwarded unchanged to `System`.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn only_kept_samples_allocate() {
    let (model, contacts) = fixtures::draco::scene();
    let problem = fixtures::draco::srs_problem(&model, &contacts);
    // The paper's settings (most samples kept), then a projection cut short (most rejected):
    // doubling the samples may add allocations only for the extra kept states.
    for max_iterations in [100, 2] {
        let mut counts = Vec::new();
        for samples in [4096, 8192] {
            let settings = SrsSettings {
                samples,
                max_iterations,
                ..Default::default()
            };
            let before = ALLOCATIONS.load(Ordering::Relaxed);
            let r = run_srs(&problem, &settings, 3).unwrap();
            let allocations = ALLOCATIONS.load(Ordering::Relaxed) - before;
            println!(
                "max_iterations {max_iterations}, {samples} samples: {} kept, {allocations} \
                 allocations",
                r.states.len()
            );
            counts.push((r.states.len() as u64, allocations));
        }
        let (extra_kept, extra_allocations) =
            (counts[1].0 - counts[0].0, counts[1].1 - counts[0].1);
        // A kept sample costs its state, its output and amortised growth of the result vectors;
        // a chunk its summary (two histograms per coordinate) and a worker.
        let extra_chunks = 4096 / SrsSettings::default().chunk_size as u64;
        assert!(
            extra_allocations <= 5 * extra_kept + 64 * extra_chunks,
            "max_iterations {max_iterations}: {extra_allocations} more allocations for \
             {extra_kept} more kept samples of 4096 more"
        );
    }
}
