//! `mountnet-record`: writes the pipeline edges chosen in `[record]` to one MCAP file.
//!
//! One JSON channel per edge (`/imu/raw`, `/imu/level`, `/yaw/raw`,
//! `/yaw/estimate`, `/health`) with a JSON schema each, zstd chunks, log time =
//! the message's `t_ns` (pipeline clock). Metadata records `pipeline` (the
//! config file's text and the resolved config) and `build` (version, model,
//! weights hash) come first. The open chunk is ended every 0.5 s, so a kill -9
//! loses less than a second (`mountnet recover` repairs such a file), and the
//! file is flushed to disk every `[record] sync_s` (2 s) on a thread of its own,
//! so a power cut loses a few seconds more ([`sync`]); on SIGTERM/SIGINT the
//! file is finished properly (summary and footer).
//!
//! If the output file already exists (a previous run, or this node's previous
//! life before the launcher restarted it), it is moved aside to
//! `<stem>.<n>.mcap` first, never overwritten. With `[record] split_s` the
//! recording is a series of finished parts instead, and `keep_mb` bounds
//! their size on disk ([`parts`]).

mod json;
mod parts;
mod recorder;
mod sync;

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use clap::Parser;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{ipc, CallbackProgression, WaitSetBuilder};
use iceoryx2::waitset::WaitSetRunResult;
use mountnet_core::message::{Health, ImuSample, LevelSample, RawYaw, YawEstimate};
use mountnet_model::ModelIdentity;
use mountnet_runtime::bus::{open_node, BusPublisher, BusSubscriber, HEALTH};
use mountnet_runtime::config::PipelineFile;

use parts::FileParts;
use recorder::{Edge, Recorder};
use sync::Syncer;

/// Longest the loop sleeps when nothing arrives (paces flushes and health reports).
pub const WAIT: Duration = Duration::from_millis(100);

/// Recording node: writes the edges chosen in `[record]` to MCAP.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    /// Pipeline config (its `[record]` and `[params]` are used; the file's text is recorded).
    #[arg(long, default_value = "config/pipeline.toml")]
    config: PathBuf,
}

/// Names the user's config file when `--config` is a launcher's resolved copy of it, so
/// that the recording keeps the text the user wrote (comments included).
pub const CONFIG_SOURCE_ENV: &str = "MOUNTNET_CONFIG_SOURCE";

/// The config file to record verbatim: [`CONFIG_SOURCE_ENV`] when set and readable, else
/// `--config`. Returns (path, text).
fn config_source(node_config: &Path, node_text: &str) -> (PathBuf, String) {
    if let Some(src) = std::env::var_os(CONFIG_SOURCE_ENV).filter(|v| !v.is_empty()).map(PathBuf::from) {
        match std::fs::read_to_string(&src) {
            Ok(t) => return (src, t),
            Err(e) => eprintln!("record: warning: {CONFIG_SOURCE_ENV}={}: cannot read ({e}); recording {} instead", src.display(), node_config.display()),
        }
    }
    (node_config.to_path_buf(), node_text.to_string())
}

/// The `pipeline` and `build` metadata records.
fn metadata(node_config: &Path, node_text: &str, cfg: &PipelineFile) -> Result<Vec<(String, BTreeMap<String, String>)>> {
    let resolved = toml::to_string(cfg).map_err(|e| anyhow!("cannot serialise the resolved config: {e}"))?;
    let started = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0);
    let (src, text) = config_source(node_config, node_text);
    let mut pipeline = BTreeMap::from([
        ("config_file".to_string(), src.display().to_string()),
        ("config_toml".to_string(), text),
        ("resolved_toml".to_string(), resolved),
        ("started_unix_s".to_string(), format!("{started:.3}")),
    ]);
    if src != node_config {
        pipeline.insert("node_config_file".to_string(), node_config.display().to_string());
    }
    // The same identity the bridge's status shows.
    let id = ModelIdentity::of(&cfg.params, cfg.model.weights.as_deref());
    let build = BTreeMap::from([
        ("mountnet_version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ("weights_fnv1a".to_string(), id.weights.to_string()),
        ("model".to_string(), id.model),
    ]);
    Ok(vec![("pipeline".to_string(), pipeline), ("build".to_string(), build)])
}

/// The subscribers of the recorded edges.
#[derive(Default)]
struct Subs {
    imu_raw: Option<BusSubscriber<ImuSample>>,
    imu_level: Option<BusSubscriber<LevelSample>>,
    yaw_raw: Option<BusSubscriber<RawYaw>>,
    yaw_estimate: Option<BusSubscriber<YawEstimate>>,
    health: Option<BusSubscriber<Health>>,
}

