//! The recorder node (`mountnet-record`) on the real multi-process pipeline, and
//! `mountnet recover` on what a kill -9 leaves behind. The recordings are checked
//! with the independent Python `mcap` reader (tests/python/check_recording.py).
//!
//! The launcher starts `mountnet-record` when `[record]` is enabled (before the
//! source), restarts it after a crash and stops it with SIGTERM.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use mountnet_core::csv_reader::CsvOptions;
use mountnet_core::mcap_io::{read_drive, read_drive_mcap_report};

const DRIVE: &str = "recordings/kitti_2011_10_03_drive_0047.mcap";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The `mountnet` binary; every node binary must sit next to it (`cargo build --workspace`).
fn mountnet_bin() -> PathBuf {
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_mountnet"));
    let dir = bin.parent().unwrap();
    for n in ["acquire", "preprocess", "infer", "smooth", "record"] {
        let b = dir.join(format!("mountnet-{n}"));
        assert!(b.exists(), "{} is missing: run `cargo build --workspace` before the tests", b.display());
    }
    bin
}

/// iceoryx2 service names are global on the machine: one pipeline test at a time.
struct PipelineLock(#[allow(dead_code)] std::fs::File);

fn pipeline_lock() -> PipelineLock {
    use std::os::unix::io::AsRawFd;
    let f = std::fs::OpenOptions::new().create(true).truncate(false).write(true).open("/tmp/mountnet-pipeline-test.lock").unwrap();
    assert_eq!(unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX) }, 0, "flock failed");
    PipelineLock(f)
}

