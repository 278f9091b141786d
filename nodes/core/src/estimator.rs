//! The estimator trait and the classical, GNSS-free estimator.

use serde::{Deserialize, Serialize};

use crate::box_turn::BoxTurn;
use crate::convention::wrap_pi;
use crate::preprocess::OUTPUT_RATE_HZ;
use crate::window::{moving_average, MotionConfig, Window, CHANNELS, WINDOW_LEN};

/// What an estimator says after one window.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Evidence {
    /// Yaw mounting angle, radians in (-π, π]; `None` when there is no estimate yet.
    pub yaw_rad: Option<f64>,
    /// Evidence vector: (cos ψ, sin ψ) scaled by the weight of this output.
    pub vector: [f64; 2],
    /// Axis evidence on the doubled angle: (cos 2ψ, sin 2ψ) scaled by its
    /// weight (the forward axis without its sign); zero when there is none.
    pub axis: [f64; 2],
    /// Confidence in [0, 1].
    pub confidence: f64,
    /// The estimator detected a re-mount at this step and restarted its
    /// statistics; what came before is about the old mounting.
    pub remount: bool,
    /// `confidence` is about the estimator's accumulated estimate, not only
    /// this window (the classical estimator's statistics span minutes); the
    /// smoother then publishes it as it is ([`crate::message::RAW_FLAG_ACCUMULATED`]).
    pub accumulated: bool,
}

/// A yaw mounting estimator: one call per 0.5 s window.
///
/// Implementations hold no I/O and read no clock; all time comes in the window.
pub trait Estimator: Send {
    /// Short name (`classical`, `mountnet`).
    fn name(&self) -> &'static str;
    /// Update with a window; `moving` tells whether the vehicle moved during it.
    fn update(&mut self, window: &Window, moving: bool) -> Evidence;
    /// Forget everything learned (alignment reset).
    fn reset(&mut self);
    /// What became of the pull-aways from rest so far
    /// ([`ClassicalConfig::pull_away_s`]), for the last log line,
    /// `mountnet estimate` and `mountnet eval`; none where the estimator
    /// has no such evidence or it is off (none by default).
    fn pull_away_tally(&self) -> Option<PullAways> {
        None
    }
    /// The motion detector's thresholds that tell `moving`, for an
    /// estimator that also tests part of a window by them (the classical
    /// estimator's still start, [`ClassicalConfig::pull_away_still_start_s`]).
    /// The inference stage passes its own; nothing by default.
    fn use_motion(&mut self, _motion: &MotionConfig) {}
}

/// Parameters of [`Classical`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClassicalConfig {
    /// Memory of the accumulated statistics, seconds of driving (exponential forgetting).
    pub memory_s: f64,
    /// Samples with |yaw rate| below this count as driving straight, rad/s.
    pub straight_rad_s: f64,
    /// Correlation length of the 20 Hz samples, in samples (scales the variances).
    pub correlation_samples: f64,
    /// The 1-σ angle at which confidence is 0.5, degrees.
    pub confidence_sigma_deg: f64,
    /// No estimate until the turn evidence alone is better than this 1-σ, degrees.
    pub min_turn_sigma_deg: f64,
    /// Memory of the short-term statistics used to detect a re-mount, seconds
    /// of driving (0 turns this detector off).
    pub change_memory_s: f64,
    /// A re-mount is declared when the short-term estimate differs from the
    /// long-term one by more than this, degrees, and by `change_sigmas` σ
    /// of both ...
    pub change_deg: f64,
    /// ... (the σ of both summed) ...
    pub change_sigmas: f64,
    /// ... for this many consecutive steps.
    pub change_steps: u32,
    /// Re-mount detection from restarted statistics: a fresh set of
    /// statistics starts every this many seconds of driving (0 = off) and
    /// accumulates with the long memory, as after a reset. Each is compared
    /// with the long-term estimate like the short-term one (`change_deg`,
    /// with its own `change_restart_sigmas` and `change_restart_steps`); the
    /// one that disagrees replaces the long-term statistics. A set started
    /// after the re-mount holds no sample of the old mounting, which the
    /// short-term statistics' memory always does.
    pub change_restart_s: f64,
    /// ... and this many are kept (1 to [`MAX_RESTARTS`]), so that the oldest
    /// began `change_restart_s × change_restarts` seconds of driving ago.
    pub change_restarts: u32,
    /// `change_sigmas` for the restarted statistics. A young set's σ is
    /// too small (the first estimates of a drive are often tens of degrees
    /// off at a σ of a few), so it needs more σ to count.
    pub change_restart_sigmas: f64,
    /// `change_steps` for the restarted statistics.
    pub change_restart_steps: u32,
    /// A gap in the data of at least this many seconds starts a fresh set
    /// of statistics in a restarted slot, whether or not `change_restart_s`
    /// schedules any (0 = off). While nothing is logged the box may have
    /// been re-mounted, and the gyro cannot have seen it: the set holds no
    /// sample from before the gap, and replaces the long-term statistics at
    /// its first step of disagreement by `change_deg` and
    /// `gap_restart_sigmas` σ.
    pub gap_restart_s: f64,
    /// `change_sigmas` for the set started after a gap. A re-mount is far
    /// likelier across a gap than at any moment of driving, so one step of
    /// disagreement decides (no run of steps, unlike `change_restart_steps`).
    /// Default 6 σ since stop 23, when the level began to survive a gap
    /// ([`crate::level::Leveler::restart`]); it was 15 σ before, because a
    /// fresh set over a levelling that started cold after the gap was often
    /// tens of degrees off at a small σ and switched when nothing was
    /// re-mounted (see docs/estimator-notes.md, "A re-mount hidden in a gap").
    pub gap_restart_sigmas: f64,
    /// Vertical-curvature evidence: the band-pass applied to a_z and the
    /// horizontal rates before they are correlated, length of the high-pass
    /// box, seconds (at most 12.8).
    pub vertical_highpass_s: f64,
    /// ... and length of the low-pass box, seconds (at most 3.2).
    pub vertical_lowpass_s: f64,
    /// Correlation length of the vertical evidence of successive 0.5 s steps,
    /// in steps (scales its variance); 0, the default, turns the vertical
    /// evidence off (on the training and validation drives it did not
    /// improve the eval; see docs/estimator-notes.md, "Vertical-curvature
    /// evidence").
    pub vertical_correlation_steps: f64,
    /// Without turn evidence, the axis is given a sign only when the vote of
    /// the vertical and pull-away evidence (each one's component along the
    /// axis over its σ) exceeds this.
    pub vertical_min_vote: f64,
    /// Which statistics give the estimate: `turns` (the turn, straight-axis
    /// and vertical statistics above), `kinematic` (a least-squares fit of
    /// a_lat = speed × yaw rate, the speed integrated from a_long) or `both`
    /// (fused; the default).  See [`ClassicalMethod`].
    pub method: ClassicalMethod,
    /// Kinematic method: length of a segment over which the forward
    /// acceleration is integrated into a speed (with its own unknown start
    /// speed), seconds of driving.
    pub kinematic_segment_s: f64,
    /// Kinematic method: the forward sign needs the fitted mean speed to be
    /// positive by this many σ.
    pub kinematic_min_vote: f64,
    /// Method `both`: the two estimates are fused when they differ by less
    /// than this many σ (of both); beyond, the kinematic one is used alone.
    pub kinematic_gate_sigmas: f64,
    /// Kinematic method: give each segment its own constant lateral force
    /// (eliminated like its start speed), so that a lateral accelerometer
    /// bias and a yaw-rate bias do not fit as a speed.
    pub kinematic_bias: bool,
    /// Kinematic method: no estimate until the fit holds this many seconds
    /// of moving samples (at least 1 s; default 5 s, one window). The first
    /// window of a drive brings 5 s at once, but after a reset, or when the
    /// drive starts standing still, the statistics grow by one step's 0.5 s
    /// at a time, and a fit of 1 s is often wrong (see docs/estimator-notes.md,
    /// "A reset at the change").
    pub kinematic_min_s: f64,
    /// Kinematic method: a segment whose yaw rate varies by no more than
    /// this, rad/s (its standard deviation in the segment after the
    /// low-pass; its RMS without `kinematic_bias`), gives no speed and no
    /// sign, only its axis (0 = off). Below the gyro's noise floor the yaw
    /// rate's variation is no turn: an idling engine shakes the box with a
    /// lateral force and a yaw rate that are correlated, which the fit
    /// would read as a speed (see docs/estimator-notes.md, "The yaw-rate noise floor").
    pub kinematic_min_yaw_std_rad_s: f64,
    /// Kinematic method: each segment also has its own levelling error, a
    /// horizontal force g·tilt that is constant in the ground's frame, so
    /// that in the box's it turns by −yaw as the car turns (a leveller that
    /// started while the car accelerated or turned holds one for its first
    /// minute). Its two components are eliminated like the start speed,
    /// with a ridge worth this many seconds of samples (0 = off; default
    /// 0.15 since stop 22's turn axis in the levelling, 0.5 before, when a
    /// weaker one let a car pulling away from a stop fit as a tilt; see
    /// docs/estimator-notes.md, "The levelling error's force").
    pub kinematic_tilt_ridge_s: f64,
    /// Low-pass the samples that enter the turn, straight-axis and
    /// kinematic statistics with a causal moving average of this length,
    /// seconds (0 = off; at most 5; default 0.5).  Vehicle dynamics are
    /// below 1 Hz; an idling engine shakes the box at several Hz, with a
    /// lateral force and a yaw rate that are correlated, which the
    /// kinematic fit reads as a speed and the turn statistic as a turn.
    pub lowpass_s: f64,
    /// No turn estimate until the statistics hold this much turning (samples
    /// with |yaw rate| ≥ `straight_rad_s`), seconds of driving: sensor noise
    /// alone, which the low-pass correlates, must not give a direction.
    pub min_turning_s: f64,
    /// Method `both`: without a kinematic estimate, the turn statistic counts
    /// only once the statistics hold this much turning, seconds of driving
    /// (the straight axis and the vertical evidence count as before). A car
    /// that brakes through its first, one-sided turn has a forward force
    /// correlated with the yaw rate, which biases the turn statistic towards
    /// forward; the kinematic fit tells the two apart.
    pub turns_alone_min_turning_s: f64,
    /// A re-mount the gyro saw ([`crate::box_turn`]): a rotation about up
    /// of at least this many degrees (0 = off), over at most `box_turn_max_s`,
    /// during which the horizontal force integrates to less than
    /// `box_turn_force_ratio` of what a car turning at its tightest would
    /// feel ([`crate::box_turn::Spin::is_box_turn`]), is the box turning in
    /// its holder, not the car: every statistic is turned with it, and the
    /// output says re-mount ([`Evidence::remount`]).
    pub box_turn_deg: f64,
    /// ... seconds above [`crate::box_turn::SPIN_RAD_S`] at most (a longer
    /// turn is the car's) ...
    pub box_turn_max_s: f64,
    /// ... or at most this, seconds, for a rotation that starts while the
    /// car stands (the last window was still, and the car has not driven
    /// off since): a standing car cannot turn, so a slow, careful re-mount
    /// is a box turn too. It must still feel less force than a car's turn
    /// would. Default 20 s; at most `box_turn_max_s` is the same as off.
    pub box_turn_max_at_rest_s: f64,
    /// ... and the share of the least velocity change a car's turn would
    /// have that a box turn may have at most.
    pub box_turn_force_ratio: f64,
    /// Pulling away from rest: after a window the motion detector calls
    /// still, the horizontal force of the first this many seconds of driving
    /// is integrated, turned with the yaw the car turns meanwhile, into the
    /// velocity the car then has in the box's frame, which points forward,
    /// sign included, without any turn (0 = off). It is counted 5.5 s after
    /// the start (a window and a step), if the car is still moving then.
    /// The guards are in docs/estimator-notes.md ("Pulling away from rest"); a car
    /// that backs out of a parking space for good gives the opposite sign.
    pub pull_away_s: f64,
    /// ... it counts when that velocity is at least this, m/s (a creep of
    /// a few cm/s says nothing), and the speed did not fall under half its
    /// peak on the way ...
    pub pull_away_min_speed_m_s: f64,
    /// ... if the box shook at rest (the vertical force's deviation) at
    /// most this share of what it shook while pulling away ...
    pub pull_away_max_shake_ratio: f64,
    /// ... and each counts as a direction with this 1-σ, degrees.
    pub pull_away_sigma_deg: f64,
    /// A pull-away from a shorter standstill: when the first window after a
    /// gap in the data (or at the start) is moving, its first this many
    /// seconds or more may stand for the still window, if they pass the
    /// motion detector's thresholds as still ([`MotionConfig::still_prefix`],
    /// with `motion.lowpass_s` as the detector; the defaults until
    /// [`Estimator::use_motion`]); the pull-away then starts where they end: the
    /// box was just switched on, and the car drives off within 5 s. Default
    /// 2 s (0 = off; at most 4.5 s); see docs/estimator-notes.md ("A re-mount
    /// while the car stands").
    pub pull_away_still_start_s: f64,
}

