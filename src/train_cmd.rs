//! `mountnet train`: train the default (equivariant) or the paper's model
//! on the drives of a folder, with the split kept in a file.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use mountnet_core::pipeline::{ModelKind, PipelineConfig};
use mountnet_model::arch::Arch;
use mountnet_model::dataset::{drive_tracks, AugmentConfig, Split, Subset, Track};
use mountnet_model::train::{train, Event, Loss, TrainConfig};
use serde::Serialize;

use crate::csv_args::CsvArgs;
use crate::estimate::load_drive;

/// Train MountNet: windows from the drives of DIR (mounting from the
/// manifest), a fresh full-circle rotation per window per epoch, the split
/// by drive read from `--split`, checkpoints, early stopping, and a report
/// (JSON + PNG curves) next to the weights.
#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Folder of drives (CSV or MCAP, searched recursively; manifest.json gives the mountings).
    #[arg(long)]
    pub data: PathBuf,
    /// Output weights file (.safetensors); the report goes next to it.
    #[arg(long)]
    pub out: PathBuf,
    /// Which network: default (equivariant evidence network) or paper.
    #[arg(long, default_value = "default")]
    pub model: ModelKind,
    /// The train / val / test split by drive (JSON).
    #[arg(long, default_value = "models/split.json")]
    pub split: PathBuf,
    /// Most epochs.
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Batch size (windows for paper, fused items for default).
    #[arg(long)]
    pub batch: Option<usize>,
    /// Learning rate.
    #[arg(long)]
    pub lr: Option<f64>,
    /// AdamW weight decay (0 = Adam).
    #[arg(long)]
    pub weight_decay: Option<f64>,
    /// Seed of initialisation, batches, rotations and augmentation.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Early stopping patience, epochs.
    #[arg(long)]
    pub patience: Option<usize>,
    /// Stop every epoch after this many steps (smoke runs).
    #[arg(long)]
    pub max_steps: Option<usize>,
    /// Paper model: gyro input scale (1 = the paper's literal input).
    #[arg(long)]
    pub gyro_scale: Option<f32>,
    /// Paper model: loss (cos or mse).
    #[arg(long, value_parser = parse_loss)]
    pub loss: Option<Loss>,
    /// Paper model: seconds of samples the network sees per call (5 = the
    /// paper's window; 10, 20, … as in its Fig. 10; a multiple of 0.5 s up to 60).
    #[arg(long)]
    pub window_s: Option<f32>,
    /// Default model: windows per fused item.
    #[arg(long)]
    pub fused: Option<usize>,
    /// Default model: samples between item starts in an epoch (40 = 2 s).
    #[arg(long)]
    pub item_hop: Option<usize>,
    /// Train only on items that start within S seconds of the start of a
    /// continuous segment (the early phase, where the default model's
    /// network speaks; 0 = anywhere). Validation covers whole drives.
    #[arg(long, allow_negative_numbers = true)]
    pub early_s: Option<f32>,
    /// Augmented copies of each training drive.
    #[arg(long)]
    pub augment_copies: Option<usize>,
    /// Synthetic pretraining: this many synthetic 300 s drives (vehicle-dynamics
    /// and MEMS model, `mountnet_model::synth`) are trained on first ...
    #[arg(long, default_value_t = 0)]
    pub pretrain_synth: usize,
    /// ... for this many epochs, then training continues on the real drives.
    #[arg(long, default_value_t = 3)]
    pub pretrain_epochs: usize,
    /// Only redraw `<out>.curves.png` from an existing `<out>.report.json`.
    #[arg(long)]
    pub plot_only: bool,
    /// Continue from the checkpoints in the checkpoint folder.
    #[arg(long)]
    pub resume: bool,
    /// Checkpoint folder (default: <out>.ckpt/).
    #[arg(long)]
    pub checkpoints: Option<PathBuf>,
    #[command(flatten)]
    pub csv: CsvArgs,
}

fn parse_loss(s: &str) -> Result<Loss, String> {
    match s {
        "cos" => Ok(Loss::Cos),
        "mse" => Ok(Loss::Mse),
        _ => Err(format!("unknown loss '{s}', expected cos or mse")),
    }
}

#[derive(Serialize)]
struct Card<'a> {
    command: String,
    data: String,
    split_file: String,
    split: &'a Split,
    train_tracks: Vec<String>,
    report: &'a mountnet_model::train::TrainReport,
    evidence_scale: f32,
    hash: String,
    seconds_total: f64,
}

