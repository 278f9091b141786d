//! The two networks, in candle.
//!
//! - [`PaperNet`]: the paper's CNN (three Conv1d with BatchNorm and ReLU,
//!   mean pooling, two dense layers, a scalar head and a (cos, sin) head).
//! - [`EquiNet`]: the default model. A small dilated CNN sees only
//!   rotation-invariant features and outputs, per time step, weights for
//!   the four horizontal basis vectors of [`crate::features`]; the output is
//!   their weighted mean, an *evidence vector* whose angle is the mounting
//!   and whose length is how much the window says. It turns exactly with
//!   the mounting, so no rotation has to be learned.

use candle_core::{Module, ModuleT, Result, Tensor, D};
use candle_nn::{batch_norm, conv1d, linear, BatchNorm, BatchNormConfig, Conv1d, Conv1dConfig, Linear, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::features::{BASIS, INV_CHANNELS};
use mountnet_core::window::{CHANNELS, WINDOW_LEN};

/// Which network.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Arch {
    /// The paper's CNN.
    Paper,
    /// The rotation-equivariant evidence network (the default).
    Equivariant,
}

impl Arch {
    /// Name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Arch::Paper => "paper",
            Arch::Equivariant => "equivariant",
        }
    }
}

fn bn(n: usize, vb: VarBuilder) -> Result<BatchNorm> {
    batch_norm(n, BatchNormConfig { eps: 1e-5, remove_mean: true, affine: true, momentum: 0.1 }, vb)
}

/// A conv, its batch norm and a ReLU.
#[derive(Clone, Debug)]
struct ConvBnRelu {
    conv: Conv1d,
    bn: BatchNorm,
}

impl ConvBnRelu {
    fn new(c_in: usize, c_out: usize, k: usize, cfg: Conv1dConfig, vb: VarBuilder, name: &str) -> Result<Self> {
        Ok(ConvBnRelu { conv: conv1d(c_in, c_out, k, cfg, vb.pp(format!("{name}.conv")))?, bn: bn(c_out, vb.pp(format!("{name}.bn")))? })
    }
    fn forward_t(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        self.bn.forward_t(&self.conv.forward(x)?, train)?.relu()
    }
}

/// The paper's MountNet: input `(B, 6, 100)`.
///
/// Conv1d 6→32 (k 20, stride 5), 32→64 (k 3), 64→128 (k 3), each with
/// BatchNorm and ReLU; mean over time; dense 128→32→16 with ReLU; a scalar
/// angle head (16→1) and a (cos, sin) head (16→2). 39,905 trainable
/// parameters with the scalar head, as the paper counts, plus 34 for the
/// (cos, sin) head.
#[derive(Clone, Debug)]
pub struct PaperNet {
    c1: ConvBnRelu,
    c2: ConvBnRelu,
    c3: ConvBnRelu,
    d1: Linear,
    d2: Linear,
    scalar: Linear,
    vector: Linear,
}

impl PaperNet {
    /// Declare the variables under `vb`.
    pub fn new(vb: VarBuilder) -> Result<Self> {
        let s5 = Conv1dConfig { stride: 5, ..Default::default() };
        Ok(PaperNet {
            c1: ConvBnRelu::new(CHANNELS, 32, 20, s5, vb.clone(), "c1")?,
            c2: ConvBnRelu::new(32, 64, 3, Default::default(), vb.clone(), "c2")?,
            c3: ConvBnRelu::new(64, 128, 3, Default::default(), vb.clone(), "c3")?,
            d1: linear(128, 32, vb.pp("d1"))?,
            d2: linear(32, 16, vb.pp("d2"))?,
            scalar: linear(16, 1, vb.pp("scalar"))?,
            vector: linear(16, 2, vb.pp("vector"))?,
        })
    }

    /// `(scalar angle (B, 1), (cos, sin) (B, 2))`.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Result<(Tensor, Tensor)> {
        let h = self.c3.forward_t(&self.c2.forward_t(&self.c1.forward_t(x, train)?, train)?, train)?;
        let h = h.mean(D::Minus1)?;
        let h = self.d2.forward(&self.d1.forward(&h)?.relu()?)?.relu()?;
        Ok((self.scalar.forward(&h)?, self.vector.forward(&h)?))
    }
}

