//! Fixed-size messages that flow between the pipeline stages.
//!
//! Every message is `#[repr(C)]`, `Copy` and carries the sample's time on the
//! pipeline clock (`t_ns`) and a sequence number (`seq`). The same types are
//! used in-process (offline tools) and across processes (shared memory), so
//! they hold no pointers and no heap data.

#[cfg(feature = "shm")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Flag on [`ImuSample::flags`]: the sample came from a replay, not a device.
pub const IMU_FLAG_REPLAY: u32 = 1;

/// One raw IMU reading in the sensor frame, as acquired.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "shm", derive(ZeroCopySend))]
pub struct ImuSample {
    /// Sample time on the pipeline clock, nanoseconds.
    pub t_ns: u64,
    /// Sequence number assigned by the source (gaps mean drops).
    pub seq: u64,
    /// Specific force, m/s², gravity included (at rest with z up: +9.8 on z).
    pub acc: [f32; 3],
    /// Angular rate, rad/s, right-handed.
    pub gyro: [f32; 3],
    /// Bit flags, see `IMU_FLAG_*`.
    pub flags: u32,
}

/// One preprocessed 20 Hz sample in the levelled frame, gravity removed.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "shm", derive(ZeroCopySend))]
pub struct LevelSample {
    /// Time of this output tick on the pipeline clock (a multiple of 50 ms).
    pub t_ns: u64,
    /// Output sequence number.
    pub seq: u64,
    /// Levelled specific force minus g: x' (sensor x projected), y', z' (up), m/s².
    pub acc: [f32; 3],
    /// Levelled angular rate, rad/s; `gyro[2]` is the yaw rate about up.
    pub gyro: [f32; 3],
    /// Roll of the sensor relative to level, radians.
    pub roll: f32,
    /// Pitch of the sensor relative to level, radians.
    pub pitch: f32,
    /// Continuous-data segment id; it increases after every gap over the limit.
    pub segment: u32,
    /// Reserved, zero.
    #[serde(default)]
    pub reserved: u32,
}

/// Read a JSON number, or `null` (how JSON writers store NaN) as NaN.
fn null_as_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    Ok(Option::<f32>::deserialize(d)?.unwrap_or(f32::NAN))
}

/// Flag on [`RawYaw::flags`]: `yaw_rad` holds an estimate.
pub const RAW_FLAG_VALID: u32 = 1;
/// Flag on [`RawYaw::flags`]: the vehicle was moving during the window.
pub const RAW_FLAG_MOVING: u32 = 2;
/// Flag on [`RawYaw::flags`]: a full 5 s window was available.
pub const RAW_FLAG_WINDOW: u32 = 4;
/// Flag on [`RawYaw::flags`]: the estimator detected a re-mount at this
/// step and restarted its own statistics; the smoother restarts too.
pub const RAW_FLAG_REMOUNT: u32 = 8;
/// Flag on [`RawYaw::flags`]: `confidence` is the estimator's confidence in
/// its accumulated estimate (as the classical estimator's is), not only in
/// this window; the fusion smoother publishes it instead of its own evidence
/// sum's.
pub const RAW_FLAG_ACCUMULATED: u32 = 16;

/// The estimator's output for one 0.5 s step.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "shm", derive(ZeroCopySend))]
pub struct RawYaw {
    /// Time of the newest sample of the window.
    pub t_ns: u64,
    /// Step sequence number.
    pub seq: u64,
    /// Yaw mounting angle, radians in (-π, π]; NaN when there is none.
    #[serde(deserialize_with = "null_as_nan")]
    pub yaw_rad: f32,
    /// Evidence vector (cos, sin) scaled by its weight; zero when there is none.
    pub vector: [f32; 2],
    /// Axis evidence on the doubled angle, (cos 2ψ, sin 2ψ) scaled by its
    /// weight: says where the forward axis lies but not which way it points
    /// (zero when the estimator gives none).
    #[serde(default)]
    pub axis: [f32; 2],
    /// Confidence in [0, 1].
    pub confidence: f32,
    /// Roll from levelling at the window's end, radians.
    pub roll: f32,
    /// Pitch from levelling at the window's end, radians.
    pub pitch: f32,
    /// Bit flags, see `RAW_FLAG_*`.
    pub flags: u32,
    /// The yaw-rate bias taken off this window's vertical rate before the
    /// estimator saw it, rad/s: learned while standing or from the most
    /// common yaw rate (0 until one is learned, or with the learner off).
    /// Recordings made before stop 16 lack it and read as 0.
    #[serde(default)]
    pub yaw_rate_bias: f32,
}

impl RawYaw {
    /// Whether `yaw_rad` holds an estimate.
    pub fn is_valid(&self) -> bool {
        self.flags & RAW_FLAG_VALID != 0
    }
    /// Whether the vehicle moved during the window.
    pub fn is_moving(&self) -> bool {
        self.flags & RAW_FLAG_MOVING != 0
    }
    /// Whether the estimator declared a re-mount at this step.
    pub fn is_remount(&self) -> bool {
        self.flags & RAW_FLAG_REMOUNT != 0
    }
    /// Whether the confidence is about an accumulated estimate, not this window alone.
    pub fn is_accumulated(&self) -> bool {
        self.flags & RAW_FLAG_ACCUMULATED != 0
    }
}

