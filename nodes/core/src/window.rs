//! Windows of the paper's Algorithm 1: 5 s of 6 channels at 20 Hz (100 × 6),
//! one every 0.5 s. A new segment (after a gap) starts filling from empty.

use crate::message::LevelSample;

/// Samples in a window (5 s at 20 Hz).
pub const WINDOW_LEN: usize = 100;
/// Samples between steps (0.5 s at 20 Hz).
pub const STEP_LEN: usize = 10;
/// Channels: acc x', y', z' then gyro x', y', z'.
pub const CHANNELS: usize = 6;

/// One window, oldest sample first.
#[derive(Clone, Debug)]
pub struct Window {
    /// Time of the newest sample.
    pub t_ns: u64,
    /// Sequence number of the newest sample.
    pub seq: u64,
    /// The samples, oldest first.
    pub data: [[f32; CHANNELS]; WINDOW_LEN],
    /// How many of the newest samples were not in any earlier window
    /// (100 for the first window of a segment, 10 after).
    pub new_samples: usize,
    /// Roll at the newest sample, radians.
    pub roll: f32,
    /// Pitch at the newest sample, radians.
    pub pitch: f32,
    /// Segment id.
    pub segment: u32,
}

impl Default for Window {
    fn default() -> Self {
        Window { t_ns: 0, seq: 0, data: [[0.0; CHANNELS]; WINDOW_LEN], new_samples: 0, roll: 0.0, pitch: 0.0, segment: 0 }
    }
}

impl Window {
    /// The samples not seen in any earlier window.
    pub fn fresh(&self) -> &[[f32; CHANNELS]] {
        &self.data[WINDOW_LEN - self.new_samples..]
    }
}

/// What a step carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Step {
    /// A step without a full window (the segment is younger than 5 s).
    WarmingUp,
    /// A full window is ready in [`Windower::window`].
    Full,
}

/// Cuts the levelled stream into windows; allocation-free.
#[derive(Clone, Debug)]
pub struct Windower {
    ring: [[f32; CHANNELS]; WINDOW_LEN],
    head: usize,
    in_segment: usize,
    segment: Option<u32>,
    full_emitted: bool,
    window: Window,
}

impl Default for Windower {
    fn default() -> Self {
        Windower { ring: [[0.0; CHANNELS]; WINDOW_LEN], head: 0, in_segment: 0, segment: None, full_emitted: false, window: Window::default() }
    }
}

impl Windower {
    /// A new windower.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forget the samples so far: the next full window holds only samples
    /// pushed after this call (5 s of them), as at the start of a segment.
    /// Used by a reset of the alignment, after which the samples of the old
    /// mounting must not reach the estimator as fresh ones.
    pub fn restart(&mut self) {
        self.segment = None;
    }

    /// The latest full window.
    pub fn window(&self) -> &Window {
        &self.window
    }

    /// Push one levelled sample; every 10th sample of a segment is a step.
    pub fn push(&mut self, s: &LevelSample) -> Option<Step> {
        if self.segment != Some(s.segment) {
            self.segment = Some(s.segment);
            self.in_segment = 0;
            self.head = 0;
            self.full_emitted = false;
        }
        self.ring[self.head] = [s.acc[0], s.acc[1], s.acc[2], s.gyro[0], s.gyro[1], s.gyro[2]];
        self.head = (self.head + 1) % WINDOW_LEN;
        self.in_segment += 1;
        if self.in_segment % STEP_LEN != 0 {
            return None;
        }
        if self.in_segment < WINDOW_LEN {
            return Some(Step::WarmingUp);
        }
        let w = &mut self.window;
        for i in 0..WINDOW_LEN {
            w.data[i] = self.ring[(self.head + i) % WINDOW_LEN];
        }
        w.t_ns = s.t_ns;
        w.seq = s.seq;
        w.roll = s.roll;
        w.pitch = s.pitch;
        w.segment = s.segment;
        w.new_samples = if self.full_emitted { STEP_LEN } else { WINDOW_LEN };
        self.full_emitted = true;
        Some(Step::Full)
    }
}