/// The basis vector (R90·a_h) and invariant feature (ω_z) of the classical
/// lateral evidence Σ −ω_z·R90·a_h, which the equivariant head starts from.
pub const CLASSICAL_BASIS: usize = 1;
/// See [`CLASSICAL_BASIS`].
pub const CLASSICAL_FEATURE: usize = 1;
/// The basis vector (R90·ω_h) and invariant feature (a_z) of the
/// vertical-curvature evidence Σ a_z·R90·ω_h, which the head also starts
/// from: over crests and dips a_z = v·q (q the nose-up pitch rate), so
/// Σ a_z·ω_h points to the vehicle's right and R90 of it forward.
pub const VERTICAL_BASIS: usize = 3;
/// See [`VERTICAL_BASIS`].
pub const VERTICAL_FEATURE: usize = 0;
/// The invariant feature |ω_z| that closes the axis gate in turns at initialisation.
pub const STRAIGHT_FEATURE: usize = 8;

/// log(1 + eˣ), computed stably.
fn softplus(x: &Tensor) -> Result<Tensor> {
    // max(x, 0) + log(1 + e^(−|x|))
    x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?
}

/// Width of [`EquiNet`]'s hidden layers.
pub const EQUI_WIDTH: usize = 16;

/// The equivariant evidence network: inputs `inv (B, 9, 100)` and
/// `basis (B, 10, 100)` from [`crate::features::equivariant_input`].
///
/// Three Conv1d (k 7, dilations 1, 2, 4, "same" padding) with BatchNorm and
/// ReLU over the invariant features, a global context (mean over time →
/// dense → ReLU, added back before the third conv), and a 1×1 conv from
/// the hidden layer and the invariant features (a skip) to four weights per
/// time step for the basis vectors and a gate (softplus) for the axis basis.
/// Output `(B, 4)`: y = Σ_t Σ_k w_k(t)·b_k(t) / 100 and z = Σ_t g(t)·q(t) / 100.
#[derive(Clone, Debug)]
pub struct EquiNet {
    c1: ConvBnRelu,
    c2: ConvBnRelu,
    c3: ConvBnRelu,
    ctx: Linear,
    head: Conv1d,
}

impl EquiNet {
    /// Declare the variables under `vb`.
    pub fn new(vb: VarBuilder) -> Result<Self> {
        let w = EQUI_WIDTH;
        let dil = |d: usize| Conv1dConfig { padding: 3 * d, dilation: d, ..Default::default() };
        Ok(EquiNet {
            c1: ConvBnRelu::new(INV_CHANNELS, w, 7, dil(1), vb.clone(), "c1")?,
            c2: ConvBnRelu::new(w, w, 7, dil(2), vb.clone(), "c2")?,
            c3: ConvBnRelu::new(w, w, 7, dil(4), vb.clone(), "c3")?,
            ctx: linear(w, w, vb.pp("ctx"))?,
            head: conv1d(w + INV_CHANNELS, BASIS + 1, 1, Default::default(), vb.pp("head"))?,
        })
    }

    /// The per-time-step basis weights `(B, 4, 100)`.
    pub fn weights_t(&self, inv: &Tensor, train: bool) -> Result<Tensor> {
        let h = self.c2.forward_t(&self.c1.forward_t(inv, train)?, train)?;
        let g = self.ctx.forward(&h.mean(D::Minus1)?)?.relu()?.unsqueeze(D::Minus1)?;
        let h = self.c3.forward_t(&h.broadcast_add(&g)?, train)?;
        // The head also sees the invariant features themselves, so weights
        // linear in them (the classical estimator's ω_z) are one step away.
        self.head.forward(&Tensor::cat(&[&h, inv], 1)?)
    }

    /// The evidence `(B, 4)`: the signed vector y (ψ) then the axis vector z (2ψ).
    pub fn forward_t(&self, inv: &Tensor, basis: &Tensor, train: bool) -> Result<Tensor> {
        let out = self.weights_t(inv, train)?;
        let w = out.narrow(1, 0, BASIS)?;
        // The axis weight is a gate ≥ 0 on each sample's scatter.
        let g = softplus(&out.narrow(1, BASIS, 1)?)?;
        let bx = basis.narrow(1, 0, BASIS)?;
        let by = basis.narrow(1, BASIS, BASIS)?;
        let q = basis.narrow(1, 2 * BASIS, 2)?;
        let yx = (&w * &bx)?.sum((1, 2))?;
        let yy = (&w * &by)?.sum((1, 2))?;
        let z = q.broadcast_mul(&g)?.sum(2)?;
        let y = Tensor::stack(&[yx, yy], 1)?;
        Tensor::cat(&[&y, &z], 1)? / WINDOW_LEN as f64
    }
}
