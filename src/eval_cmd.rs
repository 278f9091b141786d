//! `mountnet eval`: the paper's protocol over a folder of drives.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use mountnet_core::convention::{angle_diff_deg, mean_specific_force};
use mountnet_core::eval::{error_curve, fnv1a, run_drive, Change, summarise, summarise_change, ChangeSummary, Run, Summary, TraceStep};
use mountnet_core::level::{LevelState, WarmStart};
use mountnet_core::drive::Drive;
use mountnet_core::pipeline::{level_save_due, PipelineConfig};
use mountnet_core::text::count;
use mountnet_core::preprocess::Preprocessor;
use rand::{Rng, SeedableRng};
use serde::Serialize;

use crate::csv_args::CsvArgs;
use crate::estimate::load_drive;

/// Evaluate an estimator with the paper's protocol: every drive of DIR with a
/// known or reference mounting gets K seeded rotations in [−90°, 90°] and a
/// mid-drive change; prints Table 1, and again timed from driving off (by
/// the reference speed, for drives that have one), writes JSON and PNG plots.
#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Folder of drives (CSV or MCAP, searched recursively; a manifest.json gives mountings).
    #[arg(long)]
    pub data: PathBuf,
    #[command(flatten)]
    pub model: crate::model_args::ModelArgs,
    /// Evaluate only the drives of one subset of a split file (see --split).
    #[arg(long, requires = "split")]
    pub subset: Option<mountnet_model::dataset::Subset>,
    /// The split file for --subset (e.g. models/split.json).
    #[arg(long)]
    pub split: Option<PathBuf>,
    /// Seed of the rotations.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Constant rotations per drive.
    #[arg(long, default_value_t = 5)]
    pub rotations: usize,
    /// Output folder for eval.json and the plots.
    #[arg(long, default_value = "out/eval")]
    pub out: PathBuf,
    /// Skip drive plots (faster).
    #[arg(long)]
    pub no_plots: bool,
    /// Also write every run's step-by-step trace (time, raw and smoothed
    /// yaw, truth, state, confidence) to traces.json, change runs included.
    #[arg(long)]
    pub traces: bool,
    /// In the mid-drive change runs, reset the alignment at the change, as
    /// the user who re-mounted the box would with a reset command: measures
    /// how fast the estimator converges afresh, without re-mount detection.
    #[arg(long)]
    pub reset_at_change: bool,
    /// In the mid-drive change runs, the box is turned by hand over this
    /// many seconds and the gyro sees the turn, as when a running box is
    /// re-mounted (0, the default: the change is instant and unseen, as if
    /// nothing had been logged while the box was turned).
    #[arg(long, default_value_t = 0.0, value_name = "S")]
    pub change_turn_s: f64,
    /// Drop this many seconds of data at half of every drive, as when the
    /// unit was off or its cable out (0, the default: no gap). The change
    /// runs' box is turned during the gap, unseen (the only way a re-mount
    /// escapes the gyro), and their recovery is timed from the end of the
    /// gap; the constant runs measure what a gap costs without a re-mount.
    #[arg(long, default_value_t = 0.0, value_name = "S")]
    pub change_gap_s: f64,
    /// Put the change in the middle of a standstill, as when the box is
    /// re-mounted while the car stands: the standstill nearest half the
    /// drive (reference speed under 0.3 m/s for at least 3 s, its middle at
    /// least 15 s in, and 15 s of data after its end). A gap of
    /// `--change-gap-s` is inserted there instead of cut out (the car stood
    /// on while the box was off), for the constant runs too. Each such drive
    /// makes one change run per rotation; drives without one are skipped.
    #[arg(long)]
    pub change_at_stop: bool,
    /// Add a constant gyro bias to every sample of every drive, rad/s in the
    /// sensor frame (X,Y,Z), as an uncalibrated MEMS gyro would have (an
    /// MPU-6050's is up to a few tenths of a rad/s): measures how the
    /// estimators stand it. The yaw-rate part (Z for a flat box) is not
    /// observable from gravity, so levelling cannot remove it.
    #[arg(long, value_delimiter = ',', value_name = "X,Y,Z", allow_negative_numbers = true)]
    pub gyro_bias: Option<Vec<f32>>,
    /// Restart the pipeline at half of every drive, as after a crash or a
    /// power cut while driving, and evaluate from the restart on (the
    /// mid-drive change runs are not made). `cold`: the levelling starts
    /// from the first sample, as without `[state] level_file`; `warm`: from
    /// the level state the first half left at its last save (every 30 s of
    /// levelling, as the preprocess node saves it). The estimator and the
    /// smoother start afresh in both. Drives whose first half is too short
    /// to leave a state are skipped in both, so the two compare the same runs.
    #[arg(long, value_name = "cold|warm")]
    pub restart_mid_drive: Option<Restart>,
    /// A diagnostic: start every run's levelling settled (its time constant
    /// `tau_s` of weight) on the drive's own mean specific force, the
    /// convention's up direction for the whole drive, which no real box
    /// knows at its first sample. Measures how the estimators depend on the
    /// start-up tilt.
    #[arg(long)]
    pub level_from_drive_mean: bool,
    #[command(flatten)]
    pub csv: CsvArgs,
}