/// A causal moving average of `len` samples over `data`, for the samples
/// from `from` on, written to `out` (which it returns, trimmed): sample `i`
/// becomes the mean of `data[i + 1 − len ..= i]`, or of `data[..= i]` where
/// fewer samples come before it. Allocation-free: one running sum.
pub fn moving_average<'a>(data: &[[f32; CHANNELS]; WINDOW_LEN], len: usize, from: usize, out: &'a mut [[f32; CHANNELS]; WINDOW_LEN]) -> &'a [[f32; CHANNELS]] {
    let len = len.clamp(1, WINDOW_LEN);
    let from = from.min(WINDOW_LEN);
    let mut sum = [0.0f64; CHANNELS];
    for s in &data[from.saturating_sub(len)..from] {
        for (a, v) in sum.iter_mut().zip(s) {
            *a += *v as f64;
        }
    }
    for (k, i) in (from..WINDOW_LEN).enumerate() {
        for (a, v) in sum.iter_mut().zip(data[i]) {
            *a += v as f64;
        }
        if i >= len {
            for (a, v) in sum.iter_mut().zip(data[i - len]) {
                *a -= v as f64;
            }
        }
        let n = (i + 1).min(len) as f64;
        out[k] = sum.map(|a| (a / n) as f32);
    }
    &out[..WINDOW_LEN - from]
}

/// Motion statistics of a window, used to tell stationary from moving.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    /// RMS of the angular rate norm, rad/s.
    pub gyro_rms: f64,
    /// Standard deviation of the horizontal specific force (both axes), m/s².
    pub acc_h_std: f64,
    /// Standard deviation of the angular rate about its mean (all axes),
    /// rad/s: unlike the RMS, blind to a constant gyro bias.
    pub gyro_std: f64,
    /// Length of the mean horizontal specific force, m/s² (0 at rest once
    /// levelled; speed × yaw rate in a steady turn).
    pub acc_h_mean: f64,
    /// Mean vertical angular rate (the yaw rate), rad/s.
    pub yaw_rate_mean: f64,
}

/// Thresholds for [`Motion::is_moving`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionConfig {
    /// Moving if the gyro RMS exceeds this, rad/s.
    pub gyro_rms_rad_s: f64,
    /// Moving if the horizontal specific-force deviation exceeds this, m/s².
    pub acc_h_std_m_s2: f64,
    /// Seconds of moving average the statistics are taken over (0: the raw
    /// samples). The thresholds then apply to the averaged signals.
    pub lowpass_s: f64,
    /// Learn the yaw-rate bias from still windows ([`YawRateBias`]) with this
    /// memory, seconds of standing still, and remove it from every window
    /// before the motion test and the estimators (0 = off; default 30 s).
    pub yaw_bias_memory_s: f64,
    /// Until the first still window, take the bias from the most common yaw
    /// rate of the last this many seconds (a car drives straight more than
    /// at any one turn rate; 0 = off). See [`YawRateBias`].
    pub yaw_bias_mode_s: f64,
}

impl Default for MotionConfig {
    fn default() -> Self {
        MotionConfig { gyro_rms_rad_s: 0.02, acc_h_std_m_s2: 0.12, lowpass_s: 0.0, yaw_bias_memory_s: 30.0, yaw_bias_mode_s: 60.0 }
    }
}

impl MotionConfig {
    /// Whether the vehicle moved during `w`, by these thresholds.
    pub fn moving(&self, w: &Window) -> bool {
        Motion::of_lowpassed(w, self.lowpass_len()).is_moving(self)
    }

    /// The moving average's length of [`MotionConfig::lowpass_s`], samples.
    fn lowpass_len(&self) -> usize {
        (self.lowpass_s * crate::preprocess::OUTPUT_RATE_HZ).round() as usize
    }

    /// The longest run of `w`'s first samples, at least `least` and shorter
    /// than the window, that these thresholds call still
    /// ([`Motion::is_still`], over the same moving average as
    /// [`MotionConfig::moving`]: the averages that lie wholly inside the
    /// run); its length in samples. For the classical estimator's still
    /// start. Allocation-free.
    pub fn still_prefix(&self, w: &Window, least: usize) -> Option<usize> {
        let len = self.lowpass_len().clamp(1, WINDOW_LEN);
        let mut out = [[0.0f32; CHANNELS]; WINDOW_LEN];
        let avg = if len > 1 { moving_average(&w.data, len, len - 1, &mut out) } else { &w.data[..] };
        // One pass: the run of k samples holds the first k + 1 − len averages.
        let mut sums = MotionSums::default();
        let mut longest = None;
        for (i, s) in avg.iter().enumerate() {
            sums.add(s);
            let k = i + len;
            if k >= least.max(len) && k < WINDOW_LEN && sums.motion(i + 1).is_still(self) {
                longest = Some(k);
            }
        }
        longest
    }

