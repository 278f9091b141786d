//! `config/pipeline.toml`: the dataflow in one file (source, parameters, per-edge recording).

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Result};
use mountnet_core::pipeline::PipelineConfig;
use serde::{Deserialize, Serialize};

/// Where raw IMU samples come from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum SourceConfig {
    /// Replay a recorded drive (MCAP or CSV).
    Replay {
        /// The drive, relative to the config file's folder's parent (the project root) or absolute.
        file: PathBuf,
        /// Speed: 1 = real time, 0 = as fast as the pipeline takes it (no drops).
        #[serde(default = "one")]
        speed: f64,
    },
    /// A WitMotion BWT61CL on a serial port.
    Serial {
        /// Device path, e.g. `/dev/ttyUSB0`.
        port: PathBuf,
        /// Baud rate; 0 probes 115200 then 9600.
        #[serde(default)]
        baud: u32,
    },
}

fn one() -> f64 {
    1.0
}

/// Which edges are recorded to MCAP, and where.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordConfig {
    /// Output file; empty = no recording.
    pub file: Option<PathBuf>,
    /// Record `mountnet/imu/raw`.
    pub imu_raw: bool,
    /// Record `mountnet/imu/level`.
    pub imu_level: bool,
    /// Record `mountnet/yaw/raw`.
    pub yaw_raw: bool,
    /// Record `mountnet/yaw/estimate`.
    pub yaw_estimate: bool,
    /// Record `mountnet/health`.
    pub health: bool,
}

impl RecordConfig {
    /// Whether anything is recorded.
    pub fn any(&self) -> bool {
        self.file.is_some() && (self.imu_raw || self.imu_level || self.yaw_raw || self.yaw_estimate || self.health)
    }
}

/// The whole file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineFile {
    /// The source node.
    pub source: SourceConfig,
    /// Recording.
    #[serde(default)]
    pub record: RecordConfig,
    /// Stage parameters (the same as the offline tools use).
    #[serde(default)]
    pub params: PipelineConfig,
}

impl PipelineFile {
    /// Read and check a config file; errors name the file, the key and what was expected.
    pub fn load(path: &Path) -> Result<PipelineFile> {
        let text = std::fs::read_to_string(path).map_err(|e| anyhow!("{}: cannot read: {e}", path.display()))?;
        let mut f: PipelineFile = toml::from_str(&text).map_err(|e| {
            let line = e.span().map(|s| text[..s.start].lines().count().max(1));
            let msg = e.message().replace('\n', " ");
            match line {
                Some(l) => anyhow!("{}:{l}: {msg}", path.display()),
                None => anyhow!("{}: {msg}", path.display()),
            }
        })?;
        let base = path.canonicalize().ok().and_then(|p| p.parent().and_then(|d| d.parent()).map(Path::to_path_buf)).unwrap_or_default();
        if let SourceConfig::Replay { file, speed } = &mut f.source {
            if !speed.is_finite() || *speed < 0.0 {
                return Err(anyhow!("{}: key 'source.speed': expected a number ≥ 0 (0 = as fast as possible), got {speed}", path.display()));
            }
            if file.is_relative() {
                *file = base.join(&*file);
            }
        }
        if let Some(out) = &mut f.record.file {
            if out.is_relative() {
                *out = base.join(&*out);
            }
        }
        Ok(f)
    }
}
