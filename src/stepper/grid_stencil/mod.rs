//! Steppers on a structured grid, as a stencil over rows.
//!
//! A cloth built as a `width × height` grid has its springs on a few fixed offsets: structural
//! `(0, 1)` and `(1, 0)`, shear `(1, 1)` and `(1, −1)`, bend `(0, 2)` and `(2, 0)` (row,
//! column). When every offset holds one spring class at every site where it fits, the spring
//! list and the adjacency carry no information the offsets do not, and the step can run as a
//! stencil: no indices are read, rows are contiguous, and every loop below vectorises.
//!
//! The engine here is shared by every method that sums per-spring vector terms per particle
//! and then updates each particle on its own ([`RowMethod`]): the reference semi-implicit
//! Euler (one term per spring, its force) and both learnt assemblies (two terms, the position
//! and velocity increments; the averaged one has different terms at the two ends).
//!
//! # Stages of one step, per block of rows (blocks run in parallel)
//!
//! 1. **Load** the state of a row into a ring of three structure-of-arrays rows
//!    (a spring starting on row `r` reaches at most row `r + 2`), then [`RowMethod::adjust_row`].
//! 2. **Springs**: the terms of every spring starting on row `r`, one direction at a time, into
//!    a ring of three spring rows per direction (padded with zeros where a spring does not
//!    fit), [`RowMethod::spring_row`].
//! 3. **Gather**: the sums of each particle of row `r` over its springs in the order of its
//!    adjacency list: `+t` for a spring it starts, `−t` for one it ends (rows `r − 2 ..= r`).
//!    A method with scaled terms ([`RowMethod::SCALED_TERMS`], the averaged assembly) stores
//!    each term as a scalar and the spring's `u` once, and the gather forms `t = s · u`: the
//!    product its spring stage would have stored, in fewer rows.
//! 4. **Update** row `r` from its sums, into the next-state buffers, [`RowMethod::update_row`].
//!
//! A block that starts at row `r₀ > 0` first computes the springs of rows `r₀ − 2` and
//! `r₀ − 1` (its halo) from the old state, so each spring is computed once per block that needs
//! it and nothing is shared between blocks.
//!
//! **Grids that stream their state step two steps at a time** ([`StencilTuning::pair_min_bytes`]): a *lead*
//! sweep steps a block's rows (and two rows on either side) and hands each new row to a *trail*
//! sweep a few rows behind, which steps it again into the next state buffer
//! (`step_pair_block`, temporal blocking). The state between the two steps stays in the cache:
//! each step moves half the bytes to and from memory. The same rows, terms and sums: the same
//! bits.
//!
//! **Small blocks are stepped whole** ([`StencilTuning::whole_block_max_bytes`]): each stage runs once over
//! all the block's rows, laid end to end as one long row, instead of once per row, so that a
//! 32-wide row does not pay each stage's fixed cost (the divider's pipeline filling, a gather
//! pass's set-up) 32 times per block. The same terms and sums in the same order: the same bits.
//! Within the steps of a frame ([`StencilRunner::steps_within`]) such a block keeps its state
//! in its scratch ([`RowMethod::update_row_kept`]): each update writes its rows' next state
//! there as well as into the next state buffer, and the next step loads only its halo rows,
//! its neighbours'. Blocks that keep their state are therefore stepped whole up to
//! [`StencilTuning::whole_block_kept_max_bytes`] whatever their rows' width.
//!
//! # Why it gives the reference's bits
//!
//! Each spring term is the simple path's formula with the same operations in the same order.
//! A particle's sum is `0 + t₁ + t₂ + …` over its adjacency entries in adjacency order, as in
//! [`System::spring_forces_into`] and the learnt simple steppers: [`GridStencil::detect`] checks
//! that every particle's entries follow one order of the offsets. A term seen from the
//! spring's end is `−t` exactly (see `kernels.rs` and `learnt_kernels.rs`), and a
//! term for a spring that does not exist is a padded `±0`, which leaves a sum unchanged: a sum
//! that starts at `+0` is never `−0`, and `s + 0 = s − 0 = s` for every other `s`. The result
//! is the simple steppers' bits, for any number of blocks and threads
//! (`tests/perf_equivalence.rs`, `tests/learnt_perf_equivalence.rs`).
//!
//! [`System::spring_forces_into`]: crate::system::System::spring_forces_into
//!
//! The thresholds between these modes (block sizes, whole blocks, hand-off, streaming) are a
//! [`StencilTuning`], read once when a runner is built.
//!
//! # Files
//!
//! | file | what |
//! |---|---|
//! | `detect.rs` | [`GridStencil`], its [`Direction`]s and [`Entry`]s: whether a system is a stencil |
//! | `rows.rs` | [`State`], [`StateRow`], [`Columns`], and [`spring_terms`], stage 2 for any method |
//! | `method.rs` | [`RowMethod`]: what a stepping method gives the engine |
//! | `tuning.rs` | [`StencilTuning`]: the thresholds fitted to one machine, and the blocks of rows |
//! | `runner.rs` | [`StencilRunner`]: building one, [`StencilRunner::step`], stage times; [`runner_for`] |
//! | `steps_within.rs` | [`StencilRunner::steps_within`]: the steps of a frame on every thread |
//! | `hand_off.rs` | what the threads share: the state buffers, the spinning barrier, each block's progress |
//! | `scratch.rs` | each block's scratch: the state and spring rings, their slots, a whole block's rows |
//! | `timing.rs` | [`StageTimes`] and the clock of a block's stages |
//! | `sweep.rs` | one block's step row by row, and two steps at a time (lead and trail sweeps) |
//! | `whole.rs` | one block's step whole: each stage once over all its rows |
//! | `stages.rs` | the stages' baseline, AVX2 and AVX-512F builds and the dispatch between them; the row stages |
//! | `gather.rs` | stage 3, the per-particle sums |
//! | `bounds.rs` | the divergence checks of [`StencilRunner::steps_within`] on rows |
//! | `*_avx512.rs` | the stages' AVX-512F kernels written with intrinsics (load, springs, scaled gather) |
//! | `checks.rs`, `tests.rs` | the equivalence checks the methods' tests run, and this module's tests |

