//! The `mountnet` estimator: a trained network behind the core library's
//! [`Estimator`] trait. One window in, one evidence vector out; the fusion
//! across windows is the smoother's (`fusion` mode for the default model,
//! the paper's Algorithm 1 for `--model paper`).

use candle_core::{Device, Tensor};
use mountnet_core::estimator::{Classical, ClassicalConfig, Estimator, Evidence};
use mountnet_core::window::{Window, CHANNELS, WINDOW_LEN};

use crate::fast::FastEquiNet;
use crate::features::{equivariant_input, paper_input, BASIS_ROWS, INV_CHANNELS};
use crate::weights::{Model, ModelError, Net};

/// Default weight of the classical estimator's evidence next to the network's.
pub const DEFAULT_CLASSICAL_WEIGHT: f64 = 2.0;

/// Whether the default model hands over to the classical estimator once that
/// has a confident estimate (see [`MountnetEstimator::with_handover`]).
pub const DEFAULT_CLASSICAL_HANDOVER: bool = true;

/// The least classical confidence at which the default model hands over
/// (see [`MountnetEstimator::with_handover_min_confidence`]; chosen on the
/// training and validation drives, see the README).
pub const DEFAULT_HANDOVER_MIN_CONFIDENCE: f64 = 0.5;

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
    inv: Vec<f32>,
    basis: Vec<f32>,
    input: Vec<f32>,
    errors: u64,
}

impl MountnetEstimator {
    /// Wrap a loaded model (with the classical estimator alongside for the default model).
    pub fn new(model: Model) -> Self {
        Self::with_classical(model, ClassicalConfig::default(), DEFAULT_CLASSICAL_WEIGHT).with_handover(DEFAULT_CLASSICAL_HANDOVER)
    }

    /// Wrap a loaded model; `weight` scales the classical estimator's
    /// evidence (0 = the network alone).
    pub fn with_classical(model: Model, cfg: ClassicalConfig, weight: f64) -> Self {
        let classical = (matches!(model.net, Net::Equivariant(_)) && weight > 0.0).then(|| Classical::new(cfg));
        let fast = FastEquiNet::from_model(&model).ok();
        MountnetEstimator {
            model,
            fast,
            classical,
            classical_weight: weight,
            handover: false,
            handover_min_confidence: DEFAULT_HANDOVER_MIN_CONFIDENCE,
            handed_over: false,
            inv: vec![0.0; INV_CHANNELS * WINDOW_LEN],
            basis: vec![0.0; BASIS_ROWS * WINDOW_LEN],
            input: vec![0.0; CHANNELS * WINDOW_LEN],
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
    /// the classical statistics (see the README, "What was tried").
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
    /// 1.75 / 2.00° with 0.5).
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
            Net::Paper(net) => {
                paper_input(data, self.model.info.gyro_scale, &mut self.input);
                let x = Tensor::from_slice(&self.input, (1, CHANNELS, WINDOW_LEN), &dev)?;
                net.forward_t(&x, false)?.1.flatten_all()?.to_vec1::<f32>()?
            }
            Net::Equivariant(net) => {
                equivariant_input(data, &mut self.inv, &mut self.basis);
                let i = Tensor::from_slice(&self.inv, (1, INV_CHANNELS, WINDOW_LEN), &dev)?;
                let b = Tensor::from_slice(&self.basis, (1, BASIS_ROWS, WINDOW_LEN), &dev)?;
                net.forward_t(&i, &b, false)?.flatten_all()?.to_vec1::<f32>()?
            }
        };
        Ok([v[0], v[1], v.get(2).copied().unwrap_or(0.0), v.get(3).copied().unwrap_or(0.0)])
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
        if !moving {
            // Stationary: no information; the smoother holds its estimate.
            return Evidence::default();
        }
        // A re-mount the classical estimator detected restarts the smoother too.
        let remount = classical.is_some_and(|c| c.remount);
        if remount {
            self.handed_over = false;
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
        let mut ev = match self.infer(&window.data) {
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
        if let Some(c) = self.classical.as_mut() {
            c.reset();
        }
    }
}
