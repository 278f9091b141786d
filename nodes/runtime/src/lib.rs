//! # mountnet-runtime
//!
//! What every node process shares: the iceoryx2 node and typed, event-driven
//! publish-subscribe ([`bus`]), and the sequence-gap counter.

#![warn(missing_docs)]

pub mod bus;
pub mod config;
pub mod node;

/// Notices holes in an input stream by its timestamps: a step much longer
/// than the usual spacing means messages were lost (an upstream node died,
/// a device stalled), even when the upstream restarted its sequence numbers.
#[derive(Clone, Copy, Debug, Default)]
pub struct TimeGapDetector {
    last_t_ns: Option<u64>,
    dt_ema_ns: f64,
    /// Holes seen so far.
    pub holes: u64,
    /// Messages estimated missing in those holes.
    pub missing: u64,
}

impl TimeGapDetector {
    /// Observe one timestamp; returns `Some((hole_ns, missing))` when a hole ends here.
    pub fn observe(&mut self, t_ns: u64) -> Option<(u64, u64)> {
        let last = self.last_t_ns.replace(t_ns)?;
        if t_ns <= last {
            return None;
        }
        let dt = (t_ns - last) as f64;
        if self.dt_ema_ns > 0.0 && dt > 5.0 * self.dt_ema_ns {
            let missing = (dt / self.dt_ema_ns).round() as u64 - 1;
            self.holes += 1;
            self.missing += missing;
            return Some((t_ns - last, missing));
        }
        self.dt_ema_ns = if self.dt_ema_ns == 0.0 { dt } else { self.dt_ema_ns + 0.05 * (dt - self.dt_ema_ns) };
        None
    }
}

/// Counts messages that never arrived, from their sequence numbers.
#[derive(Clone, Copy, Debug, Default)]
pub struct GapCounter {
    last: Option<u64>,
    /// Sequence numbers skipped so far.
    pub missing: u64,
    /// Times the sequence went backwards (an upstream restart).
    pub restarts: u64,
}

impl GapCounter {
    /// Observe one sequence number; returns how many were skipped before it.
    pub fn observe(&mut self, seq: u64) -> u64 {
        let gap = match self.last {
            Some(l) if seq > l + 1 => seq - l - 1,
            Some(l) if seq <= l => {
                self.restarts += 1;
                0
            }
            _ => 0,
        };
        self.missing += gap;
        self.last = Some(seq);
        gap
    }
}
