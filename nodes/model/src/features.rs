//! Network inputs made from a levelled 5 s window (pure arithmetic, no candle,
//! no allocation): the paper's raw 6-channel input and the equivariant
//! model's rotation-invariant features plus its horizontal basis vectors.

use mountnet_core::window::{CHANNELS, WINDOW_LEN};

/// A levelled window: acc x', y', z' (gravity removed), gyro x', y', z'.
pub type WindowData = [[f32; CHANNELS]; WINDOW_LEN];

/// Channels of the rotation-invariant feature input.
pub const INV_CHANNELS: usize = 9;
/// Horizontal basis vectors per time step: a_h, R90·a_h, ω_h, R90·ω_h.
pub const BASIS: usize = 4;
/// Rows of the basis input: x components of the 4 basis vectors, their y
/// components, then the axis basis (ã_x² − ã_y², 2·ã_x·ã_y).
pub const BASIS_ROWS: usize = 2 * BASIS + 2;
/// Gyro scale of the equivariant model's features (rad/s → comparable to m/s²).
pub const GYRO_FEATURE_SCALE: f32 = 10.0;

/// Rotate a window's horizontal axes by `delta` radians about up (the
/// convention's synthetic mounting: a mounting ψ becomes ψ + δ).
pub fn rotate_window(w: &mut [[f32; CHANNELS]], delta: f32) {
    let (s, c) = delta.sin_cos();
    for x in w.iter_mut() {
        let (ax, ay) = (x[0], x[1]);
        x[0] = c * ax - s * ay;
        x[1] = s * ax + c * ay;
        let (gx, gy) = (x[3], x[4]);
        x[3] = c * gx - s * gy;
        x[4] = s * gx + c * gy;
    }
}

/// The paper's input, channel-major `[6][n]` for `n` samples (100 for a
/// 5 s window, more for the longer windows of [`crate::weights::ModelInfo::window_s`]),
/// with the gyro channels multiplied by `gyro_scale` (1 is the paper's
/// literal recipe). `out` holds at least `6·n` values.
pub fn paper_input(w: &[[f32; CHANNELS]], gyro_scale: f32, out: &mut [f32]) {
    let n = w.len();
    debug_assert!(out.len() >= CHANNELS * n);
    for (t, x) in w.iter().enumerate() {
        for c in 0..CHANNELS {
            let k = if c >= 3 { gyro_scale } else { 1.0 };
            out[c * n + t] = x[c] * k;
        }
    }
}

/// The equivariant model's input.
///
/// - `inv`, `[9][100]`: a_z, ω_z, |a_h|, |ω_h|, a_h·ω_h, a_h×ω_h, |Δa_h|,
///   a_h×Δa_h, |ω_z| (gyro scaled by [`GYRO_FEATURE_SCALE`]): unchanged by any
///   rotation about up;
/// - `basis`, `[10][100]`: the x then y components of a_h, R90·a_h, ω_h,
///   R90·ω_h, which turn with the mounting, then the axis basis
///   (ã_x² − ã_y², 2·ã_x·ã_y) of the window-centred ã_h, which turns by
///   twice the mounting (it knows the axis, not its sign).
///
/// The network weighs the basis vectors with functions of `inv` only, so
/// its output turns exactly with the mounting.
pub fn equivariant_input(w: &WindowData, inv: &mut [f32], basis: &mut [f32]) {
    debug_assert_eq!(inv.len(), INV_CHANNELS * WINDOW_LEN);
    debug_assert_eq!(basis.len(), BASIS_ROWS * WINDOW_LEN);
    let g = GYRO_FEATURE_SCALE;
    let n = WINDOW_LEN;
    let (mut mx, mut my) = (0.0f32, 0.0f32);
    for x in w.iter() {
        mx += x[0];
        my += x[1];
    }
    let (mx, my) = (mx / n as f32, my / n as f32);
    for t in 0..n {
        let x = &w[t];
        let (ax, ay, az) = (x[0], x[1], x[2]);
        let (wx, wy, wz) = (x[3] * g, x[4] * g, x[5] * g);
        let p = if t > 0 { &w[t - 1] } else { x };
        let (dx, dy) = (ax - p[0], ay - p[1]);
        // Norms as sqrt of the sum of squares: the values are far from
        // overflow, and `hypot` is a slow library call.
        let f = [az, wz, (ax * ax + ay * ay).sqrt(), (wx * wx + wy * wy).sqrt(), ax * wx + ay * wy, ax * wy - ay * wx, (dx * dx + dy * dy).sqrt(), ax * dy - ay * dx, wz.abs()];
        for (c, v) in f.iter().enumerate() {
            inv[c * n + t] = *v;
        }
        let bx = [ax, -ay, wx, -wy];
        let by = [ay, ax, wy, wx];
        for k in 0..BASIS {
            basis[k * n + t] = bx[k];
            basis[(BASIS + k) * n + t] = by[k];
        }
        let (cx, cy) = (ax - mx, ay - my);
        basis[2 * BASIS * n + t] = cx * cx - cy * cy;
        basis[(2 * BASIS + 1) * n + t] = 2.0 * cx * cy;
    }
}