    /// Whether the yaw-rate bias is learned at all ([`YawRateBias`]).
    pub fn learns_yaw_bias(&self) -> bool {
        self.yaw_bias_memory_s > 0.0 || self.yaw_bias_mode_s > 0.0
    }

    /// What is wrong with these thresholds, if anything.
    pub fn check(&self) -> Result<(), String> {
        for (name, v) in [("gyro_rms_rad_s", self.gyro_rms_rad_s), ("acc_h_std_m_s2", self.acc_h_std_m_s2), ("yaw_bias_memory_s", self.yaw_bias_memory_s), ("yaw_bias_mode_s", self.yaw_bias_mode_s)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("motion.{name} = {v}: must be a number, 0 or more"));
            }
        }
        if !(0.0..=WINDOW_LEN as f64 / crate::preprocess::OUTPUT_RATE_HZ).contains(&self.lowpass_s) {
            return Err(format!("motion.lowpass_s = {}: must be from 0 (off) to 5 s (one window)", self.lowpass_s));
        }
        Ok(())
    }
}

impl Motion {
    /// Compute the statistics of a window.
    pub fn of(w: &Window) -> Motion {
        Motion::of_samples(&w.data)
    }

    /// The statistics of the window's `len`-sample moving average
    /// ([`moving_average`]; only the averages that lie wholly inside the
    /// window). Vehicle dynamics are below 1 Hz; an idling engine shakes at
    /// several Hz, which a 0.5 s average mostly removes. `len` 0 or 1 is
    /// [`Motion::of`].
    pub fn of_lowpassed(w: &Window, len: usize) -> Motion {
        if len <= 1 {
            return Motion::of(w);
        }
        let len = len.min(WINDOW_LEN);
        let mut out = [[0.0f32; CHANNELS]; WINDOW_LEN];
        Motion::of_samples(moving_average(&w.data, len, len - 1, &mut out))
    }

    /// The statistics of a run of samples.
    fn of_samples(data: &[[f32; CHANNELS]]) -> Motion {
        let mut sums = MotionSums::default();
        for s in data {
            sums.add(s);
        }
        sums.motion(data.len())
    }

    /// Whether the vehicle stood still during the window, whatever the gyro
    /// bias: the angular rate varies no more than the gyro threshold allows
    /// about its mean, and the horizontal specific force neither varies nor,
    /// on average, exceeds the acceleration threshold (a steady turn has a
    /// constant yaw rate too, but a mean lateral force of speed × yaw rate).
    pub fn is_still(&self, cfg: &MotionConfig) -> bool {
        self.gyro_std <= cfg.gyro_rms_rad_s && self.acc_h_std <= cfg.acc_h_std_m_s2 && self.acc_h_mean <= cfg.acc_h_std_m_s2
    }

    /// Whether the vehicle moved during the window.
    pub fn is_moving(&self, cfg: &MotionConfig) -> bool {
        self.gyro_rms > cfg.gyro_rms_rad_s || self.acc_h_std > cfg.acc_h_std_m_s2
    }
}

/// Running sums over samples, from which [`Motion`] follows for any
/// prefix: [`Motion::of_samples`] and [`MotionConfig::still_prefix`] share
/// them, so a prefix's statistics are the same, bit for bit, either way.
#[derive(Clone, Copy, Default)]
struct MotionSums {
    /// Σ |ω|², Σ ω (per axis), Σ a_x, Σ a_y, Σ a_x², Σ a_y².
    g2: f64,
    g: [f64; 3],
    x: f64,
    y: f64,
    xx: f64,
    yy: f64,
}

impl MotionSums {
    fn add(&mut self, s: &[f32; CHANNELS]) {
        self.g2 += (s[3] * s[3] + s[4] * s[4] + s[5] * s[5]) as f64;
        for (m, v) in self.g.iter_mut().zip(&s[3..]) {
            *m += *v as f64;
        }
        let (x, y) = (s[0] as f64, s[1] as f64);
        self.x += x;
        self.y += y;
        self.xx += x * x;
        self.yy += y * y;
    }

