//! Source `serial`: a WitMotion BWT61CL on a serial port.
//!
//! - **Port**: opened with the `serialport` crate (termios raw mode, 8N1, no
//!   flow control, exclusive: `TIOCEXCL` plus `flock`), 100 ms read timeout.
//!   Bytes already waiting in the kernel buffer when the port is opened are
//!   discarded: nobody knows when they arrived.
//! - **Baud**: the configured one, or with `baud = 0` a probe: 115200, then
//!   9600; a rate is taken when a [`FrameParser`] finds at least
//!   [`PROBE_FRAMES`] valid frames within [`PROBE_TIME`]. The probe's bytes are
//!   not published (a few samples at every connection).
//! - **Samples**: bytes go through the [`FrameParser`] (resynchronisation,
//!   checksums), the [`Quarantine`] (a frame with discarded bytes right before
//!   or after it is dropped: see there) and the [`SamplePairer`]
//!   (accelerometer + gyroscope frame of one output cycle → one [`ImuSample`]).
//!   Each read is stamped with the host's `CLOCK_MONOTONIC` when it returns (so `t_ns` is comparable across node
//!   restarts, unlike a clock that starts with the process), and the
//!   [`JitterFilter`] smooths those arrival times on the device's sample
//!   clock. Outputs are strictly increasing.
//! - **Rate**: the filter starts at the BWT61CL's default 100 Hz. On every
//!   connection the cycle rate is measured (from 0.5 s to 2.5 s after the
//!   connection started, so a burst of buffered data does not bias it); when
//!   it is more than 5 % off, the filter restarts at the measured rate
//!   (snapped to the device's standard rates when within 5 % of one).
//! - **Sequence numbers** are the pairer's cycle numbers, and one parser and
//!   one pairer live for the whole process, so `seq` keeps increasing across
//!   reconnects. A cycle whose frames were corrupted leaves a gap in `seq`; the
//!   time the device was away does not (nobody counted the cycles that were
//!   never received): it shows as a gap in `t_ns`, which the preprocessor
//!   treats as a new segment.
//! - **Disconnects**: a read error other than a timeout (a hang-up, `EIO` when
//!   a USB adapter is unplugged), or [`MAX_ZERO_READS`] empty reads in a row,
//!   ends the connection: one line names the port and the error, the port is
//!   closed and reopened with exponential backoff (100 ms doubling to 2 s),
//!   forever, re-probing the baud rate when it is 0.
//! - **Stopping**: termination (SIGINT/SIGTERM) is checked on every loop
//!   iteration (at least every 100 ms); the node then exits 0.
//! - **Counters** are logged every [`REPORT_EVERY`] and at exit, as
//!   `key=value` pairs.
//!
//! Per read, the work is allocation-free: one fixed buffer, the parser, the
//! pairer and the filter are plain values, and iceoryx2 copies the sample into
//! shared memory. (A read that times out allocates inside `serialport` for its
//! error value; that happens only while no data flows.)

use std::io::{ErrorKind, Read};
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Result;
use mountnet_core::message::ImuSample;
use mountnet_core::witmotion::{Frame, FrameParser, JitterConfig, JitterFilter, PairerConfig, SamplePairer};
use mountnet_runtime::bus::{open_node, BusPublisher, Node, IMU_RAW, SUBSCRIBER_POLL};
use serialport::{ClearBuffer, SerialPort, TTYPort};

/// Baud rates tried, in order, when the config says 0.
pub const PROBE_BAUDS: [u32; 2] = [115_200, 9_600];
/// Valid frames that accept a baud rate.
pub const PROBE_FRAMES: u64 = 3;
/// How long each baud rate is listened to.
pub const PROBE_TIME: Duration = Duration::from_millis(1500);
/// Read timeout: the longest the loop goes without looking at termination.
pub const READ_TIMEOUT: Duration = Duration::from_millis(100);
/// Empty reads in a row that count as the device gone.
pub const MAX_ZERO_READS: u32 = 3;
/// First reconnect delay; it doubles up to [`BACKOFF_MAX`].
pub const BACKOFF_START: Duration = Duration::from_millis(100);
/// Longest reconnect delay.
pub const BACKOFF_MAX: Duration = Duration::from_secs(2);
/// Counter log period.
pub const REPORT_EVERY: Duration = Duration::from_secs(5);
/// The BWT61CL's factory output rate, Hz.
pub const DEFAULT_RATE_HZ: f64 = 100.0;
/// Output rates the device can be set to, Hz.
const STANDARD_RATES_HZ: [f64; 12] = [0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 125.0, 200.0];
/// Rate measurement: skip this long after a connection starts...
const RATE_SKIP_NS: u64 = 500_000_000;
/// ...then measure over this long.
const RATE_SPAN_NS: u64 = 2_000_000_000;

