//! The WitMotion BWT61CL serial protocol: frame parser, sample pairer,
//! host-timestamp jitter filter and encoder.
//!
//! Pure code: no I/O, no clock, no heap. The caller reads the serial port,
//! stamps what it read with the host clock and feeds the bytes in; the test
//! writer that replays a recorded drive as WitMotion frames uses the encoder.
//!
//! # The protocol
//!
//! The device sends 11-byte frames, by default one accelerometer (0x51), one
//! gyroscope (0x52) and one angle (0x53) frame per output cycle, in that order:
//!
//! | byte | 0 | 1 | 2..=3 | 4..=5 | 6..=7 | 8..=9 | 10 |
//! |---|---|---|---|---|---|---|---|
//! | content | 0x55 | type | x | y | z | temperature | checksum |
//!
//! The four values are `i16`, little endian (low byte first). The checksum is
//! the low byte of the sum of bytes 0..=9. Scaling (full scale = 32768 counts):
//!
//! - 0x51 acceleration: `v / 32768 · 16 g`, converted here to m/s² with
//!   [`G0`] = 9.80665 m/s² (the datasheet says "g, 9.8 m/s²");
//! - 0x52 angular rate: `v / 32768 · 2000 °/s`, converted here to rad/s;
//! - 0x53 angle (roll, pitch, yaw): `v / 32768 · 180 °`, kept in degrees.
//!
//! The fourth value is the temperature. The BWT61CL datasheet (v20-0630,
//! §6.1.1–6.1.3) gives `T = raw / 340 + 36.53 °C` for all three frame types
//! (the MPU-6050 die-temperature formula; the BWT61CL is built on that chip),
//! whereas the WT901 family datasheets give `T = raw / 100 °C`. Both are
//! supported by [`TempScale`]; [`TempScale::Mpu6050`] is the default.
//!
//! # Units at this boundary
//!
//! Everything that leaves this module is in the project's units (m/s², rad/s,
//! ns); degrees remain only in [`Frame::Angle`], which the pipeline does not use.

use std::f64::consts::PI;

use crate::csv_reader::G0;
use crate::message::ImuSample;

/// Length of every frame, bytes.
pub const FRAME_LEN: usize = 11;
/// First byte of every frame.
pub const HEADER: u8 = 0x55;
/// Type byte of an acceleration frame.
pub const TYPE_ACCEL: u8 = 0x51;
/// Type byte of an angular-rate frame.
pub const TYPE_GYRO: u8 = 0x52;
/// Type byte of an angle (roll, pitch, yaw) frame.
pub const TYPE_ANGLE: u8 = 0x53;

/// Accelerometer full scale, g (±16 g).
pub const ACC_FULL_SCALE_G: f64 = 16.0;
/// Gyroscope full scale, °/s (±2000 °/s).
pub const GYRO_FULL_SCALE_DEG_S: f64 = 2000.0;
/// Angle full scale, degrees (±180°).
pub const ANGLE_FULL_SCALE_DEG: f64 = 180.0;
/// One accelerometer count in m/s² (16 g / 32768 ≈ 4.79 mm/s²).
pub const ACC_LSB_M_S2: f64 = ACC_FULL_SCALE_G * G0 / 32768.0;
/// One gyroscope count in rad/s (2000 °/s / 32768 ≈ 1.065 mrad/s).
pub const GYRO_LSB_RAD_S: f64 = GYRO_FULL_SCALE_DEG_S / 32768.0 * PI / 180.0;
/// One angle count in degrees (180° / 32768 ≈ 0.0055°).
pub const ANGLE_LSB_DEG: f64 = ANGLE_FULL_SCALE_DEG / 32768.0;

/// Low byte of the sum of `bytes`. A frame's checksum byte is
/// `checksum(&frame[..10])`.
pub fn checksum(bytes: &[u8]) -> u8 {
    bytes.iter().fold(0u8, |s, &b| s.wrapping_add(b))
}

/// Round `x / lsb` to the nearest count, saturating at the `i16` range; NaN gives 0.
fn quantise(x: f64, lsb: f64) -> i16 {
    // `as` from f64 to i16 saturates and maps NaN to 0.
    (x / lsb).round() as i16
}

/// How the fourth value of a frame encodes the temperature.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TempScale {
    /// `T = raw / 340 + 36.53` °C, as the BWT61CL datasheet (v20-0630) gives
    /// for 0x51, 0x52 and 0x53 frames (the MPU-6050 die-temperature formula).
    #[default]
    Mpu6050,
    /// `T = raw / 100` °C, as the WT901 family datasheets give.
    Centi,
}

impl TempScale {
    /// Temperature in °C from the raw count.
    pub fn decode(self, raw: i16) -> f32 {
        match self {
            TempScale::Mpu6050 => (raw as f64 / 340.0 + 36.53) as f32,
            TempScale::Centi => (raw as f64 / 100.0) as f32,
        }
    }

    /// The raw count for `temp_c` °C, rounded, saturating at the `i16` range (NaN gives 0).
    pub fn encode(self, temp_c: f32) -> i16 {
        match self {
            TempScale::Mpu6050 => ((temp_c as f64 - 36.53) * 340.0).round() as i16,
            TempScale::Centi => (temp_c as f64 * 100.0).round() as i16,
        }
    }

    /// One count in °C (1/340 or 1/100).
    pub fn lsb_c(self) -> f64 {
        match self {
            TempScale::Mpu6050 => 1.0 / 340.0,
            TempScale::Centi => 0.01,
        }
    }
}

/// One decoded frame, in the project's units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Frame {
    /// 0x51: specific force, gravity included.
    Accel {
        /// Specific force, m/s², sensor frame.
        acc_m_s2: [f32; 3],
        /// Temperature, °C.
        temp_c: f32,
    },
    /// 0x52: angular rate.
    Gyro {
        /// Angular rate, rad/s, sensor frame.
        gyro_rad_s: [f32; 3],
        /// Temperature, °C.
        temp_c: f32,
    },
    /// 0x53: the device's own attitude estimate.
    Angle {
        /// Roll (about x), pitch (about y), yaw (about z), degrees.
        deg: [f32; 3],
        /// Temperature, °C.
        temp_c: f32,
    },
}

impl Frame {
    /// The frame's type byte (0x51, 0x52 or 0x53).
    pub fn kind(&self) -> u8 {
        match self {
            Frame::Accel { .. } => TYPE_ACCEL,
            Frame::Gyro { .. } => TYPE_GYRO,
            Frame::Angle { .. } => TYPE_ANGLE,
        }
    }

    /// The temperature carried by the frame, °C.
    pub fn temp_c(&self) -> f32 {
        match *self {
            Frame::Accel { temp_c, .. } | Frame::Gyro { temp_c, .. } | Frame::Angle { temp_c, .. } => temp_c,
        }
    }
}

