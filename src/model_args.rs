//! The estimator options shared by `estimate`, `eval` and friends.

use std::path::PathBuf;

use clap::Args;
use mountnet_core::pipeline::{EstimatorKind, ModelKind, MountnetConfig, PipelineConfig};
use mountnet_core::smoother::SmootherMode;

/// Which estimator, model and smoother to run.
#[derive(Args, Debug, Clone)]
pub struct ModelArgs {
    /// Estimator: mountnet or classical [default: classical, or mountnet
    /// with --model or --weights].
    #[arg(long)]
    pub estimator: Option<EstimatorKind>,
    /// MountNet model: default (equivariant evidence network) or paper
    /// (implies --estimator mountnet) [default: default].
    #[arg(long)]
    pub model: Option<ModelKind>,
    /// Run this weights file instead of the shipped model (implies --estimator mountnet).
    #[arg(long, value_name = "FILE")]
    pub weights: Option<PathBuf>,
    /// Smoother: auto (the estimator's own), average (the paper's Algorithm 1) or fusion.
    #[arg(long, default_value = "auto")]
    pub smoother: SmootherMode,
    /// Fusion smoother: memory of the evidence sum, seconds of driving.
    #[arg(long, value_name = "S")]
    pub fusion_memory_s: Option<f64>,
    /// Fusion smoother: re-mount threshold, degrees (180 turns re-mount detection off).
    #[arg(long, value_name = "DEG")]
    pub change_deg: Option<f64>,
    /// Fusion smoother: memory of the short evidence sum for re-mount detection, seconds.
    #[arg(long, value_name = "S")]
    pub change_memory_s: Option<f64>,
    /// Fusion smoother: steps the short sum must disagree before a re-mount is declared.
    #[arg(long, value_name = "N")]
    pub change_steps: Option<u32>,
    /// Default model: weight of the classical estimator's evidence next to the network's (0 = network alone; default 2; `mountnet.classical_weight`).
    #[arg(long, value_name = "W", allow_negative_numbers = true)]
    pub classical_weight: Option<f64>,
    /// Default model: hand over to the classical estimator once it has an estimate (the network's evidence only before; default true; `mountnet.classical_handover`).
    #[arg(long, value_name = "BOOL", action = clap::ArgAction::Set)]
    pub classical_handover: Option<bool>,
    /// Default model: the least classical confidence for the handover (0–1; default 0.15; `mountnet.handover_min_confidence`); before it a weak classical estimate is blended into the network's evidence.
    #[arg(long, value_name = "C", allow_negative_numbers = true)]
    pub handover_min_confidence: Option<f64>,
    /// Fusion smoother: evidence for the forward sign needed before the first estimate.
    #[arg(long, value_name = "E")]
    pub min_sign_evidence: Option<f64>,
    /// Fusion smoother: least confidence of the short sum for a re-mount.
    #[arg(long, value_name = "C")]
    pub change_min_confidence: Option<f64>,
    /// Classical: vertical-curvature evidence, correlation length of its 0.5 s steps (scales its variance; 0 = off, the default).
    #[arg(long, value_name = "STEPS")]
    pub vertical_correlation_steps: Option<f64>,
    /// Classical: vertical-curvature evidence, high-pass box length, seconds (≤ 12.8).
    #[arg(long, value_name = "S")]
    pub vertical_highpass_s: Option<f64>,
    /// Classical: vertical-curvature evidence, low-pass box length, seconds (≤ 3.2).
    #[arg(long, value_name = "S")]
    pub vertical_lowpass_s: Option<f64>,
    /// Classical: without turn evidence, least vote of the vertical evidence for the axis' sign.
    #[arg(long, value_name = "Z")]
    pub vertical_min_vote: Option<f64>,
    /// Set any stage parameter, as in the `[params]` table of a pipeline
    /// file: `--param classical.change_memory_s=10 --param smoother.n=20`
    /// (repeatable; applied after the other options).
    #[arg(long = "param", value_name = "KEY=VALUE")]
    pub params: Vec<String>,
}

/// Set one dotted `key=value` in a pipeline config, with the same checks as
/// a pipeline file: the key must exist and the value must have its type.
pub fn apply_param(cfg: &PipelineConfig, kv: &str) -> Result<PipelineConfig, String> {
    let (key, val) = kv.split_once('=').ok_or_else(|| format!("--param {kv}: expected KEY=VALUE, e.g. classical.memory_s=60"))?;
    let (key, val) = (key.trim(), val.trim());
    let mut root = toml::Value::try_from(cfg).map_err(|e| format!("--param {kv}: {e}"))?;
    // A TOML value (number, boolean, quoted string); anything else is a bare string.
    let value = toml::from_str::<toml::Table>(&format!("v = {val}")).ok().and_then(|mut t| t.remove("v")).unwrap_or_else(|| toml::Value::String(val.to_string()));
    let mut slot = &mut root;
    for part in key.split('.') {
        slot = slot.as_table_mut().and_then(|t| t.get_mut(part)).ok_or_else(|| format!("--param {kv}: no parameter '{key}' (keys look like classical.memory_s or smoother.change_deg)"))?;
    }
    if slot.is_table() {
        return Err(format!("--param {kv}: '{key}' is a table, not a parameter"));
    }
    *slot = value;
    let cfg = root.try_into::<PipelineConfig>().map_err(|e| format!("--param {kv}: {}", e.message()))?;
    cfg.check().map_err(|e| format!("--param {kv}: {e}"))?;
    Ok(cfg)
}