/// Per-drive result line.
#[derive(Serialize)]
struct DriveRow {
    drive: String,
    group: String,
    duration_s: f64,
    base_deg: f64,
    mount_known: bool,
    mae: f64,
    final_abs_err_mean: f64,
    worst_final_abs_err: f64,
    /// Rotation consistency: spread (max − min) over the K rotations of the
    /// final estimate minus the applied rotation, degrees (0 = the estimate
    /// turns exactly with the mounting; needs no reference).
    rotation_spread_deg: f64,
}

#[derive(Serialize)]
struct Report {
    estimator: String,
    subset: Option<String>,
    seed: u64,
    rotations: usize,
    data: String,
    drives: usize,
    skipped: Vec<String>,
    overall: Summary,
    by_group: BTreeMap<String, Summary>,
    /// The same runs timed from driving off, for drives with a reference speed.
    from_drive_off: Option<DriveOff>,
    change: ChangeSummary,
    /// Whether the change runs reset the alignment at the change (`--reset-at-change`).
    reset_at_change: bool,
    /// Seconds the box takes to turn in the change runs, seen by the gyro
    /// (`--change-turn-s`; 0 = instant and unseen).
    change_turn_s: f64,
    /// Seconds of data dropped at half of every drive (`--change-gap-s`).
    change_gap_s: f64,
    /// `--change-at-stop`: for each drive, how long the car stood on after
    /// the change (after the gap, with one), seconds.
    change_at_stop: Option<Vec<f64>>,
    /// `--change-at-stop`: the change runs timed from driving off (the
    /// standstill's end) instead of from the change.
    change_from_drive_off: Option<ChangeSummary>,
    /// The gyro bias added to every sample (`--gyro-bias`), rad/s.
    gyro_bias_rad_s: Option<Vec<f32>>,
    /// `--restart-mid-drive`, and how many runs' levelling started from
    /// the saved state, rejected it, or started cold.
    restart_mid_drive: Option<(Restart, WarmCounts)>,
    /// `--level-from-drive-mean` (a diagnostic), and how the runs' levelling started.
    level_from_drive_mean: Option<WarmCounts>,
    per_drive: Vec<DriveRow>,
    /// Mean smoothed error vs time over the constant runs (the paper's Fig. 11).
    error_curve: Vec<mountnet_core::eval::AtTime>,
}

/// The constant runs timed from driving off ([`Drive::drive_off_s`]): a
/// box cannot know its yaw while the car idles, so this is the same table
/// with the idle at the start of a drive left out.
#[derive(Serialize)]
struct DriveOff {
    /// Runs timed (those of drives with a reference speed and a drive-off).
    runs: usize,
    /// Of all the constant runs.
    of: usize,
    /// For each drive that starts standing, how long it stood, seconds.
    standing_start_s: Vec<f64>,
    /// The drives left out, and why.
    left_out: Vec<String>,
    overall: Summary,
    by_group: BTreeMap<String, Summary>,
    /// Error vs time from driving off, as [`Report::error_curve`].
    error_curve: Vec<mountnet_core::eval::AtTime>,
}