/// A smooth synthetic window starting `k` samples into a made-up drive, for
/// benchmarks: `smooth_window(k + 10)` is `smooth_window(k)` moved on by one
/// step, as the pipeline's consecutive windows are.
pub fn smooth_window(k: usize) -> WindowData {
    let mut w = [[0.0f32; CHANNELS]; WINDOW_LEN];
    for (t, x) in w.iter_mut().enumerate() {
        let t = (t + k) as f32 * 0.05;
        *x = [(t * 1.3).sin(), (t * 0.7).cos() * 0.5, 0.3 * (t * 9.0).sin(), 0.01 * (t * 5.0).sin(), -0.02 * t.cos(), 0.1 * (t * 0.3).sin()];
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window() -> WindowData {
        let mut w = [[0.0f32; CHANNELS]; WINDOW_LEN];
        for (t, x) in w.iter_mut().enumerate() {
            let t = t as f32 * 0.05;
            *x = [(t * 1.3).sin(), (t * 0.7).cos() * 0.5, 0.1 * t.sin(), 0.01 * t, -0.02 * t.cos(), 0.1 * (t * 0.3).sin()];
        }
        w
    }

    #[test]
    fn invariants_do_not_change_and_basis_turns_with_a_rotation() {
        let w = window();
        let mut r = w;
        rotate_window(&mut r, 0.7);
        let (mut i1, mut i2) = ([0.0; INV_CHANNELS * WINDOW_LEN], [0.0; INV_CHANNELS * WINDOW_LEN]);
        let (mut b1, mut b2) = ([0.0; BASIS_ROWS * WINDOW_LEN], [0.0; BASIS_ROWS * WINDOW_LEN]);
        equivariant_input(&w, &mut i1, &mut b1);
        equivariant_input(&r, &mut i2, &mut b2);
        for (a, b) in i1.iter().zip(&i2) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        let (s, c) = 0.7f32.sin_cos();
        for j in 0..BASIS * WINDOW_LEN {
            let (x, y) = (b1[j], b1[BASIS * WINDOW_LEN + j]);
            assert!((b2[j] - (c * x - s * y)).abs() < 1e-5);
            assert!((b2[BASIS * WINDOW_LEN + j] - (s * x + c * y)).abs() < 1e-5);
        }
        // The axis basis turns by twice the angle.
        let (s2, c2) = 1.4f32.sin_cos();
        let o = 2 * BASIS * WINDOW_LEN;
        for t in 0..WINDOW_LEN {
            let (x, y) = (b1[o + t], b1[o + WINDOW_LEN + t]);
            assert!((b2[o + t] - (c2 * x - s2 * y)).abs() < 1e-4);
            assert!((b2[o + WINDOW_LEN + t] - (s2 * x + c2 * y)).abs() < 1e-4);
        }
        // A rotation by zero changes nothing, one by 2π neither.
        let mut z = w;
        rotate_window(&mut z, std::f32::consts::TAU);
        assert!((z[10][0] - w[10][0]).abs() < 1e-5);
    }

    #[test]
    fn paper_input_is_channel_major_and_scales_gyro() {
        let w = window();
        let mut out = [0.0; CHANNELS * WINDOW_LEN];
        paper_input(&w, 10.0, &mut out);
        assert_eq!(out[3], w[3][0]);
        assert_eq!(out[5 * WINDOW_LEN + 7], w[7][5] * 10.0);
    }
}
