//! The smoother stage, in two modes.
//!
//! - [`SmootherMode::Average`], the paper's Algorithm 1 on the unit circle:
//!   every 0.5 s step it averages the last N = min(30, k) raw outputs as unit
//!   vectors (so nothing breaks at ±180°), optionally weighted by their
//!   confidence.
//! - [`SmootherMode::Fusion`], evidence fusion: every raw output carries an
//!   evidence vector whose length is its weight; the smoother sums them with
//!   exponential forgetting (a long and a short memory) and takes the angle
//!   of the sum. When the short sum disagrees with the long one by more than
//!   `change_deg` for `change_steps` steps, the box was re-mounted and the
//!   long sum restarts from the short one. Its confidence is the sum's,
//!   L / (L + `half_confidence_evidence`) for a sum of length L, unless the
//!   raw output says its confidence is already about an accumulated
//!   estimate (`RAW_FLAG_ACCUMULATED`, as the classical estimator's is):
//!   then that confidence is published as it is.
//!
//! In both modes the estimate is held while the vehicle is stationary, and
//! a re-mount the estimator declares (`RAW_FLAG_REMOUNT`) restarts the
//! smoother from what is known about the new mounting.

use nalgebra::{Rotation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::convention::wrap_pi;
use crate::message::{EstimateState, RawYaw, YawEstimate, RAW_FLAG_WINDOW};

/// Most raw outputs averaged (the paper's N = 30, i.e. 15 s at 2 Hz).
pub const MAX_N: usize = 30;

/// Fusion memory, seconds of driving, when `memory_s` is left at auto for
/// anything but the default model.
pub const FUSION_MEMORY_S: f64 = 120.0;

/// Fusion memory, seconds of driving, when `memory_s` is left at auto for
/// the default model (chosen on the train and validation drives).
pub const DEFAULT_MODEL_MEMORY_S: f64 = 5.0;

/// Outputs averaged for the classical estimator when `n` is left at auto:
/// its output already integrates minutes of statistics, so a long average
/// only adds lag (chosen on the train and validation drives; see
/// docs/estimator-notes.md, "What was tried").
pub const CLASSICAL_N: usize = 5;

/// How raw outputs are combined.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SmootherMode {
    /// The estimator's own choice: `average` for `classical` and the paper's
    /// model, `fusion` for the default MountNet model.
    #[default]
    Auto,
    /// The paper's Algorithm 1: mean of the last N unit vectors.
    Average,
    /// Sums of evidence vectors with forgetting and re-mount detection.
    Fusion,
}

impl std::str::FromStr for SmootherMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(SmootherMode::Auto),
            "average" => Ok(SmootherMode::Average),
            "fusion" => Ok(SmootherMode::Fusion),
            _ => Err(format!("unknown smoother '{s}', expected 'auto', 'average' or 'fusion'")),
        }
    }
}

/// Parameters of the smoother.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SmootherConfig {
    /// Combination mode.
    pub mode: SmootherMode,
    /// Average: window length N (at most [`MAX_N`]); 0, the default, is
    /// auto: [`CLASSICAL_N`] for the classical estimator and the paper's
    /// [`MAX_N`] otherwise (resolved by `PipelineConfig::smoother_config`;
    /// a smoother built directly takes [`MAX_N`]).
    pub n: usize,
    /// Average: weight each raw output by its confidence instead of equally.
    pub weighted: bool,
    /// Fusion: memory of the long evidence sum, seconds of driving; 0, the
    /// default, is auto: [`DEFAULT_MODEL_MEMORY_S`] for the default MountNet
    /// model, whose estimator hands over to the classical estimate (an
    /// accumulated output that a long memory would only delay), and
    /// [`FUSION_MEMORY_S`] otherwise (resolved by
    /// `PipelineConfig::smoother_config`; a smoother built directly takes
    /// [`FUSION_MEMORY_S`]).
    pub memory_s: f64,
    /// Fusion: memory of the short evidence sum used to detect a re-mount, seconds of driving.
    pub change_memory_s: f64,
    /// Fusion: a re-mount is declared when the short sum's angle differs from
    /// the long sum's by more than this, degrees ...
    pub change_deg: f64,
    /// ... while the short sum's confidence is at least this ...
    pub change_min_confidence: f64,
    /// ... for this many consecutive moving steps.
    pub change_steps: u32,
    /// Fusion: no estimate is given until the evidence for the forward
    /// sign (the signed evidence along the axis) reaches this; 1.5 makes the
    /// wrong sign e⁻³ ≈ 5 % as likely as the right one.
    pub min_sign_evidence: f64,
    /// Fusion: evidence length at which the confidence is 0.5 (the model's
    /// calibration replaces it when the estimator provides one; 0 = keep).
    pub half_confidence_evidence: f64,
}

