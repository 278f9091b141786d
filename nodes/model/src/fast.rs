//! An allocation-free forward pass of [`crate::arch::EquiNet`] for the edge:
//! batch norm folded into the conv weights, the dilated convolutions as
//! direct loops over zero-padded channels, summed in register tiles of 16
//! steps (the compiler vectorises them), every buffer allocated once. It computes what
//! the candle network computes in eval mode; a test holds the two together.
//!
//! On x86-64 CPUs with AVX2 and FMA (checked at run time) the same loops are
//! compiled a second time for those instructions: 8-wide fused multiply-adds
//! instead of the baseline target's 4-wide SSE2 multiplies and adds.
//!
//! **Streaming.** Successive windows of a drive overlap by 4.5 s: the new
//! window is the previous one moved on by [`STEP_LEN`] samples. The first two
//! convolutions only see ±3 and ±6 neighbouring steps, so away from the
//! window's edges their outputs are the previous call's, moved by
//! [`STEP_LEN`]. When the input says so (bit-for-bit equal where the windows
//! overlap), only the edge tiles of those two layers are computed again, and
//! the rest is copied. The results are bit-identical to a full pass. The
//! third convolution and the head depend on the window's global context and
//! always run in full.

use candle_core::Tensor;

use crate::arch::EQUI_WIDTH;
use crate::features::{BASIS, INV_CHANNELS};
use crate::weights::{Model, ModelError, Net};
use mountnet_core::window::{STEP_LEN, WINDOW_LEN};

