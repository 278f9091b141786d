//! Training: Adam (AdamW without weight decay by default), seeded batches,
//! a fresh full-circle rotation per window per epoch, checkpoints every
//! epoch, `resume`, early stopping on the validation loss.
//!
//! - The paper's model learns one window at a time: loss 1−cos on the
//!   (cos, sin) head plus 1−cos of the scalar head (or MSE on both).
//! - The equivariant model learns *fusion*: an item is `fused` consecutive
//!   windows 0.5 s apart under one mounting, and the loss is the von Mises
//!   negative log-likelihood of the truth under the prefix sums of its
//!   evidence vectors (1, 2, 4, … windows), so a window's evidence length
//!   learns to say how much it knows (1−cos alone is blind to the length
//!   and trained unstably here).

use std::path::Path;
use std::time::Instant;

use candle_core::{Device, Tensor, D};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::arch::Arch;
use crate::dataset::{AugmentConfig, Track};
use crate::features::{equivariant_input, paper_input, rotate_window, BASIS_ROWS, INV_CHANNELS};
use crate::weights::{Model, ModelError, ModelInfo, Net};
use mountnet_core::window::{CHANNELS, STEP_LEN, WINDOW_LEN};

/// Loss of the paper's model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Loss {
    /// 1 − cos of the angle error (both heads).
    Cos,
    /// Mean squared error on (cos, sin) and on the scalar angle.
    Mse,
}

/// Training parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainConfig {
    /// Network.
    pub arch: Arch,
    /// Most epochs.
    pub epochs: usize,
    /// Batch size: windows (paper) or fused items (equivariant).
    pub batch: usize,
    /// Learning rate.
    pub lr: f64,
    /// AdamW weight decay (0 = Adam).
    pub weight_decay: f64,
    /// Seed of the initialisation, the batches and the rotations.
    pub seed: u64,
    /// Stop after this many epochs without a better validation loss.
    pub patience: usize,
    /// Equivariant: windows per fused item (0.5 s apart).
    pub fused: usize,
    /// Equivariant: samples between item starts (the epoch's stride).
    pub item_hop: usize,
    /// Paper: gyro input scale (1 = the paper's literal input).
    pub gyro_scale: f32,
    /// Paper: loss.
    pub loss: Loss,
    /// Paper: seconds of samples per window (5 = the paper's; longer as in
    /// its Fig. 10). A window ends where a moving 5 s window ends, as in the
    /// pipeline, so the start of each drive yields no longer window.
    pub window_s: f32,
    /// Stop each epoch after this many steps (smoke runs); 0 = no limit.
    pub max_steps: usize,
    /// Train only on items that start within this many seconds of the start
    /// of a continuous segment (0 = anywhere). The default model's network
    /// speaks only until the classical estimator inside it has a confident
    /// estimate, early in a drive or after a reset; this trains it for that.
    /// Validation still covers the whole drives.
    pub early_s: f32,
    /// Augmentation of the training drives.
    pub augment: AugmentConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            arch: Arch::Equivariant,
            epochs: 30,
            batch: 32,
            lr: 1e-3,
            weight_decay: 0.0,
            seed: 1,
            patience: 5,
            fused: 8,
            item_hop: 40,
            gyro_scale: 10.0,
            loss: Loss::Cos,
            window_s: crate::weights::DEFAULT_WINDOW_S,
            max_steps: 0,
            early_s: 0.0,
            augment: AugmentConfig::default(),
        }
    }
}

/// One epoch's numbers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochLog {
    /// Epoch, from 1.
    pub epoch: usize,
    /// Mean training loss.
    pub train_loss: f64,
    /// Validation loss.
    pub val_loss: f64,
    /// Validation mean absolute angle error, degrees (per window for the
    /// paper's model, of the fused item for the equivariant one).
    pub val_mae_deg: f64,
    /// Seconds the epoch took.
    pub seconds: f64,
    /// Optimiser steps.
    pub steps: usize,
}