impl Default for SmootherConfig {
    fn default() -> Self {
        SmootherConfig { mode: SmootherMode::Auto, n: 0, weighted: false, memory_s: 0.0, change_memory_s: 5.0, change_deg: 30.0, change_min_confidence: 0.5, change_steps: 4, half_confidence_evidence: 20.0, min_sign_evidence: 1.5 }
    }
}

/// Exponentially forgotten sum of evidence vectors.
#[derive(Clone, Copy, Debug, Default)]
struct EvidenceSum {
    v: [f64; 2],
}

impl EvidenceSum {
    fn add(&mut self, e: [f64; 2], lambda: f64) {
        self.v = [self.v[0] * lambda + e[0], self.v[1] * lambda + e[1]];
    }
}

/// The smoother stage: raw yaw in, estimate out, one for one.
#[derive(Clone, Debug)]
pub struct Smoother {
    cfg: SmootherConfig,
    long: EvidenceSum,
    short: EvidenceSum,
    long_axis: EvidenceSum,
    short_axis: EvidenceSum,
    /// Evidence since the short sum began to disagree: what a re-mount restarts from.
    pending: EvidenceSum,
    pending_axis: EvidenceSum,
    disagree: u32,
    changes: u32,
    ring: [[f64; 2]; MAX_N],
    conf: [f64; MAX_N],
    head: usize,
    len: usize,
    k: u32,
    yaw: f64,
    confidence: f64,
}

impl Smoother {
    /// A fresh smoother.
    pub fn new(cfg: SmootherConfig) -> Self {
        let cfg = SmootherConfig { n: if cfg.n == 0 { MAX_N } else { cfg.n.clamp(1, MAX_N) }, memory_s: if cfg.memory_s == 0.0 { FUSION_MEMORY_S } else { cfg.memory_s }, ..cfg };
        Smoother {
            cfg,
            long: EvidenceSum::default(),
            short: EvidenceSum::default(),
            long_axis: EvidenceSum::default(),
            short_axis: EvidenceSum::default(),
            pending: EvidenceSum::default(),
            pending_axis: EvidenceSum::default(),
            disagree: 0,
            changes: 0,
            ring: [[0.0; 2]; MAX_N],
            conf: [0.0; MAX_N],
            head: 0,
            len: 0,
            k: 0,
            yaw: f64::NAN,
            confidence: 0.0,
        }
    }

    /// Forget everything (alignment reset).
    pub fn reset(&mut self) {
        *self = Smoother::new(self.cfg);
    }

    /// Number of updates so far.
    pub fn updates(&self) -> u32 {
        self.k
    }

    /// Re-mounts so far: detected by the fusion smoother itself, or declared
    /// by the estimator (`RAW_FLAG_REMOUNT`).
    pub fn changes(&self) -> u32 {
        self.changes
    }

    /// The combination mode in use.
    pub fn mode(&self) -> SmootherMode {
        self.cfg.mode
    }

    fn fusion_confidence(&self, len: f64) -> f64 {
        let h = self.cfg.half_confidence_evidence.max(1e-9);
        len / (len + h)
    }