/// Why 11 bytes are not a usable frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The first byte is not 0x55.
    #[error("frame does not start with 0x55 (got 0x{0:02x})")]
    BadHeader(u8),
    /// The checksum byte does not match the sum of bytes 0..=9.
    #[error("checksum mismatch: frame says 0x{found:02x}, bytes sum to 0x{computed:02x}")]
    BadChecksum {
        /// Byte 10 of the frame.
        found: u8,
        /// Low byte of the sum of bytes 0..=9.
        computed: u8,
    },
    /// A valid frame of a type other than 0x51, 0x52, 0x53 (e.g. 0x50 time, 0x54 magnetic field).
    #[error("unknown frame type 0x{0:02x}")]
    UnknownType(u8),
}

/// The four little-endian `i16` values of a frame (bytes 2..=9).
pub fn frame_values(frame: &[u8; FRAME_LEN]) -> [i16; 4] {
    let v = |i: usize| i16::from_le_bytes([frame[2 + 2 * i], frame[3 + 2 * i]]);
    [v(0), v(1), v(2), v(3)]
}

/// Decode one frame: header, checksum, type, scaling.
pub fn decode_frame(frame: &[u8; FRAME_LEN], temp: TempScale) -> Result<Frame, FrameError> {
    if frame[0] != HEADER {
        return Err(FrameError::BadHeader(frame[0]));
    }
    let computed = checksum(&frame[..10]);
    if computed != frame[10] {
        return Err(FrameError::BadChecksum { found: frame[10], computed });
    }
    let v = frame_values(frame);
    let scale = |lsb: f64| [(v[0] as f64 * lsb) as f32, (v[1] as f64 * lsb) as f32, (v[2] as f64 * lsb) as f32];
    let temp_c = temp.decode(v[3]);
    match frame[1] {
        TYPE_ACCEL => Ok(Frame::Accel { acc_m_s2: scale(ACC_LSB_M_S2), temp_c }),
        TYPE_GYRO => Ok(Frame::Gyro { gyro_rad_s: scale(GYRO_LSB_RAD_S), temp_c }),
        TYPE_ANGLE => Ok(Frame::Angle { deg: scale(ANGLE_LSB_DEG), temp_c }),
        t => Err(FrameError::UnknownType(t)),
    }
}

/// Build one frame: header, `kind`, the four values little endian, checksum.
/// Any `kind` is accepted (tests use it to build frames of unknown types).
pub fn encode_frame(kind: u8, values: [i16; 4]) -> [u8; FRAME_LEN] {
    let mut f = [0u8; FRAME_LEN];
    f[0] = HEADER;
    f[1] = kind;
    for (i, v) in values.iter().enumerate() {
        f[2 + 2 * i..4 + 2 * i].copy_from_slice(&v.to_le_bytes());
    }
    f[10] = checksum(&f[..10]);
    f
}

/// The accelerometer, gyroscope and angle frames the device would send for
/// `s`, with the default [`TempScale`]; see [`encode_sample_with`].
pub fn encode_sample(s: &ImuSample, temp_c: f32) -> [[u8; FRAME_LEN]; 3] {
    encode_sample_with(s, temp_c, TempScale::default())
}

/// The accelerometer, gyroscope and angle frames for `s`, in the order the
/// device sends them. Values are rounded to the nearest count and saturate at
/// full scale (±16 g, ±2000 °/s); NaN encodes as 0. The angle frame carries a
/// simple tilt from the accelerometer, roll = atan2(a_y, a_z) and
/// pitch = atan2(−a_x, √(a_y² + a_z²)), and yaw 0 (no heading is known).
/// The sample's time and sequence number are not part of the protocol.
pub fn encode_sample_with(s: &ImuSample, temp_c: f32, temp: TempScale) -> [[u8; FRAME_LEN]; 3] {
    let t = temp.encode(temp_c);
    let a = s.acc.map(|x| x as f64);
    let acc = a.map(|x| quantise(x, ACC_LSB_M_S2));
    let gyro = s.gyro.map(|x| quantise(x as f64, GYRO_LSB_RAD_S));
    let roll = a[1].atan2(a[2]).to_degrees();
    let pitch = (-a[0]).atan2(a[1].hypot(a[2])).to_degrees();
    let angle = [quantise(roll, ANGLE_LSB_DEG), quantise(pitch, ANGLE_LSB_DEG), 0];
    [
        encode_frame(TYPE_ACCEL, [acc[0], acc[1], acc[2], t]),
        encode_frame(TYPE_GYRO, [gyro[0], gyro[1], gyro[2], t]),
        encode_frame(TYPE_ANGLE, [angle[0], angle[1], angle[2], t]),
    ]
}

// ------------------------------------------------------------------ parser --

/// Counters of a [`FrameParser`].
///
/// Every byte pushed is accounted for exactly once:
/// `bytes = 11 · (frames_ok + unknown_type) + garbage_bytes + pending`,
/// where `pending` is [`FrameParser::pending`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ParserStats {
    /// Bytes pushed.
    pub bytes: u64,
    /// Frames with a valid checksum and a known type (returned to the caller).
    pub frames_ok: u64,
    /// 11-byte candidates starting with 0x55 whose checksum did not match.
    pub bad_checksum: u64,
    /// Frames with a valid checksum and a type other than 0x51, 0x52, 0x53 (skipped whole).
    pub unknown_type: u64,
    /// Bytes discarded while hunting for a header: bytes before a 0x55, and
    /// the bytes of a failed candidate up to the next 0x55 inside it.
    pub garbage_bytes: u64,
}

/// Streaming frame parser with resynchronisation.
///
/// Bytes are pushed one at a time (or as a slice); a decoded frame is returned
/// as soon as its 11th byte arrives. While hunting, bytes other than 0x55 are
/// skipped. A candidate whose checksum fails is not dropped whole: only its
/// first byte and the bytes up to the next 0x55 inside it are discarded, and
/// parsing restarts at that 0x55 with the bytes already buffered, so a real
/// header hidden in a broken frame (e.g. after lost bytes) is found at once.
/// The result is the same as scanning the whole stream offline, one byte at a
/// time, and however the bytes are split across pushes.
#[derive(Clone, Debug)]
pub struct FrameParser {
    buf: [u8; FRAME_LEN],
    len: usize,
    temp: TempScale,
    stats: ParserStats,
}

impl Default for FrameParser {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameParser {
    /// A parser with the BWT61CL temperature formula ([`TempScale::Mpu6050`]).
    pub fn new() -> Self {
        Self::with_temp_scale(TempScale::default())
    }

    /// A parser with the given temperature formula.
    pub fn with_temp_scale(temp: TempScale) -> Self {
        FrameParser { buf: [0; FRAME_LEN], len: 0, temp, stats: ParserStats::default() }
    }

