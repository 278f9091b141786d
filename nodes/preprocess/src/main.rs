//! `mountnet-preprocess`: raw IMU (`mountnet/imu/raw`) → levelled 20 Hz (`mountnet/imu/level`),
//! with the level state kept in `[state] level_file` across restarts if it is set.

use clap::Parser;
use mountnet_core::pipeline::KeptPreprocessor;
use mountnet_core::preprocess::Preprocessor;
use mountnet_runtime::bus::{IMU_LEVEL, IMU_RAW};
use mountnet_runtime::config::PipelineFile;

/// Preprocessing node: low-pass, resample to 20 Hz, level, subtract g.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    /// Pipeline config (its `[params]` are used).
    #[arg(long, default_value = "config/pipeline.toml")]
    config: std::path::PathBuf,
}

fn main() {
    mountnet_runtime::node::node_main("preprocess", || {
        let cfg = PipelineFile::load(&Args::parse().config).map_err(mountnet_runtime::node::permanent)?;
        match cfg.state.level_file {
            Some(file) => {
                let (stage, line) = KeptPreprocessor::open(cfg.params.preprocess, file);
                eprintln!("preprocess: {line}");
                mountnet_runtime::node::run_stage("preprocess", IMU_RAW, IMU_LEVEL, stage)
            }
            None => mountnet_runtime::node::run_stage("preprocess", IMU_RAW, IMU_LEVEL, Preprocessor::new(cfg.params.preprocess)),
        }
    })
}
