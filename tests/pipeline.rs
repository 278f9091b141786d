//! The real multi-process pipeline (`mountnet run`: acquire, preprocess,
//! infer and smooth as processes over iceoryx2): replay regression against
//! golden files, equality with the in-process `mountnet estimate`, and faults.

mod common;

use std::io::{BufRead, BufReader};
use std::process::Command;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use common::*;

const DRIVES: [&str; 2] = ["kitti_2011_10_03_drive_0047", "kitti_2011_09_26_drive_0029"];

fn run_to_end(drive: &str, speed: f64) -> (Vec<u8>, String) {
    run_to_end_with(drive, speed, "")
}

/// Run the pipeline on `drive` with extra config text appended (e.g. `[params]`).
fn run_to_end_with(drive: &str, speed: f64, extra: &str) -> (Vec<u8>, String) {
    let dir = tmpdir("pipe");
    let cfg = replay_config(&dir, &root().join(format!("recordings/{drive}.mcap")), speed);
    if !extra.is_empty() {
        let text = std::fs::read_to_string(&cfg).unwrap() + extra;
        std::fs::write(&cfg, text).unwrap();
    }
    let out = Command::new(mountnet_bin()).args(["run", "--json", "--config"]).arg(&cfg).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "mountnet run failed:\n{err}");
    std::fs::remove_dir_all(&dir).ok();
    (out.stdout, err)
}

/// The processes, run with `extra` appended to the pipeline file, equal
/// `mountnet estimate FLAGS` on `drive`, and differ from `mountnet estimate
/// BASELINE` (so `extra`, named `what` in the messages, changed something).
fn assert_pipeline_config_reaches_the_nodes(drive: &str, extra: &str, flags: &[&str], baseline: &[&str], what: &str) {
    let (live, log) = run_to_end_with(drive, 0.0, extra);
    let offline = estimate_with(drive, flags);
    assert!(live == offline, "{drive}: the process pipeline with {what} differs from `mountnet estimate {}`\n{log}", flags.join(" "));
    assert!(live != estimate_with(drive, baseline), "{drive}: {what} changed nothing");
}

fn estimate(drive: &str) -> Vec<u8> {
    estimate_with(drive, &[])
}

fn estimate_with(drive: &str, args: &[&str]) -> Vec<u8> {
    let out = Command::new(mountnet_bin()).arg("estimate").arg(root().join(format!("recordings/{drive}.mcap"))).arg("--json").args(args).output().unwrap();
    assert!(out.status.success());
    out.stdout
}

#[test]
fn process_pipeline_equals_in_process_estimate() {
    let _lock = pipeline_lock();
    for drive in DRIVES {
        let (live, log) = run_to_end(drive, 0.0);
        let offline = estimate(drive);
        assert!(!offline.is_empty());
        // Same stage code, same inputs, same order: byte-identical output.
        assert!(live == offline, "{drive}: the process pipeline differs from `mountnet estimate`\n{log}");
        assert!(log.contains("0 missing by sequence"), "{drive}: drops in an as-fast-as-possible replay:\n{log}");
    }
}

/// The same with the learned estimator: the infer node loads the built-in
/// default model and the smooth node fuses its evidence, byte-identical to
/// `mountnet estimate --estimator mountnet`.
#[test]
fn process_pipeline_equals_in_process_estimate_with_mountnet() {
    let _lock = pipeline_lock();
    let drive = DRIVES[0];
    let (live, log) = run_to_end_with(drive, 0.0, "\n[params]\nestimator = \"mountnet\"\n");
    let offline = estimate_with(drive, &["--estimator", "mountnet"]);
    assert!(!offline.is_empty());
    assert!(live == offline, "{drive}: the mountnet process pipeline differs from `mountnet estimate --estimator mountnet`\n{log}");
}

