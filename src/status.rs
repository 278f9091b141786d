//! `mountnet status`: what a vehicle's bridge says of its pipeline (the
//! `mountnet/<v>/status` queryable): version, estimator and weights, resets,
//! the latest estimate and the config it runs.

use std::time::Duration;

use anyhow::{anyhow, bail, Result};
use clap::Args;
use mountnet_bridge::{check_vehicle, StatusJson};
use zenoh::Wait;

use crate::zenoh_args::ZenohArgs;

/// Ask a vehicle over Zenoh what it runs and what it estimates now.
#[derive(Args, Debug)]
pub struct StatusArgs {
    /// Vehicle id (the bridge's `[bridge] vehicle`).
    #[arg(long)]
    pub vehicle: String,
    /// Print the status as the bridge sent it (one JSON object).
    #[arg(long)]
    pub json: bool,
    /// Also print the pipeline config the vehicle runs.
    #[arg(long, conflicts_with = "json")]
    pub config: bool,
    /// Seconds to wait for the answer.
    #[arg(long, default_value_t = 5.0)]
    pub timeout: f64,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// The vehicle's status, if it answers `key` within `timeout`.
pub fn status(session: &zenoh::Session, key: &str, timeout: Duration) -> Result<Option<StatusJson>> {
    let replies = session.get(key).timeout(timeout).wait().map_err(|e| anyhow!("query {key}: {e}"))?;
    let Ok(reply) = replies.recv() else { return Ok(None) };
    let sample = reply.result().map_err(|e| anyhow!("{key}: the vehicle answered with an error: {}", e.payload().try_to_string().unwrap_or_default()))?;
    let s = serde_json::from_slice(&sample.payload().to_bytes()).map_err(|e| anyhow!("{key}: not a mountnet status ({e}): is the bridge of another version?"))?;
    Ok(Some(s))
}

/// The error when vehicle `v` does not answer through `connect` within `timeout_s`.
pub fn no_answer(v: &str, connect: &str, timeout_s: f64) -> String {
    format!("no vehicle '{v}' answered mountnet/{v}/status through {connect} within {timeout_s} s: is its bridge running ([bridge] enabled = true, vehicle = \"{v}\"), and may this client query it?")
}

fn deg(d: Option<f64>) -> String {
    d.map_or("-".to_string(), |d| format!("{d:+.1}°"))
}

/// Run the command.
pub fn run(a: StatusArgs) -> Result<()> {
    check_vehicle(&a.vehicle).map_err(|e| anyhow!(e))?;
    if !(a.timeout.is_finite() && a.timeout > 0.0) {
        bail!("--timeout: expected seconds > 0, got {}", a.timeout);
    }
    let v = &a.vehicle;
    let session = a.zenoh.open()?;
    let Some(s) = status(&session, &format!("mountnet/{v}/status"), Duration::from_secs_f64(a.timeout))? else {
        bail!(no_answer(v, &a.zenoh.connect, a.timeout));
    };
    if a.json {
        println!("{}", serde_json::to_string(&s)?);
        return Ok(());
    }
    let resets = if s.resets == 1 { "1 reset".to_string() } else { format!("{} resets", s.resets) };
    // The model's identity names the estimator too: "classical (no weights)", "default (weights …)".
    println!("{}: mountnet {} running {}, {resets} since its bridge started", s.vehicle, s.version, s.model_hash);
    match &s.estimate {
        Some(e) => println!(
            "  estimate at t = {:.1} s: yaw {}, {}, confidence {:.2}, roll {}, pitch {}, {} updates",
            e.t_s,
            deg(e.yaw_deg),
            e.state,
            e.confidence,
            deg(e.roll_deg),
            deg(e.pitch_deg),
            e.n
        ),
        None => println!("  no estimate yet"),
    }
    if a.config {
        println!("  config:\n{}", s.config.lines().map(|l| format!("    {l}")).collect::<Vec<_>>().join("\n"));
    }
    Ok(())
}
