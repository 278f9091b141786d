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
//! the rest is copied. The third convolution's input adds the window's
//! global context to every step, but the convolution is linear: its part
//! over the second layer's output streams the same way (over fewer tiles,
//! as it reaches ±12 steps further), and the context's part is added after.
//! The results are bit-identical to a full pass. The head always runs in
//! full.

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
/// The last tile is narrower: it holds the window's last `T % TILE` steps
/// (4), and a full tile would compute 12 steps past the end.
const TAIL: usize = 8;
/// Output channels summed at once, so that each loaded input tile serves
/// several: 4 with AVX2 (8 of the 16 ymm registers hold the sums), 2 with
/// the baseline's 16 xmm registers.
const OUT_BLOCK_AVX2: usize = 4;
const OUT_BLOCK_BASELINE: usize = 2;
/// Tiles that cover the window's steps (the last one [`TAIL`] wide).
const T_TILES: usize = T.div_ceil(TILE);
const _: () = assert!(!T.is_multiple_of(TILE) && T % TILE <= TAIL && TAIL < TILE);
/// Zero padding on each side of a buffered channel: the reach of the widest
/// tap (k 7, dilation 4), rounded up.
const PAD: usize = 12;
/// Length of a buffered channel: padding, the tiles, padding.
const STRIDE: usize = PAD + T_TILES * TILE + PAD;
/// Reach of the first two convolutions together (k 7 at dilations 1 and 2), steps.
const REACH_12: usize = K / 2 + K / 2 * 2;
/// Reach of all three (the third at dilation 4).
const REACH_123: usize = REACH_12 + K / 2 * DIL_3;
/// Dilation of the third convolution.
const DIL_3: usize = 4;
/// When a window is the previous one moved on by [`STEP_LEN`], the outputs of
/// the first two layers at steps `1 + REACH_12 ..= T − 1 − STEP_LEN − REACH_12`
/// are the previous ones moved by [`STEP_LEN`] (step 0 differs: its
/// differences have no predecessor). These are the whole tiles inside that range.
const REUSE_12: std::ops::Range<usize> = (1 + REACH_12).div_ceil(TILE)..(T - STEP_LEN - REACH_12) / TILE;
/// The same for the linear part of the third convolution (before the global
/// context and the ReLU): fewer tiles, as it reaches further.
const REUSE_3: std::ops::Range<usize> = (1 + REACH_123).div_ceil(TILE)..(T - STEP_LEN - REACH_123) / TILE;
const _: () = assert!(REUSE_12.start < REUSE_12.end && REUSE_12.end < T_TILES);
const _: () = assert!(REUSE_3.start < REUSE_3.end && REUSE_3.end < T_TILES);
/// Every tile.
const ALL_TILES: [usize; T_TILES] = outside(0..0);
/// The tiles outside [`REUSE_12`] and [`REUSE_3`]: what a streamed call computes again.
const EDGE_12: [usize; T_TILES - (REUSE_12.end - REUSE_12.start)] = outside(REUSE_12);
const EDGE_3: [usize; T_TILES - (REUSE_3.end - REUSE_3.start)] = outside(REUSE_3);

/// For each step of the third conv's output, the taps `lo..hi` that land
/// inside the window (at dilation 4: all 7 but within 12 steps of an edge).
const TAPS_3: [(u8, u8); T] = {
    let (reach, dil) = (K / 2 * DIL_3, DIL_3);
    let mut a = [(0u8, 0u8); T];
    let mut t = 0;
    while t < T {
        // Tap k reads step t + k·dil − reach, inside when in 0..T.
        let (mut lo, mut hi) = (K, 0);
        let mut k = 0;
        while k < K {
            if t + k * dil >= reach && t + k * dil < T + reach {
                if k < lo {
                    lo = k;
                }
                hi = k + 1;
            }
            k += 1;
        }
        a[t] = (lo as u8, hi as u8);
        t += 1;
    }
    a
};

/// The tiles `0..T_TILES` outside `r`, in order (`N` of them).
const fn outside<const N: usize>(r: std::ops::Range<usize>) -> [usize; N] {
    let mut a = [0; N];
    let (mut i, mut n) = (0, 0);
    while i < T_TILES {
        if i < r.start || i >= r.end {
            a[n] = i;
            n += 1;
        }
        i += 1;
    }
    assert!(n == N);
    a
}

/// A conv with its batch norm folded in (then a ReLU, or not).
#[derive(Clone, Debug)]
struct FoldedConv {
    /// `[out][in][k]`.
    w: Vec<f32>,
    /// The same weights blocked for the kernels: `[out / OB][in][k][OB]`, for
    /// OB = [`OUT_BLOCK_AVX2`] and [`OUT_BLOCK_BASELINE`].
    w_avx2: Vec<f32>,
    w_baseline: Vec<f32>,
    b: Vec<f32>,
    c_in: usize,
    dil: usize,
}

