//! `config/pipeline.toml`: the dataflow in one file (source, parameters, per-edge recording).

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Result};
use mountnet_core::pipeline::{EstimatorKind, PipelineConfig};
use serde::{Deserialize, Serialize};

/// Where raw IMU samples come from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", try_from = "RawSource")]
pub enum SourceConfig {
    /// Replay a recorded drive (MCAP or CSV).
    Replay {
        /// The drive, relative to the config file's folder's parent (the project root) or absolute.
        file: PathBuf,
        /// Speed: 1 = real time, 0 = as fast as the pipeline takes it (no drops).
        #[serde(default = "one")]
        speed: f64,
        /// The recorded stage to replay: `imu/raw` (a drive, default), or from a
        /// `mountnet-record` recording `imu/level` or `yaw/raw`; the nodes upstream
        /// of that stage are not started (the replayer takes their place).
        #[serde(default = "imu_raw")]
        stage: String,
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

fn imu_raw() -> String {
    "imu/raw".into()
}

/// The stages a replay can start from.
pub const REPLAY_STAGES: [&str; 3] = ["imu/raw", "imu/level", "yaw/raw"];

/// `[source]` as written, before it is checked: a flat table, so that a
/// wrongly typed value is reported at its own line and key.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSource {
    kind: String,
    file: Option<PathBuf>,
    speed: Option<f64>,
    stage: Option<String>,
    port: Option<PathBuf>,
    baud: Option<u32>,
}

impl TryFrom<RawSource> for SourceConfig {
    type Error = String;
    fn try_from(r: RawSource) -> Result<Self, String> {
        let unused = |k: &str, present: bool| if present { Err(format!("key 'source.{k}' does not apply to kind = \"{}\"", r.kind)) } else { Ok(()) };
        match r.kind.as_str() {
            "replay" => {
                unused("port", r.port.is_some())?;
                unused("baud", r.baud.is_some())?;
                let file = r.file.ok_or("key 'source.file': expected the drive to replay (MCAP or CSV)")?;
                let speed = r.speed.unwrap_or_else(one);
                if !speed.is_finite() || speed < 0.0 {
                    return Err(format!("key 'source.speed': expected a number ≥ 0 (0 = as fast as possible), got {speed}"));
                }
                let stage = r.stage.unwrap_or_else(imu_raw);
                if !REPLAY_STAGES.contains(&stage.as_str()) {
                    return Err(format!("key 'source.stage': expected one of {REPLAY_STAGES:?}, got \"{stage}\""));
                }
                Ok(SourceConfig::Replay { file, speed, stage })
            }
            "serial" => {
                unused("file", r.file.is_some())?;
                unused("speed", r.speed.is_some())?;
                unused("stage", r.stage.is_some())?;
                let port = r.port.ok_or("key 'source.port': expected the serial device, e.g. \"/dev/ttyUSB0\"")?;
                Ok(SourceConfig::Serial { port, baud: r.baud.unwrap_or(0) })
            }
            other => Err(format!("key 'source.kind': expected \"replay\" or \"serial\", got \"{other}\"")),
        }
    }
}

/// Which edges are recorded to MCAP, and where.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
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
    /// Seconds between flushes of the recording to the disk (fsync), so that a
    /// power cut loses at most about this much more than a kill -9 does; 0 =
    /// leave it to the OS, which may hold written data in memory for 30 s.
    pub sync_s: f64,
    /// Start a new file (a part, `<stem>-0001.mcap`, `-0002`, …) every this many
    /// seconds of pipeline time, each finished and readable on its own; 0 = one file.
    pub split_s: f64,
    /// With `split_s`: remove the oldest parts while the finished ones take more
    /// than this many MB; 0 = keep them all.
    pub keep_mb: f64,
}

/// The default of [`RecordConfig::sync_s`], seconds.
pub const DEFAULT_SYNC_S: f64 = 2.0;

impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig { file: None, imu_raw: false, imu_level: false, yaw_raw: false, yaw_estimate: false, health: false, sync_s: DEFAULT_SYNC_S, split_s: 0.0, keep_mb: 0.0 }
    }
}

impl RecordConfig {
    /// Check the values that TOML's types do not.
    pub fn check(&self) -> Result<(), String> {
        if !self.sync_s.is_finite() || self.sync_s < 0.0 {
            return Err(format!("key 'record.sync_s': expected seconds ≥ 0 (0 = no fsync), got {}", self.sync_s));
        }
        if !self.split_s.is_finite() || !(self.split_s == 0.0 || self.split_s >= 1.0) {
            return Err(format!("key 'record.split_s': expected 0 (one file) or seconds ≥ 1, got {}", self.split_s));
        }
        if !self.keep_mb.is_finite() || self.keep_mb < 0.0 {
            return Err(format!("key 'record.keep_mb': expected MB ≥ 0 (0 = keep every part), got {}", self.keep_mb));
        }
        if self.keep_mb > 0.0 && self.split_s == 0.0 {
            return Err("key 'record.keep_mb': needs record.split_s > 0 (one file is never removed)".to_string());
        }
        Ok(())
    }

