//! `mountnet reset`: make a vehicle re-learn its mounting, after the box was
//! re-mounted (like u-blox's UBX-ESF-RESETALG).
//!
//! Any Zenoh client can put on `mountnet/<v>/cmd/reset`; this command also
//! checks that the reset took effect, in two steps: the bridge's status counts
//! the resets it passed to the stage nodes, and the smoother's update count of
//! the next estimates starts again.

use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Result};
use clap::Args;
use mountnet_bridge::{check_vehicle, YawJson};
use zenoh::Wait;

use crate::status::status;
use crate::zenoh_args::ZenohArgs;

/// Reset a vehicle's alignment over Zenoh and wait until it has taken effect.
#[derive(Args, Debug)]
pub struct ResetArgs {
    /// Vehicle id (the bridge's `[bridge] vehicle`).
    #[arg(long)]
    pub vehicle: String,
    /// Seconds to wait for each step: the status answer, the bridge's count of
    /// resets, the restarted estimate.
    #[arg(long, default_value_t = 5.0)]
    pub timeout: f64,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// Run the command.
pub fn run(a: ResetArgs) -> Result<()> {
    check_vehicle(&a.vehicle).map_err(|e| anyhow!(e))?;
    if !(a.timeout.is_finite() && a.timeout > 0.0) {
        bail!("--timeout: expected seconds > 0, got {}", a.timeout);
    }
    let (v, timeout) = (&a.vehicle, Duration::from_secs_f64(a.timeout));
    let session = a.zenoh.open()?;
    let status_key = format!("mountnet/{v}/status");
    let Some(before) = status(&session, &status_key, timeout)? else {
        bail!(crate::status::no_answer(v, &a.zenoh.connect, a.timeout));
    };
    let n_before = before.estimate.as_ref().map_or(0, |e| e.n);
    let yaw = session.declare_subscriber(format!("mountnet/{v}/yaw")).wait().map_err(|e| anyhow!("subscribe mountnet/{v}/yaw: {e}"))?;
    session.put(format!("mountnet/{v}/cmd/reset"), "").wait().map_err(|e| anyhow!("put mountnet/{v}/cmd/reset: {e}"))?;

    // 1. The bridge has passed it on to the stage nodes.
    let deadline = Instant::now() + timeout;
    let resets = loop {
        match status(&session, &status_key, timeout)? {
            Some(s) if s.resets > before.resets => break s.resets,
            _ if Instant::now() >= deadline => bail!(
                "{v}: the bridge did not pass the reset on within {} s (its count of resets stays at {}): a router's access control may not let this client send commands (config/zenoh-router-acl.json5 lets only vehicles send them)",
                a.timeout,
                before.resets
            ),
            _ => std::thread::sleep(Duration::from_millis(100)),
        }
    };
    // 2. The estimates start again: the smoother's count falls back (or, if there was
    // no estimate before, the first one comes).
    let deadline = Instant::now() + timeout;
    let mut seen = 0u64;
    let restarted = loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break None;
        }
        let Ok(Some(sample)) = yaw.recv_timeout(left) else { break None };
        let Ok(e) = serde_json::from_slice::<YawJson>(&sample.payload().to_bytes()) else { continue };
        seen += 1;
        if n_before == 0 || e.n < n_before {
            break Some(e);
        }
    };
    let Some(e) = restarted else {
        bail!(
            "{v}: the bridge passed the reset on (reset #{resets}), but {} within {} s: is the pipeline running?",
            if seen == 0 { "no estimate came".to_string() } else { format!("the {seen} estimates that came did not restart (the smoother's count stays ≥ {n_before})") },
            a.timeout
        );
    };
    println!(
        "{v}: alignment reset (reset #{resets} since its bridge started); the estimates restarted at t = {:.1} s ({}, {} updates, before {n_before}). The angle comes back after about 5 s of driving.",
        e.t_s, e.state, e.n
    );
    Ok(())
}
