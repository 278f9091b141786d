//! The estimator trait and the classical, GNSS-free estimator.

use serde::{Deserialize, Serialize};

use crate::convention::wrap_pi;
use crate::window::{Window, WINDOW_LEN};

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
    /// Memory of the short-term statistics used to detect a re-mount, seconds of driving.
    pub change_memory_s: f64,
    /// A re-mount is declared when the short-term estimate differs from the
    /// long-term one by more than this, degrees, and by `change_sigmas` σ
    /// of both ...
    pub change_deg: f64,
    /// ... (the σ of both summed) ...
    pub change_sigmas: f64,
    /// ... for this many consecutive steps.
    pub change_steps: u32,
    /// Vertical-curvature evidence: the band-pass applied to a_z and the
    /// horizontal rates before they are correlated, length of the high-pass
    /// box, seconds (at most 12.8).
    pub vertical_highpass_s: f64,
    /// ... and length of the low-pass box, seconds (at most 3.2).
    pub vertical_lowpass_s: f64,
    /// Correlation length of the vertical evidence of successive 0.5 s steps,
    /// in steps (scales its variance); 0, the default, turns the vertical
    /// evidence off (on the training and validation drives it did not
    /// improve the eval; see the README).
    pub vertical_correlation_steps: f64,
    /// Without turn evidence, the axis is given a sign only when the vertical
    /// evidence's vote (its component along the axis over its σ) exceeds this.
    pub vertical_min_vote: f64,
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
            vertical_highpass_s: 10.0,
            vertical_lowpass_s: 0.5,
            vertical_correlation_steps: 0.0,
            vertical_min_vote: 3.0,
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
    /// Σ a_z ω_h over the band-passed signals (points to the vehicle's right).
    v: [f64; 2],
    /// Σ b bᵀ (xx, xy, yy) over the steps' vertical evidence b, for its variance.
    vm: [f64; 3],
}

impl Stats {
    /// Add the fresh samples of a window and their band-passed (a_z, ω_x, ω_y).
    fn add(&mut self, fresh: &[[f32; 6]], band: &[[f64; 3]], memory_s: f64, straight: f64) {
        let lambda = (-(fresh.len() as f64 * 0.05) / memory_s).exp();
        for v in self.c.iter_mut().chain(&mut self.m).chain(&mut self.s1).chain(&mut self.s2).chain(&mut self.v).chain(&mut self.vm) {
            *v *= lambda;
        }
        self.n_s *= lambda;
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
            }
        }
    }

    /// The turn estimate: forward angle and its variance (rad²).
    ///
    /// Σ a_h ω_z points to the vehicle's left (a_lat = v·ω_z), so forward is
    /// that direction turned by −90°.
    fn turn_estimate(&self, cfg: &ClassicalConfig) -> Option<(f64, f64)> {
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
        let tr = cxx + cyy;
        let det = cxx * cyy - cxy * cxy;
        let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
        let (l1, l2) = (tr / 2.0 + disc, (tr / 2.0 - disc).max(0.0));
        if l1 - l2 <= 1e-12 {
            return None;
        }
        let theta = 0.5 * (2.0 * cxy).atan2(cxx - cyy);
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
        let turn = self.turn_estimate(cfg).filter(|(_, var)| var.sqrt() <= cfg.min_turn_sigma_deg.to_radians());
        let vertical = self.vertical_estimate(cfg);
        let Some((axis, var_a)) = self.axis_estimate(cfg) else { return turn.map(|(psi, var)| (psi, var, f64::INFINITY)) };
        let vote = |e: Option<(f64, f64)>| e.map_or(0.0, |(psi, var)| wrap_pi(psi - axis).cos() / var.sqrt().max(1e-6));
        let z = vote(turn) + vote(vertical);
        if turn.is_none() && z.abs() < cfg.vertical_min_vote {
            return None;
        }
        let cand = if z >= 0.0 { axis } else { wrap_pi(axis + std::f64::consts::PI) };
        // The signed estimates that agree with the chosen sign sharpen the
        // axis; one that the vote overruled is no use.
        let agrees = |e: &(f64, f64)| wrap_pi(e.0 - cand).abs() <= std::f64::consts::FRAC_PI_2;
        let (psi, var) = [turn, vertical].into_iter().flatten().filter(agrees).fold((cand, var_a), fuse);
        Some((psi, var, z.abs()))
    }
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
/// - All are accumulated over time with exponential forgetting and fused
///   with weights from their approximate angular variances.
/// - Re-mount: a second set of statistics with a short memory runs alongside;
///   when it disagrees with the long-term estimate by more than
///   `change_deg` (and `change_sigmas` σ) for `change_steps` steps, the
///   long-term statistics are replaced by the short-term ones, and the
///   output says so ([`Evidence::remount`]) so that the smoother restarts.
#[derive(Clone, Debug)]
pub struct Classical {
    cfg: ClassicalConfig,
    long: Stats,
    short: Stats,
    band: BandPass,
    band_out: [[f64; 3]; WINDOW_LEN],
    disagree: u32,
    changes: u32,
}