    /// The statistics of the `samples` added so far.
    fn motion(&self, samples: usize) -> Motion {
        let n = samples.max(1) as f64;
        let var = (self.xx / n - (self.x / n).powi(2)) + (self.yy / n - (self.y / n).powi(2));
        let gyro_var = self.g2 / n - self.g.iter().map(|m| (m / n).powi(2)).sum::<f64>();
        Motion {
            gyro_rms: (self.g2 / n).sqrt(),
            acc_h_std: var.max(0.0).sqrt(),
            gyro_std: gyro_var.max(0.0).sqrt(),
            acc_h_mean: (self.x / n).hypot(self.y / n),
            yaw_rate_mean: self.g[2] / n,
        }
    }
}

/// The yaw-rate bias, learned while the vehicle stands still, or else from
/// the most common yaw rate.
///
/// Levelling estimates the gyro bias about the horizontal axes from gravity,
/// but gravity says nothing about the vertical one. A constant yaw-rate bias
/// b (an uncalibrated MEMS gyro's is up to tenths of a rad/s) makes every
/// standing window look like motion to [`MotionConfig::moving`] (its RMS is
/// |b|), and it feeds the estimators' yaw-rate statistics. While standing
/// still ([`Motion::is_still`], which a bias does not fool) the mean yaw rate
/// is b; this averages it over the still windows (exponentially, with
/// [`MotionConfig::yaw_bias_memory_s`]) and takes it off the windows.
///
/// Before the first still window (many drives never stop) it can take the
/// bias from the **mode** of the yaw rate instead
/// ([`MotionConfig::yaw_bias_mode_s`]): a car drives straight, at a yaw rate
/// of b, more than at any one turn rate. A histogram of the samples' yaw
/// rates (bins of [`MODE_BIN_RAD_S`] over ±[`MODE_RANGE_RAD_S`], forgotten
/// exponentially) gives the busiest five-bin stretch, and the mean yaw rate
/// in it is the estimate, once [`MODE_MIN_S`] seconds of samples are in and
/// the stretch holds [`MODE_MIN_SHARE`] of them.
#[derive(Clone, Copy, PartialEq)]
pub struct YawRateBias {
    /// The estimate, rad/s (0 until one is learned).
    pub rad_s: f64,
    /// Still windows it has learned from.
    pub still_windows: u64,
    /// The yaw-rate histogram: samples per bin, and their sum of yaw rates.
    counts: [f64; MODE_BINS],
    sums: [f64; MODE_BINS],
    /// Seconds of samples in the histogram (forgotten like it).
    mode_s: f64,
}

/// Width of a bin of the yaw-rate histogram of [`YawRateBias`], rad/s.
pub const MODE_BIN_RAD_S: f64 = 0.0025;
/// The histogram covers yaw rates in ±this, rad/s.
pub const MODE_RANGE_RAD_S: f64 = 0.25;
/// Bins of the histogram.
const MODE_BINS: usize = (2.0 * MODE_RANGE_RAD_S / MODE_BIN_RAD_S) as usize;
/// Seconds of samples before the mode gives an estimate.
pub const MODE_MIN_S: f64 = 10.0;
/// ... and the share of them that its five-bin stretch must hold.
pub const MODE_MIN_SHARE: f64 = 0.5;

impl std::fmt::Debug for YawRateBias {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("YawRateBias").field("rad_s", &self.rad_s).field("still_windows", &self.still_windows).field("mode_s", &self.mode_s).finish_non_exhaustive()
    }
}

/// What was learned, for logs and summaries: "no yaw-rate bias learned", or
/// "yaw-rate bias +0.0500 rad/s, learned from 18 still windows" (or "from
/// the most common yaw rate").
impl std::fmt::Display for YawRateBias {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.still_windows, self.rad_s) {
            (0, r) if r == 0.0 => write!(f, "no yaw-rate bias learned"),
            (0, r) => write!(f, "yaw-rate bias {r:+.4} rad/s, learned from the most common yaw rate"),
            (n, r) => write!(f, "yaw-rate bias {r:+.4} rad/s, learned from {n} still windows"),
        }
    }
}

impl Default for YawRateBias {
    fn default() -> Self {
        YawRateBias { rad_s: 0.0, still_windows: 0, counts: [0.0; MODE_BINS], sums: [0.0; MODE_BINS], mode_s: 0.0 }
    }
}