/// Stage parameters below `[params]` reach the nodes: with the classical
/// estimator's opt-in vertical evidence turned on in `[params.classical]`,
/// the processes equal `mountnet estimate` with the same flags, and differ
/// from the run without them.
#[test]
fn process_pipeline_equals_in_process_estimate_with_classical_params() {
    let _lock = pipeline_lock();
    let extra = "\n[params.classical]\nvertical_correlation_steps = 16.0\nvertical_min_vote = 4.0\n";
    assert_pipeline_config_reaches_the_nodes(DRIVES[0], extra, &["--vertical-correlation-steps", "16", "--vertical-min-vote", "4"], &[], "the [params.classical] keys");
}

/// `[params.motion]` reaches the infer node: with the yaw-rate bias learner's
/// mode off, the processes equal `mountnet estimate --param
/// motion.yaw_bias_mode_s=0` and differ from the default run; and the infer
/// node's last log line says what bias it learned and what became of the
/// pull-aways from rest.
#[test]
fn process_pipeline_equals_in_process_estimate_with_motion_params() {
    let _lock = pipeline_lock();
    let extra = "\n[params.motion]\nyaw_bias_mode_s = 0.0\n";
    assert_pipeline_config_reaches_the_nodes(DRIVES[0], extra, &["--param", "motion.yaw_bias_mode_s=0"], &[], "the [params.motion] key");
    let (_, log) = run_to_end(DRIVES[0], 0.0);
    // ... and, since stop 24, what became of the pull-aways from rest
    // (this drive rolls smoothly at its start, then speeds up from 4 s; the
    // still start of its first window is dropped by the shake guard).
    assert!(
        log.lines().any(|l| l.starts_with("[infer] infer: yaw-rate bias +0.00")
            && l.ends_with("learned from the most common yaw rate; pull-aways from rest: 1 counted, 1 not (0 cut short, 0 under the least speed, 0 slowed on the way, 1 shook at rest as much as after)")),
        "{log}"
    );
    let (_, log) = run_to_end_with(DRIVES[0], 0.0, extra);
    assert!(log.contains("infer: no yaw-rate bias learned"), "{log}");
}

/// `[params.mountnet]` reaches the infer node: without the handover to the
/// classical estimator, the processes equal `mountnet estimate
/// --classical-handover false`, and differ from the default model's run.
#[test]
fn process_pipeline_equals_in_process_estimate_with_mountnet_params() {
    let _lock = pipeline_lock();
    let extra = "\n[params]\nestimator = \"mountnet\"\n[params.mountnet]\nclassical_handover = false\n";
    assert_pipeline_config_reaches_the_nodes(DRIVES[0], extra, &["--estimator", "mountnet", "--classical-handover", "false"], &["--estimator", "mountnet"], "the [params.mountnet] key");
}

/// A `[model] weights` file reaches the infer node: the processes running
/// the 20 s paper model from `models/` equal `mountnet estimate --weights`
/// with it, and differ from the built-in 5 s paper model.
#[test]
fn process_pipeline_runs_the_weights_file_of_the_pipeline_file() {
    let _lock = pipeline_lock();
    let w = root().join("models/mountnet-paper-20s.safetensors");
    let extra = format!("\n[params]\nestimator = \"mountnet\"\nmodel = \"paper\"\n[model]\nweights = \"{}\"\n", w.display());
    assert_pipeline_config_reaches_the_nodes(DRIVES[0], &extra, &["--weights", w.to_str().unwrap()], &["--estimator", "mountnet", "--model", "paper"], "the [model] weights");
}