const K: usize = 7;
const T: usize = WINDOW_LEN;
const W: usize = EQUI_WIDTH;
const BN_EPS: f32 = 1e-5;
/// Steps summed in registers at once (two AVX registers).
const TILE: usize = 16;
/// Output channels summed at once, so that each loaded input tile serves
/// several: 4 with AVX2 (8 of the 16 ymm registers hold the sums), 2 with
/// the baseline's 16 xmm registers.
const OUT_BLOCK_AVX2: usize = 4;
const OUT_BLOCK_BASELINE: usize = 2;
/// Tiles that cover the window's steps.
const T_TILES: usize = T.div_ceil(TILE);
/// Zero padding on each side of a buffered channel: the reach of the widest
/// tap (k 7, dilation 4), rounded up.
const PAD: usize = 12;
/// Length of a buffered channel: padding, the tiles, padding.
const STRIDE: usize = PAD + T_TILES * TILE + PAD;
/// Reach of the first two convolutions together (k 7 at dilations 1 and 2), steps.
const REACH_12: usize = K / 2 + K / 2 * 2;
/// When a window is the previous one moved on by [`STEP_LEN`], the outputs of
/// the first two layers at steps `1 + REACH_12 ..= T − 1 − STEP_LEN − REACH_12`
/// are the previous ones moved by [`STEP_LEN`] (step 0 differs: its
/// differences have no predecessor). These are the whole tiles inside that range.
const REUSE_TILES: std::ops::Range<usize> = (1 + REACH_12).div_ceil(TILE)..(T - STEP_LEN - REACH_12) / TILE;
const _: () = assert!(REUSE_TILES.start < REUSE_TILES.end && REUSE_TILES.end <= T_TILES);
/// Every tile.
const ALL_TILES: [usize; T_TILES] = {
    let mut a = [0; T_TILES];
    let mut i = 0;
    while i < T_TILES {
        a[i] = i;
        i += 1;
    }
    a
};
/// The tiles outside [`REUSE_TILES`]: what a streamed call computes again.
const EDGE_TILES: [usize; T_TILES - (REUSE_TILES.end - REUSE_TILES.start)] = {
    let mut a = [0; T_TILES - (REUSE_TILES.end - REUSE_TILES.start)];
    let (mut i, mut n) = (0, 0);
    while i < T_TILES {
        if i < REUSE_TILES.start || i >= REUSE_TILES.end {
            a[n] = i;
            n += 1;
        }
        i += 1;
    }
    a
};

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

    /// `x` is `[c_in][STRIDE]` and `out` is `[W][STRIDE]`, both padded (see
    /// [`PAD`]). Each output tile of [`TILE`] steps for `OB` channels
    /// is summed over every input and tap in registers and stored once;
    /// only the listed `tiles` are computed. `FMA` fuses the multiply-adds
    /// (only where the CPU has FMA: elsewhere `mul_add` is a slow call).
    #[inline(always)]
    fn forward<const FMA: bool, const OB: usize>(&self, x: &[f32], out: &mut [f32], tiles: &[usize]) {
        let reach = K / 2 * self.dil;
        let per_out = self.c_in * K;
        for o0 in (0..W).step_by(OB) {
            for &tile in tiles {
                let mut acc = [[0.0f32; TILE]; OB];
                for (j, a) in acc.iter_mut().enumerate() {
                    *a = [self.b[o0 + j]; TILE];
                }
                let start = PAD + tile * TILE - reach;
                for i in 0..self.c_in {
                    let xi = &x[i * STRIDE + start..];
                    for k in 0..K {
                        let src: &[f32; TILE] = xi[k * self.dil..k * self.dil + TILE].try_into().expect("tile");
                        for (j, a) in acc.iter_mut().enumerate() {
                            let wv = self.w[(o0 + j) * per_out + i * K + k];
                            for (a, &v) in a.iter_mut().zip(src) {
                                *a = madd::<FMA>(wv, v, *a);
                            }
                        }
                    }
                }
                for (j, a) in acc.iter().enumerate() {
                    let dst = &mut out[(o0 + j) * STRIDE + PAD + tile * TILE..][..TILE];
                    for (d, &v) in dst.iter_mut().zip(a) {
                        *d = v.max(0.0);
                    }
                }
            }
            // The steps past the window's end are the next layer's padding.
            for j in 0..OB {
                out[(o0 + j) * STRIDE + PAD + T..(o0 + j + 1) * STRIDE].fill(0.0);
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
    /// The padded input and activations, `[channels][STRIDE]`; their padding
    /// stays zero. `h2` is before the global context is added, `h2c` after.
    x: Vec<f32>,
    h1: Vec<f32>,
    h2: Vec<f32>,
    h2c: Vec<f32>,
    h3: Vec<f32>,
    /// The previous call's invariant input, and which instruction set made
    /// `h1` and `h2` from it (0 = none yet, 1 = baseline, 2 = AVX2+FMA).
    prev_inv: Vec<f32>,
    prev_path: u8,
    /// Calls that reused the previous window's first two layers.
    streamed: u64,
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
            x: vec![0.0; INV_CHANNELS * STRIDE],
            h1: vec![0.0; W * STRIDE],
            h2: vec![0.0; W * STRIDE],
            h2c: vec![0.0; W * STRIDE],
            h3: vec![0.0; W * STRIDE],
            prev_inv: vec![0.0; INV_CHANNELS * T],
            prev_path: 0,
            streamed: 0,
        })
    }

    /// Calls so far that reused the previous window's first two layers.
    pub fn streamed(&self) -> u64 {
        self.streamed
    }

    /// Whether `inv` is the previous call's input moved on by [`STEP_LEN`]
    /// samples, bit for bit where the two windows overlap, through the same
    /// instruction set.
    fn follows_previous(&self, inv: &[f32], path: u8) -> bool {
        self.prev_path == path
            && inv.chunks_exact(T).zip(self.prev_inv.chunks_exact(T)).all(|(new, old)| new[1..T - STEP_LEN].iter().zip(&old[1 + STEP_LEN..]).all(|(a, b)| a.to_bits() == b.to_bits()))
    }

    /// One window: `inv` `[9][100]`, `basis` `[10][100]` (from
    /// [`crate::features::equivariant_input`]) → `[y_x, y_y, z_x, z_y]`.
    pub fn forward(&mut self, inv: &[f32], basis: &[f32]) -> [f32; 4] {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has the features the function is compiled for.
            return unsafe { self.forward_avx2_fma(inv, basis) };
        }
        self.forward_impl::<false, OUT_BLOCK_BASELINE>(inv, basis, 1)
    }

    /// [`Self::forward`] without the run-time dispatch: the baseline target's instructions.
    pub fn forward_baseline(&mut self, inv: &[f32], basis: &[f32]) -> [f32; 4] {
        self.forward_impl::<false, OUT_BLOCK_BASELINE>(inv, basis, 1)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn forward_avx2_fma(&mut self, inv: &[f32], basis: &[f32]) -> [f32; 4] {
        self.forward_impl::<true, OUT_BLOCK_AVX2>(inv, basis, 2)
    }

    #[inline(always)]
    fn forward_impl<const FMA: bool, const OB: usize>(&mut self, inv: &[f32], basis: &[f32], path: u8) -> [f32; 4] {
        for (c, src) in inv.chunks_exact(T).enumerate() {
            self.x[c * STRIDE + PAD..c * STRIDE + PAD + T].copy_from_slice(src);
        }
        let tiles: &[usize] = if self.follows_previous(inv, path) {
            // Move the reusable tiles' values on by STEP_LEN, then compute the edges.
            let dst = PAD + REUSE_TILES.start * TILE;
            let len = (REUSE_TILES.end - REUSE_TILES.start) * TILE;
            for h in [&mut self.h1, &mut self.h2] {
                for c in 0..W {
                    h.copy_within(c * STRIDE + dst + STEP_LEN..c * STRIDE + dst + STEP_LEN + len, c * STRIDE + dst);
                }
            }
            self.streamed += 1;
            &EDGE_TILES
        } else {
            &ALL_TILES
        };
        self.prev_inv.copy_from_slice(inv);
        self.prev_path = path;
        self.c1.forward::<FMA, OB>(&self.x, &mut self.h1, tiles);
        self.c2.forward::<FMA, OB>(&self.h1, &mut self.h2, tiles);
        // Global context: mean over time → dense → ReLU, added to every step.
        let mut mean = [0.0f32; W];
        for (c, m) in mean.iter_mut().enumerate() {
            *m = self.h2[c * STRIDE + PAD..c * STRIDE + PAD + T].iter().sum::<f32>() / T as f32;
        }
        for o in 0..W {
            let g = (self.ctx_b[o] + (0..W).map(|i| self.ctx_w[o * W + i] * mean[i]).sum::<f32>()).max(0.0);
            let (src, dst) = (&self.h2[o * STRIDE + PAD..o * STRIDE + PAD + T], &mut self.h2c[o * STRIDE + PAD..o * STRIDE + PAD + T]);
            for (d, s) in dst.iter_mut().zip(src) {
                *d = s + g;
            }
        }
        self.c3.forward::<FMA, OB>(&self.h2c, &mut self.h3, &ALL_TILES);
        // Head: 1×1 conv over [h3; inv] → 4 basis weights and the axis gate.
        let cin = W + INV_CHANNELS;
        let mut out = [0.0f32; 4];
        let mut wt = [0.0f32; T];
        for j in 0..=BASIS {
            wt.fill(self.head_b[j]);
            for c in 0..cin {
                let wv = self.head_w[j * cin + c];
                let src = if c < W { &self.h3[c * STRIDE + PAD..c * STRIDE + PAD + T] } else { &inv[(c - W) * T..(c - W + 1) * T] };
                for (r, s) in wt.iter_mut().zip(src) {
                    *r = madd::<FMA>(wv, *s, *r);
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

/// `a·b + c`, fused where `FMA` says the CPU can.
#[inline(always)]
fn madd<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}
