//! The `mountnet` estimator: a trained network behind the core library's
//! [`Estimator`] trait. One window in, one evidence vector out; the fusion
//! across windows is the smoother's (`fusion` mode for the default model,
//! the paper's Algorithm 1 for `--model paper`).

use candle_core::{Device, Tensor};
use mountnet_core::estimator::{Classical, ClassicalConfig, Estimator, Evidence, PullAways};
use mountnet_core::pipeline::MountnetConfig;
use mountnet_core::window::{MotionConfig, Window, CHANNELS, WINDOW_LEN};

use crate::fast::FastEquiNet;
use crate::features::{equivariant_input, paper_input, BASIS_ROWS, INV_CHANNELS};
use crate::weights::{Model, ModelError, Net};

/// Default weight of the classical estimator's evidence next to the network's
/// ([`MountnetConfig::classical_weight`]).
pub const DEFAULT_CLASSICAL_WEIGHT: f64 = MountnetConfig::DEFAULT.classical_weight;

/// Whether the default model hands over to the classical estimator once that
/// has a confident estimate (see [`MountnetEstimator::with_handover`]).
pub const DEFAULT_CLASSICAL_HANDOVER: bool = MountnetConfig::DEFAULT.classical_handover;

/// The least classical confidence at which the default model hands over
/// (see [`MountnetEstimator::with_handover_min_confidence`]; chosen on the
/// training and validation drives at stop 22, see docs/history.md).
pub const DEFAULT_HANDOVER_MIN_CONFIDENCE: f64 = MountnetConfig::DEFAULT.handover_min_confidence;

/// A trained network as an estimator.
///
/// With the default (equivariant) model it is *learned plus classical*: the
/// classical estimator runs alongside. By default the network's evidence
/// speaks (with a weak classical estimate blended in) until the classical
/// estimate is confident enough, and from then on the classical estimate
/// alone ([`MountnetEstimator::with_handover`]).
/// Without the handover the classical estimate, scaled by its confidence
/// and by [`MountnetEstimator::classical_weight`], is added to the network's
/// signed evidence every step.
pub struct MountnetEstimator {
    model: Model,
    fast: Option<FastEquiNet>,
    classical: Option<Classical>,
    classical_weight: f64,
    handover: bool,
    handover_min_confidence: f64,
    /// The classical estimator has had a confident enough estimate since the
    /// start (or the last re-mount): with the handover, the network is done.
    handed_over: bool,
    /// The paper's model with a window longer than 5 s: the samples it needs.
    history: Option<SampleHistory>,
    inv: Vec<f32>,
    basis: Vec<f32>,
    input: Vec<f32>,
    errors: u64,
}

/// The newest levelled samples of the current segment, up to a capacity,
/// fed window by window: what a network with a window longer than the
/// pipeline's 5 s sees. A new segment, or a window whose sequence number
/// does not follow on (a dropped window), starts it again from that window.
/// Allocation-free after construction.
#[derive(Clone, Debug)]
pub struct SampleHistory {
    samples: Vec<[f32; CHANNELS]>,
    capacity: usize,
    last: Option<(u32, u64)>,
}

impl SampleHistory {
    /// An empty history of at most `capacity` samples (at least one window).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(WINDOW_LEN);
        SampleHistory { samples: Vec::with_capacity(capacity + WINDOW_LEN), capacity, last: None }
    }

    /// Take in a window's new samples (all of it after a break).
    pub fn push(&mut self, w: &Window) {
        let follows = self.last.is_some_and(|(seg, seq)| seg == w.segment && w.seq == seq + w.new_samples as u64) && w.new_samples < WINDOW_LEN;
        if follows {
            self.samples.extend_from_slice(w.fresh());
        } else {
            self.samples.clear();
            self.samples.extend_from_slice(&w.data);
        }
        if self.samples.len() > self.capacity {
            let drop = self.samples.len() - self.capacity;
            self.samples.drain(..drop);
        }
        self.last = Some((w.segment, w.seq));
    }

    /// The samples, oldest first: the capacity once the segment is long
    /// enough, fewer (at least one window) before.
    pub fn samples(&self) -> &[[f32; CHANNELS]] {
        &self.samples
    }

    /// Forget everything.
    pub fn clear(&mut self) {
        self.samples.clear();
        self.last = None;
    }
}

impl MountnetEstimator {
    /// Wrap a loaded model (with the classical estimator alongside for the default model).
    pub fn new(model: Model) -> Self {
        Self::from_config(model, ClassicalConfig::default(), MountnetConfig::default())
    }

    /// Wrap a loaded model with the classical estimator inside configured
    /// by `classical` and used as `mountnet` says (weight and handover).
    pub fn from_config(model: Model, classical: ClassicalConfig, mountnet: MountnetConfig) -> Self {
        Self::with_classical(model, classical, mountnet.classical_weight).with_handover(mountnet.classical_handover).with_handover_min_confidence(mountnet.handover_min_confidence)
    }

