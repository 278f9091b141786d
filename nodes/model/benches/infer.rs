//! Inference speed of the shipped models.
//!
//! - `infer/<model>/batch1`: one window through [`MountnetEstimator::infer`]
//!   (features + forward: the fast allocation-free pass for the default
//!   model, candle for the paper's), the same window every call, so nothing
//!   is reused;
//! - `infer/default/batch1_streamed` (p50/p99 only): consecutive windows of a
//!   drive, as the pipeline feeds them, so the fast path reuses the previous
//!   window's first two layers: the per-step cost in the pipeline;
//! - `infer/default/candle_batch1`: the default model through candle;
//! - `infer/<model>/batch256`: 256 windows in one forward (throughput);
//! - `infer/default/features`: the feature computation alone;
//! - `infer/paper_<N>s/batch1` (p50/p99 only): the paper's network on a
//!   longer window of N s (its Fig. 10; fresh weights, the cost does not
//!   depend on them).
//!
//! Run with one thread for the per-core figures:
//! `RAYON_NUM_THREADS=1 cargo bench -p mountnet-model --bench infer`.

use candle_core::{Device, Tensor};
use criterion::{criterion_group, Criterion, Throughput};
use mountnet_core::pipeline::ModelKind;
use mountnet_core::window::{CHANNELS, WINDOW_LEN};
use mountnet_model::arch::Arch;
use mountnet_model::estimator::MountnetEstimator;
use mountnet_model::fast::FastEquiNet;
use mountnet_model::features::{equivariant_input, paper_input, smooth_window, BASIS_ROWS, INV_CHANNELS};
use mountnet_model::weights::{Model, ModelInfo, Net};

fn bench(c: &mut Criterion) {
    for (name, kind) in [("default", ModelKind::Default), ("paper", ModelKind::Paper)] {
        let Ok(model) = mountnet_model::shipped_model(kind) else {
            eprintln!("skipping {name}: no shipped weights in this build");
            continue;
        };
        let mut est = MountnetEstimator::new(model);
        let w = smooth_window(0);
        c.bench_function(&format!("infer/{name}/batch1"), |b| b.iter(|| est.infer(std::hint::black_box(&w)).unwrap()));
        if kind == ModelKind::Default {
            c.bench_function("infer/default/candle_batch1", |b| b.iter(|| est.infer_candle(std::hint::black_box(&w)).unwrap()));
        }

        let n = 256;
        let model = mountnet_model::shipped_model(kind).unwrap();
        let mut g = c.benchmark_group(format!("infer/{name}"));
        g.throughput(Throughput::Elements(n as u64));
        match &model.net {
            Net::Paper(net) => {
                let mut x = vec![0.0f32; n * CHANNELS * WINDOW_LEN];
                for (i, chunk) in x.chunks_mut(CHANNELS * WINDOW_LEN).enumerate() {
                    paper_input(&smooth_window(i), model.info.gyro_scale, chunk);
                }
                let x = Tensor::from_vec(x, (n, CHANNELS, WINDOW_LEN), &Device::Cpu).unwrap();
                g.bench_function("batch256", |b| b.iter(|| net.forward_t(&x, false).unwrap()));
            }
            Net::Equivariant(net) => {
                let mut inv = vec![0.0f32; n * INV_CHANNELS * WINDOW_LEN];
                let mut basis = vec![0.0f32; n * BASIS_ROWS * WINDOW_LEN];
                for i in 0..n {
                    equivariant_input(&smooth_window(i), &mut inv[i * INV_CHANNELS * WINDOW_LEN..(i + 1) * INV_CHANNELS * WINDOW_LEN], &mut basis[i * BASIS_ROWS * WINDOW_LEN..(i + 1) * BASIS_ROWS * WINDOW_LEN]);
                }
                let inv = Tensor::from_vec(inv, (n, INV_CHANNELS, WINDOW_LEN), &Device::Cpu).unwrap();
                let basis = Tensor::from_vec(basis, (n, BASIS_ROWS, WINDOW_LEN), &Device::Cpu).unwrap();
                g.bench_function("batch256", |b| b.iter(|| net.forward_t(&inv, &basis, false).unwrap()));
            }
        }
        g.finish();
        if kind == ModelKind::Default {
            let (mut inv, mut basis) = (vec![0.0f32; INV_CHANNELS * WINDOW_LEN], vec![0.0f32; BASIS_ROWS * WINDOW_LEN]);
            c.bench_function("infer/default/features", |b| b.iter(|| equivariant_input(std::hint::black_box(&w), &mut inv, &mut basis)));
            let mut fast = FastEquiNet::from_model(&model).unwrap();
            c.bench_function("infer/default/fast_forward", |b| b.iter(|| fast.forward(std::hint::black_box(&inv), &basis)));
            c.bench_function("infer/default/fast_forward_baseline", |b| b.iter(|| fast.forward_baseline(std::hint::black_box(&inv), &basis)));
        }
    }
}