fn values(model: &Model, name: &str) -> Result<Vec<f32>, ModelError> {
    let data = model.varmap.data().lock().expect("varmap lock");
    let t: &Tensor = data.get(name).ok_or_else(|| ModelError::Invalid { path: "model".into(), msg: format!("tensor '{name}' missing") })?.as_tensor();
    Ok(t.flatten_all()?.to_vec1::<f32>()?)
}

/// `[out][in][k]` weights as `[out / ob][in][k][ob]`.
fn blocked(w: &[f32], c_in: usize, ob: usize) -> Vec<f32> {
    let mut b = Vec::with_capacity(w.len());
    for o0 in (0..W).step_by(ob) {
        for i in 0..c_in {
            for k in 0..K {
                b.extend((0..ob).map(|j| w[((o0 + j) * c_in + i) * K + k]));
            }
        }
    }
    b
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
        let (w_avx2, w_baseline) = (blocked(&w, c_in, OUT_BLOCK_AVX2), blocked(&w, c_in, OUT_BLOCK_BASELINE));
        Ok(FoldedConv { w, w_avx2, w_baseline, b, c_in, dil })
    }

    /// `x` is `[c_in][STRIDE]` and `out` is `[W][STRIDE]`, both padded (see
    /// [`PAD`]). Each output tile of [`TILE`] steps (the last [`TAIL`]) for
    /// `OB` channels is summed over every input and tap in registers and
    /// stored once, through a ReLU if `RELU`; only the listed `tiles` are
    /// computed. `FMA` fuses the multiply-adds (only where the CPU has FMA:
    /// elsewhere `mul_add` is a slow call).
    #[inline(always)]
    fn forward<const FMA: bool, const OB: usize, const RELU: bool, const CIN: usize, const DIL: usize>(&self, x: &[f32], out: &mut [f32], tiles: &[usize]) {
        debug_assert!(CIN == self.c_in && DIL == self.dil);
        let wb = if OB == OUT_BLOCK_AVX2 { &self.w_avx2 } else { &self.w_baseline };
        debug_assert_eq!(wb.len(), W * self.c_in * K);
        for (blk, w) in wb.chunks_exact(CIN * K * OB).enumerate() {
            let o0 = blk * OB;
            let bias: &[f32; OB] = self.b[o0..o0 + OB].try_into().expect("bias block");
            for &tile in tiles {
                if tile == T_TILES - 1 {
                    Self::tile::<FMA, OB, TAIL, RELU, DIL>(x, w, bias, out, o0, tile);
                } else {
                    Self::tile::<FMA, OB, TILE, RELU, DIL>(x, w, bias, out, o0, tile);
                }
            }
            // The steps past the window's end are the next layer's padding.
            for j in 0..OB {
                out[(o0 + j) * STRIDE + PAD + T..(o0 + j + 1) * STRIDE].fill(0.0);
            }
        }
    }

    /// One tile of `TW` steps for the `OB` channels from `o0`, with their
    /// blocked weights `w` (`[in][k][OB]`).
    #[inline(always)]
    fn tile<const FMA: bool, const OB: usize, const TW: usize, const RELU: bool, const DIL: usize>(x: &[f32], w: &[f32], bias: &[f32; OB], out: &mut [f32], o0: usize, tile: usize) {
        let mut acc = [[0.0f32; TW]; OB];
        for (a, &b) in acc.iter_mut().zip(bias) {
            *a = [b; TW];
        }
        let start = PAD + tile * TILE - K / 2 * DIL;
        let span = (K - 1) * DIL + TW;
        for (i, wi) in w.chunks_exact(K * OB).enumerate() {
            let xi = &x[i * STRIDE + start..i * STRIDE + start + span];
            for (k, wk) in wi.chunks_exact(OB).enumerate() {
                let src: &[f32; TW] = xi[k * DIL..k * DIL + TW].try_into().expect("tile");
                for (a, &wv) in acc.iter_mut().zip(wk) {
                    for (a, &v) in a.iter_mut().zip(src) {
                        *a = madd::<FMA>(wv, v, *a);
                    }
                }
            }
        }
        for (j, a) in acc.iter().enumerate() {
            let dst = &mut out[(o0 + j) * STRIDE + PAD + tile * TILE..][..TW];
            for (d, &v) in dst.iter_mut().zip(a) {
                *d = if RELU { v.max(0.0) } else { v };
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
    /// stays zero. `lin3` is the third conv's linear part (before the global
    /// context and the ReLU), `h3` its output.
    x: Vec<f32>,
    h1: Vec<f32>,
    h2: Vec<f32>,
    lin3: Vec<f32>,
    h3: Vec<f32>,
    /// The previous call's invariant input, and which instruction set made
    /// the buffers from it (0 = none yet, 1 = baseline, 2 = AVX2+FMA).
    prev_inv: Vec<f32>,
    prev_path: u8,
    /// Calls that reused the previous window's convolutions.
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
            c3: FoldedConv::new(model, "c3", W, DIL_3)?,
            ctx_w: values(model, "ctx.weight")?,
            ctx_b: values(model, "ctx.bias")?,
            head_w: values(model, "head.weight")?,
            head_b: values(model, "head.bias")?,
            x: vec![0.0; INV_CHANNELS * STRIDE],
            h1: vec![0.0; W * STRIDE],
            h2: vec![0.0; W * STRIDE],
            lin3: vec![0.0; W * STRIDE],
            h3: vec![0.0; W * STRIDE],
            prev_inv: vec![0.0; INV_CHANNELS * T],
            prev_path: 0,
            streamed: 0,
        })
    }

    /// Calls so far that reused the previous window's convolutions.
    pub fn streamed(&self) -> u64 {
        self.streamed
    }

    /// Whether `inv` is the previous call's input moved on by [`STEP_LEN`]
    /// samples, bit for bit where the two windows overlap, through the same
    /// instruction set.
    fn follows_previous(&self, inv: &[f32], path: u8) -> bool {
        self.prev_path == path && inv.chunks_exact(T).zip(self.prev_inv.chunks_exact(T)).all(|(new, old)| new[1..T - STEP_LEN].iter().zip(&old[1 + STEP_LEN..]).all(|(a, b)| a.to_bits() == b.to_bits()))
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
        let (tiles_12, tiles_3): (&[usize], &[usize]) = if self.follows_previous(inv, path) {
            // Move the reusable tiles' values on by STEP_LEN, then compute the edges.
            for (h, r) in [(&mut self.h1, &REUSE_12), (&mut self.h2, &REUSE_12), (&mut self.lin3, &REUSE_3)] {
                let (dst, len) = (PAD + r.start * TILE, (r.end - r.start) * TILE);
                for c in 0..W {
                    h.copy_within(c * STRIDE + dst + STEP_LEN..c * STRIDE + dst + STEP_LEN + len, c * STRIDE + dst);
                }
            }
            self.streamed += 1;
            (&EDGE_12, &EDGE_3)
        } else {
            (&ALL_TILES, &ALL_TILES)
        };
        self.prev_inv.copy_from_slice(inv);
        self.prev_path = path;
        self.c1.forward::<FMA, OB, true, INV_CHANNELS, 1>(&self.x, &mut self.h1, tiles_12);
        self.c2.forward::<FMA, OB, true, W, 2>(&self.h1, &mut self.h2, tiles_12);
        // The third conv runs on h2 + g, g the global context (mean over
        // time → dense → ReLU) added to every step of the window but not to
        // the zero padding. Being linear, it is conv(h2) (streamable) plus,
        // at each step, the sum of W_k·g over the taps k that land inside
        // the window; then the ReLU.
        self.c3.forward::<FMA, OB, false, W, DIL_3>(&self.h2, &mut self.lin3, tiles_3);
        let mut mean = [0.0f32; W];
        for (i, m) in mean.iter_mut().enumerate() {
            *m = self.h2[i * STRIDE + PAD..i * STRIDE + PAD + T].iter().sum::<f32>() / T as f32;
        }
        let mut g = [0.0f32; W];
        for (o, g) in g.iter_mut().enumerate() {
            *g = (self.ctx_b[o] + (0..W).map(|i| self.ctx_w[o * W + i] * mean[i]).sum::<f32>()).max(0.0);
        }
        for o in 0..W {
            // wg[k] = Σ_i W_k[o][i]·g[i]; each step adds the sum over its
            // taps inside the window, a difference of prefix sums.
            let mut prefix = [0.0f32; K + 1];
            for k in 0..K {
                let wk = (0..W).map(|i| self.c3.w[(o * W + i) * K + k] * g[i]).sum::<f32>();
                prefix[k + 1] = prefix[k] + wk;
            }
            let (lin, h3) = (&self.lin3[o * STRIDE + PAD..o * STRIDE + PAD + T], &mut self.h3[o * STRIDE + PAD..o * STRIDE + PAD + T]);
            for ((h, &l), &(lo, hi)) in h3.iter_mut().zip(lin).zip(&TAPS_3) {
                *h = (l + (prefix[hi as usize] - prefix[lo as usize])).max(0.0);
            }
        }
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
