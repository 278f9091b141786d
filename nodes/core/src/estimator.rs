//! The estimator trait and the classical, GNSS-free estimator.

use serde::{Deserialize, Serialize};

use crate::convention::wrap_pi;
use crate::window::Window;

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
#[serde(default)]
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
    /// long-term one by more than this, degrees (and by 3 σ of both) ...
    pub change_deg: f64,
    /// ... for this many consecutive steps.
    pub change_steps: u32,
}

impl Default for ClassicalConfig {
    fn default() -> Self {
        ClassicalConfig {
            memory_s: 120.0,
            straight_rad_s: 0.03,
            correlation_samples: 10.0,
            confidence_sigma_deg: 5.0,
            min_turn_sigma_deg: 45.0,
            change_memory_s: 60.0,
            change_deg: 20.0,
            change_steps: 20,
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
}

impl Stats {
    fn add(&mut self, fresh: &[[f32; 6]], memory_s: f64, straight: f64) {
        let lambda = (-(fresh.len() as f64 * 0.05) / memory_s).exp();
        for v in self.c.iter_mut().chain(self.m.iter_mut()).chain(self.s1.iter_mut()).chain(self.s2.iter_mut()) {
            *v *= lambda;
        }
        self.n_s *= lambda;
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
    fn turn_estimate(&self, cfg: &ClassicalConfig) -> Option<(f64, f64)> {
        let [cx, cy] = self.c;
        let n2 = cx * cx + cy * cy;
        if n2 <= 0.0 {
            return None;
        }
        let lat = cy.atan2(cx);
        // Unit vector perpendicular to the lateral direction.
        let (px, py) = (-cy / n2.sqrt(), cx / n2.sqrt());
        let var_perp = self.m[0] * px * px + 2.0 * self.m[1] * px * py + self.m[2] * py * py;
        let var = cfg.correlation_samples * var_perp / n2;
        Some((wrap_pi(lat - std::f64::consts::FRAC_PI_2), var))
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
    fn estimate(&self, cfg: &ClassicalConfig) -> Option<(f64, f64)> {
        let (psi_t, var_t) = self.turn_estimate(cfg)?;
        if var_t.sqrt() > cfg.min_turn_sigma_deg.to_radians() {
            return None;
        }
        let Some((axis, var_a)) = self.axis_estimate(cfg) else { return Some((psi_t, var_t)) };
        // Resolve the axis' sign with the turn estimate.
        let cand = if wrap_pi(axis - psi_t).abs() <= std::f64::consts::FRAC_PI_2 { axis } else { wrap_pi(axis + std::f64::consts::PI) };
        let (wt, wa) = (1.0 / var_t.max(1e-12), 1.0 / var_a.max(1e-12));
        let psi = wrap_pi(psi_t + wa / (wt + wa) * wrap_pi(cand - psi_t));
        Some((psi, 1.0 / (wt + wa)))
    }
}

/// The classical estimator.
///
/// - Lateral axis: in a turn the horizontal specific force has a lateral
///   part a_lat = v·ω_z with v > 0, so Σ a_h·ω_z points to the vehicle's
///   left; forward is that direction turned by −90°.
/// - Forward axis: the principal direction of horizontal acceleration while
///   driving straight (an axis, its sign taken from the turn evidence).
/// - Both are accumulated over time with exponential forgetting and fused
///   with weights from their approximate angular variances.
/// - Re-mount: a second set of statistics with a short memory runs alongside;
///   when it disagrees with the long-term estimate by more than
///   `change_deg` (and 3 σ) for `change_steps` steps, the long-term
///   statistics are replaced by the short-term ones.
#[derive(Clone, Debug)]
pub struct Classical {
    cfg: ClassicalConfig,
    long: Stats,
    short: Stats,
    disagree: u32,
    changes: u32,
}

impl Classical {
    /// A fresh estimator.
    pub fn new(cfg: ClassicalConfig) -> Self {
        Classical { cfg, long: Stats::default(), short: Stats::default(), disagree: 0, changes: 0 }
    }

    /// The fused long-term estimate: angle and variance (rad²).
    pub fn estimate(&self) -> Option<(f64, f64)> {
        self.long.estimate(&self.cfg)
    }

    /// Re-mounts detected so far.
    pub fn changes(&self) -> u32 {
        self.changes
    }

    fn check_change(&mut self) {
        let (Some((pl, vl)), Some((ps, vs))) = (self.long.estimate(&self.cfg), self.short.estimate(&self.cfg)) else {
            self.disagree = 0;
            return;
        };
        let d = wrap_pi(ps - pl).abs();
        let thr = self.cfg.change_deg.to_radians().max(3.0 * (vl.sqrt() + vs.sqrt()));
        if d > thr {
            self.disagree += 1;
            if self.disagree >= self.cfg.change_steps {
                self.long = self.short.clone();
                self.disagree = 0;
                self.changes += 1;
            }
        } else {
            self.disagree = 0;
        }
    }
}

impl Estimator for Classical {
    fn name(&self) -> &'static str {
        "classical"
    }

    fn update(&mut self, window: &Window, moving: bool) -> Evidence {
        if moving {
            let fresh = window.fresh();
            self.long.add(fresh, self.cfg.memory_s, self.cfg.straight_rad_s);
            self.short.add(fresh, self.cfg.change_memory_s, self.cfg.straight_rad_s);
            self.check_change();
        }
        match self.estimate() {
            Some((psi, var)) => {
                let s0 = self.cfg.confidence_sigma_deg.to_radians();
                let conf = 1.0 / (1.0 + var / (s0 * s0));
                Evidence { yaw_rad: Some(psi), vector: [conf * psi.cos(), conf * psi.sin()], axis: [0.0; 2], confidence: conf }
            }
            None => Evidence::default(),
        }
    }

    fn reset(&mut self) {
        *self = Classical::new(self.cfg);
    }
}