fn tmpdir(tag: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
    let d = std::env::temp_dir().join(format!("mountnet-record-{tag}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A pipeline config like config/pipeline.toml: replay of the bundled drive, every edge recorded.
fn config(dir: &Path, speed: f64) -> (PathBuf, PathBuf) {
    let out = dir.join("recording.mcap");
    let text = format!(
        "# test config\n[source]\nkind = \"replay\"\nfile = \"{}\"\nspeed = {speed}\n\n\
         [record]\nfile = \"{}\"\nimu_raw = true\nimu_level = true\nyaw_raw = true\nyaw_estimate = true\nhealth = true\n\n\
         [params]\nestimator = \"classical\"\n\n[params.smoother]\nn = 30\nweighted = false\n",
        root().join(DRIVE).display(),
        out.display()
    );
    let p = dir.join("pipeline.toml");
    std::fs::write(&p, text).unwrap();
    (p, out)
}

/// Kills the child on drop, so a failing test leaves no process behind.
struct ChildGuard(Option<Child>);

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
            std::thread::sleep(Duration::from_millis(300));
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A running process whose stderr lines are collected with their arrival times.
struct Proc {
    guard: ChildGuard,
    lines: mpsc::Receiver<(Instant, String)>,
    log: Vec<(Instant, String)>,
}

impl Proc {
    fn spawn(cmd: &mut Command) -> Proc {
        let mut c = cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
        let (tx, lines) = mpsc::channel();
        for pipe in [Box::new(c.stderr.take().unwrap()) as Box<dyn std::io::Read + Send>, Box::new(c.stdout.take().unwrap())] {
            let tx = tx.clone();
            std::thread::spawn(move || {
                for l in BufReader::new(pipe).lines().map_while(Result::ok) {
                    let _ = tx.send((Instant::now(), l));
                }
            });
        }
        Proc { guard: ChildGuard(Some(c)), lines, log: Vec::new() }
    }

    fn child(&mut self) -> &mut Child {
        self.guard.0.as_mut().unwrap()
    }

    fn pump(&mut self) {
        while let Ok(l) = self.lines.try_recv() {
            self.log.push(l);
        }
    }

    /// Wait for a line containing `what`; returns when it arrived.
    fn wait_for(&mut self, what: &str, timeout: Duration) -> Instant {
        let t = Instant::now();
        loop {
            self.pump();
            if let Some((at, _)) = self.log.iter().find(|(_, l)| l.contains(what)) {
                return *at;
            }
            if let Ok(Some(status)) = self.child().try_wait() {
                std::thread::sleep(Duration::from_millis(100));
                self.pump();
                panic!("exited ({status}) before printing {what:?}:\n{}", self.text());
            }
            assert!(t.elapsed() < timeout, "no {what:?} after {timeout:?}:\n{}", self.text());
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Wait for the exit (at most `timeout`), then take the remaining output.
    fn wait_exit(&mut self, timeout: Duration) -> std::process::ExitStatus {
        let t = Instant::now();
        let status = loop {
            if let Some(s) = self.child().try_wait().unwrap() {
                break s;
            }
            assert!(t.elapsed() < timeout, "still running after {timeout:?}:\n{}", self.text());
            std::thread::sleep(Duration::from_millis(20));
        };
        std::thread::sleep(Duration::from_millis(100));
        self.pump();
        self.guard.0 = None;
        status
    }

    fn text(&self) -> String {
        self.log.iter().map(|(_, l)| format!("{l}\n")).collect()
    }
}

/// The Python cross-check's JSON summary of a (finished) recording.
fn python_check(file: &Path) -> serde_json::Value {
    let hint = "the Python cross-check needs python3 with the mcap package: pip install mcap zstandard";
    let out = Command::new("python3")
        .arg(root().join("tests/python/check_recording.py"))
        .arg(file)
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3 ({e}); {hint}"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    match out.status.code() {
        Some(0) => {}
        Some(2) => panic!("python3 has no 'mcap' module; {hint}"),
        _ => panic!("check_recording.py failed on {} ({}): {}", file.display(), out.status, stderr.trim()),
    }
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("check_recording.py printed no JSON ({e})"))
}

fn count(v: &serde_json::Value, topic: &str) -> u64 {
    v["topics"][topic]["count"].as_u64().unwrap_or(0)
}

fn check_metadata(v: &serde_json::Value, cfg: &Path) {
    let p = &v["metadata"]["pipeline"];
    assert_eq!(p["config_toml"].as_str(), Some(std::fs::read_to_string(cfg).unwrap().as_str()), "pipeline.config_toml: {p}");
    let resolved: toml::Value = toml::from_str(p["resolved_toml"].as_str().expect("pipeline.resolved_toml")).unwrap();
    assert_eq!(resolved["record"]["imu_raw"].as_bool(), Some(true), "{resolved}");
    assert_eq!(resolved["params"]["estimator"].as_str(), Some("classical"), "{resolved}");
    let b = &v["metadata"]["build"];
    assert_eq!(b["mountnet_version"].as_str(), Some(env!("CARGO_PKG_VERSION")), "{b}");
    assert_eq!(b["model"].as_str(), Some("classical"), "{b}");
    assert_eq!(b["weights_fnv1a"].as_str(), Some("none (classical estimator has no weights)"), "{b}");
}

#[test]
fn recording_a_replay_keeps_every_message_of_every_edge() {
    let _lock = pipeline_lock();
    let dir = tmpdir("full");
    let (cfg, file) = config(&dir, 0.0);
    // The launcher hands its nodes a resolved copy of the config; this names the user's
    // file, whose text the recorder keeps (the launcher is to set it itself).
    let run = Command::new(mountnet_bin()).args(["run", "--json", "--speed", "0", "--config"]).arg(&cfg).env("MOUNTNET_CONFIG_SOURCE", &cfg).output().unwrap();
    let log = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(run.status.success(), "mountnet run failed:\n{log}");
    // The launcher started the recorder before the source and stopped it with SIGTERM
    // once the estimates had drained; it finished the file.
    let ready = log.find("[record] record: ready").unwrap_or_else(|| panic!("the recorder never got ready:\n{log}"));
    let source = log.find("[run] started acquire").unwrap_or_else(|| panic!("no acquire:\n{log}"));
    assert!(ready < source, "the recorder must be ready before the source starts:\n{log}");
    assert!(!log.contains("[run] record exited"), "the recorder crashed:\n{log}");
    let stop = log.lines().find(|l| l.contains("record: stopping")).unwrap_or_else(|| panic!("the recorder did not stop cleanly:\n{log}"));
    eprintln!("{stop}");
    assert!(stop.contains("finished") && stop.contains("0 missing by sequence"), "{stop}");

    let v = python_check(&file);
    assert_eq!(v["finished"], true, "SIGTERM must finish the file (summary + footer)");
    let want = [("/imu/raw", 8737), ("/imu/level", 1747), ("/yaw/raw", 174), ("/yaw/estimate", 174)];
    for (topic, n) in want {
        assert_eq!(count(&v, topic), n, "{topic}: {}", v["topics"]);
    }
    // Every node reports about once a second; at full speed the replay takes ~1 s.
    assert!(count(&v, "/health") >= 1, "no health reports: {}", v["topics"]);
    for (topic, info) in v["topics"].as_object().unwrap() {
        assert_eq!(info["schema_encoding"], "jsonschema", "{topic}");
        assert_eq!(info["message_encoding"], "json", "{topic}");
    }
    check_metadata(&v, &cfg);
    eprintln!("python: {} topics, validated with {}: {}", v["topics"].as_object().unwrap().len(), v["validated_with"], v["topics"]);

    // The recorded estimates are the ones the launcher printed (which equal `mountnet estimate`).
    let printed: Vec<serde_json::Value> = String::from_utf8(run.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let yaw = v["yaw_deg"].as_array().unwrap();
    assert_eq!(printed.len(), yaw.len(), "estimates printed vs recorded");
    for (i, (p, y)) in printed.iter().zip(yaw).enumerate() {
        assert_eq!(p["state"], v["state_name"][i], "state of step {i}");
        match (p["yaw_deg"].as_f64(), y.as_f64()) {
            (Some(a), Some(b)) => assert!((a - b).abs() <= 0.0005 + 1e-9, "step {i}: printed {a}, recorded {b}"),
            (None, None) => {}
            other => panic!("step {i}: printed vs recorded yaw {other:?}"),
        }
    }

    // The raw outputs carry the yaw-rate bias taken off their windows: the
    // last one is what the infer node's last log line names (learned on this
    // drive from the most common yaw rate), and it is 0 before it is learned.
    let bias = v["yaw_rate_bias"].as_array().unwrap();
    assert_eq!(bias.len(), 174);
    let line = log.lines().find(|l| l.contains("infer: yaw-rate bias ")).unwrap_or_else(|| panic!("the infer node named no bias:\n{log}"));
    let logged: f64 = line.split("yaw-rate bias ").nth(1).and_then(|r| r.split(' ').next()).and_then(|x| x.parse().ok()).unwrap_or_else(|| panic!("{line}"));
    let last = bias.last().and_then(|b| b.as_f64()).unwrap();
    assert!(logged != 0.0 && (last - logged).abs() <= 0.00005 + 1e-9, "last /yaw/raw yaw_rate_bias {last}, the infer node logged {line}");
    assert_eq!(bias[0].as_f64(), Some(0.0), "the first window cannot have learned a bias");

    // The recording is also a drive: its /imu/raw samples are the replayed ones.
    let original = read_drive(&root().join(DRIVE), &CsvOptions::default()).unwrap();
    let recorded = read_drive_mcap_report(&file).unwrap();
    assert!(recorded.truncated.is_none());
    assert_eq!(recorded.drive.samples.len(), original.samples.len());
    for (a, b) in recorded.drive.samples.iter().zip(&original.samples) {
        assert_eq!((a.t_ns, a.acc, a.gyro), (b.t_ns, b.acc, b.gyro));
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_recorder_killed_mid_run_leaves_a_recoverable_file() {
    let _lock = pipeline_lock();
    let dir = tmpdir("kill");
    let speed = 4.0;
    let (cfg, newest) = config(&dir, speed);
    let mut run = Proc::spawn(Command::new(mountnet_bin()).args(["run", "--config"]).arg(&cfg).env("MOUNTNET_CONFIG_SOURCE", &cfg));
    // The replay clock starts right after acquire prints this line (seen here a few ms late,
    // which only lowers the bound below).
    let started = run.wait_for("acquire: replaying", Duration::from_secs(30));
    let tag = "[run] started record (pid ";
    let line = run.log.iter().map(|(_, l)| l.clone()).find(|l| l.starts_with(tag)).unwrap_or_else(|| panic!("no recorder:\n{}", run.text()));
    let pid: i32 = line[tag.len()..].trim_end_matches(')').parse().unwrap();
    std::thread::sleep((started + Duration::from_secs(10)).saturating_duration_since(Instant::now()));
    let killed = Instant::now();
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);
    let run_status = run.wait_exit(Duration::from_secs(60));
    let log = run.text();
    assert!(run_status.success(), "mountnet run failed:\n{log}");
    let at_kill = killed.duration_since(started).as_secs_f64();
    eprintln!("killed the recorder {at_kill:.3} s into the replay");
    // The launcher restarted the recorder, which moved the killed file aside and recorded
    // the rest of the drive into a new one.
    assert!(log.contains("[run] record exited (signal: 9 (SIGKILL))"), "{log}");
    // The restarted recorder flushed its file to disk on its own thread, every
    // `record.sync_s` (2 s by default), through the ~11 s it recorded.
    let stop = log.lines().find(|l| l.contains("record: stopping")).unwrap_or_else(|| panic!("the restarted recorder did not stop cleanly:\n{log}"));
    eprintln!("{stop}");
    let synced: u64 = stop.split("synced to disk ").nth(1).and_then(|r| r.split(' ').next()).and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("no fsync tally: {stop}"));
    assert!(synced >= 2 && !stop.contains("failed"), "{stop}");
    let file = dir.join("recording.1.mcap");
    assert!(log.contains(&format!("moved the existing {} aside to {}", newest.display(), file.display())), "{log}");

    let bytes = std::fs::metadata(&file).unwrap().len();
    let out = dir.join("recovered.mcap");
    let r = Command::new(mountnet_bin()).arg("recover").arg(&file).arg("--out").arg(&out).output().unwrap();
    let report = String::from_utf8_lossy(&r.stdout).into_owned();
    assert!(r.status.success(), "mountnet recover failed: {}{report}", String::from_utf8_lossy(&r.stderr));
    eprintln!("killed file: {bytes} bytes\nmountnet recover:\n{report}");
    assert!(report.contains("unfinished (no footer)"), "{report}");

    let v = python_check(&out);
    assert_eq!(v["finished"], true);
    check_metadata(&v, &cfg);
    let raw = count(&v, "/imu/raw");
    // The check: every sample published up to 1 s before the kill is in the recovered file.
    // acquire publishes sample i at i / (100 Hz × speed) after the replay start, so by
    // (t_kill − 1 s) it had published (t_kill − 1 s) × 100 × speed samples (minus rounding).
    let rate = original_rate_hz() * speed;
    let bound = ((at_kill - 1.0) * rate).floor() as u64;
    let published = (at_kill * rate).ceil() as u64;
    eprintln!(
        "recovered /imu/raw {raw}: published by the kill ≈ {published}, by 1 s before ≈ {bound}; lost ≈ {} samples = {:.2} s of pipeline time ({:.3} s wall)",
        published.saturating_sub(raw),
        published.saturating_sub(raw) as f64 / original_rate_hz(),
        published.saturating_sub(raw) as f64 / rate
    );
    assert!(raw >= bound, "recovered {raw} /imu/raw messages, fewer than the {bound} published up to 1 s before the kill");
    // The test sees acquire's start line late when the machine is loaded, which
    // makes `published` an underestimate by that delay: allow 0.25 s of it. The
    // sample-by-sample comparison below catches any duplicate exactly.
    let published_late = ((at_kill + 0.25) * rate).ceil() as u64;
    assert!(raw <= published_late, "recovered {raw} /imu/raw messages, more than were published ({published}, {published_late} if the start line was seen 0.25 s late)");
    for topic in ["/imu/level", "/yaw/raw", "/yaw/estimate", "/health"] {
        assert!(count(&v, topic) > 0, "{topic}: nothing recovered: {}", v["topics"]);
    }
    // The recovered samples are exactly the first ones of the drive.
    let original = read_drive(&root().join(DRIVE), &CsvOptions::default()).unwrap();
    let recovered = read_drive_mcap_report(&out).unwrap();
    assert!(recovered.truncated.is_none());
    assert_eq!(recovered.drive.samples.len() as u64, raw);
    for (a, b) in recovered.drive.samples.iter().zip(&original.samples) {
        assert_eq!((a.t_ns, a.acc, a.gyro), (b.t_ns, b.acc, b.gyro));
    }
    // The restarted recorder's file is finished and holds the end of the drive, after
    // the hole of the kill and the restart.
    let second = python_check(&newest);
    assert_eq!(second["finished"], true);
    let raw2 = count(&second, "/imu/raw");
    let last1 = v["topics"]["/imu/raw"]["last_t_ns"].as_u64().unwrap();
    let first2 = second["topics"]["/imu/raw"]["first_t_ns"].as_u64().unwrap();
    let last2 = second["topics"]["/imu/raw"]["last_t_ns"].as_u64().unwrap();
    assert!(first2 > last1, "the two files overlap");
    assert_eq!(last2, original.samples.last().unwrap().t_ns, "the second file ends with the drive");
    let lost = original.samples.len() as u64 - raw - raw2;
    eprintln!(
        "restarted recorder: /imu/raw {raw2} from t = {:.2} s; not recorded: {lost} samples ({:.2} s of drive, {:.2} s wall) between t = {:.2} s and {:.2} s",
        (first2 - original.samples[0].t_ns) as f64 * 1e-9,
        lost as f64 / original_rate_hz(),
        lost as f64 / rate,
        (last1 - original.samples[0].t_ns) as f64 * 1e-9,
        (first2 - original.samples[0].t_ns) as f64 * 1e-9
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// The bundled drive's sample rate (100 Hz KITTI OXTS), from its samples.
fn original_rate_hz() -> f64 {
    let d = read_drive(&root().join(DRIVE), &CsvOptions::default()).unwrap();
    (d.samples.len() - 1) as f64 / ((d.samples.last().unwrap().t_ns - d.samples[0].t_ns) as f64 * 1e-9)
}

#[test]
fn recover_errors_are_one_line_and_name_the_file() {
    let dir = tmpdir("err");
    let missing = dir.join("missing.mcap");
    let garbage = dir.join("garbage.mcap");
    std::fs::write(&garbage, b"this is not an mcap file").unwrap();
    for (f, what) in [(&missing, "cannot open"), (&garbage, "not an MCAP file")] {
        let out = Command::new(mountnet_bin()).arg("recover").arg(f).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(&f.display().to_string()) && err.contains(what), "{err}");
    }
    // The output may not overwrite the input.
    let out = Command::new(mountnet_bin()).arg("recover").arg(root().join(DRIVE)).arg("--out").arg(root().join(DRIVE)).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("overwrite the input"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_recording_split_in_parts_keeps_every_sample_and_removes_the_oldest_beyond_keep_mb() {
    let _lock = pipeline_lock();
    let dir = tmpdir("split");
    // At 4× real time (22 s): as fast as possible, the raw samples run ahead of the
    // estimates by tens of seconds of pipeline time, and a part then holds raw
    // samples and estimates of different times (each message goes into the part
    // open when it arrives).
    let (cfg, file) = config(&dir, 4.0);
    // Parts of 30 s of pipeline time: the bundled 87 s drive gives three of about
    // 0.25 MB; keeping 0.6 MB removes the first when the last is finished.
    let text = std::fs::read_to_string(&cfg).unwrap().replace("health = true\n", "health = true\nsplit_s = 30\nkeep_mb = 0.6\n");
    std::fs::write(&cfg, text).unwrap();
    let run = Command::new(mountnet_bin()).args(["run", "--config"]).arg(&cfg).output().unwrap();
    let log = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(run.status.success(), "mountnet run failed:\n{log}");
    let part = |k: u32| dir.join(format!("recording-{k:04}.mcap"));
    assert!(!file.exists(), "a split recording writes parts only");
    for k in 1..=2 {
        assert!(log.contains(&format!("record: part {} finished", part(k).display())), "part {k}:\n{log}");
    }
    let stop = log.lines().find(|l| l.contains("record: stopping")).unwrap_or_else(|| panic!("the recorder did not stop cleanly:\n{log}"));
    eprintln!("{stop}");
    assert!(stop.contains(&format!("3 parts written, 1 old part removed by keep_mb, the last {} finished", part(3).display())) && stop.contains("all parts: /imu/raw 8737,") && stop.contains("0 missing by sequence"), "{stop}");
    assert!(log.contains(&format!("record: removed the oldest part {}", part(1).display())), "{log}");
    assert!(!part(1).exists() && part(2).exists() && part(3).exists() && !part(4).exists());

    // Each part that is left is a finished MCAP file of its own, with the
    // metadata and every channel; together they hold the drive's samples from
    // where part 2 starts to its end, each once and in order.
    let original = read_drive(&root().join(DRIVE), &CsvOptions::default()).unwrap();
    let mut samples = Vec::new();
    let mut sizes = Vec::new();
    for k in 2..=3 {
        let v = python_check(&part(k));
        assert_eq!(v["finished"], true, "part {k}");
        check_metadata(&v, &cfg);
        // Every edge is in the part, and (in real time, give or take a window's 5 s)
        // from the same 30 s of the drive.
        for topic in ["/imu/raw", "/imu/level", "/yaw/raw", "/yaw/estimate"] {
            assert!(count(&v, topic) > 0, "part {k}: no {topic}: {}", v["topics"]);
            let (first, last) = (v["topics"][topic]["first_t_ns"].as_u64().unwrap() as f64 * 1e-9, v["topics"][topic]["last_t_ns"].as_u64().unwrap() as f64 * 1e-9);
            let (start, end) = (30.0 * (k - 1) as f64, 30.0 * k as f64);
            assert!(first > start - 5.0 && last < end + 5.0, "part {k}: {topic} runs {first:.2}–{last:.2} s, not in {start}–{end} s");
        }
        let d = read_drive_mcap_report(&part(k)).unwrap();
        assert!(d.truncated.is_none());
        samples.extend(d.drive.samples);
        sizes.push(std::fs::metadata(part(k)).unwrap().len());
    }
    let start = original.samples.iter().position(|s| s.t_ns == samples[0].t_ns).expect("part 2 starts on a sample of the drive");
    // Part 2 starts 30 s into the drive: at the first sample from then on, or a
    // few samples earlier that the loop took in after a later level message.
    let t30 = original.samples[0].t_ns + 30_000_000_000;
    let first = original.samples.iter().find(|s| s.t_ns >= t30).unwrap().t_ns;
    assert!(samples[0].t_ns <= first && samples[0].t_ns + 200_000_000 > t30, "part 2 starts {} ns into the drive", samples[0].t_ns - original.samples[0].t_ns);
    assert_eq!(samples.len(), original.samples.len() - start);
    for (a, b) in samples.iter().zip(&original.samples[start..]) {
        assert_eq!((a.t_ns, a.acc, a.gyro), (b.t_ns, b.acc, b.gyro));
    }
    assert!(sizes.iter().sum::<u64>() <= 600_000, "the parts kept take {sizes:?} bytes, more than keep_mb");
    std::fs::remove_dir_all(&dir).ok();
}
