//! Cost of one inference of the default model, for comparing two builds on
//! a noisy machine: the least mean over `BLOCKS` (default 40) blocks of 500
//! calls, for consecutive windows of a drive (streamed) and for the same
//! window every call (full pass). The minimum is what the code costs when
//! nothing else interferes; the criterion bench gives p50 and p99.
//!
//! `cargo run --release -p mountnet-model --example infer_cost`, or under
//! `valgrind --tool=callgrind` (with `BLOCKS=2` and `BLOCKS=4`: the difference
//! is 2000 calls) for instruction counts that do not drift with the machine.

use mountnet_core::pipeline::ModelKind;
use mountnet_model::estimator::MountnetEstimator;
use mountnet_model::features::smooth_window;
fn main() {
    let model = mountnet_model::shipped_model(ModelKind::Default).unwrap();
    let mut est = MountnetEstimator::new(model);
    let ws: Vec<_> = (0..2000).map(|i| smooth_window(10 * i)).collect();
    let w0 = smooth_window(3);
    let (mut bs, mut bf) = (f64::MAX, f64::MAX);
    let blocks: usize = std::env::var("BLOCKS").ok().and_then(|v| v.parse().ok()).unwrap_or(40);
    for _ in 0..blocks {
        let t0 = std::time::Instant::now();
        for w in &ws[..500] {
            std::hint::black_box(est.infer(std::hint::black_box(w)).unwrap());
        }
        bs = bs.min(t0.elapsed().as_secs_f64() * 1e6 / 500.0);
        let t0 = std::time::Instant::now();
        for _ in 0..500 {
            std::hint::black_box(est.infer(std::hint::black_box(&w0)).unwrap());
        }
        bf = bf.min(t0.elapsed().as_secs_f64() * 1e6 / 500.0);
    }
    println!("least mean of {blocks} blocks of 500 calls: streamed {bs:.2} µs, full pass {bf:.2} µs");
}
