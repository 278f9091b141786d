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

/// The reference speed under which a car counts as standing, m/s
/// ([`Drive::standstills`]).
pub const STANDING_M_S: f32 = 0.3;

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

    /// The drive with a gap inserted at `at_s` (seconds after the first
    /// sample): every sample from then on comes `len_s` seconds later, as
    /// when the unit was off for that long while the car stood. Nothing is
    /// dropped (compare [`Drive::without`]).
    pub fn with_gap(&self, at_s: f64, len_s: f64) -> Drive {
        let t0 = self.samples.first().map_or(0, |s| s.t_ns);
        let at = t0 + (at_s.max(0.0) * 1e9) as u64;
        let shift = (len_s.max(0.0) * 1e9) as u64;
        let samples = self.samples.iter().map(|s| ImuSample { t_ns: if s.t_ns >= at { s.t_ns + shift } else { s.t_ns }, ..*s }).collect();
        Drive { meta: self.meta.clone(), samples, speed: self.speed.clone() }
    }

    /// The standstills of the drive from its reference speed: spells of
    /// consecutive samples (in file order) under [`STANDING_M_S`], at least
    /// `min_s` long, as (start, end) in seconds after the first sample. None
    /// without a speed column; a NaN speed ends a spell. For choosing where
    /// an evaluation puts a change: no estimator reads the speed.
    pub fn standstills(&self, min_s: f64) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        if self.speed.len() != self.samples.len() {
            return out;
        }
        let t0 = self.samples.first().map_or(0, |s| s.t_ns);
        let secs = |t: u64| t.saturating_sub(t0) as f64 * 1e-9;
        let mut spell: Option<(f64, f64)> = None;
        for (s, v) in self.samples.iter().zip(&self.speed) {
            if *v < STANDING_M_S {
                let t = secs(s.t_ns);
                spell = Some(spell.map_or((t, t), |(a, b)| (a, b.max(t))));
            } else if let Some((a, b)) = spell.take() {
                if b - a >= min_s {
                    out.push((a, b));
                }
            }
        }
        out.extend(spell.filter(|(a, b)| b - a >= min_s));
        out
    }

    /// Whether the drive has a reference speed: a speed per sample, at
    /// least one of them finite.
    pub fn has_speed(&self) -> bool {
        self.speed.len() == self.samples.len() && self.speed.iter().any(|v| v.is_finite())
    }

    /// When the car first drives, from its reference speed: the time of the
    /// first sample whose speed reaches [`STANDING_M_S`], in seconds after
    /// the first sample (0 for a drive that starts moving). None without a
    /// speed column, or if the car never moves. For timing an evaluation
    /// from driving off: no estimator reads the speed.
    pub fn drive_off_s(&self) -> Option<f64> {
        if self.speed.len() != self.samples.len() {
            return None;
        }
        let t0 = self.samples.first()?.t_ns;
        let i = self.speed.iter().position(|v| *v >= STANDING_M_S)?;
        Some(self.samples[i].t_ns.saturating_sub(t0) as f64 * 1e-9)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A drive of one sample per speed, 10 a second from `t0_ns`.
    fn ten_a_second(t0_ns: u64, speed: Vec<f32>) -> Drive {
        let samples = (0..speed.len() as u64).map(|i| ImuSample { t_ns: t0_ns + i * 100_000_000, ..Default::default() }).collect();
        Drive { meta: DriveMeta::default(), samples, speed }
    }

    #[test]
    fn without_drops_the_samples_and_speeds_of_the_gap() {
        let d = ten_a_second(1_000_000_000, (0..100).map(|i| i as f32).collect());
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

    #[test]
    fn with_gap_delays_the_samples_from_its_start_and_drops_none() {
        let d = ten_a_second(1_000_000_000, (0..100).map(|i| i as f32).collect());
        let g = d.with_gap(2.0, 10.0);
        assert_eq!(g.samples.len(), 100);
        assert_eq!(g.speed, d.speed);
        assert_eq!(g.samples[19].t_ns, d.samples[19].t_ns);
        assert_eq!(g.samples[20].t_ns, d.samples[20].t_ns + 10_000_000_000);
        assert!((g.duration_s() - d.duration_s() - 10.0).abs() < 1e-9);
    }

    #[test]
    fn standstills_are_the_spells_under_the_standing_speed() {
        // 10 samples a second; stands 1.0–2.5 s and 6.0–6.5 s; a NaN at 4 s
        // (no fix) is no standstill, and the drive ends standing from 8 s.
        let speed: Vec<f32> = (0..100)
            .map(|i| match i {
                10..=25 | 60..=65 | 80.. => 0.1,
                40 => f32::NAN,
                _ => 5.0,
            })
            .collect();
        let d = ten_a_second(0, speed);
        let s = d.standstills(1.0);
        assert_eq!(s.len(), 2, "{s:?}");
        assert!((s[0].0 - 1.0).abs() < 1e-9 && (s[0].1 - 2.5).abs() < 1e-9, "{s:?}");
        assert!((s[1].0 - 8.0).abs() < 1e-9 && (s[1].1 - 9.9).abs() < 1e-9, "{s:?}");
        assert_eq!(d.standstills(0.0).len(), 3);
        // No speed column, no standstill.
        assert!(Drive { speed: Vec::new(), ..d }.standstills(0.0).is_empty());
    }

    #[test]
    fn drive_off_is_the_first_sample_at_the_standing_speed() {
        // Idles for 1.2 s (a NaN, no fix, is not driving), then drives.
        let mut speed = vec![0.1; 30];
        speed[5] = f32::NAN;
        speed[12..].fill(3.0);
        let d = ten_a_second(7_000_000_000, speed);
        assert!((d.drive_off_s().unwrap() - 1.2).abs() < 1e-9, "{:?}", d.drive_off_s());
        // A drive that starts moving drives off at 0.
        assert_eq!(ten_a_second(0, vec![3.0; 10]).drive_off_s(), Some(0.0));
        // Never moving, or no speed column: no drive-off.
        assert_eq!(ten_a_second(0, vec![0.1; 10]).drive_off_s(), None);
        assert_eq!(Drive { speed: Vec::new(), ..d.clone() }.drive_off_s(), None);
        // A speed column of NaNs only (no fix) is no reference speed.
        assert!(d.has_speed());
        assert!(!ten_a_second(0, vec![f32::NAN; 10]).has_speed());
        assert!(!Drive { speed: Vec::new(), ..d }.has_speed());
    }

}
