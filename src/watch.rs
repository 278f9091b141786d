//! `mountnet watch`: a terminal view of live estimates over Zenoh.

use std::collections::BTreeMap;
use std::io::Write;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use clap::Args;
use mountnet_bridge::{check_vehicle, vehicle_of, YawJson};
use zenoh::Wait;

use crate::zenoh_args::ZenohArgs;

/// Watch the live yaw estimate of one vehicle or a fleet.
#[derive(Args, Debug)]
pub struct WatchArgs {
    /// Vehicle id.
    #[arg(long, conflicts_with = "all")]
    pub vehicle: Option<String>,
    /// Every vehicle.
    #[arg(long)]
    pub all: bool,
    /// Print one plain line per update instead of redrawing (for logs and tests).
    #[arg(long)]
    pub lines: bool,
    /// Stop after this many updates.
    #[arg(long)]
    pub count: Option<u64>,
    /// Stop after this many seconds.
    #[arg(long)]
    pub seconds: Option<f64>,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

const BARS: [char; 8] = ['▁', '▂', '▃', '▄', '▅', '▆', '▇', '█'];

/// A sparkline of angles in (-180, 180].
pub fn sparkline(v: &[f64]) -> String {
    if v.is_empty() {
        return String::new();
    }
    let (lo, hi) = v.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    let span = (hi - lo).max(1.0);
    v.iter().map(|x| BARS[(((x - lo) / span) * 7.0).round() as usize]).collect()
}

struct Row {
    last: YawJson,
    history: Vec<f64>,
    updates: u64,
}

/// Run the command.
pub fn run(a: WatchArgs) -> Result<()> {
    let sel = match (&a.vehicle, a.all) {
        (Some(v), _) => {
            check_vehicle(v).map_err(|e| anyhow!(e))?;
            format!("mountnet/{v}/yaw")
        }
        (None, true) => "mountnet/*/yaw".to_string(),
        (None, false) => return Err(anyhow!("choose --vehicle ID or --all")),
    };
    let session = a.zenoh.open()?;
    let sub = session.declare_subscriber(&sel).wait().map_err(|e| anyhow!("subscribe {sel}: {e}"))?;
    let mut rows: BTreeMap<String, Row> = BTreeMap::new();
    let start = Instant::now();
    let mut total = 0u64;
    let mut out = std::io::stdout();
    let mut last_draw = Instant::now() - Duration::from_secs(1);
    if !a.lines {
        eprintln!("watching {sel} (Ctrl-C to stop)");
    }
    loop {
        if a.seconds.is_some_and(|s| start.elapsed().as_secs_f64() > s) || a.count.is_some_and(|c| total >= c) {
            break;
        }
        let sample = match sub.recv_timeout(Duration::from_millis(200)) {
            Ok(Some(s)) => s,
            Ok(None) => continue,
            Err(e) => return Err(anyhow!("subscriber closed: {e}")),
        };
        let key = sample.key_expr().as_str().to_string();
        let Some(vehicle) = vehicle_of(&key).map(str::to_string) else { continue };
        let y: YawJson = match serde_json::from_slice(&sample.payload().to_bytes()) {
            Ok(y) => y,
            Err(e) => {
                eprintln!("{key}: not a yaw message: {e}");
                continue;
            }
        };
        total += 1;
        let row = rows.entry(vehicle.clone()).or_insert(Row { last: y.clone(), history: Vec::new(), updates: 0 });
        if let Some(d) = y.yaw_deg {
            row.history.push(d);
            if row.history.len() > 40 {
                row.history.remove(0);
            }
        }
        row.last = y;
        row.updates += 1;
        if a.lines {
            let r = &row.last;
            writeln!(out, "{vehicle} t={:.1}s yaw={} state={} confidence={:.2}", r.t_s, r.yaw_deg.map(|d| format!("{d:+.1}°")).unwrap_or("-".into()), r.state, r.confidence)?;
        } else if last_draw.elapsed() > Duration::from_millis(250) {
            last_draw = Instant::now();
            write!(out, "\x1b[2J\x1b[H{:<16} {:>8} {:>8} {:<11} {:>5} {:>7}  {}\n", "vehicle", "t (s)", "yaw", "state", "conf", "updates", "yaw, last 20 s")?;
            for (v, r) in &rows {
                let l = &r.last;
                writeln!(out, "{v:<16} {:>8.1} {:>8} {:<11} {:>5.2} {:>7}  {}", l.t_s, l.yaw_deg.map(|d| format!("{d:+.1}°")).unwrap_or("-".into()), l.state, l.confidence, r.updates, sparkline(&r.history))?;
            }
        }
        out.flush()?;
    }
    Ok(())
}
