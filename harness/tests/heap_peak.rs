//! The counting allocator's peak heap stays exact when threads allocate at once (the peak is
//! updated by compare-and-swap only when a thread sees a new high-water mark; before that fix
//! every allocation fought over the peak, which cost the 10^6-sample SRS about 30 % of its wall
//! time under `ctbench run`).

use std::sync::{Arc, Barrier};

use harness::measure::{CountingAllocator, Meter};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

const MIB: usize = 1 << 20;

#[test]
fn peak_heap_counts_simultaneous_allocations_of_two_threads() {
    let meter = Meter::start(true);
    let barrier = Arc::new(Barrier::new(2));
    let threads: Vec<_> = (0..2)
        .map(|i| {
            let barrier = Arc::clone(&barrier);
            std::thread::spawn(move || {
                // Many small allocations first (the contended path), then one large block
                // that both threads hold at the same time.
                for _ in 0..20_000 {
                    std::hint::black_box(vec![0u8; 64]);
                }
                let block = vec![i as u8; 8 * MIB];
                barrier.wait();
                std::hint::black_box(&block);
                barrier.wait();
            })
        })
        .collect();
    for t in threads {
        t.join().unwrap();
    }
    let peak = meter
        .stop()
        .peak_heap_bytes
        .expect("measured with one run executing");
    let peak = peak as usize;
    assert!(
        peak >= 16 * MIB,
        "peak {peak} below the 16 MiB held at once"
    );
    assert!(
        peak < 17 * MIB,
        "peak {peak} far above the 16 MiB held at once"
    );
}
