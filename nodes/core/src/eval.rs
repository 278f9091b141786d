//! The paper's evaluation protocol (Table 1, Fig. 11) over drives with a
//! known (or reference) mounting: synthetic constant rotations, a mid-drive
//! change, and the metrics. No I/O: the CLI reads drives and writes reports.

use serde::Serialize;

use crate::convention::{angle_diff_deg, mean_specific_force, rotate_samples, rotate_samples_with_turn, rotation_about, wrap_deg};
use crate::level::{LevelState, WarmStart};
use crate::drive::Drive;
use crate::estimator::PullAways;
use crate::message::{EstimateState, YawEstimate};
use crate::pipeline::{EstimatorFactory, Pipeline, PipelineConfig};
use crate::preprocess::PreprocessStats;

/// Times at which the error is reported, seconds.
pub const REPORT_TIMES_S: [f64; 4] = [5.0, 10.0, 20.0, 30.0];

/// One 0.5 s step of a run.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct TraceStep {
    /// Seconds since the drive's first sample.
    pub t_s: f64,
    /// Raw estimator output, degrees.
    pub raw_deg: Option<f64>,
    /// Smoothed estimate, degrees.
    pub yaw_deg: Option<f64>,
    /// State.
    pub state: EstimateState,
    /// Confidence.
    pub confidence: f64,
    /// The true mounting at this step, degrees.
    pub truth_deg: f64,
}

impl TraceStep {
    /// Absolute error of the smoothed estimate, degrees.
    pub fn err(&self) -> Option<f64> {
        self.yaw_deg.map(|y| angle_diff_deg(y, self.truth_deg).abs())
    }
    /// Absolute error of the raw output, degrees.
    pub fn raw_err(&self) -> Option<f64> {
        self.raw_deg.map(|y| angle_diff_deg(y, self.truth_deg).abs())
    }
}

/// Convert pipeline estimates into trace steps with a truth function.
pub fn to_trace(est: &[YawEstimate], t0_ns: u64, truth: impl Fn(u64) -> f64) -> Vec<TraceStep> {
    let deg = |r: f32| r.is_finite().then(|| wrap_deg((r as f64).to_degrees()));
    est.iter()
        .map(|e| TraceStep {
            t_s: e.t_ns.saturating_sub(t0_ns) as f64 * 1e-9,
            raw_deg: deg(e.raw_yaw_rad),
            yaw_deg: deg(e.yaw_rad),
            state: e.state(),
            confidence: e.confidence as f64,
            truth_deg: truth(e.t_ns),
        })
        .collect()
}

/// One run: a drive under one synthetic mounting.
#[derive(Clone, Debug, Serialize)]
pub struct Run {
    /// Drive name.
    pub drive: String,
    /// Group (the drive's folder, e.g. `kitti`).
    pub group: String,
    /// Applied rotation, degrees.
    pub rotation_deg: f64,
    /// For a change run: (time of the change since start, second rotation), seconds and degrees.
    pub change: Option<(f64, f64)>,
    /// Steps.
    pub steps: Vec<TraceStep>,
    /// Preprocessing counters.
    pub stats: PreprocessStats,
    /// What became of the estimator's pull-aways from rest, if it has them
    /// ([`crate::estimator::Estimator::pull_away_tally`]).
    pub pull_aways: Option<PullAways>,
    /// How the levelling started.
    #[serde(skip)]
    pub warm_start: WarmStart,
}

/// A mid-drive change of the mounting, for [`run_drive`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Change {
    /// When, seconds after the drive's first sample.
    pub at_s: f64,
    /// The rotation from then on, degrees (the first is the run's rotation).
    pub second_deg: f64,
    /// Reset the alignment at the change, as a reset command from the user
    /// who re-mounted the box would ([`Pipeline::reset_alignment`]).
    pub reset: bool,
    /// The box is turned by hand over this many seconds from `at_s`, and
    /// the gyro sees it ([`rotate_samples_with_turn`]); 0 = instant and
    /// unseen, as if nothing had been logged while it was turned.
    pub turn_s: f64,
}

