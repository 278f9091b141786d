//! # mountnet-bridge
//!
//! The Zenoh side of mountnet: key names, payload formats and session set-up,
//! shared by the bridge node and by the subscribers (`mountnet watch`,
//! `mountnet dashboard`, fleet back ends).
//!
//! Keys, for a vehicle `<v>`:
//!
//! | key | payload |
//! |---|---|
//! | `mountnet/<v>/yaw` | [`YawJson`], JSON, every 0.5 s |
//! | `mountnet/<v>/yaw/raw` | [`RawYawJson`], JSON, every 0.5 s (optional) |
//! | `mountnet/<v>/imu/level` | [`LevelJson`], JSON, 20 Hz |
//! | `mountnet/<v>/imu/raw` | [`encode_raw_imu`], 48-byte binary (optional) |
//! | `mountnet/<v>/health` | [`HealthJson`], JSON, per node about once a second |
//! | `mountnet/<v>/status` | queryable: [`StatusJson`] |
//! | `mountnet/<v>/cmd/reset` | put anything: re-learn the alignment (like UBX-ESF-RESETALG) |

#![warn(missing_docs)]

use mountnet_core::message::{EstimateState, Health, ImuSample, LevelSample, RawYaw, YawEstimate};
use serde::{Deserialize, Serialize};

/// The key of `suffix` for `vehicle`: `mountnet/<vehicle>/<suffix>`.
pub fn key(vehicle: &str, suffix: &str) -> String {
    format!("mountnet/{vehicle}/{suffix}")
}

/// Check a vehicle id: one Zenoh key chunk of `[A-Za-z0-9_-]`.
pub fn check_vehicle(id: &str) -> Result<(), String> {
    if !id.is_empty() && id.len() <= 64 && id.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-') {
        Ok(())
    } else {
        Err(format!("vehicle id '{id}': expected 1–64 characters of A–Z, a–z, 0–9, '_' or '-'"))
    }
}

/// The vehicle id in a key `mountnet/<v>/...`.
pub fn vehicle_of(key: &str) -> Option<&str> {
    let mut parts = key.split('/');
    (parts.next()? == "mountnet").then_some(())?;
    parts.next()
}

fn finite(x: f32) -> Option<f64> {
    x.is_finite().then_some(x as f64)
}

fn deg(x: f32) -> Option<f64> {
    finite(x).map(|r| (r.to_degrees() * 1000.0).round() / 1000.0)
}

/// `mountnet/<v>/yaw`: the smoothed mounting estimate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct YawJson {
    /// Pipeline clock, seconds.
    pub t_s: f64,
    /// Smoothed yaw mounting angle, degrees; null while there is none.
    pub yaw_deg: Option<f64>,
    /// The raw estimator output of this step, degrees.
    pub raw_deg: Option<f64>,
    /// `warming_up`, `tracking` or `stationary`.
    pub state: String,
    /// Confidence in [0, 1].
    pub confidence: f64,
    /// Roll from levelling, degrees.
    pub roll_deg: Option<f64>,
    /// Pitch from levelling, degrees.
    pub pitch_deg: Option<f64>,
    /// Mounting rotation sensor → vehicle as (w, x, y, z); null while there is no yaw.
    pub quat: Option<[f64; 4]>,
    /// Updates in the smoother.
    pub n: u32,
    /// Publication time on the bridge's wall clock, ns since the Unix epoch (for latency).
    pub sent_unix_ns: u64,
}

impl YawJson {
    /// From a pipeline estimate.
    pub fn new(e: &YawEstimate, sent_unix_ns: u64) -> Self {
        YawJson {
            t_s: e.t_ns as f64 * 1e-9,
            yaw_deg: deg(e.yaw_rad),
            raw_deg: deg(e.raw_yaw_rad),
            state: e.state().as_str().to_string(),
            confidence: e.confidence as f64,
            roll_deg: deg(e.roll),
            pitch_deg: deg(e.pitch),
            quat: e.quat.iter().all(|q| q.is_finite()).then(|| e.quat.map(|q| q as f64)),
            n: e.n,
            sent_unix_ns,
        }
    }

    /// The state as an enum.
    pub fn state(&self) -> EstimateState {
        match self.state.as_str() {
            "tracking" => EstimateState::Tracking,
            "stationary" => EstimateState::Stationary,
            _ => EstimateState::WarmingUp,
        }
    }
}