impl Subs {
    /// Consume the wake-ups of `e` and hand what is buffered on it to the recorder,
    /// starting the next part first where a message is due in it.
    fn drain(&self, e: Edge, rec: &mut Recorder<BufWriter<File>>, files: &mut FileParts) -> Result<usize> {
        macro_rules! go {
            ($sub:expr, $f:ident) => {
                match &$sub {
                    Some(s) => s.ack_and_drain(|m| {
                        if rec.split_due(m.t_ns) {
                            next_part(rec, files, m.t_ns)?;
                        }
                        rec.$f(m)
                    }),
                    None => Ok(0),
                }
            };
        }
        match e {
            Edge::ImuRaw => go!(self.imu_raw, imu_raw),
            Edge::ImuLevel => go!(self.imu_level, imu_level),
            Edge::YawRaw => go!(self.yaw_raw, yaw_raw),
            Edge::YawEstimate => go!(self.yaw_estimate, yaw_estimate),
            Edge::Health => go!(self.health, health),
        }
    }

    /// The event listeners of the recorded edges.
    fn listeners(&self) -> Vec<&Listener<ipc::Service>> {
        let mut v = Vec::new();
        if let Some(s) = &self.imu_raw {
            v.push(s.listener());
        }
        if let Some(s) = &self.imu_level {
            v.push(s.listener());
        }
        if let Some(s) = &self.yaw_raw {
            v.push(s.listener());
        }
        if let Some(s) = &self.yaw_estimate {
            v.push(s.listener());
        }
        if let Some(s) = &self.health {
            v.push(s.listener());
        }
        v
    }
}

/// Finish the open part and go on in a new one, from the message at `t_ns`.
fn next_part(rec: &mut Recorder<BufWriter<File>>, files: &mut FileParts, t_ns: u64) -> Result<()> {
    let done = files.current().to_path_buf();
    let out = files.open_next()?;
    let old = rec.start_part(out, t_ns).with_context(|| format!("{}: cannot start the next part", files.current().display()))?;
    let bytes = files.close(old, &done)?;
    eprintln!("record: part {} finished ({bytes} bytes); recording on in {}", done.display(), files.current().display());
    Ok(())
}