    /// Wrap a loaded model; `weight` scales the classical estimator's
    /// evidence (0 = the network alone).
    pub fn with_classical(model: Model, cfg: ClassicalConfig, weight: f64) -> Self {
        let classical = (matches!(model.net, Net::Equivariant(_)) && weight > 0.0).then(|| Classical::new(cfg));
        let fast = FastEquiNet::from_model(&model).ok();
        let len = model.info.window_len();
        let history = (matches!(model.net, Net::Paper(_)) && len > WINDOW_LEN).then(|| SampleHistory::new(len));
        MountnetEstimator {
            model,
            fast,
            classical,
            classical_weight: weight,
            handover: false,
            handover_min_confidence: DEFAULT_HANDOVER_MIN_CONFIDENCE,
            handed_over: false,
            history,
            inv: vec![0.0; INV_CHANNELS * WINDOW_LEN],
            basis: vec![0.0; BASIS_ROWS * WINDOW_LEN],
            input: vec![0.0; CHANNELS * len.max(WINDOW_LEN)],
            errors: 0,
        }
    }

    /// Weight of the classical estimator's evidence.
    pub fn classical_weight(&self) -> f64 {
        self.classical_weight
    }

    /// Hand over to the classical estimator: the network's evidence speaks
    /// until the classical estimator running alongside has an estimate, and
    /// from then on only the classical estimate does (times its confidence
    /// and the classical weight, with its confidence flagged as accumulated).
    /// It happens once the classical confidence reaches
    /// [`MountnetEstimator::with_handover_min_confidence`].
    /// The handover holds when the classical estimate drops out for a step
    /// (nothing is said; the network is not run) and is undone by a re-mount
    /// the classical estimator declares. The network is good in the first seconds,
    /// where the classical statistics have nothing yet (error at 5 s on the
    /// validation drives 1.5° against 8.8°); later it only adds noise to
    /// the classical statistics (see docs/estimator-notes.md, "What was tried").
    pub fn with_handover(mut self, on: bool) -> Self {
        self.handover = on;
        self
    }

    /// Whether it hands over to the classical estimator.
    pub fn handover(&self) -> bool {
        self.handover
    }

    /// Hand over only once the classical estimate's confidence reaches `c`
    /// (in [0, 1]; default [`DEFAULT_HANDOVER_MIN_CONFIDENCE`]). Before, a
    /// classical estimate is blended into the network's evidence as without
    /// the handover: the network is better than a weak classical estimate in
    /// the first seconds (train / val smoothed MAE 1.87 / 2.03° with `c` = 0,
    /// 1.75 / 2.00° with 0.5, at stop 14). Since stop 22's turn axis in the
    /// levelling the early classical estimates are better, and the default is
    /// 0.15 (1.35 / 1.10° against 1.46 / 1.69° with 0.5 and 1.36 / 1.10° with 0).
    pub fn with_handover_min_confidence(mut self, c: f64) -> Self {
        self.handover_min_confidence = c;
        self
    }