mod bounds;
#[cfg(test)]
mod checks;
mod detect;
mod gather;
mod hand_off;
#[cfg(target_arch = "x86_64")]
pub(crate) mod load_avx512;
mod method;
mod rows;
mod runner;
#[cfg(target_arch = "x86_64")]
mod scaled_gather_avx512;
mod scratch;
#[cfg(target_arch = "x86_64")]
pub(crate) mod spring_rows_avx512;
mod stages;
mod steps_within;
mod sweep;
#[cfg(test)]
mod tests;
mod timing;
mod tuning;
mod whole;

#[cfg(all(test, target_arch = "x86_64"))]
pub(crate) use checks::assert_avx512_spring_rows_match;
#[cfg(test)]
pub(crate) use checks::{assert_pairs_match, assert_whole_blocks_match};
pub use detect::{Direction, Entry, GridStencil};
pub(crate) use gather::SCALED_GROUP;
pub use method::RowMethod;
pub use rows::{spring_terms, Columns, ColumnsMut, State, StateRow, CHUNK};
pub use runner::{blocks, runner_for, StencilRunner};
pub use scratch::MAX_CHANNELS;
pub use timing::StageTimes;
pub use tuning::StencilTuning;

/// Largest row offset of a stencil spring.
pub const MAX_ROW_OFFSET: usize = 2;
/// Largest column offset (either sign) of a stencil spring; also the zero padding of a row.
pub const MAX_COL_OFFSET: usize = 2;
/// Rows held by the state and spring rings.
const RING: usize = MAX_ROW_OFFSET + 1;