/// Most restarted statistics of [`ClassicalConfig::change_restarts`].
pub const MAX_RESTARTS: usize = 8;

/// Samples in the moving average of [`ClassicalConfig::lowpass_s`].
fn lowpass_len(length_s: f64) -> usize {
    ((length_s * OUTPUT_RATE_HZ).round() as usize).clamp(1, WINDOW_LEN)
}

impl ClassicalConfig {
    /// Check the values: a one-line error naming the key (`classical.…`),
    /// its value and what it must be.
    pub fn check(&self) -> Result<(), String> {
        let positive = [
            ("memory_s", self.memory_s),
            ("correlation_samples", self.correlation_samples),
            ("kinematic_segment_s", self.kinematic_segment_s),
            ("confidence_sigma_deg", self.confidence_sigma_deg),
            ("pull_away_sigma_deg", self.pull_away_sigma_deg),
        ];
        let non_negative = [
            ("change_memory_s", self.change_memory_s),
            ("change_restart_s", self.change_restart_s),
            ("change_restart_sigmas", self.change_restart_sigmas),
            ("gap_restart_s", self.gap_restart_s),
            ("gap_restart_sigmas", self.gap_restart_sigmas),
            ("straight_rad_s", self.straight_rad_s),
            ("min_turn_sigma_deg", self.min_turn_sigma_deg),
            ("change_deg", self.change_deg),
            ("change_sigmas", self.change_sigmas),
            ("vertical_highpass_s", self.vertical_highpass_s),
            ("vertical_lowpass_s", self.vertical_lowpass_s),
            ("vertical_correlation_steps", self.vertical_correlation_steps),
            ("vertical_min_vote", self.vertical_min_vote),
            ("kinematic_min_vote", self.kinematic_min_vote),
            ("kinematic_gate_sigmas", self.kinematic_gate_sigmas),
            ("kinematic_min_s", self.kinematic_min_s),
            ("kinematic_min_yaw_std_rad_s", self.kinematic_min_yaw_std_rad_s),
            ("kinematic_tilt_ridge_s", self.kinematic_tilt_ridge_s),
            ("min_turning_s", self.min_turning_s),
            ("turns_alone_min_turning_s", self.turns_alone_min_turning_s),
            ("box_turn_deg", self.box_turn_deg),
            ("box_turn_max_s", self.box_turn_max_s),
            ("box_turn_max_at_rest_s", self.box_turn_max_at_rest_s),
            ("box_turn_force_ratio", self.box_turn_force_ratio),
            ("pull_away_s", self.pull_away_s),
            ("pull_away_min_speed_m_s", self.pull_away_min_speed_m_s),
            ("pull_away_max_shake_ratio", self.pull_away_max_shake_ratio),
            ("pull_away_still_start_s", self.pull_away_still_start_s),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("classical.{key} = {v}: must be a number above 0"));
            }
        }
        for (key, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("classical.{key} = {v}: must be a number, 0 or more"));
            }
        }
        if !(1..=MAX_RESTARTS as u32).contains(&self.change_restarts) {
            return Err(format!("classical.change_restarts = {}: must be from 1 to {MAX_RESTARTS}", self.change_restarts));
        }
        let still_max_s = (WINDOW_LEN - crate::window::STEP_LEN) as f64 / OUTPUT_RATE_HZ;
        if self.pull_away_still_start_s > still_max_s {
            return Err(format!("classical.pull_away_still_start_s = {}: must be from 0 (off) to {still_max_s} s (a window less a step)", self.pull_away_still_start_s));
        }
        if !(self.lowpass_s.is_finite() && (0.0..=WINDOW_LEN as f64 / OUTPUT_RATE_HZ).contains(&self.lowpass_s)) {
            return Err(format!("classical.lowpass_s = {}: must be from 0 (off) to {} s (one window)", self.lowpass_s, WINDOW_LEN as f64 / OUTPUT_RATE_HZ));
        }
        Ok(())
    }
}

/// Which statistics the classical estimator uses; see [`ClassicalConfig::method`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClassicalMethod {
    /// Turn, straight-axis and vertical statistics, fused.
    Turns,
    /// The kinematic least-squares fit: a_long = ṡ and a_lat = s·ω_z, with
    /// the speed s integrated from a_long over segments, each with its own
    /// unknown start speed; the sign makes the fitted speed positive.
    Kinematic,
    /// Both, fused by inverse variance where their signs agree; where they
    /// do not, the one with the stronger sign vote (the default: see
    /// docs/estimator-notes.md, "Kinematic fit").
    #[default]
    Both,
}

impl Default for ClassicalConfig {
    fn default() -> Self {
        ClassicalConfig {
            memory_s: 120.0,
            straight_rad_s: 0.03,
            correlation_samples: 10.0,
            confidence_sigma_deg: 5.0,
            min_turn_sigma_deg: 45.0,
            change_memory_s: 20.0,
            change_deg: 20.0,
            change_sigmas: 4.0,
            change_steps: 12,
            change_restart_s: 0.0,
            change_restarts: 6,
            change_restart_sigmas: 10.0,
            change_restart_steps: 6,
            gap_restart_s: 5.0,
            gap_restart_sigmas: 6.0,
            vertical_highpass_s: 10.0,
            vertical_lowpass_s: 0.5,
            vertical_correlation_steps: 0.0,
            vertical_min_vote: 3.0,
            method: ClassicalMethod::Both,
            kinematic_segment_s: 5.0,
            kinematic_min_vote: 3.0,
            kinematic_gate_sigmas: 5.0,
            kinematic_bias: true,
            kinematic_min_s: 5.0,
            kinematic_min_yaw_std_rad_s: 0.003,
            kinematic_tilt_ridge_s: 0.15,
            lowpass_s: 0.5,
            min_turning_s: 8.0,
            turns_alone_min_turning_s: 15.0,
            box_turn_deg: 15.0,
            box_turn_max_s: 2.0,
            box_turn_max_at_rest_s: 20.0,
            box_turn_force_ratio: 0.4,
            pull_away_s: 3.0,
            pull_away_min_speed_m_s: 1.0,
            pull_away_max_shake_ratio: 0.5,
            pull_away_sigma_deg: 8.0,
            pull_away_still_start_s: 2.0,
        }
    }
}

/// Sufficient statistics of the classical estimator, with exponential forgetting.
#[derive(Clone, Debug, Default)]
struct Stats {
    /// Σ a_h ω_z.
    c: [f64; 2],
    /// Σ ω_z² a_h a_hᵀ (xx, xy, yy), for the turn estimate's variance.
    m: [f64; 3],
    /// Straight driving: count, Σ a_h, Σ a_h a_hᵀ.
    n_s: f64,
    s1: [f64; 2],
    s2: [f64; 3],
    /// Turning: count of samples with |ω_z| ≥ the straight threshold.
    n_t: f64,
    /// Σ a_z ω_h over the band-passed signals (points to the vehicle's right).
    v: [f64; 2],
    /// Σ b bᵀ (xx, xy, yy) over the steps' vertical evidence b, for its variance.
    vm: [f64; 3],
    /// The kinematic least-squares statistics.
    kin: Kinematic,
    /// Pulling away from rest ([`ClassicalConfig::pull_away_s`]): Σ of the
    /// events' unit velocity vectors, and their count.
    pull: [f64; 2],
    pull_n: f64,
}