impl YawRateBias {
    /// Learn from `w`: from its new samples' yaw rates (the mode, if on),
    /// and from the whole window if it is still; true if it was still. Off
    /// (false, nothing learned) when both memories are 0.
    pub fn learn(&mut self, w: &Window, cfg: &MotionConfig) -> bool {
        if cfg.yaw_bias_mode_s > 0.0 {
            self.add_to_mode(w.fresh(), cfg.yaw_bias_mode_s);
        }
        let m = (cfg.yaw_bias_memory_s > 0.0).then(|| Motion::of(w));
        let still = m.is_some_and(|m| m.is_still(cfg));
        if let (true, Some(m)) = (still, m) {
            // Each step brings 0.5 s of new samples; the first still window sets the estimate.
            let step_s = STEP_LEN as f64 / crate::preprocess::OUTPUT_RATE_HZ;
            let a = if self.still_windows == 0 { 1.0 } else { (step_s / cfg.yaw_bias_memory_s).min(1.0) };
            self.rad_s += a * (m.yaw_rate_mean - self.rad_s);
            self.still_windows += 1;
        } else if self.still_windows == 0 && self.mode_s >= MODE_MIN_S {
            // A turn's changing rates spread over many bins; straight
            // driving at the bias fills one stretch.
            let (m, share) = self.mode_share();
            if share >= MODE_MIN_SHARE {
                self.rad_s = m;
            }
        }
        still
    }

    /// Forget the histogram by one step and add `fresh`'s yaw rates.
    fn add_to_mode(&mut self, fresh: &[[f32; CHANNELS]], memory_s: f64) {
        let dt = 1.0 / crate::preprocess::OUTPUT_RATE_HZ;
        let lambda = (-(fresh.len() as f64 * dt) / memory_s).exp();
        for (c, s) in self.counts.iter_mut().zip(self.sums.iter_mut()) {
            *c *= lambda;
            *s *= lambda;
        }
        self.mode_s *= lambda;
        for x in fresh {
            let wz = x[5] as f64;
            let bin = ((wz + MODE_RANGE_RAD_S) / MODE_BIN_RAD_S).floor();
            if (0.0..MODE_BINS as f64).contains(&bin) {
                self.counts[bin as usize] += 1.0;
                self.sums[bin as usize] += wz;
            }
            self.mode_s += dt;
        }
    }

    /// The mean yaw rate in the histogram's busiest five-bin stretch, and
    /// the share of the samples in it.
    fn mode_share(&self) -> (f64, f64) {
        // One pass with a running sum over bins i−4..=i (the stretch ending at i).
        let (mut run, mut all, mut best, mut best_end) = (0.0, 0.0, 0.0, 0);
        for (i, &c) in self.counts.iter().enumerate() {
            run += c;
            all += c;
            if i >= 5 {
                run -= self.counts[i - 5];
            }
            if run > best {
                (best, best_end) = (run, i);
            }
        }
        let from = best_end.saturating_sub(4);
        let sum: f64 = self.sums[from..=best_end].iter().sum();
        if best > 0.0 { (sum / best, best / all) } else { (0.0, 0.0) }
    }

    /// `w` with the bias taken off its yaw rate, into `out` (no allocation).
    pub fn remove<'a>(&self, w: &Window, out: &'a mut Window) -> &'a Window {
        out.clone_from(w);
        let b = self.rad_s as f32;
        for s in out.data.iter_mut() {
            s[5] -= b;
        }
        out
    }
}

#[cfg(test)]
mod tests {

    #[test]
    fn a_restart_keeps_the_samples_before_it_out_of_the_next_window() {
        let sample = |i: u64| LevelSample { t_ns: i * 50_000_000, seq: i, acc: [i as f32, 0.0, 0.0], ..LevelSample::default() };
        let mut w = Windower::new();
        let mut i = 0;
        while i < 150 {
            w.push(&sample(i));
            i += 1;
        }
        assert_eq!(w.window().new_samples, STEP_LEN);
        // Restart 3 samples after a step: the next full window comes with the
        // 100th sample after the restart, not 7 samples later.
        for _ in 0..3 {
            w.push(&sample(i));
            i += 1;
        }
        w.restart();
        let restarted_at = i;
        let mut full = None;
        while full.is_none() {
            if w.push(&sample(i)) == Some(Step::Full) {
                full = Some(i);
            }
            i += 1;
        }
        assert_eq!(full, Some(restarted_at + WINDOW_LEN as u64 - 1), "the first full window needs 5 s of samples after the restart");
        let win = w.window();
        assert_eq!(win.new_samples, WINDOW_LEN);
        assert_eq!(win.data[0][0], restarted_at as f32, "the oldest sample is the first one after the restart");
    }

    use super::*;

