//! Stages and their composition. A stage is a struct with `push(input, out)`
//! and no I/O. The offline tools chain them with function calls
//! ([`Pipeline`]); the live nodes run one stage each over shared memory.

use serde::{Deserialize, Serialize};

use crate::estimator::{Classical, ClassicalConfig, Estimator, PullAways};
use crate::message::{ImuSample, LevelSample, RawYaw, YawEstimate, RAW_FLAG_ACCUMULATED, RAW_FLAG_MOVING, RAW_FLAG_REMOUNT, RAW_FLAG_VALID, RAW_FLAG_WINDOW};
use crate::level::{LevelState, WarmStart, LEVEL_STATE_MIN_S};
use crate::preprocess::{PreprocessConfig, PreprocessStats, Preprocessor};
use crate::smoother::{Smoother, SmootherConfig, SmootherMode, CLASSICAL_N, DEFAULT_MODEL_MEMORY_S, FUSION_MEMORY_S, MAX_N};
use crate::window::{MotionConfig, Step, Window, Windower, YawRateBias};

/// A pipeline stage: one input in, zero or more outputs appended to `out`.
/// Implementations must not allocate per call once `out` has capacity.
pub trait Stage {
    /// Input message.
    type In;
    /// Output message.
    type Out;
    /// Process one input.
    fn push(&mut self, input: &Self::In, out: &mut Vec<Self::Out>);
    /// Forget the learned alignment (a reset command); stages without one ignore it.
    fn reset_alignment(&mut self) {}
    /// What the stage learned about its input, for the node's last log line
    /// (not called on the hot path); none for most stages.
    fn summary(&self) -> Option<String> {
        None
    }
    /// Save what the stage learned that should outlive the process; the node
    /// calls it about once a second, and with `stopping` when it stops. A
    /// line for the log when there is something to say (not every save).
    /// Nothing for most stages.
    fn persist(&mut self, stopping: bool) -> Option<String> {
        let _ = stopping;
        None
    }
}

impl Stage for Preprocessor {
    type In = ImuSample;
    type Out = LevelSample;
    fn push(&mut self, input: &ImuSample, out: &mut Vec<LevelSample>) {
        Preprocessor::push(self, input, out)
    }

    fn summary(&self) -> Option<String> {
        Some(Preprocessor::summary(self))
    }
}

/// Seconds of levelling between two saves of the level state.
pub const LEVEL_STATE_SAVE_EVERY_S: f64 = 30.0;

/// Whether a level state is due for saving, `last_saved_s` being the
/// `levelled_s` of the last save: the first one as soon as there is a state,
/// then every [`LEVEL_STATE_SAVE_EVERY_S`] of levelling.
pub fn level_save_due(last_saved_s: Option<f64>, state: &LevelState) -> bool {
    last_saved_s.is_none_or(|t| state.levelled_s >= t + LEVEL_STATE_SAVE_EVERY_S)
}

/// The preprocessing stage with its level state kept in a file: read at
/// start (a warm start of the levelling), written every
/// [`LEVEL_STATE_SAVE_EVERY_S`] of levelling once the filter has settled, and
/// when the node stops. The cadence counts data time, not wall time, so a
/// replay saves at the same samples every run.
pub struct KeptPreprocessor {
    pre: Preprocessor,
    file: std::path::PathBuf,
    saved_at_s: Option<f64>,
    outcome_told: bool,
    failure_told: bool,
}

impl KeptPreprocessor {
    /// Build the stage and warm-start it from `file` if it holds a state.
    /// The line for the log says what was found. A missing file is the
    /// first start; a bad one is reported and replaced at the next save.
    pub fn open(cfg: PreprocessConfig, file: std::path::PathBuf) -> (Self, String) {
        let mut pre = Preprocessor::new(cfg);
        let line = match LevelState::load(&file) {
            Ok(Some(s)) if cfg.level.warm_start_s > 0.0 => {
                pre.warm_start(s);
                let tilt = nalgebra::Vector3::from(s.up).angle(&nalgebra::Vector3::z()).to_degrees();
                format!("level state from {} (saved after {:.0} s of levelling, up {tilt:.1}° from the sensor's z axis); the first sample decides whether it is used", file.display(), s.levelled_s)
            }
            Ok(Some(_)) => format!("level state in {} ignored: preprocess.level.warm_start_s = 0", file.display()),
            Ok(None) => format!("no level state in {} yet: levelling starts cold", file.display()),
            Err(e) => format!("{e}; levelling starts cold and the file will be replaced"),
        };
        (KeptPreprocessor { pre, file, saved_at_s: None, outcome_told: false, failure_told: false }, line)
    }