/// `mountnet/<v>/yaw/raw`: the estimator's raw output of one 0.5 s step,
/// before the smoother.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RawYawJson {
    /// Pipeline clock, seconds (the window's newest sample).
    pub t_s: f64,
    /// Step sequence number.
    pub seq: u64,
    /// Raw yaw mounting angle, degrees; null while the estimator has none.
    pub raw_deg: Option<f64>,
    /// Confidence in [0, 1].
    pub confidence: f64,
    /// The vehicle moved during the window.
    pub moving: bool,
    /// The estimator declared a re-mount at this step.
    pub remount: bool,
    /// The confidence is about an accumulated estimate, not this window alone.
    pub accumulated: bool,
    /// The yaw-rate bias taken off the window before the estimator saw it,
    /// rad/s (0 until learned).
    pub yaw_rate_bias_rad_s: f64,
    /// The raw bit flags (`RAW_FLAG_*` of `mountnet_core::message`).
    pub flags: u32,
}

impl From<&RawYaw> for RawYawJson {
    fn from(r: &RawYaw) -> Self {
        RawYawJson {
            t_s: r.t_ns as f64 * 1e-9,
            seq: r.seq,
            raw_deg: if r.is_valid() { deg(r.yaw_rad) } else { None },
            confidence: finite(r.confidence).unwrap_or(0.0),
            moving: r.is_moving(),
            remount: r.is_remount(),
            accumulated: r.is_accumulated(),
            yaw_rate_bias_rad_s: finite(r.yaw_rate_bias).unwrap_or(0.0),
            flags: r.flags,
        }
    }
}

/// `mountnet/<v>/imu/level`: one levelled 20 Hz sample.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LevelJson {
    /// Pipeline clock, seconds.
    pub t_s: f64,
    /// Levelled specific force minus g (x', y', up), m/s².
    pub acc: [f32; 3],
    /// Levelled angular rate, rad/s.
    pub gyro: [f32; 3],
    /// Roll, degrees.
    pub roll_deg: f32,
    /// Pitch, degrees.
    pub pitch_deg: f32,
}

impl From<&LevelSample> for LevelJson {
    fn from(l: &LevelSample) -> Self {
        LevelJson { t_s: l.t_ns as f64 * 1e-9, acc: l.acc, gyro: l.gyro, roll_deg: l.roll.to_degrees(), pitch_deg: l.pitch.to_degrees() }
    }
}

/// `mountnet/<v>/health`: one node's health.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HealthJson {
    /// Node name.
    pub node: String,
    /// Input rate, Hz.
    pub rate_hz: f32,
    /// Inputs received.
    pub received: u64,
    /// Outputs published.
    pub published: u64,
    /// Inputs dropped.
    pub dropped: u64,
    /// Inputs that never arrived.
    pub missing: u64,
    /// Restarts by the supervisor (filled by the bridge from the launcher's count when known).
    pub restarts: u64,
}

impl From<&Health> for HealthJson {
    fn from(h: &Health) -> Self {
        HealthJson { node: h.node_name().to_string(), rate_hz: h.rate_hz, received: h.received, published: h.published, dropped: h.dropped, missing: h.missing, restarts: 0 }
    }
}

/// `mountnet/<v>/status` reply.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StatusJson {
    /// Vehicle id.
    pub vehicle: String,
    /// The latest estimate, if any.
    pub estimate: Option<YawJson>,
    /// The pipeline config (TOML text as run).
    pub config: String,
    /// Estimator name.
    pub estimator: String,
    /// Hash of the model weights (none for the classical estimator).
    pub model_hash: String,
    /// mountnet version.
    pub version: String,
    /// Alignment resets applied since start.
    pub resets: u64,
}

/// Size of the binary raw-IMU payload.
pub const RAW_IMU_LEN: usize = 48;
/// Version byte of the binary raw-IMU payload.
pub const RAW_IMU_VERSION: u8 = 1;

/// The compact binary form of a raw IMU sample (`mountnet/<v>/imu/raw`), all
/// little-endian: `u8 version = 1`, 3 reserved bytes, `u64 t_ns`, `u64 seq`,
/// `f32 acc[3]` (m/s²), `f32 gyro[3]` (rad/s), `u32 flags` — 48 bytes.
pub fn encode_raw_imu(s: &ImuSample) -> [u8; RAW_IMU_LEN] {
    let mut b = [0u8; RAW_IMU_LEN];
    b[0] = RAW_IMU_VERSION;
    b[4..12].copy_from_slice(&s.t_ns.to_le_bytes());
    b[12..20].copy_from_slice(&s.seq.to_le_bytes());
    for k in 0..3 {
        b[20 + 4 * k..24 + 4 * k].copy_from_slice(&s.acc[k].to_le_bytes());
        b[32 + 4 * k..36 + 4 * k].copy_from_slice(&s.gyro[k].to_le_bytes());
    }
    b[44..48].copy_from_slice(&s.flags.to_le_bytes());
    b
}