/// Run one drive with a constant rotation, or with a [`Change`].
/// `level_seed`: a saved level state to warm-start the levelling from (see
/// [`crate::level::Leveler::warm_start`]), in the drive's unrotated sensor
/// frame; it is turned with the run's first rotation, as the state a box
/// mounted at that rotation would have saved.
#[allow(clippy::too_many_arguments)]
pub fn run_drive(
    drive: &Drive,
    group: &str,
    base_deg: f64,
    rotation_deg: f64,
    change: Option<Change>,
    level_seed: Option<LevelState>,
    cfg: &PipelineConfig,
    factory: EstimatorFactory<'_>,
) -> Result<Run, String> {
    let level_seed = level_seed.and_then(|s| {
        let axis = mean_specific_force(&drive.samples)?;
        let up = rotation_about(&axis, rotation_deg) * nalgebra::Vector3::from(s.up);
        Some(LevelState { up: up.normalize().into(), ..s })
    });
    let mut samples = drive.samples.clone();
    let t0 = samples.first().map(|s| s.t_ns).unwrap_or(0);
    let t_change = change.map(|c| t0 + (c.at_s * 1e9) as u64);
    let ok = match (change, t_change) {
        (Some(c), Some(tc)) => rotate_samples_with_turn(&mut samples, rotation_deg, c.second_deg, tc, c.turn_s),
        _ => rotate_samples(&mut samples, rotation_deg),
    };
    if !ok {
        return Err(format!("{}: no finite sample to rotate", drive.meta.name));
    }
    let mut p = Pipeline::with_factory(cfg, factory)?;
    if let Some(seed) = level_seed {
        p.warm_start_level(seed);
    }
    let est = match (change, t_change) {
        (Some(c), Some(tc)) if c.reset => {
            // Samples in file order: the reset comes at the first one from the change on.
            let at = samples.iter().position(|s| s.t_ns >= tc).unwrap_or(samples.len());
            let mut est = p.run(&samples[..at]);
            p.reset_alignment();
            est.extend(p.run(&samples[at..]));
            est
        }
        _ => p.run(&samples),
    };
    let change = change.map(|c| (c.at_s, c.second_deg));
    let truth = |t: u64| match (change, t_change) {
        (Some((_, second)), Some(tc)) if t >= tc => wrap_deg(base_deg + second),
        _ => wrap_deg(base_deg + rotation_deg),
    };
    Ok(Run {
        drive: drive.meta.name.clone(),
        group: group.to_string(),
        rotation_deg,
        change,
        steps: to_trace(&est, t0, truth),
        stats: *p.stats(),
        pull_aways: p.pull_away_tally(),
        warm_start: p.warm_start_outcome(),
    })
}

/// MAE and RMSE of a set of absolute errors.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct ErrorStats {
    /// Mean absolute error, degrees.
    pub mae: f64,
    /// Root mean square error, degrees.
    pub rmse: f64,
    /// Number of errors.
    pub n: usize,
}

impl ErrorStats {
    /// Statistics of `errs` (NaN when empty).
    pub fn of(errs: impl Iterator<Item = f64>) -> ErrorStats {
        let (mut s, mut s2, mut n) = (0.0, 0.0, 0usize);
        for e in errs {
            s += e;
            s2 += e * e;
            n += 1;
        }
        if n == 0 {
            return ErrorStats { mae: f64::NAN, rmse: f64::NAN, n };
        }
        ErrorStats { mae: s / n as f64, rmse: (s2 / n as f64).sqrt(), n }
    }
}

/// Error of the smoothed estimate at time `t` (the last step at or before `t`).
pub fn error_at(steps: &[TraceStep], t: f64) -> Option<f64> {
    steps.iter().take_while(|s| s.t_s <= t + 1e-9).last().and_then(|s| s.err())
}

/// The time after which the smoothed error stays under `thr` until the end
/// of `steps`; `None` if it is not under at the end.
pub fn time_to_stay_under(steps: &[TraceStep], thr: f64) -> Option<f64> {
    let last = steps.last()?;
    if last.err().is_none_or(|e| e >= thr) {
        return None;
    }
    let mut t = steps.first()?.t_s;
    for w in steps.windows(2) {
        if w[0].err().is_none_or(|e| e >= thr) {
            t = w[1].t_s;
        }
    }
    Some(t)
}

/// Median and fraction reached of a set of convergence times (`None` = never).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct TimeStats {
    /// Median over runs, seconds (`None` if fewer than half reached it).
    pub median_s: Option<f64>,
    /// Mean over the runs that reached it, seconds.
    pub mean_reached_s: Option<f64>,
    /// Fraction of runs that reached it.
    pub fraction: f64,
    /// Number of runs.
    pub n: usize,
}