    /// The stage inside.
    pub fn preprocessor(&self) -> &Preprocessor {
        &self.pre
    }
}

impl Stage for KeptPreprocessor {
    type In = ImuSample;
    type Out = LevelSample;
    fn push(&mut self, input: &ImuSample, out: &mut Vec<LevelSample>) {
        self.pre.push(input, out)
    }

    fn persist(&mut self, stopping: bool) -> Option<String> {
        let mut lines = Vec::new();
        let outcome = self.pre.leveler().warm_start_outcome();
        // Used or rejected at the first sample; a cold start goes without saying.
        if !self.outcome_told && matches!(outcome, WarmStart::Used { .. } | WarmStart::Rejected { .. }) {
            self.outcome_told = true;
            lines.push(outcome.to_string());
        }
        match self.pre.leveler().state() {
            Some(state) if stopping || level_save_due(self.saved_at_s, &state) => match state.save(&self.file) {
                Ok(()) => {
                    if self.saved_at_s.is_none() || stopping {
                        let when = if stopping { " at the stop" } else { "" };
                        lines.push(format!("level state saved to {}{when} (after {:.0} s of levelling)", self.file.display(), state.levelled_s));
                    }
                    self.saved_at_s = Some(state.levelled_s);
                    self.failure_told = false;
                }
                Err(e) if !self.failure_told || stopping => {
                    self.failure_told = true;
                    lines.push(e);
                }
                Err(_) => {}
            },
            None if stopping => {
                let s = self.pre.leveler().levelled_s();
                lines.push(format!("level state not saved: the levelling ran {s:.0} s, less than {LEVEL_STATE_MIN_S} s (a shorter average is no better than a cold start)"));
            }
            _ => {}
        }
        (!lines.is_empty()).then(|| lines.join("; "))
    }

    fn summary(&self) -> Option<String> {
        Some(self.pre.summary())
    }
}

/// Which estimator to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum EstimatorKind {
    /// The classical, GNSS-free estimator.
    #[default]
    Classical,
    /// The MountNet CNN (`mountnet-model`), with the model chosen by [`ModelKind`].
    Mountnet,
}

/// Which MountNet model (weights shipped in `models/`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    /// The project's default: the rotation-equivariant evidence network.
    #[default]
    Default,
    /// The paper's CNN, kept for the Table 1 comparison.
    Paper,
}

impl ModelKind {
    /// The name a pipeline file and `--model` use: `"default"` or `"paper"`.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Default => "default",
            ModelKind::Paper => "paper",
        }
    }
}

impl std::str::FromStr for ModelKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "default" => Ok(ModelKind::Default),
            "paper" => Ok(ModelKind::Paper),
            _ => Err(format!("unknown model '{s}', expected 'default' or 'paper'")),
        }
    }
}

impl std::str::FromStr for EstimatorKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "classical" => Ok(EstimatorKind::Classical),
            "mountnet" => Ok(EstimatorKind::Mountnet),
            _ => Err(format!("unknown estimator '{s}', expected 'classical' or 'mountnet'")),
        }
    }
}

/// Every parameter of the stage chain.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    /// Preprocessing.
    pub preprocess: PreprocessConfig,
    /// Stationary detection.
    pub motion: MotionConfig,
    /// Which estimator.
    pub estimator: EstimatorKind,
    /// Which MountNet model, when the estimator is `mountnet`.
    pub model: ModelKind,
    /// Classical estimator parameters.
    pub classical: ClassicalConfig,
    /// Smoother parameters.
    pub smoother: SmootherConfig,
    /// How the default MountNet model uses the classical estimator inside it.
    pub mountnet: MountnetConfig,
}