/// p50 / p99 of single calls (criterion reports means and confidence
/// intervals; the edge budget is about the tail).
fn percentiles() {
    for (name, kind) in [("default", ModelKind::Default), ("paper", ModelKind::Paper)] {
        let Ok(model) = mountnet_model::shipped_model(kind) else { continue };
        let mut est = MountnetEstimator::new(model);
        let w = smooth_window(3);
        for _ in 0..1000 {
            est.infer(&w).unwrap();
        }
        if kind == ModelKind::Default {
            // Consecutive windows of a drive (each 10 samples on from the
            // last), as the pipeline feeds them: the fast path reuses the
            // previous window's first two layers.
            let ws: Vec<_> = (0..2000).map(|i| smooth_window(10 * i)).collect();
            let mut t: Vec<f64> = (0..20_000)
                .map(|i| {
                    let w = &ws[i % ws.len()];
                    let t0 = std::time::Instant::now();
                    std::hint::black_box(est.infer(std::hint::black_box(w)).unwrap());
                    t0.elapsed().as_secs_f64() * 1e6
                })
                .collect();
            t.sort_by(|a, b| a.total_cmp(b));
            let q = |p: f64| t[((t.len() as f64 * p) as usize).min(t.len() - 1)];
            println!("infer/default/batch1_streamed latency over {} consecutive windows: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs (threads: {})", t.len(), q(0.5), q(0.99), q(1.0), candle_core::utils::get_num_threads());
        }
        let paths: &[(&str, bool)] = if kind == ModelKind::Default { &[("batch1", false), ("candle_batch1", true)] } else { &[("batch1", false)] };
        for &(label, candle) in paths {
            let mut t: Vec<f64> = (0..20_000)
                .map(|_| {
                    let t0 = std::time::Instant::now();
                    let r = if candle { est.infer_candle(std::hint::black_box(&w)) } else { est.infer(std::hint::black_box(&w)) };
                    std::hint::black_box(r.unwrap());
                    t0.elapsed().as_secs_f64() * 1e6
                })
                .collect();
            t.sort_by(|a, b| a.total_cmp(b));
            let q = |p: f64| t[((t.len() as f64 * p) as usize).min(t.len() - 1)];
            println!("infer/{name}/{label} latency over {} calls: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs (threads: {})", t.len(), q(0.5), q(0.99), q(1.0), candle_core::utils::get_num_threads());
        }
    }
    for window_s in [10.0f32, 20.0] {
        let info = ModelInfo { gyro_scale: 10.0, window_s, ..ModelInfo::new(Arch::Paper) };
        let mut est = MountnetEstimator::new(Model::new(info, 1).unwrap());
        let samples: Vec<[f32; CHANNELS]> = (0..(window_s * 20.0) as usize / WINDOW_LEN).flat_map(|i| smooth_window(WINDOW_LEN * i)).collect();
        let mut t: Vec<f64> = (0..5_000)
            .map(|_| {
                let t0 = std::time::Instant::now();
                std::hint::black_box(est.infer_paper(std::hint::black_box(&samples)).unwrap());
                t0.elapsed().as_secs_f64() * 1e6
            })
            .collect();
        t.sort_by(|a, b| a.total_cmp(b));
        let q = |p: f64| t[((t.len() as f64 * p) as usize).min(t.len() - 1)];
        println!("infer/paper_{window_s}s/batch1 latency over {} calls: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs (threads: {})", t.len(), q(0.5), q(0.99), q(1.0), candle_core::utils::get_num_threads());
    }
}

criterion_group!(benches, bench);

fn main() {
    benches();
    percentiles();
    Criterion::default().configure_from_args().final_summary();
}
