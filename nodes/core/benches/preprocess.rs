//! Throughput of the preprocessing stage (input guard → 10 Hz low-pass →
//! 20 Hz resampling → levelling) over a whole real drive.
//!
//! - `preprocess/kitti_0047_100hz`: the bundled KITTI drive as recorded
//!   (100 Hz, 87.3 s).
//! - `preprocess/kitti_0047_500hz`: the same drive synthesised at 500 Hz by
//!   **linear interpolation** between consecutive recorded samples (4 extra
//!   points per recorded interval, at 1/5 steps of the real, jittered
//!   interval; timestamps stay real; no interpolation across an interval
//!   that the preprocessor would treat as a gap or across a non-finite or
//!   backwards sample — those are copied through as they are).
//!
//! - `preprocess/kitti_0047_100hz_no_turn_axis`: the first with the
//!   levelling's turn axis off (`turn_axis_weight_s = 0`), for its cost.
//!
//! Throughput is in input samples (elements/s = raw samples/s). The output
//! Vec is reserved once and cleared every iteration, so the measured hot path
//! does not allocate (the fresh `Preprocessor` per iteration lives on the
//! stack).
//!
//! Run: `cargo bench -p mountnet-core --bench preprocess`.

use std::hint::black_box;
use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use mountnet_core::mcap_io::read_drive_mcap;
use mountnet_core::message::{ImuSample, LevelSample};
use mountnet_core::preprocess::{PreprocessConfig, Preprocessor};

const DRIVE: &str = "kitti_2011_10_03_drive_0047.mcap";

fn load(name: &str) -> Vec<ImuSample> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../recordings").join(name);
    read_drive_mcap(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).samples
}

fn finite(s: &ImuSample) -> bool {
    s.acc.iter().chain(s.gyro.iter()).all(|v| v.is_finite())
}

/// Upsample by `factor` with linear interpolation between consecutive samples.
fn upsample_linear(input: &[ImuSample], factor: u32, max_gap_ns: u64) -> Vec<ImuSample> {
    let mut out = Vec::with_capacity(input.len() * factor as usize);
    let mut seq = 0u64;
    for (i, a) in input.iter().enumerate() {
        out.push(ImuSample { seq, ..*a });
        seq += 1;
        let Some(b) = input.get(i + 1) else { break };
        if b.t_ns <= a.t_ns || b.t_ns - a.t_ns > max_gap_ns || !finite(a) || !finite(b) {
            continue;
        }
        let dt = b.t_ns - a.t_ns;
        for k in 1..factor {
            let f = k as f32 / factor as f32;
            let lerp = |x: f32, y: f32| x + (y - x) * f;
            out.push(ImuSample {
                t_ns: a.t_ns + dt * k as u64 / factor as u64,
                seq,
                acc: [lerp(a.acc[0], b.acc[0]), lerp(a.acc[1], b.acc[1]), lerp(a.acc[2], b.acc[2])],
                gyro: [lerp(a.gyro[0], b.gyro[0]), lerp(a.gyro[1], b.gyro[1]), lerp(a.gyro[2], b.gyro[2])],
                flags: a.flags,
            });
            seq += 1;
        }
    }
    out
}

fn run(samples: &[ImuSample], out: &mut Vec<LevelSample>) -> usize {
    run_with(PreprocessConfig::default(), samples, out)
}

fn run_with(cfg: PreprocessConfig, samples: &[ImuSample], out: &mut Vec<LevelSample>) -> usize {
    let mut p = Preprocessor::new(cfg);
    out.clear();
    for s in samples {
        p.push(black_box(s), out);
    }
    black_box(out.len())
}

fn bench(c: &mut Criterion) {
    let s100 = load(DRIVE);
    let max_gap_ns = (PreprocessConfig::default().max_gap_s * 1e9) as u64;
    let s500 = upsample_linear(&s100, 5, max_gap_ns);
    let dur = |s: &[ImuSample]| (s.last().unwrap().t_ns - s[0].t_ns) as f64 * 1e-9;

    // Output capacity for the whole drive, reserved once.
    let mut out: Vec<LevelSample> = Vec::with_capacity((dur(&s100) * 20.0) as usize + 64);
    let n_out = run(&s100, &mut out);
    let n_out_500 = run(&s500, &mut out);
    eprintln!(
        "preprocess: {DRIVE}: {} samples at 100 Hz, {} at 500 Hz (linear interpolation), {:.2} s; {} / {} levelled 20 Hz samples out",
        s100.len(),
        s500.len(),
        dur(&s100),
        n_out,
        n_out_500
    );

    let mut g = c.benchmark_group("preprocess");
    g.throughput(Throughput::Elements(s100.len() as u64));
    g.bench_function("kitti_0047_100hz", |b| b.iter(|| run(&s100, &mut out)));
    let mut no_turn_axis = PreprocessConfig::default();
    no_turn_axis.level.turn_axis_weight_s = 0.0;
    g.bench_function("kitti_0047_100hz_no_turn_axis", |b| b.iter(|| run_with(no_turn_axis, &s100, &mut out)));
    g.throughput(Throughput::Elements(s500.len() as u64));
    g.bench_function("kitti_0047_500hz", |b| b.iter(|| run(&s500, &mut out)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
