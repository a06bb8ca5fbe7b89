//! The time spent in each stage of the steps ([`StageTimes`]).

use super::scratch::BlockScratch;

/// The stages of [`step_block`](super::sweep::step_block) that [`StageTimes`] times, in its order.
pub(super) const STAGES: usize = 6;
pub(super) const LOAD: usize = 0;
pub(super) const SPRINGS: usize = 1;
pub(super) const GATHER: usize = 2;
pub(super) const UPDATE: usize = 3;
pub(super) const CHECK: usize = 4;
pub(super) const WAIT: usize = 5;

/// Time spent in each stage of the stencil's steps since
/// [`StencilRunner::time_stages`](super::StencilRunner::time_stages)
/// turned timing on, summed over the blocks (so over the threads: CPU time, not wall time).
/// `regcloth bench --stages` prints it. Timing reads the clock about five times a row, which
/// costs a few percent of a step.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StageTimes {
    /// Stage 1, the rows' loads (with the averaged assembly's external step), s.
    pub load: f64,
    /// Stage 2, the spring terms (with the fused stretch check), s.
    pub springs: f64,
    /// Stage 3, the per-particle sums, s.
    pub gather: f64,
    /// Stage 4, the rows' updates (with the streamed copy of large grids), s.
    pub update: f64,
    /// The divergence bounds' checks outside the spring stage: the particles, the last state's
    /// pass, and for the averaged assembly its copy of the rows and their springs, s.
    pub check: f64,
    /// The threads' waits between steps, s: at the barrier that ends each step (or pair of
    /// steps), for the other threads and for the barrier itself, or, where the blocks hand off,
    /// for the neighbours' border rows; zero where one block runs the grid.
    pub wait: f64,
}

impl StageTimes {
    pub(super) fn from_ns(ns: [u64; STAGES]) -> Self {
        let s = |k: usize| ns[k] as f64 * 1e-9;
        StageTimes {
            load: s(LOAD),
            springs: s(SPRINGS),
            gather: s(GATHER),
            update: s(UPDATE),
            check: s(CHECK),
            wait: s(WAIT),
        }
    }

    /// The sum of the stages and the waits, s.
    #[must_use]
    pub fn total(&self) -> f64 {
        self.load + self.springs + self.gather + self.update + self.check + self.wait
    }
}

/// Laps of the stages of one [`step_block`](super::sweep::step_block), when timed.
pub(super) struct StageClock {
    pub(super) last: Option<std::time::Instant>,
    pub(super) ns: [u64; STAGES],
}

impl StageClock {
    pub(super) fn start(on: bool) -> Self {
        StageClock { last: on.then(std::time::Instant::now), ns: [0; STAGES] }
    }

    /// Charges the time since the previous lap to `stage`.
    #[inline(always)]
    pub(super) fn lap(&mut self, stage: usize) {
        if let Some(last) = self.last {
            let now = std::time::Instant::now();
            self.ns[stage] += (now - last).as_nanos() as u64;
            self.last = Some(now);
        }
    }

    /// Adds the laps to `total` (nothing when untimed: no store to the block's scratch, which
    /// may share a cache line with the next block's).
    pub(super) fn add_to(&self, total: &mut [u64; STAGES]) {
        if self.last.is_none() {
            return;
        }
        for (t, ns) in total.iter_mut().zip(self.ns) {
            *t += ns;
        }
    }
}

/// `wait`, charged to the block's [`WAIT`] stage where it is timed and `others` (another thread
/// takes part).
pub(super) fn wait_timed(scratch: &mut BlockScratch, others: bool, wait: impl FnOnce()) {
    let mut clock = StageClock::start(scratch.timing && others);
    wait();
    clock.lap(WAIT);
    clock.add_to(&mut scratch.stage_ns);
}
