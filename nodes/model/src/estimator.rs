//! The `mountnet` estimator: a trained network behind the core library's
//! [`Estimator`] trait. One window in, one evidence vector out; the fusion
//! across windows is the smoother's (`fusion` mode for the default model,
//! the paper's Algorithm 1 for `--model paper`).

use candle_core::{Device, Tensor};
use mountnet_core::estimator::{Estimator, Evidence};
use mountnet_core::window::{Window, CHANNELS, WINDOW_LEN};

use crate::features::{equivariant_input, paper_input, BASIS, INV_CHANNELS};
use crate::weights::{Model, ModelError, Net};

/// Typical windows whose evidence sums to 1, the smoother's half-confidence
/// point: about 10 s of ordinary driving.
pub const WINDOWS_PER_UNIT_EVIDENCE: f32 = 20.0;

/// A trained network as an estimator.
pub struct MountnetEstimator {
    model: Model,
    inv: Vec<f32>,
    basis: Vec<f32>,
    input: Vec<f32>,
    errors: u64,
}

impl MountnetEstimator {
    /// Wrap a loaded model.
    pub fn new(model: Model) -> Self {
        MountnetEstimator { model, inv: vec![0.0; INV_CHANNELS * WINDOW_LEN], basis: vec![0.0; 2 * BASIS * WINDOW_LEN], input: vec![0.0; CHANNELS * WINDOW_LEN], errors: 0 }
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
    /// paper's model, the evidence vector of the equivariant one.
    pub fn infer(&mut self, data: &[[f32; CHANNELS]; WINDOW_LEN]) -> Result<[f32; 2], ModelError> {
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
                let b = Tensor::from_slice(&self.basis, (1, 2 * BASIS, WINDOW_LEN), &dev)?;
                net.forward_t(&i, &b, false)?.flatten_all()?.to_vec1::<f32>()?
            }
        };
        Ok([v[0], v[1]])
    }

    /// Turn a raw output into evidence.
    pub fn evidence(&self, v: [f32; 2]) -> Evidence {
        let len = v[0].hypot(v[1]);
        if !len.is_finite() || len <= 0.0 {
            return Evidence::default();
        }
        let yaw = (v[1] as f64).atan2(v[0] as f64);
        match self.model.net {
            Net::Paper(_) => {
                // Trained towards unit length: the length is a (weak) confidence.
                let conf = (len as f64).min(1.0);
                Evidence { yaw_rad: Some(yaw), vector: [conf * yaw.cos(), conf * yaw.sin()], confidence: conf }
            }
            Net::Equivariant(_) => {
                let unit = self.model.info.evidence_scale.max(1e-9) * WINDOWS_PER_UNIT_EVIDENCE;
                let rel = (len / self.model.info.evidence_scale.max(1e-9)) as f64;
                Evidence { yaw_rad: Some(yaw), vector: [(v[0] / unit) as f64, (v[1] / unit) as f64], confidence: rel / (rel + 1.0) }
            }
        }
    }
}

impl Estimator for MountnetEstimator {
    fn name(&self) -> &'static str {
        "mountnet"
    }

    fn update(&mut self, window: &Window, moving: bool) -> Evidence {
        if !moving {
            // Stationary: no information; the smoother holds its estimate.
            return Evidence::default();
        }
        match self.infer(&window.data) {
            Ok(v) => self.evidence(v),
            Err(_) => {
                self.errors += 1;
                Evidence::default()
            }
        }
    }

    fn reset(&mut self) {
        // Windows are independent; the fused state lives in the smoother.
    }
}
