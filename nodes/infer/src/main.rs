//! `mountnet-infer`: levelled 20 Hz (`mountnet/imu/level`) → raw yaw at 2 Hz (`mountnet/yaw/raw`).

use anyhow::anyhow;
use clap::Parser;
use mountnet_core::pipeline::InferStage;
use mountnet_model::{load_model_checked, make_estimator_from};
use mountnet_runtime::bus::{IMU_LEVEL, YAW_RAW};
use mountnet_runtime::config::PipelineFile;

/// Inference node: 5 s windows every 0.5 s through the configured estimator.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    /// Pipeline config (its `[params]` are used).
    #[arg(long, default_value = "config/pipeline.toml")]
    config: std::path::PathBuf,
}

fn main() {
    mountnet_runtime::node::node_main("infer", || {
        let cfg = PipelineFile::load(&Args::parse().config).map_err(mountnet_runtime::node::permanent)?;
        // The `[model]` weights file, or the weights built in for `params.model`.
        let model = load_model_checked(&cfg.params, cfg.model.weights.as_deref()).map_err(|e| anyhow!(e))?;
        let est = make_estimator_from(&cfg.params, model.as_ref()).map_err(|e| anyhow!(e))?;
        mountnet_runtime::node::run_stage("infer", IMU_LEVEL, YAW_RAW, InferStage::new(est, cfg.params.motion))
    })
}