/// What training did, written next to the weights.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainReport {
    /// Parameters.
    pub config: TrainConfig,
    /// Every epoch.
    pub epochs: Vec<EpochLog>,
    /// Epoch of the kept weights.
    pub best_epoch: usize,
    /// Its validation loss.
    pub best_val_loss: f64,
    /// Its validation MAE, degrees.
    pub best_val_mae_deg: f64,
    /// Trainable parameters.
    pub parameters: usize,
    /// Hours of moving windows in the training tracks (copies included).
    pub train_hours: f64,
    /// Hours of moving windows in the validation tracks.
    pub val_hours: f64,
    /// Why training stopped.
    pub stopped: String,
}

/// Progress events for a progress bar.
pub enum Event<'a> {
    /// An epoch starts with this many steps.
    EpochStart {
        /// Epoch, from 1.
        epoch: usize,
        /// Steps it will take.
        steps: usize,
    },
    /// A step finished with this loss.
    Step {
        /// Loss of the batch.
        loss: f64,
    },
    /// An epoch finished.
    EpochEnd(&'a EpochLog),
}

/// A batch in host memory.
struct Batch {
    /// Paper: `(B, 6, 100)`; equivariant: invariants `(B·S, 8, 100)`.
    x: Vec<f32>,
    /// Equivariant: basis `(B·S, 8, 100)`.
    basis: Vec<f32>,
    /// Equivariant: window mask `(B, S)`.
    mask: Vec<f32>,
    /// Target angle per item.
    target: Vec<f32>,
    /// Loss weight per item.
    weight: Vec<f32>,
}

impl Batch {
    fn new() -> Batch {
        Batch { x: Vec::new(), basis: Vec::new(), mask: Vec::new(), target: Vec::new(), weight: Vec::new() }
    }
    fn items(&self) -> usize {
        self.target.len()
    }
}

/// Samples per network window: [`TrainConfig::window_s`] for the paper's
/// model, the pipeline's 5 s window for the equivariant one.
fn window_len(cfg: &TrainConfig) -> usize {
    match cfg.arch {
        Arch::Paper => (cfg.window_s * 20.0).round() as usize,
        Arch::Equivariant => WINDOW_LEN,
    }
}

/// [`mountnet_core::convention::wrap_pi`] for the f32 angles of training.
fn wrap(a: f32) -> f32 {
    mountnet_core::convention::wrap_pi(a as f64) as f32
}

/// Item starts for an epoch: `(track, segment, start)`; `every_hop` keeps
/// only starts on the `hop` grid (shifted by `offset`), every start keeps
/// `len` samples of history ([`Track::samples_ending`]), and with `early`
/// samples above 0 only starts before that sample of their segment count.
fn item_starts(tracks: &[Track], every_hop: bool, hop: usize, offset: usize, len: usize, early: usize) -> Vec<(usize, usize, usize)> {
    let mut v = Vec::new();
    for (ti, t) in tracks.iter().enumerate() {
        for (seg, start) in t.starts() {
            let keep = (!every_hop || (start + offset) % hop == 0) && start + WINDOW_LEN >= len && (early == 0 || start < early);
            if keep {
                v.push((ti, seg, start));
            }
        }
    }
    v
}

fn fill_batch(b: &mut Batch, tracks: &[Track], items: &[(usize, usize, usize)], cfg: &TrainConfig, rng: &mut impl Rng) {
    *b = Batch::new();
    let s_len = if cfg.arch == Arch::Equivariant { cfg.fused.max(1) } else { 1 };
    let mut inv = vec![0.0f32; INV_CHANNELS * WINDOW_LEN];
    let mut basis = vec![0.0f32; BASIS_ROWS * WINDOW_LEN];
    let len = window_len(cfg);
    let mut px = vec![0.0f32; CHANNELS * len];
    let mut long: Vec<[f32; CHANNELS]> = Vec::with_capacity(len);
    for &(ti, seg, start) in items {
        let t = &tracks[ti];
        let delta: f32 = rng.gen_range(-std::f32::consts::PI..std::f32::consts::PI);
        b.target.push(wrap(t.label + delta));
        b.weight.push(t.weight);
        for j in 0..s_len {
            let st = start + j * STEP_LEN;
            let ok = t.usable(seg, st);
            match cfg.arch {
                Arch::Paper => {
                    long.clear();
                    long.extend_from_slice(t.samples_ending(seg, st, len).expect("item starts keep the window's history"));
                    rotate_window(&mut long, delta);
                    paper_input(&long, cfg.gyro_scale, &mut px);
                    b.x.extend_from_slice(&px);
                }
                Arch::Equivariant => {
                    let mut w = if ok { t.window(seg, st) } else { [[0.0; CHANNELS]; WINDOW_LEN] };
                    rotate_window(&mut w, delta);
                    equivariant_input(&w, &mut inv, &mut basis);
                    b.x.extend_from_slice(&inv);
                    b.basis.extend_from_slice(&basis);
                    b.mask.push(if ok { 1.0 } else { 0.0 });
                }
            }
        }
    }
}