/// How the default MountNet model uses the classical estimator that runs
/// inside it (the `[params.mountnet]` table of a pipeline file; the
/// `--classical-weight`, `--classical-handover` and
/// `--handover-min-confidence` options of the tools). Chosen on the
/// training and validation drives; see the README, "Results on held-out drives".
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MountnetConfig {
    /// Weight of the classical estimate's evidence next to the network's
    /// (0 = the network alone, and no classical estimator runs).
    pub classical_weight: f64,
    /// Hand over to the classical estimator once it has a confident
    /// estimate: from then on only the classical estimate speaks.
    pub classical_handover: bool,
    /// The least classical confidence for the handover, 0 to 1; before it a
    /// weak classical estimate is blended into the network's evidence.
    pub handover_min_confidence: f64,
}

impl Default for MountnetConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl MountnetConfig {
    /// The defaults: classical weight 2, the handover on, at a classical
    /// confidence of 0.15 (0.5 before stop 22's turn axis in the levelling).
    pub const DEFAULT: MountnetConfig = MountnetConfig { classical_weight: 2.0, classical_handover: true, handover_min_confidence: 0.15 };

    /// What is wrong with `w` as a classical weight, if anything.
    pub fn weight_problem(w: f64) -> Option<&'static str> {
        (!(w.is_finite() && w >= 0.0)).then_some("must be a number, 0 or more")
    }

    /// What is wrong with `c` as the handover's least confidence, if anything.
    pub fn confidence_problem(c: f64) -> Option<&'static str> {
        (!(0.0..=1.0).contains(&c)).then_some("must be a number from 0 to 1")
    }

    /// Check the ranges; the error names the parameter.
    pub fn check(&self) -> Result<(), String> {
        if let Some(p) = Self::weight_problem(self.classical_weight) {
            return Err(format!("mountnet.classical_weight = {}: {p}", self.classical_weight));
        }
        if let Some(p) = Self::confidence_problem(self.handover_min_confidence) {
            return Err(format!("mountnet.handover_min_confidence = {}: {p}", self.handover_min_confidence));
        }
        Ok(())
    }
}

impl PipelineConfig {
    /// Check every stage's parameter ranges; the error names the parameter
    /// (`classical.…`, `motion.…`, `preprocess.level.…` or `mountnet.…`).
    pub fn check(&self) -> Result<(), String> {
        self.preprocess.level.check()?;
        self.classical.check()?;
        self.motion.check()?;
        self.mountnet.check()
    }

    /// The smoother parameters with `mode = auto` resolved (the paper's
    /// average for `classical` and `--model paper`, evidence fusion for the
    /// default MountNet model) and `n = 0` (auto) resolved: the average
    /// runs over [`CLASSICAL_N`] outputs for `classical`, whose output already
    /// integrates minutes of statistics, and the paper's [`MAX_N`] otherwise.
    pub fn smoother_config(&self) -> SmootherConfig {
        let mode = match (self.smoother.mode, self.estimator, self.model) {
            (SmootherMode::Auto, EstimatorKind::Mountnet, ModelKind::Default) => SmootherMode::Fusion,
            (SmootherMode::Auto, _, _) => SmootherMode::Average,
            (m, _, _) => m,
        };
        let n = match (self.smoother.n, self.estimator) {
            (0, EstimatorKind::Classical) => CLASSICAL_N,
            (0, _) => MAX_N,
            (n, _) => n,
        };
        let memory_s = match (self.smoother.memory_s, self.estimator, self.model) {
            (m, EstimatorKind::Mountnet, ModelKind::Default) if m == 0.0 => DEFAULT_MODEL_MEMORY_S,
            (m, _, _) if m == 0.0 => FUSION_MEMORY_S,
            (m, _, _) => m,
        };
        SmootherConfig { mode, n, memory_s, ..self.smoother }
    }
}

/// Builds an estimator from the config. The core library knows only
/// `classical` ([`make_estimator`]); `mountnet_model::make_estimator` adds
/// MountNet and is what the tools and nodes pass.
pub type EstimatorFactory<'a> = &'a dyn Fn(&PipelineConfig) -> Result<Box<dyn Estimator>, String>;

