//! An allocation-free forward pass of [`crate::arch::EquiNet`] for the edge:
//! batch norm folded into the conv weights, the dilated convolutions as
//! direct loops over the 100 steps (the inner loop is contiguous, so the
//! compiler vectorises it), every buffer allocated once. It computes what
//! the candle network computes in eval mode; a test holds the two together.

use candle_core::Tensor;

use crate::arch::EQUI_WIDTH;
use crate::features::{BASIS, INV_CHANNELS};
use crate::weights::{Model, ModelError, Net};
use mountnet_core::window::WINDOW_LEN;

const K: usize = 7;
const T: usize = WINDOW_LEN;
const W: usize = EQUI_WIDTH;
const BN_EPS: f32 = 1e-5;

/// A conv with its batch norm folded in, followed by ReLU.
#[derive(Clone, Debug)]
struct FoldedConv {
    /// `[out][in][k]`.
    w: Vec<f32>,
    b: Vec<f32>,
    c_in: usize,
    dil: usize,
}

fn values(model: &Model, name: &str) -> Result<Vec<f32>, ModelError> {
    let data = model.varmap.data().lock().expect("varmap lock");
    let t: &Tensor = data.get(name).ok_or_else(|| ModelError::Invalid { path: "model".into(), msg: format!("tensor '{name}' missing") })?.as_tensor();
    Ok(t.flatten_all()?.to_vec1::<f32>()?)
}

impl FoldedConv {
    fn new(model: &Model, name: &str, c_in: usize, dil: usize) -> Result<Self, ModelError> {
        let mut w = values(model, &format!("{name}.conv.weight"))?;
        let mut b = values(model, &format!("{name}.conv.bias"))?;
        let gamma = values(model, &format!("{name}.bn.weight"))?;
        let beta = values(model, &format!("{name}.bn.bias"))?;
        let mean = values(model, &format!("{name}.bn.running_mean"))?;
        let var = values(model, &format!("{name}.bn.running_var"))?;
        for o in 0..W {
            let s = gamma[o] / (var[o] + BN_EPS).sqrt();
            for v in &mut w[o * c_in * K..(o + 1) * c_in * K] {
                *v *= s;
            }
            b[o] = (b[o] - mean[o]) * s + beta[o];
        }
        Ok(FoldedConv { w, b, c_in, dil })
    }

    /// `x` is `[c_in][T]`, `out` is `[W][T]`.
    fn forward(&self, x: &[f32], out: &mut [f32]) {
        let pad = (K / 2 * self.dil) as isize;
        for o in 0..W {
            let row = &mut out[o * T..(o + 1) * T];
            row.fill(self.b[o]);
            for i in 0..self.c_in {
                let xi = &x[i * T..(i + 1) * T];
                for k in 0..K {
                    let wv = self.w[(o * self.c_in + i) * K + k];
                    let off = (k * self.dil) as isize - pad;
                    let t0 = (-off).max(0) as usize;
                    let t1 = (T as isize - off).min(T as isize) as usize;
                    let src = &xi[(t0 as isize + off) as usize..(t1 as isize + off) as usize];
                    for (r, s) in row[t0..t1].iter_mut().zip(src) {
                        *r += wv * s;
                    }
                }
            }
            for r in row.iter_mut() {
                *r = r.max(0.0);
            }
        }
    }
}

/// The folded network and its buffers.
#[derive(Clone, Debug)]
pub struct FastEquiNet {
    c1: FoldedConv,
    c2: FoldedConv,
    c3: FoldedConv,
    ctx_w: Vec<f32>,
    ctx_b: Vec<f32>,
    head_w: Vec<f32>,
    head_b: Vec<f32>,
    h1: Vec<f32>,
    h2: Vec<f32>,
    h3: Vec<f32>,
}

impl FastEquiNet {
    /// Fold an equivariant model (an error for the paper's).
    pub fn from_model(model: &Model) -> Result<Self, ModelError> {
        if !matches!(model.net, Net::Equivariant(_)) {
            return Err(ModelError::Invalid { path: "model".into(), msg: "the fast path is for the equivariant model only".into() });
        }
        Ok(FastEquiNet {
            c1: FoldedConv::new(model, "c1", INV_CHANNELS, 1)?,
            c2: FoldedConv::new(model, "c2", W, 2)?,
            c3: FoldedConv::new(model, "c3", W, 4)?,
            ctx_w: values(model, "ctx.weight")?,
            ctx_b: values(model, "ctx.bias")?,
            head_w: values(model, "head.weight")?,
            head_b: values(model, "head.bias")?,
            h1: vec![0.0; W * T],
            h2: vec![0.0; W * T],
            h3: vec![0.0; W * T],
        })
    }

    /// One window: `inv` `[9][100]`, `basis` `[10][100]` (from
    /// [`crate::features::equivariant_input`]) → `[y_x, y_y, z_x, z_y]`.
    pub fn forward(&mut self, inv: &[f32], basis: &[f32]) -> [f32; 4] {
        self.c1.forward(inv, &mut self.h1);
        self.c2.forward(&self.h1, &mut self.h2);
        // Global context: mean over time → dense → ReLU, added to every step.
        let mut mean = [0.0f32; W];
        for (c, m) in mean.iter_mut().enumerate() {
            *m = self.h2[c * T..(c + 1) * T].iter().sum::<f32>() / T as f32;
        }
        for o in 0..W {
            let g = (self.ctx_b[o] + (0..W).map(|i| self.ctx_w[o * W + i] * mean[i]).sum::<f32>()).max(0.0);
            for v in &mut self.h2[o * T..(o + 1) * T] {
                *v += g;
            }
        }
        self.c3.forward(&self.h2, &mut self.h3);
        // Head: 1×1 conv over [h3; inv] → 4 basis weights and the axis gate.
        let cin = W + INV_CHANNELS;
        let mut out = [0.0f32; 4];
        let mut wt = [0.0f32; T];
        for j in 0..=BASIS {
            wt.fill(self.head_b[j]);
            for c in 0..cin {
                let wv = self.head_w[j * cin + c];
                let src = if c < W { &self.h3[c * T..(c + 1) * T] } else { &inv[(c - W) * T..(c - W + 1) * T] };
                for (r, s) in wt.iter_mut().zip(src) {
                    *r += wv * s;
                }
            }
            if j < BASIS {
                let bx = &basis[j * T..(j + 1) * T];
                let by = &basis[(BASIS + j) * T..(BASIS + j + 1) * T];
                out[0] += wt.iter().zip(bx).map(|(a, b)| a * b).sum::<f32>();
                out[1] += wt.iter().zip(by).map(|(a, b)| a * b).sum::<f32>();
            } else {
                let qx = &basis[2 * BASIS * T..(2 * BASIS + 1) * T];
                let qy = &basis[(2 * BASIS + 1) * T..(2 * BASIS + 2) * T];
                for t in 0..T {
                    let x = wt[t];
                    let g = x.max(0.0) + (-x.abs()).exp().ln_1p();
                    out[2] += g * qx[t];
                    out[3] += g * qy[t];
                }
            }
        }
        out.map(|v| v / T as f32)
    }
}