    /// The counters so far.
    pub fn stats(&self) -> &ParserStats {
        &self.stats
    }

    /// Bytes buffered towards the next frame (0..=10; the first one is 0x55).
    pub fn pending(&self) -> usize {
        self.len
    }

    /// Discard the buffered bytes (counted as garbage), e.g. after the port
    /// was reopened. The counters are kept.
    pub fn reset(&mut self) {
        self.stats.garbage_bytes += self.len as u64;
        self.len = 0;
    }

    /// Push one byte; returns the frame that this byte completes, if any.
    pub fn push(&mut self, byte: u8) -> Option<Frame> {
        self.stats.bytes += 1;
        if self.len == 0 && byte != HEADER {
            self.stats.garbage_bytes += 1;
            return None;
        }
        self.buf[self.len] = byte;
        self.len += 1;
        if self.len < FRAME_LEN {
            return None;
        }
        match decode_frame(&self.buf, self.temp) {
            Ok(frame) => {
                self.len = 0;
                self.stats.frames_ok += 1;
                Some(frame)
            }
            Err(FrameError::UnknownType(_)) => {
                self.len = 0;
                self.stats.unknown_type += 1;
                None
            }
            Err(FrameError::BadChecksum { .. }) | Err(FrameError::BadHeader(_)) => {
                self.stats.bad_checksum += 1;
                self.resync();
                None
            }
        }
    }

    /// Push a slice of bytes; `on_frame` is called for every frame completed, in order.
    pub fn push_slice(&mut self, bytes: &[u8], mut on_frame: impl FnMut(Frame)) {
        for &b in bytes {
            if let Some(f) = self.push(b) {
                on_frame(f);
            }
        }
    }

    /// After a failed candidate: drop its first byte and everything up to the
    /// next 0x55 inside it, keep the rest buffered.
    fn resync(&mut self) {
        let skip = self.buf[1..].iter().position(|&b| b == HEADER).map_or(FRAME_LEN, |i| i + 1);
        self.stats.garbage_bytes += skip as u64;
        self.buf.copy_within(skip.., 0);
        self.len = FRAME_LEN - skip;
    }
}

// ------------------------------------------------------------------ pairer --

/// Settings of a [`SamplePairer`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PairerConfig {
    /// A silence longer than this between two frames starts a new cycle even
    /// if the frame order does not show it (guards against pairing an
    /// accelerometer frame with the gyroscope frame of a later cycle after a
    /// burst of losses). Nanoseconds; default 50 ms.
    pub max_frame_gap_ns: u64,
    /// [`ImuSample::flags`] of every sample produced (e.g. `IMU_FLAG_REPLAY`).
    pub flags: u32,
}

impl Default for PairerConfig {
    fn default() -> Self {
        PairerConfig { max_frame_gap_ns: 50_000_000, flags: 0 }
    }
}

/// Counters of a [`SamplePairer`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PairerStats {
    /// Samples produced.
    pub samples: u64,
    /// Accelerometer or gyroscope frames that did not become part of a sample.
    pub unpaired: u64,
    /// Output cycles seen (a sequence number was given to each).
    pub cycles: u64,
    /// Angle frames seen (not part of [`ImuSample`]).
    pub angle_frames: u64,
}

/// Pairs the accelerometer and gyroscope frames of one output cycle into an
/// [`ImuSample`].
///
/// The BWT61CL sends 0x51, 0x52, 0x53 in this order every cycle. A new cycle
/// starts at any frame whose position in that order is not after the previous
/// frame's (an accelerometer frame always starts one; so does a gyroscope
/// frame after an angle frame, when the accelerometer frame was lost), or
/// after a silence longer than [`PairerConfig::max_frame_gap_ns`]. A sample
/// is emitted on the gyroscope frame of a cycle whose accelerometer frame
/// arrived; any other accelerometer or gyroscope frame is counted as unpaired
/// (two accelerometer frames in a row: the first is unpaired, the latest is
/// kept).
///
/// The sample's `seq` is the cycle number (0 for the first cycle seen), so a
/// cycle whose frames were lost leaves a gap in `seq`, which the preprocessor
/// counts; cycles lost completely are not detected. Its `t_ns` is the host
/// time the caller gave for the accelerometer frame, the first of the cycle.
#[derive(Clone, Debug, Default)]
pub struct SamplePairer {
    cfg: PairerConfig,
    /// Accelerometer frame of the current cycle: values and arrival time.
    pending: Option<([f32; 3], u64)>,
    /// Position in the cycle (0, 1, 2) and arrival time of the previous frame.
    last: Option<(u8, u64)>,
    cycle: u64,
    next_cycle: u64,
    last_angle: Option<[f32; 3]>,
    stats: PairerStats,
}

impl SamplePairer {
    /// A pairer with the given settings.
    pub fn new(cfg: PairerConfig) -> Self {
        SamplePairer { cfg, ..Default::default() }
    }

    /// The counters so far.
    pub fn stats(&self) -> &PairerStats {
        &self.stats
    }

    /// The latest angle frame's roll, pitch, yaw in degrees, if any.
    pub fn last_angle_deg(&self) -> Option<[f32; 3]> {
        self.last_angle
    }

    /// Push one frame with the host time `t_ns` of its arrival; returns the
    /// sample it completes, if any.
    pub fn push(&mut self, frame: &Frame, t_ns: u64) -> Option<ImuSample> {
        let slot = match frame {
            Frame::Accel { .. } => 0u8,
            Frame::Gyro { .. } => 1,
            Frame::Angle { .. } => 2,
        };
        let new_cycle = match self.last {
            None => true,
            Some((last_slot, last_t)) => slot <= last_slot || t_ns.saturating_sub(last_t) > self.cfg.max_frame_gap_ns,
        };
        if new_cycle {
            self.cycle = self.next_cycle;
            self.next_cycle += 1;
            self.stats.cycles += 1;
            if self.pending.take().is_some() {
                self.stats.unpaired += 1;
            }
        }
        self.last = Some((slot, t_ns));
        match *frame {
            Frame::Accel { acc_m_s2, .. } => {
                // An accelerometer frame always starts a cycle, so nothing is pending here.
                self.pending = Some((acc_m_s2, t_ns));
                None
            }
            Frame::Gyro { gyro_rad_s, .. } => match self.pending.take() {
                Some((acc, t_acc)) => {
                    self.stats.samples += 1;
                    Some(ImuSample { t_ns: t_acc, seq: self.cycle, acc, gyro: gyro_rad_s, flags: self.cfg.flags })
                }
                None => {
                    self.stats.unpaired += 1;
                    None
                }
            },
            Frame::Angle { deg, .. } => {
                self.stats.angle_frames += 1;
                self.last_angle = Some(deg);
                None
            }
        }
    }
}

// ------------------------------------------------------------ jitter filter --

