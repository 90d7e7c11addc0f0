//! Measurement of a stage: wall time, process CPU time, peak heap bytes and peak RSS.
//!
//! - **Peak heap** comes from [`CountingAllocator`], the binary's global allocator: it wraps the
//!   system allocator and keeps the live byte count and its high-water mark in atomics, so it is
//!   exact across rayon threads. A stage's peak is the high-water mark above the live bytes at
//!   its start. Runs executing concurrently (`--jobs > 1`) share the counters, so the runner
//!   records the peak only when one run executes at a time.
//! - **RSS high-water** (`VmHWM` of `/proc/self/status`, reset through `/proc/self/clear_refs`)
//!   is a cross-check that includes memory the allocator does not see (stacks, mapped files).
//! - **CPU time** is `CLOCK_PROCESS_CPUTIME_ID`: all threads of the process.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
static ENABLED: AtomicBool = AtomicBool::new(true);

/// The system allocator, counting live and peak heap bytes.
pub struct CountingAllocator;

impl CountingAllocator {
    #[inline(always)]
    fn grow(size: usize) {
        if ENABLED.load(Ordering::Relaxed) {
            let live = LIVE.fetch_add(size, Ordering::Relaxed) + size;
            // A plain load first: the read-modify-write (a compare-and-swap loop that two
            // threads fight over) is needed only for a new high-water mark.
            if live > PEAK.load(Ordering::Relaxed) {
                PEAK.fetch_max(live, Ordering::Relaxed);
            }
        }
    }

    #[inline(always)]
    fn shrink(size: usize) {
        if ENABLED.load(Ordering::Relaxed) {
            LIVE.fetch_sub(size, Ordering::Relaxed);
        }
    }
}

// SAFETY: every call is forwarded unchanged to `System`; the counters only observe sizes.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            Self::grow(layout.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            Self::grow(layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        Self::shrink(layout.size());
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            if new_size > layout.size() {
                Self::grow(new_size - layout.size());
            } else {
                Self::shrink(layout.size() - new_size);
            }
        }
        p
    }
}

/// Turns heap counting off (to measure its overhead) or on. Counting must not be turned back
/// on while memory allocated without it is still live, or the live count underflows: switch
/// it once, at start-up.
pub fn set_heap_tracking(on: bool) {
    ENABLED.store(on, Ordering::Relaxed);
}

pub fn heap_tracking() -> bool {
    ENABLED.load(Ordering::Relaxed)
}

/// Process CPU time in seconds (all threads).
pub fn process_cpu_seconds() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid clock id and a valid out-pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Resets the kernel's RSS high-water mark (Linux); false where that is not possible.
fn reset_rss_peak() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// The RSS high-water mark in bytes (Linux `VmHWM`).
fn rss_peak_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// What a stage cost.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measurement {
    pub wall_s: f64,
    pub cpu_s: f64,
    /// Heap high-water mark above the live bytes at the start; `None` when not measured.
    pub peak_heap_bytes: Option<u64>,
    pub rss_hwm_bytes: Option<u64>,
}

/// Measures one stage. `exclusive` says whether this run is the only one executing, which
/// the process-wide memory counters need.
pub struct Meter {
    start: Instant,
    cpu_start: f64,
    heap_base: usize,
    exclusive: bool,
    rss_reset: bool,
}

impl Meter {
    pub fn start(exclusive: bool) -> Meter {
        let heap_base = LIVE.load(Ordering::Relaxed);
        PEAK.store(heap_base, Ordering::Relaxed);
        let rss_reset = exclusive && reset_rss_peak();
        Meter {
            start: Instant::now(),
            cpu_start: process_cpu_seconds(),
            heap_base,
            exclusive,
            rss_reset,
        }
    }

    pub fn stop(self) -> Measurement {
        let wall_s = self.start.elapsed().as_secs_f64();
        let cpu_s = process_cpu_seconds() - self.cpu_start;
        let peak = PEAK.load(Ordering::Relaxed);
        Measurement {
            wall_s,
            cpu_s,
            peak_heap_bytes: (self.exclusive && heap_tracking())
                .then(|| peak.saturating_sub(self.heap_base) as u64),
            rss_hwm_bytes: if self.rss_reset {
                rss_peak_bytes()
            } else {
                None
            },
        }
    }
}