/// State of the smoothed estimate.
#[repr(u8)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimateState {
    /// Fewer than 5 s of continuous data: no window yet.
    #[default]
    WarmingUp = 0,
    /// Moving and updating.
    Tracking = 1,
    /// Stationary: no information, the estimate is held.
    Stationary = 2,
}

impl EstimateState {
    /// The name used in JSON output (`warming_up`, `tracking`, `stationary`).
    pub fn as_str(self) -> &'static str {
        match self {
            EstimateState::WarmingUp => "warming_up",
            EstimateState::Tracking => "tracking",
            EstimateState::Stationary => "stationary",
        }
    }
    /// Decode from the `u8` stored in [`YawEstimate::state`].
    pub fn from_u8(v: u8) -> Self {
        match v {
            1 => EstimateState::Tracking,
            2 => EstimateState::Stationary,
            _ => EstimateState::WarmingUp,
        }
    }
}

/// The smoothed mounting estimate published every 0.5 s.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "shm", derive(ZeroCopySend))]
pub struct YawEstimate {
    /// Time of the step.
    pub t_ns: u64,
    /// Step sequence number.
    pub seq: u64,
    /// Smoothed yaw mounting angle, radians in (-π, π]; NaN when there is none.
    pub yaw_rad: f32,
    /// The raw estimator output of this step, radians; NaN when there is none.
    pub raw_yaw_rad: f32,
    /// Roll from levelling, radians.
    pub roll: f32,
    /// Pitch from levelling, radians.
    pub pitch: f32,
    /// Full mounting rotation sensor → vehicle (x fwd, y left, z up) as (w, x, y, z).
    pub quat: [f32; 4],
    /// Confidence in [0, 1].
    pub confidence: f32,
    /// [`EstimateState`] as `u8`.
    pub state: u8,
    /// Reserved, zero.
    pub reserved: [u8; 3],
    /// Number of updates that went into the smoother so far.
    pub n: u32,
}

impl YawEstimate {
    /// The state as an enum.
    pub fn state(&self) -> EstimateState {
        EstimateState::from_u8(self.state)
    }
}

/// Per-node health, published about once a second on `mountnet/health`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "shm", derive(ZeroCopySend))]
pub struct Health {
    /// Time on the pipeline clock of the newest input handled.
    pub t_ns: u64,
    /// Health report number of this node.
    pub seq: u64,
    /// Node name, NUL-padded ASCII.
    pub node: [u8; 16],
    /// Inputs received.
    pub received: u64,
    /// Outputs published.
    pub published: u64,
    /// Inputs dropped (invalid values, timestamps going backwards).
    pub dropped: u64,
    /// Inputs that never arrived (sequence gaps).
    pub missing: u64,
    /// Input rate over the last report interval, Hz.
    pub rate_hz: f32,
    /// Reserved, zero.
    pub reserved: u32,
}

impl Health {
    /// Store `name` (truncated to 16 bytes) in `node`.
    pub fn set_node(&mut self, name: &str) {
        self.node = [0; 16];
        for (d, s) in self.node.iter_mut().zip(name.bytes()) {
            *d = s;
        }
    }
    /// The node name.
    pub fn node_name(&self) -> &str {
        let n = self.node.iter().position(|&b| b == 0).unwrap_or(16);
        std::str::from_utf8(&self.node[..n]).unwrap_or("?")
    }
}

/// One line of `mountnet estimate --json` (and `mountnet run --json`) output.
/// This format is a contract: keep it stable.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EstimateLine {
    /// Seconds since `t0` (the drive's first sample offline, the clock's zero live).
    pub t_s: f64,
    /// Raw estimator output, degrees in (-180, 180]; null when there is none.
    pub raw_deg: Option<f64>,
    /// Smoothed estimate, degrees in (-180, 180]; null when there is none.
    pub yaw_deg: Option<f64>,
    /// `warming_up`, `tracking` or `stationary`.
    pub state: &'static str,
}

impl EstimateLine {
    /// The line for `e`, with times relative to `t0_ns`; values rounded to 1/1000.
    pub fn new(e: &YawEstimate, t0_ns: u64) -> Self {
        let r3 = |x: f64| (x * 1000.0).round() / 1000.0;
        let deg = |r: f32| r.is_finite().then(|| r3(crate::convention::wrap_deg((r as f64).to_degrees())));
        EstimateLine { t_s: r3(e.t_ns.saturating_sub(t0_ns) as f64 * 1e-9), raw_deg: deg(e.raw_yaw_rad), yaw_deg: deg(e.yaw_rad), state: e.state().as_str() }
    }
}

/// [`Command::kind`]: forget the learned alignment and re-learn it (like UBX-ESF-RESETALG).
pub const COMMAND_RESET_ALIGNMENT: u32 = 1;

/// A command to the stage nodes, on `mountnet/cmd`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "shm", derive(ZeroCopySend))]
pub struct Command {
    /// Wall-clock time the command was issued, ns since the Unix epoch.
    pub t_ns: u64,
    /// Command number.
    pub seq: u64,
    /// What to do, see `COMMAND_*`.
    pub kind: u32,
    /// Reserved, zero.
    pub reserved: u32,
}
