//! The `serial` source end to end, over a pseudo-terminal pair made by socat:
//! real WitMotion frames of a recorded KITTI drive, paced at 100 Hz real time,
//! with garbage bytes injected and the "device" unplugged and plugged back in.
//!
//! One test function (iceoryx2 service names are global on the machine), under
//! the machine-wide pipeline test lock `/tmp/mountnet-pipeline-test.lock`:
//!
//! 1. `mountnet-acquire` alone, with a subscriber in this process on
//!    `mountnet/imu/raw`: samples arrive, the counts match what was sent, the
//!    counters are logged, the disconnect is logged and recovered from.
//! 2. `mountnet run --json` (every node): the final live yaw is compared with
//!    the offline estimate of the same samples on an exact 10 ms grid.
//!
//! Needs `socat` (`apt-get install socat`) and the node binaries next to
//! `mountnet` (`cargo build --workspace`). Takes about 75 s.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use mountnet_core::message::ImuSample;
use mountnet_core::pipeline::{Pipeline, PipelineConfig};
use mountnet_core::witmotion::{encode_sample, FrameParser, PairerConfig, SamplePairer, FRAME_LEN, HEADER};
use mountnet_runtime::bus::{cleanup_dead_nodes, open_node, BusSubscriber, IMU_RAW};

/// Samples streamed: the first 30 s of the drive at 100 Hz.
const SAMPLES: usize = 3000;
/// Sample period of the stream.
const PERIOD: Duration = Duration::from_millis(10);
/// The "device" is unplugged when this sample is due (10 s in)...
const UNPLUG_AT: usize = 1000;
/// ...for this long.
const UNPLUGGED_FOR: Duration = Duration::from_secs(1);
/// Garbage: this many bytes after every this many frames.
const GARBAGE_LEN: usize = 50;
const GARBAGE_EVERY_FRAMES: u64 = 200;
/// Final live yaw vs offline, degrees.
const YAW_TOLERANCE_DEG: f64 = 2.0;

// ------------------------------------------------------------------ helpers --

/// The machine-wide pipeline test lock (the same file and flock as `tests/common`).
struct PipelineLock(#[allow(dead_code)] std::fs::File);

fn pipeline_lock() -> PipelineLock {
    let f = std::fs::OpenOptions::new().create(true).truncate(false).write(true).open("/tmp/mountnet-pipeline-test.lock").expect("open the lock file");
    let rc = unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX) };
    assert_eq!(rc, 0, "flock /tmp/mountnet-pipeline-test.lock failed");
    PipelineLock(f)
}

