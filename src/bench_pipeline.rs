//! `mountnet bench-pipeline`: latency, CPU and memory of the real node
//! processes. This command is the source node (it swaps out `acquire`): it
//! publishes a real drive's samples at a fixed rate, stamped with the host
//! monotonic clock at publication, and subscribes to every stage's output.
//! A 20 Hz output tick is produced by the raw sample stamped with the same
//! time, so each output's latency is its arrival time minus that sample's
//! publication time.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use clap::Args;
use mountnet_core::csv_reader::CsvOptions;
use mountnet_core::mcap_io::read_drive;
use mountnet_core::message::{ImuSample, LevelSample, RawYaw, YawEstimate};
use mountnet_runtime::bus::{cleanup_dead_nodes, open_node, BusPublisher, BusSubscriber, IMU_LEVEL, IMU_RAW, YAW_ESTIMATE, YAW_RAW};

/// Measure per-hop and end-to-end latency, CPU and RSS of the node processes.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Input rate, Hz.
    #[arg(long, default_value_t = 100.0)]
    pub rate: f64,
    /// Seconds of input to publish.
    #[arg(long, default_value_t = 30.0)]
    pub seconds: f64,
    /// Soak: publish as fast as the pipeline takes it (no pacing; blocking
    /// backpressure), report throughput and the nodes' RSS over time, and check
    /// that nothing was dropped. Latency figures are meaningless in this mode.
    #[arg(long)]
    pub soak: bool,
    /// Drive whose samples are published (re-stamped at `rate`).
    #[arg(long, default_value = "recordings/kitti_2011_10_03_drive_0047.mcap")]
    pub drive: PathBuf,
    /// Pipeline config for the nodes' parameters.
    #[arg(long, default_value = "config/pipeline.toml")]
    pub config: PathBuf,
}

fn clock_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// CPU seconds (user + system) and RSS in kB of a process, from /proc.
fn proc_usage(pid: u32) -> Option<(f64, u64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let after = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = after.split_whitespace().collect();
    let tck = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    let cpu = (f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?) / tck;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let rss = status.lines().find(|l| l.starts_with("VmRSS:"))?.split_whitespace().nth(1)?.parse().ok()?;
    Some((cpu, rss))
}

/// A thread that records (output t_ns, arrival time) of every message on `topic`.
fn listen<T: mountnet_runtime::bus::ZeroCopySend + Copy + std::fmt::Debug + 'static>(
    name: &'static str,
    topic: &'static str,
    stop: Arc<AtomicBool>,
    ready: mpsc::Sender<Result<()>>,
    t_of: fn(&T) -> u64,
) -> std::thread::JoinHandle<Result<Vec<(u64, u64)>>> {
    std::thread::spawn(move || {
        let setup = || -> Result<_> {
            let node = open_node(name)?;
            let sub = BusSubscriber::<T>::new(&node, topic)?;
            Ok((node, sub))
        };
        let (node, sub) = match setup() {
            Ok(x) => {
                let _ = ready.send(Ok(()));
                x
            }
            Err(e) => {
                let _ = ready.send(Err(anyhow!("{e:#}")));
                return Err(e);
            }
        };
        let mut got = Vec::with_capacity(1 << 16);
        while !stop.load(Ordering::Relaxed) && node.wait(Duration::ZERO).is_ok() {
            sub.wait_and_drain(Duration::from_millis(50), |m| {
                got.push((t_of(m), clock_ns()));
                Ok(())
            })?;
        }
        Ok(got)
    })
}