    /// Fusion mode: add one signed and one axis evidence vector and return
    /// (yaw, confidence), or `None` while the sign is not yet known.
    fn fuse(&mut self, e: [f64; 2], axis: [f64; 2]) -> Option<(f64, f64)> {
        let lambda = (-0.5 / self.cfg.memory_s.max(0.5)).exp();
        let lambda_s = (-0.5 / self.cfg.change_memory_s.max(0.5)).exp();
        self.long.add(e, lambda);
        self.short.add(e, lambda_s);
        self.long_axis.add(axis, lambda);
        self.short_axis.add(axis, lambda_s);
        let (long_yaw, long_k, long_sign) = combine_evidence_signed(self.long.v, self.long_axis.v);
        let (short_yaw, short_k, short_sign) = combine_evidence_signed(self.short.v, self.short_axis.v);
        let d = wrap_pi(short_yaw - long_yaw).abs();
        let min_sign = self.cfg.min_sign_evidence;
        if d > self.cfg.change_deg.to_radians() && self.fusion_confidence(short_k) >= self.cfg.change_min_confidence && short_sign >= min_sign && self.yaw.is_finite() {
            if self.disagree == 0 {
                self.pending = EvidenceSum::default();
                self.pending_axis = EvidenceSum::default();
            }
            self.disagree += 1;
            self.pending.add(e, 1.0);
            self.pending_axis.add(axis, 1.0);
            if self.disagree >= self.cfg.change_steps {
                // Re-mounted: restart from the evidence that disagreed, the
                // only evidence known to be about the new mounting.
                self.long = self.pending;
                self.long_axis = self.pending_axis;
                self.short = self.pending;
                self.short_axis = self.pending_axis;
                self.disagree = 0;
                self.changes += 1;
                let (yaw, k) = combine_evidence(self.long.v, self.long_axis.v);
                return Some((yaw, self.fusion_confidence(k)));
            }
        } else {
            self.disagree = 0;
        }
        if !self.yaw.is_finite() && long_sign < min_sign {
            // Not yet: the axis may be known, but not which way is forward.
            return None;
        }
        Some((long_yaw, self.fusion_confidence(long_k)))
    }

    fn average(&mut self, raw: &RawYaw) -> (f64, f64) {
        let y = raw.yaw_rad as f64;
        let w = if self.cfg.weighted { (raw.confidence as f64).max(1e-6) } else { 1.0 };
        self.ring[self.head] = [w * y.cos(), w * y.sin()];
        self.conf[self.head] = raw.confidence as f64;
        self.head = (self.head + 1) % self.cfg.n;
        self.len = (self.len + 1).min(self.cfg.n);
        let (mut sx, mut sy, mut sw, mut sc) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..self.len {
            sx += self.ring[i][0];
            sy += self.ring[i][1];
            sw += (self.ring[i][0].powi(2) + self.ring[i][1].powi(2)).sqrt();
            sc += self.conf[i];
        }
        // Concentration of the averaged vectors times their mean confidence.
        let r = if sw > 0.0 { (sx * sx + sy * sy).sqrt() / sw } else { 0.0 };
        (sy.atan2(sx), r * sc / self.len as f64)
    }

    /// The estimator declared a re-mount: drop what is about the old
    /// mounting. Average forgets its ring. Fusion keeps only the short sums
    /// and, as at start-up, gives no estimate until the sign evidence
    /// reaches `min_sign_evidence` again.
    ///
    /// When the output that declares it is an accumulated estimate
    /// ([`RawYaw::is_accumulated`]), the estimator has already restarted its
    /// own memory from what it knows about the new mounting (or turned it
    /// with the box, [`crate::box_turn`]), and fusion drops the short sums
    /// too: they hold its estimates of the old mounting.
    fn restart(&mut self, accumulated: bool) {
        self.len = 0;
        self.head = 0;
        if accumulated {
            self.short = EvidenceSum::default();
            self.short_axis = EvidenceSum::default();
        }
        self.long = self.short;
        self.long_axis = self.short_axis;
        if self.cfg.mode == SmootherMode::Fusion {
            // As at start-up, no estimate until the sign is known again.
            self.yaw = f64::NAN;
        }
        self.disagree = 0;
        self.changes += 1;
    }