impl Stats {
    /// Add the fresh samples of a window and their band-passed (a_z, ω_x, ω_y).
    /// `kin`: the kinematic fit's settings, or none when it is not used.
    fn add(&mut self, fresh: &[[f32; 6]], band: &[[f64; 3]], memory_s: f64, straight: f64, kin: Option<KinematicParams>) {
        let lambda = (-(fresh.len() as f64 * 0.05) / memory_s).exp();
        for v in self.c.iter_mut().chain(&mut self.m).chain(&mut self.s1).chain(&mut self.s2).chain(&mut self.v).chain(&mut self.vm) {
            *v *= lambda;
        }
        self.n_s *= lambda;
        self.n_t *= lambda;
        self.pull_n *= lambda;
        for v in &mut self.pull {
            *v *= lambda;
        }
        self.kin.forget(lambda);
        // The step's vertical evidence, and its outer product: the
        // band-passed signals are correlated over seconds, so the variance is
        // estimated from the scatter of whole steps, not of samples.
        let b = band.iter().fold([0.0; 2], |[x, y], &[az, wx, wy]| [x + az * wx, y + az * wy]);
        self.v[0] += b[0];
        self.v[1] += b[1];
        self.vm[0] += b[0] * b[0];
        self.vm[1] += b[0] * b[1];
        self.vm[2] += b[1] * b[1];
        for s in fresh {
            let (ax, ay, wz) = (s[0] as f64, s[1] as f64, s[5] as f64);
            self.c[0] += ax * wz;
            self.c[1] += ay * wz;
            if let Some(params) = kin {
                self.kin.push(ax, ay, wz, params);
            }
            let w2 = wz * wz;
            self.m[0] += w2 * ax * ax;
            self.m[1] += w2 * ax * ay;
            self.m[2] += w2 * ay * ay;
            if wz.abs() < straight {
                self.n_s += 1.0;
                self.s1[0] += ax;
                self.s1[1] += ay;
                self.s2[0] += ax * ax;
                self.s2[1] += ax * ay;
                self.s2[2] += ay * ay;
            } else {
                self.n_t += 1.0;
            }
        }
    }

    /// Turn every statistic with the box by `angle` (radians,
    /// counter-clockwise; see [`Kinematic::rotate`]): after a box turn the
    /// vehicle's axes lie that much further round in the box's frame.
    fn rotate(&mut self, angle: f64) {
        for v in [&mut self.c, &mut self.s1, &mut self.v, &mut self.pull] {
            *v = rotate_vec(*v, angle);
        }
        for q in [&mut self.m, &mut self.s2, &mut self.vm] {
            *q = rotate_form(*q, angle);
        }
        self.kin.rotate(angle);
    }

    /// The turn estimate: forward angle and its variance (rad²).
    ///
    /// Σ a_h ω_z points to the vehicle's left (a_lat = v·ω_z), so forward is
    /// that direction turned by −90°. None before `min_turning_s` seconds
    /// of turning.
    fn turn_estimate(&self, cfg: &ClassicalConfig, min_turning_s: f64) -> Option<(f64, f64)> {
        if self.n_t < min_turning_s * OUTPUT_RATE_HZ {
            return None;
        }
        direction_estimate(self.c, self.m, cfg.correlation_samples).map(|(lat, var)| (wrap_pi(lat - std::f64::consts::FRAC_PI_2), var))
    }

    /// The vertical-curvature estimate: forward angle and its variance (rad²).
    ///
    /// Over crests and dips the body pitches with the road: a_z = v·q, with q
    /// the nose-up pitch rate, which is the rate about the vehicle's right
    /// axis. So Σ a_z ω_h points to the right, and forward is that direction
    /// turned by +90°. This settles the sign on straight roads without turns.
    fn vertical_estimate(&self, cfg: &ClassicalConfig) -> Option<(f64, f64)> {
        if cfg.vertical_correlation_steps <= 0.0 {
            return None;
        }
        direction_estimate(self.v, self.vm, cfg.vertical_correlation_steps).map(|(right, var)| (wrap_pi(right + std::f64::consts::FRAC_PI_2), var))
    }

    /// Count one pull-away: the car's velocity in the box's frame a few
    /// seconds after it left a standstill ([`PullAway`]); not zero.
    fn add_pull_away(&mut self, v: [f64; 2]) {
        let len = v[0].hypot(v[1]);
        self.pull[0] += v[0] / len;
        self.pull[1] += v[1] / len;
        self.pull_n += 1.0;
    }

    /// The pull-away estimate: forward angle and its variance (rad²).
    ///
    /// A car that starts from rest moves forward, so its velocity after the
    /// first seconds points along its forward axis: the mean direction of
    /// the events, each with the σ of [`ClassicalConfig::pull_away_sigma_deg`].
    /// Events that disagree (a car that backed out of a parking space, then
    /// drove off) shorten the mean vector R̄, and the variance σ²/(n·R̄²)
    /// grows with it. None without an event.
    fn pull_estimate(&self, cfg: &ClassicalConfig) -> Option<(f64, f64)> {
        let len2 = self.pull[0] * self.pull[0] + self.pull[1] * self.pull[1];
        if self.pull_n < 0.5 || len2 < 1e-6 {
            return None;
        }
        Some((self.pull[1].atan2(self.pull[0]), cfg.pull_away_sigma_deg.to_radians().powi(2) * self.pull_n / len2))
    }

    /// The straight-driving axis (mod π) and its variance (rad²).
    fn axis_estimate(&self, cfg: &ClassicalConfig) -> Option<(f64, f64)> {
        if self.n_s < 20.0 {
            return None;
        }
        let n = self.n_s;
        let (mx, my) = (self.s1[0] / n, self.s1[1] / n);
        let cxx = self.s2[0] / n - mx * mx;
        let cxy = self.s2[1] / n - mx * my;
        let cyy = self.s2[2] / n - my * my;
        let (l2, l1, theta) = sym2_eigen([cxx, cxy, cyy]);
        if l1 - l2 <= 1e-12 {
            return None;
        }
        let var = cfg.correlation_samples * l1 * l2 / (n * (l1 - l2).powi(2));
        Some((theta, var))
    }

    /// The fused estimate: angle and variance (rad²).
    ///
    /// The turn estimate gives a signed direction; the straight-driving axis
    /// an unsigned one. The axis takes its sign from a vote of the signed
    /// estimates (turns and vertical curvature), each weighted by its
    /// component along the axis over its σ.
    fn estimate(&self, cfg: &ClassicalConfig) -> Option<(f64, f64)> {
        self.estimate_with_vote(cfg).map(|(psi, var, _)| (psi, var))
    }

    /// [`Stats::estimate`] plus the strength of its sign: the vote |z| when
    /// the sign of the straight-driving axis was voted, infinity when the
    /// turn estimate alone gave it (its variance then covers the sign).
    fn estimate_with_vote(&self, cfg: &ClassicalConfig) -> Option<(f64, f64, f64)> {
        match cfg.method {
            ClassicalMethod::Turns => self.turns_estimate(cfg, cfg.min_turning_s),
            ClassicalMethod::Kinematic => self.kin.estimate(cfg),
            ClassicalMethod::Both => {
                let kin = self.kin.estimate(cfg);
                // Without a kinematic estimate the turn statistic needs more
                // turning (the straight axis and the vertical evidence do not).
                let gate = if kin.is_some() { cfg.min_turning_s } else { cfg.min_turning_s.max(cfg.turns_alone_min_turning_s) };
                match (self.turns_estimate(cfg, gate), kin) {
                    // Fused where they agree within their σ. Where they do not, the
                    // kinematic fit wins: its model holds the turn statistics'
                    // one (a_long uncorrelated with the yaw rate) as a special case.
                    (Some(t), Some(k)) if wrap_pi(t.0 - k.0).abs() <= std::f64::consts::FRAC_PI_2 => {
                        if wrap_pi(t.0 - k.0).abs() > cfg.kinematic_gate_sigmas * (t.1 + k.1).sqrt() {
                            return Some(k);
                        }
                        let (psi, var) = fuse((t.0, t.1), (k.0, k.1));
                        Some((psi, var, t.2.max(k.2)))
                    }
                    // Opposite signs: the stronger vote.
                    (Some(t), Some(k)) => Some(if t.2 >= k.2 { t } else { k }),
                    (t, k) => t.or(k),
                }
            }
        }
    }

    /// The turn, straight-axis and vertical statistics' estimate, with its
    /// vote; the turn statistic counts after `min_turning_s` of turning.
    fn turns_estimate(&self, cfg: &ClassicalConfig, min_turning_s: f64) -> Option<(f64, f64, f64)> {
        let turn = self.turn_estimate(cfg, min_turning_s).filter(|(_, var)| var.sqrt() <= cfg.min_turn_sigma_deg.to_radians());
        let vertical = self.vertical_estimate(cfg);
        let pull = self.pull_estimate(cfg);
        let Some((axis, var_a)) = self.axis_estimate(cfg) else { return turn.map(|(psi, var)| (psi, var, f64::INFINITY)) };
        let vote = |e: Option<(f64, f64)>| e.map_or(0.0, |(psi, var)| wrap_pi(psi - axis).cos() / var.sqrt().max(1e-6));
        let z = vote(turn) + vote(vertical) + vote(pull);
        if turn.is_none() && z.abs() < cfg.vertical_min_vote {
            return None;
        }
        let cand = if z >= 0.0 { axis } else { wrap_pi(axis + std::f64::consts::PI) };
        // The signed estimates that agree with the chosen sign sharpen the
        // axis; one that the vote overruled is no use.
        let agrees = |e: &(f64, f64)| wrap_pi(e.0 - cand).abs() <= std::f64::consts::FRAC_PI_2;
        let (psi, var) = [turn, vertical, pull].into_iter().flatten().filter(agrees).fold((cand, var_a), fuse);
        Some((psi, var, z.abs()))
    }
}

