//! A recorded drive held in memory: samples, reference speed and metadata.

use serde::{Deserialize, Serialize};

use crate::message::ImuSample;

/// What is known about a drive: where it came from and how it was mounted.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DriveMeta {
    /// Short name, usually the file stem.
    pub name: String,
    /// Where the data came from.
    pub source: String,
    /// Licence of the data.
    pub license: String,
    /// Attribution required by the licence.
    #[serde(default)]
    pub attribution: String,
    /// Nominal sample rate, Hz (0 when unknown).
    pub rate_hz: f64,
    /// Sensor frame description, e.g. "x forward, y left, z up".
    pub frame: String,
    /// Known yaw mounting angle in degrees, when known.
    pub mount_yaw_deg: Option<f64>,
    /// Whether `mount_yaw_deg` is ground truth.
    pub mount_known: bool,
    /// A reference mounting (noisy, e.g. GNSS-aided), degrees.
    pub ref_mount_yaw_deg: Option<f64>,
}

impl DriveMeta {
    /// The best available base mounting in degrees: the known one, else the reference.
    pub fn base_mount_deg(&self) -> Option<f64> {
        self.mount_yaw_deg.or(self.ref_mount_yaw_deg)
    }
}

/// A drive: IMU samples in file order, plus an optional GNSS speed per sample.
#[derive(Clone, Debug, Default)]
pub struct Drive {
    /// Metadata.
    pub meta: DriveMeta,
    /// Samples in recorded order (glitches kept; the preprocessor handles them).
    pub samples: Vec<ImuSample>,
    /// Reference ground speed per sample, m/s; NaN where unknown. Never used by estimators.
    pub speed: Vec<f32>,
}

impl Drive {
    /// Duration from the first to the last sample, seconds.
    pub fn duration_s(&self) -> f64 {
        match (self.samples.first(), self.samples.last()) {
            (Some(a), Some(b)) if b.t_ns > a.t_ns => (b.t_ns - a.t_ns) as f64 * 1e-9,
            _ => 0.0,
        }
    }

    /// The drive without the samples logged from `from_s` (seconds after the
    /// first sample) for `len_s` seconds: a gap in the data, as when the
    /// unit was off or its cable out.
    pub fn without(&self, from_s: f64, len_s: f64) -> Drive {
        let t0 = self.samples.first().map_or(0, |s| s.t_ns);
        let (a, b) = (t0 + (from_s.max(0.0) * 1e9) as u64, t0 + ((from_s + len_s).max(0.0) * 1e9) as u64);
        let kept = |t: u64| t < a || t >= b;
        let speed = if self.speed.len() == self.samples.len() {
            self.samples.iter().zip(&self.speed).filter(|(s, _)| kept(s.t_ns)).map(|(_, v)| *v).collect()
        } else {
            self.speed.clone()
        };
        Drive { meta: self.meta.clone(), samples: self.samples.iter().filter(|s| kept(s.t_ns)).copied().collect(), speed }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_drops_the_samples_and_speeds_of_the_gap() {
        let samples: Vec<ImuSample> = (0..100u64).map(|i| ImuSample { t_ns: 1_000_000_000 + i * 100_000_000, ..Default::default() }).collect();
        let speed: Vec<f32> = (0..100).map(|i| i as f32).collect();
        let d = Drive { meta: DriveMeta::default(), samples, speed };
        // 10 samples a second from 1 s: 2.0 s to 3.5 s after the first is samples 20..35.
        let g = d.without(2.0, 1.5);
        assert_eq!(g.samples.len(), 85);
        assert_eq!(g.speed.len(), 85);
        assert!(g.samples.iter().zip(&g.speed).all(|(s, v)| (s.t_ns - 1_000_000_000) / 100_000_000 == *v as u64));
        assert!(!g.speed.iter().any(|&v| (20.0..35.0).contains(&v)));
        assert_eq!(g.duration_s(), d.duration_s());
        // Nothing to drop.
        assert_eq!(d.without(50.0, 5.0).samples.len(), 100);
    }
}