/// Loss and per-item angle error (radians) of a batch.
fn batch_loss(model: &Model, b: &Batch, cfg: &TrainConfig, train: bool) -> Result<(Tensor, Vec<f32>), ModelError> {
    let dev = Device::Cpu;
    let n = b.items();
    let target = Tensor::from_slice(&b.target, n, &dev)?;
    let weight = Tensor::from_slice(&b.weight, n, &dev)?;
    let u = Tensor::stack(&[target.cos()?, target.sin()?], 1)?;
    let cos_err = |v: &Tensor| -> Result<Tensor, ModelError> {
        let norm = (v.sqr()?.sum(1)? + 1e-8)?.sqrt()?;
        Ok(((v * &u)?.sum(1)? / norm)?)
    };
    let angle_err = |v: &Tensor| -> Result<Vec<f32>, ModelError> {
        let v = v.to_vec2::<f32>()?;
        Ok(v.iter().zip(&b.target).map(|(v, t)| wrap(v[1].atan2(v[0]) - t).abs()).collect())
    };
    let (per_item, err) = match &model.net {
        Net::Paper(net) => {
            let x = Tensor::from_slice(&b.x, (n, CHANNELS, window_len(cfg)), &dev)?;
            let (s, v) = net.forward_t(&x, train)?;
            let s = s.squeeze(1)?;
            let l = match cfg.loss {
                Loss::Cos => ((cos_err(&v)?.affine(-1.0, 1.0)? + (&s - &target)?.cos()?.affine(-1.0, 1.0)?)? * 0.5)?,
                Loss::Mse => ((&v - &u)?.sqr()?.sum(1)? + (&s - &target)?.sqr()?)?,
            };
            (l, angle_err(&v)?)
        }
        Net::Equivariant(net) => {
            let s_len = cfg.fused.max(1);
            let inv = Tensor::from_slice(&b.x, (n * s_len, INV_CHANNELS, WINDOW_LEN), &dev)?;
            let basis = Tensor::from_slice(&b.basis, (n * s_len, BASIS_ROWS, WINDOW_LEN), &dev)?;
            let mask = Tensor::from_slice(&b.mask, (n, s_len, 1), &dev)?;
            let y = net.forward_t(&inv, &basis, train)?.reshape((n, s_len, 4))?.broadcast_mul(&mask)?;
            let cum = y.cumsum(1)?;
            let t2 = (&target * 2.0)?;
            let u2 = Tensor::stack(&[t2.cos()?, t2.sin()?], 1)?;
            let mut prefixes = Vec::new();
            let mut k = 1;
            while k <= s_len {
                prefixes.push(k);
                k *= 2;
            }
            if *prefixes.last().unwrap_or(&0) != s_len {
                prefixes.push(s_len);
            }
            let mut total: Option<Tensor> = None;
            for &p in &prefixes {
                let yp = cum.narrow(1, p - 1, 1)?.squeeze(1)?;
                let l = (von_mises_nll(&yp.narrow(1, 0, 2)?, &u)? + von_mises_nll(&yp.narrow(1, 2, 2)?, &u2)?)?;
                total = Some(match total {
                    None => l,
                    Some(t) => (t + l)?,
                });
            }
            let l = (total.expect("at least one prefix") / prefixes.len() as f64)?;
            // The item's error is that of the fused estimate, as the smoother makes it.
            let full = cum.narrow(1, s_len - 1, 1)?.squeeze(1)?.to_vec2::<f32>()?;
            let err = full
                .iter()
                .zip(&b.target)
                .map(|(v, t)| {
                    let (psi, _) = mountnet_core::smoother::combine_evidence([v[0] as f64, v[1] as f64], [v[2] as f64, v[3] as f64]);
                    wrap(psi as f32 - t).abs()
                })
                .collect();
            (l, err)
        }
    };
    let loss = ((per_item * &weight)?.sum_all()? / (weight.sum_all()?.to_scalar::<f32>()? as f64).max(1e-9))?;
    Ok((loss, err))
}

