//! Preprocessing, §II-B of the paper, as one streaming stage:
//! input guard → causal 10 Hz low-pass → resample to 20 Hz → level → subtract g.
//!
//! The input guard drops and counts what real logs and devices produce:
//! non-finite values, repeated or backwards timestamps. A gap longer than
//! `max_gap_s` starts a new segment (no interpolation across it).

use serde::{Deserialize, Serialize};

use crate::filter::LowPass;
use crate::level::{LevelConfig, LevelState, Leveler};
use crate::message::{ImuSample, LevelSample};

/// Output rate of the preprocessor, Hz (the paper's 20 Hz).
pub const OUTPUT_RATE_HZ: f64 = 20.0;
/// Output period, nanoseconds.
pub const OUTPUT_PERIOD_NS: u64 = 50_000_000;

/// Largest plausible specific force of a unit in a car, m/s² (8 g).
pub const MAX_ACC_M_S2: f32 = 8.0 * 9.80665;
/// Largest plausible angular rate of a unit in a car, rad/s.
pub const MAX_GYRO_RAD_S: f32 = 20.0;

/// Parameters of the preprocessing stage.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PreprocessConfig {
    /// Low-pass cut-off, Hz.
    pub cutoff_hz: f64,
    /// A gap longer than this starts a new segment, seconds.
    pub max_gap_s: f64,
    /// Levelling parameters.
    pub level: LevelConfig,
}

impl Default for PreprocessConfig {
    fn default() -> Self {
        PreprocessConfig { cutoff_hz: 10.0, max_gap_s: 0.2, level: LevelConfig::default() }
    }
}

/// What the preprocessor accepted and dropped, and why.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PreprocessStats {
    /// Samples received.
    pub received: u64,
    /// Samples used.
    pub accepted: u64,
    /// Dropped: a NaN or infinite value.
    pub dropped_nonfinite: u64,
    /// Dropped: physically implausible for a unit in a car (|acc| > 8 g or
    /// |gyro| > 20 rad/s), e.g. a corrupt frame that passed its checksum.
    pub dropped_outlier: u64,
    /// Dropped: the timestamp repeated or went backwards.
    pub dropped_time: u64,
    /// Gaps longer than `max_gap_s` (each starts a new segment).
    pub gaps: u64,
    /// Longest gap seen, nanoseconds.
    pub max_gap_ns: u64,
    /// Source sequence numbers that never arrived (upstream drops).
    pub seq_missing: u64,
    /// 20 Hz samples produced.
    pub outputs: u64,
    /// Times the low-pass was redesigned for a new input rate.
    pub rate_changes: u64,
}

impl std::fmt::Display for PreprocessStats {
    /// What was dropped, and the gaps: `dropped 24 of 4354 samples: …`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "dropped {} of {} samples: {} non-finite, {} implausible (> 8 g or > 20 rad/s), {} repeated or backwards timestamps",
            self.received - self.accepted,
            self.received,
            self.dropped_nonfinite,
            self.dropped_outlier,
            self.dropped_time
        )?;
        if self.seq_missing > 0 {
            write!(f, ", {} missing sequence numbers", self.seq_missing)?;
        }
        write!(f, "; {} over 0.2 s (longest {:.2} s, not interpolated)", crate::text::count(self.gaps, "gap"), self.max_gap_ns as f64 * 1e-9)
    }
}

/// The preprocessing stage: raw IMU samples in, levelled 20 Hz samples out.
#[derive(Clone, Debug)]
pub struct Preprocessor {
    cfg: PreprocessConfig,
    filter: Option<LowPass<6>>,
    leveler: Leveler,
    /// Previous accepted sample: time and filtered values.
    prev: Option<(u64, [f64; 6])>,
    /// Raw values of the first sample of a segment, until the rate is known.
    pending_first: bool,
    dt_ema_s: f64,
    next_tick_ns: u64,
    last_tick_ns: Option<u64>,
    last_src_seq: Option<u64>,
    segment: u32,
    seq: u64,
    stats: PreprocessStats,
}