impl TimeStats {
    /// Statistics of `times`.
    pub fn of(times: &[Option<f64>]) -> TimeStats {
        let n = times.len();
        if n == 0 {
            return TimeStats::default();
        }
        let mut v: Vec<f64> = times.iter().map(|t| t.unwrap_or(f64::INFINITY)).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        let med = if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) };
        let reached: Vec<f64> = times.iter().flatten().copied().collect();
        TimeStats {
            median_s: med.is_finite().then_some(med),
            mean_reached_s: (!reached.is_empty()).then(|| reached.iter().sum::<f64>() / reached.len() as f64),
            fraction: reached.len() as f64 / n as f64,
            n,
        }
    }
}

/// Mean and standard deviation of the error at one time.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct AtTime {
    /// Time, seconds.
    pub t_s: f64,
    /// Mean absolute error over the runs with an estimate, degrees.
    pub mean: f64,
    /// Standard deviation, degrees.
    pub std: f64,
    /// Runs with an estimate at this time.
    pub n: usize,
    /// Runs long enough to reach this time.
    pub of: usize,
}

/// Error vs time across runs on a 0.5 s grid up to `t_max` (the paper's Fig. 11).
pub fn error_curve(runs: &[Run], t_max: f64) -> Vec<AtTime> {
    let mut out = Vec::new();
    let mut t = 0.5;
    while t <= t_max + 1e-9 {
        let mut errs = Vec::new();
        let mut of = 0;
        for r in runs {
            if r.steps.last().is_some_and(|s| s.t_s >= t - 1e-9) {
                of += 1;
                if let Some(e) = error_at(&r.steps, t) {
                    errs.push(e);
                }
            }
        }
        if of > 0 {
            let n = errs.len();
            let mean = if n > 0 { errs.iter().sum::<f64>() / n as f64 } else { f64::NAN };
            let std = if n > 0 { (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n as f64).sqrt() } else { f64::NAN };
            out.push(AtTime { t_s: t, mean, std, n, of });
        }
        t += 0.5;
    }
    out
}

/// The Table 1 metrics and convergence figures of a set of constant-rotation runs.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Summary {
    /// Runs summarised.
    pub runs: usize,
    /// Raw output.
    pub raw: ErrorStats,
    /// Smoothed output.
    pub smoothed: ErrorStats,
    /// Smoothed output at t > 60 s.
    pub smoothed_after_60s: ErrorStats,
    /// Smoothed error at 5, 10, 20 and 30 s.
    pub at: Vec<AtTime>,
    /// Time until the error stays under 4°.
    pub under_4deg: TimeStats,
    /// Time until the error stays under 8°.
    pub under_8deg: TimeStats,
    /// Fraction of the steps after the first 5 s that carry an estimate (an
    /// estimator that withholds its answer scores its errors on fewer steps).
    pub coverage: f64,
    /// What became of the pull-aways from rest, over the runs that have them.
    pub pull_aways: Option<PullAways>,
}

/// Summarise constant-rotation runs.
pub fn summarise(runs: &[&Run]) -> Summary {
    let all = || runs.iter().flat_map(|r| r.steps.iter());
    let at = REPORT_TIMES_S
        .iter()
        .map(|&t| {
            // Only the runs that reach `t`: a shorter run's last error is not its error at `t`.
            let reach: Vec<&&Run> = runs.iter().filter(|r| r.steps.last().is_some_and(|s| s.t_s >= t - 1e-9)).collect();
            let of = reach.len();
            let errs: Vec<f64> = reach.iter().filter_map(|r| error_at(&r.steps, t)).collect();
            let n = errs.len();
            let mean = if n > 0 { errs.iter().sum::<f64>() / n as f64 } else { f64::NAN };
            let std = if n > 0 { (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n as f64).sqrt() } else { f64::NAN };
            AtTime { t_s: t, mean, std, n, of }
        })
        .collect();
    let t4: Vec<Option<f64>> = runs.iter().map(|r| time_to_stay_under(&r.steps, 4.0)).collect();
    let t8: Vec<Option<f64>> = runs.iter().map(|r| time_to_stay_under(&r.steps, 8.0)).collect();
    Summary {
        runs: runs.len(),
        raw: ErrorStats::of(all().filter_map(|s| s.raw_err())),
        smoothed: ErrorStats::of(all().filter_map(|s| s.err())),
        smoothed_after_60s: ErrorStats::of(all().filter(|s| s.t_s > 60.0).filter_map(|s| s.err())),
        at,
        under_4deg: TimeStats::of(&t4),
        under_8deg: TimeStats::of(&t8),
        coverage: {
            let due = all().filter(|s| s.t_s >= 5.0).count();
            all().filter(|s| s.t_s >= 5.0 && s.yaw_deg.is_some()).count() as f64 / due.max(1) as f64
        },
        pull_aways: runs.iter().filter_map(|r| r.pull_aways).reduce(|mut a, b| {
            a += b;
            a
        }),
    }
}

