//! MountNet in candle: the networks, the training data, training, weights
//! files, and the `mountnet` estimator that the pipeline and the tools run.
//!
//! - [`arch`]: the paper's CNN ([`arch::PaperNet`]) and the default
//!   rotation-equivariant evidence network ([`arch::EquiNet`]);
//! - [`features`]: network inputs from a levelled window;
//! - [`dataset`]: drives → preprocessed tracks, the split, augmentation;
//! - [`synth`]: synthetic drives (vehicle dynamics + MEMS sensor model);
//! - [`train`]: the training loop;
//! - [`weights`]: weights files with checked metadata;
//! - [`estimator`]: [`estimator::MountnetEstimator`];
//! - [`fast`]: the allocation-free forward pass the estimator runs.
//!
//! The shipped weights (`models/`) are embedded in the binary; see
//! [`make_estimator`].

#![warn(missing_docs)]

pub mod arch;
pub mod dataset;
pub mod estimator;
pub mod fast;
pub mod features;
pub mod synth;
pub mod train;
pub mod weights;

use std::path::Path;

use mountnet_core::estimator::Estimator;
use mountnet_core::pipeline::{EstimatorKind, ModelKind, PipelineConfig};

use estimator::MountnetEstimator;
use weights::{Model, ModelError};

/// The shipped default model's weights (`models/mountnet-default.safetensors`).
pub static DEFAULT_WEIGHTS: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/mountnet-default.safetensors"));
/// The shipped paper model's weights (`models/mountnet-paper.safetensors`).
pub static PAPER_WEIGHTS: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/mountnet-paper.safetensors"));

/// The shipped model of kind `kind`.
pub fn shipped_model(kind: ModelKind) -> Result<Model, ModelError> {
    match kind {
        ModelKind::Default => Model::from_bytes(DEFAULT_WEIGHTS, "embedded models/mountnet-default.safetensors"),
        ModelKind::Paper => Model::from_bytes(PAPER_WEIGHTS, "embedded models/mountnet-paper.safetensors"),
    }
}

/// The model the config asks for: `weights` when given, else the shipped one.
pub fn load_model(cfg: &PipelineConfig, weights: Option<&Path>) -> Result<Model, ModelError> {
    match weights {
        Some(p) => Model::load(p),
        None => shipped_model(cfg.model),
    }
}

/// Build the configured estimator (`classical` from the core library,
/// `mountnet` with the shipped weights); an
/// [`mountnet_core::pipeline::EstimatorFactory`].
pub fn make_estimator(cfg: &PipelineConfig) -> Result<Box<dyn Estimator>, String> {
    make_estimator_from(cfg, load_model_for(cfg, None)?.as_ref())
}

/// The model a config runs, loaded once: `None` for `classical`, else the
/// weights file or the shipped model (an error names the file).
pub fn load_model_for(cfg: &PipelineConfig, weights: Option<&Path>) -> Result<Option<Model>, String> {
    match cfg.estimator {
        EstimatorKind::Classical => Ok(None),
        EstimatorKind::Mountnet => load_model(cfg, weights).map(Some).map_err(|e| e.to_string()),
    }
}

/// The [`ModelKind`] whose network a weights file of `arch` holds.
pub fn kind_of(arch: arch::Arch) -> ModelKind {
    match arch {
        arch::Arch::Paper => ModelKind::Paper,
        arch::Arch::Equivariant => ModelKind::Default,
    }
}

/// [`load_model_for`], and a weights file's architecture must be the one
/// `cfg.model` names (a pipeline file's `[model] weights`: its smoother
/// follows `params.model`, so the two must agree). The error names the file.
pub fn load_model_checked(cfg: &PipelineConfig, weights: Option<&Path>) -> Result<Option<Model>, String> {
    let model = load_model_for(cfg, weights)?;
    if let (Some(m), Some(p)) = (&model, weights) {
        let kind = kind_of(m.info.arch);
        if kind != cfg.model {
            return Err(format!("{}: holds a {} model, but params.model is \"{}\": set model = \"{}\" in [params]", p.display(), m.info.arch.name(), cfg.model.name(), kind.name()));
        }
    }
    Ok(model)
}

/// The configured estimator around a model loaded once (`None` for
/// `classical`; see [`load_model_for`]), with the classical estimator inside
/// the default model as `cfg.mountnet` says ([`MountnetEstimator::from_config`]).
/// For callers that build many estimators (one per eval run).
pub fn make_estimator_from(cfg: &PipelineConfig, model: Option<&Model>) -> Result<Box<dyn Estimator>, String> {
    match (cfg.estimator, model) {
        (EstimatorKind::Classical, _) => mountnet_core::pipeline::make_estimator(cfg),
        (EstimatorKind::Mountnet, Some(m)) => Ok(Box::new(MountnetEstimator::from_config(m.clone(), cfg.classical, cfg.mountnet))),
        (EstimatorKind::Mountnet, None) => Err("the mountnet estimator needs a model".into()),
    }
}

/// Which estimator and weights a config runs, for recordings (the recorder's
/// `build` metadata) and status queries (the bridge).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ModelIdentity {
    /// `"classical"`, `"mountnet/<architecture>"`, or `"mountnet"` when the
    /// weights could not be loaded.
    pub model: String,
    /// The weights that run.
    pub weights: WeightsIdentity,
}

/// The weights part of a [`ModelIdentity`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum WeightsIdentity {
    /// The classical estimator has no weights.
    None,
    /// [`Model::hash`]: FNV-1a over the f32 values of the sorted tensors, 16 hex digits.
    Fnv1a(String),
    /// The weights could not be loaded: why.
    Unloadable(String),
}

impl ModelIdentity {
    /// The identity of what `cfg` runs: the embedded weights of `cfg.model`,
    /// or the `weights` file.
    pub fn of(cfg: &PipelineConfig, weights: Option<&Path>) -> ModelIdentity {
        match cfg.estimator {
            EstimatorKind::Classical => ModelIdentity { model: "classical".into(), weights: WeightsIdentity::None },
            EstimatorKind::Mountnet => match load_model(cfg, weights) {
                Ok(m) => ModelIdentity { model: format!("mountnet/{}", m.info.arch.name()), weights: WeightsIdentity::Fnv1a(m.hash()) },
                Err(e) => ModelIdentity { model: "mountnet".into(), weights: WeightsIdentity::Unloadable(e.to_string()) },
            },
        }
    }
}

impl std::fmt::Display for WeightsIdentity {
    /// The hash, `none (classical estimator has no weights)` or `unloadable: …`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WeightsIdentity::None => f.write_str("none (classical estimator has no weights)"),
            WeightsIdentity::Fnv1a(h) => f.write_str(h),
            WeightsIdentity::Unloadable(e) => write!(f, "unloadable: {e}"),
        }
    }
}

impl std::fmt::Display for ModelIdentity {
    /// One line: `"mountnet/<model> <hash>"`, `"classical (no weights)"` or
    /// `"mountnet (unloadable: …)"`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.weights {
            WeightsIdentity::None => write!(f, "{} (no weights)", self.model),
            WeightsIdentity::Fnv1a(h) => write!(f, "{} {h}", self.model),
            WeightsIdentity::Unloadable(e) => write!(f, "{} (unloadable: {e})", self.model),
        }
    }
}