/// The kinematic least-squares fit of the mounting.
///
/// In the vehicle's frame a car's horizontal specific force is
/// a_long = ṡ and a_lat = s·ω_z, with s the speed. Integrating the forward
/// component over a segment gives s = s₀ + ∫ a_long, with s₀ unknown. For a
/// trial forward axis u (lateral axis l = R90·u) the residual of every sample
/// is r = l·a_h − (s₀ + u·A)·ω_z, with A = ∫ a_h over the segment so far. It
/// is linear in (u_x, u_y, s₀): r = g·(u_x, u_y, s₀) with
/// g = (a_y − ω_z·A_x, −a_x − ω_z·A_y, −ω_z). So Σ r² is a quadratic form;
/// each segment's s₀ is eliminated (a Schur complement), the 2×2 forms are
/// summed over segments, and the mounting is the eigenvector of the least
/// eigenvalue. Driving straight (ω_z = 0) this asks that a_h has no lateral
/// part, the straight-axis statistic; in turns, that the lateral force is the
/// speed the forward force integrates to times the yaw rate, so a forward
/// acceleration in a curve (which biases the turn statistic Σ a_h·ω_z) fits
/// only along the forward axis. The sign: the fit is the same for −u with
/// −s₀, and the speed must be positive.
///
/// With [`ClassicalConfig::kinematic_bias`] each segment also has its own
/// constant lateral force c: r = l·a_h − c − (s₀ + u·A)·ω_z, so g gains a
/// fourth component −1 and both s₀ and c are eliminated. A lateral
/// accelerometer bias (or levelling error) and a yaw-rate bias then no
/// longer fit as a speed (c = s·ω₀), and only the yaw rate's variation
/// within a segment informs the speed and its sign.
///
/// With [`ClassicalConfig::kinematic_tilt_ridge_s`] each segment also has a
/// levelling error's force b, constant in the ground's frame: in the box's
/// it is R(−Ψ)·b, Ψ the yaw turned since the segment began. Written in u's
/// own axes (b = β₁·u + β₂·l) it adds β₁·(sin Ψ + C·ω_z) + β₂·(−cos Ψ + S·ω_z)
/// to r, with C = ∫cos Ψ and S = ∫sin Ψ: regressors that do not depend on
/// u, so β is eliminated with s₀ and c (a ridge on β keeps the block well
/// conditioned where Ψ stays small and β₂ is c).
#[derive(Clone, Debug, Default)]
struct Kinematic {
    /// Closed segments: Σ of the 2×2 forms (xx, xy, yy), the sign statistic
    /// Σ (Q₂₂·Ā − Q₂,₀₁) whose dot product with u is Σ Q₂₂·(mean speed), Σ Q₂₂
    /// (the speed's weight: Σ ω_z², or n·var ω_z with the bias term), and
    /// samples.
    q: [f64; 3],
    v: [f64; 2],
    w2: f64,
    n: f64,
    /// The open segment: A, samples, Σ g gᵀ (00, 01, 02, 11, 12, 22), Σ g
    /// (the sums against the bias's constant −1), Σ A. Without the
    /// levelling-error term only: with it, `x` holds these sums.
    a: [f64; 2],
    len: usize,
    g: [f64; 6],
    g_sum: [f64; 3],
    a_sum: [f64; 2],
    /// With [`KinematicParams::tilt_ridge`]: the yaw turned since the
    /// segment began, ∫cos and ∫sin of it, their sums over the samples, and
    /// Σ x xᵀ (upper triangle, row by row) of x = (g, −1, the two leak
    /// regressors).
    psi: f64,
    cs: [f64; 2],
    cs_sum: [f64; 2],
    x: [f64; 21],
    /// The settings of the last sample.
    params: KinematicParams,
}

/// The kinematic fit's settings, from [`ClassicalConfig`].
#[derive(Clone, Copy, Debug, Default)]
struct KinematicParams {
    /// Samples per segment.
    segment: usize,
    /// Whether each segment has its own lateral bias.
    bias: bool,
    /// The least yaw-rate variance (rad²/s²) for a segment's speed.
    min_yaw_var: f64,
    /// [`ClassicalConfig::kinematic_tilt_ridge_s`] in samples: the ridge on
    /// the levelling error's two components (0 = off).
    tilt_ridge: f64,
}

impl KinematicParams {
    fn of(cfg: &ClassicalConfig) -> Self {
        KinematicParams {
            segment: (cfg.kinematic_segment_s * OUTPUT_RATE_HZ).round() as usize,
            bias: cfg.kinematic_bias,
            min_yaw_var: cfg.kinematic_min_yaw_std_rad_s.powi(2),
            tilt_ridge: cfg.kinematic_tilt_ridge_s * OUTPUT_RATE_HZ,
        }
    }
}

impl Kinematic {
    /// Seconds per sample.
    const DT: f64 = 1.0 / OUTPUT_RATE_HZ;

    fn forget(&mut self, lambda: f64) {
        for v in self.q.iter_mut().chain(&mut self.v) {
            *v *= lambda;
        }
        self.w2 *= lambda;
        self.n *= lambda;
    }

    /// One levelled sample; `params.segment` samples close a segment.
    fn push(&mut self, ax: f64, ay: f64, wz: f64, params: KinematicParams) {
        self.params = params;
        self.a[0] += ax * Self::DT;
        self.a[1] += ay * Self::DT;
        let g = [ay - wz * self.a[0], -ax - wz * self.a[1], -wz];
        self.a_sum[0] += self.a[0];
        self.a_sum[1] += self.a[1];
        // One set of sums: the levelling-error term's Σ x xᵀ holds those of g.
        if params.tilt_ridge > 0.0 {
            self.psi += wz * Self::DT;
            let (sp, cp) = self.psi.sin_cos();
            self.cs[0] += cp * Self::DT;
            self.cs[1] += sp * Self::DT;
            self.cs_sum[0] += self.cs[0];
            self.cs_sum[1] += self.cs[1];
            let x = [g[0], g[1], g[2], -1.0, sp + self.cs[0] * wz, -cp + self.cs[1] * wz];
            let mut k = 0;
            for i in 0..6 {
                for j in i..6 {
                    self.x[k] += x[i] * x[j];
                    k += 1;
                }
            }
        } else {
            let o = [g[0] * g[0], g[0] * g[1], g[0] * g[2], g[1] * g[1], g[1] * g[2], g[2] * g[2]];
            for (s, v) in self.g.iter_mut().zip(o) {
                *s += v;
            }
            for (s, v) in self.g_sum.iter_mut().zip(g) {
                *s += v;
            }
        }
        self.len += 1;
        if self.len >= params.segment.max(2) {
            self.close();
        }
    }

    /// The open segment's 2×2 form (s₀, and with the bias c, eliminated),
    /// sign statistic and the weight of its speed (Σ ω_z², or with the bias
    /// n·var ω_z).
    fn open_parts(&self) -> ([f64; 3], [f64; 2], f64) {
        let [g00, g01, g02, g11, g12, g22] = self.g;
        if self.len == 0 {
            return ([0.0; 3], [0.0; 2], 0.0);
        }
        let n = self.len as f64;
        let mean_a = [self.a_sum[0] / n, self.a_sum[1] / n];
        // Yaw-rate variation at or below the noise floor carries no speed.
        let floor = 1e-12_f64.max(n * self.params.min_yaw_var);
        if self.params.tilt_ridge > 0.0 {
            return self.open_parts_tilt(n, mean_a, floor);
        }
        if self.params.bias {
            // Nuisance block [[g22, g23], [g23, g33]] for (s₀, c); g·3 = −Σ g·.
            let ([s0, s1, s2], g33) = (self.g_sum, n);
            let (g03, g13, g23) = (-s0, -s1, -s2);
            let w = g22 - g23 * g23 / g33;
            if w <= floor {
                // The yaw rate is constant in the segment (within the noise
                // floor): s₀ and c are one unknown, eliminated together as
                // c; no speed information.
                return ([g00 - g03 * g03 / g33, g01 - g03 * g13 / g33, g11 - g13 * g13 / g33], [0.0; 2], 0.0);
            }
            let det = g22 * g33 - g23 * g23;
            // K = N⁻¹·Gᵀ₁₂: row 0 gives s₀(u) = −K₀·u, row 1 c(u) = −K₁·u.
            let k0 = [(g33 * g02 - g23 * g03) / det, (g33 * g12 - g23 * g13) / det];
            let k1 = [(g22 * g03 - g23 * g02) / det, (g22 * g13 - g23 * g12) / det];
            let q = [g00 - (g02 * k0[0] + g03 * k1[0]), g01 - (g02 * k0[1] + g03 * k1[1]), g11 - (g12 * k0[1] + g13 * k1[1])];
            return (q, [w * (mean_a[0] - k0[0]), w * (mean_a[1] - k0[1])], w);
        }
        if g22 <= floor {
            return ([g00, g01, g11], [0.0; 2], 0.0);
        }
        let q = [g00 - g02 * g02 / g22, g01 - g02 * g12 / g22, g11 - g12 * g12 / g22];
        let v = [g22 * mean_a[0] - g02, g22 * mean_a[1] - g12];
        (q, v, g22)
    }

    /// [`Kinematic::open_parts`] with the levelling error's force eliminated
    /// too ([`KinematicParams::tilt_ridge`]).
    fn open_parts_tilt(&self, n: f64, mean_a: [f64; 2], floor: f64) -> ([f64; 3], [f64; 2], f64) {
        let at = |i: usize, j: usize| {
            let (i, j) = if i <= j { (i, j) } else { (j, i) };
            self.x[i * 6 - i * (i + 1) / 2 + j]
        };
        // Nuisance: s₀, c (with the bias), β₁, β₂.
        let idx: &[usize] = if self.params.bias { &[2, 3, 4, 5] } else { &[2, 4, 5] };
        let m = idx.len();
        let mut a = [[0.0; 7]; 4];
        for (r, &i) in idx.iter().enumerate() {
            for (c, &j) in idx.iter().enumerate() {
                a[r][c] = at(i, j);
            }
            a[r][r] += 1e-9 * (1.0 + a[r][r].abs());
            if i >= 4 {
                a[r][r] += self.params.tilt_ridge;
            }
            // Right-hand sides: G_nu (2 columns) and e₀.
            a[r][m] = at(i, 0);
            a[r][m + 1] = at(i, 1);
            a[r][m + 2] = if r == 0 { 1.0 } else { 0.0 };
        }
        // Gauss–Jordan with partial pivoting.
        for c in 0..m {
            let p = (c..m).max_by(|&x, &y| a[x][c].abs().total_cmp(&a[y][c].abs())).unwrap_or(c);
            a.swap(c, p);
            let d = a[c][c];
            if d.abs() < 1e-300 {
                return ([at(0, 0), at(0, 1), at(1, 1)], [0.0; 2], 0.0);
            }
            for k in 0..m + 3 {
                a[c][k] /= d;
            }
            for r in 0..m {
                if r != c {
                    let f = a[r][c];
                    if f != 0.0 {
                        for k in 0..m + 3 {
                            a[r][k] -= f * a[c][k];
                        }
                    }
                }
            }
        }
        // K = M⁻¹ G_nu (rows: nuisance), q = G_uu − G_unᵀ K.
        let kk = |r: usize, col: usize| a[r][m + col];
        let mut q = [at(0, 0), at(0, 1), at(1, 1)];
        for (r, &i) in idx.iter().enumerate() {
            q[0] -= at(i, 0) * kk(r, 0);
            q[1] -= at(i, 0) * kk(r, 1);
            q[2] -= at(i, 1) * kk(r, 1);
        }
        let w = 1.0 / a[0][m + 2];
        if !(w > floor) {
            return (q, [0.0; 2], 0.0);
        }
        // The mean speed as a linear function of u: s₀(u) + u·Ā − β(u)·(C̄, S̄).
        let (cm, sm) = (self.cs_sum[0] / n, self.cs_sum[1] / n);
        let (b1, b2) = (m - 2, m - 1);
        let v0 = mean_a[0] - kk(0, 0) + kk(b1, 0) * cm + kk(b2, 0) * sm;
        let v1 = mean_a[1] - kk(0, 1) + kk(b1, 1) * cm + kk(b2, 1) * sm;
        (q, [w * v0, w * v1], w)
    }

