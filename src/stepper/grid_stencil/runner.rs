//! [`StencilRunner`]: a stencil with its blocks, scratch and next-state buffers; building one,
//! its single step and its stage times.

use super::{
    detect::GridStencil,
    hand_off::BlockProgress,
    method::RowMethod,
    rows::State,
    scratch::{BlockScratch, PairScratch, MAX_CHANNELS, MAX_ENTRIES},
    sweep::step_block,
    timing::{StageTimes, STAGES},
    tuning::StencilTuning,
};
use crate::stepper::isa::Isa;
use crate::stepper::Strategy;
use crate::system::System;
use glam::DVec3;
use rayon::prelude::*;

/// A grid stencil with everything a stepper needs to run it: the row blocks, their scratch
/// and the next-state buffers. Owned by a stepper; `step` does not allocate.
#[derive(Debug, Clone, Default)]
pub struct StencilRunner {
    pub(super) stencil: GridStencil,
    pub(super) springs: usize,
    pub(super) block_rows: usize,
    pub(super) blocks: Vec<BlockScratch>,
    /// Each block's lead sweep, where [`StencilRunner::steps`] steps two at a time
    /// ([`step_pair_block`](super::sweep::step_pair_block); a grid that streams its state); empty otherwise.
    pub(super) pairs: Vec<PairScratch>,
    /// Each block's progress, where the blocks hand off instead of meeting at a barrier.
    pub(super) progress: Vec<BlockProgress>,
    /// What it was built with (read when it was built, and for the hand-off and the step's
    /// threads).
    pub(super) tuning: StencilTuning,
    pub(super) next_position: Vec<DVec3>,
    pub(super) next_velocity: Vec<DVec3>,
}

impl StencilRunner {
    /// Prepares `stencil` (of `system`) for the channel counts of the methods `K`, in blocks
    /// for the current rayon pool, with the default [`StencilTuning`].
    #[must_use]
    pub fn new<K: RowMethod>(system: &System, stencil: GridStencil) -> Self {
        Self::with_tuning::<K>(system, stencil, StencilTuning::default())
    }

    /// [`StencilRunner::new`] with the thresholds of `tuning`, read once, here.
    #[must_use]
    pub fn with_tuning<K: RowMethod>(system: &System, stencil: GridStencil, tuning: StencilTuning) -> Self {
        let (term_rows, sums) = (K::TERM_ROWS, K::SUMS);
        assert!(K::CHANNELS <= MAX_CHANNELS && term_rows <= 3 * MAX_CHANNELS, "at most {MAX_CHANNELS} channels");
        assert!(!K::SCALED_TERMS || K::SUMS == 2, "scaled terms are gathered into two sums");
        assert!(stencil.order.len() <= MAX_ENTRIES, "at most {MAX_ENTRIES} adjacency entries");
        let (rows, count) = tuning.blocks(stencil.width, stencil.height, rayon::current_num_threads());
        let unchanged_rows = !K::RING_HOLDS_STATE;
        let mut block = BlockScratch::new(&stencil, &tuning, term_rows, sums, unchanged_rows, rows);
        let mut pairs = Vec::new();
        if tuning.pairs(stencil.width * stencil.height) {
            block.set_compact_ring(&stencil, true);
            pairs = vec![PairScratch::new(&stencil, &tuning, term_rows, sums, unchanged_rows, rows); count];
        }
        StencilRunner {
            blocks: vec![block; count],
            pairs,
            progress: vec![BlockProgress::default(); count],
            tuning,
            block_rows: rows,
            springs: system.springs.len(),
            next_position: vec![DVec3::ZERO; system.len()],
            next_velocity: vec![DVec3::ZERO; system.len()],
            stencil,
        }
    }

    /// Streams the next state to memory or not, whatever the grid's size (tests: the streamed
    /// path on a small grid; [`StencilTuning::stream_min_bytes`] does it for a new runner).
    #[cfg(test)]
    pub(crate) fn set_streaming(&mut self, on: bool) {
        for block in &mut self.blocks {
            block.stream = on;
        }
    }

    /// Whether [`StencilRunner::steps_within`]'s blocks hand off instead of meeting at a barrier:
    /// several blocks, stepped whole one step at a time, of at most
    /// [`StencilTuning::hand_off_max_block_particles`].
    pub(super) fn hands_off(&self) -> bool {
        self.pairs.is_empty()
            && self.blocks.len() > 1
            && self.block_rows * self.stencil.width <= self.tuning.hand_off_max_block_particles
            && self.blocks.iter().all(|b| b.whole.is_some())
    }

    /// Whether the blocks are stepped whole ([`StencilTuning::whole_block_max_bytes`]).
    #[cfg(test)]
    pub(crate) fn whole_blocks(&self) -> bool {
        self.blocks.first().is_some_and(|b| b.whole.is_some())
    }

    /// Turns the timing of each stage on (from zero) or off.
    pub fn time_stages(&mut self, on: bool) {
        for block in self.blocks.iter_mut().chain(self.pairs.iter_mut().map(|p| &mut p.lead)) {
            (block.timing, block.stage_ns) = (on, [0; STAGES]);
        }
    }