    /// Process one raw output.
    pub fn update(&mut self, raw: &RawYaw) -> YawEstimate {
        if raw.is_remount() {
            self.restart(raw.is_accumulated());
        }
        let has_window = raw.flags & RAW_FLAG_WINDOW != 0;
        let state = if !has_window {
            EstimateState::WarmingUp
        } else if !raw.is_moving() {
            EstimateState::Stationary
        } else if raw.is_valid() {
            let fused = match self.cfg.mode {
                SmootherMode::Fusion => {
                    let fused = self.fuse([raw.vector[0] as f64, raw.vector[1] as f64], [raw.axis[0] as f64, raw.axis[1] as f64]);
                    // An estimator that accumulates knows its confidence better than the sum does.
                    let accumulated = raw.is_accumulated();
                    fused.map(|(yaw, conf)| (yaw, if accumulated { raw.confidence as f64 } else { conf }))
                }
                SmootherMode::Average | SmootherMode::Auto => Some(self.average(raw)),
            };
            match fused {
                Some((yaw, conf)) => {
                    self.k += 1;
                    self.yaw = yaw;
                    self.confidence = conf;
                    EstimateState::Tracking
                }
                None => EstimateState::WarmingUp,
            }
        } else if self.k == 0 {
            EstimateState::WarmingUp
        } else {
            EstimateState::Tracking
        };
        let quat = if self.yaw.is_finite() { mounting_quaternion(raw.roll as f64, raw.pitch as f64, self.yaw) } else { [f32::NAN; 4] };
        YawEstimate {
            t_ns: raw.t_ns,
            seq: raw.seq,
            yaw_rad: self.yaw as f32,
            raw_yaw_rad: if raw.is_valid() { raw.yaw_rad } else { f32::NAN },
            roll: raw.roll,
            pitch: raw.pitch,
            quat,
            confidence: self.confidence as f32,
            state: state as u8,
            reserved: [0; 3],
            n: self.k,
        }
    }
}

/// Axis evidence (its concentration on ψ, 4|z|) below this fraction of the
/// signed evidence |y| counts as none in [`combine_evidence_signed`].
pub const FADED_AXIS: f64 = 1e-3;

/// Fuse a signed evidence vector `y` (von Mises natural parameter on ψ) and
/// an axis evidence vector `z` (on 2ψ), as the classical estimator fuses its
/// turn and straight-driving statistics: the axis ½·∠z takes its sign from
/// ∠y, then the two angles are averaged with weights |y| and 4|z| (the
/// concentrations on ψ). Returns (ψ, total concentration); ψ = ∠y when
/// there is no axis evidence.
pub fn combine_evidence(y: [f64; 2], z: [f64; 2]) -> (f64, f64) {
    let c = combine_evidence_signed(y, z);
    (c.0, c.1)
}

/// [`combine_evidence`] plus the evidence for the sign: y's component along
/// the chosen axis (the log-odds of the sign against its opposite is twice
/// it); |y| when there is no axis evidence, or when it has faded to less
/// than [`FADED_AXIS`] of the signed evidence (an estimator that stops
/// giving axis evidence leaves a decaying sum whose direction would
/// otherwise still decide the sign).
pub fn combine_evidence_signed(y: [f64; 2], z: [f64; 2]) -> (f64, f64, f64) {
    let ky = y[0].hypot(y[1]);
    let kz = z[0].hypot(z[1]);
    let psi_y = y[1].atan2(y[0]);
    if kz <= 0.0 || 4.0 * kz < FADED_AXIS * ky {
        return (psi_y, ky + 4.0 * kz, ky);
    }
    let mut axis = 0.5 * z[1].atan2(z[0]);
    if wrap_pi(axis - psi_y).abs() > std::f64::consts::FRAC_PI_2 {
        axis = wrap_pi(axis + std::f64::consts::PI);
    }
    let wa = 4.0 * kz;
    let psi = wrap_pi(psi_y + wa / (ky + wa) * wrap_pi(axis - psi_y));
    (psi, ky + wa, y[0] * axis.cos() + y[1] * axis.sin())
}