fn run(args: Args) -> Result<()> {
    let text = std::fs::read_to_string(&args.config).map_err(|e| anyhow!("{}: cannot read: {e}", args.config.display()))?;
    let cfg = PipelineFile::load(&args.config).map_err(mountnet_runtime::node::permanent)?;
    let rc = &cfg.record;
    let edges: Vec<Edge> = Edge::ALL.iter().copied().filter(|e| e.enabled(rc)).collect();
    let Some(path) = rc.file.clone().filter(|_| !edges.is_empty()) else {
        bail!("{}: nothing to record: [record] needs `file` and at least one of imu_raw, imu_level, yaw_raw, yaw_estimate, health = true", args.config.display());
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create the folder", dir.display()))?;
    }
    let node = open_node("record")?;
    let mut subs = Subs::default();
    for &e in &edges {
        match e {
            Edge::ImuRaw => subs.imu_raw = Some(BusSubscriber::new(&node, e.service())?),
            Edge::ImuLevel => subs.imu_level = Some(BusSubscriber::new(&node, e.service())?),
            Edge::YawRaw => subs.yaw_raw = Some(BusSubscriber::new(&node, e.service())?),
            Edge::YawEstimate => subs.yaw_estimate = Some(BusSubscriber::new(&node, e.service())?),
            Edge::Health => subs.health = Some(BusSubscriber::new(&node, e.service())?),
        }
    }
    // The recorder's own health report is a nicety: when the health service has no
    // publisher slot left, record without it rather than not at all.
    let health_pub = match BusPublisher::<Health>::new(&node, HEALTH) {
        Ok(p) => Some(p),
        Err(e) => {
            eprintln!("record: warning: not publishing the recorder's health: {e:#}");
            None
        }
    };
    let mut health = Health::default();
    health.set_node("record");
    // The file is created once the node is up, so a node that cannot start leaves no file.
    let mut files = FileParts::new(path.clone(), rc.split_s > 0.0, rc.keep_mb);
    let out = files.open_next()?;
    let mut syncer = match rc.sync_s {
        s if s > 0.0 => Some(
            Syncer::start(Duration::from_secs_f64(s), |(p, f): (PathBuf, File)| f.sync_data().map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", p.display()))))
                .context("cannot start the fsync thread")?,
        ),
        _ => None,
    };
    let mut rec = Recorder::new(out, &edges, metadata(&args.config, &text, &cfg)?)
        .with_context(|| format!("{}: cannot start the recording", files.current().display()))?
        .split_every(Duration::from_secs_f64(rc.split_s));

    // One WaitSet over the event listeners of every recorded edge: the loop sleeps until a
    // message arrives on any of them (no busy polling, no edge waits on another), then
    // consumes the wake-ups and drains every edge. The timeout only paces the chunk
    // flushes and the health report when nothing arrives.
    let waitset = WaitSetBuilder::new().create::<ipc::Service>().map_err(|e| anyhow!("cannot create an iceoryx2 WaitSet: {e:?}"))?;
    let listeners = subs.listeners();
    let mut guards = Vec::with_capacity(listeners.len());
    for l in listeners {
        guards.push(waitset.attach_notification(l).map_err(|e| anyhow!("cannot attach a listener to the WaitSet: {e:?}"))?);
    }
    let topics: Vec<&str> = edges.iter().map(|e| e.topic()).collect();
    eprintln!("record: ready ({} ← {})", files.current().display(), topics.join(", "));

    let mut last_report = Instant::now();
    let mut at_report = 0u64;
    let result: Result<()> = (|| {
        loop {
            match waitset.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, WAIT) {
                Ok(WaitSetRunResult::TerminationRequest) => break,
                Ok(_) => {}
                Err(e) => bail!("waiting on the WaitSet: {e:?}"),
            }
            // SIGINT, or a termination the WaitSet did not report.
            if node.wait(Duration::ZERO).is_err() {
                break;
            }
            for &e in &edges {
                subs.drain(e, &mut rec, &mut files)?;
            }
            let now = Instant::now();
            if rec.flush_if_due(now)? {
                if let Some(s) = &mut syncer {
                    s.after_write(now, || files.handle());
                }
            }
            if now.duration_since(last_report) >= Duration::from_secs(1) {
                let dt = now.duration_since(last_report).as_secs_f64();
                health.received = rec.total();
                health.published = rec.total();
                health.missing = rec.missing();
                health.t_ns = rec.t_ns;
                health.rate_hz = ((health.received - at_report) as f64 / dt) as f32;
                at_report = health.received;
                if let Some(p) = &health_pub {
                    p.send(&health)?;
                }
                health.seq += 1;
                last_report = now;
            }
        }
        // Stopping (SIGTERM/SIGINT): take what is still buffered, then finish the file.
        for &e in &edges {
            subs.drain(e, &mut rec, &mut files)?;
        }
        Ok(())
    })();
    drop(guards);
    // The last sync asked for runs to its end; the finished file is synced below.
    let synced = match syncer.take().map(Syncer::stop) {
        Some(r) => r.to_string(),
        None => "not synced to disk before the end (record.sync_s = 0)".to_string(),
    };
    if let Err(e) = result {
        // Try to finish the file; after a failed write this fails too and leaves the file
        // as it is, for `mountnet recover`.
        let how = match rec.finish() {
            Ok(_) => "the file was finished",
            Err(_) => "the file is unfinished: repair it with `mountnet recover`",
        };
        return Err(e.context(format!("{}: recording stopped ({how})", files.current().display())));
    }
    let summary = rec.summary();
    let missing = rec.missing();
    let last = files.current().to_path_buf();
    let out = rec.finish().with_context(|| format!("{}: cannot finish", last.display()))?;
    let bytes = files.close(out, &last)?;
    let plural = |n: u32, what: &str| format!("{n} {what}{}", if n == 1 { "" } else { "s" });
    let (parts, all) = match (files.opened, files.removed) {
        (_, _) if rc.split_s == 0.0 => (String::new(), ":"),
        (n, 0) => (format!("{} written, the last ", plural(n, "part")), "; all parts:"),
        (n, r) => (format!("{} written, {} removed by keep_mb, the last ", plural(n, "part"), plural(r, "old part")), "; all parts:"),
    };
    eprintln!("record: stopping ({parts}{} finished, {bytes} bytes{all} {summary}; {missing} missing by sequence; {synced})", last.display());
    Ok(())
}

fn main() {
    mountnet_runtime::node::node_main("record", || run(Args::parse()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classical_estimator_has_no_weights() {
        let id = ModelIdentity::of(&mountnet_core::pipeline::PipelineConfig::default(), None);
        assert_eq!(id.model, "classical");
        assert_eq!(id.weights.to_string(), "none (classical estimator has no weights)");
        assert_eq!(id.to_string(), "classical (no weights)");
    }
}