/// Settings of a [`JitterFilter`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JitterConfig {
    /// Nominal sample period, nanoseconds (10 ms at 100 Hz).
    pub nominal_period_ns: f64,
    /// Phase gain α: the fraction of the arrival error applied to the output (default 0.1).
    pub phase_gain: f64,
    /// Period gain β: the fraction of the arrival error added to the period estimate (default 0.0025).
    pub period_gain: f64,
    /// An arrival error beyond this many periods is a real gap (or a host
    /// clock step): the output restarts at the arrival (default 3).
    pub reset_periods: f64,
    /// The output advances by at least this fraction of the nominal period
    /// per sample (default 0.25; at least 1 ns).
    pub min_dt_fraction: f64,
    /// The period estimate stays within this relative distance of the nominal (default 0.1).
    pub max_period_error: f64,
}

impl JitterConfig {
    /// Default settings for a nominal output rate in Hz.
    pub fn for_rate_hz(rate_hz: f64) -> Self {
        JitterConfig {
            nominal_period_ns: 1e9 / rate_hz,
            phase_gain: 0.1,
            period_gain: 0.0025,
            reset_periods: 3.0,
            min_dt_fraction: 0.25,
            max_period_error: 0.1,
        }
    }
}

/// Smooths host arrival timestamps of samples that the device takes at a
/// steady rate.
///
/// Host times of serial data carry the jitter of the USB/Bluetooth transfer
/// and of the scheduler (milliseconds, with bursts). The filter is a
/// second-order phase-locked loop (an α-β tracker) on the sample clock:
///
/// ```text
/// n         = seq − previous seq              (missed samples are stepped over; ≥ 1)
/// predicted = previous output + n · period
/// e         = arrival − predicted
/// |e| > reset_periods · period:  output = arrival            (a real gap: restart)
/// otherwise:                     output = predicted + α·e,  period += β·e / n
/// output    = max(output, previous output + min_dt)           (never backwards)
/// ```
///
/// with the period clamped to nominal · (1 ± `max_period_error`). Outputs are
/// strictly increasing, always. With the defaults (α = 0.1, β = 0.0025, a
/// critically damped loop) it settles in about a hundred samples and reduces
/// the jitter's standard deviation about fourfold. The output carries the
/// transfer's mean latency as a constant offset (arrivals are never early),
/// which does not matter to the pipeline: only differences of time are used.
/// Time is kept in `f64` relative to a recent origin, so resolution stays
/// below a nanosecond whatever the clock's epoch.
#[derive(Clone, Debug)]
pub struct JitterFilter {
    cfg: JitterConfig,
    started: bool,
    /// Integer origin of the relative time; re-anchored as time advances.
    origin: u64,
    /// Previous output relative to `origin`, ns.
    prev_rel: f64,
    /// Previous output, ns.
    prev_out: u64,
    prev_seq: u64,
    period: f64,
    last_error: f64,
    resets: u64,
}

impl JitterFilter {
    /// A filter with the given settings.
    pub fn new(cfg: JitterConfig) -> Self {
        JitterFilter {
            cfg,
            started: false,
            origin: 0,
            prev_rel: 0.0,
            prev_out: 0,
            prev_seq: 0,
            period: cfg.nominal_period_ns,
            last_error: 0.0,
            resets: 0,
        }
    }

    /// The current period estimate, ns.
    pub fn period_ns(&self) -> f64 {
        self.period
    }

    /// Times the loop restarted at an arrival (real gaps, clock steps).
    pub fn resets(&self) -> u64 {
        self.resets
    }

    /// The last arrival's distance from the prediction, ns (positive: late).
    pub fn last_error_ns(&self) -> f64 {
        self.last_error
    }

    /// Smoothed time for a sample that arrived at `arrival_ns` (host clock)
    /// with sequence number `seq` (as [`SamplePairer`] assigns them; a seq
    /// that does not increase counts as the next sample).
    pub fn push(&mut self, arrival_ns: u64, seq: u64) -> u64 {
        if !self.started {
            self.started = true;
            self.restart(arrival_ns, seq);
            return arrival_ns;
        }
        let n = if seq > self.prev_seq { (seq - self.prev_seq).min(1 << 32) as f64 } else { 1.0 };
        self.prev_seq = seq;
        let nominal = self.cfg.nominal_period_ns;
        let min_dt = (self.cfg.min_dt_fraction * nominal).max(1.0);
        let arrival_rel = (arrival_ns as i128 - self.origin as i128) as f64;
        let predicted = self.prev_rel + n * self.period;
        let e = arrival_rel - predicted;
        self.last_error = e;
        if e.is_nan() || e.abs() > self.cfg.reset_periods * self.period {
            self.resets += 1;
            let out = arrival_ns.max(self.prev_out + min_dt.ceil() as u64);
            self.restart(out, seq);
            return out;
        }
        let lo = nominal * (1.0 - self.cfg.max_period_error);
        let hi = nominal * (1.0 + self.cfg.max_period_error);
        self.period = (self.period + self.cfg.period_gain * e / n).clamp(lo, hi);
        let out_rel = (predicted + self.cfg.phase_gain * e).max(self.prev_rel + min_dt);
        // min_dt ≥ 1 ns, so the rounded output increases too; the max() is a guard.
        let out = (self.origin + out_rel.round() as u64).max(self.prev_out + 1);
        self.prev_rel = out_rel;
        self.prev_out = out;
        // Keep relative times small so f64 keeps sub-nanosecond resolution.
        if self.prev_rel > 1e12 {
            let shift = self.prev_rel.floor();
            self.origin += shift as u64;
            self.prev_rel -= shift;
        }
        out
    }

    /// Restart the loop at output `t_ns` (keeps the period estimate).
    fn restart(&mut self, t_ns: u64, seq: u64) {
        self.origin = t_ns;
        self.prev_rel = 0.0;
        self.prev_out = t_ns;
        self.prev_seq = seq;
    }
}