/// The training config for `a`: the paper's settings for `--model paper`
/// (Adam lr 1e-3 batch 64, 1−cos), the project's for the default.
pub fn config_of(a: &TrainArgs) -> TrainConfig {
    let d = TrainConfig::default();
    let arch = match a.model {
        ModelKind::Default => Arch::Equivariant,
        ModelKind::Paper => Arch::Paper,
    };
    let (batch, lr) = match arch {
        Arch::Paper => (64, 3e-4),
        Arch::Equivariant => (d.batch, d.lr),
    };
    TrainConfig {
        arch,
        epochs: a.epochs.unwrap_or(d.epochs),
        batch: a.batch.unwrap_or(batch),
        lr: a.lr.unwrap_or(lr),
        weight_decay: a.weight_decay.unwrap_or(d.weight_decay),
        seed: a.seed,
        patience: a.patience.unwrap_or(d.patience),
        fused: a.fused.unwrap_or(d.fused),
        item_hop: a.item_hop.unwrap_or(d.item_hop),
        early_s: a.early_s.unwrap_or(d.early_s),
        gyro_scale: a.gyro_scale.unwrap_or(d.gyro_scale),
        loss: a.loss.unwrap_or(d.loss),
        window_s: a.window_s.unwrap_or(d.window_s),
        max_steps: a.max_steps.unwrap_or(0),
        augment: AugmentConfig { copies: a.augment_copies.unwrap_or(d.augment.copies), ..d.augment },
        ..d
    }
}

/// Run the command.
pub fn run(a: TrainArgs) -> anyhow::Result<()> {
    if a.plot_only {
        return replot(&a.out);
    }
    let t_start = std::time::Instant::now();
    anyhow::ensure!(a.data.is_dir(), "{}: not a folder", a.data.display());
    let split = Split::load(&a.split).map_err(anyhow::Error::msg)?;
    let cfg = config_of(&a);
    let window = mountnet_model::weights::ModelInfo { window_s: cfg.window_s, ..mountnet_model::weights::ModelInfo::new(cfg.arch) };
    window.check_window().map_err(|e| anyhow::anyhow!("--window-s: {e}"))?;
    anyhow::ensure!(cfg.early_s.is_finite() && cfg.early_s >= 0.0, "--early-s {}: must be a number of seconds, 0 (anywhere) or more", cfg.early_s);
    let hop = mountnet_model::dataset::HOP;
    anyhow::ensure!(cfg.item_hop >= hop && cfg.item_hop % hop == 0, "--item-hop {}: must be a multiple of {hop} samples (0.25 s), at least {hop}", cfg.item_hop);
    let mut files = Vec::new();
    crate::eval_cmd::find_drives(&a.data, &mut files)?;
    anyhow::ensure!(!files.is_empty(), "{}: no .csv or .mcap drive found", a.data.display());
    let pcfg = PipelineConfig::default();
    let (mut train_t, mut val_t): (Vec<Track>, Vec<Track>) = (Vec::new(), Vec::new());
    let bar = ProgressBar::new(files.len() as u64);
    bar.set_style(ProgressStyle::with_template("{spinner} preprocess [{bar:30}] {pos}/{len} drives {msg}").unwrap().progress_chars("=> "));
    let mut unlisted = Vec::new();
    for f in &files {
        let name = f.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        bar.set_message(name.clone());
        bar.inc(1);
        let subset = split.subset_of(&name);
        if matches!(subset, Some(Subset::Test) | None) {
            if subset.is_none() {
                unlisted.push(name);
            }
            continue;
        }
        let mut drive = load_drive(f, &a.csv)?;
        drive.meta.name = name.clone();
        let seed = a.seed ^ mountnet_core::eval::fnv1a(&name);
        match subset {
            Some(Subset::Train) => train_t.extend(drive_tracks(&drive, Some(&cfg.augment), seed, pcfg.preprocess, &pcfg.motion)),
            _ => val_t.extend(drive_tracks(&drive, None, seed, pcfg.preprocess, &pcfg.motion)),
        }
    }
    bar.finish_and_clear();
    anyhow::ensure!(!train_t.is_empty(), "{}: none of the split's training drives was found in {}", a.split.display(), a.data.display());
    anyhow::ensure!(!val_t.is_empty(), "{}: none of the split's validation drives was found in {}", a.split.display(), a.data.display());
    if !unlisted.is_empty() {
        eprintln!("note: {} drive(s) not in {} are not used: {}", unlisted.len(), a.split.display(), unlisted.join(", "));
    }
    let hours = |t: &[Track]| t.iter().map(Track::moving_hours).sum::<f64>();
    eprintln!(
        "model {} · {} training tracks ({:.2} h moving, {} augmented copies each) · {} validation tracks ({:.2} h) · seed {}",
        cfg.arch.name(),
        train_t.len(),
        hours(&train_t),
        cfg.augment.copies,
        val_t.len(),
        hours(&val_t),
        cfg.seed
    );
    let ckpt = a.checkpoints.clone().unwrap_or_else(|| a.out.with_extension("ckpt"));
    let init = if a.pretrain_synth > 0 {
        let scfg = mountnet_model::synth::SynthConfig::default();
        let mut synth = Vec::new();
        for i in 0..a.pretrain_synth {
            let mut d = mountnet_model::synth::synth_drive(&scfg, a.seed.wrapping_mul(7919).wrapping_add(i as u64));
            d.meta.name = format!("synth-{i}");
            synth.extend(drive_tracks(&d, None, a.seed ^ i as u64, pcfg.preprocess, &pcfg.motion));
        }
        eprintln!("pretraining on {} synthetic drives ({:.2} h moving) for {} epochs", a.pretrain_synth, hours(&synth), a.pretrain_epochs);
        let pcfg_train = TrainConfig { epochs: a.pretrain_epochs, ..cfg.clone() };
        let (m, _) = train(&pcfg_train, &synth, &val_t, &ckpt.join("pretrain"), false, None, &mut |ev| {
            if let Event::EpochEnd(l) = ev {
                eprintln!("pretrain epoch {:>2}: train loss {:.4} · val loss {:.4} · val MAE {:6.2}° · {:.1} s/epoch", l.epoch, l.train_loss, l.val_loss, l.val_mae_deg, l.seconds);
            }
        })
        .map_err(|e| anyhow::anyhow!("{e}"))?;
        Some(m)
    } else {
        None
    };
    let pb = ProgressBar::new(0);
    pb.set_style(ProgressStyle::with_template("{spinner} epoch {prefix} [{bar:30}] {pos}/{len} steps loss {msg} ({elapsed}, eta {eta})").unwrap().progress_chars("=> "));
    let mut running = 0.0;
    let mut n = 0usize;
    let (mut model, report) = train(&cfg, &train_t, &val_t, &ckpt, a.resume, init, &mut |ev| match ev {
        Event::EpochStart { epoch, steps } => {
            pb.reset();
            pb.set_length(steps as u64);
            pb.set_prefix(format!("{epoch}/{}", cfg.epochs));
            running = 0.0;
            n = 0;
        }
        Event::Step { loss } => {
            running += loss;
            n += 1;
            pb.set_message(format!("{:.4}", running / n as f64));
            pb.inc(1);
        }
        Event::EpochEnd(l) => {
            pb.suspend(|| {
                eprintln!(
                    "epoch {:>3}: train loss {:.4} · val loss {:.4} · val MAE {:6.2}° · {:.1} s/epoch ({} steps)",
                    l.epoch, l.train_loss, l.val_loss, l.val_mae_deg, l.seconds, l.steps
                )
            });
        }
    })
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    pb.finish_and_clear();
    let card = Card {
        command: std::env::args().collect::<Vec<_>>().join(" "),
        data: a.data.display().to_string(),
        split_file: a.split.display().to_string(),
        split: &split,
        train_tracks: train_t.iter().map(|t| t.name.clone()).collect(),
        report: &report,
        evidence_scale: model.info.evidence_scale,
        hash: String::new(),
        seconds_total: t_start.elapsed().as_secs_f64(),
    };
    model.info.training = serde_json::json!({
        "command": card.command,
        "seed": cfg.seed,
        "best_epoch": report.best_epoch,
        "best_val_loss": report.best_val_loss,
        "best_val_mae_deg": report.best_val_mae_deg,
        "parameters": report.parameters,
        "split": split,
    });
    if let Some(d) = a.out.parent() {
        if !d.as_os_str().is_empty() {
            std::fs::create_dir_all(d).with_context(|| format!("{}: cannot create", d.display()))?;
        }
    }
    model.save(&a.out).map_err(|e| anyhow::anyhow!("{e}"))?;
    let card = Card { hash: model.hash(), ..card };
    let report_path = a.out.with_extension("report.json");
    std::fs::write(&report_path, serde_json::to_string_pretty(&card)?).with_context(|| format!("{}: cannot write", report_path.display()))?;
    let png = a.out.with_extension("curves.png");
    crate::plot::training_curves_plot(&report.epochs, &format!("MountNet ({}) training", cfg.arch.name()), &png)?;
    print_summary(&a.out, &report_path, &png, &report, &model.hash());
    Ok(())
}