    /// Close the open segment (at its length, or at a gap in the data).
    fn close(&mut self) {
        let (q, v, w2) = self.open_parts();
        for (s, x) in self.q.iter_mut().zip(q) {
            *s += x;
        }
        self.v[0] += v[0];
        self.v[1] += v[1];
        self.w2 += w2;
        self.n += self.len as f64;
        self.a = [0.0; 2];
        self.len = 0;
        self.g = [0.0; 6];
        self.g_sum = [0.0; 3];
        self.a_sum = [0.0; 2];
        self.psi = 0.0;
        self.cs = [0.0; 2];
        self.cs_sum = [0.0; 2];
        self.x = [0.0; 21];
    }

    /// Forward angle, its variance (rad²) and the sign's vote (the fitted
    /// mean speed over its σ); none before the sign is voted.
    fn estimate(&self, cfg: &ClassicalConfig) -> Option<(f64, f64, f64)> {
        let (oq, ov, ow2) = self.open_parts();
        let q = [self.q[0] + oq[0], self.q[1] + oq[1], self.q[2] + oq[2]];
        let v = [self.v[0] + ov[0], self.v[1] + ov[1]];
        let (w2, n) = (self.w2 + ow2, self.n + self.len as f64);
        if n < 20.0_f64.max(cfg.kinematic_min_s * OUTPUT_RATE_HZ) || w2 <= 1e-9 {
            return None;
        }
        let (l0, l1, theta_big) = sym2_eigen(q);
        if l1 - l0 <= 1e-12 {
            return None;
        }
        // The least eigenvalue's eigenvector is perpendicular to the largest's.
        let theta = theta_big + std::f64::consts::FRAC_PI_2;
        let (mut ux, mut uy) = (theta.cos(), theta.sin());
        let mut speed = (ux * v[0] + uy * v[1]) / w2;
        if speed < 0.0 {
            (ux, uy, speed) = (-ux, -uy, -speed);
        }
        // Residual variance per sample, and the σ of the mean speed from it.
        let sigma2 = cfg.correlation_samples * l0 / n;
        let vote = speed / (sigma2 / w2).sqrt().max(1e-9);
        if vote < cfg.kinematic_min_vote {
            return None;
        }
        Some((uy.atan2(ux), sigma2 / (l1 - l0), vote))
    }

    /// Turn the closed segments' statistics with the box by `angle`
    /// (radians, counter-clockwise: a horizontal vector v becomes R·v, a
    /// form Q becomes R·Q·Rᵀ). The open segment is closed first.
    fn rotate(&mut self, angle: f64) {
        self.close();
        self.q = rotate_form(self.q, angle);
        self.v = rotate_vec(self.v, angle);
    }
}

/// R(angle)·v for a horizontal vector.
fn rotate_vec([x, y]: [f64; 2], angle: f64) -> [f64; 2] {
    let (s, c) = angle.sin_cos();
    [c * x - s * y, s * x + c * y]
}

/// R(angle)·Q·R(angle)ᵀ for a symmetric 2×2 form (xx, xy, yy).
fn rotate_form([xx, xy, yy]: [f64; 3], angle: f64) -> [f64; 3] {
    let (s, c) = angle.sin_cos();
    let (c2, s2, cs) = (c * c, s * s, c * s);
    [c2 * xx - 2.0 * cs * xy + s2 * yy, cs * (xx - yy) + (c2 - s2) * xy, s2 * xx + 2.0 * cs * xy + c2 * yy]
}

/// Eigen-decomposition of the symmetric 2×2 matrix (xx, xy, yy): the least
/// eigenvalue (at least 0), the largest, and the angle of the largest's
/// eigenvector (mod π).
fn sym2_eigen([xx, xy, yy]: [f64; 3]) -> (f64, f64, f64) {
    let (tr, det) = (xx + yy, xx * yy - xy * xy);
    let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
    ((tr / 2.0 - disc).max(0.0), tr / 2.0 + disc, 0.5 * (2.0 * xy).atan2(xx - yy))
}

/// The direction of a sum of horizontal vectors `c` and the variance of that
/// angle (rad²) from the sum of their outer products `m`, for terms that are
/// correlated over `correlation` terms.
fn direction_estimate(c: [f64; 2], m: [f64; 3], correlation: f64) -> Option<(f64, f64)> {
    let [cx, cy] = c;
    let n2 = cx * cx + cy * cy;
    if n2 <= 0.0 {
        return None;
    }
    // Unit vector perpendicular to the direction.
    let (px, py) = (-cy / n2.sqrt(), cx / n2.sqrt());
    let var_perp = m[0] * px * px + 2.0 * m[1] * px * py + m[2] * py * py;
    Some((cy.atan2(cx), correlation * var_perp / n2))
}

/// Inverse-variance fusion of two angle estimates (angle, variance in rad²).
fn fuse((a, var_a): (f64, f64), (b, var_b): (f64, f64)) -> (f64, f64) {
    let (wa, wb) = (1.0 / var_a.max(1e-12), 1.0 / var_b.max(1e-12));
    (wrap_pi(a + wb / (wa + wb) * wrap_pi(b - a)), 1.0 / (wa + wb))
}

/// Longest high-pass box of the vertical evidence, samples (12.8 s at 20 Hz).
const BAND_RING: usize = 256;
/// Longest low-pass box of the vertical evidence, samples (3.2 s at 20 Hz).
const LOW_RING: usize = 64;

/// The causal band-pass for the vertical-curvature evidence, on a_z, ω_x
/// and ω_y at 20 Hz: a high-pass that subtracts the mean of an H-sample box
/// from the box's middle sample, then an L-sample moving average. Box
/// filters have the gain of the centred (zero-phase) filters; the price is a
/// delay of H/2 + L/2 samples. Allocation-free.
#[derive(Clone, Debug)]
struct BandPass {
    ring: [[f64; 3]; BAND_RING],
    low: [[f64; 3]; LOW_RING],
    /// Samples pushed and high-passed outputs made in this segment.
    pushed: usize,
    made: usize,
    /// Segment of the last sample; a new segment restarts the filter.
    segment: Option<u32>,
}

impl Default for BandPass {
    fn default() -> Self {
        BandPass { ring: [[0.0; 3]; BAND_RING], low: [[0.0; 3]; LOW_RING], pushed: 0, made: 0, segment: None }
    }
}

impl BandPass {
    /// Filter the window's fresh samples into `out`; returns how many outputs
    /// there are (none until the boxes have filled in a segment).
    fn run(&mut self, w: &Window, cfg: &ClassicalConfig, out: &mut [[f64; 3]; WINDOW_LEN]) -> usize {
        let h = ((cfg.vertical_highpass_s * 20.0).round() as usize).clamp(2, BAND_RING) & !1;
        let l = ((cfg.vertical_lowpass_s * 20.0).round() as usize).clamp(1, LOW_RING);
        if self.segment != Some(w.segment) {
            *self = BandPass { segment: Some(w.segment), ..BandPass::default() };
        }
        let mut n = 0;
        for s in w.fresh() {
            self.ring[self.pushed % BAND_RING] = [s[2] as f64, s[3] as f64, s[4] as f64];
            self.pushed += 1;
            if self.pushed < h {
                continue;
            }
            let mean = box_mean(&self.ring, self.pushed, h);
            let mid = self.ring[(self.pushed - 1 - h / 2) % BAND_RING];
            self.low[self.made % LOW_RING] = [0, 1, 2].map(|c| mid[c] - mean[c]);
            self.made += 1;
            if self.made < l {
                continue;
            }
            out[n] = box_mean(&self.low, self.made, l);
            n += 1;
        }
        n
    }
}

/// Mean of the `len` entries of a ring buffer that end before index `end`.
fn box_mean<const N: usize>(ring: &[[f64; 3]; N], end: usize, len: usize) -> [f64; 3] {
    let mut m = [0.0; 3];
    for v in (end - len..end).map(|i| ring[i % N]) {
        for (m, v) in m.iter_mut().zip(v) {
            *m += v / len as f64;
        }
    }
    m
}

/// The window's fresh samples through a causal moving average of
/// `length_s` seconds (shorter where the window has fewer samples before
/// them), written to `out`.
fn lowpass<'a>(w: &Window, length_s: f64, out: &'a mut [[f32; 6]; WINDOW_LEN]) -> &'a [[f32; 6]] {
    moving_average(&w.data, lowpass_len(length_s), WINDOW_LEN - w.new_samples, out)
}

/// The classical estimator.
///
/// - Lateral axis: in a turn the horizontal specific force has a lateral
///   part a_lat = v·ω_z with v > 0, so Σ a_h·ω_z points to the vehicle's
///   left; forward is that direction turned by −90°.
/// - Vertical curvature: over crests and dips a_z = v·q (q the nose-up pitch
///   rate), so Σ a_z·ω_h (band-passed) points to the vehicle's right. This is
///   the same physics in the vertical plane, and it gives the sign on straight
///   roads.
/// - Forward axis: the principal direction of horizontal acceleration while
///   driving straight (an axis, its sign taken from the two signed estimates).
/// - Kinematic fit (with the default `method = both`): a_lat = s·ω_z with the
///   speed s integrated from a_long per segment, each segment's start speed
///   and lateral bias eliminated; its sign makes the fitted speed positive.
/// - The samples pass a short moving average first
///   ([`ClassicalConfig::lowpass_s`]), which keeps an idling engine's shake
///   out of the sums.
/// - All are accumulated over time with exponential forgetting and fused
///   with weights from their approximate angular variances.
/// - Re-mount: candidate statistics run alongside, a set with a short
///   memory ([`ClassicalConfig::change_memory_s`]) and sets restarted every
///   few seconds ([`ClassicalConfig::change_restart_s`]), and a set started
///   after a gap in the data ([`ClassicalConfig::gap_restart_s`]). When one
///   disagrees with the long-term estimate by more than `change_deg` (and
///   `change_sigmas` σ) for `change_steps` steps (the restarted sets and the
///   set after a gap: their own σ and steps), it replaces the long-term
///   statistics, and the output
///   says so ([`Evidence::remount`]) so that the smoother restarts.
#[derive(Clone, Debug)]
pub struct Classical {
    cfg: ClassicalConfig,
    long: Stats,
    short: Candidate,
    /// The restarted candidates, a ring: `next` is the oldest, restarted next.
    restarts: [Candidate; MAX_RESTARTS],
    next: usize,
    /// Seconds of driving since the last restart.
    since_restart_s: f64,
    band: BandPass,
    band_out: [[f64; 3]; WINDOW_LEN],
    /// The fresh samples after the low-pass ([`ClassicalConfig::lowpass_s`]).
    lowpassed: [[f32; 6]; WINDOW_LEN],
    changes: u32,
    /// Data segment of the last moving window.
    segment: Option<u32>,
    /// The last window (moving or not): its segment, the time and the
    /// sequence number of its newest sample, for
    /// [`ClassicalConfig::gap_restart_s`].
    last_window: Option<LastWindow>,
    /// The kinematic fit's settings (from `cfg`, built once), or none when
    /// the method does not use it.
    kin: Option<KinematicParams>,
    /// Fast rotations about up, for [`ClassicalConfig::box_turn_deg`].
    box_turn: BoxTurn,
    /// The statistics as they were when the current fast rotation began:
    /// a box turn brings them back (its samples, in a frame that was
    /// turning, are no evidence) before turning them.
    before_spin: Option<Snapshot>,
    /// The segment and mean horizontal force of the last window the motion
    /// detector called still, until the car moves ([`PullAway`]).
    rest: Option<(u32, Rest)>,
    /// The pull-away being followed, if the car left a standstill less than
    /// [`ClassicalConfig::pull_away_s`] ago.
    pull: Option<(u32, PullAway)>,
    /// What became of the pull-aways so far.
    pull_aways: PullAways,
    /// The current fast rotation began while the car stood
    /// ([`ClassicalConfig::box_turn_max_at_rest_s`]).
    spin_at_rest: bool,
    /// The motion detector's thresholds, for the still start
    /// ([`Estimator::use_motion`]).
    motion: MotionConfig,
}