/// Decode [`encode_raw_imu`]; errors name what is wrong.
pub fn decode_raw_imu(b: &[u8]) -> Result<ImuSample, String> {
    if b.len() != RAW_IMU_LEN {
        return Err(format!("raw IMU payload: expected {RAW_IMU_LEN} bytes, got {}", b.len()));
    }
    if b[0] != RAW_IMU_VERSION {
        return Err(format!("raw IMU payload: unknown version {}", b[0]));
    }
    let u64_at = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().unwrap());
    let f32_at = |i: usize| f32::from_le_bytes(b[i..i + 4].try_into().unwrap());
    Ok(ImuSample {
        t_ns: u64_at(4),
        seq: u64_at(12),
        acc: [f32_at(20), f32_at(24), f32_at(28)],
        gyro: [f32_at(32), f32_at(36), f32_at(40)],
        flags: u32::from_le_bytes(b[44..48].try_into().unwrap()),
    })
}

/// Open a Zenoh session from a JSON5 config file, with `overrides` as
/// (key, JSON5 value) pairs applied on top (e.g. `("mode", "\"client\"")`).
pub fn open_session(config: Option<&std::path::Path>, overrides: &[(&str, String)]) -> anyhow::Result<zenoh::Session> {
    use zenoh::Wait;
    let mut cfg = match config {
        Some(p) => zenoh::Config::from_file(p).map_err(|e| anyhow::anyhow!("{}: invalid Zenoh config: {e}", p.display()))?,
        None => zenoh::Config::default(),
    };
    for (k, v) in overrides {
        cfg.insert_json5(k, v).map_err(|e| anyhow::anyhow!("Zenoh config key '{k}' = {v}: {e}"))?;
    }
    zenoh::open(cfg).wait().map_err(|e| anyhow::anyhow!("cannot open the Zenoh session: {e}"))
}

/// Wall clock, ns since the Unix epoch.
pub fn unix_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_imu_round_trip_and_errors() {
        let s = ImuSample { t_ns: 123_456_789_012, seq: 42, acc: [0.1, -9.8, 1e-3], gyro: [0.5, -0.25, f32::MIN_POSITIVE], flags: 1 };
        let b = encode_raw_imu(&s);
        assert_eq!(decode_raw_imu(&b).unwrap(), s);
        assert!(decode_raw_imu(&b[..47]).unwrap_err().contains("48 bytes"));
        let mut v = b;
        v[0] = 9;
        assert!(decode_raw_imu(&v).unwrap_err().contains("version 9"));
    }

    #[test]
    fn raw_yaw_json_names_the_flags_and_has_no_angle_without_an_estimate() {
        use mountnet_core::message::{RAW_FLAG_MOVING, RAW_FLAG_REMOUNT, RAW_FLAG_VALID};
        let r = RawYaw { t_ns: 2_500_000_000, seq: 5, yaw_rad: 0.5, confidence: 0.75, flags: RAW_FLAG_VALID | RAW_FLAG_MOVING | RAW_FLAG_REMOUNT, yaw_rate_bias: -0.003, ..RawYaw::default() };
        let j = RawYawJson::from(&r);
        assert_eq!((j.t_s, j.seq, j.raw_deg, j.confidence), (2.5, 5, Some(28.648), 0.75));
        assert!(j.moving && j.remount && !j.accumulated && (j.yaw_rate_bias_rad_s + 0.003).abs() < 1e-9);
        // Not valid: no angle, whatever the field holds; NaN confidence reads 0.
        let j = RawYawJson::from(&RawYaw { flags: 0, confidence: f32::NAN, ..r });
        assert_eq!((j.raw_deg, j.confidence, j.moving), (None, 0.0, false));
        let text = serde_json::to_string(&j).unwrap();
        assert!(text.contains("\"raw_deg\":null") && text.contains("\"yaw_rate_bias_rad_s\""), "{text}");
    }

    #[test]
    fn keys_and_vehicle_ids() {
        assert_eq!(key("van-7", "yaw"), "mountnet/van-7/yaw");
        assert_eq!(vehicle_of("mountnet/van-7/imu/level"), Some("van-7"));
        assert_eq!(vehicle_of("other/van-7/yaw"), None);
        assert!(check_vehicle("van_7").is_ok());
        assert!(check_vehicle("a/b").is_err() && check_vehicle("*").is_err() && check_vehicle("").is_err());
    }
}
