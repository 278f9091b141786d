//! Causal low-pass filter: a 4th-order Butterworth as two biquads, run sample
//! by sample (the live pipeline and the offline tools use the same code).

/// One second-order section, transposed direct form II.
#[derive(Clone, Copy, Debug, Default)]
pub struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    s: [f64; 2],
}

impl Biquad {
    /// A low-pass section at `fc` Hz with quality `q`, for sample rate `fs` Hz
    /// (bilinear transform with frequency pre-warping).
    pub fn lowpass(fc: f64, q: f64, fs: f64) -> Self {
        let w0 = 2.0 * std::f64::consts::PI * fc / fs;
        let (sn, cs) = w0.sin_cos();
        let alpha = sn / (2.0 * q);
        let a0 = 1.0 + alpha;
        let b1 = (1.0 - cs) / a0;
        Biquad {
            b: [b1 / 2.0, b1, b1 / 2.0],
            a: [-2.0 * cs / a0, (1.0 - alpha) / a0],
            s: [0.0; 2],
        }
    }

    /// Set the state as if the input had been `x` forever (no start-up transient).
    pub fn settle(&mut self, x: f64) {
        let [b0, b1, b2] = self.b;
        let [a1, a2] = self.a;
        let _ = b0;
        self.s[1] = (b2 - a2) * x;
        self.s[0] = (b1 - a1) * x + self.s[1];
    }

    /// Filter one sample.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.s[0];
        self.s[0] = self.b[1] * x - self.a[0] * y + self.s[1];
        self.s[1] = self.b[2] * x - self.a[1] * y;
        y
    }
}

/// A 4th-order Butterworth low-pass over `N` channels. When the cut-off is at
/// or above 0.45 × the sample rate there is nothing to remove and the filter
/// passes samples through unchanged (e.g. 10 or 20 Hz input).
#[derive(Clone, Debug)]
pub struct LowPass<const N: usize> {
    sections: Option<[[Biquad; 2]; N]>,
    fs: f64,
    fc: f64,
}

/// Q of the two sections of a 4th-order Butterworth.
const BUTTER4_Q: [f64; 2] = [0.541_196_100_146_197, 1.306_562_964_876_376_6];

impl<const N: usize> LowPass<N> {
    /// A filter with cut-off `fc` Hz for sample rate `fs` Hz.
    pub fn new(fc: f64, fs: f64) -> Self {
        let sections = (fc < 0.45 * fs).then(|| {
            let s = [Biquad::lowpass(fc, BUTTER4_Q[0], fs), Biquad::lowpass(fc, BUTTER4_Q[1], fs)];
            [s; N]
        });
        LowPass { sections, fs, fc }
    }

    /// Sample rate the filter was designed for, Hz.
    pub fn sample_rate(&self) -> f64 {
        self.fs
    }

    /// Cut-off, Hz.
    pub fn cutoff(&self) -> f64 {
        self.fc
    }

    /// Whether the filter passes samples unchanged (cut-off above Nyquist).
    pub fn is_bypass(&self) -> bool {
        self.sections.is_none()
    }

    /// Settle every channel on the value `x`.
    pub fn settle(&mut self, x: &[f64; N]) {
        if let Some(secs) = self.sections.as_mut() {
            for (c, s) in secs.iter_mut().enumerate() {
                s[0].settle(x[c]);
                s[1].settle(x[c]);
            }
        }
    }

    /// Filter one multi-channel sample in place.
    #[inline]
    pub fn step(&mut self, x: &mut [f64; N]) {
        if let Some(secs) = self.sections.as_mut() {
            for (c, s) in secs.iter_mut().enumerate() {
                let y = s[0].step(x[c]);
                x[c] = s[1].step(y);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Steady-state gain of the filter for a sine of `f` Hz at `fs` Hz,
    /// measured by correlating the output with sine and cosine (I/Q).
    fn gain(f: f64, fs: f64) -> f64 {
        let mut lp = LowPass::<1>::new(10.0, fs);
        let n = (fs * 20.0) as usize;
        let (mut i_sum, mut q_sum, mut m) = (0.0, 0.0, 0.0);
        for k in 0..n {
            let ph = 2.0 * std::f64::consts::PI * f * k as f64 / fs;
            let mut x = [ph.sin()];
            lp.step(&mut x);
            if k >= n / 2 {
                i_sum += x[0] * ph.sin();
                q_sum += x[0] * ph.cos();
                m += 1.0;
            }
        }
        2.0 * (i_sum * i_sum + q_sum * q_sum).sqrt() / m
    }

    #[test]
    fn frequency_response_at_1_10_30_hz() {
        for fs in [100.0, 200.0, 500.0] {
            let g1 = gain(1.0, fs);
            let g10 = gain(10.0, fs);
            let g30 = gain(30.0, fs);
            assert!((g1 - 1.0).abs() < 0.01, "fs {fs}: 1 Hz gain {g1}");
            let db10 = 20.0 * g10.log10();
            assert!((db10 + 3.01).abs() < 0.3, "fs {fs}: 10 Hz gain {db10} dB");
            let db30 = 20.0 * g30.log10();
            assert!(db30 < -35.0, "fs {fs}: 30 Hz gain {db30} dB");
        }
    }

    #[test]
    fn settle_removes_start_transient() {
        let mut lp = LowPass::<1>::new(10.0, 100.0);
        lp.settle(&[9.81]);
        for _ in 0..50 {
            let mut x = [9.81];
            lp.step(&mut x);
            assert!((x[0] - 9.81).abs() < 1e-9);
        }
    }

    #[test]
    fn bypass_below_nyquist() {
        assert!(LowPass::<1>::new(10.0, 20.0).is_bypass());
        assert!(!LowPass::<1>::new(10.0, 40.0).is_bypass());
    }
}