    /// The least classical confidence for the handover.
    pub fn handover_min_confidence(&self) -> f64 {
        self.handover_min_confidence
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Windows whose inference failed (reported, never silent).
    pub fn errors(&self) -> u64 {
        self.errors
    }

    /// The raw network output for one window: the (cos, sin) head of the
    /// paper's model (then two zeros), the signed and the axis evidence of
    /// the equivariant one (through [`FastEquiNet`], allocation-free).
    pub fn infer(&mut self, data: &[[f32; CHANNELS]; WINDOW_LEN]) -> Result<[f32; 4], ModelError> {
        if let Some(fast) = self.fast.as_mut() {
            equivariant_input(data, &mut self.inv, &mut self.basis);
            return Ok(fast.forward(&self.inv, &self.basis));
        }
        self.infer_candle(data)
    }

    /// [`MountnetEstimator::infer`] through the candle network (the reference
    /// the fast path is tested against; it allocates).
    pub fn infer_candle(&mut self, data: &[[f32; CHANNELS]; WINDOW_LEN]) -> Result<[f32; 4], ModelError> {
        let dev = Device::Cpu;
        let v = match &self.model.net {
            Net::Paper(_) => return self.infer_paper(data),
            Net::Equivariant(net) => {
                equivariant_input(data, &mut self.inv, &mut self.basis);
                let i = Tensor::from_slice(&self.inv, (1, INV_CHANNELS, WINDOW_LEN), &dev)?;
                let b = Tensor::from_slice(&self.basis, (1, BASIS_ROWS, WINDOW_LEN), &dev)?;
                net.forward_t(&i, &b, false)?.flatten_all()?.to_vec1::<f32>()?
            }
        };
        Ok([v[0], v[1], v.get(2).copied().unwrap_or(0.0), v.get(3).copied().unwrap_or(0.0)])
    }

    /// The paper's model on `samples` (5 s or more, oldest first): its
    /// (cos, sin) head, then two zeros.
    pub fn infer_paper(&mut self, samples: &[[f32; CHANNELS]]) -> Result<[f32; 4], ModelError> {
        let Net::Paper(net) = &self.model.net else {
            return Err(ModelError::Invalid { path: "model".into(), msg: "infer_paper needs the paper's model".into() });
        };
        let n = samples.len();
        if n < WINDOW_LEN || n > self.input.len() / CHANNELS {
            return Err(ModelError::Invalid { path: "model".into(), msg: format!("{n} samples for a network of {} s windows", self.model.info.window_s) });
        }
        paper_input(samples, self.model.info.gyro_scale, &mut self.input);
        let x = Tensor::from_slice(&self.input[..CHANNELS * n], (1, CHANNELS, n), &Device::Cpu)?;
        let v = net.forward_t(&x, false)?.1.flatten_all()?.to_vec1::<f32>()?;
        Ok([v[0], v[1], 0.0, 0.0])
    }

    /// Turn a raw output into evidence.
    pub fn evidence(&self, v: [f32; 4]) -> Evidence {
        let len = v[0].hypot(v[1]);
        if !len.is_finite() || len <= 0.0 || !v[2].is_finite() || !v[3].is_finite() {
            return Evidence::default();
        }
        let yaw = (v[1] as f64).atan2(v[0] as f64);
        match self.model.net {
            Net::Paper(_) => {
                // Trained towards unit length: the length is a (weak) confidence.
                let conf = (len as f64).min(1.0);
                Evidence { yaw_rad: Some(yaw), vector: [conf * yaw.cos(), conf * yaw.sin()], axis: [0.0; 2], confidence: conf, remount: false, accumulated: false }
            }
            Net::Equivariant(_) => {
                // Natural parameters of von Mises densities (trained so): the
                // smoother sums them. The window's own estimate and
                // concentration fuse both, as the smoother will.
                let y = [v[0] as f64, v[1] as f64];
                let z = [v[2] as f64, v[3] as f64];
                let (psi, kappa) = mountnet_core::smoother::combine_evidence(y, z);
                Evidence { yaw_rad: Some(psi), vector: y, axis: z, confidence: kappa / (kappa + 1.0), remount: false, accumulated: false }
            }
        }
    }
}

impl Estimator for MountnetEstimator {
    fn name(&self) -> &'static str {
        "mountnet"
    }

    fn update(&mut self, window: &Window, moving: bool) -> Evidence {
        let classical = self.classical.as_mut().map(|c| c.update(window, moving));
        if let Some(h) = self.history.as_mut() {
            h.push(window);
        }
        // A re-mount the classical estimator detected restarts the smoother
        // too, even from a window that is not moving (a box turned by hand
        // while the car stands, [`mountnet_core::box_turn`]).
        let remount = classical.is_some_and(|c| c.remount);
        if remount {
            self.handed_over = false;
        }
        if !moving {
            // Stationary: no information; the smoother holds its estimate.
            return Evidence { remount, ..Evidence::default() };
        }
        if self.handover {
            let confident = |c: &Evidence| self.handed_over || c.confidence >= self.handover_min_confidence;
            if let Some(Evidence { yaw_rad: Some(psi), confidence, .. }) = classical.filter(confident) {
                // The classical estimate alone, with its confidence: the
                // smoother publishes that one, not its evidence sum's.
                self.handed_over = true;
                let w = self.classical_weight * confidence;
                return Evidence { yaw_rad: Some(psi), vector: [w * psi.cos(), w * psi.sin()], axis: [0.0; 2], confidence, remount, accumulated: true };
            }
            if self.handed_over {
                // Handed over, and the classical statistics have no estimate
                // this step: nothing new (the smoother holds), and no need to
                // run the network. (Before the handover a weak classical
                // estimate is blended in below.)
                return Evidence { remount, ..Evidence::default() };
            }
        }
        let out = match self.history.take() {
            // A longer window: the newest samples of the segment, up to its length.
            Some(h) => {
                let out = self.infer_paper(h.samples());
                self.history = Some(h);
                out
            }
            None => self.infer(&window.data),
        };
        let mut ev = match out {
            Ok(v) => self.evidence(v),
            Err(_) => {
                self.errors += 1;
                return Evidence { remount, ..Evidence::default() };
            }
        };
        ev.remount = remount;
        if let Some(Evidence { yaw_rad: Some(psi), confidence, .. }) = classical {
            let w = self.classical_weight * confidence;
            ev.vector = [ev.vector[0] + w * psi.cos(), ev.vector[1] + w * psi.sin()];
            // The window's confidence stays the network's own: how much this
            // window says (low stationary or straight at constant speed).
            let (psi, _) = mountnet_core::smoother::combine_evidence(ev.vector, ev.axis);
            ev.yaw_rad = Some(psi);
        }
        ev
    }