/// A still window, as a pull-away after it needs it ([`PullAway`]).
#[derive(Clone, Copy, Debug, Default)]
struct Rest {
    /// Mean levelled horizontal force, m/s²: the levelling's residual tilt.
    force: [f64; 2],
    /// Standard deviation of the vertical force, m/s²: how much the box
    /// shakes at rest (sensor noise, an idling engine).
    shake: f64,
}

impl Rest {
    fn of(w: &Window) -> Rest {
        Rest::of_samples(&w.data)
    }

    fn of_samples(data: &[[f32; CHANNELS]]) -> Rest {
        let n = data.len().max(1) as f64;
        let [x, y, z, zz] = data.iter().fold([0.0; 4], |[x, y, z, zz], s| {
            let az = s[2] as f64;
            [x + s[0] as f64, y + s[1] as f64, z + az, zz + az * az]
        });
        Rest { force: [x / n, y / n], shake: (zz / n - (z / n).powi(2)).max(0.0).sqrt() }
    }

    /// The still start of a moving window that opens a segment
    /// ([`ClassicalConfig::pull_away_still_start_s`]): the longest run of
    /// its first samples, `min_s` at least, that the motion detector's
    /// thresholds call still ([`MotionConfig::still_prefix`]: the force's
    /// mean too, or a steady acceleration would pass), and how many samples
    /// it holds.
    fn still_start(w: &Window, min_s: f64, still: &MotionConfig) -> Option<(Rest, usize)> {
        let least = ((min_s * OUTPUT_RATE_HZ).round() as usize).max(2);
        if min_s <= 0.0 || w.new_samples < WINDOW_LEN || least >= WINDOW_LEN {
            return None;
        }
        let k = still.still_prefix(w, least)?;
        Some((Rest::of_samples(&w.data[..k]), k))
    }
}

/// The car's velocity in the box's frame since it left a standstill
/// ([`ClassicalConfig::pull_away_s`]), from the levelled samples alone.
///
/// At rest the levelled horizontal force is the levelling's residual tilt,
/// which is taken off. The rest integrates into the velocity in the frame
/// the box had at the start, V = ∫ R(ψ)·(a_h − a_rest) dt, ψ the yaw turned
/// since; in the box's frame now it is R(−ψ)·V. A car does not slide
/// sideways, so that points forward while it drives forward, in a turn too.
///
/// Four things look like a standstill followed by driving off and are not
/// counted ([`PullAway::counts`]): a creep (the speed stays under
/// [`ClassicalConfig::pull_away_min_speed_m_s`]); a manoeuvre, such as
/// backing out of a parking space and then driving forward (the speed falls
/// under half its peak on the way); a car that cruised so smoothly that the
/// motion detector called it still, then braked or sped up (it shook as
/// much "at rest" as after, [`ClassicalConfig::pull_away_max_shake_ratio`]);
/// and a knock that steps the levelled force of a standing car (the car is
/// still again before the pull-away is confirmed, in
/// [`Classical::follow_pull_away`]).
#[derive(Clone, Copy, Debug, Default)]
struct PullAway {
    rest: Rest,
    v: [f64; 2],
    psi: f64,
    samples: usize,
    /// Peak speed so far, and whether the speed fell under half of it
    /// after reaching the least speed.
    peak: f64,
    slowed: bool,
    /// Σ a_z, Σ a_z² of the samples integrated.
    z: [f64; 2],
    /// The velocity in the box's frame after `pull_away_s`, m/s.
    end: [f64; 2],
}

impl PullAway {
    /// One levelled sample; `min_speed` is
    /// [`ClassicalConfig::pull_away_min_speed_m_s`].
    fn push(&mut self, s: &[f32; 6], min_speed: f64) {
        const DT: f64 = 1.0 / OUTPUT_RATE_HZ;
        self.psi += s[5] as f64 * DT;
        let a = rotate_vec([s[0] as f64 - self.rest.force[0], s[1] as f64 - self.rest.force[1]], self.psi);
        self.v[0] += a[0] * DT;
        self.v[1] += a[1] * DT;
        let speed = self.v[0].hypot(self.v[1]);
        self.slowed |= self.peak >= min_speed && speed < 0.5 * self.peak;
        self.peak = self.peak.max(speed);
        let az = s[2] as f64;
        self.z[0] += az;
        self.z[1] += az * az;
        self.samples += 1;
    }

    /// The velocity in the box's frame after `pull_away_s`, m/s, if the
    /// pull-away counts (see [`PullAway`]); the speed and the shake are
    /// followed until it is confirmed, a window and a step after its start.
    /// Tallies the outcome in `tally`.
    fn counts(&self, cfg: &ClassicalConfig, tally: &mut PullAways) -> Option<[f64; 2]> {
        let v = self.end;
        let n = self.samples.max(1) as f64;
        let shake = (self.z[1] / n - (self.z[0] / n).powi(2)).max(0.0).sqrt();
        let speed = v[0].hypot(v[1]);
        let dropped = if self.slowed {
            &mut tally.slowed
        } else if !(speed >= cfg.pull_away_min_speed_m_s && speed > 0.0) {
            &mut tally.creeps
        } else if self.rest.shake > cfg.pull_away_max_shake_ratio * shake {
            &mut tally.shook
        } else {
            tally.counted += 1;
            return Some(v);
        };
        *dropped += 1;
        None
    }
}

/// What became of the pull-aways from rest ([`ClassicalConfig::pull_away_s`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct PullAways {
    /// Counted in the statistics.
    pub counted: u32,
    /// Ended before they were confirmed: the car stood still again, or a
    /// gap or a box turn came first.
    pub cut_short: u32,
    /// Under [`ClassicalConfig::pull_away_min_speed_m_s`].
    pub creeps: u32,
    /// The speed fell under half its peak on the way (a manoeuvre).
    pub slowed: u32,
    /// The box shook at rest as much as while driving off
    /// ([`ClassicalConfig::pull_away_max_shake_ratio`]).
    pub shook: u32,
}

impl PullAways {
    /// The pull-aways dropped, for any reason.
    pub fn dropped(&self) -> u32 {
        self.cut_short + self.creeps + self.slowed + self.shook
    }
}

impl std::ops::AddAssign for PullAways {
    /// The tallies of two runs together.
    fn add_assign(&mut self, o: PullAways) {
        self.counted += o.counted;
        self.cut_short += o.cut_short;
        self.creeps += o.creeps;
        self.slowed += o.slowed;
        self.shook += o.shook;
    }
}

impl std::fmt::Display for PullAways {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let dropped = self.dropped();
        write!(f, "pull-aways from rest: {} counted", self.counted)?;
        if dropped > 0 {
            write!(f, ", {dropped} not ({} cut short, {} under the least speed, {} slowed on the way, {} shook at rest as much as after)", self.cut_short, self.creeps, self.slowed, self.shook)?;
        }
        Ok(())
    }
}

/// A box turn is told from a car's by the velocity change along the lateral
/// axis of the estimate from before it, when that estimate's σ is at most
/// this, radians (10°); otherwise by the whole horizontal velocity change.
const LATERAL_MAX_SIGMA_RAD: f64 = 10.0 * std::f64::consts::PI / 180.0;

/// The newest sample of the last window a [`Classical`] saw, for
/// [`ClassicalConfig::gap_restart_s`].
#[derive(Clone, Copy, Debug)]
struct LastWindow {
    segment: u32,
    t_ns: u64,
    seq: u64,
}

impl LastWindow {
    /// Seconds without data between this window's newest sample and
    /// `first`'s oldest, `first` being the first window of a later segment.
    /// The samples in between that reached no window (the old segment's
    /// last few, fewer than a step, and a segment too short for a window)
    /// are taken off by their sequence numbers, which run on across a gap
    /// on the 20 Hz grid. Where they do not (the numbering started again)
    /// the gap is timed from this window's newest sample.
    fn gap_before(&self, first: &Window) -> f64 {
        let period_ns = 1e9 / OUTPUT_RATE_HZ;
        let oldest_ns = first.t_ns.saturating_sub(((WINDOW_LEN - 1) as f64 * period_ns) as u64);
        let oldest_seq = first.seq.saturating_sub(WINDOW_LEN as u64 - 1);
        let unseen = oldest_seq.checked_sub(self.seq.saturating_add(1)).unwrap_or(0);
        let data_ns = (unseen as f64 * period_ns) as u64;
        oldest_ns.saturating_sub(self.t_ns).saturating_sub(data_ns) as f64 * 1e-9
    }
}

/// Every set of statistics of a [`Classical`], for [`Classical::before_spin`].
#[derive(Clone, Debug)]
struct Snapshot {
    long: Stats,
    short: Stats,
    restarts: [Stats; MAX_RESTARTS],
}