impl ModelArgs {
    /// The pipeline config these options select, and the model it runs
    /// (`None` for `classical`), read once.
    pub fn resolve(&self) -> Result<(PipelineConfig, Option<mountnet_model::weights::Model>), String> {
        let estimator = self.estimator_kind()?;
        let mut cfg = PipelineConfig { estimator, model: self.model.unwrap_or_default(), ..PipelineConfig::default() };
        cfg.smoother.mode = self.smoother;
        let sm = &mut cfg.smoother;
        sm.memory_s = self.fusion_memory_s.unwrap_or(sm.memory_s);
        sm.change_deg = self.change_deg.unwrap_or(sm.change_deg);
        sm.change_memory_s = self.change_memory_s.unwrap_or(sm.change_memory_s);
        sm.change_steps = self.change_steps.unwrap_or(sm.change_steps);
        sm.change_min_confidence = self.change_min_confidence.unwrap_or(sm.change_min_confidence);
        sm.min_sign_evidence = self.min_sign_evidence.unwrap_or(sm.min_sign_evidence);
        let cl = &mut cfg.classical;
        cl.vertical_correlation_steps = self.vertical_correlation_steps.unwrap_or(cl.vertical_correlation_steps);
        cl.vertical_highpass_s = self.vertical_highpass_s.unwrap_or(cl.vertical_highpass_s);
        cl.vertical_lowpass_s = self.vertical_lowpass_s.unwrap_or(cl.vertical_lowpass_s);
        cl.vertical_min_vote = self.vertical_min_vote.unwrap_or(cl.vertical_min_vote);
        let mn = &mut cfg.mountnet;
        mn.classical_weight = self.classical_weight.unwrap_or(mn.classical_weight);
        mn.classical_handover = self.classical_handover.unwrap_or(mn.classical_handover);
        mn.handover_min_confidence = self.handover_min_confidence.unwrap_or(mn.handover_min_confidence);
        cfg.classical.check()?;
        // The flags' own values, named as the user typed them.
        if let Some((c, p)) = self.handover_min_confidence.and_then(|c| MountnetConfig::confidence_problem(c).map(|p| (c, p))) {
            return Err(format!("--handover-min-confidence {c}: {p}"));
        }
        if let Some((w, p)) = self.classical_weight.and_then(|w| MountnetConfig::weight_problem(w).map(|p| (w, p))) {
            return Err(format!("--classical-weight {w}: {p}"));
        }
        let mut cfg = self.params.iter().try_fold(cfg, |c, kv| apply_param(&c, kv))?;
        let model = mountnet_model::load_model_for(&cfg, self.weights.as_deref())?;
        if let (Some(m), Some(_), SmootherMode::Auto) = (&model, &self.weights, cfg.smoother.mode) {
            // A weights file says its own architecture: resolve `auto` from it.
            cfg.model = mountnet_model::kind_of(m.info.arch);
        }
        Ok((cfg, model))
    }

    /// The estimator these options run: `--estimator`, else mountnet when
    /// a model or weights file is named, else classical. A model named
    /// for the classical estimator, which runs none, is refused.
    fn estimator_kind(&self) -> Result<EstimatorKind, String> {
        let wants_model = self.weights.is_some() || self.model.is_some();
        match self.estimator {
            Some(EstimatorKind::Classical) if wants_model => {
                let what = self.weights.as_ref().map_or_else(|| format!("--model {}", self.model.unwrap_or_default().name()), |w| format!("--weights {}", w.display()));
                Err(format!("{what} needs --estimator mountnet: the classical estimator runs no model"))
            }
            Some(e) => Ok(e),
            None if wants_model => Ok(EstimatorKind::Mountnet),
            None => Ok(EstimatorKind::Classical),
        }
    }

    /// A short name for reports: `classical`, `mountnet/default`, `mountnet/paper` or the weights file.
    pub fn label(&self) -> String {
        match (&self.weights, self.estimator_kind()) {
            (Some(w), _) => format!("mountnet ({})", w.display()),
            (None, Ok(EstimatorKind::Mountnet)) => format!("mountnet/{}", self.model.unwrap_or_default().name()),
            (None, _) => "classical".into(),
        }
    }
}
