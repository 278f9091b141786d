//! The hot path allocates nothing: after a warm-up, `Pipeline::push` with an
//! output Vec that has enough capacity makes no heap allocation, also
//! through a box turned by hand in the measured phase (the classical
//! estimator's snapshot and turn of its statistics, `box_turn`) and a 10 s
//! gap in the data before it (the fresh statistics it starts,
//! `classical.gap_restart_s`).
//!
//! The counting global allocator is in `support/counting_alloc.rs`.

use std::path::Path;
use std::sync::atomic::Ordering;

use mountnet_core::mcap_io::read_drive_mcap;
use mountnet_core::message::YawEstimate;
use mountnet_core::pipeline::{Pipeline, PipelineConfig};

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::{ALLOCS, ARMED, BYTES, REALLOCS};

#[test]
fn pipeline_push_is_allocation_free_after_warm_up() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../recordings/kitti_2011_10_03_drive_0047.mcap");
    let mut samples = read_drive_mcap(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).samples;
    let t0 = samples[0].t_ns;
    // The box is turned by +60° in 1 s at 50 s, and the gyro sees it.
    assert!(mountnet_core::convention::rotate_samples_with_turn(&mut samples, 0.0, 60.0, t0 + 50_000_000_000, 1.0));
    // Nothing is logged from 25 s to 35 s.
    samples.retain(|s| !(25_000_000_000..35_000_000_000).contains(&(s.t_ns - t0)));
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
    // The box turn was followed: the estimate moved by the turn.
    let yaw_at = |t_s: u64| out.iter().rev().find(|e| e.t_ns <= t0 + t_s * 1_000_000_000 && e.yaw_rad.is_finite()).map(|e| (e.yaw_rad as f64).to_degrees()).expect("an estimate");
    let moved = (yaw_at(80) - yaw_at(49) + 540.0).rem_euclid(360.0) - 180.0;
    assert!((moved - 60.0).abs() < 5.0, "the estimate moved by {moved:.1}° over the box turn of 60°");
    assert_eq!((allocs, reallocs), (0, 0), "Pipeline::push allocated on the hot path ({bytes} bytes)");
}
