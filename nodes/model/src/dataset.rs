//! Training data, §II-C of the paper: zero-mount (or reference-mount)
//! drives through the same preprocessing as the pipeline, cut into 5 s
//! windows with a 0.25 s hop; a fresh rotation about up for every window in
//! every epoch, over the full circle; the split by drive kept in a file;
//! sensor-realism augmentation (noise, bias, scale, residual tilt, other
//! input rates) applied to the raw samples *before* preprocessing.

use mountnet_core::drive::Drive;
use mountnet_core::message::{ImuSample, LevelSample};
use mountnet_core::preprocess::{PreprocessConfig, Preprocessor};
use mountnet_core::window::{MotionConfig, Window, CHANNELS, WINDOW_LEN};
use nalgebra::{Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::features::WindowData;

/// Hop between training windows, samples at 20 Hz (0.25 s).
pub const HOP: usize = 5;

/// The train / validation / test split by drive name (file stem).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Split {
    /// What the split is for and how it was chosen.
    #[serde(default)]
    pub note: String,
    /// Drives the model is trained on.
    pub train: Vec<String>,
    /// Drives for early stopping and model selection.
    pub val: Vec<String>,
    /// Drives that no training step or selection ever sees (reported numbers).
    pub test: Vec<String>,
}

/// Which part of a [`Split`] a drive is in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Subset {
    /// Training drives.
    Train,
    /// Validation drives.
    Val,
    /// Held-out test drives.
    Test,
}

impl std::str::FromStr for Subset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "train" => Ok(Subset::Train),
            "val" => Ok(Subset::Val),
            "test" => Ok(Subset::Test),
            _ => Err(format!("unknown subset '{s}', expected train, val or test")),
        }
    }
}

impl Split {
    /// The subset of `drive`, if the split names it.
    pub fn subset_of(&self, drive: &str) -> Option<Subset> {
        let has = |v: &Vec<String>| v.iter().any(|d| d == drive);
        if has(&self.train) {
            Some(Subset::Train)
        } else if has(&self.val) {
            Some(Subset::Val)
        } else if has(&self.test) {
            Some(Subset::Test)
        } else {
            None
        }
    }

    /// Read a split file (JSON).
    pub fn load(path: &std::path::Path) -> Result<Split, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let s: Split = serde_json::from_str(&text).map_err(|e| format!("{}: line {}: {e}", path.display(), e.line()))?;
        for d in &s.train {
            if s.val.contains(d) || s.test.contains(d) {
                return Err(format!("{}: drive '{d}' is in train and in another subset", path.display()));
            }
        }
        for d in &s.val {
            if s.test.contains(d) {
                return Err(format!("{}: drive '{d}' is in val and in test", path.display()));
            }
        }
        Ok(s)
    }
}

/// Sensor-realism augmentation of the raw samples.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AugmentConfig {
    /// Augmented copies of every training drive (besides the original).
    pub copies: usize,
    /// White noise added per sample: accelerometer σ, m/s².
    pub acc_noise: f64,
    /// White noise added per sample: gyro σ, rad/s.
    pub gyro_noise: f64,
    /// Constant bias per copy and axis: accelerometer σ, m/s².
    pub acc_bias: f64,
    /// Constant bias per copy and axis: gyro σ, rad/s.
    pub gyro_bias: f64,
    /// Scale error per copy and axis, σ (fraction).
    pub scale: f64,
    /// Residual tilt per copy (roll and pitch), σ in degrees.
    pub tilt_deg: f64,
    /// Input rates to decimate to (one chosen per copy; only rates below the drive's).
    pub rates_hz: Vec<f64>,
}

impl Default for AugmentConfig {
    fn default() -> Self {
        AugmentConfig { copies: 2, acc_noise: 0.05, gyro_noise: 0.003, acc_bias: 0.05, gyro_bias: 0.003, scale: 0.01, tilt_deg: 3.0, rates_hz: vec![50.0, 25.0, 20.0] }
    }
}

/// One preprocessed drive (or an augmented copy): continuous segments of
/// levelled 20 Hz samples and the windows usable for training.
#[derive(Clone, Debug)]
pub struct Track {
    /// Drive name (with `+augN` for copies).
    pub name: String,
    /// Mounting label of the drive, radians.
    pub label: f32,
    /// Loss weight (lower for reference-only labels).
    pub weight: f32,
    /// Continuous segments of `[acc x', y', z', gyro x', y', z']`.
    pub segments: Vec<Vec<[f32; CHANNELS]>>,
    /// Per segment, per 0.25 s hop: whether the window starting there is full and moving.
    pub moving: Vec<Vec<bool>>,
}