/// Build the configured estimator when it is one the core library holds.
pub fn make_estimator(cfg: &PipelineConfig) -> Result<Box<dyn Estimator>, String> {
    match cfg.estimator {
        EstimatorKind::Classical => Ok(Box::new(Classical::new(cfg.classical))),
        EstimatorKind::Mountnet => Err("the 'mountnet' estimator lives in mountnet-model; build the pipeline with mountnet_model::make_estimator".into()),
    }
}

/// The re-mounts an estimator declared ([`crate::estimator::Evidence::remount`]:
/// a box turn it followed, or statistics that disagreed and replaced the
/// old ones).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Remounts {
    /// How many.
    pub count: u32,
    /// Time of the last one's step, on the pipeline clock.
    pub last_ns: Option<u64>,
}

impl Remounts {
    /// One line for people: "none detected", or how many and when the last
    /// was, in seconds after `t0_ns`.
    pub fn describe(&self, t0_ns: u64) -> String {
        match self.last_ns {
            None => "none detected".into(),
            Some(t) => format!("{} detected, the last at t = {:.1} s (the estimate since then is about the new mounting)", self.count, t.saturating_sub(t0_ns) as f64 * 1e-9),
        }
    }
}

/// The inference stage: levelled samples in, one raw yaw per 0.5 s step out.
pub struct InferStage {
    windower: Windower,
    estimator: Box<dyn Estimator>,
    motion: MotionConfig,
    /// The yaw-rate bias learned while standing or from the most common yaw
    /// rate ([`MotionConfig::yaw_bias_memory_s`], [`MotionConfig::yaw_bias_mode_s`]).
    bias: YawRateBias,
    /// The current window with the bias taken off.
    unbiased: Window,
    seq: u64,
    remounts: Remounts,
}

impl InferStage {
    /// A stage around `estimator`.
    pub fn new(mut estimator: Box<dyn Estimator>, motion: MotionConfig) -> Self {
        estimator.use_motion(&motion);
        InferStage { windower: Windower::new(), estimator, motion, bias: YawRateBias::default(), unbiased: Window::default(), seq: 0, remounts: Remounts::default() }
    }

    /// The yaw-rate bias learned so far (a sensor property: a reset of the
    /// alignment keeps it).
    pub fn yaw_rate_bias(&self) -> YawRateBias {
        self.bias
    }

    /// The estimator's name.
    pub fn estimator_name(&self) -> &'static str {
        self.estimator.name()
    }

    /// What became of the estimator's pull-aways from rest ([`Estimator::pull_away_tally`]).
    pub fn pull_away_tally(&self) -> Option<PullAways> {
        self.estimator.pull_away_tally()
    }

    /// The re-mounts the estimator declared so far (a reset command does
    /// not count, and keeps the count).
    pub fn remounts(&self) -> Remounts {
        self.remounts
    }

    /// Forget the learned alignment, and the samples in the current window
    /// (the old mounting's): the next window holds only samples from now on.
    pub fn reset(&mut self) {
        self.estimator.reset();
        self.windower.restart();
    }
}

impl Stage for InferStage {
    type In = LevelSample;
    type Out = RawYaw;
    fn reset_alignment(&mut self) {
        self.reset();
    }

    fn summary(&self) -> Option<String> {
        let bias = self.motion.learns_yaw_bias().then(|| self.bias.to_string());
        // The last log line's clock is the pipeline's: t = 0 is its epoch.
        let remounts = (self.remounts.count > 0).then(|| format!("re-mounts: {}", self.remounts.describe(0)));
        let pull = self.estimator.pull_away_tally().map(|t| t.to_string());
        let parts: Vec<String> = [bias, remounts, pull].into_iter().flatten().collect();
        (!parts.is_empty()).then(|| parts.join("; "))
    }

