//! The offline `mountnet estimate` chain over a whole real drive:
//! preprocess → 5 s / 0.5 s windows → classical estimator → smoother.
//!
//! - `estimate/kitti_0047_pipeline_run`: `Pipeline::new` + `Pipeline::run`
//!   over the drive's samples in memory, exactly what `mountnet estimate`
//!   does after loading the file. Throughput is in raw input samples; the
//!   time per iteration is the time per drive, so
//!   × real time = drive duration (printed at start) / time per iteration.
//! - `estimate/kitti_0047_pipeline_push`: the same chain through
//!   `Pipeline::push` with the output Vec reserved once and cleared (the
//!   allocation-free hot path of a live process).
//! - `estimate/kitti_0047_read_mcap`: reading the MCAP file itself (for the
//!   command's end-to-end time: read + run).
//! - `infer_smoother/kitti_0047`: `InferStage` (windower + motion test +
//!   classical estimator) and `Smoother` alone, over the drive's levelled
//!   20 Hz stream computed beforehand. Throughput is in 0.5 s steps, so
//!   1 / (elements/s) is the time per step. `…_no_bias_learner`: the same
//!   with the yaw-rate bias learner off (`motion.yaw_bias_*_s = 0`);
//!   `…_no_levelling_error_fit`: with the kinematic fit's levelling-error
//!   force off (`classical.kinematic_tilt_ridge_s = 0`).
//!
//! Run: `cargo bench -p mountnet-core --bench estimate`.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use mountnet_core::mcap_io::read_drive_mcap;
use mountnet_core::message::{ImuSample, LevelSample, RawYaw, YawEstimate};
use mountnet_core::pipeline::{make_estimator, InferStage, Pipeline, PipelineConfig, Stage};
use mountnet_core::preprocess::Preprocessor;
use mountnet_core::smoother::Smoother;

const DRIVE: &str = "kitti_2011_10_03_drive_0047.mcap";

fn drive_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../recordings").join(DRIVE)
}

fn run_pipeline(cfg: &PipelineConfig, samples: &[ImuSample]) -> Vec<YawEstimate> {
    let mut p = Pipeline::new(cfg).expect("pipeline");
    p.run(black_box(samples))
}

fn push_pipeline(cfg: &PipelineConfig, samples: &[ImuSample], out: &mut Vec<YawEstimate>) -> usize {
    let mut p = Pipeline::new(cfg).expect("pipeline");
    out.clear();
    for s in samples {
        p.push(black_box(s), out);
    }
    black_box(out.len())
}

fn run_infer_smoother(cfg: &PipelineConfig, level: &[LevelSample], raw: &mut Vec<RawYaw>, out: &mut Vec<YawEstimate>) -> usize {
    let mut infer = InferStage::new(make_estimator(cfg).expect("estimator"), cfg.motion);
    let mut smoother = Smoother::new(cfg.smoother_config());
    out.clear();
    for l in level {
        raw.clear();
        infer.push(black_box(l), raw);
        for r in raw.iter() {
            smoother.push(r, out);
        }
    }
    black_box(out.len())
}

fn bench(c: &mut Criterion) {
    let path = drive_path();
    let drive = read_drive_mcap(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let samples = drive.samples;
    let duration_s = (samples.last().unwrap().t_ns - samples[0].t_ns) as f64 * 1e-9;
    let cfg = PipelineConfig::default();

    // The levelled stream, for the InferStage + Smoother bench.
    let mut level = Vec::with_capacity((duration_s * 20.0) as usize + 64);
    let mut pre = Preprocessor::new(cfg.preprocess);
    for s in &samples {
        pre.push(s, &mut level);
    }
    let mut raw = Vec::with_capacity(8);
    let mut out = Vec::with_capacity(samples.len() / 10 + 64);
    let steps = run_infer_smoother(&cfg, &level, &mut raw, &mut out);

    // A quick own timing (not criterion's statistics) so × real time is printed directly.
    let _ = run_pipeline(&cfg, &samples);
    let mut times: Vec<f64> = (0..20)
        .map(|_| {
            let t = Instant::now();
            black_box(run_pipeline(&cfg, &samples));
            t.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    let med = times[times.len() / 2];
    eprintln!(
        "estimate: {DRIVE}: {} samples, {duration_s:.2} s of drive, {} levelled samples, {steps} steps; \
         quick check: median {:.3} ms per drive = {:.0}× real time (criterion's numbers below: × real time = {duration_s:.2} s / time)",
        samples.len(),
        level.len(),
        med * 1e3,
        duration_s / med
    );

    let mut g = c.benchmark_group("estimate");
    g.throughput(Throughput::Elements(samples.len() as u64));
    g.bench_function("kitti_0047_pipeline_run", |b| b.iter(|| run_pipeline(&cfg, &samples)));
    g.bench_function("kitti_0047_pipeline_push", |b| b.iter(|| push_pipeline(&cfg, &samples, &mut out)));
    g.bench_function("kitti_0047_read_mcap", |b| b.iter(|| read_drive_mcap(black_box(&path)).unwrap().samples.len()));
    g.finish();

    let mut g = c.benchmark_group("infer_smoother");
    g.throughput(Throughput::Elements(steps as u64));
    g.bench_function("kitti_0047", |b| b.iter(|| run_infer_smoother(&cfg, &level, &mut raw, &mut out)));
    // The same without the yaw-rate bias learner (its histogram and the window copy).
    let mut no_bias = cfg.clone();
    (no_bias.motion.yaw_bias_memory_s, no_bias.motion.yaw_bias_mode_s) = (0.0, 0.0);
    g.bench_function("kitti_0047_no_bias_learner", |b| b.iter(|| run_infer_smoother(&no_bias, &level, &mut raw, &mut out)));
    // The same without the kinematic fit's levelling-error force (stop 21).
    let mut no_tilt = cfg.clone();
    no_tilt.classical.kinematic_tilt_ridge_s = 0.0;
    g.bench_function("kitti_0047_no_levelling_error_fit", |b| b.iter(|| run_infer_smoother(&no_tilt, &level, &mut raw, &mut out)));
    // The same without the pull-away from rest (stop 24).
    let mut no_pull = cfg.clone();
    no_pull.classical.pull_away_s = 0.0;
    g.bench_function("kitti_0047_no_pull_away", |b| b.iter(|| run_infer_smoother(&no_pull, &level, &mut raw, &mut out)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