    /// A window of 5 s: a slow forward acceleration (0.1 Hz) plus a 5 Hz
    /// lateral shake and yaw-rate shake, as an idling engine gives.
    fn shaken_window(slow: f32, shake: f32) -> Window {
        let mut w = Window::default();
        for (i, s) in w.data.iter_mut().enumerate() {
            let t = i as f32 / 20.0;
            let ph = 2.0 * std::f32::consts::PI * 5.0 * t + 0.3;
            s[0] = slow * (2.0 * std::f32::consts::PI * 0.1 * t).sin();
            s[1] = shake * ph.sin();
            s[5] = 0.1 * shake * ph.cos();
        }
        w
    }

    #[test]
    fn the_moving_average_statistics_equal_a_direct_computation() {
        let w = shaken_window(0.4, 0.6);
        assert_eq!(Motion::of_lowpassed(&w, 1), Motion::of(&w));
        let len = 10;
        let avg: Vec<[f64; 6]> = (len - 1..WINDOW_LEN)
            .map(|end| {
                let mut a = [0.0; 6];
                for s in &w.data[end + 1 - len..=end] {
                    for (x, v) in a.iter_mut().zip(s) {
                        *x += *v as f64 / len as f64;
                    }
                }
                a
            })
            .collect();
        let n = avg.len() as f64;
        let g = (avg.iter().map(|a| a[3] * a[3] + a[4] * a[4] + a[5] * a[5]).sum::<f64>() / n).sqrt();
        let var = |k: usize| avg.iter().map(|a| a[k] * a[k]).sum::<f64>() / n - (avg.iter().map(|a| a[k]).sum::<f64>() / n).powi(2);
        let m = Motion::of_lowpassed(&w, len);
        assert!((m.gyro_rms - g).abs() < 1e-9 && (m.acc_h_std - (var(0) + var(1)).sqrt()).abs() < 1e-9, "{m:?}");
    }

    #[test]
    fn the_lowpassed_detector_ignores_a_shake_and_keeps_slow_motion() {
        let cfg = MotionConfig { gyro_rms_rad_s: 0.006, acc_h_std_m_s2: 0.12, lowpass_s: 0.5, ..MotionConfig::default() };
        let raw = MotionConfig { lowpass_s: 0.0, ..MotionConfig::default() };
        let idle = shaken_window(0.0, 0.6);
        assert!(raw.moving(&idle), "the raw detector takes the shake for motion: {:?}", Motion::of(&idle));
        assert!(!cfg.moving(&idle), "{:?}", Motion::of_lowpassed(&idle, 10));
        let driving = shaken_window(0.4, 0.6);
        assert!(cfg.moving(&driving), "{:?}", Motion::of_lowpassed(&driving, 10));
    }

    #[test]
    fn the_still_prefix_is_told_like_the_detector_tells_a_window() {
        // An idling engine's shake for 3 s, then the car drives off at 1.5 m/s².
        let mut w = shaken_window(0.0, 0.6);
        for s in &mut w.data[60..] {
            s[0] = 1.5;
        }
        let cfg = MotionConfig { gyro_rms_rad_s: 0.006, acc_h_std_m_s2: 0.12, lowpass_s: 0.5, ..MotionConfig::default() };
        let raw = MotionConfig { lowpass_s: 0.0, ..cfg };
        // The raw thresholds take the shake for motion, as they take the window.
        assert_eq!(raw.still_prefix(&w, 40), None);
        // Over the 0.5 s average the idle is still, and the prefix ends
        // where the car drives off, or less than one average (10 samples)
        // after it: the average spreads the first samples of driving.
        let k = cfg.still_prefix(&w, 40).unwrap();
        assert!((58..70).contains(&k), "{k}");
        // Asked for more still samples than there are, none.
        assert_eq!(cfg.still_prefix(&w, 70), None);
        // Without a shake the raw prefix is the same run.
        let mut calm = still_window(0.0);
        for s in &mut calm.data[60..] {
            s[0] = 1.5;
        }
        let k = raw.still_prefix(&calm, 40).unwrap();
        assert!((58..=62).contains(&k), "{k}");
    }