    fn push(&mut self, s: &LevelSample, out: &mut Vec<RawYaw>) {
        let Some(step) = self.windower.push(s) else { return };
        let mut raw = RawYaw { t_ns: s.t_ns, seq: self.seq, yaw_rad: f32::NAN, roll: s.roll, pitch: s.pitch, ..Default::default() };
        self.seq += 1;
        if step == Step::Full {
            let mut w = self.windower.window();
            if self.motion.learns_yaw_bias() {
                self.bias.learn(w, &self.motion);
                w = self.bias.remove(w, &mut self.unbiased);
                raw.yaw_rate_bias = self.bias.rad_s as f32;
            }
            let moving = self.motion.moving(w);
            let ev = self.estimator.update(w, moving);
            raw.flags |= RAW_FLAG_WINDOW;
            if moving {
                raw.flags |= RAW_FLAG_MOVING;
            }
            if ev.remount {
                raw.flags |= RAW_FLAG_REMOUNT;
                self.remounts.count += 1;
                self.remounts.last_ns = Some(s.t_ns);
            }
            if ev.accumulated {
                raw.flags |= RAW_FLAG_ACCUMULATED;
            }
            if let Some(y) = ev.yaw_rad {
                raw.flags |= RAW_FLAG_VALID;
                raw.yaw_rad = y as f32;
                raw.vector = [ev.vector[0] as f32, ev.vector[1] as f32];
                raw.axis = [ev.axis[0] as f32, ev.axis[1] as f32];
                raw.confidence = ev.confidence as f32;
            }
        }
        out.push(raw);
    }
}

impl Stage for Smoother {
    type In = RawYaw;
    type Out = YawEstimate;
    fn push(&mut self, raw: &RawYaw, out: &mut Vec<YawEstimate>) {
        out.push(self.update(raw));
    }

    fn reset_alignment(&mut self) {
        self.reset();
    }
}

/// The whole chain in one process: raw IMU in, smoothed estimates out.
pub struct Pipeline {
    pre: Preprocessor,
    infer: InferStage,
    smoother: Smoother,
    level_buf: Vec<LevelSample>,
    raw_buf: Vec<RawYaw>,
}

impl Pipeline {
    /// Build the chain from `cfg` with the core library's estimators.
    pub fn new(cfg: &PipelineConfig) -> Result<Self, String> {
        Self::with_factory(cfg, &make_estimator)
    }

    /// Build the chain from `cfg`, the estimator made by `factory`.
    pub fn with_factory(cfg: &PipelineConfig, factory: EstimatorFactory) -> Result<Self, String> {
        Ok(Pipeline { pre: Preprocessor::new(cfg.preprocess), infer: InferStage::new(factory(cfg)?, cfg.motion), smoother: Smoother::new(cfg.smoother_config()), level_buf: Vec::with_capacity(64), raw_buf: Vec::with_capacity(8) })
    }

    /// Preprocessing counters (what was dropped and why).
    pub fn stats(&self) -> &PreprocessStats {
        self.pre.stats()
    }

    /// What preprocessing dropped, and the levelling's gap restarts
    /// ([`Preprocessor::summary`]).
    pub fn input_summary(&self) -> String {
        self.pre.summary()
    }

    /// The yaw-rate bias learned so far ([`InferStage::yaw_rate_bias`]).
    pub fn yaw_rate_bias(&self) -> YawRateBias {
        self.infer.yaw_rate_bias()
    }