impl Track {
    /// The window of segment `seg` starting at sample `start`.
    pub fn window(&self, seg: usize, start: usize) -> WindowData {
        let mut w = [[0.0f32; CHANNELS]; WINDOW_LEN];
        w.copy_from_slice(&self.segments[seg][start..start + WINDOW_LEN]);
        w
    }

    /// The `len` samples of segment `seg` that end where the 5 s window at
    /// `start` ends (a longer network window, [`crate::weights::ModelInfo::window_s`]);
    /// `None` when the segment does not reach back that far.
    pub fn samples_ending(&self, seg: usize, start: usize, len: usize) -> Option<&[[f32; CHANNELS]]> {
        let end = start + WINDOW_LEN;
        self.segments.get(seg).filter(|s| end <= s.len() && end >= len).map(|s| &s[end - len..end])
    }

    /// Whether the window at (`seg`, `start`) exists and is moving.
    pub fn usable(&self, seg: usize, start: usize) -> bool {
        start % HOP == 0 && self.moving.get(seg).and_then(|m| m.get(start / HOP)).copied().unwrap_or(false)
    }

    /// Every usable window start `(segment, sample)`.
    pub fn starts(&self) -> Vec<(usize, usize)> {
        let mut v = Vec::new();
        for (s, m) in self.moving.iter().enumerate() {
            for (i, ok) in m.iter().enumerate() {
                if *ok {
                    v.push((s, i * HOP));
                }
            }
        }
        v
    }

    /// Hours of usable (moving) windows, counted at the hop.
    pub fn moving_hours(&self) -> f64 {
        self.moving.iter().map(|m| m.iter().filter(|x| **x).count()).sum::<usize>() as f64 * HOP as f64 / 20.0 / 3600.0
    }
}

/// Preprocess samples exactly as the pipeline does and cut the tracks.
pub fn track_from_samples(name: &str, label_deg: f64, weight: f32, samples: &[ImuSample], pre: PreprocessConfig, motion: &MotionConfig) -> Track {
    let mut p = Preprocessor::new(pre);
    let mut out: Vec<LevelSample> = Vec::with_capacity(samples.len() / 2 + 16);
    for s in samples {
        p.push(s, &mut out);
    }
    let mut segments: Vec<Vec<[f32; CHANNELS]>> = Vec::new();
    let mut last = None;
    for l in &out {
        if last != Some(l.segment) {
            segments.push(Vec::new());
            last = Some(l.segment);
        }
        segments.last_mut().expect("pushed").push([l.acc[0], l.acc[1], l.acc[2], l.gyro[0], l.gyro[1], l.gyro[2]]);
    }
    segments.retain(|s| s.len() >= WINDOW_LEN);
    let mut w = Window::default();
    let moving = segments
        .iter()
        .map(|seg| {
            (0..=(seg.len() - WINDOW_LEN) / HOP)
                .map(|i| {
                    w.data.copy_from_slice(&seg[i * HOP..i * HOP + WINDOW_LEN]);
                    motion.moving(&w)
                })
                .collect()
        })
        .collect();
    Track { name: name.to_string(), label: label_deg.to_radians() as f32, weight, segments, moving }
}