/// Results of the mid-drive change test.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ChangeSummary {
    /// Runs.
    pub runs: usize,
    /// Time from the change until the error stays under 8°.
    pub back_under_8deg: TimeStats,
    /// Smoothed error over the second half.
    pub after_change: ErrorStats,
    /// Fraction of the runs back under 8° within 10 s of the change (and staying there).
    pub within_10s: f64,
}

/// Summarise change runs.
pub fn summarise_change(runs: &[&Run]) -> ChangeSummary {
    let mut times = Vec::new();
    let mut errs = Vec::new();
    for r in runs {
        let Some((tc, _)) = r.change else { continue };
        let after: Vec<TraceStep> = r.steps.iter().filter(|s| s.t_s >= tc).copied().collect();
        times.push(time_to_stay_under(&after, 8.0).map(|t| t - tc));
        errs.extend(after.iter().filter_map(|s| s.err()));
    }
    let within = times.iter().filter(|t| t.is_some_and(|t| t <= 10.0)).count();
    ChangeSummary {
        runs: times.len(),
        within_10s: within as f64 / times.len().max(1) as f64,
        back_under_8deg: TimeStats::of(&times),
        after_change: ErrorStats::of(errs.into_iter()),
    }
}

/// A stable 64-bit FNV-1a hash (for per-drive seeds that do not depend on the drive set).
pub fn fnv1a(s: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in s.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(t: f64, err: Option<f64>) -> TraceStep {
        TraceStep { t_s: t, raw_deg: err, yaw_deg: err, state: EstimateState::Tracking, confidence: 1.0, truth_deg: 0.0 }
    }

    #[test]
    fn stay_under_takes_the_last_crossing() {
        let s = vec![step(5.0, None), step(5.5, Some(3.0)), step(6.0, Some(9.0)), step(6.5, Some(2.0)), step(7.0, Some(1.0))];
        assert_eq!(time_to_stay_under(&s, 4.0), Some(6.5));
        assert_eq!(time_to_stay_under(&s, 10.0), Some(5.5));
        assert_eq!(time_to_stay_under(&s[..3], 4.0), None);
        assert_eq!(error_at(&s, 6.2), Some(9.0));
        let t = TimeStats::of(&[Some(1.0), None, Some(3.0)]);
        assert_eq!(t.median_s, Some(3.0));
        assert!((t.fraction - 2.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn the_error_at_a_time_counts_only_the_runs_that_reach_it() {
        // A 12 s run that ends 50° off must not count as "50° at 20 s".
        let run = |steps: Vec<TraceStep>| Run { drive: "d".into(), group: "g".into(), rotation_deg: 0.0, change: None, steps, stats: Default::default(), pull_aways: None, warm_start: WarmStart::Cold };
        let long = run((1..=60).map(|k| step(k as f64 * 0.5, Some(2.0))).collect());
        let short = run((1..=24).map(|k| step(k as f64 * 0.5, Some(50.0))).collect());
        let s = summarise(&[&long, &short]);
        let at = |t: f64| s.at.iter().find(|a| a.t_s == t).unwrap();
        assert_eq!((at(10.0).n, at(10.0).of), (2, 2));
        assert!((at(10.0).mean - 26.0).abs() < 1e-9);
        assert_eq!((at(20.0).n, at(20.0).of), (1, 1), "the short run was counted at 20 s");
        assert!((at(20.0).mean - 2.0).abs() < 1e-9);
        // The error curve agrees with the summary at the reported times.
        let c = error_curve(&[long, short], 20.0);
        let c20 = c.iter().find(|a| (a.t_s - 20.0).abs() < 1e-9).unwrap();
        assert_eq!((c20.n, c20.of), (1, 1));
    }
}