    /// The estimator's name.
    pub fn estimator_name(&self) -> &'static str {
        self.infer.estimator_name()
    }

    /// What became of the estimator's pull-aways from rest ([`Estimator::pull_away_tally`]).
    pub fn pull_away_tally(&self) -> Option<PullAways> {
        self.infer.pull_away_tally()
    }

    /// The re-mounts the estimator declared ([`InferStage::remounts`]).
    pub fn remounts(&self) -> Remounts {
        self.infer.remounts()
    }

    /// Start the levelling from a saved state ([`Preprocessor::warm_start`]).
    pub fn warm_start_level(&mut self, state: LevelState) {
        self.pre.warm_start(state);
    }

    /// How the levelling started.
    pub fn warm_start_outcome(&self) -> WarmStart {
        self.pre.leveler().warm_start_outcome()
    }

    /// Push one raw sample; estimates due are appended to `out`.
    pub fn push(&mut self, s: &ImuSample, out: &mut Vec<YawEstimate>) {
        self.level_buf.clear();
        self.pre.push(s, &mut self.level_buf);
        for l in &self.level_buf {
            self.raw_buf.clear();
            self.infer.push(l, &mut self.raw_buf);
            for r in &self.raw_buf {
                self.smoother.push(r, out);
            }
        }
    }

    /// Forget the learned alignment in the estimator and the smoother, as the
    /// nodes do on a reset command (the levelling is kept).
    pub fn reset_alignment(&mut self) {
        self.infer.reset_alignment();
        Stage::reset_alignment(&mut self.smoother);
    }

    /// Run a whole drive and return every step's estimate.
    pub fn run(&mut self, samples: &[ImuSample]) -> Vec<YawEstimate> {
        let mut out = Vec::with_capacity(samples.len() / 40 + 8);
        for s in samples {
            self.push(s, &mut out);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::Evidence;

    /// Records the oldest and newest sample (acc x carries the sample's
    /// number) of every window it is given, and how many were fresh.
    struct Recorder(std::sync::Arc<std::sync::Mutex<Vec<(f32, f32, usize)>>>);

    impl Estimator for Recorder {
        fn name(&self) -> &'static str {
            "recorder"
        }
        fn update(&mut self, w: &Window, _moving: bool) -> Evidence {
            self.0.lock().unwrap().push((w.data[0][0], w.data[crate::window::WINDOW_LEN - 1][0], w.new_samples));
            Evidence::default()
        }
        fn reset(&mut self) {}
    }

    #[test]
    fn a_reset_keeps_the_old_mountings_samples_from_the_estimator() {
        // Samples 0..300 of one segment, a reset before sample 153: every
        // window after the reset holds samples from 153 on only. (Without
        // the windower's restart the first one after it was 60..=159.)
        let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let mut stage = InferStage::new(Box::new(Recorder(seen.clone())), MotionConfig { yaw_bias_memory_s: 0.0, yaw_bias_mode_s: 0.0, ..MotionConfig::default() });
        let mut out = Vec::new();
        for i in 0..300u64 {
            if i == 153 {
                Stage::reset_alignment(&mut stage);
                seen.lock().unwrap().clear();
            }
            stage.push(&LevelSample { t_ns: i * 50_000_000, seq: i, acc: [i as f32, 0.0, 0.0], ..LevelSample::default() }, &mut out);
        }
        let seen = seen.lock().unwrap();
        assert!(!seen.is_empty());
        assert_eq!(seen[0], (153.0, 252.0, crate::window::WINDOW_LEN), "the first window after the reset");
        assert!(seen.iter().all(|&(oldest, _, _)| oldest >= 153.0), "{seen:?}");
    }

    /// Keeps the motion thresholds the stage hands it.
    struct MotionSeen(std::sync::Arc<std::sync::Mutex<Option<MotionConfig>>>);

    impl Estimator for MotionSeen {
        fn name(&self) -> &'static str {
            "motion-seen"
        }
        fn update(&mut self, _w: &Window, _moving: bool) -> Evidence {
            Evidence::default()
        }
        fn reset(&mut self) {}
        fn use_motion(&mut self, motion: &MotionConfig) {
            *self.0.lock().unwrap() = Some(*motion);
        }
    }

    #[test]
    fn the_stage_hands_its_motion_thresholds_to_the_estimator() {
        let seen = std::sync::Arc::new(std::sync::Mutex::new(None));
        let motion = MotionConfig { gyro_rms_rad_s: 0.05, acc_h_std_m_s2: 0.3, ..MotionConfig::default() };
        let _stage = InferStage::new(Box::new(MotionSeen(seen.clone())), motion);
        assert_eq!(*seen.lock().unwrap(), Some(motion));
    }

    #[test]
    fn remounts_say_how_many_and_when_the_last_was() {
        assert_eq!(Remounts::default().describe(0), "none detected");
        let r = Remounts { count: 2, last_ns: Some(12_345_000_000) };
        assert_eq!(r.describe(2_000_000_000), "2 detected, the last at t = 10.3 s (the estimate since then is about the new mounting)");
        // A start after the last one (another clock) does not underflow.
        assert!(r.describe(20_000_000_000).contains("t = 0.0 s"));
    }

    #[test]
    fn the_kept_preprocessor_saves_its_level_state_and_starts_from_it() {
        let dir = std::env::temp_dir().join(format!("mountnet-kept-{}", std::process::id()));
        let file = dir.join("level.json");
        let sample = |k: u64| ImuSample { t_ns: k * 10_000_000, seq: k, acc: [0.5, -0.2, 9.8], gyro: [0.0; 3], flags: 0 };
        // Feed `secs` of 100 Hz samples from sample `from`, persisting once a second.
        let feed = |kept: &mut KeptPreprocessor, from: u64, secs: u64| -> Vec<String> {
            let mut out = Vec::new();
            let mut lines = Vec::new();
            for k in from..from + secs * 100 {
                kept.push(&sample(k), &mut out);
                if k % 100 == 99 {
                    lines.extend(kept.persist(false));
                }
            }
            lines
        };
        let saved_s = || LevelState::load(&file).unwrap().map(|s| s.levelled_s);
        let cfg = PreprocessConfig::default();
        let (mut kept, line) = KeptPreprocessor::open(cfg, file.clone());
        assert!(line.starts_with("no level state in") && line.ends_with("levelling starts cold"), "{line}");
        let lines = feed(&mut kept, 0, 25);
        assert!(lines.is_empty() && saved_s().is_none(), "{lines:?}: saved before the levelling settled");
        let lines = feed(&mut kept, 2500, 45);
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert!(lines[0].starts_with("level state saved to"), "{lines:?}");
        // Saved at 30 s and again at 60 s of levelling.
        let at = saved_s().unwrap();
        assert!((60.0..62.5).contains(&at), "last saved at {at} s");
        let line = kept.persist(true).unwrap();
        assert!(line.contains("saved") && (saved_s().unwrap() - 70.0).abs() < 0.1, "{line}");

        // The next start takes it up.
        let (mut kept, line) = KeptPreprocessor::open(cfg, file.clone());
        assert!(line.starts_with("level state from") && line.contains("saved after 70 s"), "{line}");
        let lines = feed(&mut kept, 0, 1);
        assert!(lines.len() == 1 && lines[0].starts_with("levelling warm-started from the saved state"), "{lines:?}");
        assert!(matches!(kept.preprocessor().leveler().warm_start_outcome(), WarmStart::Used { .. }));

        // A corrupt file: said, a cold start, and replaced at the first save.
        std::fs::write(&file, "{ not json").unwrap();
        let (mut kept, line) = KeptPreprocessor::open(cfg, file.clone());
        assert!(line.contains("not a level-state file") && line.ends_with("levelling starts cold and the file will be replaced"), "{line}");
        let lines = feed(&mut kept, 0, 31);
        assert_eq!(kept.preprocessor().leveler().warm_start_outcome(), WarmStart::Cold);
        assert!(lines.iter().any(|l| l.starts_with("level state saved")) && saved_s().is_some(), "{lines:?}");

        // A stop before the levelling settled says why nothing was saved.
        let (mut kept, _) = KeptPreprocessor::open(cfg, dir.join("other.json"));
        feed(&mut kept, 0, 5);
        let line = kept.persist(true).unwrap();
        assert!(line.starts_with("level state not saved: the levelling ran 5 s"), "{line}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn smoother_auto_resolves_mode_and_n_per_estimator() {
        let classical = PipelineConfig::default().smoother_config();
        assert_eq!((classical.mode, classical.n), (SmootherMode::Average, CLASSICAL_N));
        let paper = PipelineConfig { estimator: EstimatorKind::Mountnet, model: ModelKind::Paper, ..PipelineConfig::default() }.smoother_config();
        assert_eq!((paper.mode, paper.n), (SmootherMode::Average, MAX_N));
        let default = PipelineConfig { estimator: EstimatorKind::Mountnet, ..PipelineConfig::default() }.smoother_config();
        assert_eq!((default.mode, default.memory_s), (SmootherMode::Fusion, DEFAULT_MODEL_MEMORY_S));
        assert_eq!(classical.memory_s, FUSION_MEMORY_S);
        let mut explicit = PipelineConfig::default();
        explicit.smoother.n = 12;
        assert_eq!(explicit.smoother_config().n, 12);
    }
}