/// Negative log-likelihood of the target direction `u` under a von Mises
/// distribution whose natural parameter is the evidence vector `y`
/// (κ = |y|, mean = y/|y|): log I₀(κ) − y·u. Sums of natural parameters
/// are how independent evidence fuses, which is what the smoother does.
///
/// log I₀(κ) ≈ log cosh κ − ¼·log(1 + κ²): exact at 0, slope κ/2 near 0 and
/// 1 − 1/(2κ) for large κ, like the true I₁/I₀.
fn von_mises_nll(y: &Tensor, u: &Tensor) -> Result<Tensor, ModelError> {
    let kappa = (y.sqr()?.sum(1)? + 1e-12)?.sqrt()?;
    let log_cosh = ((&kappa + ((&kappa * -2.0)?.exp()? + 1.0)?.log()?)? - std::f64::consts::LN_2)?;
    let log_i0 = (log_cosh - ((kappa.sqr()? + 1.0)?.log()? * 0.25)?)?;
    Ok((log_i0 - (y * u)?.sum(1)?)?)
}

/// Validation loss and MAE (degrees) with fixed, seeded rotations.
pub fn validate(model: &Model, val: &[Track], cfg: &TrainConfig) -> Result<(f64, f64), ModelError> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5eed_0f_7a11);
    let hop = if cfg.arch == Arch::Paper { 20 } else { cfg.item_hop };
    let items: Vec<_> = item_starts(val, true, hop, 0, window_len(cfg), 0);
    let (mut sl, mut se, mut n, mut nb) = (0.0, 0.0, 0usize, 0usize);
    let mut b = Batch::new();
    for chunk in items.chunks(cfg.batch.max(1) * if cfg.arch == Arch::Paper { 4 } else { 1 }) {
        fill_batch(&mut b, val, chunk, cfg, &mut rng);
        let (l, e) = batch_loss(model, &b, cfg, false)?;
        sl += l.to_scalar::<f32>()? as f64;
        nb += 1;
        se += e.iter().map(|x| *x as f64).sum::<f64>();
        n += e.len();
    }
    Ok((sl / nb.max(1) as f64, (se / n.max(1) as f64).to_degrees()))
}

/// Median evidence length per moving window over `tracks` (the model's
/// calibration: evidence is reported in units of it).
pub fn evidence_scale(model: &Model, tracks: &[Track]) -> Result<f32, ModelError> {
    let Net::Equivariant(net) = &model.net else { return Ok(1.0) };
    let mut lens = Vec::new();
    let mut inv = vec![0.0f32; INV_CHANNELS * WINDOW_LEN];
    let mut basis = vec![0.0f32; BASIS_ROWS * WINDOW_LEN];
    let (mut xi, mut xb) = (Vec::new(), Vec::new());
    for t in tracks {
        for (seg, start) in t.starts().into_iter().step_by(8) {
            equivariant_input(&t.window(seg, start), &mut inv, &mut basis);
            xi.extend_from_slice(&inv);
            xb.extend_from_slice(&basis);
        }
    }
    let n = xi.len() / (INV_CHANNELS * WINDOW_LEN);
    for c in 0..n.div_ceil(512) {
        let (a, z) = (c * 512, ((c + 1) * 512).min(n));
        let i = Tensor::from_slice(&xi[a * INV_CHANNELS * WINDOW_LEN..z * INV_CHANNELS * WINDOW_LEN], (z - a, INV_CHANNELS, WINDOW_LEN), &Device::Cpu)?;
        let b = Tensor::from_slice(&xb[a * BASIS_ROWS * WINDOW_LEN..z * BASIS_ROWS * WINDOW_LEN], (z - a, BASIS_ROWS, WINDOW_LEN), &Device::Cpu)?;
        let y = net.forward_t(&i, &b, false)?.narrow(1, 0, 2)?.sqr()?.sum(D::Minus1)?.sqrt()?.to_vec1::<f32>()?;
        lens.extend(y);
    }
    if lens.is_empty() {
        return Ok(1.0);
    }
    lens.sort_by(|a, b| a.total_cmp(b));
    Ok(lens[lens.len() / 2].max(1e-9))
}

