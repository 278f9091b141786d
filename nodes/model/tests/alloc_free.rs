//! The MountNet hot path allocates nothing: after a warm-up, the whole chain
//! (preprocessing, windows, the default model through its fast forward pass,
//! the classical estimator alongside, evidence fusion) makes no heap
//! allocation per sample. The counting allocator is mountnet-core's.

use std::path::Path;

use mountnet_core::mcap_io::read_drive_mcap;
use mountnet_core::message::YawEstimate;
use mountnet_core::pipeline::{EstimatorKind, Pipeline, PipelineConfig};

#[path = "../../core/tests/support/counting_alloc.rs"]
mod counting_alloc;

#[test]
fn mountnet_pipeline_push_is_allocation_free_after_warm_up() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../recordings/kitti_2011_10_03_drive_0047.mcap");
    let samples = read_drive_mcap(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).samples;
    let t0 = samples[0].t_ns;
    let split = samples.iter().position(|s| s.t_ns - t0 >= 20_000_000_000).expect("drive shorter than 20 s");
    let (warm, rest) = samples.split_at(split);
    let cfg = PipelineConfig { estimator: EstimatorKind::Mountnet, ..PipelineConfig::default() };
    let mut pipeline = Pipeline::with_factory(&cfg, &mountnet_model::make_estimator).unwrap();
    let mut out: Vec<YawEstimate> = Vec::with_capacity(samples.len());
    for s in warm {
        pipeline.push(s, &mut out);
    }
    out.clear();
    // The counter works: one armed allocation is seen.
    let (_, probe, _, _) = counting_alloc::count(|| drop(std::hint::black_box(Vec::<u64>::with_capacity(16))));
    assert_eq!(probe, 1, "the counting allocator missed a probe allocation");
    let ((), allocs, reallocs, bytes) = counting_alloc::count(|| {
        for s in rest {
            pipeline.push(s, &mut out);
        }
    });
    eprintln!("measured: {} samples → {} estimates; allocations {allocs}, reallocations {reallocs}, {bytes} bytes", rest.len(), out.len());
    assert!(out.len() > 100, "only {} estimates in the measured phase", out.len());
    assert!(out.iter().any(|e| e.yaw_rad.is_finite()), "no finite estimate in the measured phase");
    assert_eq!((allocs, reallocs), (0, 0), "the mountnet chain allocated on the hot path ({bytes} bytes)");
}