/// Run the command.
pub fn run(a: BenchArgs) -> Result<()> {
    anyhow::ensure!(a.rate > 20.0 && a.rate <= 2000.0, "--rate must be in (20, 2000] Hz");
    let drive = read_drive(&a.drive, &CsvOptions::default())?;
    let file = mountnet_runtime::config::PipelineFile::load(&a.config)?;
    let resolved = std::env::temp_dir().join(format!("mountnet-bench-{}.toml", std::process::id()));
    std::fs::write(&resolved, toml::to_string(&file).map_err(|e| anyhow!("config: {e}"))?)?;
    let bin_dir = std::env::current_exe()?.parent().map(Path::to_path_buf).ok_or_else(|| anyhow!("no executable folder"))?;
    cleanup_dead_nodes();
    let node = open_node("bench")?;
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = mpsc::channel();
    let level = listen::<LevelSample>("bench-level", IMU_LEVEL, stop.clone(), ready_tx.clone(), |m| m.t_ns);
    let raw = listen::<RawYaw>("bench-raw", YAW_RAW, stop.clone(), ready_tx.clone(), |m| m.t_ns);
    let est = listen::<YawEstimate>("bench-est", YAW_ESTIMATE, stop.clone(), ready_tx, |m| m.t_ns);
    for _ in 0..3 {
        ready_rx.recv_timeout(Duration::from_secs(10)).map_err(|_| anyhow!("bench subscribers did not start"))??;
    }
    let (log_tx, log_rx) = mpsc::channel();
    let mut children = Vec::new();
    for name in ["smooth", "infer", "preprocess"] {
        let c = crate::run::spawn(&bin_dir, name, &resolved, &[], &log_tx)?;
        let t = Instant::now();
        loop {
            match log_rx.recv_timeout(Duration::from_secs(10)) {
                Ok((n, l)) if n == name && l.contains(": ready") => break,
                Ok(_) => {}
                Err(_) => return Err(anyhow!("{name} did not become ready")),
            }
            anyhow::ensure!(t.elapsed() < Duration::from_secs(10), "{name} did not become ready");
        }
        children.push((name, c));
    }
    let publ = BusPublisher::<ImuSample>::new(&node, IMU_RAW)?;
    publ.wait_for_subscribers(&node, 2, Duration::from_secs(10)).ok();
    let period_ns = (1e9 / a.rate) as u64;
    // Start on the 50 ms grid so that output ticks coincide with input samples.
    let base = (clock_ns() / 50_000_000 + 2) * 50_000_000;
    let n = (a.seconds * a.rate) as u64;
    let mut sent_at: HashMap<u64, u64> = HashMap::with_capacity(n as usize / 5);
    let mut usage0 = Vec::new();
    let warm = (5.0 * a.rate) as u64;
    let mut t_usage0 = Instant::now();
    let mut sched_late = Vec::new();
    let soak_start = Instant::now();
    for i in 0..n {
        if i == warm {
            usage0 = children.iter().map(|(_, c)| proc_usage(c.id())).collect();
            t_usage0 = Instant::now();
        }
        let t = base + i * period_ns;
        if a.soak {
            if i % (n / 20).max(1) == 0 {
                let rss: Vec<String> = children.iter().map(|(name, c)| format!("{name} {:.1} MB", proc_usage(c.id()).map(|u| u.1).unwrap_or(0) as f64 / 1024.0)).collect();
                let el = soak_start.elapsed().as_secs_f64();
                println!("soak {:5.1} %  {:>10} samples  {:6.0} s of input in {el:6.1} s ({:.0}× real time)  RSS: {}", 100.0 * i as f64 / n as f64, i, i as f64 / a.rate, i as f64 / a.rate / el.max(1e-9), rss.join(", "));
                if node.wait(Duration::ZERO).is_err() {
                    break;
                }
            }
        } else {
            // Sleep until the sample is due (event-driven wait; no spinning).
            let now = clock_ns();
            if t > now && node.wait(Duration::from_nanos(t - now)).is_err() {
                break;
            }
        }
        let src = drive.samples[(i as usize) % drive.samples.len()];
        let stamp = clock_ns();
        sched_late.push((stamp.saturating_sub(t)) as f64 * 1e-3);
        if t % 50_000_000 == 0 && !a.soak {
            sent_at.insert(t, stamp);
        }
        publ.send(&ImuSample { t_ns: t, seq: i, acc: src.acc, gyro: src.gyro, flags: 0 })?;
    }
    let wall = t_usage0.elapsed().as_secs_f64();
    let usage1: Vec<_> = children.iter().map(|(_, c)| proc_usage(c.id())).collect();
    std::thread::sleep(Duration::from_millis(300));
    stop.store(true, Ordering::Relaxed);
    let warm_t = base + warm * period_ns;
    let lat = |h: std::thread::JoinHandle<Result<Vec<(u64, u64)>>>| -> Result<Vec<f64>> {
        let got = h.join().map_err(|_| anyhow!("bench subscriber panicked"))??;
        Ok(got.iter().filter(|(t, _)| *t >= warm_t).filter_map(|(t, r)| sent_at.get(t).map(|s| r.saturating_sub(*s) as f64 * 1e-3)).collect())
    };
    if a.soak {
        let counts: Vec<usize> = [level.join(), raw.join(), est.join()].into_iter().map(|h| h.map_err(|_| anyhow!("bench subscriber panicked")).and_then(|r| r).map(|v| v.len()).unwrap_or(0)).collect();
        let el = soak_start.elapsed().as_secs_f64();
        println!("soak done: {n} samples ({:.1} h of {} Hz input) in {el:.1} s = {:.0}× real time, {:.0} samples/s", a.seconds / 3600.0, a.rate, a.seconds / el, n as f64 / el);
        println!("received: imu/level {} (expected {}), yaw/raw {}, yaw/estimate {} (expected {})", counts[0], (a.seconds * 20.0) as u64, counts[1], counts[2], (a.seconds * 2.0) as u64);
        for (name, c) in children.iter() {
            let log_tail = proc_usage(c.id()).map(|u| format!("{:.1} MB", u.1 as f64 / 1024.0)).unwrap_or_default();
            println!("  {name:<12} final RSS {log_tail}");
        }
        stop_nodes(&mut children, &resolved);
        while let Ok((name, l)) = log_rx.try_recv() {
            if l.contains("stopping") || l.contains("missing") || l.contains("hole") {
                println!("  [{name}] {l}");
            }
        }
        return Ok(());
    }
    let (mut l_lat, mut r_lat, mut e_lat) = (lat(level)?, lat(raw)?, lat(est)?);
    println!("bench-pipeline: {} Hz input for {:.0} s ({} samples; measured after 5 s of warm-up)", a.rate, a.seconds, n);
    println!("latency from publication of the raw sample (µs):   p50      p99      max     n");
    for (name, v) in [("  → preprocess (imu/level)", &mut l_lat), ("  → infer (yaw/raw)", &mut r_lat), ("  → smooth (yaw/estimate), end to end", &mut e_lat)] {
        let nv = v.len();
        let max = v.iter().copied().fold(f64::NAN, f64::max);
        println!("{name:<40} {:8.1} {:8.1} {:8.1} {nv:5}", percentile(v, 0.5), percentile(v, 0.99), max);
    }
    println!("source wake-up lateness (µs): p50 {:.1}, p99 {:.1}", percentile(&mut sched_late, 0.5), percentile(&mut sched_late, 0.99));
    println!("per node: CPU % of one core, RSS");
    let mut total = 0.0;
    for (((name, _), u0), u1) in children.iter().zip(&usage0).zip(&usage1) {
        if let (Some((c0, _)), Some((c1, rss))) = (u0, u1) {
            let pct = 100.0 * (c1 - c0) / wall;
            total += pct;
            println!("  {name:<12} {pct:6.2} %  {:6.1} MB", *rss as f64 / 1024.0);
        }
    }
    println!("  {:<12} {total:6.2} %  (the three stage nodes)", "total");
    stop_nodes(&mut children, &resolved);
    Ok(())
}

/// Stop the stage nodes (SIGTERM, then SIGKILL), free what a dead one left in
/// shared memory, and remove the resolved config.
fn stop_nodes(children: &mut [(&'static str, std::process::Child)], resolved: &Path) {
    for (_, c) in children.iter_mut() {
        crate::run::terminate(c);
    }
    cleanup_dead_nodes();
    let _ = std::fs::remove_file(resolved);
}