/// Statistics that may replace the long-term ones at a re-mount.
#[derive(Clone, Debug, Default)]
struct Candidate {
    stats: Stats,
    /// Whether it runs (a restarted slot before its first start does not).
    active: bool,
    /// Consecutive steps it has disagreed with the long-term estimate.
    disagree: u32,
    /// Started after a gap ([`ClassicalConfig::gap_restart_s`]), and
    /// judged by [`ClassicalConfig::gap_restart_sigmas`].
    after_gap: bool,
}

impl Candidate {
    /// Count one step of disagreement with the long-term estimate (angle,
    /// variance): more than [`ClassicalConfig::change_deg`] and `sigmas` σ
    /// of both, with a sign voted by `sigmas`; true once it has disagreed
    /// for `steps` steps in a row.
    fn disagrees(&mut self, long: Option<(f64, f64)>, cfg: &ClassicalConfig, sigmas: f64, steps: u32) -> bool {
        let (true, Some((pl, vl))) = (self.active, long) else {
            self.disagree = 0;
            return false;
        };
        let Some((ps, vs, vote)) = self.stats.estimate_with_vote(cfg) else {
            self.disagree = 0;
            return false;
        };
        let d = wrap_pi(ps - pl).abs();
        let thr = cfg.change_deg.to_radians().max(sigmas * (vl.sqrt() + vs.sqrt()));
        // The σ of a voted axis does not cover its sign: a candidate whose
        // sign is barely voted cannot declare a re-mount.
        if d > thr && vote >= sigmas {
            self.disagree += 1;
        } else {
            self.disagree = 0;
        }
        self.disagree >= steps
    }
}

impl Classical {
    /// A fresh estimator.
    pub fn new(cfg: ClassicalConfig) -> Self {
        let short = Candidate { active: cfg.change_memory_s > 0.0, ..Candidate::default() };
        Classical {
            cfg,
            long: Stats::default(),
            short,
            restarts: Default::default(),
            next: 0,
            since_restart_s: f64::INFINITY,
            band: BandPass::default(),
            band_out: [[0.0; 3]; WINDOW_LEN],
            lowpassed: [[0.0; 6]; WINDOW_LEN],
            changes: 0,
            segment: None,
            last_window: None,
            kin: (cfg.method != ClassicalMethod::Turns).then(|| KinematicParams::of(&cfg)),
            box_turn: BoxTurn::default(),
            before_spin: None,
            rest: None,
            pull: None,
            pull_aways: PullAways::default(),
            spin_at_rest: false,
            motion: MotionConfig::default(),
        }
    }

    /// Follow fast rotations about up in the window's fresh samples. When
    /// one was the box turning in its holder, every statistic has been
    /// turned with it ([`ClassicalConfig::box_turn_deg`]), and the result is
    /// how many of the fresh samples (up to the turn's end) must not be
    /// added: they were logged in a turning frame.
    fn follow_box_turn(&mut self, window: &Window) -> Option<usize> {
        if self.cfg.box_turn_deg <= 0.0 {
            return None;
        }
        let mut turned = None;
        for (i, s) in window.fresh().iter().enumerate() {
            let was_spinning = self.box_turn.spinning();
            let max_s = if self.spin_at_rest { self.cfg.box_turn_max_s.max(self.cfg.box_turn_max_at_rest_s) } else { self.cfg.box_turn_max_s };
            let spin = self.box_turn.push(s[0] as f64, s[1] as f64, s[5] as f64, max_s);
            if !was_spinning && self.box_turn.spinning() {
                // This window's samples are not in the statistics yet.
                self.before_spin = Some(Snapshot { long: self.long.clone(), short: self.short.stats.clone(), restarts: self.restarts.clone().map(|c| c.stats) });
                self.spin_at_rest = self.standing(window.segment);
            }
            let Some(spin) = spin else { continue };
            let Some(before) = self.before_spin.take() else { continue };
            // The lateral axis of a good estimate from before the turn.
            let lateral = before.long.estimate(&self.cfg).filter(|&(_, var)| var <= LATERAL_MAX_SIGMA_RAD.powi(2)).map(|(psi, _)| [-psi.sin(), psi.cos()]);
            if !spin.is_box_turn(self.cfg.box_turn_deg, self.cfg.box_turn_force_ratio, lateral) {
                continue;
            }
            // The box turned by +angle: the vehicle's axes, seen from it, by −angle.
            self.long = before.long;
            self.short.stats = before.short;
            for (c, b) in self.restarts.iter_mut().zip(before.restarts) {
                c.stats = b;
            }
            let k = self.cfg.change_restarts as usize;
            for stats in [&mut self.long, &mut self.short.stats].into_iter().chain(self.restarts[..k].iter_mut().map(|c| &mut c.stats)) {
                stats.rotate(-spin.angle);
            }
            self.short.disagree = 0;
            for c in &mut self.restarts {
                c.disagree = 0;
            }
            self.changes += 1;
            turned = Some(i + 1);
        }
        turned
    }

    /// The fused long-term estimate: angle and variance (rad²).
    pub fn estimate(&self) -> Option<(f64, f64)> {
        self.long.estimate(&self.cfg)
    }

    /// Re-mounts detected so far.
    pub fn changes(&self) -> u32 {
        self.changes
    }

    /// What became of the pull-aways from rest so far.
    pub fn pull_aways(&self) -> PullAways {
        self.pull_aways
    }

    /// Whether the car stands in data segment `seg`: the last window was
    /// still, or the car has not reached the least pull-away speed since.
    fn standing(&self, seg: u32) -> bool {
        self.rest.is_some_and(|(s, _)| s == seg) || self.pull.is_some_and(|(s, p)| s == seg && p.peak < self.cfg.pull_away_min_speed_m_s)
    }

    /// The restarted candidates in use, youngest first.
    fn restarts_youngest_first(&mut self) -> impl Iterator<Item = &mut Candidate> {
        let k = self.cfg.change_restarts as usize;
        let (older, younger) = self.restarts[..k].split_at_mut(self.next);
        older.iter_mut().rev().chain(younger.iter_mut().rev())
    }

    /// Restart the oldest candidate every `change_restart_s` of driving.
    fn schedule_restart(&mut self, driven_s: f64) {
        if self.cfg.change_restart_s <= 0.0 {
            return;
        }
        self.since_restart_s += driven_s;
        if self.since_restart_s >= self.cfg.change_restart_s {
            self.restart_oldest(false);
        }
    }

    /// Start the oldest restarted candidate afresh.
    fn restart_oldest(&mut self, after_gap: bool) {
        self.restarts[self.next] = Candidate { active: true, after_gap, ..Candidate::default() };
        self.next = (self.next + 1) % self.cfg.change_restarts as usize;
        self.since_restart_s = 0.0;
    }

    /// Start a fresh candidate after a gap of at least
    /// [`ClassicalConfig::gap_restart_s`] before this window. The first window
    /// of a segment holds only samples from after the gap.
    fn restart_after_gap(&mut self, window: &Window) {
        let last = self.last_window.replace(LastWindow { segment: window.segment, t_ns: window.t_ns, seq: window.seq });
        let Some(last) = last.filter(|l| l.segment != window.segment && self.cfg.gap_restart_s > 0.0) else { return };
        if last.gap_before(window) >= self.cfg.gap_restart_s {
            self.restart_oldest(true);
        }
    }

    /// Follow a pull-away from rest ([`ClassicalConfig::pull_away_s`]):
    /// remember a still window's force, integrate the samples of the
    /// moving windows after it, and once the car has driven
    /// `pull_away_s`, count its velocity in every set of statistics. A
    /// gap, a box turn or a new standstill ends the pull-away uncounted.
    fn follow_pull_away(&mut self, window: &Window, moving: bool, turned: bool) {
        let seg = window.segment;
        if !moving || self.pull.is_some_and(|(s, _)| s != seg) || turned {
            self.pull_aways.cut_short += u32::from(self.pull.take().is_some());
        }
        if !moving {
            // Kept with the pull-away off too: a box turn at rest needs it.
            self.rest = Some((seg, Rest::of(window)));
            return;
        }
        if turned || self.cfg.pull_away_s <= 0.0 {
            // After a box turn, the force at rest was felt in the box's old frame.
            self.rest = None;
            return;
        }
        // The samples to integrate: the fresh ones, or after a still start.
        let mut from = WINDOW_LEN - window.new_samples;
        if self.pull.is_none() && !self.rest.is_some_and(|(s, _)| s == seg) {
            if let Some((rest, k)) = Rest::still_start(window, self.cfg.pull_away_still_start_s, &self.motion) {
                self.rest = Some((seg, rest));
                from = k;
            }
        }
        if self.pull.is_none() {
            if let Some((s, rest)) = self.rest.take().filter(|&(s, _)| s == seg) {
                self.pull = Some((s, PullAway { rest, ..PullAway::default() }));
            }
        }
        let Some((_, mut p)) = self.pull else { return };
        let need = (self.cfg.pull_away_s * OUTPUT_RATE_HZ).round().max(1.0) as usize;
        // A step in the levelled force (the box knocked or turned while the
        // car stands) also looks like motion while it is in the window; a
        // car that drove off is still moving a window and a step later.
        let confirm = need.max(WINDOW_LEN + crate::window::STEP_LEN);
        for s in &window.data[from..] {
            p.push(s, self.cfg.pull_away_min_speed_m_s);
            if p.samples == need {
                p.end = rotate_vec(p.v, -p.psi);
            }
            if p.samples >= confirm {
                break;
            }
        }
        if p.samples < confirm {
            self.pull = Some((seg, p));
            return;
        }
        self.pull = None;
        let Some(v) = p.counts(&self.cfg, &mut self.pull_aways) else { return };
        self.long.add_pull_away(v);
        if self.short.active {
            self.short.stats.add_pull_away(v);
        }
        for c in self.restarts.iter_mut().filter(|c| c.active) {
            c.stats.add_pull_away(v);
        }
    }

    /// Compare every candidate with the long-term estimate; true when a
    /// re-mount is declared (and the long-term statistics replaced). Every
    /// candidate counts its disagreement; the short-term one wins a tie,
    /// then the youngest restarted one, which holds the fewest samples
    /// from before the re-mount.
    fn check_change(&mut self) -> bool {
        let (long, cfg) = (self.long.estimate(&self.cfg), self.cfg);
        let mut winner = self.short.disagrees(long, &cfg, cfg.change_sigmas, cfg.change_steps).then(|| self.short.stats.clone());
        for c in self.restarts_youngest_first() {
            let (sigmas, steps) = if c.after_gap { (cfg.gap_restart_sigmas, 1) } else { (cfg.change_restart_sigmas, cfg.change_restart_steps) };
            if c.disagrees(long, &cfg, sigmas, steps) && winner.is_none() {
                winner = Some(c.stats.clone());
            }
        }
        let Some(stats) = winner else { return false };
        // The short-term statistics hold the old mounting's samples (up to
        // their memory) unless they won: they go on from the winner's, or
        // they would soon disagree with it and switch back.
        self.short.stats = stats.clone();
        self.long = stats;
        self.short.disagree = 0;
        // The restarted sets may hold samples from before the re-mount;
        // they start again on the schedule.
        self.restarts = Default::default();
        self.next = 0;
        self.since_restart_s = f64::INFINITY;
        self.changes += 1;
        true
    }
}