fn replot(out: &Path) -> anyhow::Result<()> {
    let report_path = out.with_extension("report.json");
    let text = std::fs::read_to_string(&report_path).with_context(|| format!("{}: cannot read", report_path.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: not a training report", report_path.display()))?;
    let epochs: Vec<mountnet_model::train::EpochLog> = serde_json::from_value(v["report"]["epochs"].clone()).with_context(|| format!("{}: no report.epochs", report_path.display()))?;
    let arch = v["report"]["config"]["arch"].as_str().unwrap_or("?").to_string();
    let png = out.with_extension("curves.png");
    crate::plot::training_curves_plot(&epochs, &format!("MountNet ({arch}) training"), &png)?;
    println!("wrote {}", png.display());
    Ok(())
}

fn print_summary(out: &Path, report: &Path, png: &Path, r: &mountnet_model::train::TrainReport, hash: &str) {
    let secs: f64 = r.epochs.iter().map(|e| e.seconds).sum();
    println!("weights:    {} (hash {hash})", out.display());
    println!("report:     {} · curves {}", report.display(), png.display());
    println!("parameters: {}", r.parameters);
    println!("epochs:     {} ({}), best {} · val loss {:.4} · val MAE {:.2}°", r.epochs.len(), r.stopped, r.best_epoch, r.best_val_loss, r.best_val_mae_deg);
    println!("time:       {:.1} s training, {:.1} s/epoch", secs, secs / r.epochs.len().max(1) as f64);
}