    #[test]
    fn the_still_prefix_in_one_pass_is_the_longest_still_run_tested_one_by_one() {
        // The definition, run by run: each run of the first k samples is
        // tested over its own averages.
        let longest = |cfg: &MotionConfig, w: &Window, least: usize| {
            let len = cfg.lowpass_len().clamp(1, WINDOW_LEN);
            let mut out = [[0.0f32; CHANNELS]; WINDOW_LEN];
            let avg = if len > 1 { moving_average(&w.data, len, len - 1, &mut out) } else { &w.data[..] };
            (least.max(len)..WINDOW_LEN).rev().find(|&k| Motion::of_samples(&avg[..k + 1 - len]).is_still(cfg))
        };
        let shaken = MotionConfig { gyro_rms_rad_s: 0.006, acc_h_std_m_s2: 0.12, lowpass_s: 0.5, ..MotionConfig::default() };
        let raw = MotionConfig { lowpass_s: 0.0, ..shaken };
        let mut found = 0;
        for off in [20, 45, 60, 80, 99] {
            for (base, cfg) in [(shaken_window(0.0, 0.6), shaken), (still_window(0.0), raw)] {
                // Driving off at `off`, and a knock at 30–33 that a long run
                // outweighs but a short one does not.
                let mut w = base;
                for s in &mut w.data[off..] {
                    s[0] = 1.5;
                }
                for s in &mut w.data[30..33] {
                    s[1] += 0.4;
                }
                for least in [2, 10, 40, 70] {
                    let k = cfg.still_prefix(&w, least);
                    assert_eq!(k, longest(&cfg, &w, least), "drive-off at {off}, least {least}, lowpass {}", cfg.lowpass_s);
                    found += k.is_some() as usize;
                }
            }
        }
        assert!(found > 10, "the cases hold still runs to find: {found}");
    }

    /// A window standing still (accelerometer and gyro noise only) whose yaw
    /// rate carries a constant bias.
    fn still_window(bias: f32) -> Window {
        let mut w = Window::default();
        for (i, s) in w.data.iter_mut().enumerate() {
            let n = ((i * 37 % 11) as f32 - 5.0) / 5.0;
            (s[0], s[1], s[5]) = (0.02 * n, -0.02 * n, bias + 0.002 * n);
        }
        w
    }

    #[test]
    fn a_yaw_rate_bias_fools_the_rms_test_but_not_the_still_test() {
        let cfg = MotionConfig::default();
        let w = still_window(0.05);
        assert!(cfg.moving(&w), "the bias alone has an RMS of 0.05 rad/s: {:?}", Motion::of(&w));
        assert!(Motion::of(&w).is_still(&cfg), "{:?}", Motion::of(&w));
        let mut b = YawRateBias::default();
        assert!(b.learn(&w, &cfg));
        // The noise's mean over the window is 2e-5 rad/s.
        assert!((b.rad_s - 0.05).abs() < 1e-4 && b.still_windows == 1, "{b:?}");
        let mut out = Window::default();
        assert!(!cfg.moving(b.remove(&w, &mut out)), "with the bias removed the window stands still");
        assert_eq!(out.data[7][0], w.data[7][0]);
        // Later still windows move the estimate by 0.5 s of the 30 s memory.
        assert!(b.learn(&still_window(0.08), &cfg));
        assert!((b.rad_s - (0.05 + 0.03 * 0.5 / 30.0)).abs() < 1e-4, "{b:?}");
        // Off at 0 (both parts): nothing learned.
        let off = MotionConfig { yaw_bias_memory_s: 0.0, yaw_bias_mode_s: 0.0, ..cfg };
        let mut b = YawRateBias::default();
        assert!(!b.learn(&w, &off) && b == YawRateBias::default());
        // The still part alone off: a still window teaches nothing.
        let mode_only = MotionConfig { yaw_bias_memory_s: 0.0, ..cfg };
        assert!(!b.learn(&w, &mode_only) && b.still_windows == 0 && b.rad_s == 0.0, "{b:?}");
    }

    /// Feed `steps` 0.5 s steps whose yaw rate at time t is `yaw(t)`, with a
    /// varying forward force (never still), to a fresh learner.
    fn learn_driving(steps: usize, yaw: impl Fn(f32) -> f32) -> Vec<YawRateBias> {
        let (cfg, mut b) = (MotionConfig::default(), YawRateBias::default());
        let mut w = Window { new_samples: STEP_LEN, ..Window::default() };
        (0..steps)
            .map(|step| {
                for (i, s) in w.data.iter_mut().enumerate() {
                    let t = step as f32 * 0.5 + (i as f32 - 99.0) * 0.05;
                    (s[0], s[5]) = (0.5 * (3.0 * t).sin(), yaw(t));
                }
                assert!(!b.learn(&w, &cfg), "a driving window is not still");
                b
            })
            .collect()
    }

