//! `mountnet estimate`: the yaw mounting angle over time for one drive.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use mountnet_core::convention::{rotate_samples, wrap_deg};
use mountnet_core::drive::Drive;
use mountnet_core::eval::{to_trace, TraceStep};
use mountnet_core::level::LevelState;
use mountnet_core::mcap_io::read_drive;
use mountnet_core::pipeline::{Pipeline, PipelineConfig};
use mountnet_core::window::WINDOW_LEN;
use mountnet_core::message::EstimateLine;

use crate::csv_args::CsvArgs;

/// Estimate the yaw mounting angle over time for one drive (CSV or MCAP).
#[derive(Args, Debug)]
pub struct EstimateArgs {
    /// The drive: a CSV log or an MCAP recording.
    pub file: PathBuf,
    #[command(flatten)]
    pub model: crate::model_args::ModelArgs,
    /// Apply a synthetic mounting: rotate every reading by D degrees about up.
    #[arg(long, value_name = "D", allow_hyphen_values = true)]
    pub rotate_deg: Option<f64>,
    /// Print one JSON object per line, one per 0.5 s step.
    #[arg(long)]
    pub json: bool,
    /// Start the levelling from this level-state file, as the preprocess
    /// node does with `[state] level_file` (the file is only read).
    #[arg(long, value_name = "FILE")]
    pub level_state: Option<PathBuf>,
    #[command(flatten)]
    pub csv: CsvArgs,
}

/// Read a drive and check it is long enough for at least one window.
pub fn load_drive(path: &Path, csv: &CsvArgs) -> anyhow::Result<Drive> {
    let drive = read_drive(path, &csv.options()?)?;
    let min_s = WINDOW_LEN as f64 / 20.0;
    anyhow::ensure!(
        drive.duration_s() >= min_s,
        "{}: drive too short: {:.2} s of data, need at least {min_s} s for one window",
        path.display(),
        drive.duration_s()
    );
    Ok(drive)
}

/// Time after which the estimate stays within `tol` degrees of its final value.
fn settle_time(steps: &[TraceStep], tol: f64) -> Option<f64> {
    let fin = steps.last()?.yaw_deg?;
    let mut t = None;
    for s in steps.iter().rev() {
        match s.yaw_deg {
            Some(y) if wrap_deg(y - fin).abs() < tol => t = Some(s.t_s),
            _ => break,
        }
    }
    t
}

/// Run the command.
pub fn run(a: EstimateArgs) -> anyhow::Result<()> {
    let mut drive = load_drive(&a.file, &a.csv)?;
    if let Some(d) = a.rotate_deg {
        anyhow::ensure!(d.is_finite(), "--rotate-deg must be a finite number");
        anyhow::ensure!(rotate_samples(&mut drive.samples, d), "{}: no finite sample to rotate", a.file.display());
    }
    let (cfg, model) = a.model.resolve().map_err(anyhow::Error::msg)?;
    let factory = |c: &PipelineConfig| mountnet_model::make_estimator_from(c, model.as_ref());
    let mut pipeline = Pipeline::with_factory(&cfg, &factory).map_err(anyhow::Error::msg)?;
    if let Some(p) = &a.level_state {
        let state = LevelState::load(p).map_err(anyhow::Error::msg)?.ok_or_else(|| anyhow::anyhow!("{}: no such level-state file", p.display()))?;
        pipeline.warm_start_level(state);
    }
    let est = pipeline.run(&drive.samples);
    let t0 = drive.samples.first().map(|s| s.t_ns).unwrap_or(0);
    let truth = drive.meta.base_mount_deg().map(|b| wrap_deg(b + a.rotate_deg.unwrap_or(0.0)));
    let steps = to_trace(&est, t0, |_| truth.unwrap_or(f64::NAN));
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    if a.json {
        for e in &est {
            serde_json::to_writer(&mut out, &EstimateLine::new(e, t0))?;
            writeln!(out)?;
        }
        out.flush().context("writing to stdout")?;
        if a.level_state.is_some() {
            eprintln!("{}", pipeline.warm_start_outcome());
        }
        eprintln!("{}", pipeline.input_summary());
        return Ok(());
    }
    let m = &drive.meta;
    writeln!(out, "drive:      {} ({} samples, {:.1} s, ~{:.0} Hz{})", m.name, drive.samples.len(), drive.duration_s(), pipeline_rate(&drive), if m.source.is_empty() { String::new() } else { format!(", {}", m.source) })?;
    writeln!(out, "estimator:  {}", pipeline.estimator_name())?;
    if let Some(d) = a.rotate_deg {
        writeln!(out, "rotation:   {d:+.1}° applied (synthetic mounting)")?;
    }
    match steps.last() {
        Some(last) => match last.yaw_deg {
            Some(y) => {
                writeln!(out, "final yaw:  {y:+.1}° (state {}, confidence {:.2}, at t = {:.1} s)", last.state.as_str(), last.confidence, last.t_s)?;
                match (settle_time(&steps, 2.0), settle_time(&steps, 5.0)) {
                    (Some(t2), Some(t5)) => writeln!(out, "converged:  within 5° of the final value from t = {t5:.1} s, within 2° from t = {t2:.1} s")?,
                    _ => {}
                }
                if let Some(tr) = truth {
                    let err = wrap_deg(y - tr);
                    writeln!(out, "truth:      {tr:+.1}° ({}), final error {err:+.1}°", if m.mount_known { "known mounting" } else { "reference mounting" })?;
                }
            }
            None => writeln!(out, "final yaw:  none: the drive never gave enough information (state {})", last.state.as_str())?,
        },
        None => writeln!(out, "final yaw:  none: no step was produced")?,
    }
    let moving = steps.iter().filter(|s| s.state == mountnet_core::message::EstimateState::Tracking).count();
    let stationary = steps.iter().filter(|s| s.state == mountnet_core::message::EstimateState::Stationary).count();
    writeln!(out, "steps:      {} ({} tracking, {} stationary)", steps.len(), moving, stationary)?;
    writeln!(out, "re-mounts:  {}", pipeline.remounts().describe(t0))?;
    if let Some(tally) = pipeline.pull_away_tally() {
        writeln!(out, "evidence:   {tally}")?;
    }
    writeln!(out, "gyro:       {} (taken off every window)", pipeline.yaw_rate_bias())?;
    writeln!(out, "level:      {}", pipeline.warm_start_outcome())?;
    writeln!(out, "input:      {}", pipeline.input_summary())?;
    out.flush()?;
    Ok(())
}

fn pipeline_rate(d: &Drive) -> f64 {
    if d.duration_s() > 0.0 { (d.samples.len().saturating_sub(1)) as f64 / d.duration_s() } else { 0.0 }
}