// ------------------------------------------------------------------- tests --

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic xorshift64 generator (no dependencies).
    struct Xorshift(u64);

    impl Xorshift {
        fn next(&mut self) -> u64 {
            let mut x = self.0;
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            self.0 = x;
            x
        }
        fn below(&mut self, n: u64) -> u64 {
            self.next() % n
        }
        fn unit(&mut self) -> f64 {
            (self.next() >> 11) as f64 / (1u64 << 53) as f64
        }
        fn byte(&mut self) -> u8 {
            self.next() as u8
        }
    }

    fn parse_all(p: &mut FrameParser, bytes: &[u8]) -> Vec<Frame> {
        let mut v = Vec::new();
        p.push_slice(bytes, |f| v.push(f));
        v
    }

    fn accounted(p: &FrameParser) -> u64 {
        let s = p.stats();
        11 * (s.frames_ok + s.unknown_type) + s.garbage_bytes + p.pending() as u64
    }

    fn sample(acc: [f32; 3], gyro: [f32; 3]) -> ImuSample {
        ImuSample { t_ns: 0, seq: 0, acc, gyro, flags: 0 }
    }

    // -- checksum and scaling --

    #[test]
    fn checksum_of_a_hand_built_frame() {
        // 1 g on z (2048 counts = 0x0800), 25 °C: (25 − 36.53) · 340 = −3920 = 0xF0B0.
        // Sum 0x55 + 0x51 + 0x08 + 0xB0 + 0xF0 = 0x24E, low byte 0x4E.
        let f = [0x55, 0x51, 0x00, 0x00, 0x00, 0x00, 0x00, 0x08, 0xB0, 0xF0, 0x4E];
        assert_eq!(checksum(&f[..10]), 0x4E);
        assert_eq!(encode_frame(TYPE_ACCEL, [0, 0, 2048, -3920]), f);
        match decode_frame(&f, TempScale::Mpu6050).unwrap() {
            Frame::Accel { acc_m_s2, temp_c } => {
                assert_eq!(acc_m_s2, [0.0, 0.0, G0 as f32]);
                assert!((temp_c - 25.0).abs() < 1e-3, "{temp_c}");
            }
            other => panic!("{other:?}"),
        }
        let mut bad = f;
        bad[10] ^= 0xFF;
        assert_eq!(
            decode_frame(&bad, TempScale::Mpu6050),
            Err(FrameError::BadChecksum { found: 0xB1, computed: 0x4E })
        );
        bad = f;
        bad[0] = 0x54;
        assert_eq!(decode_frame(&bad, TempScale::Mpu6050), Err(FrameError::BadHeader(0x54)));
        let mag = encode_frame(0x54, [1, 2, 3, 4]);
        assert_eq!(decode_frame(&mag, TempScale::Mpu6050), Err(FrameError::UnknownType(0x54)));
    }

    #[test]
    fn checksum_wraps_modulo_256() {
        assert_eq!(checksum(&[0xFF; 10]), (0xFFu32 * 10 % 256) as u8);
        assert_eq!(checksum(&[]), 0);
        for kind in [TYPE_ACCEL, TYPE_GYRO, TYPE_ANGLE, 0x54] {
            let f = encode_frame(kind, [-1, i16::MIN, i16::MAX, 0x5555]);
            assert_eq!(f[10], checksum(&f[..10]));
            assert_eq!(frame_values(&f), [-1, i16::MIN, i16::MAX, 0x5555]);
        }
    }

    #[test]
    fn scaling_at_plus_and_minus_full_scale() {
        let t = TempScale::Mpu6050;
        let acc = decode_frame(&encode_frame(TYPE_ACCEL, [i16::MAX, i16::MIN, 0, 0]), t).unwrap();
        let Frame::Accel { acc_m_s2, temp_c } = acc else { panic!("{acc:?}") };
        assert_eq!(acc_m_s2[0], (16.0 * G0 * 32767.0 / 32768.0) as f32);
        assert_eq!(acc_m_s2[1], (-16.0 * G0) as f32);
        assert_eq!(acc_m_s2[2], 0.0);
        assert!((temp_c - 36.53).abs() < 1e-6);

        let gyro = decode_frame(&encode_frame(TYPE_GYRO, [i16::MAX, i16::MIN, 16384, 0]), t).unwrap();
        let Frame::Gyro { gyro_rad_s, .. } = gyro else { panic!("{gyro:?}") };
        assert_eq!(gyro_rad_s[0], (2000.0f64 * 32767.0 / 32768.0).to_radians() as f32);
        assert_eq!(gyro_rad_s[1], (-2000.0f64).to_radians() as f32);
        assert_eq!(gyro_rad_s[2], 1000.0f64.to_radians() as f32);

        let ang = decode_frame(&encode_frame(TYPE_ANGLE, [i16::MAX, i16::MIN, -16384, 0]), t).unwrap();
        let Frame::Angle { deg, .. } = ang else { panic!("{ang:?}") };
        assert_eq!(deg, [(180.0 * 32767.0 / 32768.0) as f32, -180.0, -90.0]);

        // Encoding saturates beyond full scale; NaN encodes as 0.
        let big = sample([20.0 * G0 as f32, -20.0 * G0 as f32, f32::NAN], [100.0, -100.0, 0.0]);
        let [a, g, _] = encode_sample(&big, 25.0);
        assert_eq!(frame_values(&a)[..3], [i16::MAX, i16::MIN, 0]);
        assert_eq!(frame_values(&g)[..3], [i16::MAX, i16::MIN, 0]);
        // Exactly −full scale is representable, +full scale is one count short.
        let fs = sample([-16.0 * G0 as f32, 16.0 * G0 as f32, 0.0], [0.0; 3]);
        assert_eq!(frame_values(&encode_sample(&fs, 25.0)[0])[..2], [i16::MIN, i16::MAX]);
    }

    #[test]
    fn temperature_scales() {
        assert_eq!(TempScale::default(), TempScale::Mpu6050);
        assert!((TempScale::Mpu6050.decode(0) - 36.53).abs() < 1e-6);
        assert!((TempScale::Mpu6050.decode(340) - 37.53).abs() < 1e-5);
        assert!((TempScale::Centi.decode(2534) - 25.34).abs() < 1e-5);
        for t in [-40.0f32, -5.5, 0.0, 21.37, 36.53, 85.0] {
            for sc in [TempScale::Mpu6050, TempScale::Centi] {
                let back = sc.decode(sc.encode(t));
                assert!(((back - t) as f64).abs() <= sc.lsb_c() / 2.0 + 1e-5, "{sc:?} {t} -> {back}");
            }
        }
        let f = encode_sample_with(&sample([0.0, 0.0, 9.8], [0.0; 3]), 25.34, TempScale::Centi);
        for fr in f {
            assert_eq!(frame_values(&fr)[3], 2534);
        }
    }

    #[test]
    fn decode_of_encode_is_within_half_a_count() {
        let mut rng = Xorshift(0x9E37_79B9_7F4A_7C15);
        let temp = 31.7f32;
        for _ in 0..10_000 {
            let r = |rng: &mut Xorshift, fs: f64| ((rng.unit() * 2.0 - 1.0) * fs) as f32;
            let acc = [r(&mut rng, 15.9 * G0), r(&mut rng, 15.9 * G0), r(&mut rng, 15.9 * G0)];
            let gyro = [r(&mut rng, 34.0), r(&mut rng, 34.0), r(&mut rng, 34.0)];
            let s = sample(acc, gyro);
            let frames = encode_sample(&s, temp);
            let mut p = FrameParser::new();
            let out = parse_all(&mut p, frames.as_flattened());
            assert_eq!(out.len(), 3);
            let Frame::Accel { acc_m_s2, temp_c } = out[0] else { panic!() };
            let Frame::Gyro { gyro_rad_s, .. } = out[1] else { panic!() };
            let Frame::Angle { deg, .. } = out[2] else { panic!() };
            for i in 0..3 {
                let ea = (acc_m_s2[i] as f64 - acc[i] as f64).abs();
                let eg = (gyro_rad_s[i] as f64 - gyro[i] as f64).abs();
                assert!(ea <= ACC_LSB_M_S2 / 2.0 + 1e-5, "acc {i}: {} vs {} ({ea})", acc_m_s2[i], acc[i]);
                assert!(eg <= GYRO_LSB_RAD_S / 2.0 + 4e-6, "gyro {i}: {} vs {} ({eg})", gyro_rad_s[i], gyro[i]);
            }
            assert!(((temp_c - temp) as f64).abs() <= TempScale::Mpu6050.lsb_c() / 2.0 + 1e-5);
            let a = acc.map(|x| x as f64);
            let roll = a[1].atan2(a[2]).to_degrees();
            let pitch = (-a[0]).atan2(a[1].hypot(a[2])).to_degrees();
            // Within half a count, or one count where +180° saturates to 32767.
            assert!((deg[0] as f64 - roll).abs() <= ANGLE_LSB_DEG + 1e-4, "roll {} vs {roll}", deg[0]);
            assert!((deg[1] as f64 - pitch).abs() <= ANGLE_LSB_DEG / 2.0 + 1e-4);
            assert_eq!(deg[2], 0.0);
        }
    }

    // -- parser --

    #[test]
    fn clean_stream_parses_every_frame() {
        let s = sample([0.1, -0.2, 9.81], [0.01, -0.02, 0.03]);
        let mut bytes = Vec::new();
        for _ in 0..100 {
            bytes.extend_from_slice(encode_sample(&s, 20.0).as_flattened());
        }
        let mut p = FrameParser::new();
        let out = parse_all(&mut p, &bytes);
        assert_eq!(out.len(), 300);
        assert_eq!(
            *p.stats(),
            ParserStats { bytes: 3300, frames_ok: 300, bad_checksum: 0, unknown_type: 0, garbage_bytes: 0 }
        );
        assert_eq!(p.pending(), 0);
    }

    #[test]
    fn garbage_with_a_false_header_before_a_frame() {
        let f = encode_frame(TYPE_GYRO, [100, -200, 300, 0]);
        let mut bytes = vec![0x00, 0x55, 0x12];
        bytes.extend_from_slice(&f);
        // The false candidate 55 12 + f[..9] fails its checksum...
        let mut cand = [0u8; 11];
        cand[..2].copy_from_slice(&[0x55, 0x12]);
        cand[2..].copy_from_slice(&f[..9]);
        assert_ne!(checksum(&cand[..10]), cand[10]);
        // ...and the parser restarts at the real header inside it.
        let mut p = FrameParser::new();
        let out = parse_all(&mut p, &bytes);
        assert_eq!(out, vec![decode_frame(&f, TempScale::Mpu6050).unwrap()]);
        assert_eq!(
            *p.stats(),
            ParserStats { bytes: 14, frames_ok: 1, bad_checksum: 1, unknown_type: 0, garbage_bytes: 3 }
        );
    }

    #[test]
    fn truncated_frame_does_not_hide_the_next_header() {
        // The first 5 bytes of a frame (the rest lost), then a whole frame:
        // the real header sits at offset 5 of the failed candidate.
        let a = encode_frame(TYPE_ACCEL, [1000, 2000, 3000, 0]);
        let b = encode_frame(TYPE_GYRO, [-7, 8, -9, 0]);
        assert!(!a[1..5].contains(&HEADER));
        let mut bytes = a[..5].to_vec();
        bytes.extend_from_slice(&b);
        let mut p = FrameParser::new();
        let out = parse_all(&mut p, &bytes);
        assert_eq!(out, vec![decode_frame(&b, TempScale::Mpu6050).unwrap()]);
        assert_eq!(
            *p.stats(),
            ParserStats { bytes: 16, frames_ok: 1, bad_checksum: 1, unknown_type: 0, garbage_bytes: 5 }
        );
    }

    #[test]
    fn corrupted_checksum_loses_only_that_frame() {
        let a = encode_frame(TYPE_ACCEL, [1000, 2000, 3000, 0]);
        let b = encode_frame(TYPE_GYRO, [-7, 8, -9, 0]);
        let mut bad = a;
        bad[10] = bad[10].wrapping_add(1);
        assert!(!bad[1..].contains(&HEADER));
        let bytes = [a, bad, b].concat();
        let mut p = FrameParser::new();
        let out = parse_all(&mut p, &bytes);
        assert_eq!(out.len(), 2);
        assert_eq!(out[1].kind(), TYPE_GYRO);
        assert_eq!(
            *p.stats(),
            ParserStats { bytes: 33, frames_ok: 2, bad_checksum: 1, unknown_type: 0, garbage_bytes: 11 }
        );
    }

    #[test]
    fn unknown_type_is_skipped_whole() {
        // A valid magnetometer frame whose payload contains 0x55 bytes.
        let mag = encode_frame(0x54, [0x5555, 0x0155, 0x5501, -1]);
        let a = encode_frame(TYPE_ACCEL, [1, 2, 3, 4]);
        let bytes = [mag, a].concat();
        let mut p = FrameParser::new();
        let out = parse_all(&mut p, &bytes);
        assert_eq!(out.len(), 1);
        assert_eq!(
            *p.stats(),
            ParserStats { bytes: 22, frames_ok: 1, bad_checksum: 0, unknown_type: 1, garbage_bytes: 0 }
        );
    }

    #[test]
    fn frame_split_across_pushes() {
        let f = encode_frame(TYPE_ANGLE, [10, 20, 30, 40]);
        for cut in 0..FRAME_LEN {
            let mut p = FrameParser::new();
            let mut out = parse_all(&mut p, &f[..cut]);
            assert!(out.is_empty());
            assert_eq!(p.pending(), cut);
            out.extend(parse_all(&mut p, &f[cut..]));
            assert_eq!(out, vec![decode_frame(&f, TempScale::Mpu6050).unwrap()], "cut at {cut}");
        }
        // Byte by byte: only the 11th byte returns the frame.
        let mut p = FrameParser::new();
        for (i, &b) in f.iter().enumerate() {
            assert_eq!(p.push(b).is_some(), i == FRAME_LEN - 1);
        }
    }

    #[test]
    fn reset_drops_pending_bytes_as_garbage() {
        let f = encode_frame(TYPE_ACCEL, [1, 2, 3, 4]);
        let mut p = FrameParser::new();
        assert!(parse_all(&mut p, &f[..7]).is_empty());
        p.reset();
        assert_eq!(p.pending(), 0);
        assert_eq!(parse_all(&mut p, &f).len(), 1);
        assert_eq!(p.stats().garbage_bytes, 7);
        assert_eq!(accounted(&p), p.stats().bytes);
    }

    /// The offline definition the streaming parser must match: scan the whole
    /// stream; at a 0x55 with a valid 11-byte frame, take it; else skip one byte.
    fn reference_scan(bytes: &[u8]) -> (Vec<[u8; 11]>, ParserStats, usize) {
        let mut st = ParserStats { bytes: bytes.len() as u64, ..Default::default() };
        let mut frames = Vec::new();
        let mut p = 0;
        let mut pending = 0;
        while p < bytes.len() {
            if bytes[p] != HEADER {
                st.garbage_bytes += 1;
                p += 1;
                continue;
            }
            if p + FRAME_LEN > bytes.len() {
                pending = bytes.len() - p;
                break;
            }
            let w: [u8; 11] = bytes[p..p + FRAME_LEN].try_into().unwrap();
            if checksum(&w[..10]) != w[10] {
                st.bad_checksum += 1;
                st.garbage_bytes += 1;
                p += 1;
            } else {
                if matches!(w[1], TYPE_ACCEL | TYPE_GYRO | TYPE_ANGLE) {
                    st.frames_ok += 1;
                    frames.push(w);
                } else {
                    st.unknown_type += 1;
                }
                p += FRAME_LEN;
            }
        }
        (frames, st, pending)
    }

    #[test]
    fn random_garbage_and_corruption_match_the_offline_scan() {
        let mut rng = Xorshift(0xD1B5_4A32_D192_ED03);
        for round in 0..50 {
            let mut bytes = Vec::new();
            let mut sent = Vec::new();
            for _ in 0..200 {
                let kind = [TYPE_ACCEL, TYPE_GYRO, TYPE_ANGLE, 0x54][rng.below(4) as usize];
                let vals = [rng.next() as i16, rng.next() as i16, rng.next() as i16, rng.next() as i16];
                let mut f = encode_frame(kind, vals);
                match rng.below(20) {
                    0 => f[10] ^= 1u8 << rng.below(8),              // bad checksum
                    1 => f[2 + rng.below(8) as usize] = rng.byte(), // payload byte hit (may still be valid)
                    _ => {}
                }
                let cut = if rng.below(30) == 0 { 1 + rng.below(10) as usize } else { FRAME_LEN }; // lost tail
                bytes.extend_from_slice(&f[..cut]);
                sent.push(f);
                if rng.below(5) == 0 {
                    for _ in 0..rng.below(30) {
                        // Garbage rich in false headers.
                        bytes.push(if rng.below(4) == 0 { HEADER } else { rng.byte() });
                    }
                }
            }
            let (ref_frames, ref_stats, ref_pending) = reference_scan(&bytes);
            // Push in random chunks.
            let mut p = FrameParser::new();
            let mut out = Vec::new();
            let mut i = 0;
            while i < bytes.len() {
                let n = (1 + rng.below(40) as usize).min(bytes.len() - i);
                p.push_slice(&bytes[i..i + n], |f| out.push(f));
                i += n;
            }
            let ref_decoded: Vec<Frame> =
                ref_frames.iter().map(|f| decode_frame(f, TempScale::Mpu6050).unwrap()).collect();
            assert_eq!(out, ref_decoded, "round {round}");
            assert_eq!(*p.stats(), ref_stats, "round {round}");
            assert_eq!(p.pending(), ref_pending, "round {round}");
            assert_eq!(accounted(&p), p.stats().bytes, "round {round}");
            // Nearly every intact frame came through (a false header that
            // passes its checksum by chance can swallow one).
            let intact = sent.iter().filter(|f| checksum(&f[..10]) == f[10] && matches!(f[1], 0x51..=0x53)).count();
            assert!(out.len() as f64 >= 0.9 * intact as f64 - 10.0, "round {round}: {} of {intact}", out.len());
        }
    }

    #[test]
    fn frames_between_random_garbage_are_all_recovered() {
        // Garbage (with 0x55s) between intact frames: every frame comes back,
        // unless a false header passes its checksum by chance; count those exactly
        // with the offline scan, and check the counts add up.
        let mut rng = Xorshift(42);
        let mut bytes = Vec::new();
        let mut sent = Vec::new();
        for k in 0..2000 {
            let f = encode_frame([TYPE_ACCEL, TYPE_GYRO, TYPE_ANGLE][k % 3], [k as i16, -(k as i16), 7, 2500]);
            bytes.extend_from_slice(&f);
            sent.push(decode_frame(&f, TempScale::Mpu6050).unwrap());
            for _ in 0..rng.below(12) {
                bytes.push(if rng.below(3) == 0 { HEADER } else { rng.byte() });
            }
        }
        let mut p = FrameParser::new();
        let out = parse_all(&mut p, &bytes);
        let (_, ref_stats, _) = reference_scan(&bytes);
        assert_eq!(*p.stats(), ref_stats);
        let recovered = sent.iter().filter(|f| out.contains(f)).count() as u64;
        // A frame can only be lost to a false header that passed its checksum.
        let false_passes = p.stats().unknown_type + (p.stats().frames_ok - recovered);
        assert!(2000 - recovered <= false_passes, "{recovered} recovered, {false_passes} false passes");
        assert!(recovered >= 1980, "only {recovered} of 2000 frames recovered");
        assert!(p.stats().bad_checksum > 500, "the garbage held false headers: {}", p.stats().bad_checksum);
        assert_eq!(accounted(&p), bytes.len() as u64);
    }

    // -- pairer --

    fn acc_frame(x: f32) -> Frame {
        Frame::Accel { acc_m_s2: [x, 0.0, 9.8], temp_c: 25.0 }
    }
    fn gyro_frame(x: f32) -> Frame {
        Frame::Gyro { gyro_rad_s: [x, 0.0, 0.0], temp_c: 25.0 }
    }
    fn angle_frame() -> Frame {
        Frame::Angle { deg: [1.0, 2.0, 3.0], temp_c: 25.0 }
    }

    #[test]
    fn pairer_emits_one_sample_per_accel_gyro_pair() {
        let mut pr = SamplePairer::new(PairerConfig { flags: 1, ..Default::default() });
        let mut out = Vec::new();
        for k in 0..10u64 {
            let t = 1_000_000_000 + k * 10_000_000;
            assert!(pr.push(&acc_frame(k as f32), t).is_none());
            out.extend(pr.push(&gyro_frame(-(k as f32)), t + 1_000_000));
            assert!(pr.push(&angle_frame(), t + 2_000_000).is_none());
        }
        assert_eq!(out.len(), 10);
        for (k, s) in out.iter().enumerate() {
            assert_eq!(s.seq, k as u64);
            assert_eq!(s.t_ns, 1_000_000_000 + k as u64 * 10_000_000, "time of the accelerometer frame");
            assert_eq!(s.acc[0], k as f32);
            assert_eq!(s.gyro[0], -(k as f32));
            assert_eq!(s.flags, 1);
        }
        assert_eq!(*pr.stats(), PairerStats { samples: 10, unpaired: 0, cycles: 10, angle_frames: 10 });
        assert_eq!(pr.last_angle_deg(), Some([1.0, 2.0, 3.0]));
    }

    #[test]
    fn pairer_without_angle_frames() {
        let mut pr = SamplePairer::new(PairerConfig::default());
        let mut n = 0;
        for k in 0..5u64 {
            pr.push(&acc_frame(0.0), k * 10_000_000);
            n += pr.push(&gyro_frame(0.0), k * 10_000_000).is_some() as u64;
        }
        assert_eq!(n, 5);
        assert_eq!(pr.stats().unpaired, 0);
    }

    #[test]
    fn pairer_counts_unpaired_frames_and_leaves_seq_gaps() {
        let mut pr = SamplePairer::new(PairerConfig::default());
        let ms = 1_000_000u64;
        let mut out = Vec::new();
        // cycle 0: complete
        pr.push(&acc_frame(0.0), 0);
        out.extend(pr.push(&gyro_frame(0.0), 0));
        pr.push(&angle_frame(), 0);
        // cycle 1: accelerometer frame lost -> the gyroscope frame is unpaired
        out.extend(pr.push(&gyro_frame(1.0), 10 * ms));
        pr.push(&angle_frame(), 10 * ms);
        // cycle 2: gyroscope frame lost -> the accelerometer frame is unpaired (at cycle 3)
        pr.push(&acc_frame(2.0), 20 * ms);
        pr.push(&angle_frame(), 20 * ms);
        // cycle 3: complete
        pr.push(&acc_frame(3.0), 30 * ms);
        out.extend(pr.push(&gyro_frame(3.0), 30 * ms));
        // cycle 4: angle lost; cycle 5: two accelerometer frames (cycles 5, 6), the latest is paired
        pr.push(&acc_frame(4.0), 40 * ms);
        out.extend(pr.push(&gyro_frame(4.0), 40 * ms));
        pr.push(&acc_frame(5.0), 50 * ms);
        pr.push(&acc_frame(6.0), 60 * ms);
        out.extend(pr.push(&gyro_frame(6.0), 60 * ms));
        let seqs: Vec<u64> = out.iter().map(|s| s.seq).collect();
        assert_eq!(seqs, vec![0, 3, 4, 6]);
        let acc: Vec<f32> = out.iter().map(|s| s.acc[0]).collect();
        assert_eq!(acc, vec![0.0, 3.0, 4.0, 6.0]);
        assert!(out.iter().all(|s| s.acc[0] == s.gyro[0]), "never pairs frames of different cycles");
        assert_eq!(*pr.stats(), PairerStats { samples: 4, unpaired: 3, cycles: 7, angle_frames: 3 });
    }

    #[test]
    fn pairer_does_not_pair_across_a_long_silence() {
        // Accelerometer frame of one cycle, then (after losing everything in
        // between) the gyroscope frame of a later cycle: the order looks fine
        // but the silence splits them.
        let mut pr = SamplePairer::new(PairerConfig { max_frame_gap_ns: 50_000_000, flags: 0 });
        pr.push(&acc_frame(0.0), 0);
        assert!(pr.push(&gyro_frame(9.0), 200_000_000).is_none());
        assert_eq!(pr.stats().unpaired, 2);
        assert_eq!(pr.stats().cycles, 2);
    }

    // -- jitter filter --

    #[test]
    fn jitter_filter_is_monotonic_and_converges() {
        let mut rng = Xorshift(7);
        let period = 10_010_000.0; // the device runs 0.1 % slow of nominal 100 Hz
        let t0 = 1_700_000_000_000_000_000u64; // wall-clock epoch: f64 alone would lose ns
        let mut f = JitterFilter::new(JitterConfig::for_rate_hz(100.0));
        let mut prev = 0u64;
        let mut out_300 = 0u64;
        let (mut se, mut se_raw, mut n) = (0.0, 0.0, 0);
        let mean_lat = 2.5e6;
        for k in 0..3000u64 {
            let truth = k as f64 * period;
            let lat = 0.5e6 + 4.0e6 * rng.unit(); // 0.5..4.5 ms transfer latency
            let arrival = t0 + (truth + lat) as u64;
            let out = f.push(arrival, k);
            assert!(out > prev || k == 0, "went backwards at {k}");
            prev = out;
            if k == 300 {
                out_300 = out;
            }
            if k >= 300 {
                let e = (out - t0) as f64 - truth - mean_lat;
                se += e * e;
                se_raw += (lat - mean_lat).powi(2);
                n += 1;
            }
        }
        let rms = (se / n as f64).sqrt();
        let rms_raw = (se_raw / n as f64).sqrt();
        assert!(rms < 0.35 * rms_raw, "rms {rms:.0} ns vs raw {rms_raw:.0} ns");
        // The mean output period is the device's, and the instantaneous estimate is close.
        let mean_dt = (prev - out_300) as f64 / (2999 - 300) as f64;
        // (end points each off by ~0.3 ms over 2700 periods: ~160 ns of noise here)
        assert!((mean_dt - period).abs() < 600.0, "mean output period {mean_dt}");
        assert!((f.period_ns() - period).abs() < 0.002 * period, "period {}", f.period_ns());
        assert_eq!(f.resets(), 0);
    }

    #[test]
    fn jitter_filter_steps_over_missing_samples_and_resets_on_gaps() {
        let mut f = JitterFilter::new(JitterConfig::for_rate_hz(100.0));
        let p = 10_000_000u64;
        for k in 0..100 {
            assert_eq!(f.push(k * p, k), k * p, "no jitter: output = arrival");
        }
        // 5 samples lost (seq says so): no reset, still exact.
        assert_eq!(f.push(105 * p, 105), 105 * p);
        assert_eq!(f.resets(), 0);
        // A 1 s silence with consecutive seq numbers: a real gap, restart at the arrival.
        assert_eq!(f.push(206 * p, 106), 206 * p);
        assert_eq!(f.resets(), 1);
        assert_eq!(f.push(207 * p, 107), 207 * p);
        // The host clock steps back by 1 s: the output still advances.
        let before = f.push(208 * p, 108);
        let after = f.push(109 * p, 109);
        assert!(after > before);
        assert_eq!(f.resets(), 2);
        // A burst of arrivals at the same instant: strictly increasing outputs.
        let mut last = after;
        for k in 110..120 {
            let out = f.push(after + p, k);
            assert!(out > last);
            last = out;
        }
    }
}