impl Preprocessor {
    /// A new stage.
    pub fn new(cfg: PreprocessConfig) -> Self {
        Preprocessor {
            cfg,
            filter: None,
            leveler: Leveler::new(cfg.level),
            prev: None,
            pending_first: false,
            dt_ema_s: 0.0,
            next_tick_ns: 0,
            last_tick_ns: None,
            last_src_seq: None,
            segment: 0,
            seq: 0,
            stats: PreprocessStats::default(),
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> &PreprocessStats {
        &self.stats
    }

    /// What the stage dropped, and how the levelling restarted after long
    /// gaps (if any did): the node's last log line.
    pub fn summary(&self) -> String {
        match self.leveler.describe_gap_restarts() {
            Some(restarts) => format!("{}; {restarts}", self.stats),
            None => self.stats.to_string(),
        }
    }

    /// The estimated input rate, Hz (0 before two samples).
    pub fn input_rate_hz(&self) -> f64 {
        if self.dt_ema_s > 0.0 { 1.0 / self.dt_ema_s } else { 0.0 }
    }

    /// The leveller (for its up vector and bias).
    pub fn leveler(&self) -> &Leveler {
        &self.leveler
    }

    /// Start the levelling from a saved state ([`Leveler::warm_start`]).
    pub fn warm_start(&mut self, state: LevelState) {
        self.leveler.warm_start(state);
    }

    fn start_segment(&mut self, t_ns: u64, x: [f64; 6]) {
        self.prev = Some((t_ns, x));
        self.pending_first = true;
        self.next_tick_ns = t_ns.div_ceil(OUTPUT_PERIOD_NS) * OUTPUT_PERIOD_NS;
    }

    fn design(&mut self, dt_s: f64) {
        self.filter = Some(LowPass::new(self.cfg.cutoff_hz, 1.0 / dt_s));
    }

    /// Push one raw sample; levelled samples due by its time are appended to `out`.
    pub fn push(&mut self, s: &ImuSample, out: &mut Vec<LevelSample>) {
        self.stats.received += 1;
        if let Some(last) = self.last_src_seq {
            if s.seq > last + 1 {
                self.stats.seq_missing += s.seq - last - 1;
            }
        }
        self.last_src_seq = Some(s.seq);
        if !s.acc.iter().chain(s.gyro.iter()).all(|v| v.is_finite()) {
            self.stats.dropped_nonfinite += 1;
            return;
        }
        let a2: f32 = s.acc.iter().map(|v| v * v).sum();
        let g2: f32 = s.gyro.iter().map(|v| v * v).sum();
        if a2 > MAX_ACC_M_S2 * MAX_ACC_M_S2 || g2 > MAX_GYRO_RAD_S * MAX_GYRO_RAD_S {
            self.stats.dropped_outlier += 1;
            return;
        }
        let x = [
            s.acc[0] as f64, s.acc[1] as f64, s.acc[2] as f64,
            s.gyro[0] as f64, s.gyro[1] as f64, s.gyro[2] as f64,
        ];
        let Some((t_prev, y_prev)) = self.prev else {
            self.stats.accepted += 1;
            self.start_segment(s.t_ns, x);
            self.emit_due(s.t_ns, s.t_ns, x, x, out);
            return;
        };
        if s.t_ns <= t_prev {
            self.stats.dropped_time += 1;
            return;
        }
        self.stats.accepted += 1;
        let dt_ns = s.t_ns - t_prev;
        if dt_ns > (self.cfg.max_gap_s * 1e9) as u64 {
            self.stats.gaps += 1;
            self.stats.max_gap_ns = self.stats.max_gap_ns.max(dt_ns);
            self.segment += 1;
            if dt_ns as f64 * 1e-9 > self.cfg.level.restart_gap_s {
                self.leveler.restart();
            }
            self.start_segment(s.t_ns, x);
            self.emit_due(s.t_ns, s.t_ns, x, x, out);
            return;
        }
        self.stats.max_gap_ns = self.stats.max_gap_ns.max(dt_ns);
        let dt_s = dt_ns as f64 * 1e-9;
        if self.dt_ema_s == 0.0 {
            self.dt_ema_s = dt_s;
        } else {
            // One long interval (a hiccup under the gap limit) must not swing the rate.
            let clamped = dt_s.clamp(0.5 * self.dt_ema_s, 2.0 * self.dt_ema_s);
            self.dt_ema_s += 0.02 * (clamped - self.dt_ema_s);
        }
        let mut y = x;
        if self.pending_first {
            // Second sample of a segment: design for the rate seen so far and
            // settle on the first sample, so there is no start-up transient.
            if self.filter.is_none() {
                self.design(self.dt_ema_s);
            }
            if let Some(f) = self.filter.as_mut() {
                f.settle(&y_prev);
            }
            self.pending_first = false;
        } else if let Some(f) = &self.filter {
            let ratio = f.sample_rate() * self.dt_ema_s;
            if !(0.9..=1.1).contains(&ratio) {
                self.design(self.dt_ema_s);
                self.stats.rate_changes += 1;
                if let Some(f) = self.filter.as_mut() {
                    f.settle(&y_prev);
                }
            }
        }
        if let Some(f) = self.filter.as_mut() {
            f.step(&mut y);
        }
        self.prev = Some((s.t_ns, y));
        self.emit_due(t_prev, s.t_ns, y_prev, y, out);
    }

    /// Emit every output tick in [next_tick, t1], interpolating between (t0, y0) and (t1, y1).
    fn emit_due(&mut self, t0: u64, t1: u64, y0: [f64; 6], y1: [f64; 6], out: &mut Vec<LevelSample>) {
        while self.next_tick_ns <= t1 {
            let tick = self.next_tick_ns;
            let f = if t1 > t0 { (tick.saturating_sub(t0)) as f64 / (t1 - t0) as f64 } else { 1.0 };
            let mut v = [0f64; 6];
            for k in 0..6 {
                v[k] = y0[k] + (y1[k] - y0[k]) * f;
            }
            let dt = match self.last_tick_ns {
                Some(last) if tick - last <= (self.cfg.max_gap_s * 1e9) as u64 => (tick - last) as f64 * 1e-9,
                _ => 0.0,
            };
            let l = self.leveler.update([v[0], v[1], v[2]], [v[3], v[4], v[5]], dt);
            out.push(LevelSample {
                t_ns: tick,
                seq: self.seq,
                acc: [l.acc[0] as f32, l.acc[1] as f32, l.acc[2] as f32],
                gyro: [l.gyro[0] as f32, l.gyro[1] as f32, l.gyro[2] as f32],
                roll: l.roll as f32,
                pitch: l.pitch as f32,
                segment: self.segment,
                reserved: 0,
            });
            self.seq += 1;
            self.stats.outputs += 1;
            self.last_tick_ns = Some(tick);
            self.next_tick_ns += OUTPUT_PERIOD_NS;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine_drive(rate: f64, secs: f64, f: f64) -> Vec<ImuSample> {
        let n = (rate * secs) as usize;
        (0..n)
            .map(|i| {
                let t = i as f64 / rate;
                let v = (2.0 * std::f64::consts::PI * f * t).sin() as f32;
                ImuSample { t_ns: (t * 1e9).round() as u64, seq: i as u64, acc: [v, 0.0, 9.80665], gyro: [0.0; 3], flags: 0 }
            })
            .collect()
    }

    #[test]
    fn resamples_to_exactly_20_hz_from_any_rate() {
        for rate in [10.0, 40.0, 100.0, 500.0] {
            let mut p = Preprocessor::new(PreprocessConfig::default());
            let mut out = Vec::new();
            let input = sine_drive(rate, 60.0, 0.5);
            for s in &input {
                p.push(s, &mut out);
            }
            let want = (input.last().unwrap().t_ns / OUTPUT_PERIOD_NS) as usize + 1;
            assert_eq!(out.len(), want, "rate {rate}");
            for w in out.windows(2) {
                assert_eq!(w[1].t_ns - w[0].t_ns, OUTPUT_PERIOD_NS);
            }
            // A 0.5 Hz tone survives resampling: compare with the ideal after the filter delay.
            let mut err: f64 = 0.0;
            // Low-frequency group delay of a 4th-order Butterworth: 2.613 / ω_c.
            let delay = if rate > 22.0 { 2.6131 / (2.0 * std::f64::consts::PI * 10.0) } else { 0.0 };
            for s in out.iter().skip(600) {
                let t = s.t_ns as f64 * 1e-9 - delay;
                let ideal = (2.0 * std::f64::consts::PI * 0.5 * t).sin();
                err = err.max((s.acc[0] as f64 - ideal).abs());
            }
            assert!(err < 0.05, "rate {rate}: max error {err}");
            assert_eq!(p.stats().gaps, 0);
        }
    }

    #[test]
    fn glitches_are_counted_and_survived() {
        let mut s = sine_drive(100.0, 10.0, 0.5);
        s[100].acc[1] = f32::NAN;
        s[200].gyro[2] = f32::INFINITY;
        s[250].acc[0] = 13.0 * 9.81; // a corrupt frame that passed its checksum
        s[260].gyro[1] = -30.0;
        s[300].t_ns = s[299].t_ns; // repeated
        s[400].t_ns = s[390].t_ns; // backwards
        s.drain(500..560); // a 0.6 s gap
        let mut p = Preprocessor::new(PreprocessConfig::default());
        let mut out = Vec::new();
        for x in &s {
            p.push(x, &mut out);
        }
        let st = *p.stats();
        assert_eq!(st.dropped_nonfinite, 2);
        assert_eq!(st.dropped_outlier, 2);
        assert_eq!(st.dropped_time, 2);
        assert_eq!(st.gaps, 1);
        assert_eq!(st.seq_missing, 60);
        assert!(out.iter().all(|o| o.acc.iter().all(|v| v.is_finite())));
        // No output tick falls inside the gap.
        let (g0, g1) = (s[499].t_ns, s[500].t_ns);
        assert!(!out.iter().any(|o| o.t_ns > g0 && o.t_ns < g1));
        assert_eq!(out.last().unwrap().segment, 1);
    }
}
