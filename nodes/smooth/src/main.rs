//! `mountnet-smooth`: raw yaw (`mountnet/yaw/raw`) → smoothed estimate (`mountnet/yaw/estimate`).

use clap::Parser;
use mountnet_core::smoother::Smoother;
use mountnet_runtime::bus::{YAW_ESTIMATE, YAW_RAW};
use mountnet_runtime::config::PipelineFile;

/// Smoothing node: the paper's Algorithm 1 with stationary hold.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    /// Pipeline config (its `[params]` are used).
    #[arg(long, default_value = "config/pipeline.toml")]
    config: std::path::PathBuf,
}

fn main() {
    mountnet_runtime::node::node_main("smooth", || {
        let cfg = PipelineFile::load(&Args::parse().config).map_err(mountnet_runtime::node::permanent)?;
        mountnet_runtime::node::run_stage("smooth", YAW_RAW, YAW_ESTIMATE, Smoother::new(cfg.params.smoother_config()))
    })
}
