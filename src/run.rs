//! `mountnet run`: the launcher. Starts every node as a process connected by
//! iceoryx2, prefixes their logs, restarts crashed nodes with backoff, prints
//! the live estimate, and shuts everything down on Ctrl-C or SIGTERM.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use mountnet_core::message::{EstimateLine, Health, ImuSample, YawEstimate};
use mountnet_runtime::bus::{cleanup_dead_nodes, open_node, BusSubscriber, HEALTH, IMU_RAW, YAW_ESTIMATE};
use mountnet_runtime::config::PipelineFile;

/// Run the edge pipeline as separate processes (default: replay a bundled drive).
#[derive(Args, Debug)]
pub struct RunArgs {
    /// Pipeline config: source, parameters, recording.
    #[arg(long, default_value = "config/pipeline.toml")]
    pub config: PathBuf,
    /// Print each estimate as one JSON line (the `estimate --json` format; `t_s` counts from the first raw sample).
    #[arg(long)]
    pub json: bool,
    /// Override the replay speed (0 = as fast as possible).
    #[arg(long)]
    pub speed: Option<f64>,
}

/// The nodes this config runs, in start order (subscribers before their
/// publishers; the source last, since a subscriber misses what was sent before it connected).
pub(crate) fn nodes_of(file: &PipelineFile) -> Vec<&'static str> {
    let stage = match &file.source {
        mountnet_runtime::config::SourceConfig::Replay { stage, .. } => stage.as_str(),
        _ => "imu/raw",
    };
    // The replayer takes the place of the nodes upstream of its stage.
    let mut v = match stage {
        "yaw/raw" => vec!["smooth"],
        "imu/level" => vec!["smooth", "infer"],
        _ => vec!["smooth", "infer", "preprocess"],
    };
    if file.record.any() {
        v.push("record");
    }
    if file.bridge.enabled {
        v.push("bridge");
    }
    v.push("acquire");
    v
}

struct Proc {
    name: &'static str,
    child: Option<Child>,
    restarts: u32,
    next_start: Option<Instant>,
    finished: bool,
}

pub(crate) fn spawn(bin_dir: &Path, name: &'static str, config: &Path, extra: &[String], log: &mpsc::Sender<(&'static str, String)>) -> Result<Child> {
    spawn_with_source(bin_dir, name, config, config, extra, log)
}

/// Like [`spawn`]; `source` is the user's config file (the recorder stores its text).
pub(crate) fn spawn_with_source(bin_dir: &Path, name: &'static str, config: &Path, source: &Path, extra: &[String], log: &mpsc::Sender<(&'static str, String)>) -> Result<Child> {
    let bin = bin_dir.join(format!("mountnet-{name}"));
    let mut child = Command::new(&bin)
        .arg("--config")
        .arg(config)
        .args(extra)
        .env("MOUNTNET_CONFIG_SOURCE", source)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot start {} (build every node with `cargo build --workspace`)", bin.display()))?;
    for pipe in [child.stdout.take().map(|p| Box::new(p) as Box<dyn std::io::Read + Send>), child.stderr.take().map(|p| Box::new(p) as Box<dyn std::io::Read + Send>)].into_iter().flatten() {
        let tx = log.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(pipe).lines().map_while(|l| l.ok()) {
                if tx.send((name, line)).is_err() {
                    break;
                }
            }
        });
    }
    Ok(child)
}

pub(crate) fn terminate(child: &mut Child) {
    // SIGTERM first, so the node leaves iceoryx2 cleanly; SIGKILL after 2 s.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(2) {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = child.kill();
    let _ = child.wait();
}

fn print_estimate(e: &YawEstimate, json: bool, t0: u64, missing: u64, out: &mut impl Write) -> Result<()> {
    let line = EstimateLine::new(e, t0);
    if json {
        serde_json::to_writer(&mut *out, &line)?;
        writeln!(out)?;
    } else {
        let yaw = line.yaw_deg.map(|y| format!("{y:+7.1}°")).unwrap_or_else(|| "     - ".into());
        writeln!(out, "t {:8.1} s  yaw {yaw}  {:<10}  confidence {:.2}  missing {missing}", line.t_s, line.state, e.confidence)?;
    }
    Ok(())
}

