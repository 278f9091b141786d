//! The estimator options shared by `estimate`, `eval` and friends.

use std::path::PathBuf;

use clap::Args;
use mountnet_core::estimator::Estimator;
use mountnet_core::pipeline::{EstimatorKind, ModelKind, PipelineConfig};
use mountnet_core::smoother::SmootherMode;

/// Which estimator, model and smoother to run.
#[derive(Args, Debug, Clone)]
pub struct ModelArgs {
    /// Estimator: mountnet or classical.
    #[arg(long, default_value = "classical")]
    pub estimator: EstimatorKind,
    /// MountNet model: default (equivariant evidence network) or paper.
    #[arg(long, default_value = "default")]
    pub model: ModelKind,
    /// Run this weights file instead of the shipped model (implies --estimator mountnet).
    #[arg(long, value_name = "FILE")]
    pub weights: Option<PathBuf>,
    /// Smoother: auto (the estimator's own), average (the paper's Algorithm 1) or fusion.
    #[arg(long, default_value = "auto")]
    pub smoother: SmootherMode,
}

impl ModelArgs {
    /// The pipeline config these options select.
    pub fn config(&self) -> PipelineConfig {
        let mut cfg = PipelineConfig::default();
        cfg.estimator = if self.weights.is_some() { EstimatorKind::Mountnet } else { self.estimator };
        cfg.model = self.model;
        cfg.smoother.mode = self.smoother;
        if let (Some(w), SmootherMode::Auto) = (&self.weights, self.smoother) {
            // A weights file says its own architecture: resolve `auto` from it.
            if let Ok(m) = mountnet_model::weights::Model::load(w) {
                cfg.model = match m.info.arch {
                    mountnet_model::arch::Arch::Paper => ModelKind::Paper,
                    mountnet_model::arch::Arch::Equivariant => ModelKind::Default,
                };
            }
        }
        cfg
    }

    /// Build the estimator (checks the weights once, up front).
    pub fn make(&self, cfg: &PipelineConfig) -> Result<Box<dyn Estimator>, String> {
        mountnet_model::make_estimator_with(cfg, self.weights.as_deref())
    }

    /// A short name for reports: `classical`, `mountnet/default`, `mountnet/paper` or the weights file.
    pub fn label(&self) -> String {
        match (&self.weights, self.config().estimator) {
            (Some(w), _) => format!("mountnet ({})", w.display()),
            (None, EstimatorKind::Classical) => "classical".into(),
            (None, EstimatorKind::Mountnet) => format!("mountnet/{:?}", self.model).to_lowercase(),
        }
    }
}