/// Host monotonic clock (`CLOCK_MONOTONIC`), nanoseconds.
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Exponential backoff: 100 ms, 200 ms, … 2 s, 2 s, …
#[derive(Clone, Copy, Debug)]
pub struct Backoff {
    next: Duration,
}

impl Default for Backoff {
    fn default() -> Self {
        Backoff { next: BACKOFF_START }
    }
}

impl Backoff {
    /// The delay before the next attempt (and double the one after it).
    pub fn next_delay(&mut self) -> Duration {
        let d = self.next;
        self.next = (self.next * 2).min(BACKOFF_MAX);
        d
    }
}

/// The device's standard rate within 5 % of `measured_hz`, else `measured_hz`.
pub fn snap_rate(measured_hz: f64) -> f64 {
    STANDARD_RATES_HZ.iter().copied().find(|r| (measured_hz / r - 1.0).abs() <= 0.05).unwrap_or(measured_hz)
}

/// Drops frames that touch discarded bytes.
///
/// The 8-bit checksum lets 1 in 256 random candidates through: inside a burst
/// of line noise, a false header (0x55) followed by a known type byte becomes
/// a "valid" frame with arbitrary values now and then (a 13 g accelerometer
/// spike, which moves the classical estimate by over 100°). Such a frame
/// almost always has garbage on at least one side: the rest of the burst, or
/// the remains of the real frame it overlapped. A real frame between two
/// clean neighbours never does. So every frame is held until the next one
/// completes, and passed on only when no byte was discarded between it and
/// either neighbour. The cost is the real frame on each edge of a burst (one
/// or two samples per burst); a false frame passes only when it is exactly
/// 11 bytes with real frames on both sides, i.e. indistinguishable from a
/// real one. Arrival times travel with the frames, so the hold (one frame
/// period, ~3 ms at 100 Hz) adds latency but no timing error.
#[derive(Clone, Debug, Default)]
pub struct Quarantine {
    /// The frame waiting for its successor, its arrival time, and whether
    /// bytes were discarded right before it.
    held: Option<(Frame, u64, bool)>,
    /// The parser's `garbage_bytes` when the last frame completed.
    garbage_mark: u64,
    /// Frames dropped.
    pub suspect: u64,
}

impl Quarantine {
    /// A new stream starts (the port was reopened): forget the held frame;
    /// `garbage_bytes` is the parser's counter now.
    pub fn restart(&mut self, garbage_bytes: u64) {
        self.held = None;
        self.garbage_mark = garbage_bytes;
    }

    /// The parser completed `frame` (arrived at `arrival`), its `garbage_bytes`
    /// counter now `garbage_bytes`. Returns the previous frame if it is clean.
    pub fn push(&mut self, frame: Frame, arrival: u64, garbage_bytes: u64) -> Option<(Frame, u64)> {
        let dirty_between = garbage_bytes > self.garbage_mark;
        self.garbage_mark = garbage_bytes;
        let out = match self.held.take() {
            Some((f, t, dirty_before)) if !dirty_before && !dirty_between => Some((f, t)),
            Some(_) => {
                self.suspect += 1;
                None
            }
            None => None,
        };
        self.held = Some((frame, arrival, dirty_between));
        out
    }
}

/// Host arrival time → sample time: the jitter filter, its rate, and a
/// strictly-increasing guard over everything (filter restarts included).
struct Stamper {
    filter: JitterFilter,
    rate_hz: f64,
    last_out: u64,
    resets_before: u64,
    /// Rate measurement of the current connection: start of the connection,
    /// then (arrival, seq) at the start of the span; `done` once measured.
    conn_start_ns: u64,
    span_start: Option<(u64, u64)>,
    measured: bool,
}