/// Run the command.
pub fn run(a: RunArgs) -> Result<()> {
    let mut file = PipelineFile::load(&a.config)?;
    // A `[model]` weights file that is missing, corrupt or of the wrong
    // architecture stops the launch here, with one line, not in the infer node.
    // (The built-in weights need no check: the infer node loads them.)
    if let Some(w) = file.model.weights.as_deref() {
        mountnet_model::load_model_checked(&file.params, Some(w)).map_err(|e| anyhow!("{}: model.weights: {e}", a.config.display()))?;
    }
    if let Some(s) = a.speed {
        match &mut file.source {
            mountnet_runtime::config::SourceConfig::Replay { speed, .. } => *speed = s,
            _ => bail!("--speed only applies to a replay source"),
        }
    }
    // Hand the nodes a resolved copy of the config, so they all see the same thing.
    let resolved = std::env::temp_dir().join(format!("mountnet-run-{}.toml", std::process::id()));
    std::fs::write(&resolved, toml::to_string(&file).map_err(|e| anyhow!("config: {e}"))?).with_context(|| format!("{}: cannot write", resolved.display()))?;
    let bin_dir = std::env::current_exe()?.parent().map(Path::to_path_buf).ok_or_else(|| anyhow!("no executable folder"))?;
    let nodes = nodes_of(&file);
    for &n in &nodes {
        let b = bin_dir.join(format!("mountnet-{n}"));
        if !b.exists() {
            bail!("{} not found: build every node with `cargo build --workspace` (or --release)", b.display());
        }
    }
    let stale = cleanup_dead_nodes();
    if stale > 0 {
        eprintln!("[run] removed the resources of {stale} crashed iceoryx2 node(s) and half-created service(s)");
    }
    let node = open_node("launcher")?;
    let estimates = BusSubscriber::<YawEstimate>::new(&node, YAW_ESTIMATE)?;
    // The first raw sample's time is the zero of `t_s` (as in `estimate --json`).
    // This subscriber is dropped after one sample, so it never holds the source back.
    let mut first_raw = Some(BusSubscriber::<ImuSample>::new(&node, IMU_RAW)?);
    let mut t0: Option<u64> = None;
    let health = BusSubscriber::<Health>::new(&node, HEALTH)?;
    let (log_tx, log_rx) = mpsc::channel::<(&'static str, String)>();
    let mut procs: Vec<Proc> = nodes.iter().map(|&name| Proc { name, child: None, restarts: 0, next_start: Some(Instant::now()), finished: false }).collect();
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let mut missing = 0u64;
    let mut source_done: Option<Instant> = None;
    let mut last_estimate = Instant::now();
    let mut last_estimate_t: Option<u64> = None;
    let is_replay = matches!(file.source, mountnet_runtime::config::SourceConfig::Replay { .. });
    let mut ready = std::collections::HashSet::new();
    let mut permanent: Option<&'static str> = None;
    let result = loop {
        if node.wait(Duration::ZERO).is_err() {
            eprintln!("[run] interrupted: stopping the pipeline");
            break Ok(());
        }
        // Start (or restart) nodes in order, each after the previous one is ready.
        let mut spawn_err = None;
        for i in 0..procs.len() {
            let prev_ready = i == 0 || ready.contains(procs[i - 1].name) || procs[i - 1].finished;
            let p = &mut procs[i];
            if p.child.is_none() && !p.finished && prev_ready && p.next_start.is_some_and(|t| Instant::now() >= t) {
                // A restarted replay source resumes at the last estimate instead of starting over.
                let extra = match (p.name, p.restarts, last_estimate_t) {
                    ("acquire", r, Some(t)) if r > 0 && is_replay => vec!["--resume-at-ns".to_string(), t.to_string()],
                    _ => vec![],
                };
                match spawn_with_source(&bin_dir, p.name, &resolved, &a.config, &extra, &log_tx) {
                    Ok(c) => {
                        eprintln!("[run] started {} (pid {})", p.name, c.id());
                        p.child = Some(c);
                        p.next_start = None;
                    }
                    Err(e) => {
                        spawn_err = Some(e);
                        break;
                    }
                }
            }
        }
        if let Some(e) = spawn_err {
            break Err(e);
        }
        while let Ok((name, line)) = log_rx.try_recv() {
            if line.contains(": ready") {
                ready.insert(name);
            }
            eprintln!("[{name}] {line}");
        }
        if let Some(sub) = &first_raw {
            sub.drain(|s| {
                t0.get_or_insert(s.t_ns);
                Ok(())
            })?;
            if t0.is_some() {
                first_raw = None;
            }
        }
        estimates.wait_and_drain(Duration::from_millis(50), |e| {
            last_estimate = Instant::now();
            last_estimate_t = Some(e.t_ns);
            print_estimate(e, a.json, t0.unwrap_or(0), missing, &mut out)
        })?;
        health.drain(|h| {
            missing = missing.max(h.missing);
            Ok(())
        })?;
        // Supervise.
        for p in procs.iter_mut() {
            let Some(c) = p.child.as_mut() else { continue };
            if let Ok(Some(status)) = c.try_wait() {
                p.child = None;
                ready.remove(p.name);
                if p.name == "acquire" && status.success() {
                    p.finished = true;
                    source_done = Some(Instant::now());
                    continue;
                }
                if status.code() == Some(mountnet_runtime::node::EXIT_PERMANENT) {
                    permanent = Some(p.name);
                    break;
                }
                let backoff = Duration::from_millis(100u64 << p.restarts.min(4)).min(Duration::from_secs(2));
                p.restarts += 1;
                // Free what the dead process left in shared memory, so its
                // publishers' subscribers do not block on a dead buffer.
                let freed = cleanup_dead_nodes();
                eprintln!("[run] {} exited ({status}); cleaned {freed} dead iceoryx2 node(s); restart {} in {} ms", p.name, p.restarts, backoff.as_millis());
                p.next_start = Some(Instant::now() + backoff);
            }
        }
        if let Some(name) = permanent {
            // Its error line (already printed) names the file and the problem.
            eprintln!("[run] {name} failed with an error that a restart cannot fix; stopping the pipeline");
            break Err(anyhow::anyhow!("{name} failed: see its error line (exit status {})", mountnet_runtime::node::EXIT_PERMANENT));
        }
        // After the source finished, stop once the estimates have drained.
        if let Some(t) = source_done {
            if t.elapsed() > Duration::from_millis(500) && last_estimate.elapsed() > Duration::from_millis(500) {
                eprintln!("[run] source finished; stopping the pipeline");
                break Ok(());
            }
        }
    };
    for p in procs.iter_mut().rev() {
        if let Some(c) = p.child.as_mut() {
            terminate(c);
        }
    }
    while let Ok((name, line)) = log_rx.recv_timeout(Duration::from_millis(100)) {
        eprintln!("[{name}] {line}");
    }
    out.flush()?;
    drop(estimates);
    drop(health);
    drop(node);
    cleanup_dead_nodes();
    let _ = std::fs::remove_file(&resolved);
    result
}