    /// The stage times since timing was turned on, summed over the blocks.
    #[must_use]
    pub fn stage_times(&self) -> StageTimes {
        let mut ns = [0; STAGES];
        for block in self.blocks.iter().chain(self.pairs.iter().map(|p| &p.lead)) {
            for (t, b) in ns.iter_mut().zip(block.stage_ns) {
                *t += b;
            }
        }
        StageTimes::from_ns(ns)
    }

    /// The stage times since timing was turned on, block by block (block `b` runs on thread
    /// `b`; a block's lead sweeps, where it steps in pairs, are its own): their sum is
    /// [`StencilRunner::stage_times`].
    #[must_use]
    pub fn block_stage_times(&self) -> Vec<StageTimes> {
        (0..self.blocks.len())
            .map(|b| {
                let mut ns = self.blocks[b].stage_ns;
                if let Some(pair) = self.pairs.get(b) {
                    for (t, lead) in ns.iter_mut().zip(pair.lead.stage_ns) {
                        *t += lead;
                    }
                }
                StageTimes::from_ns(ns)
            })
            .collect()
    }

    /// The stencil.
    #[must_use]
    pub fn stencil(&self) -> &GridStencil {
        &self.stencil
    }

    /// The thresholds it was built with.
    #[must_use]
    pub fn tuning(&self) -> &StencilTuning {
        &self.tuning
    }

    /// True if this runner was prepared for a system of this shape.
    #[must_use]
    pub fn fits(&self, system: &System) -> bool {
        self.stencil.width * self.stencil.height == system.len()
            && self.springs == system.springs.len()
            && self.next_position.len() == system.len()
    }

    /// One step of `method`: every block in parallel into the next-state buffers, which are
    /// then swapped in.
    pub fn step<K: RowMethod>(&mut self, isa: Isa, method: &K, system: &mut System, dt: f64) {
        self.keep_whole_states(false);
        let stencil = &self.stencil;
        let sys = &*system;
        let rows = self.block_rows;
        if self.blocks.len() == 1 || rows * stencil.width < self.tuning.min_parallel_step_particles {
            // One block of every row, in the first block's scratch (no halo to recompute).
            let (x, v) = (&mut self.next_position, &mut self.next_velocity);
            let _ = step_block(isa, stencil, method, sys, State::of(sys), dt, 0, x, v, &mut self.blocks[0], None);
        } else {
            let chunk = rows * stencil.width;
            self.next_position
                .par_chunks_mut(chunk)
                .zip(self.next_velocity.par_chunks_mut(chunk))
                .zip(self.blocks.par_iter_mut())
                .enumerate()
                .for_each(|(b, ((x, v), scratch))| {
                    let _ = step_block(isa, stencil, method, sys, State::of(sys), dt, b * rows, x, v, scratch, None);
                });
        }
        std::mem::swap(&mut system.particles.position, &mut self.next_position);
        std::mem::swap(&mut system.particles.velocity, &mut self.next_velocity);
    }

    /// `n` steps of `method`, the same bits as `n` calls of [`StencilRunner::step`] (see
    /// [`StencilRunner::steps_within`]).
    pub fn steps<K: RowMethod>(&mut self, isa: Isa, method: &K, system: &mut System, dt: f64, n: usize) {
        let _all_ran = self.steps_within(isa, method, system, dt, n, None);
    }

    /// Whether the blocks stepped whole keep their state between the steps of this call
    /// ([`WholeBlock::keep`](super::scratch::WholeBlock::keep)); none holds a kept state now, as the caller may
    /// have changed the
    /// system's since.
    pub(super) fn keep_whole_states(&mut self, keep: bool) {
        for whole in self.blocks.iter_mut().filter_map(|b| b.whole.as_mut()) {
            (whole.keep, whole.kept) = (keep, false);
        }
    }
}

/// The stencil runner a stepper with `strategy` should use for `system`: `Some` where
/// [`Strategy::Auto`] or [`Strategy::Stencil`]
/// finds a stencil, `None` where another method should run, an error where the stencil was
/// asked for and the system has none.
pub fn runner_for<K: RowMethod>(system: &System, strategy: Strategy) -> crate::error::Result<Option<StencilRunner>> {
    if !matches!(strategy, Strategy::Auto | Strategy::Stencil) {
        return Ok(None);
    }
    match GridStencil::detect(system) {
        Ok(stencil) => Ok(Some(StencilRunner::new::<K>(system, stencil))),
        Err(why) if strategy == Strategy::Stencil => Err(crate::error::Error::invalid("strategy", "stencil", why)),
        Err(_) => Ok(None),
    }
}

/// The blocks of rows of a `width × height` grid for `threads` threads with the default
/// tuning: `(rows per block, count)` ([`StencilTuning::blocks`]).
#[must_use]
pub fn blocks(width: usize, height: usize, threads: usize) -> (usize, usize) {
    StencilTuning::default().blocks(width, height, threads)
}