/// Make an augmented copy of a drive's raw samples (seeded).
pub fn augment(samples: &[ImuSample], rate_hz: f64, cfg: &AugmentConfig, seed: u64) -> Vec<ImuSample> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let n01 = Normal::new(0.0, 1.0).expect("unit normal");
    let mut g = |s: f64| s * n01.sample(&mut rng);
    let acc_bias = [g(cfg.acc_bias), g(cfg.acc_bias), g(cfg.acc_bias)];
    let gyro_bias = [g(cfg.gyro_bias), g(cfg.gyro_bias), g(cfg.gyro_bias)];
    let scale = [1.0 + g(cfg.scale), 1.0 + g(cfg.scale), 1.0 + g(cfg.scale), 1.0 + g(cfg.scale), 1.0 + g(cfg.scale), 1.0 + g(cfg.scale)];
    let tilt = Rotation3::from_euler_angles(g(cfg.tilt_deg).to_radians(), g(cfg.tilt_deg).to_radians(), 0.0);
    let lower: Vec<f64> = cfg.rates_hz.iter().copied().filter(|r| *r < rate_hz * 0.99).collect();
    let keep_every = if lower.is_empty() || rate_hz <= 0.0 { 1 } else { (rate_hz / lower[rng.gen_range(0..lower.len())]).round().max(1.0) as usize };
    let mut out = Vec::with_capacity(samples.len() / keep_every + 1);
    for (i, s) in samples.iter().enumerate() {
        if i % keep_every != 0 {
            continue;
        }
        // The sensor is tilted by `tilt` relative to where it was: readings turn by its inverse.
        let a = tilt.inverse() * Vector3::new(s.acc[0] as f64, s.acc[1] as f64, s.acc[2] as f64);
        let w = tilt.inverse() * Vector3::new(s.gyro[0] as f64, s.gyro[1] as f64, s.gyro[2] as f64);
        let mut o = *s;
        for k in 0..3 {
            o.acc[k] = (a[k] * scale[k] + acc_bias[k] + cfg.acc_noise * n01.sample(&mut rng)) as f32;
            o.gyro[k] = (w[k] * scale[3 + k] + gyro_bias[k] + cfg.gyro_noise * n01.sample(&mut rng)) as f32;
        }
        out.push(o);
    }
    out
}

/// Loss weight of a drive whose mounting is only a reference (±5–9°).
pub const REFERENCE_LABEL_WEIGHT: f32 = 0.5;

/// The tracks of one drive: the original and, when `augment_cfg` is given, its augmented copies.
pub fn drive_tracks(drive: &Drive, augment_cfg: Option<&AugmentConfig>, seed: u64, pre: PreprocessConfig, motion: &MotionConfig) -> Vec<Track> {
    let Some(base) = drive.meta.base_mount_deg() else { return Vec::new() };
    let weight = if drive.meta.mount_known { 1.0 } else { REFERENCE_LABEL_WEIGHT };
    let mut v = vec![track_from_samples(&drive.meta.name, base, weight, &drive.samples, pre, motion)];
    if let Some(cfg) = augment_cfg {
        let rate = if drive.meta.rate_hz > 0.0 { drive.meta.rate_hz } else { 100.0 };
        for c in 0..cfg.copies {
            let samples = augment(&drive.samples, rate, cfg, seed ^ (0x9e37_79b9_7f4a_7c15u64.wrapping_mul(c as u64 + 1)));
            v.push(track_from_samples(&format!("{}+aug{c}", drive.meta.name), base, weight, &samples, pre, motion));
        }
    }
    v.retain(|t| !t.segments.is_empty());
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_rejects_a_drive_in_two_subsets() {
        let dir = std::env::temp_dir().join(format!("mountnet-split-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("split.json");
        std::fs::write(&f, r#"{"train":["a","b"],"val":["c"],"test":["b"]}"#).unwrap();
        let e = Split::load(&f).unwrap_err();
        assert!(e.contains("'b'"), "{e}");
        std::fs::write(&f, r#"{"train":["a"],"val":["c"],"test":["d"]}"#).unwrap();
        let s = Split::load(&f).unwrap();
        assert_eq!(s.subset_of("d"), Some(Subset::Test));
        assert_eq!(s.subset_of("x"), None);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn augmentation_decimates_and_is_seeded() {
        let samples: Vec<ImuSample> = (0..1000u64).map(|i| ImuSample { t_ns: i * 10_000_000, seq: i, acc: [0.1, 0.0, 9.8], gyro: [0.0, 0.0, 0.01], flags: 0 }).collect();
        let cfg = AugmentConfig { rates_hz: vec![25.0], ..AugmentConfig::default() };
        let a = augment(&samples, 100.0, &cfg, 5);
        let b = augment(&samples, 100.0, &cfg, 5);
        assert_eq!(a.len(), 250);
        assert_eq!(a, b);
        let c = augment(&samples, 100.0, &cfg, 6);
        assert_ne!(a, c);
        // Gravity stays gravity: |a| within noise + scale + bias of 9.8.
        let m = (a[10].acc[0].powi(2) + a[10].acc[1].powi(2) + a[10].acc[2].powi(2)).sqrt();
        assert!((m - 9.8).abs() < 0.6, "{m}");
    }
}