    /// Whether anything is recorded.
    pub fn any(&self) -> bool {
        self.file.is_some() && (self.imu_raw || self.imu_level || self.yaw_raw || self.yaw_estimate || self.health)
    }
}

/// The bridge node: which topics go to Zenoh, and under which vehicle id.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BridgeConfig {
    /// Start the bridge node.
    pub enabled: bool,
    /// Vehicle id in the Zenoh keys `mountnet/<vehicle>/...`.
    pub vehicle: String,
    /// Zenoh config file (JSON5), relative to the project root; none = Zenoh defaults.
    pub zenoh: Option<PathBuf>,
    /// Republish `mountnet/imu/level` (20 Hz JSON).
    pub imu_level: bool,
    /// Republish `mountnet/imu/raw` (device rate, 48-byte binary).
    pub imu_raw: bool,
    /// Republish `mountnet/yaw/raw` (the estimator's raw output with its
    /// confidence, flags and the yaw-rate bias taken off, 2 Hz JSON).
    pub yaw_raw: bool,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        BridgeConfig { enabled: false, vehicle: "demo".into(), zenoh: None, imu_level: true, imu_raw: false, yaw_raw: true }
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
    /// Zenoh bridge.
    #[serde(default)]
    pub bridge: BridgeConfig,
    /// Stage parameters (the same as the offline tools use).
    #[serde(default)]
    pub params: PipelineConfig,
    /// Which weights the `mountnet` estimator runs.
    #[serde(default)]
    pub model: ModelFileConfig,
    /// What the nodes keep across restarts.
    #[serde(default)]
    pub state: StateConfig,
}

/// The `[state]` table: files where nodes keep what they learned across a
/// restart or a power cycle.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StateConfig {
    /// The preprocess node's level state (up direction and g; JSON, written
    /// atomically), relative to the project root; none = always start cold.
    /// Read at start (warm start, `params.preprocess.level.warm_start_s`),
    /// written every 30 s once the levelling has settled, and when the node
    /// stops.
    pub level_file: Option<PathBuf>,
}

/// The `[model]` table: a weights file for the `mountnet` estimator instead
/// of the weights built into the binaries (the offline tools' `--weights`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelFileConfig {
    /// A weights file written by `mountnet train`, relative to the project
    /// root. It needs `params.estimator = "mountnet"` and the `params.model`
    /// of its architecture (`"default"` or `"paper"`); the launcher and the
    /// infer node check both before they run it.
    pub weights: Option<PathBuf>,
}

impl PipelineFile {
    /// Read and check a config file; errors name the file, the key and what was expected.
    pub fn load(path: &Path) -> Result<PipelineFile> {
        let text = std::fs::read_to_string(path).map_err(|e| anyhow!("{}: cannot read: {e}", path.display()))?;
        let mut f: PipelineFile = toml::from_str(&text).map_err(|e| {
            let msg = e.message().trim().replace('\n', " ");
            match e.span() {
                Some(span) => {
                    let line = text[..span.start].matches('\n').count() + 1;
                    match key_at(&text, line) {
                        Some(key) if !msg.contains("key '") => anyhow!("{}:{line}: key '{key}': {msg}", path.display()),
                        _ => anyhow!("{}:{line}: {msg}", path.display()),
                    }
                }
                None => anyhow!("{}: {msg}", path.display()),
            }
        })?;
        f.params.check().map_err(|e| anyhow!("{}: params.{e}", path.display()))?;
        f.record.check().map_err(|e| anyhow!("{}: {e}", path.display()))?;
        let base = path.canonicalize().ok().and_then(|p| p.parent().and_then(|d| d.parent()).map(Path::to_path_buf)).unwrap_or_default();
        // Relative paths are relative to the project root.
        let from_root = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        };
        if let SourceConfig::Replay { file, .. } = &mut f.source {
            from_root(file);
        }
        if f.model.weights.is_some() && f.params.estimator != EstimatorKind::Mountnet {
            return Err(anyhow!("{}: model.weights is set, but params.estimator is \"classical\": a weights file needs estimator = \"mountnet\" in [params]", path.display()));
        }
        for p in [&mut f.bridge.zenoh, &mut f.record.file, &mut f.state.level_file, &mut f.model.weights].into_iter().flatten() {
            from_root(p);
        }
        Ok(f)
    }
}

/// The dotted key assigned on `line` (1-based) of a TOML text: its table header plus its name.
fn key_at(text: &str, line: usize) -> Option<String> {
    let lines: Vec<&str> = text.lines().collect();
    let l = lines.get(line.checked_sub(1)?)?.trim();
    let name = l.split_once('=').map(|(k, _)| k.trim().to_string())?;
    let table = lines[..line - 1].iter().rev().map(|l| l.trim()).find(|l| l.starts_with('[')).map(|h| h.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    Some(match table {
        Some(t) if !t.is_empty() => format!("{t}.{name}"),
        _ => name,
    })
}