fn tmpdir(tag: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
    let d = std::env::temp_dir().join(format!("mountnet-{tag}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn terminate(c: &mut Child, grace: Duration) -> Option<std::process::ExitStatus> {
    if let Ok(Some(s)) = c.try_wait() {
        return Some(s);
    }
    unsafe {
        libc::kill(c.id() as i32, libc::SIGTERM);
    }
    let t = Instant::now();
    while t.elapsed() < grace {
        if let Ok(Some(s)) = c.try_wait() {
            return Some(s);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = c.kill();
    let _ = c.wait();
    None
}

/// Every child process of the test: killed on drop, so a failing test leaves none behind.
#[derive(Clone, Default)]
struct Kids {
    socat: Arc<Mutex<Option<Child>>>,
    others: Arc<Mutex<Vec<Child>>>,
    stop: Arc<AtomicBool>,
}

struct KidsGuard(Kids);

impl Drop for KidsGuard {
    fn drop(&mut self) {
        self.0.stop.store(true, Ordering::SeqCst);
        for c in self.0.others.lock().unwrap_or_else(|e| e.into_inner()).iter_mut() {
            terminate(c, Duration::from_secs(3));
        }
        if let Some(c) = self.0.socat.lock().unwrap_or_else(|e| e.into_inner()).as_mut() {
            terminate(c, Duration::from_secs(1));
        }
    }
}

/// A child's log lines, collected (and echoed, for `--nocapture`).
#[derive(Clone, Default)]
struct Log(Arc<Mutex<Vec<String>>>);

impl Log {
    fn follow(&self, pipe: impl std::io::Read + Send + 'static, tag: &'static str, echo: bool) -> std::thread::JoinHandle<()> {
        let lines = self.0.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(pipe).lines().map_while(|l| l.ok()) {
                if echo {
                    eprintln!("{tag} {line}");
                }
                lines.lock().unwrap().push(line);
            }
        })
    }
    fn lines(&self) -> Vec<String> {
        self.0.lock().unwrap().clone()
    }
    fn contains(&self, pat: &str) -> bool {
        self.0.lock().unwrap().iter().any(|l| l.contains(pat))
    }
    fn wait_for(&self, pat: &str, timeout: Duration) -> bool {
        let t = Instant::now();
        while t.elapsed() < timeout {
            if self.contains(pat) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        false
    }
}

/// `socat` with a pty pair: `dev` (the "serial device" the node opens) and `feed` (where frames are written).
struct Ptys {
    dev: PathBuf,
    feed: PathBuf,
}

impl Ptys {
    fn new(dir: &Path) -> Ptys {
        Ptys { dev: dir.join("dev"), feed: dir.join("feed") }
    }

    fn command(&self) -> String {
        format!("socat -d -d pty,raw,echo=0,link={} pty,raw,echo=0,link={}", self.dev.display(), self.feed.display())
    }

    /// Start socat (into `kids.socat`) and wait for both links.
    fn plug(&self, kids: &Kids) {
        let _ = std::fs::remove_file(&self.dev);
        let _ = std::fs::remove_file(&self.feed);
        let child = Command::new("socat")
            .args(["-d", "-d"])
            .arg(format!("pty,raw,echo=0,link={}", self.dev.display()))
            .arg(format!("pty,raw,echo=0,link={}", self.feed.display()))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("socat not found: apt-get install socat");
        let mut slot = kids.socat.lock().unwrap_or_else(|e| e.into_inner());
        *slot = Some(child);
        if kids.stop.load(Ordering::SeqCst) {
            // The test failed meanwhile and its guard already ran: leave nothing behind.
            terminate(slot.as_mut().unwrap(), Duration::from_secs(1));
            panic!("test stopped");
        }
        drop(slot);
        let t = Instant::now();
        while !(self.dev.exists() && self.feed.exists()) {
            assert!(t.elapsed() < Duration::from_secs(5), "socat made no links {} and {} within 5 s", self.dev.display(), self.feed.display());
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Stop socat (SIGTERM: it removes its links; the node sees a hang-up).
    fn unplug(&self, kids: &Kids) {
        if let Some(mut c) = kids.socat.lock().unwrap().take() {
            terminate(&mut c, Duration::from_secs(2));
        }
    }

    fn open_feed(&self) -> std::fs::File {
        std::fs::OpenOptions::new().write(true).custom_flags(libc::O_NOCTTY).open(&self.feed).unwrap_or_else(|e| panic!("{}: {e}", self.feed.display()))
    }
}

/// Deterministic xorshift64.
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
}

/// What the writer did.
#[derive(Debug, Default)]
struct Sent {
    /// Drive indices of the samples written.
    indices: Vec<usize>,
    /// The bytes written, per connection.
    bytes: Vec<Vec<u8>>,
    /// Frame times (nominal, ns) per connection, for the offline parse.
    frame_t: Vec<Vec<u64>>,
    garbage_injections: u64,
    /// How late each write was against its due time, ms (the "device" is only as steady as this thread).
    late_ms: Vec<f64>,
    unplugged_at: Option<Instant>,
    replugged_at: Option<Instant>,
    started_at: Option<Instant>,
    finished_at: Option<Instant>,
}

/// Write the samples as WitMotion frames at real time, with garbage, and one
/// unplug/replug; samples due while unplugged are never sent (as a device,
/// which keeps sampling, would lose them).
fn write_stream(ptys: &Ptys, kids: &Kids, samples: &[ImuSample]) -> Sent {
    let mut sent = Sent { bytes: vec![Vec::new()], frame_t: vec![Vec::new()], ..Default::default() };
    let mut rng = Xorshift(0x5eed_1234_abcd_0001);
    let mut feed = ptys.open_feed();
    let start = Instant::now();
    sent.started_at = Some(start);
    let mut frames = 0u64;
    let mut k = 0;
    while k < samples.len() {
        if kids.stop.load(Ordering::SeqCst) {
            break;
        }
        if k == UNPLUG_AT && sent.unplugged_at.is_none() {
            drop(feed);
            sent.unplugged_at = Some(Instant::now());
            ptys.unplug(kids);
            std::thread::sleep(UNPLUGGED_FOR);
            ptys.plug(kids);
            feed = ptys.open_feed();
            sent.replugged_at = Some(Instant::now());
            sent.bytes.push(Vec::new());
            sent.frame_t.push(Vec::new());
            // Skip what fell due while unplugged.
            let now = start.elapsed();
            while k < samples.len() && PERIOD * k as u32 <= now {
                k += 1;
            }
            continue;
        }
        let due = PERIOD * k as u32;
        let now = start.elapsed();
        if due > now {
            std::thread::sleep(due - now);
        }
        sent.late_ms.push((start.elapsed().as_secs_f64() - due.as_secs_f64()) * 1e3);
        let conn = sent.bytes.len() - 1;
        let mut out = Vec::with_capacity(3 * FRAME_LEN + GARBAGE_LEN);
        for f in encode_sample(&samples[k], 25.0) {
            out.extend_from_slice(&f);
            sent.frame_t[conn].push(k as u64 * PERIOD.as_nanos() as u64);
            frames += 1;
            if frames % GARBAGE_EVERY_FRAMES == 0 {
                for i in 0..GARBAGE_LEN {
                    let r = rng.next();
                    // Every fifth byte or so a false header, some followed by a known type.
                    out.push(if i % 5 == 0 { HEADER } else if i % 5 == 1 && r % 2 == 0 { 0x51 + (r % 3) as u8 } else { (r >> 8) as u8 });
                }
                sent.garbage_injections += 1;
            }
        }
        feed.write_all(&out).unwrap_or_else(|e| panic!("writing to {}: {e}", ptys.feed.display()));
        sent.bytes[conn].extend_from_slice(&out);
        sent.indices.push(k);
        k += 1;
    }
    sent.finished_at = Some(Instant::now());
    sent
}

/// "p50 / p99 / max (n over 30 ms)" of a list of milliseconds.
fn spread(ms: &[f64]) -> String {
    if ms.is_empty() {
        return "-".into();
    }
    let mut v = ms.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    format!("p50 {:.1} / p99 {:.1} / max {:.1} ms ({} over 30 ms)", q(0.5), q(0.99), q(1.0), v.iter().filter(|&&x| x > 30.0).count())
}

/// Offline parse of exactly what was written: (samples, frames ok, bad checksums, garbage bytes).
fn offline_parse(sent: &Sent) -> (u64, u64, u64, u64) {
    let mut p = FrameParser::new();
    let mut pr = SamplePairer::new(PairerConfig::default());
    for (bytes, times) in sent.bytes.iter().zip(&sent.frame_t) {
        p.reset();
        // Times matter to the pairer only across long silences: each parsed
        // frame gets the nominal time of the next frame written.
        let mut fi = 0usize;
        let mut t = 0;
        for &b in bytes {
            if let Some(f) = p.push(b) {
                t = times.get(fi).copied().unwrap_or(t);
                fi += 1;
                pr.push(&f, t);
            }
        }
    }
    let s = p.stats();
    (pr.stats().samples, s.frames_ok, s.bad_checksum, s.garbage_bytes)
}

/// A sample as it comes out of the WitMotion encoder and parser (quantised).
fn decode_roundtrip(s: &ImuSample) -> ImuSample {
    let mut p = FrameParser::new();
    let mut pr = SamplePairer::new(PairerConfig::default());
    let mut out = None;
    for f in encode_sample(s, 25.0) {
        p.push_slice(&f, |fr| {
            if let Some(x) = pr.push(&fr, 0) {
                out = Some(x);
            }
        });
    }
    ImuSample { t_ns: s.t_ns, seq: s.seq, ..out.expect("one sample per encoded sample") }
}

/// The drive index of each received sample, matched in order against the
/// quantised samples that were written (`None`: a sample that was never
/// written, i.e. made of corrupted bytes).
fn match_to_drive(received: &[ImuSample], decoded: &[ImuSample], sent: &[usize]) -> Vec<Option<usize>> {
    let mut j = 0;
    received
        .iter()
        .map(|s| {
            let hit = (j..sent.len().min(j + 500)).find(|&i| decoded[sent[i]].acc == s.acc && decoded[sent[i]].gyro == s.gyro)?;
            j = hit + 1;
            Some(sent[hit])
        })
        .collect()
}

/// Final smoothed yaw (degrees) of the offline chain over `samples`.
fn offline_final_yaw(samples: &[ImuSample]) -> Option<f64> {
    let mut p = Pipeline::new(&PipelineConfig::default()).unwrap();
    let est = p.run(samples);
    est.iter().rev().find(|e| e.yaw_rad.is_finite()).map(|e| mountnet_core::convention::wrap_deg((e.yaw_rad as f64).to_degrees()))
}

/// `key=value` counters from the node's exit line.
fn counter(line: &str, key: &str) -> u64 {
    let pat = format!("{key}=");
    let i = line.find(&pat).unwrap_or_else(|| panic!("no {key} in '{line}'"));
    line[i + pat.len()..].split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap()
}

fn bins() -> (PathBuf, PathBuf) {
    let mountnet = PathBuf::from(env!("CARGO_BIN_EXE_mountnet"));
    let dir = mountnet.parent().unwrap().to_path_buf();
    for n in ["acquire", "preprocess", "infer", "smooth"] {
        let b = dir.join(format!("mountnet-{n}"));
        assert!(b.exists(), "{} is missing: run `cargo build --workspace` before the tests", b.display());
    }
    (mountnet, dir.join("mountnet-acquire"))
}

// -------------------------------------------------------------------- test --

#[test]
fn serial_source_through_a_pty_with_garbage_and_an_unplug() {
    let _lock = pipeline_lock();
    let t_test = Instant::now();
    if Command::new("socat").arg("-V").stdout(Stdio::null()).stderr(Stdio::null()).status().is_err() {
        panic!("socat not found: apt-get install socat");
    }
    let (mountnet, acquire) = bins();
    let drive = mountnet_core::mcap_io::read_drive_mcap(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("recordings/kitti_2011_10_03_drive_0047.mcap")).unwrap();
    let samples: Vec<ImuSample> = drive.samples[..SAMPLES].to_vec();
    let on_grid = |idx: &[usize]| -> Vec<ImuSample> {
        idx.iter().map(|&k| ImuSample { t_ns: 1_000_000_000 + k as u64 * PERIOD.as_nanos() as u64, seq: k as u64, ..samples[k] }).collect()
    };
    let all: Vec<usize> = (0..SAMPLES).collect();
    let offline_all = offline_final_yaw(&on_grid(&all)).expect("offline estimate of the first 30 s");
    let kids = Kids::default();
    let _guard = KidsGuard(kids.clone());
    let dir = tmpdir("serial");
    let ptys = Ptys::new(&dir);
    let cfg = dir.join("pipeline.toml");
    std::fs::write(&cfg, format!("[source]\nkind = \"serial\"\nport = \"{}\"\nbaud = 0\n", ptys.dev.display())).unwrap();
    eprintln!("serial test: {}", ptys.command());

    // ---------------------------------------------------------- part 1 --
    eprintln!("serial test: part 1: mountnet-acquire alone");
    ptys.plug(&kids);
    let node = open_node("serialtest").unwrap();
    let sub = BusSubscriber::<ImuSample>::new(&node, IMU_RAW).unwrap();
    let mut child = Command::new(&acquire).arg("--config").arg(&cfg).stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let log = Log::default();
    let log_thread = log.follow(child.stderr.take().unwrap(), "[acquire]", true);
    kids.others.lock().unwrap().push(child);
    assert!(log.wait_for("opened", Duration::from_secs(15)), "acquire did not open {} within 15 s: {:?}", ptys.dev.display(), log.lines());
    let writer = {
        let (kids, samples) = (kids.clone(), samples.clone());
        let ptys = Ptys::new(&dir);
        std::thread::spawn(move || write_stream(&ptys, &kids, &samples))
    };
    let mut received: Vec<(Instant, ImuSample)> = Vec::with_capacity(SAMPLES);
    let mut done_at: Option<Instant> = None;
    loop {
        sub.wait_and_drain(Duration::from_millis(50), |s| {
            received.push((Instant::now(), *s));
            Ok(())
        })
        .unwrap();
        if done_at.is_none() && writer.is_finished() {
            done_at = Some(Instant::now());
        }
        if done_at.is_some_and(|t| t.elapsed() > Duration::from_secs(2)) {
            break;
        }
        assert!(t_test.elapsed() < Duration::from_secs(80), "part 1 took too long");
    }
    let sent = writer.join().unwrap();
    let status = {
        let mut others = kids.others.lock().unwrap();
        let mut c = others.pop().unwrap();
        terminate(&mut c, Duration::from_secs(5))
    };
    log_thread.join().unwrap();
    assert!(status.is_some_and(|s| s.success()), "acquire did not exit 0 on SIGTERM: {status:?}");
    drop(sub);
    drop(node);

    let (exp_samples, exp_frames, exp_bad, exp_garbage) = offline_parse(&sent);
    let decoded: Vec<ImuSample> = samples.iter().map(decode_roundtrip).collect();
    let lines = log.lines();
    let port = ptys.dev.display().to_string();
    let exit_line = lines.iter().rev().find(|l| l.contains("stopping: serial")).unwrap_or_else(|| panic!("no exit counters in {lines:?}")).clone();
    let lost = lines.iter().find(|l| l.contains(&port) && l.contains("device lost")).unwrap_or_else(|| panic!("the disconnect was not logged: {lines:?}"));
    assert!(lines.iter().any(|l| l.contains(&port) && l.contains("reconnected")), "the reconnect was not logged: {lines:?}");
    assert!(lines.iter().any(|l| l.contains("115200 baud (")), "the probed baud was not logged: {lines:?}");
    assert!(lines.iter().filter(|l| l.contains("frames_ok=")).count() >= 2, "no periodic counter lines: {lines:?}");
    let replugged = sent.replugged_at.unwrap();
    let dts: Vec<f64> = received.windows(2).map(|w| (w[1].1.t_ns - w[0].1.t_ns) as f64 * 1e-6).filter(|&d| d < 500.0).collect();
    eprintln!("serial test: part 1: writer lateness {}; sample spacing on the bus {}", spread(&sent.late_ms), spread(&dts));
    let after = received.iter().filter(|(t, _)| *t > replugged).count();
    let n = received.len() as u64;
    eprintln!(
        "serial test: part 1: written {} samples ({} frames after the parser offline, {} samples offline, {} bad checksums, {} garbage bytes offline, {} garbage injections); received {n} ({after} after the replug); disconnect: '{lost}'; exit: '{exit_line}'",
        sent.indices.len(),
        exp_frames,
        exp_samples,
        exp_bad,
        exp_garbage,
        sent.garbage_injections
    );
    assert_eq!(counter(&exit_line, "disconnects"), 1);
    let suspect = counter(&exit_line, "suspect_frames");
    assert_eq!(counter(&exit_line, "published"), n, "published vs received");
    assert!(counter(&exit_line, "bad_checksum") > 0 && counter(&exit_line, "garbage_bytes") >= sent.garbage_injections * GARBAGE_LEN as u64 / 2, "{exit_line}");
    // Losses: the probe's frames at each connection, the bytes in flight at the
    // unplug, what was written before the node reopened the port.
    // The quarantine drops the real frame on each edge of a garbage burst.
    assert!(suspect > 0, "{exit_line}");
    assert!(n <= exp_samples && n + 2 * sent.garbage_injections + 100 >= exp_samples, "received {n} of {exp_samples} parseable samples");
    let rx: Vec<ImuSample> = received.iter().map(|r| r.1).collect();
    let false1 = match_to_drive(&rx, &decoded, &sent.indices).iter().filter(|m| m.is_none()).count();
    assert_eq!(false1, 0, "{false1} samples on the bus were never written (made of garbage)");
    assert!(after >= 1700, "only {after} samples after the replug");
    for w in received.windows(2) {
        assert!(w[1].1.seq > w[0].1.seq, "seq not increasing: {:?} then {:?}", w[0].1, w[1].1);
        assert!(w[1].1.t_ns > w[0].1.t_ns, "t_ns not increasing");
    }

    // ---------------------------------------------------------- part 2 --
    eprintln!("serial test: part 2: mountnet run --json");
    ptys.unplug(&kids);
    ptys.plug(&kids);
    let node = open_node("serialtest").unwrap();
    let sub = BusSubscriber::<ImuSample>::new(&node, IMU_RAW).unwrap();
    let mut child = Command::new(&mountnet).arg("run").arg("--config").arg(&cfg).arg("--json").current_dir(env!("CARGO_MANIFEST_DIR")).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let out = Log::default();
    let err = Log::default();
    let out_thread = out.follow(child.stdout.take().unwrap(), "[run stdout]", false);
    let err_thread = err.follow(child.stderr.take().unwrap(), "", true);
    kids.others.lock().unwrap().push(child);
    assert!(err.wait_for("opened", Duration::from_secs(30)), "the pipeline's acquire did not open the port within 30 s: {:?}", err.lines());
    let writer = {
        let (kids, samples) = (kids.clone(), samples.clone());
        let ptys = Ptys::new(&dir);
        std::thread::spawn(move || write_stream(&ptys, &kids, &samples))
    };
    let mut live_in: Vec<ImuSample> = Vec::with_capacity(SAMPLES);
    let mut done_at: Option<Instant> = None;
    loop {
        sub.wait_and_drain(Duration::from_millis(50), |s| {
            live_in.push(*s);
            Ok(())
        })
        .unwrap();
        if done_at.is_none() && writer.is_finished() {
            done_at = Some(Instant::now());
        }
        if done_at.is_some_and(|t| t.elapsed() > Duration::from_secs(2)) {
            break;
        }
        assert!(t_test.elapsed() < Duration::from_secs(170), "part 2 took too long");
    }
    let sent2 = writer.join().unwrap();
    eprintln!("serial test: part 2: writer lateness {}", spread(&sent2.late_ms));
    let status = {
        let mut others = kids.others.lock().unwrap();
        let mut c = others.pop().unwrap();
        terminate(&mut c, Duration::from_secs(15))
    };
    out_thread.join().unwrap();
    err_thread.join().unwrap();
    ptys.unplug(&kids);
    assert!(status.is_some_and(|s| s.success()), "mountnet run did not exit 0 on SIGTERM: {status:?}");
    drop(sub);
    drop(node);
    let stale = cleanup_dead_nodes();

    let estimates: Vec<serde_json::Value> = out.lines().iter().filter_map(|l| serde_json::from_str(l).ok()).collect();
    assert!(estimates.len() >= 40, "only {} estimates: {:?}", estimates.len(), out.lines());
    let live = estimates.iter().rev().find_map(|e| e["yaw_deg"].as_f64()).expect("a live yaw estimate");
    let offline_sent = offline_final_yaw(&on_grid(&sent2.indices)).expect("offline estimate");
    let offline_recv = offline_final_yaw(&live_in);
    let matched = match_to_drive(&live_in, &decoded, &sent2.indices);
    let false2 = matched.iter().filter(|m| m.is_none()).count();
    let recv_idx: Vec<usize> = matched.iter().flatten().copied().collect();
    {
        // Diagnostics: which difference moves the estimate.
        let q_grid = |idx: &[usize]| -> Vec<ImuSample> { idx.iter().map(|&k| ImuSample { t_ns: 1_000_000_000 + k as u64 * 10_000_000, seq: k as u64, ..decoded[k] }).collect() };
        let f = |y: Option<f64>| y.map_or("-".into(), |y| format!("{y:.3}°"));
        eprintln!(
            "serial test: part 2 diagnostics: quantised, all sent, 10 ms grid: {}; quantised, received ({} matched), 10 ms grid: {}; quantised, received, live timestamps: {}",
            f(offline_final_yaw(&q_grid(&sent2.indices))),
            recv_idx.len(),
            f(offline_final_yaw(&q_grid(&recv_idx))),
            f(offline_recv)
        );
        let dump = dir.join("live_in.jsonl");
        let mut w = std::io::BufWriter::new(std::fs::File::create(&dump).unwrap());
        for (s, k) in live_in.iter().zip(&matched) {
            writeln!(w, "{}", serde_json::json!({"t_ns": s.t_ns, "seq": s.seq, "k": k, "acc": s.acc, "gyro": s.gyro})).unwrap();
        }
        eprintln!("serial test: bus samples of part 2 in {}", dump.display());
    }
    let elines = err.lines();
    let exit2 = elines.iter().rev().find(|l| l.contains("stopping: serial")).cloned().unwrap_or_default();
    eprintln!(
        "serial test: part 2: written {} samples, {} on the bus; {} estimates; final yaw live {live:.3}°, offline (same samples on a 10 ms grid) {offline_sent:.3}° (difference {:.3}°), offline (all {SAMPLES} samples) {offline_all:.3}°, offline (received samples, live timestamps) {}; stale iceoryx2 nodes {stale}; acquire exit: '{exit2}'; test time {:.1} s",
        sent2.indices.len(),
        live_in.len(),
        estimates.len(),
        live - offline_sent,
        offline_recv.map_or("-".into(), |y| format!("{y:.3}°")),
        t_test.elapsed().as_secs_f64()
    );
    assert!(elines.iter().any(|l| l.contains("device lost")) && elines.iter().any(|l| l.contains("reconnected")), "the pipeline's acquire did not log the disconnect and reconnect");
    assert_eq!(false2, 0, "{false2} samples on the bus were never written (made of garbage)");
    assert!((live - offline_sent).abs() <= YAW_TOLERANCE_DEG, "live {live:.3}° vs offline {offline_sent:.3}°");
    assert_eq!(stale, 0, "stale iceoryx2 nodes after the launcher exited");
    if std::env::var_os("MOUNTNET_KEEP_TMP").is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
}
