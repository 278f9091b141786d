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
}
