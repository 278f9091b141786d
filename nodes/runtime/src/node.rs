//! The event loop every stage node runs: subscribe, push through the stage,
//! publish, report health; until SIGINT/SIGTERM.

use std::time::{Duration, Instant};

use anyhow::Result;
use iceoryx2::prelude::ZeroCopySend;
use mountnet_core::message::{Command, Health, COMMAND_RESET_ALIGNMENT};
use mountnet_core::pipeline::Stage;

use crate::bus::{open_node, BusPublisher, BusSubscriber, CMD, HEALTH};
use crate::{GapCounter, TimeGapDetector};

/// Something that carries a sequence number and a time (every message does).
pub trait Stamped {
    /// Sequence number.
    fn seq(&self) -> u64;
    /// Time on the pipeline clock.
    fn t_ns(&self) -> u64;
}

macro_rules! stamped {
    ($($t:ty),*) => {$(
        impl Stamped for $t {
            fn seq(&self) -> u64 { self.seq }
            fn t_ns(&self) -> u64 { self.t_ns }
        }
    )*};
}
stamped!(mountnet_core::message::ImuSample, mountnet_core::message::LevelSample, mountnet_core::message::RawYaw, mountnet_core::message::YawEstimate, Health);

/// Run `stage` as a node: messages from `input` go through it and out on `output`.
/// Sequence gaps on the input are counted, logged and reported on `mountnet/health`.
pub fn run_stage<S>(name: &str, input: &str, output: &str, mut stage: S) -> Result<()>
where
    S: Stage,
    S::In: ZeroCopySend + Copy + std::fmt::Debug + Stamped + 'static,
    S::Out: ZeroCopySend + Copy + std::fmt::Debug + 'static,
{
    let node = open_node(name)?;
    let sub = BusSubscriber::<S::In>::new(&node, input)?;
    let publ = BusPublisher::<S::Out>::new(&node, output)?;
    let health_pub = BusPublisher::<Health>::new(&node, HEALTH)?;
    let commands = BusSubscriber::<Command>::new(&node, CMD)?;
    let mut out: Vec<S::Out> = Vec::with_capacity(64);
    let mut gaps = GapCounter::default();
    let mut holes = TimeGapDetector::default();
    let mut health = Health::default();
    health.set_node(name);
    let mut last_report = Instant::now();
    let mut received_at_report = 0u64;
    eprintln!("{name}: ready ({input} → {output})");
    while node.wait(Duration::ZERO).is_ok() {
        sub.wait_and_drain(crate::bus::SUBSCRIBER_POLL, |m| {
            health.received += 1;
            health.t_ns = m.t_ns();
            let restarts = gaps.restarts;
            let missed = gaps.observe(m.seq());
            if missed > 0 {
                eprintln!("{name}: {missed} message(s) missing on {input} before seq {}", m.seq());
            }
            if gaps.restarts > restarts {
                eprintln!("{name}: {input} restarted upstream (sequence went back to {})", m.seq());
            }
            if let Some((hole, n)) = holes.observe(m.t_ns()) {
                eprintln!("{name}: hole of {:.2} s on {input} (about {n} message(s) missing) before t = {:.2} s", hole as f64 * 1e-9, m.t_ns() as f64 * 1e-9);
            }
            out.clear();
            stage.push(m, &mut out);
            for o in &out {
                publ.send(o)?;
                health.published += 1;
            }
            Ok(())
        })?;
        commands.drain(|c| {
            if c.kind == COMMAND_RESET_ALIGNMENT {
                stage.reset_alignment();
                eprintln!("{name}: alignment reset (command {})", c.seq);
            }
            Ok(())
        })?;
        if last_report.elapsed() >= Duration::from_secs(1) {
            let dt = last_report.elapsed().as_secs_f64();
            health.missing = gaps.missing + holes.missing;
            health.rate_hz = ((health.received - received_at_report) as f64 / dt) as f32;
            received_at_report = health.received;
            health_pub.send(&health)?;
            health.seq += 1;
            last_report = Instant::now();
            if let Some(line) = stage.persist(false) {
                eprintln!("{name}: {line}");
            }
        }
    }
    if let Some(line) = stage.persist(true) {
        eprintln!("{name}: {line}");
    }
    eprintln!("{name}: stopping ({} in, {} out, {} missing by sequence, {} in {} time hole(s), {} upstream restart(s))", health.received, health.published, gaps.missing, holes.missing, holes.holes, gaps.restarts);
    if let Some(s) = stage.summary() {
        eprintln!("{name}: {s}");
    }
    Ok(())
}

/// Exit status of a node that failed in a way a restart cannot fix (a
/// missing or corrupt input file, a bad config): `EX_CONFIG` of sysexits.h.
/// The launcher stops the pipeline instead of restarting the node.
pub const EXIT_PERMANENT: i32 = 78;

/// An error that a restart cannot fix; see [`permanent`].
#[derive(Debug)]
pub struct Permanent(pub anyhow::Error);

impl std::fmt::Display for Permanent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:#}", self.0)
    }
}

impl std::error::Error for Permanent {}

/// Mark an error as permanent: the node exits with [`EXIT_PERMANENT`].
pub fn permanent(e: impl Into<anyhow::Error>) -> anyhow::Error {
    anyhow::Error::new(Permanent(e.into()))
}

/// The `main` of a node: run `f`, print a one-line error and exit 1 on
/// failure, or [`EXIT_PERMANENT`] when the error is [`permanent`].
pub fn node_main(name: &str, f: impl FnOnce() -> Result<()>) {
    if let Err(e) = f() {
        eprintln!("{name}: error: {e:#}");
        let code = if e.chain().any(|c| c.is::<Permanent>()) { EXIT_PERMANENT } else { 1 };
        std::process::exit(code);
    }
}
