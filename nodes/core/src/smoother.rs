//! The real-time smoother of the paper's Algorithm 1, on the unit circle.
//!
//! Every 0.5 s step it averages the last N = min(30, k) raw outputs as unit
//! vectors (so nothing breaks at ±180°), optionally weighted by their
//! confidence. When the vehicle is stationary it holds the estimate.

use nalgebra::{Rotation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::message::{EstimateState, RawYaw, YawEstimate, RAW_FLAG_WINDOW};

/// Most raw outputs averaged (the paper's N = 30, i.e. 15 s at 2 Hz).
pub const MAX_N: usize = 30;

/// Parameters of the smoother.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SmootherConfig {
    /// Window length N (at most [`MAX_N`]).
    pub n: usize,
    /// Weight each raw output by its confidence (the evidence vector) instead of equally.
    pub weighted: bool,
}

impl Default for SmootherConfig {
    fn default() -> Self {
        SmootherConfig { n: MAX_N, weighted: false }
    }
}

/// The smoother stage: raw yaw in, estimate out, one for one.
#[derive(Clone, Debug)]
pub struct Smoother {
    cfg: SmootherConfig,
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
        let cfg = SmootherConfig { n: cfg.n.clamp(1, MAX_N), ..cfg };
        Smoother { cfg, ring: [[0.0; 2]; MAX_N], conf: [0.0; MAX_N], head: 0, len: 0, k: 0, yaw: f64::NAN, confidence: 0.0 }
    }

    /// Forget everything (alignment reset).
    pub fn reset(&mut self) {
        *self = Smoother::new(self.cfg);
    }

    /// Number of updates so far.
    pub fn updates(&self) -> u32 {
        self.k
    }

    /// Process one raw output.
    pub fn update(&mut self, raw: &RawYaw) -> YawEstimate {
        let has_window = raw.flags & RAW_FLAG_WINDOW != 0;
        let state = if !has_window {
            EstimateState::WarmingUp
        } else if !raw.is_moving() {
            EstimateState::Stationary
        } else if raw.is_valid() {
            let y = raw.yaw_rad as f64;
            let w = if self.cfg.weighted { (raw.confidence as f64).max(1e-6) } else { 1.0 };
            self.ring[self.head] = [w * y.cos(), w * y.sin()];
            self.conf[self.head] = raw.confidence as f64;
            self.head = (self.head + 1) % self.cfg.n;
            self.len = (self.len + 1).min(self.cfg.n);
            self.k += 1;
            let (mut sx, mut sy, mut sw, mut sc) = (0.0, 0.0, 0.0, 0.0);
            for i in 0..self.len {
                sx += self.ring[i][0];
                sy += self.ring[i][1];
                sw += (self.ring[i][0].powi(2) + self.ring[i][1].powi(2)).sqrt();
                sc += self.conf[i];
            }
            self.yaw = sy.atan2(sx);
            // Concentration of the averaged vectors times their mean confidence.
            let r = if sw > 0.0 { (sx * sx + sy * sy).sqrt() / sw } else { 0.0 };
            self.confidence = r * sc / self.len as f64;
            EstimateState::Tracking
        } else if self.k == 0 {
            EstimateState::WarmingUp
        } else {
            EstimateState::Tracking
        };
        let quat = if self.yaw.is_finite() {
            mounting_quaternion(raw.roll as f64, raw.pitch as f64, self.yaw)
        } else {
            [f32::NAN; 4]
        };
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
    use crate::message::{RAW_FLAG_MOVING, RAW_FLAG_VALID};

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