impl Stamper {
    fn new() -> Self {
        Stamper {
            filter: JitterFilter::new(JitterConfig::for_rate_hz(DEFAULT_RATE_HZ)),
            rate_hz: DEFAULT_RATE_HZ,
            last_out: 0,
            resets_before: 0,
            conn_start_ns: 0,
            span_start: None,
            measured: false,
        }
    }

    fn new_connection(&mut self, t_ns: u64) {
        self.conn_start_ns = t_ns;
        self.span_start = None;
        self.measured = false;
    }

    /// Times the filter restarted at an arrival (gaps, clock steps), all filters.
    fn resets(&self) -> u64 {
        self.resets_before + self.filter.resets()
    }

    /// The sample time for a sample that arrived at `arrival` with cycle `seq`.
    /// Returns the time, and `Some((measured, nominal))` when this sample
    /// finished the rate measurement.
    fn stamp(&mut self, arrival: u64, seq: u64) -> (u64, Option<(f64, f64)>) {
        let mut measured = None;
        if !self.measured && arrival >= self.conn_start_ns + RATE_SKIP_NS {
            match self.span_start {
                None => self.span_start = Some((arrival, seq)),
                Some((t0, s0)) if arrival >= t0 + RATE_SPAN_NS && seq > s0 => {
                    self.measured = true;
                    let hz = (seq - s0) as f64 * 1e9 / (arrival - t0) as f64;
                    let nominal = snap_rate(hz);
                    if (nominal / self.rate_hz - 1.0).abs() > 0.05 {
                        self.resets_before += self.filter.resets();
                        self.filter = JitterFilter::new(JitterConfig::for_rate_hz(nominal));
                        self.rate_hz = nominal;
                    }
                    measured = Some((hz, nominal));
                }
                Some(_) => {}
            }
        }
        let t = self.filter.push(arrival, seq).max(self.last_out + 1);
        self.last_out = t;
        (t, measured)
    }
}

/// Why a connection ended.
enum End {
    /// SIGINT/SIGTERM: stop.
    Terminated,
    /// The device went away (or never spoke, with probing); the message says why.
    Lost(String),
}

/// The serial source: one parser, pairer and stamper for the whole process.
struct Source<'a> {
    node: &'a Node,
    publ: &'a BusPublisher<ImuSample>,
    port_name: String,
    config_baud: u32,
    baud: u32,
    parser: FrameParser,
    quarantine: Quarantine,
    pairer: SamplePairer,
    stamper: Stamper,
    published: u64,
    disconnects: u64,
    connections: u64,
    /// Probes in a row that found no frames (their lines are logged at the first and every 12th).
    probe_failures: u64,
    last_report: Instant,
    last_data: Instant,
    connected: bool,
    buf: [u8; 512],
}

impl<'a> Source<'a> {
    fn counters(&self) -> String {
        let p = self.parser.stats();
        let q = self.pairer.stats();
        format!(
            "frames_ok={} bad_checksum={} garbage_bytes={} unknown_type={} suspect_frames={} unpaired={} samples={} published={} disconnects={} jitter_resets={} bytes={}",
            p.frames_ok,
            p.bad_checksum,
            p.garbage_bytes,
            p.unknown_type,
            self.quarantine.suspect,
            q.unpaired,
            q.samples,
            self.published,
            self.disconnects,
            self.stamper.resets(),
            p.bytes
        )
    }

    fn report_if_due(&mut self) {
        if self.last_report.elapsed() < REPORT_EVERY {
            return;
        }
        self.last_report = Instant::now();
        let state = if !self.connected {
            "disconnected".to_string()
        } else if self.last_data.elapsed() >= REPORT_EVERY {
            format!("connected at {} baud, no data for {:.0} s", self.baud, self.last_data.elapsed().as_secs_f64())
        } else {
            format!("{} baud, {} Hz", self.baud, self.stamper.rate_hz)
        };
        eprintln!("acquire: {}: {state}: {}", self.port_name, self.counters());
    }

    fn terminated(&self) -> bool {
        self.node.wait(Duration::ZERO).is_err()
    }

    /// Open the port (at the configured baud, or the first one probed).
    fn open(&self) -> std::result::Result<TTYPort, String> {
        let baud = if self.config_baud == 0 { PROBE_BAUDS[0] } else { self.config_baud };
        let port = serialport::new(self.port_name.as_str(), baud).timeout(READ_TIMEOUT).open_native().map_err(|e| e.to_string())?;
        port.clear(ClearBuffer::Input).map_err(|e| e.to_string())?;
        Ok(port)
    }