    fn reset(&mut self) {
        // Windows are independent; the fused state lives in the smoother.
        self.handed_over = false;
        if let Some(h) = self.history.as_mut() {
            h.clear();
        }
        if let Some(c) = self.classical.as_mut() {
            c.reset();
        }
    }

    fn pull_away_tally(&self) -> Option<PullAways> {
        self.classical.as_ref().and_then(|c| c.pull_away_tally())
    }

    fn use_motion(&mut self, motion: &MotionConfig) {
        if let Some(c) = self.classical.as_mut() {
            c.use_motion(motion);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arch::Arch;
    use crate::weights::ModelInfo;
    use mountnet_core::message::LevelSample;
    use mountnet_core::window::{Step, Windower};

    /// Windows of a segment whose samples count up (acc x = sample index).
    fn windows(first_seq: u64, n: u64, segment: u32, acc_y: impl Fn(u64) -> f32) -> Vec<Window> {
        let mut wd = Windower::new();
        let mut out = Vec::new();
        for i in first_seq..first_seq + n {
            let s = LevelSample { t_ns: i * 50_000_000, seq: i, acc: [i as f32, acc_y(i), 0.1 * (i as f32 * 0.3).sin()], gyro: [0.0, 0.0, 0.05 * (i as f32 * 0.1).cos()], segment, ..Default::default() };
            if wd.push(&s) == Some(Step::Full) {
                out.push(wd.window().clone());
            }
        }
        out
    }

    #[test]
    fn history_keeps_the_newest_samples_and_restarts_on_a_break() {
        let mut h = SampleHistory::new(400);
        let w = windows(0, 600, 0, |_| 0.0);
        for (k, win) in w.iter().enumerate() {
            h.push(win);
            let want = (WINDOW_LEN + 10 * k).min(400);
            assert_eq!(h.samples().len(), want, "window {k}");
            // Oldest first, contiguous, ending at the window's newest sample.
            let last = win.seq as f32;
            for (j, s) in h.samples().iter().enumerate() {
                assert_eq!(s[0], last - (want - 1 - j) as f32);
            }
        }
        // A dropped window (sequence gap) restarts from the window.
        h.push(&w[w.len() - 1].clone());
        assert_eq!(h.samples().len(), WINDOW_LEN);
        // So does a new segment.
        for win in &w[..20] {
            h.push(win);
        }
        assert_eq!(h.samples().len(), 290);
        h.push(&windows(1000, 100, 1, |_| 0.0)[0]);
        assert_eq!(h.samples().len(), WINDOW_LEN);
        h.clear();
        h.push(&w[30]);
        assert_eq!(h.samples().len(), WINDOW_LEN);
    }

    #[test]
    fn a_longer_window_sees_samples_older_than_five_seconds() {
        // Two streams that differ only more than 5 s before the last window.
        let quiet = windows(0, 400, 0, |_| 0.0);
        let early = windows(0, 400, 0, |i| if i < 150 { 2.0 } else { 0.0 });
        let last = |window_s: f32, stream: &[Window]| {
            let info = ModelInfo { gyro_scale: 10.0, window_s, ..ModelInfo::new(Arch::Paper) };
            let mut e = MountnetEstimator::new(Model::new(info, 5).unwrap());
            let mut ev = Evidence::default();
            for w in stream {
                ev = e.update(w, true);
            }
            assert_eq!(e.errors(), 0);
            ev.vector
        };
        assert_eq!(last(5.0, &quiet), last(5.0, &early), "a 5 s window must not see older samples");
        assert_ne!(last(20.0, &quiet), last(20.0, &early), "a 20 s window must see them");
        // And it matches the network run directly on the last 20 s.
        let info = ModelInfo { gyro_scale: 10.0, window_s: 20.0, ..ModelInfo::new(Arch::Paper) };
        let mut direct = MountnetEstimator::new(Model::new(info, 5).unwrap());
        let mut samples: Vec<[f32; CHANNELS]> = Vec::new();
        for w in &early {
            samples.extend_from_slice(if samples.is_empty() { &w.data[..] } else { w.fresh() });
        }
        let v = direct.infer_paper(&samples[samples.len() - 400..]).unwrap();
        let ev = direct.evidence(v);
        let got = last(20.0, &early);
        assert!((got[0] - ev.vector[0]).abs() < 1e-6 && (got[1] - ev.vector[1]).abs() < 1e-6, "{got:?} vs {:?}", ev.vector);
    }
}
