//! The sizes at which the stencil changes how it runs a step, fitted to one machine.

use super::MAX_ROW_OFFSET;

/// The thresholds at which the stencil runner changes how it runs a step: block sizes, when a
/// block is stepped whole, when blocks hand off, when the state streams. None changes a bit of
/// the result, only the speed (every mode gives the simple steppers' bits).
///
/// The defaults were measured on one machine (two cores, a 48 KiB L1 data cache and a 2 MiB L2
/// cache a core; see `docs/performance.md`); another machine may want others. A runner reads
/// its tuning once, when it is built ([`StencilRunner::with_tuning`]); the steppers build theirs
/// with the defaults ([`runner_for`]).
///
/// [`StencilRunner::with_tuning`]: super::StencilRunner::with_tuning
/// [`runner_for`]: super::runner_for
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StencilTuning {
    /// Smallest block of rows a thread takes, rows. Default 8. At least `2 · MAX_ROW_OFFSET`
    /// (4) whatever the value: a block's neighbours then read only its own rows.
    pub min_block_rows: usize,
    /// Smallest block of particles a thread takes, particles. Default 512: between the steps
    /// of [`StencilRunner::steps`](super::StencilRunner::steps) the threads spin, so a block
    /// of a few hundred particles (a few microseconds) still pays for its thread (on
    /// `warp-cloth-32`, two blocks on two threads measured 1.4× faster than one).
    pub min_block_particles: usize,
    /// Largest block, particles, that
    /// [`StencilRunner::steps_within`](super::StencilRunner::steps_within) steps without a
    /// barrier between the steps, handing its border rows to its neighbours as soon as it has
    /// written them (blocks stepped whole only). Default 1024: on `warp-cloth-32` (blocks of
    /// 512, two threads) the reference's step fell from 0.0100–0.0103 to 0.0093–0.0096 ms; on
    /// 48² and 64² (blocks of 1152 and 2048) no step was faster, and the learnt ones 3–4 %
    /// slower, so those keep the barrier.
    pub hand_off_max_block_particles: usize,
    /// Smallest block, particles, for which a single
    /// [`StencilRunner::step`](super::StencilRunner::step) runs its blocks on rayon. Default
    /// 2048: a step wakes the pool's threads, which costs more than a smaller block's work
    /// (measured on `warp-cloth-32`); below it the step runs the whole grid as one block.
    pub min_parallel_step_particles: usize,
    /// Largest scratch, bytes, of a block that is stepped whole (see the module docs): every
    /// stage once over all of the block's rows instead of once per row. Default 1.75 MiB
    /// (`7 << 18`): a small grid's short rows pay each stage's fixed cost per row (a 32-wide
    /// row is four vector chunks a direction); stepped whole, its block's terms stay in the L2
    /// cache (2 MiB a core, and the block's state passes through it too).
    pub whole_block_max_bytes: usize,
    /// Rows up to this wide, columns, are stepped whole wherever the block fits
    /// `whole_block_max_bytes`: their fixed costs per row outweigh the L1 cache that keeps a
    /// ring of them. Wider rows are stepped whole only where their ring would not fit in the
    /// L1 cache (`l1_bytes`) anyway, or where the block keeps its state. Default 32 (measured:
    /// a 64-wide reference step is 2 % slower stepped whole, a 64-wide superposed step 12 %
    /// faster).
    pub whole_block_short_row: usize,
    /// Largest scratch, bytes, of a block stepped whole whatever its rows' width, where the
    /// block keeps its state between the steps of a frame
    /// ([`RowMethod::update_row_kept`](super::RowMethod::update_row_kept)): its steps load only
    /// their halo rows. Default 1 MiB: measured for the reference step (one and two threads,
    /// interleaved runs), on 48² (0.5 MB of scratch) 7 % faster than row by row, on 64²
    /// (0.95 MB) as fast on one thread and 3–8 % faster on two, on 80² (1.5 MB) 5 % slower on
    /// one.
    pub whole_block_kept_max_bytes: usize,
    /// The L1 data cache of one core, bytes. Default 48 KiB.
    pub l1_bytes: usize,
    /// Smallest pair of state buffers (current and next), bytes, whose next state is streamed
    /// to memory with non-temporal stores: larger than the caches, where the next step reads it
    /// from memory anyway. Below, the next state stays in cache for the next step's loads.
    /// Default 64 MiB.
    pub stream_min_bytes: usize,
    /// Smallest pair of state buffers, bytes, that
    /// [`StencilRunner::steps`](super::StencilRunner::steps) steps two steps at a time
    /// (`step_pair_block`, temporal blocking). Default 64 MiB, as `stream_min_bytes`: measured
    /// at 1024², 7–15 % faster for every method on one and two threads; at 256² and 512² (state
    /// in the shared cache) within ±3 %, so smaller grids step one at a time.
    pub pair_min_bytes: usize,
}

impl Default for StencilTuning {
    fn default() -> Self {
        StencilTuning {
            min_block_rows: 8,
            min_block_particles: 512,
            hand_off_max_block_particles: 1024,
            min_parallel_step_particles: 2048,
            whole_block_max_bytes: 7 << 18,
            whole_block_short_row: 32,
            whole_block_kept_max_bytes: 1 << 20,
            l1_bytes: 48 << 10,
            stream_min_bytes: 64 << 20,
            pair_min_bytes: 64 << 20,
        }
    }
}

impl StencilTuning {
    /// The blocks of rows of a `width × height` grid for `threads` threads:
    /// `(rows per block, count)`. Blocks are at least `min_block_rows` rows (and
    /// `2 · MAX_ROW_OFFSET`) and `min_block_particles` particles. The results do not depend
    /// on the blocks.
    #[must_use]
    pub fn blocks(&self, width: usize, height: usize, threads: usize) -> (usize, usize) {
        let min_block_rows = self.min_block_rows.max(2 * MAX_ROW_OFFSET);
        let min_rows = min_block_rows.max(self.min_block_particles.div_ceil(width.max(1)));
        let rows = height.div_ceil(threads.max(1)).max(min_rows).min(height.max(1));
        (rows, height.div_ceil(rows).max(1))
    }

    /// Whether a grid of `particles` streams its next state to memory (`stream_min_bytes`).
    pub(super) fn streams(&self, particles: usize) -> bool {
        state_bytes(particles) >= self.stream_min_bytes
    }

    /// Whether a grid of `particles` steps two steps at a time (`pair_min_bytes`).
    pub(super) fn pairs(&self, particles: usize) -> bool {
        state_bytes(particles) >= self.pair_min_bytes
    }
}

/// The bytes of the two state buffers (current and next) of `particles`.
fn state_bytes(particles: usize) -> usize {
    2 * particles * std::mem::size_of::<[glam::DVec3; 2]>()
}