impl DriveOff {
    /// Summarise `runs`, each timed from its drive's drive-off in `drive_off`
    /// (`None`: left out).
    fn of(runs: &[Run], drive_off: &[Option<f64>], standing_start_s: Vec<f64>, left_out: Vec<String>) -> Option<DriveOff> {
        let timed: Vec<Run> = runs.iter().zip(drive_off).filter_map(|(r, t)| t.map(|t| timed_from(r, t))).collect();
        if timed.is_empty() {
            return None;
        }
        let (overall, by_group) = summarise_by_group(&timed);
        Some(DriveOff { runs: timed.len(), of: runs.len(), standing_start_s, left_out, overall, by_group, error_curve: error_curve(&timed, CURVE_S) })
    }
}

/// `run` from `t_s` on, its times counted from there.
fn timed_from(run: &Run, t_s: f64) -> Run {
    let steps = run.steps.iter().filter(|s| s.t_s >= t_s - 1e-9).map(|s| TraceStep { t_s: s.t_s - t_s, ..*s }).collect();
    Run { drive: run.drive.clone(), group: run.group.clone(), rotation_deg: run.rotation_deg, change: None, steps, stats: run.stats, pull_aways: run.pull_aways, warm_start: run.warm_start }
}

/// The summary of all `runs`, and of each group's.
fn summarise_by_group(runs: &[Run]) -> (Summary, BTreeMap<String, Summary>) {
    let all: Vec<&Run> = runs.iter().collect();
    let mut by_group = BTreeMap::new();
    let groups: std::collections::BTreeSet<&str> = runs.iter().map(|r| r.group.as_str()).collect();
    for g in groups {
        let rs: Vec<&Run> = runs.iter().filter(|r| r.group == g).collect();
        by_group.insert(g.to_string(), summarise(&rs));
    }
    (summarise(&all), by_group)
}

/// Every .csv and .mcap file under `dir`, sorted.
pub fn find_drives(dir: &Path, out: &mut Vec<PathBuf>) -> anyhow::Result<()> {
    let rd = std::fs::read_dir(dir).with_context(|| format!("{}: cannot read folder", dir.display()))?;
    let mut entries: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            find_drives(&p, out)?;
        } else if matches!(p.extension().and_then(|e| e.to_str()), Some("csv" | "mcap")) {
            out.push(p);
        }
    }
    Ok(())
}

/// How [`EvalArgs::restart_mid_drive`] restarts the levelling.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Restart {
    /// From the first sample after the restart.
    Cold,
    /// From the level state saved before it.
    Warm,
}

/// Cut `drive` at half its length for [`EvalArgs::restart_mid_drive`]: the
/// second half, and the level state the first half left at its last save
/// ([`level_save_due`], the preprocess node's cadence); none if it
/// never had a state to save.
fn restart_at_half(drive: &Drive, cfg: &PipelineConfig) -> Option<(Drive, LevelState)> {
    let t0 = drive.samples.first()?.t_ns;
    let half = t0 + (drive.duration_s() / 2.0 * 1e9) as u64;
    let at = drive.samples.iter().position(|s| s.t_ns >= half)?;
    let mut pre = Preprocessor::new(cfg.preprocess);
    let (mut out, mut saved) = (Vec::new(), None::<LevelState>);
    for s in &drive.samples[..at] {
        out.clear();
        pre.push(s, &mut out);
        if let Some(st) = pre.leveler().state().filter(|st| level_save_due(saved.map(|s| s.levelled_s), st)) {
            saved = Some(st);
        }
    }
    let second = Drive { meta: drive.meta.clone(), samples: drive.samples[at..].to_vec(), speed: drive.speed.get(at..).map(<[f32]>::to_vec).unwrap_or_default() };
    Some((second, saved?))
}

/// How the levelling of the runs started ([`EvalArgs::restart_mid_drive`]).
#[derive(Serialize)]
struct WarmCounts {
    used: usize,
    rejected: usize,
    cold: usize,
}

impl WarmCounts {
    fn of(runs: &[Run]) -> WarmCounts {
        let count = |f: fn(&WarmStart) -> bool| runs.iter().filter(|r| f(&r.warm_start)).count();
        WarmCounts {
            used: count(|w| matches!(w, WarmStart::Used { .. })),
            rejected: count(|w| matches!(w, WarmStart::Rejected { .. })),
            cold: count(|w| matches!(w, WarmStart::Cold | WarmStart::Pending(_))),
        }
    }
}