#[derive(Serialize, Deserialize)]
struct CheckpointState {
    epoch: usize,
    best_epoch: usize,
    best_val_loss: f64,
    best_val_mae_deg: f64,
    epochs: Vec<EpochLog>,
    since_best: usize,
}

/// Train a model. Checkpoints go to `ckpt_dir` (`last.safetensors`,
/// `best.safetensors`, `state.json`); with `resume` the run continues from
/// them (the optimiser's moments restart; batches and rotations are seeded
/// per epoch, so the data order is the same as an uninterrupted run).
/// `init` starts from given weights (fine-tuning after synthetic
/// pretraining) instead of a seeded initialisation.
pub fn train(cfg: &TrainConfig, train: &[Track], val: &[Track], ckpt_dir: &Path, resume: bool, init: Option<Model>, on: &mut dyn FnMut(Event)) -> Result<(Model, TrainReport), ModelError> {
    let io = |source, p: &Path| ModelError::Io { path: p.display().to_string(), source };
    std::fs::create_dir_all(ckpt_dir).map_err(|e| io(e, ckpt_dir))?;
    let info = ModelInfo { gyro_scale: if cfg.arch == Arch::Paper { cfg.gyro_scale } else { 1.0 }, window_s: cfg.window_s, ..ModelInfo::new(cfg.arch) };
    info.check_window().map_err(|msg| ModelError::Invalid { path: "training config".into(), msg })?;
    let state_path = ckpt_dir.join("state.json");
    let (mut model, mut st) = if resume && state_path.exists() {
        let text = std::fs::read_to_string(&state_path).map_err(|e| io(e, &state_path))?;
        let st: CheckpointState = serde_json::from_str(&text).map_err(|e| ModelError::Invalid { path: state_path.display().to_string(), msg: e.to_string() })?;
        let m = Model::load(&ckpt_dir.join("last.safetensors"))?;
        if m.info.arch != cfg.arch {
            return Err(ModelError::Invalid { path: ckpt_dir.display().to_string(), msg: format!("checkpoint is arch {}, asked for {}", m.info.arch.name(), cfg.arch.name()) });
        }
        if m.info.window_s != cfg.window_s {
            return Err(ModelError::Invalid { path: ckpt_dir.display().to_string(), msg: format!("checkpoint has a {} s window, asked for {} s", m.info.window_s, cfg.window_s) });
        }
        (m, st)
    } else {
        let m = match init {
            Some(m) if m.info.arch == cfg.arch && m.info.window_s == cfg.window_s => m,
            Some(m) => return Err(ModelError::Invalid { path: "init".into(), msg: format!("initial weights are arch {} with a {} s window, asked for {} with {} s", m.info.arch.name(), m.info.window_s, cfg.arch.name(), cfg.window_s) }),
            None => Model::new(info, cfg.seed)?,
        };
        (m, CheckpointState { epoch: 0, best_epoch: 0, best_val_loss: f64::INFINITY, best_val_mae_deg: f64::NAN, epochs: Vec::new(), since_best: 0 })
    };
    let params = ParamsAdamW { lr: cfg.lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: cfg.weight_decay };
    let mut opt = AdamW::new(model.trainable_vars(), params)?;
    let mut stopped = format!("reached {} epochs", cfg.epochs);
    let mut b = Batch::new();
    while st.epoch < cfg.epochs {
        let epoch = st.epoch + 1;
        let t0 = Instant::now();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_mul(1_000_003).wrapping_add(epoch as u64));
        let offset = crate::dataset::HOP * rng.gen_range(0..(cfg.item_hop / crate::dataset::HOP).max(1));
        let early = (cfg.early_s.max(0.0) as f64 * mountnet_core::preprocess::OUTPUT_RATE_HZ).round() as usize;
        let mut items = item_starts(train, cfg.arch == Arch::Equivariant, cfg.item_hop.max(1), offset, window_len(cfg), early);
        items.shuffle(&mut rng);
        let bs = cfg.batch.max(1);
        let mut steps = items.len().div_ceil(bs);
        if cfg.max_steps > 0 {
            steps = steps.min(cfg.max_steps);
        }
        on(Event::EpochStart { epoch, steps });
        let mut sum = 0.0;
        for chunk in items.chunks(bs).take(steps) {
            fill_batch(&mut b, train, chunk, cfg, &mut rng);
            let (loss, _) = batch_loss(&model, &b, cfg, true)?;
            opt.backward_step(&loss)?;
            let l = loss.to_scalar::<f32>()? as f64;
            if !l.is_finite() {
                return Err(ModelError::Invalid { path: ckpt_dir.display().to_string(), msg: format!("training diverged at epoch {epoch} (loss {l})") });
            }
            sum += l;
            on(Event::Step { loss: l });
        }
        let (val_loss, val_mae) = validate(&model, val, cfg)?;
        let log = EpochLog { epoch, train_loss: sum / steps.max(1) as f64, val_loss, val_mae_deg: val_mae, seconds: t0.elapsed().as_secs_f64(), steps };
        on(Event::EpochEnd(&log));
        st.epochs.push(log);
        st.epoch = epoch;
        model.save(&ckpt_dir.join("last.safetensors"))?;
        if val_loss < st.best_val_loss {
            st.best_val_loss = val_loss;
            st.best_val_mae_deg = val_mae;
            st.best_epoch = epoch;
            st.since_best = 0;
            model.save(&ckpt_dir.join("best.safetensors"))?;
        } else {
            st.since_best += 1;
        }
        let text = serde_json::to_string_pretty(&st).expect("state serialises");
        std::fs::write(&state_path, text).map_err(|e| io(e, &state_path))?;
        if st.since_best >= cfg.patience.max(1) {
            stopped = format!("early stop: no better validation loss for {} epochs", st.since_best);
            break;
        }
    }
    let best_path = ckpt_dir.join("best.safetensors");
    if best_path.exists() {
        model = Model::load(&best_path)?;
    }
    model.info.evidence_scale = evidence_scale(&model, train)?;
    let report = TrainReport {
        config: cfg.clone(),
        epochs: st.epochs,
        best_epoch: st.best_epoch,
        best_val_loss: st.best_val_loss,
        best_val_mae_deg: st.best_val_mae_deg,
        parameters: model.trainable_parameters(),
        train_hours: train.iter().map(Track::moving_hours).sum(),
        val_hours: val.iter().map(Track::moving_hours).sum(),
        stopped,
    };
    Ok((model, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A track of two continuous segments, 30 s and 12 s, moving throughout.
    fn track() -> Track {
        let seg = |n: usize| vec![[0.0f32; CHANNELS]; n];
        let moving = |n: usize| vec![true; (n - WINDOW_LEN) / crate::dataset::HOP + 1];
        Track { name: "t".into(), label: 0.0, weight: 1.0, segments: vec![seg(600), seg(240)], moving: vec![moving(600), moving(240)] }
    }

    #[test]
    fn early_items_start_near_the_start_of_each_segment() {
        let t = [track()];
        let all = item_starts(&t, true, 40, 0, WINDOW_LEN, 0);
        assert_eq!(all.iter().filter(|i| i.1 == 0).count(), 13, "starts 0, 40, …, 480 of the 30 s segment");
        assert_eq!(all.iter().filter(|i| i.1 == 1).count(), 4, "starts 0, 40, 80, 120 of the 12 s segment");
        // 5 s: starts before sample 100 in every segment.
        let early = item_starts(&t, true, 40, 0, WINDOW_LEN, 100);
        assert_eq!(early, vec![(0, 0, 0), (0, 0, 40), (0, 0, 80), (0, 1, 0), (0, 1, 40), (0, 1, 80)]);
        // Every hop, shifted by the epoch's offset.
        let shifted = item_starts(&t, true, 40, 20, WINDOW_LEN, 100);
        assert_eq!(shifted, vec![(0, 0, 20), (0, 0, 60), (0, 1, 20), (0, 1, 60)]);
    }
}