/// The full mounting rotation sensor → vehicle (x forward, y left, z up) as
/// (w, x, y, z): level with roll and pitch, then turn by −ψ about up.
pub fn mounting_quaternion(roll: f64, pitch: f64, yaw: f64) -> [f32; 4] {
    let level = Rotation3::from_euler_angles(roll, pitch, 0.0);
    let turn = Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), -yaw);
    let q = UnitQuaternion::from_rotation_matrix(&(turn * level));
    [q.w as f32, q.i as f32, q.j as f32, q.k as f32]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::{RAW_FLAG_ACCUMULATED, RAW_FLAG_MOVING, RAW_FLAG_REMOUNT, RAW_FLAG_VALID};

    fn raw(deg: f64, moving: bool) -> RawYaw {
        let mut flags = RAW_FLAG_WINDOW | RAW_FLAG_VALID;
        if moving {
            flags |= RAW_FLAG_MOVING;
        }
        RawYaw { yaw_rad: deg.to_radians() as f32, confidence: 1.0, flags, ..Default::default() }
    }

    #[test]
    fn wraps_around_180() {
        let mut s = Smoother::new(SmootherConfig::default());
        let mut e = YawEstimate::default();
        for i in 0..40 {
            let d = if i % 2 == 0 { 178.0 } else { -178.0 };
            e = s.update(&raw(d, true));
        }
        let deg = (e.yaw_rad as f64).to_degrees();
        assert!(deg.abs() > 179.5, "averaged across ±180 to {deg}");
    }

    #[test]
    fn holds_when_stationary() {
        let mut s = Smoother::new(SmootherConfig::default());
        for _ in 0..10 {
            s.update(&raw(20.0, true));
        }
        let e = s.update(&raw(-90.0, false));
        assert_eq!(e.state(), EstimateState::Stationary);
        assert!(((e.yaw_rad as f64).to_degrees() - 20.0).abs() < 1e-4);
        assert_eq!(e.n, 10);
        let e = s.update(&RawYaw { flags: 0, ..Default::default() });
        assert_eq!(e.state(), EstimateState::WarmingUp);
    }

    #[test]
    fn averages_only_the_last_n() {
        let mut s = Smoother::new(SmootherConfig::default());
        for _ in 0..30 {
            s.update(&raw(10.0, true));
        }
        let mut e = YawEstimate::default();
        for _ in 0..30 {
            e = s.update(&raw(40.0, true));
        }
        assert!(((e.yaw_rad as f64).to_degrees() - 40.0).abs() < 1e-4);
    }

    fn ev(deg: f64, len: f64) -> RawYaw {
        let r = deg.to_radians();
        RawYaw { yaw_rad: r as f32, vector: [(len * r.cos()) as f32, (len * r.sin()) as f32], confidence: 0.5, flags: RAW_FLAG_WINDOW | RAW_FLAG_VALID | RAW_FLAG_MOVING, ..Default::default() }
    }

    #[test]
    fn axis_evidence_takes_its_sign_from_the_signed_evidence() {
        // Weak signed evidence near 150°, strong axis at 160° mod 180 (2ψ = 320°).
        let z = [(320f64).to_radians().cos() * 50.0, (320f64).to_radians().sin() * 50.0];
        let (psi, k) = combine_evidence([150f64.to_radians().cos(), 150f64.to_radians().sin()], z);
        assert!((psi.to_degrees() - 160.0).abs() < 0.5, "{}", psi.to_degrees());
        assert!(k > 200.0);
        // The same axis with the sign evidence pointing the other way: −20°.
        let (psi, _) = combine_evidence([(-10f64).to_radians().cos(), (-10f64).to_radians().sin()], z);
        assert!((psi.to_degrees() + 20.0).abs() < 0.5, "{}", psi.to_degrees());
        // No axis evidence: the signed angle alone.
        let (psi, _) = combine_evidence([0.0, 2.0], [0.0, 0.0]);
        assert!((psi.to_degrees() - 90.0).abs() < 1e-9);
    }

    #[test]
    fn fusion_publishes_an_accumulating_estimators_confidence() {
        let cfg = SmootherConfig { mode: SmootherMode::Fusion, memory_s: 5.0, ..SmootherConfig::default() };
        let (mut own, mut passed) = (Smoother::new(cfg), Smoother::new(cfg));
        let (mut a, mut b) = (YawEstimate::default(), YawEstimate::default());
        for _ in 0..40 {
            let r = RawYaw { confidence: 0.97, ..ev(30.0, 2.0) };
            a = own.update(&r);
            b = passed.update(&RawYaw { flags: r.flags | RAW_FLAG_ACCUMULATED, ..r });
        }
        // Same angle; the sum of ~10 steps of length 2 alone says about 0.5.
        assert_eq!(a.yaw_rad, b.yaw_rad);
        assert!(a.confidence < 0.6, "evidence-sum confidence {}", a.confidence);
        assert_eq!(b.confidence, 0.97);
    }

    /// An estimator that gave axis evidence across the true direction, and
    /// then only signed evidence (as the default model does once it hands
    /// over to the classical estimate): the faded axis must not keep the
    /// sign evidence at zero, and with it the estimate unpublished, for ever.
    #[test]
    fn a_faded_axis_does_not_hold_back_the_sign_for_ever() {
        let mut s = Smoother::new(SmootherConfig { mode: SmootherMode::Fusion, memory_s: 5.0, ..SmootherConfig::default() });
        // 5 s of a strong axis on the 90°/−90° line (2ψ = 180°) with a weak sign.
        for _ in 0..10 {
            let mut r = ev(90.0, 0.2);
            r.axis = [-50.0, 0.0];
            assert!(s.update(&r).yaw_rad.is_nan(), "no sign yet");
        }
        // Then signed evidence at 0° alone, 0.5 a step, for 2 minutes.
        let mut first = None;
        for i in 0..240 {
            let e = s.update(&ev(0.0, 0.5));
            if first.is_none() && e.yaw_rad.is_finite() {
                first = Some(i);
                assert!((e.yaw_rad as f64).to_degrees().abs() < 1.0, "{e:?}");
            }
        }
        // The axis sum (about 330) fades by e^-0.1 a step; |y| settles near
        // 5, so the axis counts as faded after about 125 steps.
        let first = first.expect("an estimate within 2 minutes of signed evidence");
        assert!(first > 100, "published after {first} steps, while the axis was still strong");
        let (_, _, sign) = combine_evidence_signed([5.0, 0.0], [-1e-6, 0.0]);
        assert_eq!(sign, 5.0);
        let (_, _, sign) = combine_evidence_signed([5.0, 0.0], [-5.0, 0.0]);
        assert!(sign.abs() < 1e-9, "a strong axis across y gives no sign evidence: {sign}");
    }

    #[test]
    fn fusion_weights_by_evidence_length() {
        let mut s = Smoother::new(SmootherConfig { mode: SmootherMode::Fusion, half_confidence_evidence: 1.0, ..SmootherConfig::default() });
        // Strong evidence at 10°, weak at 90°: the sum stays near 10°.
        let mut e = YawEstimate::default();
        for i in 0..40 {
            e = s.update(&if i % 2 == 0 { ev(10.0, 1.0) } else { ev(90.0, 0.05) });
        }
        let deg = (e.yaw_rad as f64).to_degrees();
        assert!((deg - 12.0).abs() < 2.0, "fused to {deg}");
        assert!(e.confidence > 0.9, "confidence {}", e.confidence);
        assert_eq!(s.changes(), 0);
    }

    #[test]
    fn fusion_detects_a_remount() {
        let mut s = Smoother::new(SmootherConfig { mode: SmootherMode::Fusion, half_confidence_evidence: 1.0, ..SmootherConfig::default() });
        for _ in 0..200 {
            s.update(&ev(0.0, 0.3));
        }
        let mut steps = 0;
        let mut e = YawEstimate::default();
        while steps < 40 {
            e = s.update(&ev(60.0, 0.3));
            steps += 1;
            if ((e.yaw_rad as f64).to_degrees() - 60.0).abs() < 1.0 {
                break;
            }
        }
        assert_eq!(s.changes(), 1);
        assert!(steps <= 12, "took {steps} steps");
        // Without the change detector the long sum would still point near 0° after 6 s.
        let _ = e;
    }

    #[test]
    fn a_declared_remount_restarts_the_average() {
        let mut s = Smoother::new(SmootherConfig::default());
        for _ in 0..30 {
            s.update(&raw(10.0, true));
        }
        // Without the flag one new output barely moves the average of 30 ...
        let mut t = s.clone();
        let e = t.update(&raw(100.0, true));
        assert!(((e.yaw_rad as f64).to_degrees() - 10.0).abs() < 5.0);
        // ... with it, the old mounting is forgotten at once.
        let e = s.update(&RawYaw { flags: raw(100.0, true).flags | RAW_FLAG_REMOUNT, ..raw(100.0, true) });
        assert!(((e.yaw_rad as f64).to_degrees() - 100.0).abs() < 1e-4);
        assert_eq!((s.changes(), e.n), (1, 31));
    }

    #[test]
    fn a_declared_remount_makes_fusion_wait_for_the_sign_again() {
        // The smoother's own detector off: only the estimator's flag acts.
        let cfg = SmootherConfig { mode: SmootherMode::Fusion, half_confidence_evidence: 1.0, change_deg: 180.0, ..SmootherConfig::default() };
        let mut s = Smoother::new(cfg);
        for _ in 0..200 {
            s.update(&ev(0.0, 0.05));
        }
        assert_eq!(s.update(&ev(0.0, 0.05)).state(), EstimateState::Tracking);
        let flagged = |deg: f64, len: f64| RawYaw { flags: ev(deg, len).flags | RAW_FLAG_REMOUNT, ..ev(deg, len) };
        // Re-mounted to 120°: the short sum is too weak to know the sign,
        // so, as at start-up, there is no estimate ...
        let mut unflagged = s.clone();
        let e = s.update(&flagged(120.0, 0.05));
        assert_eq!(e.state(), EstimateState::WarmingUp);
        assert!(e.yaw_rad.is_nan());
        assert_eq!(s.changes(), 1);
        // ... until evidence about the new mounting has come in; without
        // the flag the old evidence still holds the estimate far away.
        let (mut e, mut u) = (e, YawEstimate::default());
        for _ in 0..20 {
            e = s.update(&ev(120.0, 0.3));
            u = unflagged.update(&ev(120.0, 0.3));
        }
        assert_eq!(e.state(), EstimateState::Tracking);
        assert!(((e.yaw_rad as f64).to_degrees() - 120.0).abs() < 5.0, "{}", (e.yaw_rad as f64).to_degrees());
        assert!(((u.yaw_rad as f64).to_degrees() - 120.0).abs() > 20.0, "{}", (u.yaw_rad as f64).to_degrees());
    }

    #[test]
    fn a_remount_an_accumulating_estimator_declares_drops_the_short_sums() {
        // An estimator that accumulates (the default model's handover to
        // the classical statistics) has already restarted or turned its own
        // memory: its next output is about the new mounting alone.
        let cfg = SmootherConfig { mode: SmootherMode::Fusion, change_deg: 180.0, ..SmootherConfig::default() };
        let acc = |deg: f64, remount: bool| {
            let r = ev(deg, 2.0);
            RawYaw { flags: r.flags | RAW_FLAG_ACCUMULATED | if remount { RAW_FLAG_REMOUNT } else { 0 }, ..r }
        };
        let mut s = Smoother::new(cfg);
        for _ in 0..200 {
            s.update(&acc(0.0, false));
        }
        // Without the accumulated flag the short sums (5 s) still hold 0°.
        let mut window_only = s.clone();
        let e = s.update(&acc(120.0, true));
        assert!(((e.yaw_rad as f64).to_degrees() - 120.0).abs() < 1e-3, "{}", (e.yaw_rad as f64).to_degrees());
        assert_eq!((e.state(), s.changes()), (EstimateState::Tracking, 1));
        let r = ev(120.0, 2.0);
        let mut u = window_only.update(&RawYaw { flags: r.flags | RAW_FLAG_REMOUNT, ..r });
        for _ in 0..3 {
            u = window_only.update(&ev(120.0, 2.0));
        }
        assert!(((u.yaw_rad as f64).to_degrees() - 120.0).abs() > 20.0, "{}", (u.yaw_rad as f64).to_degrees());
    }

    #[test]
    fn quaternion_maps_forward_axis_to_x() {
        // Level sensor mounted at +30°: the vehicle's forward axis is at azimuth 30° in the sensor frame.
        let q = mounting_quaternion(0.0, 0.0, 30f64.to_radians());
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64));
        let f = nalgebra::Vector3::new(30f64.to_radians().cos(), 30f64.to_radians().sin(), 0.0);
        let v = q * f;
        assert!((v.x - 1.0).abs() < 1e-6 && v.y.abs() < 1e-6);
    }
}