/// How far the error-vs-time curves go, seconds.
const CURVE_S: f64 = 120.0;

/// The shortest standstill `--change-at-stop` puts a change in, seconds.
const STOP_MIN_S: f64 = 3.0;

/// The standstill of [`EvalArgs::change_at_stop`]: the one of at least
/// [`STOP_MIN_S`] whose middle is nearest `half`, among those with 15 s of
/// data before the middle and after the end.
fn stop_near(drive: &Drive, half: f64) -> Option<(f64, f64)> {
    let duration = drive.duration_s();
    let mid = |(s, e): (f64, f64)| (s + e) / 2.0;
    drive.standstills(STOP_MIN_S).into_iter().filter(|&(s, e)| mid((s, e)) >= 15.0 && e + 15.0 <= duration).min_by(|&x, &y| (mid(x) - half).abs().total_cmp(&(mid(y) - half).abs()))
}

/// Run the command.
pub fn run(a: EvalArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.data.is_dir(), "{}: not a folder", a.data.display());
    let mut files = Vec::new();
    find_drives(&a.data, &mut files)?;
    anyhow::ensure!(!files.is_empty(), "{}: no .csv or .mcap drive found", a.data.display());
    // Load the model once; every run gets its own estimator around a copy of it.
    let (cfg, model) = a.model.resolve().map_err(anyhow::Error::msg)?;
    let factory = |c: &PipelineConfig| mountnet_model::make_estimator_from(c, model.as_ref());
    let split = match &a.split {
        Some(p) => Some(mountnet_model::dataset::Split::load(p).map_err(anyhow::Error::msg)?),
        None => None,
    };
    if let Some(b) = &a.gyro_bias {
        anyhow::ensure!(b.len() == 3 && b.iter().all(|v| v.is_finite()), "--gyro-bias {b:?}: give three finite rates, X,Y,Z in rad/s");
    }
    anyhow::ensure!(a.change_turn_s.is_finite() && (0.0..=10.0).contains(&a.change_turn_s), "--change-turn-s {}: must be from 0 (instant, unseen) to 10 s", a.change_turn_s);
    anyhow::ensure!(a.change_gap_s.is_finite() && (0.0..=120.0).contains(&a.change_gap_s), "--change-gap-s {}: must be from 0 (no gap) to 120 s", a.change_gap_s);
    anyhow::ensure!(a.change_gap_s == 0.0 || !(a.change_turn_s > 0.0 || a.restart_mid_drive.is_some()), "--change-gap-s turns the box while nothing is logged: --change-turn-s and --restart-mid-drive do not combine with it");
    anyhow::ensure!(!(a.reset_at_change && a.change_turn_s > 0.0), "--reset-at-change and --change-turn-s measure different things (a fresh start, a turn the gyro sees): give one");
    anyhow::ensure!(a.restart_mid_drive.is_none() || !(a.reset_at_change || a.change_turn_s > 0.0), "--restart-mid-drive makes no mid-drive change runs: --reset-at-change and --change-turn-s do not apply");
    anyhow::ensure!(!(a.change_at_stop && a.restart_mid_drive.is_some()), "--restart-mid-drive makes no mid-drive change runs: --change-at-stop does not apply");
    anyhow::ensure!(!(a.level_from_drive_mean && a.restart_mid_drive.is_some()), "--level-from-drive-mean and --restart-mid-drive both choose how the levelling starts: give one");
    let mut cfg = cfg;
    if a.level_from_drive_mean {
        // The warm start's machinery, with the whole time constant as weight
        // and no first-sample check.
        cfg.preprocess.level.warm_start_s = cfg.preprocess.level.tau_s;
        cfg.preprocess.level.warm_start_max_deg = 90.0;
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("{}: cannot create", a.out.display()))?;

    let bar = ProgressBar::new(files.len() as u64);
    bar.set_style(ProgressStyle::with_template("{spinner} eval [{bar:30}] {pos}/{len} drives {msg} ({elapsed})").unwrap().progress_chars("=> "));
    let mut runs: Vec<Run> = Vec::new();
    // Each constant run's drive-off, how long the drives that start
    // standing stood, and the drives left out of that timing.
    let (mut run_drive_off, mut standing_start, mut no_drive_off) = (Vec::new(), Vec::new(), Vec::new());
    let mut change_runs: Vec<Run> = Vec::new();
    let mut skipped = Vec::new();
    let mut rows = Vec::new();
    let mut n_drives = 0;
    // With --change-at-stop: how long each drive's car stood on after the
    // change, and when each change run's car drove off.
    let (mut stood_on, mut change_drive_off) = (Vec::new(), Vec::new());
    for f in &files {
        let name = f.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        bar.set_message(name.clone());
        if let (Some(sp), Some(sub)) = (&split, a.subset) {
            if sp.subset_of(&name) != Some(sub) {
                bar.inc(1);
                continue;
            }
        }
        let mut drive = load_drive(f, &a.csv)?;
        drive.meta.name = name.clone();
        if let Some(b) = &a.gyro_bias {
            for s in &mut drive.samples {
                for (g, b) in s.gyro.iter_mut().zip(b) {
                    *g += b;
                }
            }
        }
        let Some(base) = drive.meta.base_mount_deg() else {
            skipped.push(format!("{}: no known or reference mounting", f.display()));
            bar.inc(1);
            continue;
        };
        let mut seed = None;
        if a.level_from_drive_mean {
            seed = mean_specific_force(&drive.samples).map(|m| LevelState { up: m.normalize().into(), g_m_s2: m.norm(), levelled_s: 0.0 });
        }
        if let Some(restart) = a.restart_mid_drive {
            let Some((second, state)) = restart_at_half(&drive, &cfg) else {
                skipped.push(format!("{}: its first half is too short to leave a level state (--restart-mid-drive)", f.display()));
                bar.inc(1);
                continue;
            };
            drive = second;
            seed = (restart == Restart::Warm).then_some(state);
        }
        // Where the change comes: half the drive (before any gap is cut out
        // of it), or with --change-at-stop the middle of a standstill.
        let half = drive.duration_s() / 2.0;
        let (mut at, mut drive_off) = (half, None);
        if a.change_at_stop {
            let Some((start, end)) = stop_near(&drive, half) else {
                let why = if drive.has_speed() { format!("no standstill of {STOP_MIN_S} s with 15 s of data before and after it") } else { "no reference speed to find a standstill by".into() };
                skipped.push(format!("{}: {why} (--change-at-stop)", f.display()));
                bar.inc(1);
                continue;
            };
            at = (start + end) / 2.0;
            stood_on.push(end - at);
            drive_off = Some(end + a.change_gap_s);
            if a.change_gap_s > 0.0 {
                drive = drive.with_gap(at, a.change_gap_s);
            }
        } else if a.change_gap_s > 0.0 {
            drive = drive.without(half, a.change_gap_s);
        }
        n_drives += 1;
        let group = f.parent().and_then(|p| p.file_name()).map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(a.seed ^ fnv1a(&name));
        let mut drive_runs = Vec::new();
        for _ in 0..a.rotations {
            let rot: f64 = rng.gen_range(-90.0..=90.0);
            drive_runs.push(run_drive(&drive, &group, base, rot, None, seed, &cfg, &factory).map_err(anyhow::Error::msg)?);
        }
        // Mid-drive change: a second rotation at least 30° away, at half the
        // drive (one run), or at a standstill (one run per rotation).
        for _ in 0..if a.change_at_stop { a.rotations } else { 1 } {
            let first: f64 = rng.gen_range(-90.0..=90.0);
            let second = loop {
                let s: f64 = rng.gen_range(-90.0..=90.0);
                if (s - first).abs() >= 30.0 {
                    break s;
                }
            };
            // A change run needs 15 s of data before the change and after it
            // (after the gap, with one).
            if at >= 15.0 && at + a.change_gap_s + 15.0 <= drive.duration_s() && a.restart_mid_drive.is_none() {
                // With a gap, the box is turned while nothing is logged: the new
                // mounting holds from the first sample after it.
                let change = Change { at_s: at + a.change_gap_s, second_deg: second, reset: a.reset_at_change, turn_s: a.change_turn_s };
                change_runs.push(run_drive(&drive, &group, base, first, Some(change), None, &cfg, &factory).map_err(anyhow::Error::msg)?);
                change_drive_off.extend(drive_off);
            }
        }
        let errs: Vec<f64> = drive_runs.iter().flat_map(|r| r.steps.iter().filter_map(|s| s.err())).collect();
        let finals: Vec<f64> = drive_runs.iter().map(|r| r.steps.last().and_then(|s| s.err()).unwrap_or(180.0)).collect();
        rows.push(DriveRow {
            drive: name,
            group,
            duration_s: drive.duration_s(),
            base_deg: base,
            mount_known: drive.meta.mount_known,
            mae: if errs.is_empty() { f64::NAN } else { errs.iter().sum::<f64>() / errs.len() as f64 },
            final_abs_err_mean: finals.iter().sum::<f64>() / finals.len().max(1) as f64,
            worst_final_abs_err: finals.iter().copied().fold(0.0, f64::max),
            rotation_spread_deg: {
                let rel: Vec<f64> = drive_runs.iter().filter_map(|r| r.steps.last().and_then(|s| s.yaw_deg).map(|y| angle_diff_deg(y, r.rotation_deg))).collect();
                match rel.first() {
                    Some(&r0) => {
                        let d: Vec<f64> = rel.iter().map(|r| angle_diff_deg(*r, r0)).collect();
                        d.iter().copied().fold(f64::MIN, f64::max) - d.iter().copied().fold(f64::MAX, f64::min)
                    }
                    None => f64::NAN,
                }
            },
        });
        if !a.no_plots {
            if let Some(r) = drive_runs.first() {
                let p = a.out.join("drives").join(format!("{}.png", r.drive));
                crate::plot::drive_plot(r, &p)?;
            }
            if let Some(r) = change_runs.last().filter(|r| r.drive == drive.meta.name) {
                let p = a.out.join("drives").join(format!("{}_change.png", r.drive));
                crate::plot::drive_plot(r, &p)?;
            }
        }
        let drive_off = drive.drive_off_s();
        standing_start.extend(drive_off.filter(|&t| t > 0.0));
        if drive_off.is_none() {
            let why = if drive.has_speed() { format!("its reference speed never reaches {} m/s", mountnet_core::drive::STANDING_M_S) } else { "no reference speed".into() };
            no_drive_off.push(format!("{}: {why}", drive.meta.name));
        }
        run_drive_off.extend(std::iter::repeat_n(drive_off, drive_runs.len()));
        runs.extend(drive_runs);
        bar.inc(1);
    }
    bar.finish_and_clear();
    // Every skipped drive says why; with none evaluated, the reasons are the error.
    anyhow::ensure!(!runs.is_empty(), "{}: no drive could be evaluated{}", a.data.display(), if skipped.is_empty() { String::new() } else { format!(" (skipped {})", skipped.join("; ")) });

    let (overall, by_group) = summarise_by_group(&runs);
    let from_drive_off = DriveOff::of(&runs, &run_drive_off, standing_start, no_drive_off);
    let change = summarise_change(&change_runs.iter().collect::<Vec<_>>());
    // The same runs, timed from driving off.
    let change_from_drive_off: Vec<Run> = change_runs.iter().zip(&change_drive_off).map(|(r, &t)| Run { change: r.change.map(|(_, d)| (t, d)), ..r.clone() }).collect();
    let curve = error_curve(&runs, CURVE_S);
    let report = Report {
        estimator: a.model.label(),
        subset: a.subset.map(|s| format!("{s:?}").to_lowercase()),
        seed: a.seed,
        rotations: a.rotations,
        data: a.data.display().to_string(),
        drives: n_drives,
        skipped,
        overall,
        by_group,
        from_drive_off,
        change,
        reset_at_change: a.reset_at_change,
        change_turn_s: a.change_turn_s,
        change_gap_s: a.change_gap_s,
        change_at_stop: a.change_at_stop.then_some(stood_on),
        change_from_drive_off: a.change_at_stop.then(|| summarise_change(&change_from_drive_off.iter().collect::<Vec<_>>())),
        gyro_bias_rad_s: a.gyro_bias.clone(),
        restart_mid_drive: a.restart_mid_drive.map(|r| (r, WarmCounts::of(&runs))),
        level_from_drive_mean: a.level_from_drive_mean.then(|| WarmCounts::of(&runs)),
        per_drive: rows,
        error_curve: curve,
    };
    print_report(&report);
    let json_path = a.out.join("eval.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&report)?).with_context(|| format!("{}: cannot write", json_path.display()))?;
    if a.traces {
        #[derive(Serialize)]
        struct Traces<'a> {
            runs: &'a [Run],
            change_runs: &'a [Run],
        }
        let p = a.out.join("traces.json");
        std::fs::write(&p, serde_json::to_string(&Traces { runs: &runs, change_runs: &change_runs })?).with_context(|| format!("{}: cannot write", p.display()))?;
        eprintln!("wrote {}", p.display());
    }
    if !a.no_plots {
        let off = report.from_drive_off.as_ref().map(|d| d.error_curve.as_slice());
        crate::plot::error_curve_plot(&report.error_curve, off, &report.estimator, &a.out.join("error_vs_time.png"))?;
    }
    eprintln!("wrote {}{}", json_path.display(), if a.no_plots { String::new() } else { format!(", {}/error_vs_time.png and {}/drives/*.png", a.out.display(), a.out.display()) });
    Ok(())
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.1}")).unwrap_or_else(|| "never".into())
}

