//! `mountnet-acquire`: the source node. Publishes raw IMU samples on `mountnet/imu/raw`.
//!
//! The config's `[source]` picks the source:
//!
//! - `kind = "replay"` ([`replay`]): a recorded drive with its own clock;
//! - `kind = "serial"` ([`serial`]): a WitMotion BWT61CL on a serial port,
//!   stamped with the host's monotonic clock, reconnecting by itself.

mod replay;
mod serial;

use clap::Parser;
use mountnet_runtime::config::{PipelineFile, SourceConfig};

/// Acquisition node: replay a recorded drive, or read a WitMotion BWT61CL on a serial port.
///
/// Publishes raw IMU samples on mountnet/imu/raw. The config's [source] picks the source:
/// kind = "replay" (file, speed) or kind = "serial" (port, baud; baud = 0 probes 115200
/// then 9600). A serial device that goes away is reopened with backoff until the node is
/// stopped (SIGINT/SIGTERM, exit 0); counters are logged every 5 s and at exit.
#[derive(Parser)]
#[command(version)]
struct Args {
    /// Pipeline config (its `[source]` is used).
    #[arg(long, default_value = "config/pipeline.toml")]
    config: std::path::PathBuf,
    /// Subscribers to wait for before the first sample (a subscriber misses samples sent
    /// before it connected). A replay fails after 20 s without them; a serial source waits
    /// until they come and only then opens the port. 0 = do not wait.
    #[arg(long, default_value_t = 1)]
    wait_subscribers: usize,
    /// Replay only: start at the first sample at or after this time, ns (the
    /// launcher passes it when it restarts a crashed source).
    #[arg(long)]
    resume_at_ns: Option<u64>,
}

fn main() {
    mountnet_runtime::node::node_main("acquire", || {
        let args = Args::parse();
        let cfg = PipelineFile::load(&args.config).map_err(mountnet_runtime::node::permanent)?;
        match cfg.source {
            SourceConfig::Replay { file, speed, stage } => replay::run(&file, speed, &stage, args.wait_subscribers, args.resume_at_ns),
            SourceConfig::Serial { port, baud } => serial::run(&port, baud, args.wait_subscribers),
        }
    })
}
