//! Fixed-size messages that flow between the pipeline stages.
//!
//! Every message is `#[repr(C)]`, `Copy` and carries the sample's time on the
//! pipeline clock (`t_ns`) and a sequence number (`seq`). The same types are
//! used in-process (offline tools) and across processes (shared memory), so
//! they hold no pointers and no heap data.

use serde::{Deserialize, Serialize};

/// Flag on [`ImuSample::flags`]: the sample came from a replay, not a device.
pub const IMU_FLAG_REPLAY: u32 = 1;

/// One raw IMU reading in the sensor frame, as acquired.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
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
    pub reserved: u32,
}

/// Flag on [`RawYaw::flags`]: `yaw_rad` holds an estimate.
pub const RAW_FLAG_VALID: u32 = 1;
/// Flag on [`RawYaw::flags`]: the vehicle was moving during the window.
pub const RAW_FLAG_MOVING: u32 = 2;
/// Flag on [`RawYaw::flags`]: a full 5 s window was available.
pub const RAW_FLAG_WINDOW: u32 = 4;

/// The estimator's output for one 0.5 s step.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RawYaw {
    /// Time of the newest sample of the window.
    pub t_ns: u64,
    /// Step sequence number.
    pub seq: u64,
    /// Yaw mounting angle, radians in (-π, π]; NaN when there is none.
    pub yaw_rad: f32,
    /// Evidence vector (cos, sin) scaled by its weight; zero when there is none.
    pub vector: [f32; 2],
    /// Confidence in [0, 1].
    pub confidence: f32,
    /// Roll from levelling at the window's end, radians.
    pub roll: f32,
    /// Pitch from levelling at the window's end, radians.
    pub pitch: f32,
    /// Bit flags, see `RAW_FLAG_*`.
    pub flags: u32,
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