    /// Find the baud rate: the first of [`PROBE_BAUDS`] at which frames parse.
    fn probe(&mut self, port: &mut TTYPort) -> std::result::Result<u32, End> {
        for &baud in &PROBE_BAUDS {
            port.set_baud_rate(baud).map_err(|e| End::Lost(format!("cannot set {baud} baud: {e}")))?;
            port.clear(ClearBuffer::Input).map_err(|e| End::Lost(e.to_string()))?;
            let mut p = FrameParser::new();
            let start = Instant::now();
            while start.elapsed() < PROBE_TIME {
                if self.terminated() {
                    return Err(End::Terminated);
                }
                match port.read(&mut self.buf) {
                    Ok(n) => p.push_slice(&self.buf[..n], |_| {}),
                    Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::Interrupted | ErrorKind::WouldBlock) => {}
                    Err(e) => return Err(End::Lost(e.to_string())),
                }
                if p.stats().frames_ok >= PROBE_FRAMES {
                    self.probe_failures = 0;
                    eprintln!(
                        "acquire: {}: {baud} baud ({} valid frames in {:.2} s)",
                        self.port_name,
                        p.stats().frames_ok,
                        start.elapsed().as_secs_f64()
                    );
                    return Ok(baud);
                }
            }
            let s = p.stats();
            if self.probe_failures % 12 == 0 {
                eprintln!(
                "acquire: {}: no WitMotion frames at {baud} baud ({} bytes, {} valid frames, {} bad checksums in {:.1} s)",
                self.port_name,
                s.bytes,
                s.frames_ok,
                s.bad_checksum,
                PROBE_TIME.as_secs_f64()
                );
            }
        }
        self.probe_failures += 1;
        Err(End::Lost(format!("no WitMotion frames at any of {PROBE_BAUDS:?} baud (probe {} in a row)", self.probe_failures)))
    }

    /// One connection: probe if needed, then read until the device goes away
    /// or the node is stopped.
    fn session(&mut self, port: &mut TTYPort) -> std::result::Result<End, anyhow::Error> {
        self.baud = if self.config_baud == 0 {
            match self.probe(port) {
                Ok(b) => b,
                Err(end) => return Ok(end),
            }
        } else {
            self.config_baud
        };
        self.parser.reset();
        self.quarantine.restart(self.parser.stats().garbage_bytes);
        self.stamper.new_connection(now_ns());
        self.last_data = Instant::now();
        let mut zero_reads = 0u32;
        loop {
            if self.terminated() {
                return Ok(End::Terminated);
            }
            self.report_if_due();
            let n = match port.read(&mut self.buf) {
                Ok(0) => {
                    zero_reads += 1;
                    if zero_reads >= MAX_ZERO_READS {
                        return Ok(End::Lost("end of file (empty reads)".into()));
                    }
                    continue;
                }
                Ok(n) => n,
                Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::Interrupted | ErrorKind::WouldBlock) => continue,
                Err(e) => return Ok(End::Lost(e.to_string())),
            };
            zero_reads = 0;
            let arrival = now_ns();
            self.last_data = Instant::now();
            for i in 0..n {
                let Some(frame) = self.parser.push(self.buf[i]) else { continue };
                let Some((frame, t_frame)) = self.quarantine.push(frame, arrival, self.parser.stats().garbage_bytes) else { continue };
                let Some(mut s) = self.pairer.push(&frame, t_frame) else { continue };
                let (t, measured) = self.stamper.stamp(s.t_ns, s.seq);
                if let Some((hz, nominal)) = measured {
                    eprintln!("acquire: {}: output rate {nominal} Hz (measured {hz:.2} Hz)", self.port_name);
                }
                s.t_ns = t;
                self.publ.send(&s)?;
                self.published += 1;
            }
        }
    }

    /// Connect, read, reconnect with backoff, until terminated.
    fn run(&mut self) -> Result<()> {
        let mut backoff = Backoff::default();
        let mut lost_at: Option<Instant> = None;
        let mut attempts = 0u64;
        let mut last_open_error = String::new();
        let mut last_open_error_log = Instant::now();
        loop {
            if self.terminated() {
                return Ok(());
            }
            self.report_if_due();
            attempts += 1;
            match self.open() {
                Ok(mut port) => {
                    self.connections += 1;
                    self.connected = true;
                    let how = if self.config_baud == 0 { "probing 115200, 9600 baud".to_string() } else { format!("{} baud", self.config_baud) };
                    let verb = if self.connections > 1 { "reconnected" } else { "opened" };
                    match lost_at.take() {
                        Some(t) => eprintln!("acquire: {}: {verb} after {:.1} s ({attempts} attempt(s)); {how}", self.port_name, t.elapsed().as_secs_f64()),
                        None => eprintln!("acquire: {}: {verb}; {how}", self.port_name),
                    }
                    attempts = 0;
                    last_open_error.clear();
                    let published_before = self.published;
                    let end = self.session(&mut port)?;
                    drop(port);
                    self.connected = false;
                    match end {
                        End::Terminated => return Ok(()),
                        End::Lost(e) => {
                            if self.published > published_before {
                                backoff = Backoff::default();
                                self.disconnects += 1;
                                eprintln!("acquire: {}: device lost: {e}; port closed, reconnecting (disconnect {})", self.port_name, self.disconnects);
                            } else if self.probe_failures <= 1 || self.probe_failures % 12 == 0 {
                                eprintln!("acquire: {}: {e}; port closed, retrying", self.port_name);
                            }
                            lost_at = Some(Instant::now());
                        }
                    }
                }
                Err(e) => {
                    // One line per new error, then a reminder every 30 s.
                    if e != last_open_error || last_open_error_log.elapsed() > Duration::from_secs(30) {
                        eprintln!("acquire: {}: cannot open: {e}; retrying with backoff up to {} s", self.port_name, BACKOFF_MAX.as_secs());
                        last_open_error = e;
                        last_open_error_log = Instant::now();
                    }
                    lost_at.get_or_insert_with(Instant::now);
                }
            }
            if self.node.wait(backoff.next_delay()).is_err() {
                return Ok(());
            }
        }
    }
}