impl Classical {
    /// A fresh estimator.
    pub fn new(cfg: ClassicalConfig) -> Self {
        Classical { cfg, long: Stats::default(), short: Stats::default(), band: BandPass::default(), band_out: [[0.0; 3]; WINDOW_LEN], disagree: 0, changes: 0 }
    }

    /// The fused long-term estimate: angle and variance (rad²).
    pub fn estimate(&self) -> Option<(f64, f64)> {
        self.long.estimate(&self.cfg)
    }

    /// Re-mounts detected so far.
    pub fn changes(&self) -> u32 {
        self.changes
    }

    /// Compare the short-term with the long-term estimate; true when a
    /// re-mount is declared (and the long-term statistics restarted).
    fn check_change(&mut self) -> bool {
        let (Some((pl, vl)), Some((ps, vs, vote))) = (self.long.estimate(&self.cfg), self.short.estimate_with_vote(&self.cfg)) else {
            self.disagree = 0;
            return false;
        };
        let d = wrap_pi(ps - pl).abs();
        let thr = self.cfg.change_deg.to_radians().max(self.cfg.change_sigmas * (vl.sqrt() + vs.sqrt()));
        // The σ of a voted axis does not cover its sign: a short-term
        // estimate whose sign is barely voted cannot declare a re-mount.
        if d > thr && vote >= self.cfg.change_sigmas {
            self.disagree += 1;
            if self.disagree >= self.cfg.change_steps {
                self.long = self.short.clone();
                self.disagree = 0;
                self.changes += 1;
                return true;
            }
        } else {
            self.disagree = 0;
        }
        false
    }
}

impl Estimator for Classical {
    fn name(&self) -> &'static str {
        "classical"
    }

    fn update(&mut self, window: &Window, moving: bool) -> Evidence {
        // The band-pass runs on every sample, so that its state stays continuous.
        let n = if self.cfg.vertical_correlation_steps > 0.0 { self.band.run(window, &self.cfg, &mut self.band_out) } else { 0 };
        let mut remount = false;
        if moving {
            let (fresh, band) = (window.fresh(), &self.band_out[..n]);
            self.long.add(fresh, band, self.cfg.memory_s, self.cfg.straight_rad_s);
            self.short.add(fresh, band, self.cfg.change_memory_s, self.cfg.straight_rad_s);
            remount = self.check_change();
        }
        match self.estimate() {
            Some((psi, var)) => {
                let s0 = self.cfg.confidence_sigma_deg.to_radians();
                let conf = 1.0 / (1.0 + var / (s0 * s0));
                Evidence { yaw_rad: Some(psi), vector: [conf * psi.cos(), conf * psi.sin()], axis: [0.0; 2], confidence: conf, remount }
            }
            None => Evidence { remount, ..Evidence::default() },
        }
    }

    fn reset(&mut self) {
        *self = Classical::new(self.cfg);
    }
}
