//! The hot path allocates nothing: after a warm-up, `Pipeline::push` with an
//! output Vec that has enough capacity makes no heap allocation.
//!
//! A counting global allocator wraps `System`. Only allocations made on the
//! thread that armed the counter are counted, so the test harness's own
//! threads cannot disturb the count.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use mountnet_core::mcap_io::read_drive_mcap;
use mountnet_core::message::YawEstimate;
use mountnet_core::pipeline::{Pipeline, PipelineConfig};

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);
static REALLOCS: AtomicUsize = AtomicUsize::new(0);
static BYTES: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

fn armed() -> bool {
    ARMED.try_with(|a| a.get()).unwrap_or(false)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if armed() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
            BYTES.fetch_add(layout.size(), Ordering::Relaxed);
        }
        System.alloc(layout)
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if armed() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
            BYTES.fetch_add(layout.size(), Ordering::Relaxed);
        }
        System.alloc_zeroed(layout)
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if armed() {
            REALLOCS.fetch_add(1, Ordering::Relaxed);
            BYTES.fetch_add(new_size, Ordering::Relaxed);
        }
        System.realloc(ptr, layout, new_size)
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn pipeline_push_is_allocation_free_after_warm_up() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../recordings/kitti_2011_10_03_drive_0047.mcap");
    let samples = read_drive_mcap(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).samples;
    let t0 = samples[0].t_ns;
    let split = samples.iter().position(|s| s.t_ns - t0 >= 20_000_000_000).expect("drive shorter than 20 s");
    let (warm, rest) = samples.split_at(split);

    let mut pipeline = Pipeline::new(&PipelineConfig::default()).unwrap();
    let mut out: Vec<YawEstimate> = Vec::with_capacity(samples.len());
    for s in warm {
        pipeline.push(s, &mut out);
    }
    let warm_out = out.len();
    out.clear();

    // The counter itself works: one armed allocation is seen, then reset.
    ARMED.with(|a| a.set(true));
    let probe: Vec<u64> = std::hint::black_box(Vec::with_capacity(16));
    ARMED.with(|a| a.set(false));
    drop(probe);
    assert_eq!(ALLOCS.swap(0, Ordering::Relaxed), 1, "the counting allocator missed a probe allocation");
    REALLOCS.store(0, Ordering::Relaxed);
    BYTES.store(0, Ordering::Relaxed);

    ARMED.with(|a| a.set(true));
    for s in rest {
        pipeline.push(s, &mut out);
    }
    ARMED.with(|a| a.set(false));
    let (allocs, reallocs, bytes) = (ALLOCS.load(Ordering::Relaxed), REALLOCS.load(Ordering::Relaxed), BYTES.load(Ordering::Relaxed));

    eprintln!(
        "warm-up: {} samples → {warm_out} estimates; measured: {} samples → {} estimates; allocations {allocs}, reallocations {reallocs}, {bytes} bytes",
        warm.len(),
        rest.len(),
        out.len()
    );
    // The measured phase must do real work (windows, estimates, smoothing).
    assert!(out.len() > 100, "only {} estimates in the measured phase", out.len());
    assert!(out.iter().any(|e| e.yaw_rad.is_finite()), "no finite estimate in the measured phase");
    assert_eq!((allocs, reallocs), (0, 0), "Pipeline::push allocated on the hot path ({bytes} bytes)");
}