/// Wait until `n` subscribers are connected (plus one subscriber poll period,
/// see [`BusPublisher::wait_for_subscribers`]). `false` when terminated first.
fn wait_for_subscribers(node: &Node, publ: &BusPublisher<ImuSample>, n: usize) -> bool {
    if n == 0 {
        return true;
    }
    if publ.subscribers() < n {
        eprintln!("acquire: waiting for {n} subscriber(s) on {IMU_RAW}");
    }
    while publ.subscribers() < n {
        if node.wait(Duration::from_millis(10)).is_err() {
            return false;
        }
    }
    node.wait(SUBSCRIBER_POLL + Duration::from_millis(100)).is_ok()
}

/// Read the WitMotion device on `port` and publish on `mountnet/imu/raw` until terminated.
pub fn run(port: &Path, baud: u32, wait_subscribers: usize) -> Result<()> {
    let node = open_node("acquire")?;
    let publ = BusPublisher::<ImuSample>::new(&node, IMU_RAW)?;
    let port_name = port.to_string_lossy().into_owned();
    if !wait_for_subscribers(&node, &publ, wait_subscribers) {
        eprintln!("acquire: interrupted while waiting for subscribers");
        return Ok(());
    }
    let mut src = Source {
        node: &node,
        publ: &publ,
        port_name,
        config_baud: baud,
        baud,
        parser: FrameParser::new(),
        quarantine: Quarantine::default(),
        pairer: SamplePairer::new(PairerConfig::default()),
        stamper: Stamper::new(),
        published: 0,
        disconnects: 0,
        connections: 0,
        probe_failures: 0,
        last_report: Instant::now(),
        last_data: Instant::now(),
        connected: false,
        buf: [0; 512],
    };
    eprintln!("acquire: serial {} ({})", src.port_name, if baud == 0 { "baud: probe 115200, 9600".to_string() } else { format!("{baud} baud") });
    let result = src.run();
    eprintln!("acquire: stopping: serial {}: {} connection(s): {}", src.port_name, src.connections, src.counters());
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(bytes: &[u8]) -> (Vec<Frame>, Quarantine) {
        let mut p = FrameParser::new();
        let mut q = Quarantine::default();
        let mut out = Vec::new();
        for &b in bytes {
            if let Some(f) = p.push(b) {
                out.extend(q.push(f, 0, p.stats().garbage_bytes).map(|x| x.0));
            }
        }
        (out, q)
    }

    #[test]
    fn quarantine_drops_frames_next_to_garbage_only() {
        use mountnet_core::witmotion::{encode_frame, TYPE_ACCEL, TYPE_GYRO};
        let real = |k: i16| encode_frame(if k % 2 == 0 { TYPE_ACCEL } else { TYPE_GYRO }, [k, 0, 0, 0]);
        // Clean stream: everything but the last (held) frame comes out.
        let clean: Vec<u8> = (0..10).flat_map(real).collect();
        let (out, q) = frames(&clean);
        assert_eq!(out.len(), 9);
        assert_eq!(q.suspect, 0);
        // A false frame (valid checksum) inside a burst of garbage, between real frames 0..4 and 5..9.
        let mut b: Vec<u8> = (0..5).flat_map(real).collect();
        b.extend_from_slice(&[0x12, 0x34, 0x55, 0x00]);
        b.extend_from_slice(&encode_frame(TYPE_ACCEL, [9999, 9999, 9999, 0]));
        b.extend_from_slice(&[0x55, 0x99, 0x01]);
        b.extend((5..10).flat_map(real));
        let (out, q) = frames(&b);
        let xs: Vec<f32> = out.iter().map(|f| match f {
            Frame::Accel { acc_m_s2, .. } => acc_m_s2[0],
            Frame::Gyro { gyro_rad_s, .. } => gyro_rad_s[0],
            Frame::Angle { .. } => f32::NAN,
        }).collect();
        assert!(xs.iter().all(|&x| x < 1.0), "the false frame came through: {xs:?}");
        // Lost: real frame 4 (garbage after it), the false frame, real frame 5 (garbage before it).
        assert_eq!(q.suspect, 3);
        assert_eq!(out.len(), 10 - 2 - 1, "frames 0..=3 and 6..=8 (9 is held)");
    }

    #[test]
    fn backoff_doubles_to_two_seconds() {
        let mut b = Backoff::default();
        let ms: Vec<u128> = (0..8).map(|_| b.next_delay().as_millis()).collect();
        assert_eq!(ms, vec![100, 200, 400, 800, 1600, 2000, 2000, 2000]);
    }

    #[test]
    fn rates_snap_to_the_standard_ones() {
        assert_eq!(snap_rate(99.2), 100.0);
        assert_eq!(snap_rate(19.5), 20.0);
        assert_eq!(snap_rate(200.0), 200.0);
        assert_eq!(snap_rate(75.0), 75.0);
    }

    #[test]
    fn stamper_switches_to_the_measured_rate_and_stays_increasing() {
        // A 20 Hz device: the filter starts at 100 Hz and moves to 20 Hz after the measurement.
        let mut st = Stamper::new();
        let t0 = 5_000_000_000u64;
        st.new_connection(t0);
        let mut last = 0;
        let mut switched = None;
        for k in 0..200u64 {
            let arrival = t0 + k * 50_000_000 + (k % 3) * 1_000_000;
            let (t, m) = st.stamp(arrival, k);
            assert!(t > last);
            last = t;
            if let Some(m) = m {
                switched = Some((k, m));
            }
        }
        let (k, (hz, nominal)) = switched.expect("rate measured");
        assert_eq!(nominal, 20.0, "measured {hz}");
        assert!(k < 60, "measured after {k} samples");
        assert_eq!(st.rate_hz, 20.0);
        // At the right rate the output follows the arrivals closely.
        let (t, _) = st.stamp(t0 + 200 * 50_000_000, 200);
        assert!((t as i64 - (t0 + 200 * 50_000_000) as i64).abs() < 3_000_000);
    }

    #[test]
    fn stamper_keeps_100_hz() {
        let mut st = Stamper::new();
        st.new_connection(0);
        let mut m = None;
        for k in 0..400u64 {
            if let (_, Some(x)) = st.stamp(1_000_000 + k * 10_000_000, k) {
                m = Some(x);
            }
        }
        assert_eq!(m.map(|x| x.1), Some(100.0));
        assert_eq!(st.rate_hz, 100.0);
        assert_eq!(st.resets(), 0);
    }
}