impl Estimator for Classical {
    fn name(&self) -> &'static str {
        "classical"
    }

    fn update(&mut self, window: &Window, moving: bool) -> Evidence {
        // The band-pass runs on every sample, so that its state stays continuous.
        let n = if self.cfg.vertical_correlation_steps > 0.0 { self.band.run(window, &self.cfg, &mut self.band_out) } else { 0 };
        let turned = self.follow_box_turn(window);
        let mut remount = turned.is_some();
        self.restart_after_gap(window);
        if moving {
            self.schedule_restart(window.fresh().len() as f64 / OUTPUT_RATE_HZ);
            let fresh = if self.cfg.lowpass_s > 0.0 { lowpass(window, self.cfg.lowpass_s, &mut self.lowpassed) } else { window.fresh() };
            // After a box turn, only the samples from its end on.
            let fresh = &fresh[turned.unwrap_or(0).min(fresh.len())..];
            let band = &self.band_out[..n];
            let kin = self.kin;
            let gap = self.segment != Some(window.segment);
            // A gap in the data: the integrated speed starts again.
            self.segment = Some(window.segment);
            let cfg = self.cfg;
            let add = |s: &mut Stats, memory_s: f64| {
                if gap {
                    s.kin.close();
                }
                s.add(fresh, band, memory_s, cfg.straight_rad_s, kin);
            };
            add(&mut self.long, cfg.memory_s);
            if self.short.active {
                add(&mut self.short.stats, cfg.change_memory_s);
            }
            for c in self.restarts.iter_mut().filter(|c| c.active) {
                add(&mut c.stats, cfg.memory_s);
            }
            self.follow_pull_away(window, true, turned.is_some());
            remount |= self.check_change();
        } else {
            self.follow_pull_away(window, false, false);
        }
        match self.estimate() {
            Some((psi, var)) => {
                let s0 = self.cfg.confidence_sigma_deg.to_radians();
                let conf = 1.0 / (1.0 + var / (s0 * s0));
                Evidence { yaw_rad: Some(psi), vector: [conf * psi.cos(), conf * psi.sin()], axis: [0.0; 2], confidence: conf, remount, accumulated: true }
            }
            None => Evidence { remount, ..Evidence::default() },
        }
    }

    fn use_motion(&mut self, motion: &MotionConfig) {
        self.motion = *motion;
    }

    fn reset(&mut self) {
        // The tally is about the drive, not the alignment, and the
        // thresholds are the stage's.
        *self = Classical { pull_aways: self.pull_aways, motion: self.motion, ..Classical::new(self.cfg) };
    }

    fn pull_away_tally(&self) -> Option<PullAways> {
        (self.cfg.pull_away_s > 0.0).then_some(self.pull_aways)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::window::STEP_LEN;

    /// A gap is the time without data: the few samples of the old segment
    /// after its last window count as data (at 20 Hz, up to 0.45 s), and so
    /// do the samples of a segment too short for a window. Timed from the
    /// last window, a gap of 4.8 s would have looked like 5.25 s and
    /// started a fresh set at `gap_restart_s` = 5.
    #[test]
    fn a_gap_is_timed_from_the_last_sample_before_it() {
        // The last window of segment 0: newest sample at 100 s, seq 1999.
        let last = Window { t_ns: 100_000_000_000, seq: 1999, segment: 0, new_samples: STEP_LEN, ..Window::default() };
        // The first window of a later segment whose oldest sample comes
        // `gap_s` after the old segment's last one, `tail` samples after
        // `last`'s newest; `seq_oldest` numbers that oldest sample.
        let first = |gap_s: f64, tail: u64, seq_oldest: u64, segment: u32| {
            let oldest_ns = 100_000_000_000 + tail * 50_000_000 + (gap_s * 1e9) as u64;
            Window { t_ns: oldest_ns + 99 * 50_000_000, seq: seq_oldest + 99, segment, new_samples: WINDOW_LEN, ..Window::default() }
        };
        let restarted = |next: &Window| {
            let mut c = Classical::new(ClassicalConfig::default());
            c.update(&last, false);
            c.update(next, false);
            c.restarts.iter().any(|r| r.active && r.after_gap)
        };
        assert_eq!(ClassicalConfig::default().gap_restart_s, 5.0);
        // 9 samples after the last window (2000..=2008), then 4.8 s without data.
        assert!(!restarted(&first(4.8, 9, 2009, 1)));
        assert!(restarted(&first(5.1, 9, 2009, 1)));
        // A 2 s segment (40 samples) between two gaps: their sum counts.
        let two_gaps = |each_s: f64| first(2.0 * each_s, 9 + 40, 2009 + 40, 2);
        assert!(!restarted(&two_gaps(2.4)));
        assert!(restarted(&two_gaps(2.55)));
        // The numbering started again (seq below the last window's): timed
        // from the last window, 4.8 + 0.45 s.
        assert!(restarted(&first(4.8, 9, 0, 1)));
        assert!(!restarted(&first(4.5, 9, 0, 1)));
    }

    #[test]
    fn check_names_the_bad_key_and_accepts_the_defaults() {
        assert_eq!(ClassicalConfig::default().check(), Ok(()));
        let bad = |c: ClassicalConfig| c.check().unwrap_err();
        assert!(bad(ClassicalConfig { lowpass_s: -1.0, ..Default::default() }).starts_with("classical.lowpass_s = -1"));
        assert!(bad(ClassicalConfig { lowpass_s: 6.0, ..Default::default() }).contains("from 0 (off) to 5 s"));
        assert!(bad(ClassicalConfig { min_turning_s: f64::NAN, ..Default::default() }).starts_with("classical.min_turning_s = NaN"));
        assert!(bad(ClassicalConfig { memory_s: 0.0, ..Default::default() }).starts_with("classical.memory_s = 0: must be a number above 0"));
        assert!(bad(ClassicalConfig { change_restarts: 0, ..Default::default() }).starts_with("classical.change_restarts = 0: must be from 1 to 8"));
        assert!(bad(ClassicalConfig { change_restarts: 9, ..Default::default() }).starts_with("classical.change_restarts = 9"));
        assert!(bad(ClassicalConfig { change_restart_s: -1.0, ..Default::default() }).starts_with("classical.change_restart_s = -1"));
        assert_eq!(bad(ClassicalConfig { kinematic_min_yaw_std_rad_s: -1.0, ..Default::default() }), "classical.kinematic_min_yaw_std_rad_s = -1: must be a number, 0 or more");
        assert_eq!(bad(ClassicalConfig { gap_restart_s: -1.0, ..Default::default() }), "classical.gap_restart_s = -1: must be a number, 0 or more");
        assert!(bad(ClassicalConfig { gap_restart_sigmas: f64::NAN, ..Default::default() }).starts_with("classical.gap_restart_sigmas = NaN"));
        // 0 turns either detector off.
        assert_eq!(ClassicalConfig { change_memory_s: 0.0, change_restart_s: 0.0, ..Default::default() }.check(), Ok(()));
        // So does 0 the box-turn detector; a negative or missing ratio is an error.
        assert_eq!(ClassicalConfig { box_turn_deg: 0.0, ..Default::default() }.check(), Ok(()));
        assert_eq!(bad(ClassicalConfig { box_turn_force_ratio: -0.1, ..Default::default() }), "classical.box_turn_force_ratio = -0.1: must be a number, 0 or more");
        assert!(bad(ClassicalConfig { box_turn_max_s: f64::INFINITY, ..Default::default() }).starts_with("classical.box_turn_max_s = inf"));
    }

    #[test]
    fn rotating_the_statistics_turns_vectors_and_forms_with_the_box() {
        // A form built from v·vᵀ + w·wᵀ turns into (Rv)(Rv)ᵀ + (Rw)(Rw)ᵀ.
        let outer = |vs: &[[f64; 2]]| vs.iter().fold([0.0; 3], |q, v| [q[0] + v[0] * v[0], q[1] + v[0] * v[1], q[2] + v[1] * v[1]]);
        let (v, w) = ([0.7, -0.2], [0.1, 1.3]);
        for angle in [0.3, -2.0, std::f64::consts::PI] {
            let want = outer(&[rotate_vec(v, angle), rotate_vec(w, angle)]);
            let got = rotate_form(outer(&[v, w]), angle);
            for k in 0..3 {
                assert!((got[k] - want[k]).abs() < 1e-12, "angle {angle}: {got:?} against {want:?}");
            }
        }
        // Counter-clockwise: x turns onto y.
        let y = rotate_vec([1.0, 0.0], std::f64::consts::FRAC_PI_2);
        assert!(y[0].abs() < 1e-12 && (y[1] - 1.0).abs() < 1e-12);
        // The principal axis of a turned form is turned by the same angle.
        let (_, _, axis) = sym2_eigen(rotate_form(outer(&[[2.0, 0.0]]), 0.5));
        assert!((axis - 0.5).abs() < 1e-9, "{axis}");
    }

    #[test]
    fn lowpass_is_a_moving_average_over_the_stream_across_windows() {
        let stream: Vec<[f32; 6]> = (0..400).map(|i| [0, 1, 2, 3, 4, 5].map(|c| ((i * 7 + c * 13) % 17) as f32 - 8.0)).collect();
        let (mut w, mut out) = (Window::default(), [[0.0; 6]; WINDOW_LEN]);
        let mut got = Vec::new();
        for end in (WINDOW_LEN..=stream.len()).step_by(STEP_LEN) {
            w.data.copy_from_slice(&stream[end - WINDOW_LEN..end]);
            w.new_samples = if end == WINDOW_LEN { WINDOW_LEN } else { STEP_LEN };
            got.extend_from_slice(lowpass(&w, 0.5, &mut out));
        }
        assert_eq!(got.len(), stream.len());
        for (i, g) in got.iter().enumerate() {
            let from = i.saturating_sub(9);
            for c in 0..6 {
                let want = stream[from..=i].iter().map(|s| s[c] as f64).sum::<f64>() / (i + 1 - from) as f64;
                assert!((g[c] as f64 - want).abs() < 1e-5, "sample {i}, channel {c}: {} against {want}", g[c]);
            }
        }
    }
}
