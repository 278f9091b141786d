//! # mountnet-runtime
//!
//! What every node process shares: the iceoryx2 node and typed, event-driven
//! publish-subscribe ([`bus`]), and the sequence-gap counter.

#![warn(missing_docs)]

pub mod bus;
pub mod config;
pub mod node;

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