/// A median time in seconds, "8.0 s", or "never" (no unit then).
fn fmt_seconds(v: Option<f64>) -> String {
    v.map_or_else(|| "never".into(), |x| format!("{x:.1} s"))
}

fn print_summary_rows(name: &str, s: &Summary) {
    let at: Vec<String> = s.at.iter().map(|a| if a.n > 0 { format!("{:5.1}", a.mean) } else { "    -".into() }).collect();
    println!(
        "{name:<10} {:>4} | {:6.2} {:6.2} | {:6.2} {:6.2} | {:6.2} {:6.2} | {} | {:>6} {:>4.0}% | {:>6} {:>4.0}% | {:>4.0}%",
        s.runs,
        s.raw.mae, s.raw.rmse,
        s.smoothed.mae, s.smoothed.rmse,
        s.smoothed_after_60s.mae, s.smoothed_after_60s.rmse,
        at.join(" "),
        fmt_opt(s.under_4deg.median_s), s.under_4deg.fraction * 100.0,
        fmt_opt(s.under_8deg.median_s), s.under_8deg.fraction * 100.0,
        s.coverage * 100.0,
    );
}

fn print_report(r: &Report) {
    println!("estimator {} · {}{} · {} rotations each · seed {}", r.estimator, count(r.drives as u64, "drive"), r.subset.as_ref().map(|s| format!(" ({s} subset)")).unwrap_or_default(), r.rotations, r.seed);
    println!("{:<10} {:>4} | {:^13} | {:^13} | {:^13} | {:^23} | {:^12} | {:^12} | {:>5}", "", "runs", "raw", "smoothed", "smooth t>60s", "error at 5/10/20/30 s", "stay <4° med", "stay <8° med", "cover");
    println!("{:<10} {:>4} | {:>6} {:>6} | {:>6} {:>6} | {:>6} {:>6} | {:23} | {:>12} | {:>12} | {:>5}", "", "", "MAE", "RMSE", "MAE", "RMSE", "MAE", "RMSE", "", "(reached)", "(reached)", "t>5s");
    print_summary_rows("all", &r.overall);
    for (g, s) in &r.by_group {
        print_summary_rows(g, s);
    }
    // The errors at 5–30 s are over the runs that have an estimate by then.
    let counts: Vec<String> = r.overall.at.iter().map(|a| format!("{}/{}", a.n, a.of)).collect();
    println!("runs with an estimate at 5/10/20/30 s: {}", counts.join(" "));
    if let Some(t) = r.overall.pull_aways {
        let groups: Vec<String> = r.by_group.iter().filter_map(|(g, s)| s.pull_aways.map(|t| format!("{g} {} of {}", t.counted, t.counted + t.dropped()))).collect();
        println!("{t}, over the {} runs above (counted of seen: {})", r.overall.runs, groups.join(", "));
    }
    if let Some(d) = &r.from_drive_off {
        let mut s = d.standing_start_s.clone();
        s.sort_by(f64::total_cmp);
        let stood = match (s.first(), s.last()) {
            (Some(a), Some(b)) => format!("{} of them stood {a:.1}–{b:.1} s before driving off", s.len()),
            _ => "none stood before driving off".into(),
        };
        println!("the runs above timed from driving off (the first sample at {} m/s reference speed; {} of {}; {} evaluated, {stood}):", mountnet_core::drive::STANDING_M_S, d.runs, count(d.of as u64, "run"), count(r.drives as u64, "drive"));
        print_summary_rows("  all", &d.overall);
        for (g, s) in &d.by_group {
            print_summary_rows(&format!("  {g}"), s);
        }
        for l in &d.left_out {
            println!("  left out {l}");
        }
    }
    if let Some(stood) = &r.change_at_stop {
        let mut s = stood.clone();
        s.sort_by(f64::total_cmp);
        let median = s.get(s.len() / 2).map_or("-".into(), |m| format!("{m:.1}"));
        let range = s.first().zip(s.last()).map_or("-".into(), |(a, b)| format!("{a:.1}–{b:.1}"));
        println!("the change comes in the middle of a standstill (--change-at-stop{}): the car stood on for a median {median} s after it ({range} s over {})", if r.change_gap_s > 0.0 { format!(", after a {} s gap inserted there, for every run", r.change_gap_s) } else { String::new() }, count(s.len() as u64, "drive"));
    } else if r.change_gap_s > 0.0 {
        println!("every run loses {} s of data at half the drive (--change-gap-s): the runs above keep their mounting across the gap", r.change_gap_s);
    }
    if let Some(w) = &r.level_from_drive_mean {
        println!("levelling started settled on each drive's own mean specific force (--level-from-drive-mean, a diagnostic): {} of {}", w.used, count((w.used + w.rejected + w.cold) as u64, "run"));
    }
    if let Some((restart, w)) = &r.restart_mid_drive {
        println!("restarted at half of each drive, levelling {restart:?} (--restart-mid-drive; times from the restart): the levelling of {} of {} started from the saved level state ({} rejected it, {} started cold)", w.used, count((w.used + w.rejected + w.cold) as u64, "run"), w.rejected, w.cold);
    }
    let c = &r.change;
    if c.runs > 0 {
    println!(
        "mid-drive change ({}, ≥30°{}): back under 8° after median {} ({:.0}% recovered, {:.0}% within 10 s), MAE after change {:.2}°",
        count(c.runs as u64, "run"),
        if r.reset_at_change && r.change_gap_s > 0.0 {
            format!(", the box turned during a {} s gap in the data, reset at its end; times from its end", r.change_gap_s)
        } else if r.reset_at_change {
            ", reset at the change".to_string()
        } else if r.change_turn_s > 0.0 {
            format!(", the box turned in {} s, seen", r.change_turn_s)
        } else if r.change_gap_s > 0.0 {
            format!(", the box turned during a {} s gap in the data; times from its end", r.change_gap_s)
        } else {
            String::new()
        },
        fmt_seconds(c.back_under_8deg.median_s),
        c.back_under_8deg.fraction * 100.0,
        c.within_10s * 100.0,
        c.after_change.mae
    );
    }
    if let Some(c) = r.change_from_drive_off.as_ref().filter(|c| c.runs > 0) {
        println!(
            "the same timed from driving off (the standstill's end): back under 8° after median {} ({:.0}% within 10 s), MAE after driving off {:.2}°",
            fmt_seconds(c.back_under_8deg.median_s),
            c.within_10s * 100.0,
            c.after_change.mae
        );
    }
    println!("per drive (MAE of smoothed, mean |final error|, worst |final error|):");
    for d in &r.per_drive {
        println!("  {:<42} {:>7.1} s  MAE {:6.2}°  final {:6.2}°  worst {:6.2}°  rotation spread {:5.2}°", d.drive, d.duration_s, d.mae, d.final_abs_err_mean, d.worst_final_abs_err, d.rotation_spread_deg);
    }
    for s in &r.skipped {
        println!("skipped {s}");
    }
}