/// Golden files: `recordings/<drive>.golden.jsonl`, made by `scripts/regen-golden.sh`.
/// Tolerance: states equal and angles within 0.002° (the files print 1/1000 of a
/// degree, and libm's trigonometry may differ in the last bits between platforms).
/// `[state] level_file`: the preprocess node saves its level state, the
/// next run starts from it (byte-identical to `mountnet estimate
/// --level-state` on the same file), and a corrupt file is named, ignored
/// and replaced.
#[test]
fn the_level_state_is_kept_across_runs_of_the_pipeline() {
    let _lock = pipeline_lock();
    let drive = "kitti_2011_10_03_drive_0047";
    let dir = tmpdir("state");
    let file = dir.join("level.json");
    let extra = format!("[state]\nlevel_file = \"{}\"\n", file.display());
    let (first, log) = run_to_end_with(drive, 0.0, &extra);
    assert!(log.contains("preprocess: no level state in") && log.contains("preprocess: level state saved to"), "first run:\n{log}");
    // The node's last line says what it dropped, as `mountnet estimate` does.
    assert!(log.contains("preprocess: dropped 0 of 8737 samples: 0 non-finite"), "first run:\n{log}");
    assert!(first == estimate(drive), "a cold start differs from `mountnet estimate`\n{log}");
    let saved: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_eq!(saved["format"], "mountnet-level-state");
    assert!(saved["levelled_s"].as_f64().unwrap() > 80.0, "saved before the end: {saved}");
    let kept = dir.join("kept.json");
    std::fs::copy(&file, &kept).unwrap();

    let (second, log) = run_to_end_with(drive, 0.0, &extra);
    assert!(log.contains("preprocess: level state from") && log.contains("levelling warm-started from the saved state"), "second run:\n{log}");
    assert!(second != first, "the warm start changed nothing");
    assert!(second == estimate_with(drive, &["--level-state", kept.to_str().unwrap()]), "the warm-started pipeline differs from `mountnet estimate --level-state`\n{log}");

    std::fs::write(&file, "garbage").unwrap();
    let (third, log) = run_to_end_with(drive, 0.0, &extra);
    assert!(log.contains("not a level-state file") && log.contains("levelling starts cold and the file will be replaced"), "corrupt file:\n{log}");
    assert!(third == first, "a corrupt state must leave a cold start");
    assert!(mountnet_core::level::LevelState::load(&file).unwrap().is_some(), "the corrupt file was not replaced");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn replay_matches_golden_files() {
    let _lock = pipeline_lock();
    for drive in DRIVES {
        let golden = std::fs::read_to_string(root().join(format!("recordings/{drive}.golden.jsonl"))).unwrap();
        let (live, _) = run_to_end(drive, 0.0);
        let live = String::from_utf8(live).unwrap();
        let g: Vec<serde_json::Value> = golden.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        let l: Vec<serde_json::Value> = live.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(g.len(), l.len(), "{drive}: step count");
        for (a, b) in g.iter().zip(&l) {
            assert_eq!(a["state"], b["state"], "{drive} at {}", a["t_s"]);
            assert_eq!(a["t_s"], b["t_s"]);
            for k in ["raw_deg", "yaw_deg"] {
                match (a[k].as_f64(), b[k].as_f64()) {
                    (Some(x), Some(y)) => {
                        let d = (x - y + 540.0).rem_euclid(360.0) - 180.0;
                        assert!(d.abs() <= 0.002, "{drive} {k} at {}: golden {x}, live {y}", a["t_s"]);
                    }
                    (None, None) => {}
                    other => panic!("{drive} {k} at {}: {other:?}", a["t_s"]),
                }
            }
        }
    }
}

/// Reads a running launcher's stdout (JSON lines, with arrival times) and stderr lines.
struct Watch {
    lines: mpsc::Receiver<(Instant, String)>,
    logs: mpsc::Receiver<String>,
    log_text: String,
}

impl Watch {
    fn new(g: &mut ChildGuard) -> Watch {
        let c = g.0.as_mut().unwrap();
        let (tx, lines) = mpsc::channel();
        let out = c.stdout.take().unwrap();
        std::thread::spawn(move || {
            for l in BufReader::new(out).lines().map_while(Result::ok) {
                let _ = tx.send((Instant::now(), l));
            }
        });
        let (etx, logs) = mpsc::channel();
        let err = c.stderr.take().unwrap();
        std::thread::spawn(move || {
            for l in BufReader::new(err).lines().map_while(Result::ok) {
                let _ = etx.send(l);
            }
        });
        Watch { lines, logs, log_text: String::new() }
    }

    fn pump_logs(&mut self) {
        while let Ok(l) = self.logs.try_recv() {
            self.log_text.push_str(&l);
            self.log_text.push('\n');
        }
    }

    /// The pid the launcher reported for `node` (the latest start).
    fn pid_of(&mut self, node: &str, timeout: Duration) -> i32 {
        let t = Instant::now();
        loop {
            self.pump_logs();
            let tag = format!("[run] started {node} (pid ");
            if let Some(line) = self.log_text.lines().filter(|l| l.starts_with(&tag)).last() {
                return line[tag.len()..].trim_end_matches(')').parse().unwrap();
            }
            assert!(t.elapsed() < timeout, "{node} never started:\n{}", self.log_text);
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

#[test]
fn killed_nodes_are_restarted_and_estimates_resume() {
    let _lock = pipeline_lock();
    let dir = tmpdir("faults");
    let cfg = replay_config(&dir, &root().join("recordings/kitti_2011_10_03_drive_0047.mcap"), 4.0);
    for node in ["preprocess", "infer", "smooth", "acquire"] {
        let mut g = start_run(&cfg, &["--json"]);
        let mut w = Watch::new(&mut g);
        let pid = w.pid_of(node, Duration::from_secs(10));
        // Let it run into the drive (the acquire starts last).
        w.pid_of("acquire", Duration::from_secs(10));
        std::thread::sleep(Duration::from_secs(4));
        while w.lines.try_recv().is_ok() {}
        let killed = Instant::now();
        assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);
        // Estimates resume within 2 s.
        let mut resumed = None;
        while killed.elapsed() < Duration::from_secs(10) {
            if let Ok((at, line)) = w.lines.recv_timeout(Duration::from_millis(100)) {
                if at > killed + Duration::from_millis(200) {
                    let v: serde_json::Value = serde_json::from_str(&line).unwrap();
                    assert!(v["state"].is_string());
                    resumed = Some(at - killed);
                    break;
                }
            }
        }
        let resumed = resumed.unwrap_or_else(|| panic!("no estimate after killing {node}"));
        assert!(resumed < Duration::from_secs(2), "{node}: estimates resumed only after {resumed:?}");
        w.pid_of(node, Duration::from_secs(5));
        let c = g.0.as_mut().unwrap();
        assert_eq!(unsafe { libc::kill(c.id() as i32, libc::SIGTERM) }, 0);
        let status = c.wait().unwrap();
        std::thread::sleep(Duration::from_millis(200));
        w.pump_logs();
        let log = w.log_text.clone();
        assert!(status.success(), "launcher failed after killing {node}:\n{log}");
        assert!(log.contains(&format!("[run] {node} exited (signal: 9 (SIGKILL))")), "{node}: crash not reported:\n{log}");
        assert!(log.contains("restart 1"), "{node}: no restart:\n{log}");
        // The gap is reported downstream (a time hole or an upstream restart).
        if node != "smooth" {
            assert!(log.contains("hole of") || log.contains("restarted upstream"), "{node}: gap not reported:\n{log}");
        }
        eprintln!("{node}: estimates resumed {resumed:?} after kill -9");
        g.0 = None;
    }
    // Nothing stale is left in shared memory.
    assert_eq!(mountnet_runtime::bus::cleanup_dead_nodes(), 0, "stale iceoryx2 nodes left behind");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sigterm_stops_everything_and_leaves_nothing_stale() {
    let _lock = pipeline_lock();
    let dir = tmpdir("term");
    let cfg = replay_config(&dir, &root().join("recordings/kitti_2011_10_03_drive_0047.mcap"), 1.0);
    let mut g = start_run(&cfg, &[]);
    let mut w = Watch::new(&mut g);
    let pids: Vec<i32> = ["smooth", "infer", "preprocess", "acquire"].iter().map(|n| w.pid_of(n, Duration::from_secs(10))).collect();
    // Live estimates are printed.
    let (_, line) = w.lines.recv_timeout(Duration::from_secs(10)).expect("a live estimate line");
    assert!(line.contains("yaw") && line.contains("confidence"), "{line}");
    let c = g.0.as_mut().unwrap();
    unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
    let t = Instant::now();
    let status = c.wait().unwrap();
    assert!(t.elapsed() < Duration::from_secs(5), "shutdown took {:?}", t.elapsed());
    assert!(status.success());
    for p in pids {
        // Signal 0: does the process still exist?
        assert_ne!(unsafe { libc::kill(p, 0) }, 0, "node pid {p} still running");
    }
    assert_eq!(mountnet_runtime::bus::cleanup_dead_nodes(), 0, "stale iceoryx2 nodes left behind");
    g.0 = None;
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn config_errors_name_the_file_and_key() {
    let dir = tmpdir("cfg");
    let p = dir.join("bad.toml");
    std::fs::write(&p, "[source]\nkind = \"replay\"\nfile = \"x.mcap\"\nspeed = \"fast\"\n").unwrap();
    let out = Command::new(mountnet_bin()).args(["run", "--config"]).arg(&p).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("bad.toml:4") && err.contains("key 'source.speed'"), "{err}");
    // A misspelt stage parameter is an error, not silently the default.
    std::fs::write(&p, "[source]\nkind = \"replay\"\nfile = \"x.mcap\"\n[params.classical]\nvertical_min_vot = 4.0\n").unwrap();
    let out = Command::new(mountnet_bin()).args(["run", "--config"]).arg(&p).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("bad.toml:5") && err.contains("key 'params.classical.vertical_min_vot'") && err.contains("unknown field"), "{err}");
    // A value out of range is named with its key.
    std::fs::write(&p, "[source]\nkind = \"replay\"\nfile = \"x.mcap\"\n[params.classical]\nlowpass_s = 9.0\n").unwrap();
    let out = Command::new(mountnet_bin()).args(["run", "--config"]).arg(&p).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("bad.toml") && err.contains("params.classical.lowpass_s = 9") && err.contains("from 0 (off) to 5 s"), "{err}");
    std::fs::write(&p, "[source]\nkind = \"replay\"\nfile = \"x.mcap\"\n[params.mountnet]\nhandover_min_confidence = 2.0\n").unwrap();
    let out = Command::new(mountnet_bin()).args(["run", "--config"]).arg(&p).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("bad.toml") && err.contains("params.mountnet.handover_min_confidence = 2") && err.contains("from 0 to 1"), "{err}");
    // A weights file: only for mountnet, of the architecture `params.model` names, and there.
    let w = root().join("models/mountnet-paper-20s.safetensors");
    for (params, weights, says) in [
        ("", w.display().to_string(), vec!["model.weights is set", "estimator = \"mountnet\""]),
        ("estimator = \"mountnet\"\n", w.display().to_string(), vec!["mountnet-paper-20s.safetensors", "holds a paper model", "params.model is \"default\""]),
        ("estimator = \"mountnet\"\n", "nope.safetensors".to_string(), vec!["model.weights", "nope.safetensors"]),
    ] {
        std::fs::write(&p, format!("[source]\nkind = \"replay\"\nfile = \"x.mcap\"\n[params]\n{params}[model]\nweights = \"{weights}\"\n")).unwrap();
        let out = Command::new(mountnet_bin()).args(["run", "--config"]).arg(&p).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.lines().count() == 1 && err.contains("bad.toml"), "{err}");
        for s in says {
            assert!(err.contains(s), "{s}: {err}");
        }
    }
    std::fs::write(&p, "[source]\nkind = \"tape\"\n").unwrap();
    let out = Command::new(mountnet_bin()).args(["run", "--config"]).arg(&p).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("bad.toml") && err.contains("tape"), "{err}");
    let out = Command::new(mountnet_bin()).args(["run", "--config"]).arg(dir.join("none.toml")).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("none.toml: cannot read"));
    // A node handed a file it cannot read (a launcher of another version,
    // say) fails for good, with the permanent status, so that it is not
    // restarted forever; the message names the file, line and key.
    std::fs::write(&p, "[source]\nkind = \"replay\"\nfile = \"x.mcap\"\n[state]\nlevel_fil = \"s.json\"\n").unwrap();
    let bins = mountnet_bin().parent().unwrap().to_path_buf();
    for node in ["acquire", "preprocess", "infer", "smooth", "bridge", "record"] {
        let out = Command::new(bins.join(format!("mountnet-{node}"))).arg("--config").arg(&p).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(mountnet_runtime::node::EXIT_PERMANENT), "{node}: {err}");
        assert!(err.contains("bad.toml:5") && err.contains("level_fil"), "{node}: {err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A replay file that is missing or corrupt cannot be fixed by a restart:
/// the source exits with the permanent-failure status, and the launcher
/// stops the pipeline with an error naming the file instead of restarting
/// the source forever.
#[test]
fn a_missing_or_corrupt_replay_file_stops_the_pipeline_instead_of_restarting() {
    let dir = tmpdir("permanent");
    let garbage = dir.join("garbage.mcap");
    std::fs::write(&garbage, b"this is not an MCAP file at all").unwrap();
    for (file, what) in [(dir.join("missing.mcap"), "cannot open"), (garbage, "garbage.mcap")] {
        let cfg = replay_config(&dir, &file, 0.0);
        let mut child = Command::new(mountnet_bin()).args(["run", "--config"]).arg(&cfg).stderr(std::process::Stdio::piped()).spawn().unwrap();
        let start = Instant::now();
        let status = loop {
            if let Some(st) = child.try_wait().unwrap() {
                break st;
            }
            if start.elapsed() > Duration::from_secs(30) {
                child.kill().ok();
                panic!("{}: the launcher was still running after 30 s", file.display());
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        let mut err = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
        assert!(!status.success(), "{err}");
        assert!(err.contains(&*file.to_string_lossy()) && err.contains(what), "{err}");
        assert!(err.contains("a restart cannot fix"), "{err}");
        assert!(!err.contains("restart 1 in"), "the source was restarted:\n{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Replay from a recorded stage: record every edge of a run, then swap the
/// nodes upstream of `/imu/level` (and of `/yaw/raw`) for the replayer. The
/// downstream stages must give exactly the original estimates.
#[test]
fn replay_from_a_recorded_stage_gives_the_same_estimates() {
    let _lock = pipeline_lock();
    let dir = tmpdir("stage");
    let drive = root().join("recordings/kitti_2011_10_03_drive_0047.mcap");
    let rec = dir.join("run.mcap");
    let cfg = dir.join("record.toml");
    std::fs::write(
        &cfg,
        format!(
            "[source]\nkind = \"replay\"\nfile = \"{}\"\nspeed = 0\n[record]\nfile = \"{}\"\nimu_raw = true\nimu_level = true\nyaw_raw = true\nyaw_estimate = true\n",
            drive.display(),
            rec.display()
        ),
    )
    .unwrap();
    let out = Command::new(mountnet_bin()).args(["run", "--json", "--config"]).arg(&cfg).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let original = out.stdout;
    assert!(!original.is_empty());
    for stage in ["imu/level", "yaw/raw"] {
        let c = dir.join("stage.toml");
        std::fs::write(&c, format!("[source]\nkind = \"replay\"\nfile = \"{}\"\nspeed = 0\nstage = \"{stage}\"\n", rec.display())).unwrap();
        let out = Command::new(mountnet_bin()).args(["run", "--json", "--config"]).arg(&c).output().unwrap();
        let log = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{stage}: {log}");
        assert!(!log.contains("[preprocess]"), "{stage}: preprocess should not run:\n{log}");
        // t_s counts from the first replayed message here, which is the drive's first 20 Hz tick (t = 0).
        assert!(out.stdout == original, "{stage}: estimates differ from the original run\n{log}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