    #[test]
    fn the_most_common_yaw_rate_gives_the_bias_of_a_car_that_never_stops() {
        // 30 s: straight at a bias of 0.04 rad/s (with noise), and a 5 s turn.
        let turn = |t: f32| if (10.0..15.0).contains(&t) { 0.1 + 0.02 * (t - 10.0) } else { 0.0 };
        let seen = learn_driving(60, |t| 0.04 + turn(t) + 0.003 * (7.0 * t).sin());
        // Nothing before 10 s of samples, forgotten with the 60 s memory:
        // 0.5·(1 − λⁿ)/(1 − λ) ≥ 10 with λ = e^(−0.5/60) at n = 22 steps.
        let first = seen.iter().position(|b| b.rad_s != 0.0);
        assert_eq!(first, Some(21), "first estimate at step {first:?}");
        let last = seen.last().unwrap();
        assert!((last.rad_s - 0.04).abs() < 0.002 && last.still_windows == 0, "{last:?}");
        // Turning all the time at changing rates: no stretch of five bins
        // holds half the samples, so no estimate.
        let seen = learn_driving(60, |t| 0.15 + 0.1 * (0.5 * t).sin());
        assert_eq!(seen.last().unwrap().rad_s, 0.0);
        // Off at 0.
        let off = MotionConfig { yaw_bias_mode_s: 0.0, yaw_bias_memory_s: 0.0, ..MotionConfig::default() };
        assert!(!off.learns_yaw_bias() && MotionConfig::default().learns_yaw_bias());
    }

    #[test]
    fn a_steady_turn_or_a_shake_is_not_still() {
        let cfg = MotionConfig::default();
        // A steady turn: constant yaw rate, and the constant lateral force of speed × yaw rate.
        let mut turn = still_window(0.1);
        for s in turn.data.iter_mut() {
            s[1] += 1.0;
        }
        let m = Motion::of(&turn);
        assert!(m.gyro_std < cfg.gyro_rms_rad_s && !m.is_still(&cfg), "{m:?}");
        assert!(!YawRateBias::default().learn(&turn, &cfg));
        let idle = shaken_window(0.0, 0.6);
        assert!(!Motion::of(&idle).is_still(&cfg), "{:?}", Motion::of(&idle));
    }

    #[test]
    fn motion_check_names_the_bad_value() {
        assert!(MotionConfig::default().check().is_ok());
        let e = MotionConfig { lowpass_s: 6.0, ..MotionConfig::default() }.check().unwrap_err();
        assert!(e.contains("motion.lowpass_s = 6: must be from 0 (off) to 5 s"), "{e}");
        let e = MotionConfig { gyro_rms_rad_s: f64::NAN, ..MotionConfig::default() }.check().unwrap_err();
        assert!(e.contains("motion.gyro_rms_rad_s = NaN"), "{e}");
        assert!(MotionConfig { lowpass_s: -1.0, ..MotionConfig::default() }.check().is_err());
        let e = MotionConfig { yaw_bias_memory_s: -1.0, ..MotionConfig::default() }.check().unwrap_err();
        assert!(e.contains("motion.yaw_bias_memory_s = -1"), "{e}");
        let e = MotionConfig { yaw_bias_mode_s: f64::INFINITY, ..MotionConfig::default() }.check().unwrap_err();
        assert!(e.contains("motion.yaw_bias_mode_s = inf"), "{e}");
    }

    #[test]
    fn steps_every_half_second_windows_after_five() {
        let mut w = Windower::new();
        let mut steps = Vec::new();
        for i in 0..250u64 {
            let s = LevelSample { t_ns: i * 50_000_000, seq: i, acc: [i as f32, 0.0, 0.0], ..Default::default() };
            if let Some(st) = w.push(&s) {
                steps.push((i, st, w.window().new_samples, w.window().data[0][0]));
            }
        }
        assert_eq!(steps.len(), 25);
        assert!(steps[..9].iter().all(|s| s.1 == Step::WarmingUp));
        assert_eq!(steps[9], (99, Step::Full, 100, 0.0));
        assert_eq!(steps[10], (109, Step::Full, 10, 10.0));
        // A new segment refills from empty.
        let s = LevelSample { t_ns: 1, seq: 250, segment: 1, ..Default::default() };
        assert_eq!(w.push(&s), None);
    }
}
