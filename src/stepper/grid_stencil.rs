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
//! **Grids that stream their state step two steps at a time** ([`STREAM_MIN_BYTES`]): a *lead*
//! sweep steps a block's rows (and two rows on either side) and hands each new row to a *trail*
//! sweep a few rows behind, which steps it again into the next state buffer
//! (`step_pair_block`, temporal blocking). The state between the two steps stays in the cache:
//! each step moves half the bytes to and from memory. The same rows, terms and sums: the same
//! bits.
//!
//! **Small blocks are stepped whole** ([`WHOLE_BLOCK_MAX_BYTES`]): each stage runs once over
//! all the block's rows, laid end to end as one long row, instead of once per row, so that a
//! 32-wide row does not pay each stage's fixed cost (the divider's pipeline filling, a gather
//! pass's set-up) 32 times per block. The same terms and sums in the same order: the same bits.
//! Within the steps of a frame ([`StencilRunner::steps_within`]) such a block keeps its state
//! in its scratch ([`RowMethod::update_row_kept`]): each update writes its rows' next state
//! there as well as into the next state buffer, and the next step loads only its halo rows,
//! its neighbours'. Blocks that keep their state are therefore stepped whole up to
//! [`WHOLE_BLOCK_KEPT_MAX_BYTES`] whatever their rows' width.
//!
//! # Why it gives the reference's bits
//!
//! Each spring term is the simple path's formula with the same operations in the same order.
//! A particle's sum is `0 + t₁ + t₂ + …` over its adjacency entries in adjacency order, as in
//! [`System::spring_forces_into`] and the learnt simple steppers: [`GridStencil::detect`] checks
//! that every particle's entries follow one order of the offsets. A term seen from the
//! spring's end is `−t` exactly (see [`super::kernels`] and [`super::learnt_kernels`]), and a
//! term for a spring that does not exist is a padded `±0`, which leaves a sum unchanged: a sum
//! that starts at `+0` is never `−0`, and `s + 0 = s − 0 = s` for every other `s`. The result
//! is the simple steppers' bits, for any number of blocks and threads
//! (`tests/perf_equivalence.rs`, `tests/learnt_perf_equivalence.rs`).

use super::kernels::{Isa, SpringClass};
use super::StateBounds;
use crate::system::{System, Topology};
use glam::DVec3;
use rayon::prelude::*;
use std::ops::Range;
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};

/// Largest row offset of a stencil spring.
pub const MAX_ROW_OFFSET: usize = 2;
/// Largest column offset (either sign) of a stencil spring; also the zero padding of a row.
pub const MAX_COL_OFFSET: usize = 2;
/// Rows held by the state and spring rings.
const RING: usize = MAX_ROW_OFFSET + 1;
/// Smallest block of rows a parallel task takes.
pub const MIN_BLOCK_ROWS: usize = 8;
/// Smallest block of particles a thread takes. Between the steps of
/// [`StencilRunner::steps`] the threads spin, so a block of a few hundred particles (a few
/// microseconds) still pays for its thread: on warp-cloth-32, two blocks on two threads
/// measured 1.4× faster than one.
pub const MIN_BLOCK_PARTICLES: usize = 512;
/// Largest block of particles that [`StencilRunner::steps_within`] steps without a barrier
/// between the steps, handing its border rows to its neighbours as soon as it has written them
/// (blocks stepped whole only). Measured on this machine (two threads, interleaved runs): on
/// `warp-cloth-32` (blocks of 512) the reference's step fell from 0.0100–0.0103 to
/// 0.0093–0.0096 ms; on 48² and 64² (blocks of 1152 and 2048) no step was faster, and the
/// learnt ones 3–4 % slower, so those keep the barrier.
pub const HAND_OFF_MAX_BLOCK_PARTICLES: usize = 1024;
/// Smallest block of particles for which a single [`StencilRunner::step`] runs its blocks on
/// rayon: a step wakes the pool's threads, which costs more than a smaller block's work
/// (measured on warp-cloth-32); below it the step runs the whole grid as one block.
pub const MIN_PARALLEL_STEP_PARTICLES: usize = 2048;

/// Largest scratch, in bytes, of a block that is stepped whole (see the module docs): every
/// stage once over all of the block's rows instead of once per row. A small grid's short rows
/// pay each stage's fixed cost per row (a 32-wide row is four vector chunks a direction);
/// stepped whole, its block's terms stay in the L2 cache (2 MiB a core here, and the block's
/// state passes through it too).
pub const WHOLE_BLOCK_MAX_BYTES: usize = 7 << 18;

/// Rows up to this wide are stepped whole wherever the block fits: their fixed costs per row
/// outweigh the L1 cache that keeps a ring of them. Wider rows are stepped whole only where
/// their ring would not fit in the L1 cache (48 KiB here) anyway (measured: a 64-wide reference step is 2 %
/// slower stepped whole, a 64-wide superposed step 12 % faster).
pub const WHOLE_BLOCK_SHORT_ROW: usize = 32;

/// Largest scratch, in bytes, of a block stepped whole whatever its rows' width, where the
/// block keeps its state between the steps of a frame ([`RowMethod::update_row_kept`]): its
/// steps load only their halo rows. Measured for the reference step (one and two threads,
/// interleaved runs): on 48² (0.5 MB of scratch) 7 % faster than row by row, on 64² (0.95 MB)
/// as fast on one thread and 3–8 % faster on two, on 80² (1.5 MB) 5 % slower on one.
pub const WHOLE_BLOCK_KEPT_MAX_BYTES: usize = 1 << 20;

/// The L1 data cache of one core, bytes (48 KiB here).
const L1_BYTES: usize = 48 << 10;

/// Smallest pair of state buffers (current and next) whose next state is streamed to memory
/// with non-temporal stores: larger than the caches, where the next step reads it from memory
/// anyway. Below, the next state stays in cache for the next step's loads.
///
/// [`StencilRunner::steps`] also steps such a grid two steps at a time (`step_pair_block`):
/// measured at 1024², 7–15 % faster for every method on one and two threads. At 256² and 512²
/// (state in the shared cache) it was within ±3 %, so smaller grids step one at a time.
pub const STREAM_MIN_BYTES: usize = 64 << 20;

/// One spring offset of the stencil: the spring from site `(r, c)` to `(r + dr, c + dc)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Direction {
    /// Row offset, `0..=MAX_ROW_OFFSET`.
    pub dr: usize,
    /// Column offset, `−MAX_COL_OFFSET..=MAX_COL_OFFSET`; positive when `dr = 0`.
    pub dc: isize,
    /// The parameters of every spring on this offset.
    pub class: SpringClass,
}

impl Direction {
    /// The columns `c` at which a spring on this offset fits a row of `width`.
    fn columns(&self, width: usize) -> std::ops::Range<usize> {
        let lo = (-self.dc).max(0) as usize;
        let hi = (width as isize - self.dc.max(0)).max(lo as isize) as usize;
        lo..hi.min(width)
    }
}

/// One adjacency entry of the stencil: a direction, seen from the spring's start or its end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Entry {
    /// Index into [`GridStencil::directions`].
    pub direction: usize,
    /// True when the particle is the spring's end (the term is `−F`).
    pub end: bool,
}

/// The stencil of a grid system: its offsets and the order in which a particle sums them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GridStencil {
    /// Grid width (columns).
    pub width: usize,
    /// Grid height (rows).
    pub height: usize,
    /// The spring offsets.
    pub directions: Vec<Direction>,
    /// Every particle sums its spring forces in this order (skipping springs it lacks).
    pub order: Vec<Entry>,
}

impl GridStencil {
    /// The spring class of each direction, in direction order.
    #[must_use]
    pub fn classes(&self) -> Vec<SpringClass> {
        self.directions.iter().map(|d| d.class).collect()
    }

    /// The stencil of `system`, or why it has none (a reason for a log or an error).
    ///
    /// It has one when the topology is a grid, every spring joins two sites at most
    /// [`MAX_ROW_OFFSET`] rows and [`MAX_COL_OFFSET`] columns apart, every offset holds one
    /// spring class exactly once at every site where it fits, and every particle's adjacency
    /// entries follow one common order.
    pub fn detect(system: &System) -> std::result::Result<GridStencil, String> {
        let Topology::Grid { width, height } = system.topology else {
            return Err("the system is not a grid".into());
        };
        let n = system.len();
        if width * height != n || n == 0 {
            return Err(format!("a {width} x {height} grid does not hold {n} particles"));
        }
        let sp = &system.springs;
        let site = |p: u32| ((p as usize / width) as isize, (p as usize % width) as isize);
        let mut directions: Vec<Direction> = Vec::new();
        // Per direction, which start sites have their spring.
        let mut present: Vec<Vec<bool>> = Vec::new();
        // Per spring: its direction and whether `i` is the start.
        let mut of_spring: Vec<(usize, bool)> = Vec::with_capacity(sp.len());
        for s in 0..sp.len() {
            let ((ri, ci), (rj, cj)) = (site(sp.i[s]), site(sp.j[s]));
            let (mut dr, mut dc) = (rj - ri, cj - ci);
            let i_starts = dr > 0 || (dr == 0 && dc > 0);
            if !i_starts {
                (dr, dc) = (-dr, -dc);
            }
            if dr as usize > MAX_ROW_OFFSET || dc.unsigned_abs() > MAX_COL_OFFSET || (dr == 0 && dc == 0) {
                return Err(format!("spring {s} spans the offset ({dr}, {dc})"));
            }
            let class =
                SpringClass { rest_length: sp.rest_length[s], stiffness: sp.stiffness[s], damping: sp.damping[s] };
            let d = match directions.iter().position(|d| d.dr == dr as usize && d.dc == dc) {
                Some(d) if directions[d].class == class => d,
                Some(_) => return Err(format!("the springs on offset ({dr}, {dc}) differ in their parameters")),
                None => {
                    directions.push(Direction { dr: dr as usize, dc, class });
                    present.push(vec![false; n]);
                    directions.len() - 1
                }
            };
            let start = if i_starts { sp.i[s] } else { sp.j[s] } as usize;
            if std::mem::replace(&mut present[d][start], true) {
                return Err(format!("spring {s} repeats a spring on offset ({dr}, {dc})"));
            }
            of_spring.push((d, i_starts));
        }
        for (d, dir) in directions.iter().enumerate() {
            let count = present[d].iter().filter(|&&p| p).count();
            let fits = dir.columns(width).len() * height.saturating_sub(dir.dr);
            if count != fits {
                return Err(format!(
                    "offset ({}, {}) has {count} springs, not one at each of its {fits} sites",
                    dir.dr, dir.dc
                ));
            }
        }
        let adj = &system.adjacency;
        let entries_of = |p: usize| {
            adj.range(p).map(|slot| {
                let (d, i_starts) = of_spring[adj.spring[slot] as usize];
                let is_i = adj.sign[slot] > 0.0;
                Entry { direction: d, end: is_i != i_starts }
            })
        };
        let fullest = (0..n).max_by_key(|&p| adj.valence(p)).unwrap_or(0);
        let order: Vec<Entry> = entries_of(fullest).collect();
        if order.len() != 2 * directions.len() {
            return Err("no particle has every spring of the stencil (the grid is too small)".into());
        }
        for p in 0..n {
            let mut next = 0;
            for e in entries_of(p) {
                match order[next..].iter().position(|o| *o == e) {
                    Some(k) => next += k + 1,
                    None => return Err(format!("particle {p} sums its springs in another order")),
                }
            }
        }
        Ok(GridStencil { width, height, directions, order })
    }
}

/// The positions and velocities a step reads (the system's, or the other state buffer of
/// [`StencilRunner::steps`]).
#[derive(Debug, Clone, Copy)]
pub struct State<'a> {
    /// Positions, m.
    pub position: &'a [DVec3],
    /// Velocities, m/s.
    pub velocity: &'a [DVec3],
}

impl<'a> State<'a> {
    /// The state of `system`.
    #[must_use]
    pub fn of(system: &'a System) -> Self {
        State { position: &system.particles.position, velocity: &system.particles.velocity }
    }
}

/// One grid row, structure of arrays: positions and velocities per axis.
#[derive(Debug, Clone, Default)]
pub struct StateRow {
    /// Positions, per axis, m.
    pub x: [Vec<f64>; 3],
    /// Velocities, per axis, m/s.
    pub v: [Vec<f64>; 3],
}

impl StateRow {
    fn new(width: usize) -> Self {
        let axes = || [vec![0.0; width], vec![0.0; width], vec![0.0; width]];
        StateRow { x: axes(), v: axes() }
    }

    /// Copies row `r` of `state` in.
    #[inline(always)]
    pub fn load(&mut self, state: State<'_>, r: usize, w: usize) {
        self.load_span(state, r * w, w);
    }

    /// Copies particles `first..first + w` of `state` into columns `0..w`.
    #[inline(always)]
    pub fn load_span(&mut self, state: State<'_>, first: usize, w: usize) {
        self.load_span_at(state, first, w, 0);
    }

    /// Copies particles `first..first + w` of `state` into columns `at..at + w`.
    #[inline(always)]
    pub fn load_span_at(&mut self, state: State<'_>, first: usize, w: usize, at: usize) {
        let (x, v) = (&state.position[first..][..w], &state.velocity[first..][..w]);
        let [rx, ry, rz] = &mut self.x;
        let [rvx, rvy, rvz] = &mut self.v;
        let (rx, ry, rz) = (&mut rx[at..][..w], &mut ry[at..][..w], &mut rz[at..][..w]);
        let (rvx, rvy, rvz) = (&mut rvx[at..][..w], &mut rvy[at..][..w], &mut rvz[at..][..w]);
        // On AVX-512F, every whole chunk of eight in intrinsics (the plain loop stays scalar).
        #[cfg(target_arch = "x86_64")]
        let done = if std::arch::is_x86_feature_detected!("avx512f") {
            let axes = ([&mut *rx, &mut *ry, &mut *rz], [&mut *rvx, &mut *rvy, &mut *rvz]);
            // SAFETY: the CPU has AVX-512F.
            unsafe { super::load_avx512::split_axes(x, v, axes.0, axes.1) }
        } else {
            0
        };
        #[cfg(not(target_arch = "x86_64"))]
        let done = 0;
        for c in done..w {
            (rx[c], ry[c], rz[c]) = (x[c].x, x[c].y, x[c].z);
            (rvx[c], rvy[c], rvz[c]) = (v[c].x, v[c].y, v[c].z);
        }
    }

    /// Copies the first `w` columns of `other`.
    #[inline(always)]
    pub fn copy_from(&mut self, other: &StateRow, w: usize) {
        for (mine, theirs) in self.x.iter_mut().chain(&mut self.v).zip(other.x.iter().chain(&other.v)) {
            mine[..w].copy_from_slice(&theirs[..w]);
        }
    }

    /// Columns `cols` of the row, per axis: `([x; 3], [v; 3])`.
    #[inline(always)]
    #[must_use]
    pub fn columns(&self, cols: std::ops::Range<usize>) -> Columns<'_> {
        let [x, y, z] = &self.x;
        let [vx, vy, vz] = &self.v;
        let c = cols;
        ([&x[c.clone()], &y[c.clone()], &z[c.clone()]], [&vx[c.clone()], &vy[c.clone()], &vz[c]])
    }

    /// Columns `cols` of the row, per axis, to change: `([x; 3], [v; 3])`.
    #[inline(always)]
    #[must_use]
    pub fn columns_mut(&mut self, cols: std::ops::Range<usize>) -> ColumnsMut<'_> {
        let [x, y, z] = &mut self.x;
        let [vx, vy, vz] = &mut self.v;
        let c = cols;
        (
            [&mut x[c.clone()], &mut y[c.clone()], &mut z[c.clone()]],
            [&mut vx[c.clone()], &mut vy[c.clone()], &mut vz[c]],
        )
    }
}

/// Some columns of a [`StateRow`], per axis: `([x; 3], [v; 3])`.
pub type Columns<'a> = ([&'a [f64]; 3], [&'a [f64]; 3]);

/// Some columns of a [`StateRow`], per axis, to change: `([x; 3], [v; 3])`.
pub type ColumnsMut<'a> = ([&'a mut [f64]; 3], [&'a mut [f64]; 3]);

/// A stepping method the stencil engine can run: per-spring vector terms, summed per
/// particle, then a per-particle update. Every method must reproduce its simple path's
/// operations (see the module docs).
pub trait RowMethod: Sync {
    /// Whether [`RowMethod::adjust_row`] leaves the rows as they are (a copy of the state),
    /// so that [`StencilRunner::steps_within`] can check the state in the ring, as it is
    /// loaded. For a method that changes them (the averaged assembly's external step), each
    /// row is copied first, as it is, into a small ring of its own that the check reads.
    const RING_HOLDS_STATE: bool = true;

    /// Vector terms each spring writes (each one three rows, x, y and z).
    const CHANNELS: usize;
    /// Whether a spring writes each vector term as a scalar and the spring's direction once,
    /// `[s₀, s₁, …, u_x, u_y, u_z]` ([`RowMethod::CHANNELS`] scalars, then `u`), instead of
    /// every `s_k u` per axis: the gather then forms `s_k · u` itself (the same product, so the
    /// same bits), and the spring stage stores `CHANNELS + 3` rows instead of `3 · CHANNELS`.
    /// Every term of such a method must be a scalar times the spring's `u`.
    const SCALED_TERMS: bool = false;
    /// Rows a spring writes per direction: `CHANNELS + 3` with [`RowMethod::SCALED_TERMS`],
    /// `3 · CHANNELS` without.
    const TERM_ROWS: usize = if Self::SCALED_TERMS { Self::CHANNELS + 3 } else { 3 * Self::CHANNELS };
    /// The first channel a spring's end sums (with a minus sign); a particle at the spring's
    /// start sums channels `0..SUMS` (with a plus sign). 0 when the end's terms are the
    /// negated start's.
    const END_CHANNEL: usize;
    /// Vector sums per particle.
    const SUMS: usize;

    /// Stage 1, after the engine has copied particles `first..first + n` of the state (a row, or
    /// the rows of a block stepped whole) into columns `0..n` of `row`: what the method
    /// changes in them before its springs are computed (default: nothing; see
    /// [`RowMethod::RING_HOLDS_STATE`]). `system` gives everything else (masses, pins,
    /// forces); its own positions and velocities are not to be read.
    #[inline(always)]
    fn adjust_row(&self, _system: &System, _dt: f64, _first: usize, _row: ColumnsMut<'_>) {}

    /// Stage 2: the terms of the springs on `direction` from `a[c]` to `b[c]`, into `out`:
    /// [`RowMethod::TERM_ROWS`] rows (channel-major then axis, or the scalars and then `u` with
    /// [`RowMethod::SCALED_TERMS`]), each as long as `a`; with `longest`,
    /// also the largest `|x_a − x_b|²` (both through [`spring_terms`]).
    #[allow(clippy::too_many_arguments)]
    fn spring_row(
        &self,
        direction: usize,
        a: &StateRow,
        b: &StateRow,
        a_cols: std::ops::Range<usize>,
        b_first: usize,
        out: &mut [&mut [f64]],
        longest: Option<&mut f64>,
    );

    /// Stage 2 on a CPU with AVX-512F: [`RowMethod::spring_row`]'s terms written with
    /// intrinsics (see `src/stepper/spring_rows_avx512.rs`). Returns false, having done nothing,
    /// where the method has no such form (the default) or the row is too short; the engine
    /// then calls [`RowMethod::spring_row`].
    ///
    /// # Safety
    /// The CPU must have AVX-512F.
    #[cfg(target_arch = "x86_64")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn spring_row_avx512(
        &self,
        _direction: usize,
        _a: &StateRow,
        _b: &StateRow,
        _a_cols: std::ops::Range<usize>,
        _b_first: usize,
        _out: &mut [&mut [f64]],
        _longest: Option<&mut f64>,
    ) -> bool {
        false
    }

    /// Stage 4: the next state of particles `first..first + next_x.len()` (a row, or the rows
    /// of a block stepped whole) from their state (as [`RowMethod::adjust_row`] left it) and
    /// their sums (`sums() × 3` rows, sum-major then axis), all from column 0.
    #[allow(clippy::too_many_arguments)]
    fn update_row(
        &self,
        system: &System,
        dt: f64,
        first: usize,
        state: Columns<'_>,
        sums: &[Vec<f64>],
        next_x: &mut [DVec3],
        next_v: &mut [DVec3],
    );

    /// Stage 4 of a block stepped whole that keeps its state between the steps of a frame:
    /// [`RowMethod::update_row`], with the next state also written over `state` as the next
    /// step's load would leave it (after [`RowMethod::adjust_row`]), where that step's springs
    /// read it instead of loading it again. The default writes it back from `next_x` and
    /// `next_v` and adjusts it; a method may override it to store it from its update's
    /// registers, in the same pass.
    #[allow(clippy::too_many_arguments)]
    fn update_row_kept(
        &self,
        system: &System,
        dt: f64,
        first: usize,
        state: ColumnsMut<'_>,
        sums: &[Vec<f64>],
        next_x: &mut [DVec3],
        next_v: &mut [DVec3],
    ) {
        let ([x, y, z], [vx, vy, vz]) = state;
        self.update_row(system, dt, first, ([&*x, &*y, &*z], [&*vx, &*vy, &*vz]), sums, next_x, next_v);
        for (c, (p, v)) in next_x.iter().zip(next_v.iter()).enumerate() {
            (x[c], y[c], z[c]) = (p.x, p.y, p.z);
            (vx[c], vy[c], vz[c]) = (v.x, v.y, v.z);
        }
        self.adjust_row(system, dt, first, ([x, y, z], [vx, vy, vz]));
    }
}

/// Columns per chunk of [`spring_terms`]: two AVX-512 or four AVX2 registers.
pub const CHUNK: usize = 8;

/// Stage 2 for any method: `term(x_a, x_b, v_a, v_b)` of every spring `a[c] → b[b_first + c]`
/// (`c` in `a_cols`), component `k` into `out[k]`; with `longest`, also raises it to the
/// largest `|x_a − x_b|²` of the springs (for the stretch check of
/// [`StencilRunner::steps_within`]: the compiler shares `x_a − x_b` and its square with a
/// term that computes them, so the check costs a maximum per spring).
///
/// The columns run in chunks of [`CHUNK`] through fixed-size arrays, so the compiler knows
/// that nothing aliases and vectorises the chunk whatever the number of terms; a row shorter
/// than a chunk runs one by one. Both evaluate `term`, so they give the same bits.
#[inline(always)]
pub fn spring_terms<const K: usize>(
    a: &StateRow,
    b: &StateRow,
    a_cols: std::ops::Range<usize>,
    b_first: usize,
    out: &mut [&mut [f64]],
    longest: Option<&mut f64>,
    term: impl Fn(DVec3, DVec3, DVec3, DVec3) -> [f64; K],
) {
    match longest {
        Some(longest) => spring_terms_into::<K, true>(a, b, a_cols, b_first, out, longest, term),
        None => spring_terms_into::<K, false>(a, b, a_cols, b_first, out, &mut 0.0, term),
    }
}

/// [`spring_terms`], with the largest square length kept in `longest` when `LONGEST`.
#[inline(always)]
fn spring_terms_into<const K: usize, const LONGEST: bool>(
    a: &StateRow,
    b: &StateRow,
    a_cols: std::ops::Range<usize>,
    b_first: usize,
    out: &mut [&mut [f64]],
    longest: &mut f64,
    term: impl Fn(DVec3, DVec3, DVec3, DVec3) -> [f64; K],
) {
    let n = a_cols.len();
    let (xa, va) = a.columns(a_cols);
    let (xb, vb) = b.columns(b_first..b_first + n);
    let full = n - n % CHUNK;
    let lanes = |s: &[f64], c0: usize| -> [f64; CHUNK] { s[c0..c0 + CHUNK].try_into().expect("a full chunk") };
    // A NaN length is skipped; its particle fails its own check.
    let max = |m: f64, d2: f64| if d2 > m { d2 } else { m };
    let mut longest_lanes = [*longest; CHUNK];
    // The last chunk ends at `n`, overlapping the one before it: its first columns are
    // computed twice, to the same bits (a term is a pure function of its inputs), and no
    // column runs the slow one-by-one path unless the row is shorter than a chunk.
    let last = if n >= CHUNK && n > full { Some(n - CHUNK) } else { None };
    for c0 in (0..full).step_by(CHUNK).chain(last) {
        let (xa, va) = (xa.map(|s| lanes(s, c0)), va.map(|s| lanes(s, c0)));
        let (xb, vb) = (xb.map(|s| lanes(s, c0)), vb.map(|s| lanes(s, c0)));
        let mut terms = [[0.0; CHUNK]; K];
        for l in 0..CHUNK {
            let at = |s: &[[f64; CHUNK]; 3]| DVec3::new(s[0][l], s[1][l], s[2][l]);
            let (pa, pb) = (at(&xa), at(&xb));
            let t = term(pa, pb, at(&va), at(&vb));
            for k in 0..K {
                terms[k][l] = t[k];
            }
            if LONGEST {
                longest_lanes[l] = max(longest_lanes[l], (pa - pb).length_squared());
            }
        }
        for k in 0..K {
            out[k][c0..c0 + CHUNK].copy_from_slice(&terms[k]);
        }
    }
    let rest = if last.is_some() { n..n } else { full..n };
    for c in rest {
        let at = |s: [&[f64]; 3]| DVec3::new(s[0][c], s[1][c], s[2][c]);
        let (pa, pb) = (at(xa), at(xb));
        let t = term(pa, pb, at(va), at(vb));
        for k in 0..K {
            out[k][c] = t[k];
        }
        if LONGEST {
            longest_lanes[0] = max(longest_lanes[0], (pa - pb).length_squared());
        }
    }
    if LONGEST {
        *longest = longest_lanes.into_iter().fold(*longest, max);
    }
}

/// `f64`s in a cache line.
const LINE: usize = 8;

/// Most vector terms a spring may write.
pub const MAX_CHANNELS: usize = 4;

/// Scratch of one block of rows: the state ring, the spring ring and one row of sums.
///
/// Every step rewrites what it reads, and the padding must stay zero; where the spring rows
/// start depends on the buffer's address (see `ring_offset`), so a clone is a fresh scratch
/// of the same shape, not a copy of the buffer.
#[derive(Debug, Default)]
pub struct BlockScratch {
    state: [StateRow; RING],
    /// The spring ring, `[slot][term row][LINE + column]`, padded with zeros (see [`padded`]); the
    /// slot of each direction's row is `ring_slots`'.
    springs: Vec<f64>,
    /// `[direction][r % SLOT_PERIOD]`: the ring slot of the springs of row `r` (see
    /// [`ring_offset`] and [`ring_slot_table`]). Full, `[r % RING][direction]`, or compact
    /// ([`BlockScratch::set_compact_ring`]).
    ring_slots: Vec<[usize; SLOT_PERIOD]>,
    /// `[sum][axis][column]`.
    sums: Vec<Vec<f64>>,
    /// A row of zeros: the spring row of an entry that lies outside the grid.
    zeros: Vec<f64>,
    /// Rows a spring writes per direction ([`RowMethod::TERM_ROWS`]).
    term_rows: usize,
    width: usize,
    /// Whether the next state is written through `out_x`, `out_v` and streamed to memory.
    stream: bool,
    /// A row of the next state, before it is streamed.
    out_x: Vec<DVec3>,
    out_v: Vec<DVec3>,
    /// Whether each stage is timed ([`StencilRunner::time_stages`]), and its times so far.
    timing: bool,
    stage_ns: [u64; STAGES],
    /// The state rows as they are, for checking a method whose load changes them (empty for
    /// the others, see [`RowMethod::RING_HOLDS_STATE`]).
    unchanged: Vec<StateRow>,
    /// The scratch of the block stepped whole, where it fits [`WHOLE_BLOCK_MAX_BYTES`].
    whole: Option<WholeBlock>,
}

/// The scratch of a block stepped whole ([`step_whole_block`]), for up to `rows` rows.
///
/// Rows are unpadded and follow each other, so that a direction's springs over all the rows
/// are one long row: spring `(r, c) → (r + dr, c + dc)` is `i → i + dr·w + dc` for `i = r·w + c`.
/// The long row also computes springs between the end of a row and the start of the next that
/// do not exist; [`spring_block`] sets their terms to zero, as a ring row's padding is.
#[derive(Debug)]
struct WholeBlock {
    rows: usize,
    /// Rows a spring writes per direction ([`RowMethod::TERM_ROWS`]).
    term_rows: usize,
    /// The state of rows `halo..` (up to `rows + 2 · MAX_ROW_OFFSET` of them): particle
    /// `(r, c)` at column `(r − halo)·w + c`.
    state: StateRow,
    /// `[direction][term row]` planes of `plane` values, from the buffer's first cache
    /// line: `front` zeros (the two rows above the grid, for the first block), then the spring
    /// rows from `halo` on, like the state.
    springs: Vec<f64>,
    plane: usize,
    front: usize,
    /// `[sum][axis]` rows of the block's particles.
    sums: Vec<Vec<f64>>,
    /// Zeros as long as a sum row: an entry of the stencil's order that a group lacks.
    zeros: Vec<f64>,
    /// Whether the update writes the next state of the block's own rows back into `state`
    /// too, as the next step of the same frame loads it ([`RowMethod::update_row_kept`]): set
    /// for [`StencilRunner::steps_within`], where more steps follow, not for
    /// [`StencilRunner::step`].
    keep: bool,
    /// Whether `state`'s own rows hold the state the next step reads, written back by the
    /// step before: that step loads only the halo rows, its neighbours' (the same values as
    /// a full load: the same bits).
    kept: bool,
}

impl WholeBlock {
    /// The scratch for blocks of `rows` rows, where a block is stepped whole: it fits
    /// [`WHOLE_BLOCK_MAX_BYTES`], and its rows are short ([`WHOLE_BLOCK_SHORT_ROW`]), or their
    /// ring would not fit in the L1 cache, or its scratch fits [`WHOLE_BLOCK_KEPT_MAX_BYTES`]
    /// (a block stepped whole keeps its state between the steps of a frame).
    fn for_block(stencil: &GridStencil, term_rows: usize, sums: usize, rows: usize) -> Option<Self> {
        let w = stencil.width;
        let shape = WholeShape::of(stencil, term_rows, rows);
        let values = shape.springs + 6 * shape.state + (sums * 3 + 1) * rows * w;
        let ring = RING * shape.planes * padded(w);
        let size = std::mem::size_of::<f64>();
        let bytes = values * size;
        let kept = bytes <= WHOLE_BLOCK_KEPT_MAX_BYTES;
        (bytes <= WHOLE_BLOCK_MAX_BYTES && (w <= WHOLE_BLOCK_SHORT_ROW || ring * size > L1_BYTES || kept))
            .then(|| WholeBlock::new(stencil, term_rows, sums, rows))
    }

    /// The scratch for blocks of `rows` rows, whatever its size.
    fn new(stencil: &GridStencil, term_rows: usize, sums: usize, rows: usize) -> Self {
        let w = stencil.width;
        let shape = WholeShape::of(stencil, term_rows, rows);
        WholeBlock {
            rows,
            term_rows,
            state: StateRow::new(shape.state),
            springs: vec![0.0; shape.springs],
            plane: shape.plane,
            front: shape.front,
            sums: vec![vec![0.0; rows * w]; sums * 3],
            zeros: vec![0.0; rows * w],
            keep: false,
            kept: false,
        }
    }

    /// Offset in `springs` of the plane of `direction`'s term row `row`.
    fn plane_at(&self, direction: usize, row: usize) -> usize {
        let aligned = self.springs.as_ptr().align_offset(LINE * std::mem::size_of::<f64>());
        aligned + (direction * self.term_rows + row) * self.plane
    }

    /// The `n` values an entry of the gather reads from `direction`'s term row `row`, on rows
    /// `w` wide: from local row `local` (the first row the gather sums, counted from the halo)
    /// moved up by `dr` rows and left by `dc` columns for a spring's end. The first block's
    /// rows above the grid are the zeros in front of each plane (at least two rows and two
    /// columns of them).
    fn entry_row(
        &self,
        direction: usize,
        row: usize,
        w: usize,
        local: usize,
        (dr, dc): (usize, isize),
        n: usize,
    ) -> &[f64] {
        let at = (self.plane_at(direction, row) + self.front + local * w).wrapping_sub(dr * w).wrapping_add_signed(-dc);
        &self.springs[at..][..n]
    }
}

/// The lengths of a [`WholeBlock`]'s buffers (counted before any is allocated).
struct WholeShape {
    front: usize,
    plane: usize,
    planes: usize,
    /// Values in the spring planes, with a cache line of slack to align them.
    springs: usize,
    /// Columns of the state.
    state: usize,
}

impl WholeShape {
    fn of(stencil: &GridStencil, term_rows: usize, rows: usize) -> Self {
        let w = stencil.width;
        let front = (MAX_ROW_OFFSET * w + LINE).next_multiple_of(LINE);
        let plane = (front + (rows + MAX_ROW_OFFSET) * w + LINE).next_multiple_of(LINE);
        let planes = stencil.directions.len() * term_rows;
        WholeShape { front, plane, planes, springs: planes * plane + LINE, state: (rows + 2 * MAX_ROW_OFFSET) * w }
    }
}

impl Clone for WholeBlock {
    /// A fresh scratch of the same shape (see [`BlockScratch`]).
    fn clone(&self) -> Self {
        WholeBlock {
            rows: self.rows,
            term_rows: self.term_rows,
            state: StateRow::new(self.state.x[0].len()),
            springs: vec![0.0; self.springs.len()],
            plane: self.plane,
            front: self.front,
            sums: vec![vec![0.0; self.zeros.len()]; self.sums.len()],
            zeros: self.zeros.clone(),
            keep: false,
            kept: false,
        }
    }
}

impl Clone for BlockScratch {
    fn clone(&self) -> Self {
        let w = self.width;
        BlockScratch {
            state: std::array::from_fn(|_| StateRow::new(w)),
            springs: vec![0.0; self.springs.len()],
            ring_slots: self.ring_slots.clone(),
            sums: vec![vec![0.0; w]; self.sums.len()],
            zeros: vec![0.0; w],
            term_rows: self.term_rows,
            width: w,
            stream: self.stream,
            timing: self.timing,
            stage_ns: [0; STAGES],
            unchanged: self.unchanged.iter().map(|_| StateRow::new(w)).collect(),
            whole: self.whole.clone(),
            out_x: vec![DVec3::ZERO; w],
            out_v: vec![DVec3::ZERO; w],
        }
    }
}

impl BlockScratch {
    /// The scratch of a block of `rows` rows.
    fn new(stencil: &GridStencil, term_rows: usize, sums: usize, unchanged_rows: bool, rows: usize) -> Self {
        let w = stencil.width;
        let state_bytes = 2 * stencil.width * stencil.height * std::mem::size_of::<[DVec3; 2]>();
        let stream = state_bytes >= STREAM_MIN_BYTES;
        let ring_slots = ring_slot_table(stencil, false);
        BlockScratch {
            whole: if stream { None } else { WholeBlock::for_block(stencil, term_rows, sums, rows) },
            stream,
            out_x: vec![DVec3::ZERO; w],
            out_v: vec![DVec3::ZERO; w],
            state: [StateRow::new(w), StateRow::new(w), StateRow::new(w)],
            springs: vec![0.0; ring_len(&ring_slots, term_rows, w)],
            ring_slots,
            sums: vec![vec![0.0; w]; sums * 3],
            zeros: vec![0.0; w],
            term_rows,
            width: w,
            timing: false,
            stage_ns: [0; STAGES],
            unchanged: if unchanged_rows { (0..RING).map(|_| StateRow::new(w)).collect() } else { Vec::new() },
        }
    }

    /// Offset of a padded spring row.
    fn at(&self, stencil: &GridStencil, r: usize, direction: usize, row: usize) -> usize {
        ring_offset(&self.springs, stencil, self.term_rows, &self.ring_slots, r, direction, row)
    }

    /// Reshapes the spring ring: compact or not.
    ///
    /// A compact ring keeps, per direction `dr` rows down, the springs of its last `dr + 1`
    /// rows (the gather of row `r` reads rows `r − dr` and `r`): 11 slots a full cloth instead
    /// of `RING` = 3 for every direction (18). [`step_pair_block`]'s two sweeps use it, so that
    /// both rings stay in the L2 cache (measured at 1024², one thread: the learnt steps 7–8 %
    /// faster). Smaller grids keep the full ring: there the compact one measured within ±3 % of
    /// it (64²–512², one and two threads).
    fn set_compact_ring(&mut self, stencil: &GridStencil, on: bool) {
        self.ring_slots = ring_slot_table(stencil, on);
        self.springs = vec![0.0; ring_len(&self.ring_slots, self.term_rows, self.width)];
    }
}

/// Offset in the spring ring `springs` of the padded term row `row` of `direction` in `slot`
/// (of `term_rows` a direction): the first cache line of the buffer, then whole rows.
#[inline(always)]
fn ring_offset(
    springs: &[f64],
    stencil: &GridStencil,
    term_rows: usize,
    slots: &[[usize; SLOT_PERIOD]],
    r: usize,
    direction: usize,
    row: usize,
) -> usize {
    let aligned = springs.as_ptr().align_offset(LINE * std::mem::size_of::<f64>());
    aligned + (slots[direction][r % SLOT_PERIOD] * term_rows + row) * padded(stencil.width)
}

/// Most adjacency entries of a stencil: two per direction, of at most 12 (`dr = 0`: `dc` = 1,
/// 2; `dr` = 1, 2: `dc` = −2..=2).
const MAX_ENTRIES: usize = 24;

/// The length of a spring ring with these slots: one cache line of slack, so that every row
/// can start on a line (see [`ring_offset`]), then `term_rows` padded rows a slot.
fn ring_len(slots: &[[usize; SLOT_PERIOD]], term_rows: usize, width: usize) -> usize {
    let count = slots.iter().flatten().max().map_or(0, |&slot| slot + 1);
    count * term_rows * padded(width) + LINE
}

/// A period of every ring's slots: `RING` and each compact ring's `dr + 1` divide it. A
/// constant, so that `r % SLOT_PERIOD` compiles to a multiplication: the gather looks up 60
/// slots a row, and a branch on the ring's shape there made the step 5 % slower at 64².
const SLOT_PERIOD: usize = 6;

/// The ring slot of each direction's springs of row `r`, at `[direction][r % SLOT_PERIOD]`:
/// `[slot][direction]` in order, or with `compact`, each direction's `dr + 1` slots in turn.
fn ring_slot_table(stencil: &GridStencil, compact: bool) -> Vec<[usize; SLOT_PERIOD]> {
    let dirs = &stencil.directions;
    let mut first = 0;
    dirs.iter()
        .enumerate()
        .map(|(d, dir)| {
            let slots = std::array::from_fn(|r| match compact {
                true => first + r % (dir.dr + 1),
                false => (r % RING) * dirs.len() + d,
            });
            first += dir.dr + 1;
            slots
        })
        .collect()
}

/// Length of a padded spring row: a front pad of [`LINE`] zeros, the row, at least
/// [`MAX_COL_OFFSET`] zeros, rounded up to whole cache lines, so that column 0 of every row
/// starts a cache line and a vector load of unshifted columns never splits across two.
fn padded(width: usize) -> usize {
    (LINE + width + MAX_COL_OFFSET).next_multiple_of(LINE)
}

/// The stages of [`step_block`] that [`StageTimes`] times, in its order.
const STAGES: usize = 6;
const LOAD: usize = 0;
const SPRINGS: usize = 1;
const GATHER: usize = 2;
const UPDATE: usize = 3;
const CHECK: usize = 4;
const WAIT: usize = 5;

/// Time spent in each stage of the stencil's steps since [`StencilRunner::time_stages`]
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
    fn from_ns(ns: [u64; STAGES]) -> Self {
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

/// Laps of the stages of one [`step_block`], when timed.
struct StageClock {
    last: Option<std::time::Instant>,
    ns: [u64; STAGES],
}

impl StageClock {
    fn start(on: bool) -> Self {
        StageClock { last: on.then(std::time::Instant::now), ns: [0; STAGES] }
    }

    /// Charges the time since the previous lap to `stage`.
    #[inline(always)]
    fn lap(&mut self, stage: usize) {
        if let Some(last) = self.last {
            let now = std::time::Instant::now();
            self.ns[stage] += (now - last).as_nanos() as u64;
            self.last = Some(now);
        }
    }

    /// Adds the laps to `total` (nothing when untimed: no store to the block's scratch, which
    /// may share a cache line with the next block's).
    fn add_to(&self, total: &mut [u64; STAGES]) {
        if self.last.is_none() {
            return;
        }
        for (t, ns) in total.iter_mut().zip(self.ns) {
            *t += ns;
        }
    }
}

/// A grid stencil with everything a stepper needs to run it: the row blocks, their scratch
/// and the next-state buffers. Owned by a stepper; `step` does not allocate.
#[derive(Debug, Clone, Default)]
pub struct StencilRunner {
    stencil: GridStencil,
    springs: usize,
    block_rows: usize,
    blocks: Vec<BlockScratch>,
    /// Each block's lead sweep, where [`StencilRunner::steps`] steps two at a time
    /// ([`step_pair_block`]; a grid that streams its state); empty otherwise.
    pairs: Vec<PairScratch>,
    /// Each block's progress, where the blocks hand off instead of meeting at a barrier.
    progress: Vec<BlockProgress>,
    /// Largest block that hands off ([`HAND_OFF_MAX_BLOCK_PARTICLES`]).
    hand_off_max_particles: usize,
    next_position: Vec<DVec3>,
    next_velocity: Vec<DVec3>,
}

impl StencilRunner {
    /// Prepares `stencil` (of `system`) for the channel counts of the methods `K`, in blocks
    /// for the current rayon pool.
    #[must_use]
    pub fn new<K: RowMethod>(system: &System, stencil: GridStencil) -> Self {
        let (term_rows, sums) = (K::TERM_ROWS, K::SUMS);
        assert!(K::CHANNELS <= MAX_CHANNELS && term_rows <= 3 * MAX_CHANNELS, "at most {MAX_CHANNELS} channels");
        assert!(!K::SCALED_TERMS || K::SUMS == 2, "scaled terms are gathered into two sums");
        assert!(stencil.order.len() <= MAX_ENTRIES, "at most {MAX_ENTRIES} adjacency entries");
        let (rows, count) = blocks(stencil.width, stencil.height, rayon::current_num_threads());
        let mut block = BlockScratch::new(&stencil, term_rows, sums, !K::RING_HOLDS_STATE, rows);
        let mut pairs = Vec::new();
        if block.stream {
            block.set_compact_ring(&stencil, true);
            pairs = vec![PairScratch::new(&stencil, term_rows, sums, !K::RING_HOLDS_STATE, rows); count];
        }
        StencilRunner {
            blocks: vec![block; count],
            pairs,
            progress: vec![BlockProgress::default(); count],
            hand_off_max_particles: HAND_OFF_MAX_BLOCK_PARTICLES,
            block_rows: rows,
            springs: system.springs.len(),
            next_position: vec![DVec3::ZERO; system.len()],
            next_velocity: vec![DVec3::ZERO; system.len()],
            stencil,
        }
    }

    /// Streams the next state to memory or not, whatever the grid's size (tests: the streamed
    /// path on a small grid).
    #[cfg(test)]
    pub(crate) fn set_streaming(&mut self, on: bool) {
        for block in &mut self.blocks {
            block.stream = on;
        }
    }

    /// Steps two steps at a time in [`StencilRunner::steps`], or one, whatever the grid's size
    /// (tests: both give the same bits).
    #[cfg(test)]
    pub(crate) fn set_pairs(&mut self, on: bool) {
        let (stencil, rows) = (&self.stencil, self.block_rows);
        let count = if on { self.blocks.len() } else { 0 };
        for block in &mut self.blocks {
            block.set_compact_ring(stencil, on);
        }
        self.pairs = self.blocks[..count]
            .iter()
            .map(|b| {
                let mut pair = PairScratch::new(stencil, b.term_rows, b.sums.len() / 3, !b.unchanged.is_empty(), rows);
                pair.lead.timing = b.timing;
                pair
            })
            .collect();
    }

    /// Steps every block whole, whatever its size, or every block row by row (tests: both
    /// give the same bits).
    #[cfg(test)]
    pub(crate) fn set_whole_blocks(&mut self, on: bool) {
        let (stencil, rows) = (&self.stencil, self.block_rows);
        for block in &mut self.blocks {
            let (term_rows, sums) = (block.term_rows, block.sums.len() / 3);
            block.whole = on.then(|| WholeBlock::new(stencil, term_rows, sums, rows));
        }
    }

    /// Lets blocks stepped whole hand off in [`StencilRunner::steps_within`] instead of meeting at
    /// a barrier, whatever their size, or never (tests: both give the same bits).
    #[cfg(test)]
    pub(crate) fn set_hand_off(&mut self, on: bool) {
        self.hand_off_max_particles = if on { usize::MAX } else { 0 };
    }

    /// Whether [`StencilRunner::steps_within`]'s blocks hand off instead of meeting at a barrier:
    /// several blocks, stepped whole one step at a time, of at most
    /// [`HAND_OFF_MAX_BLOCK_PARTICLES`].
    fn hands_off(&self) -> bool {
        self.pairs.is_empty()
            && self.blocks.len() > 1
            && self.block_rows * self.stencil.width <= self.hand_off_max_particles
            && self.blocks.iter().all(|b| b.whole.is_some())
    }

    /// Whether the blocks are stepped whole ([`WHOLE_BLOCK_MAX_BYTES`]).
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
        if self.blocks.len() == 1 || rows * stencil.width < MIN_PARALLEL_STEP_PARTICLES {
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
}

impl StencilRunner {
    /// `n` steps of `method`, the same bits as `n` calls of [`StencilRunner::step`], each
    /// new state checked against `bounds` when given: [`Stepper::steps_within`]'s contract
    /// (`Some(k)`: step `k` broke the bounds, and the system holds its state).
    ///
    /// With more than one block, block `b` runs on thread `b` of the rayon pool for all `n`
    /// steps (one `rayon::broadcast`): step `k` reads one state buffer and writes the other,
    /// and the threads meet at a spinning barrier before the next step reads what this one
    /// wrote. A rayon job per block and step would wake a sleeping worker at every step, which
    /// on a virtual machine costs as much as a small grid's step; threads that spin between
    /// steps are ready at once.
    ///
    /// Small blocks stepped whole ([`HAND_OFF_MAX_BLOCK_PARTICLES`]) meet at no barrier: each
    /// step writes the block's border rows first (the [`MAX_ROW_OFFSET`] rows a neighbour reads),
    /// hands them off, and then writes its other rows, while a neighbour may already start its
    /// next step; a block waits only for its neighbours to hand off the state it reads (which
    /// also means they have read the buffer it writes). A step's jitter on one core is then
    /// absorbed instead of making the other wait at every step. With bounds, every block also
    /// waits for all of them to have judged state `k − 1` before step `k` writes over it.
    ///
    /// The check needs no barrier of its own. In step `k` each thread checks its rows of the
    /// state the step reads (state `k`, which step `k − 1` wrote), as it loads them. The step
    /// writes the other buffer, so state `k` is still intact at the barrier that ends step `k`,
    /// where every thread sees whether any of them found a break, and all stop together. The
    /// state of the last step is checked after it, in a pass of its own.
    ///
    /// On a grid that streams its state ([`STREAM_MIN_BYTES`]), the steps run in pairs, one
    /// barrier a pair (`step_pair_block`; a last odd step alone): each pair reads state `k`'s
    /// buffer and writes state `k + 2` into the other. The lead sweep checks state `k` as above,
    /// the trail sweep state `k + 1` as it loads it; where state `k + 1` broke the bounds, every
    /// thread steps step `k` again, alone, into the other buffer, the one the caller gets.
    ///
    /// [`Stepper::steps_within`]: super::Stepper::steps_within
    #[must_use]
    #[allow(clippy::too_many_arguments)]
    pub fn steps_within<K: RowMethod>(
        &mut self,
        isa: Isa,
        method: &K,
        system: &mut System,
        dt: f64,
        n: usize,
        bounds: Option<&StateBounds>,
    ) -> Option<usize> {
        let count = self.blocks.len();
        if n == 0 {
            return None;
        }
        if count > rayon::current_num_threads() {
            // Prepared for a larger pool than this one: step by step.
            let wide = Wide::detect(isa);
            for k in 0..n {
                self.step(isa, method, system, dt);
                let all_rows = 0..self.stencil.height;
                if bounds.is_some_and(|b| !wide.rows_within(&self.stencil, b, State::of(system), 0, all_rows)) {
                    return Some(k);
                }
            }
            return None;
        }
        self.keep_whole_states(true);
        // The two state buffers, out of the system while the threads run: they read its
        // masses, pins and forces, never its positions and velocities.
        let mut buffers = [
            (std::mem::take(&mut system.particles.position), std::mem::take(&mut system.particles.velocity)),
            (std::mem::take(&mut self.next_position), std::mem::take(&mut self.next_velocity)),
        ];
        // The first step whose state broke the bounds (`usize::MAX`: none yet).
        let broken = AtomicUsize::new(usize::MAX);
        let pairs = !self.pairs.is_empty();
        let hand_off = self.hands_off();
        for p in &mut self.progress {
            *p = BlockProgress::default();
        }
        let progress = &self.progress[..];
        // A panic (a bug: the barrier passes it to every thread) still puts the buffers back.
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let shared = SharedBuffers::new(&mut buffers, &mut self.blocks, &mut self.pairs);
            let (stencil, rows, sys) = (&self.stencil, self.block_rows, &*system);
            let wide = Wide::detect(isa);
            let barrier = SpinBarrier::new(count);
            let own_rows = |b: usize| b * rows..((b + 1) * rows).min(stencil.height);
            // The verdict `within` on state `k`.
            let judge = |k: usize, within: bool| {
                if !within && k > 0 {
                    // State `k` is step `k − 1`'s; the state before the first step is the
                    // caller's, and not judged.
                    broken.fetch_min(k - 1, Relaxed);
                }
            };
            // Block `b`'s verdict on the last state, `n`, in a pass of its own.
            let last_within = |b: usize, scratch: &mut BlockScratch| {
                let Some(bounds) = bounds else { return true };
                let mut clock = StageClock::start(scratch.timing);
                let own = own_rows(b);
                // The block's rows and the rows below that its springs reach.
                let seen = own.start..(own.end + MAX_ROW_OFFSET).min(stencil.height);
                // SAFETY: every thread has written its rows of state `n` (the barrier of the last
                // step, or the neighbours' hand-off of the rows below), and no thread writes them
                // again.
                let state = unsafe { shared.rows(buffer_of(n, pairs), seen.clone(), stencil.width) };
                let within = wide.rows_within(stencil, bounds, state, seen.start, own);
                clock.lap(CHECK);
                clock.add_to(&mut scratch.stage_ns);
                within
            };
            let run_block = |b: usize| {
                // A thread that panics releases the others instead of leaving them spinning.
                let _guard = barrier.poison_on_unwind();
                // SAFETY: thread `b` alone takes block `b`.
                let scratch = unsafe { shared.scratch(b) };
                let mut k = 0;
                while k < n {
                    let read = buffer_of(k, pairs);
                    // SAFETY: in step `k` (or steps `k` and `k + 1`) every thread reads state
                    // `k`'s buffer and writes only its own rows of the other; the barrier ends
                    // the step for all of them.
                    let (state, x, v) = unsafe { shared.step(read, b, rows * stencil.width) };
                    if pairs && k + 1 < n {
                        // SAFETY: thread `b` alone takes block `b`.
                        let pair = unsafe { shared.pair(b) };
                        let (fused, fused_next) = step_pair_block(
                            isa,
                            stencil,
                            method,
                            sys,
                            state,
                            dt,
                            b * rows,
                            x,
                            v,
                            scratch,
                            pair,
                            bounds,
                        );
                        judge(k, fused);
                        if !fused_next {
                            broken.fetch_min(k, Relaxed);
                        }
                        wait_timed(scratch, count > 1, || barrier.wait());
                        let first_broken = broken.load(Relaxed);
                        if first_broken == k {
                            // State `k + 1` broke the bounds, and was only handed on between the
                            // sweeps: step `k` again, alone, into its buffer.
                            // SAFETY: as above; every thread does this and nothing else.
                            let (state, x, v) = unsafe { shared.step(read, b, rows * stencil.width) };
                            let _ = step_block(isa, stencil, method, sys, state, dt, b * rows, x, v, scratch, None);
                        }
                        if first_broken <= k {
                            return;
                        }
                        k += 2;
                    } else {
                        let fused = step_block(isa, stencil, method, sys, state, dt, b * rows, x, v, scratch, bounds);
                        judge(k, fused);
                        wait_timed(scratch, count > 1, || barrier.wait());
                        // Every thread judged state `k` before this barrier, so all threads
                        // agree; a break in a later state (a thread ahead) waits for the next
                        // barrier.
                        if broken.load(Relaxed) < k {
                            return;
                        }
                        k += 1;
                    }
                }
                judge(n, last_within(b, scratch));
            };
            // Block `b`'s steps where every block is stepped whole: each step hands its border
            // rows to the neighbours as soon as they are written, before the block's other rows,
            // and a block waits for its neighbours only, not at a barrier. A block one step
            // ahead overwrites the buffer its neighbours read, in the rows they no longer need.
            let run_block_handing_off = |b: usize| {
                use std::sync::atomic::Ordering::{Acquire, Release};
                let _guard = barrier.poison_on_unwind();
                // SAFETY: thread `b` alone takes block `b`.
                let scratch = unsafe { shared.scratch(b) };
                let w = stencil.width;
                let own = own_rows(b);
                let [top, bottom, rest] = border_first(own.clone(), b, count);
                let reads = rows_read(stencil, own.clone());
                let neighbours = [b.checked_sub(1), (b + 1 < count).then_some(b + 1)];
                // The neighbours hold their border rows of state `s`: they wrote them, and
                // loaded state `s − 1`, whose rows of this block the next step overwrites.
                let hold = |s: usize| neighbours.iter().flatten().all(|&n| progress[n].handed_off.load(Acquire) >= s);
                for k in 0..n {
                    wait_timed(scratch, true, || barrier.spin_until(|| hold(k)));
                    if bounds.is_some() && k > 0 {
                        // Every block has judged state `k − 1`: all stop together after the
                        // step whose state broke the bounds, before a step writes over it.
                        wait_timed(scratch, true, || {
                            barrier.spin_until(|| progress.iter().all(|p| p.judged.load(Acquire) >= k));
                        });
                        if broken.load(Relaxed) < k - 1 {
                            return;
                        }
                    }
                    let (read, write) = (k % 2, 1 - k % 2);
                    let within = {
                        // SAFETY: the rows read are this block's and the neighbours' border rows
                        // of state `k`, which they handed off (waited for above) and which no
                        // thread writes before this block hands off its own (the neighbours wait
                        // for that); nor does a thread read this block's rows of the other buffer
                        // before then (the neighbours loaded state `k − 1`).
                        let state = unsafe { shared.rows(read, reads.clone(), w) };
                        let (x, v) = unsafe { shared.rows_mut(write, own.clone(), w) };
                        claim_border_rows(stencil, own.start, x, v);
                        whole_block_springs(
                            isa,
                            stencil,
                            method,
                            sys,
                            state,
                            reads.start,
                            dt,
                            own.clone(),
                            scratch,
                            bounds,
                        )
                    };
                    judge(k, within);
                    if bounds.is_some() {
                        progress[b].judged.store(k + 1, Release);
                    }
                    for border in [&top, &bottom] {
                        // SAFETY: as above.
                        let (x, v) = unsafe { shared.rows_mut(write, border.clone(), w) };
                        whole_block_rows(isa, stencil, method, sys, dt, own.start, border.clone(), x, v, scratch);
                    }
                    progress[b].handed_off.store(k + 1, Release);
                    // SAFETY: no other block reads these rows.
                    let (x, v) = unsafe { shared.rows_mut(write, rest.clone(), w) };
                    whole_block_rows(isa, stencil, method, sys, dt, own.start, rest.clone(), x, v, scratch);
                }
                wait_timed(scratch, true, || barrier.spin_until(|| hold(n)));
                judge(n, last_within(b, scratch));
            };
            if count == 1 {
                run_block(0);
            } else {
                rayon::broadcast(|ctx| match ctx.index() {
                    b if b >= count => {}
                    b if hand_off => run_block_handing_off(b),
                    b => run_block(b),
                });
            }
        }));
        let broken = match broken.into_inner() {
            usize::MAX => None,
            k => Some(k),
        };
        // The state of the last step kept: the one that broke the bounds, or step `n − 1`'s.
        let last = broken.unwrap_or(n - 1);
        let [(x0, v0), (x1, v1)] = buffers;
        let ((x, v), (next_x, next_v)) =
            if buffer_of(last + 1, pairs) == 0 { ((x0, v0), (x1, v1)) } else { ((x1, v1), (x0, v0)) };
        (system.particles.position, system.particles.velocity) = (x, v);
        (self.next_position, self.next_velocity) = (next_x, next_v);
        if let Err(panic) = outcome {
            std::panic::resume_unwind(panic);
        }
        broken
    }

    /// Whether the blocks stepped whole keep their state between the steps of this call
    /// ([`WholeBlock::keep`]); none holds a kept state now, as the caller may have changed the
    /// system's since.
    fn keep_whole_states(&mut self, keep: bool) {
        for whole in self.blocks.iter_mut().filter_map(|b| b.whole.as_mut()) {
            (whole.keep, whole.kept) = (keep, false);
        }
    }

    /// `n` steps of `method`, the same bits as `n` calls of [`StencilRunner::step`] (see
    /// [`StencilRunner::steps_within`]).
    pub fn steps<K: RowMethod>(&mut self, isa: Isa, method: &K, system: &mut System, dt: f64, n: usize) {
        let _all_ran = self.steps_within(isa, method, system, dt, n, None);
    }
}

/// `wait`, charged to the block's [`WAIT`] stage where it is timed and `others` (another thread
/// takes part).
fn wait_timed(scratch: &mut BlockScratch, others: bool, wait: impl FnOnce()) {
    let mut clock = StageClock::start(scratch.timing && others);
    wait();
    clock.lap(WAIT);
    clock.add_to(&mut scratch.stage_ns);
}

/// The state buffer that holds state `s` (the state after `s` steps) in
/// [`StencilRunner::steps_within`]: the buffers alternate every step, or with `pairs`, every two
/// steps (states `2p` in buffer `p % 2`; state `2p + 1`, when it is kept, in the other).
fn buffer_of(s: usize, pairs: bool) -> usize {
    if pairs {
        s.div_ceil(2) % 2
    } else {
        s % 2
    }
}

/// The two state buffers and the block scratch, shared by the threads of
/// [`StencilRunner::steps`].
///
/// In step `k` every thread reads state `k`'s buffer (shared) and writes its own block's rows of
/// the other (disjoint), and uses its own block's scratch; a barrier separates the steps.
struct SharedBuffers {
    position: [*mut DVec3; 2],
    velocity: [*mut DVec3; 2],
    len: usize,
    blocks: *mut BlockScratch,
    count: usize,
    /// The blocks' lead sweeps (none, or `count`).
    pairs: *mut PairScratch,
    pair_count: usize,
}

// SAFETY: see the type's docs; access is ordered by the barrier.
unsafe impl Sync for SharedBuffers {}

impl SharedBuffers {
    fn new(
        buffers: &mut [(Vec<DVec3>, Vec<DVec3>); 2],
        blocks: &mut [BlockScratch],
        pairs: &mut [PairScratch],
    ) -> Self {
        let len = buffers[0].0.len();
        assert!(buffers.iter().all(|(x, v)| x.len() == len && v.len() == len), "state buffers of one length");
        let [(x0, v0), (x1, v1)] = buffers;
        SharedBuffers {
            position: [x0.as_mut_ptr(), x1.as_mut_ptr()],
            velocity: [v0.as_mut_ptr(), v1.as_mut_ptr()],
            len,
            blocks: blocks.as_mut_ptr(),
            count: blocks.len(),
            pairs: pairs.as_mut_ptr(),
            pair_count: pairs.len(),
        }
    }

    /// The lead sweep's scratch of block `b`.
    ///
    /// # Safety
    /// One thread per block.
    #[allow(clippy::mut_from_ref)]
    unsafe fn pair(&self, b: usize) -> &mut PairScratch {
        assert!(b < self.pair_count, "pair {b} of {}", self.pair_count);
        // SAFETY: in bounds; the caller's contract makes it exclusive.
        unsafe { &mut *self.pairs.add(b) }
    }

    /// The scratch of block `b`.
    ///
    /// # Safety
    /// One thread per block.
    #[allow(clippy::mut_from_ref)]
    unsafe fn scratch(&self, b: usize) -> &mut BlockScratch {
        assert!(b < self.count, "block {b} of {}", self.count);
        // SAFETY: in bounds; the caller's contract makes it exclusive.
        unsafe { &mut *self.blocks.add(b) }
    }

    /// Rows `rows` (of `w` particles) of state buffer `i`, to read: a window of the state whose
    /// first row is `rows.start`.
    ///
    /// # Safety
    /// No thread writes those rows of buffer `i` while they are used.
    unsafe fn rows(&self, i: usize, rows: Range<usize>, w: usize) -> State<'_> {
        let (start, end) = ((rows.start * w).min(self.len), (rows.end * w).min(self.len));
        // SAFETY: the buffers live as long as `self` is used; the caller rules out writers.
        unsafe {
            State {
                position: std::slice::from_raw_parts(self.position[i].add(start), end - start),
                velocity: std::slice::from_raw_parts(self.velocity[i].add(start), end - start),
            }
        }
    }

    /// Rows `rows` (of `w` particles) of state buffer `i`, to write.
    ///
    /// # Safety
    /// No other thread reads or writes those rows of buffer `i` while they are used.
    #[allow(clippy::mut_from_ref)]
    unsafe fn rows_mut(&self, i: usize, rows: Range<usize>, w: usize) -> (&mut [DVec3], &mut [DVec3]) {
        let (start, end) = ((rows.start * w).min(self.len), (rows.end * w).min(self.len));
        // SAFETY: the buffers live as long as `self` is used; the caller rules out other users.
        unsafe {
            (
                std::slice::from_raw_parts_mut(self.position[i].add(start), end - start),
                std::slice::from_raw_parts_mut(self.velocity[i].add(start), end - start),
            )
        }
    }

    /// A step of block `b` (blocks of `block_len` particles) from buffer `read`: the state it
    /// reads and its rows of the other buffer.
    ///
    /// # Safety
    /// Every thread in the same step at once, each with its own `b`, and no thread in another.
    #[allow(clippy::mut_from_ref)]
    unsafe fn step(&self, read: usize, b: usize, block_len: usize) -> (State<'_>, &mut [DVec3], &mut [DVec3]) {
        let write = 1 - read;
        let start = (b * block_len).min(self.len);
        let end = ((b + 1) * block_len).min(self.len);
        // SAFETY: the buffers live as long as `self` is used (`steps`); the read buffer is only
        // read in this step, and the rows written are this block's alone.
        unsafe {
            let state = State {
                position: std::slice::from_raw_parts(self.position[read], self.len),
                velocity: std::slice::from_raw_parts(self.velocity[read], self.len),
            };
            let x = std::slice::from_raw_parts_mut(self.position[write].add(start), end - start);
            let v = std::slice::from_raw_parts_mut(self.velocity[write].add(start), end - start);
            (state, x, v)
        }
    }
}

/// A barrier for a few threads that each own a core: waiters spin, then run other rayon jobs
/// or yield to the OS (in case the threads outnumber the cores, or two barriers share a pool).
/// A thread that unwinds poisons it, and every waiter panics.
struct SpinBarrier {
    threads: usize,
    arrived: std::sync::atomic::AtomicUsize,
    generation: std::sync::atomic::AtomicUsize,
    poisoned: std::sync::atomic::AtomicBool,
}

impl SpinBarrier {
    fn new(threads: usize) -> Self {
        use std::sync::atomic::{AtomicBool, AtomicUsize};
        SpinBarrier {
            threads,
            arrived: AtomicUsize::new(0),
            generation: AtomicUsize::new(0),
            poisoned: AtomicBool::new(false),
        }
    }

    /// Waits until every thread has called `wait` as many times as this one.
    fn wait(&self) {
        use std::sync::atomic::Ordering::{AcqRel, Acquire, Relaxed, Release};
        let generation = self.generation.load(Acquire);
        if self.arrived.fetch_add(1, AcqRel) + 1 == self.threads {
            self.arrived.store(0, Relaxed);
            self.generation.fetch_add(1, Release);
            return;
        }
        self.spin_until(|| self.generation.load(Acquire) != generation);
    }

    /// Spins until `done`, as [`SpinBarrier::wait`] does; panics where another thread of the
    /// barrier panicked.
    fn spin_until(&self, done: impl Fn() -> bool) {
        let mut spins = 0u32;
        while !done() {
            assert!(!self.poisoned.load(Relaxed), "another thread of the step panicked");
            spins = spins.saturating_add(1);
            if spins < 1 << 12 {
                std::hint::spin_loop();
            } else if rayon::yield_now() != Some(rayon::Yield::Executed) {
                // Nothing of rayon's to run here (a job run here lets a pool whose threads all
                // wait in other barriers make progress): let the OS run another thread.
                std::thread::yield_now();
            }
        }
    }

    /// A guard that poisons the barrier if its thread unwinds.
    fn poison_on_unwind(&self) -> impl Drop + '_ {
        struct Guard<'a>(&'a SpinBarrier);
        impl Drop for Guard<'_> {
            fn drop(&mut self) {
                if std::thread::panicking() {
                    self.0.poisoned.store(true, std::sync::atomic::Ordering::Relaxed);
                }
            }
        }
        Guard(self)
    }
}

/// How far the thread of one block is in [`StencilRunner::steps_within`]'s steps where the
/// blocks hand their border rows to their neighbours instead of meeting at a barrier: counts
/// of states, on a line pair of its own, so that two blocks' counters never share a cache line.
#[derive(Debug, Default)]
#[repr(align(128))]
struct BlockProgress {
    /// `s`: the block has written its border rows of every state up to `s` (the rows its
    /// neighbours read), and so has loaded state `s − 1`, whose buffer they write next.
    handed_off: AtomicUsize,
    /// `s`: the block has judged every state before `s` against the bounds.
    judged: AtomicUsize,
}

impl Clone for BlockProgress {
    /// A block that has done nothing yet.
    fn clone(&self) -> Self {
        BlockProgress::default()
    }
}

// A block's neighbours read only its own rows: every block but the last has at least
// `2 · MAX_ROW_OFFSET` rows, so its first and last `MAX_ROW_OFFSET` rows are apart.
const _: () = assert!(MIN_BLOCK_ROWS >= 2 * MAX_ROW_OFFSET);

/// Block `b`'s rows `own` (of `count` blocks) as [`StencilRunner::steps_within`] updates them
/// where the blocks hand off: `[top, bottom, rest]`, the first and last [`MAX_ROW_OFFSET`] rows
/// where a neighbour reads them (empty where there is no block on that side), then the others.
fn border_first(own: Range<usize>, b: usize, count: usize) -> [Range<usize>; 3] {
    let top_end = if b > 0 { (own.start + MAX_ROW_OFFSET).min(own.end) } else { own.start };
    let bottom_start = if b + 1 < count { own.end.saturating_sub(MAX_ROW_OFFSET).max(top_end) } else { own.end };
    [own.start..top_end, bottom_start..own.end, top_end..bottom_start]
}

/// The stencil runner a stepper with `strategy` should use for `system`: `Some` where
/// [`Strategy::Auto`](super::Strategy::Auto) or [`Strategy::Stencil`](super::Strategy::Stencil)
/// finds a stencil, `None` where another method should run, an error where the stencil was
/// asked for and the system has none.
pub fn runner_for<K: RowMethod>(
    system: &System,
    strategy: super::Strategy,
) -> crate::error::Result<Option<StencilRunner>> {
    use super::Strategy;
    if !matches!(strategy, Strategy::Auto | Strategy::Stencil) {
        return Ok(None);
    }
    match GridStencil::detect(system) {
        Ok(stencil) => Ok(Some(StencilRunner::new::<K>(system, stencil))),
        Err(why) if strategy == Strategy::Stencil => Err(crate::error::Error::invalid("strategy", "stencil", why)),
        Err(_) => Ok(None),
    }
}

/// The blocks of rows of a `width × height` grid for `threads` threads:
/// `(rows per block, count)`. Blocks are at least [`MIN_BLOCK_ROWS`] rows and
/// [`MIN_BLOCK_PARTICLES`] particles. The results do not depend on the blocks.
#[must_use]
pub fn blocks(width: usize, height: usize, threads: usize) -> (usize, usize) {
    let min_rows = MIN_BLOCK_ROWS.max(MIN_BLOCK_PARTICLES.div_ceil(width.max(1)));
    let rows = height.div_ceil(threads.max(1)).max(min_rows).min(height.max(1));
    (rows, height.div_ceil(rows).max(1))
}

/// Steps rows `first_row..first_row + next_x.len() / width` of `state` by `dt` with
/// `method`, into `next_x` and `next_v`. With `bounds`, also checks the state it reads, as
/// it loads it (from a second copy of the rows where the method's load changes them,
/// [`RowMethod::RING_HOLDS_STATE`]), and returns whether the block's rows and the springs
/// starting on them keep within the bounds; otherwise true. A block whose scratch was made
/// for stepping it whole goes to [`step_whole_block`].
///
/// The stages, in order (see the module docs). Each is its own function, compiled for AVX-512F
/// where the CPU has it (twice the vector registers, which the learnt methods' 6–12 term rows
/// need) and for the baseline otherwise; a call per row costs nothing next to a row's work, and
/// small functions keep the generated code (and a profile) predictable.
#[allow(clippy::too_many_arguments)]
fn step_block<K: RowMethod>(
    isa: Isa,
    stencil: &GridStencil,
    method: &K,
    system: &System,
    state: State<'_>,
    dt: f64,
    first_row: usize,
    next_x: &mut [DVec3],
    next_v: &mut [DVec3],
    scratch: &mut BlockScratch,
    bounds: Option<&StateBounds>,
) -> bool {
    let w = stencil.width;
    claim_border_rows(stencil, first_row, next_x, next_v);
    if scratch.whole.as_ref().is_some_and(|whole| whole.rows * w >= next_x.len()) {
        return step_whole_block(isa, stencil, method, system, state, dt, first_row, next_x, next_v, scratch, bounds);
    }
    let own = first_row..first_row + next_x.len() / w;
    let source = RowSource::buffer(state);
    let mut sweep = Sweep::new(isa, stencil, method, system, dt, own.clone(), bounds);
    let mut clock = StageClock::start(scratch.timing);
    sweep.start(source, scratch, &mut clock);
    for r in sweep.halo..own.end {
        sweep.springs(r, scratch, &mut clock);
        if r >= own.start {
            let row = (r - own.start) * w;
            sweep.update(r, scratch, &mut next_x[row..][..w], &mut next_v[row..][..w], &mut clock);
        }
        sweep.load_after(r, source, scratch, &mut clock);
    }
    sweep.finish(scratch, &mut clock);
    clock.add_to(&mut scratch.stage_ns);
    sweep.within
}

/// Asks for the lines of the rows of `next_x` and `next_v` (rows from `first_row` on) that a
/// neighbouring block reads: its first and last [`MAX_ROW_OFFSET`] rows, which the other core
/// read in the step before. Their copies there are invalidated while the block computes, not
/// when its update stores to them. A hint: it changes no result.
fn claim_border_rows(stencil: &GridStencil, first_row: usize, next_x: &[DVec3], next_v: &[DVec3]) {
    #[cfg(target_arch = "x86_64")]
    {
        let w = stencil.width;
        let rows = next_x.len() / w.max(1);
        if rows == stencil.height || !has_prefetchw() {
            return;
        }
        let border = MAX_ROW_OFFSET * w;
        for buffer in [next_x, next_v] {
            if first_row > 0 {
                // SAFETY: the CPU has PREFETCHW (checked above).
                unsafe { prefetch_for_write(&buffer[..border.min(buffer.len())]) };
            }
            if first_row + rows < stencil.height {
                // SAFETY: as above.
                unsafe { prefetch_for_write(&buffer[buffer.len().saturating_sub(border)..]) };
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (stencil, first_row, next_x, next_v);
}

/// Whether the CPU has PREFETCHW (CPUID 8000_0001h, ECX bit 8), which
/// `is_x86_feature_detected!` does not name on stable Rust.
#[cfg(target_arch = "x86_64")]
fn has_prefetchw() -> bool {
    use std::sync::atomic::{AtomicU8, Ordering::Relaxed};
    static KNOWN: AtomicU8 = AtomicU8::new(0);
    match KNOWN.load(Relaxed) {
        1 => false,
        2 => true,
        _ => {
            // Leaf 8000_0000h gives the highest extended leaf.
            use std::arch::x86_64::__cpuid;
            let has = __cpuid(0x8000_0000).eax >= 0x8000_0001 && __cpuid(0x8000_0001).ecx & (1 << 8) != 0;
            KNOWN.store(1 + u8::from(has), Relaxed);
            has
        }
    }
}

/// PREFETCHW of every cache line of `span`.
///
/// # Safety
/// The CPU has PREFETCHW ([`has_prefetchw`]).
#[cfg(target_arch = "x86_64")]
unsafe fn prefetch_for_write(span: &[DVec3]) {
    let bytes = std::mem::size_of_val(span);
    let first = span.as_ptr().cast::<u8>();
    for offset in (0..bytes).step_by(64) {
        // SAFETY: inside `span`; a prefetch reads and writes nothing and never faults.
        unsafe {
            std::arch::asm!("prefetchw [{0}]", in(reg) first.add(offset), options(nostack, preserves_flags, readonly));
        }
    }
}

/// Two steps of a block at once, each row through memory once: rows
/// `first_row..first_row + next_x.len() / width` of the state two steps after `state`, into
/// `next_x` and `next_v`, the same bits as two [`step_block`]s (temporal blocking).
///
/// A *lead* sweep steps `state` over the block's rows and `MAX_ROW_OFFSET` rows on either side
/// (the rows the second step's springs read; the neighbouring blocks compute them too), and
/// hands each new row to a *trail* sweep through a ring of [`RING`] rows in `pair`. The trail
/// steps those rows again, a few rows behind, into the block's rows of the output. The
/// intermediate state is never written to a state buffer: on a grid that streams its state
/// (larger than the caches) a step's traffic to and from memory halves.
///
/// With `bounds`, returns the verdicts of the fused checks on the two states it reads: `state`
/// (the lead's) and the state after one step (the trail's, as it loads the handed rows).
#[allow(clippy::too_many_arguments)]
fn step_pair_block<K: RowMethod>(
    isa: Isa,
    stencil: &GridStencil,
    method: &K,
    system: &System,
    state: State<'_>,
    dt: f64,
    first_row: usize,
    next_x: &mut [DVec3],
    next_v: &mut [DVec3],
    scratch: &mut BlockScratch,
    pair: &mut PairScratch,
    bounds: Option<&StateBounds>,
) -> (bool, bool) {
    let w = stencil.width;
    let own = first_row..first_row + next_x.len() / w;
    let lead_own = rows_read(stencil, own.clone());
    let source = RowSource::buffer(state);
    let mut lead = Sweep::new(isa, stencil, method, system, dt, lead_own.clone(), bounds);
    let mut trail = Sweep::new(isa, stencil, method, system, dt, own.clone(), bounds);
    debug_assert!(trail.halo == lead_own.start && trail.loads_end == lead_own.end, "the trail reads the lead's rows");
    // One clock for both sweeps, charged to the block's scratch.
    let mut clock = StageClock::start(scratch.timing);
    lead.start(source, &mut pair.lead, &mut clock);
    // The lead's next row: it runs ahead until the row the trail loads next is handed on.
    let mut lead_row = lead.halo;
    let mut lead_through = |row: usize, pair: &mut PairScratch, clock: &mut StageClock| {
        while lead_row <= row {
            let r = lead_row;
            lead.springs(r, &mut pair.lead, clock);
            if r >= lead_own.start {
                let slot = (r % RING) * w;
                let (x, v) = (&mut pair.hand_x[slot..][..w], &mut pair.hand_v[slot..][..w]);
                lead.update(r, &mut pair.lead, x, v, clock);
            }
            lead.load_after(r, source, &mut pair.lead, clock);
            lead_row += 1;
        }
    };
    lead_through((trail.halo + RING).min(trail.loads_end) - 1, pair, &mut clock);
    trail.start(RowSource::hand_off(&pair.hand_x, &pair.hand_v), scratch, &mut clock);
    for r in trail.halo..own.end {
        trail.springs(r, scratch, &mut clock);
        if r >= own.start {
            let row = (r - own.start) * w;
            trail.update(r, scratch, &mut next_x[row..][..w], &mut next_v[row..][..w], &mut clock);
        }
        if trail.loads(r + RING) {
            lead_through(r + RING, pair, &mut clock);
            trail.load_after(r, RowSource::hand_off(&pair.hand_x, &pair.hand_v), scratch, &mut clock);
        }
    }
    lead_through(lead_own.end - 1, pair, &mut clock);
    trail.finish(scratch, &mut clock);
    clock.add_to(&mut scratch.stage_ns);
    (lead.within, trail.within)
}

/// The scratch of a block's lead sweep in [`step_pair_block`], and the rows it hands on.
#[derive(Debug, Clone, Default)]
struct PairScratch {
    /// The lead's rings (it never streams, and is never stepped whole).
    lead: BlockScratch,
    /// `[slot][column]`: the rows of the intermediate state, [`RING`] of them.
    hand_x: Vec<DVec3>,
    hand_v: Vec<DVec3>,
}

impl PairScratch {
    fn new(stencil: &GridStencil, term_rows: usize, sums: usize, unchanged_rows: bool, rows: usize) -> Self {
        let mut lead = BlockScratch::new(stencil, term_rows, sums, unchanged_rows, rows);
        lead.set_compact_ring(stencil, true);
        (lead.stream, lead.whole) = (false, None);
        let hand = vec![DVec3::ZERO; RING * stencil.width];
        PairScratch { lead, hand_x: hand.clone(), hand_v: hand }
    }
}

/// Where a [`Sweep`] loads its rows from: a state buffer (row `r` at particles `r·w..`), or
/// the ring of rows a lead sweep hands on (row `r` in slot `r % RING`).
#[derive(Clone, Copy)]
struct RowSource<'a> {
    state: State<'a>,
    ring: bool,
}

impl<'a> RowSource<'a> {
    fn buffer(state: State<'a>) -> Self {
        RowSource { state, ring: false }
    }

    fn hand_off(x: &'a [DVec3], v: &'a [DVec3]) -> Self {
        RowSource { state: State { position: x, velocity: v }, ring: true }
    }

    /// The row of `state` that holds grid row `r`.
    fn row(&self, r: usize) -> usize {
        if self.ring {
            r % RING
        } else {
            r
        }
    }
}

/// One block's step as a sweep down its rows, one row at a time: [`step_block`]'s stages (see
/// the module docs), in calls that [`step_pair_block`] can interleave with a second sweep's.
///
/// For each row `r` from `halo` to the end of `own`, in order: [`Sweep::springs`] (with the
/// fused checks), [`Sweep::update`] for the rows it owns, and [`Sweep::load_after`].
struct Sweep<'a, K> {
    wide: Wide,
    stencil: &'a GridStencil,
    method: &'a K,
    system: &'a System,
    dt: f64,
    /// The rows it updates.
    own: Range<usize>,
    /// The first row whose springs it computes, `MAX_ROW_OFFSET` above `own` (its halo).
    halo: usize,
    /// The end of the rows it loads: a spring of its last row reaches `MAX_ROW_OFFSET` rows
    /// further (a row beyond is the next block's: loading it would fetch it from the other core).
    loads_end: usize,
    bounds: Option<&'a StateBounds>,
    /// A method whose load changes the rows is checked on a second copy of them, as they are.
    check_unchanged: bool,
    stretch2: Option<f64>,
    /// Whether the checked state kept within the bounds so far (true without bounds).
    within: bool,
}

impl<'a, K: RowMethod> Sweep<'a, K> {
    #[allow(clippy::too_many_arguments)]
    fn new(
        isa: Isa,
        stencil: &'a GridStencil,
        method: &'a K,
        system: &'a System,
        dt: f64,
        own: Range<usize>,
        bounds: Option<&'a StateBounds>,
    ) -> Self {
        let fused_stretch = bounds.filter(|b| b.checks_stretch() && K::RING_HOLDS_STATE);
        Sweep {
            wide: Wide::detect(isa),
            stencil,
            method,
            system,
            dt,
            halo: own.start.saturating_sub(MAX_ROW_OFFSET),
            loads_end: (own.end + MAX_ROW_OFFSET).min(stencil.height),
            own,
            bounds,
            check_unchanged: bounds.is_some() && !K::RING_HOLDS_STATE,
            stretch2: fused_stretch.map(StateBounds::max_stretch_squared),
            within: true,
        }
    }

    /// Loads the ring's first rows.
    fn start(&mut self, source: RowSource<'_>, scratch: &mut BlockScratch, clock: &mut StageClock) {
        for r in self.halo..(self.halo + RING).min(self.loads_end) {
            self.load(r, source, scratch);
        }
        clock.lap(LOAD);
    }

    /// Row `r`'s checks and the terms of the springs starting on it.
    #[inline(always)]
    fn springs(&mut self, r: usize, scratch: &mut BlockScratch, clock: &mut StageClock) {
        let (wide, stencil, w) = (self.wide, self.stencil, self.stencil.width);
        if let Some(bounds) = self.bounds {
            if self.check_unchanged {
                self.within &= wide.ring_particles_within(bounds, r, w, &scratch.unchanged);
                self.within &= wide.ring_springs_within(stencil, bounds, r, &scratch.unchanged);
            } else {
                self.within &= wide.ring_particles_within(bounds, r, w, &scratch.state);
            }
            clock.lap(CHECK);
        }
        self.within &= wide.spring_rows(stencil, self.method, r, self.own.start, scratch, self.stretch2, wide.0);
        clock.lap(SPRINGS);
    }

    /// The sums of own row `r` (after the springs of row `r`) and its next state, into `x`
    /// and `v` (through the scratch's out row and streamed, where the scratch streams).
    #[inline(always)]
    fn update(&self, r: usize, scratch: &mut BlockScratch, x: &mut [DVec3], v: &mut [DVec3], clock: &mut StageClock) {
        debug_assert!(self.own.contains(&r));
        let (wide, w) = (self.wide, self.stencil.width);
        wide.gather_row::<K>(self.stencil, r, scratch, wide.0);
        clock.lap(GATHER);
        let (method, system, dt) = (self.method, self.system, self.dt);
        let state = scratch.state[r % RING].columns(0..w);
        if scratch.stream {
            let (ox, ov) = (&mut scratch.out_x, &mut scratch.out_v);
            wide.update_row(method, system, dt, r * w, state, &scratch.sums, ox, ov);
            stream_copy(ox, x);
            stream_copy(ov, v);
        } else {
            wide.update_row(method, system, dt, r * w, state, &scratch.sums, x, v);
        }
        clock.lap(UPDATE);
    }

    /// Whether the sweep loads row `r` (after row `r − RING`).
    fn loads(&self, r: usize) -> bool {
        r < self.loads_end && r >= self.halo + RING
    }

    /// After row `r`, the row `RING` rows below it into the slot row `r` leaves.
    #[inline(always)]
    fn load_after(&self, r: usize, source: RowSource<'_>, scratch: &mut BlockScratch, clock: &mut StageClock) {
        if self.loads(r + RING) {
            self.load(r + RING, source, scratch);
            clock.lap(LOAD);
        }
    }

    #[inline(always)]
    fn load(&self, r: usize, source: RowSource<'_>, scratch: &mut BlockScratch) {
        let copy = self.check_unchanged.then(|| &mut scratch.unchanged[r % RING]);
        let (w, row) = (self.stencil.width, &mut scratch.state[r % RING]);
        self.wide.load_row(self.method, self.system, source.state, self.dt, source.row(r), r, w, row, copy);
    }

    /// Ends the sweep: its streamed stores fenced.
    fn finish(&self, scratch: &BlockScratch, clock: &mut StageClock) {
        if scratch.stream {
            stream_fence();
            clock.lap(UPDATE);
        }
    }
}

/// [`step_block`] for a block whose scratch fits [`WHOLE_BLOCK_MAX_BYTES`]: the same stages,
/// each once over all the block's rows (see [`WholeBlock`]), with the same bits.
///
/// With `bounds`, the state is checked in a pass of its own before the step
/// ([`rows_within`] on the block's rows): its verdict over the blocks is the fused check's.
#[allow(clippy::too_many_arguments)]
fn step_whole_block<K: RowMethod>(
    isa: Isa,
    stencil: &GridStencil,
    method: &K,
    system: &System,
    state: State<'_>,
    dt: f64,
    first_row: usize,
    next_x: &mut [DVec3],
    next_v: &mut [DVec3],
    scratch: &mut BlockScratch,
    bounds: Option<&StateBounds>,
) -> bool {
    let own = first_row..first_row + next_x.len() / stencil.width;
    let within = whole_block_springs(isa, stencil, method, system, state, 0, dt, own.clone(), scratch, bounds);
    whole_block_rows(isa, stencil, method, system, dt, own.start, own, next_x, next_v, scratch);
    within
}

/// The rows of the state that a block of rows `own` reads: its own and [`MAX_ROW_OFFSET`] on
/// either side, within the grid.
fn rows_read(stencil: &GridStencil, own: Range<usize>) -> Range<usize> {
    own.start.saturating_sub(MAX_ROW_OFFSET)..(own.end + MAX_ROW_OFFSET).min(stencil.height)
}

/// The first stages of a block stepped whole, on its rows `own`: the check (with `bounds`),
/// the load and the springs. `state` holds the grid's rows from `first_row` on, at least
/// [`rows_read`]. The last read of the state: what follows reads the block's scratch.
#[allow(clippy::too_many_arguments)]
fn whole_block_springs<K: RowMethod>(
    isa: Isa,
    stencil: &GridStencil,
    method: &K,
    system: &System,
    state: State<'_>,
    first_row: usize,
    dt: f64,
    own: Range<usize>,
    scratch: &mut BlockScratch,
    bounds: Option<&StateBounds>,
) -> bool {
    let wide = Wide::detect(isa);
    let w = stencil.width;
    let loaded = rows_read(stencil, own.clone());
    let mut clock = StageClock::start(scratch.timing);
    let within = bounds.is_none_or(|bounds| wide.rows_within(stencil, bounds, state, first_row, own.clone()));
    clock.lap(CHECK);
    let whole = scratch.whole.as_mut().expect("a block stepped whole has its scratch");
    if std::mem::take(&mut whole.kept) {
        // The own rows hold this state already (the step before wrote them back): the halo
        // rows alone, above and below.
        for halo in [loaded.start..own.start, own.end..loaded.end] {
            let at = (halo.start - loaded.start) * w;
            wide.load_block(
                method,
                system,
                state,
                first_row * w,
                dt,
                halo.start * w,
                halo.len() * w,
                at,
                &mut whole.state,
            );
        }
    } else {
        let (first, n) = (loaded.start * w, loaded.len() * w);
        wide.load_block(method, system, state, first_row * w, dt, first, n, 0, &mut whole.state);
    }
    clock.lap(LOAD);
    wide.spring_block(stencil, method, loaded.start..own.end, own.start, whole, wide.0);
    clock.lap(SPRINGS);
    clock.add_to(&mut scratch.stage_ns);
    within
}

/// The last stages of a block stepped whole (its first row `first_row`), after
/// [`whole_block_springs`]: the gather and the update of its rows `rows`, into `next_x` and
/// `next_v` (those rows alone). A row's sums and update do not depend on which rows go with
/// it: the same bits in one call or several.
#[allow(clippy::too_many_arguments)]
fn whole_block_rows<K: RowMethod>(
    isa: Isa,
    stencil: &GridStencil,
    method: &K,
    system: &System,
    dt: f64,
    first_row: usize,
    rows: Range<usize>,
    next_x: &mut [DVec3],
    next_v: &mut [DVec3],
    scratch: &mut BlockScratch,
) {
    if rows.is_empty() {
        return;
    }
    let wide = Wide::detect(isa);
    let w = stencil.width;
    let halo = first_row.saturating_sub(MAX_ROW_OFFSET);
    let mut clock = StageClock::start(scratch.timing);
    let whole = scratch.whole.as_mut().expect("a block stepped whole has its scratch");
    wide.gather_block::<K>(stencil, halo, rows.clone(), whole, wide.0);
    clock.lap(GATHER);
    let own = (rows.start - halo) * w..(rows.end - halo) * w;
    if whole.keep {
        let own = whole.state.columns_mut(own);
        wide.update_row_kept(method, system, dt, rows.start * w, own, &whole.sums, next_x, next_v);
        // Every own row is updated before the next step's springs (in one call or several).
        whole.kept = true;
    } else {
        let own = whole.state.columns(own);
        wide.update_row(method, system, dt, rows.start * w, own, &whole.sums, next_x, next_v);
    }
    clock.lap(UPDATE);
    clock.add_to(&mut scratch.stage_ns);
}

/// Stage 1 of a block stepped whole: particles `first..first + n`, as `method` loads them, from
/// `state`, which holds the particles from `state_first` on, into columns `at..` of `block`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn load_block<K: RowMethod>(
    method: &K,
    system: &System,
    state: State<'_>,
    state_first: usize,
    dt: f64,
    first: usize,
    n: usize,
    at: usize,
    block: &mut StateRow,
) {
    block.load_span_at(state, first - state_first, n, at);
    if !K::RING_HOLDS_STATE {
        method.adjust_row(system, dt, first, block.columns_mut(at..at + n));
    }
}

/// Stage 2 of a block stepped whole: the terms of the springs starting on rows `rows`, one
/// direction at a time, each as one long row from the first row's first spring to the last
/// row's last (zeros for rows whose springs would leave the grid). The springs that long row
/// computes between two rows, which do not exist, get zero terms. Halo rows (above
/// `first_own`) get zeros for the directions whose springs do not reach the block, as
/// [`spring_rows`] leaves them out.
#[inline(always)]
fn spring_block<K: RowMethod>(
    stencil: &GridStencil,
    method: &K,
    rows: Range<usize>,
    first_own: usize,
    whole: &mut WholeBlock,
    wide: bool,
) {
    let (w, h) = (stencil.width, stencil.height);
    let (front, plane, planes) = (whole.front, whole.plane, whole.term_rows);
    for (d, dir) in stencil.directions.iter().enumerate() {
        let cols = dir.columns(w);
        let start = whole.plane_at(d, 0);
        let region = &mut whole.springs[start..start + planes * plane];
        // Rows `from..fit` have springs on `dir` that this block reads; those above `from`
        // are the block above's, those from `fit` on leave the grid.
        let from = rows.start.max(first_own.saturating_sub(dir.dr)).min(rows.end);
        let fit = rows.end.min(h.saturating_sub(dir.dr)).max(from);
        let local = |r: usize| front + (r - rows.start) * w;
        for p in region.chunks_exact_mut(plane) {
            p[local(rows.start)..local(from)].fill(0.0);
            p[local(fit)..local(rows.end)].fill(0.0);
        }
        if fit == from || cols.is_empty() {
            continue;
        }
        let a_cols = local(from) - front + cols.start..local(fit - 1) - front + cols.end;
        let b_first = (a_cols.start + dir.dr * w).wrapping_add_signed(dir.dc);
        let n = a_cols.len();
        let mut out: [&mut [f64]; MAX_CHANNELS * 3] = Default::default();
        for (k, p) in region.chunks_exact_mut(plane).enumerate() {
            out[k] = &mut p[front + a_cols.start..][..n];
        }
        spring_row(method, wide, d, &whole.state, &whole.state, a_cols, b_first, &mut out[..planes], None);
        // Every column of these rows outside `cols`: the springs between rows, and the first
        // row's head and the last row's tail, which the long row did not reach.
        let (head, tail) = (cols.start, w - cols.end);
        for p in region.chunks_exact_mut(plane) {
            for r in from..fit {
                let row = &mut p[local(r)..][..w];
                // At most `MAX_COL_OFFSET` each (`GridStencil::detect`): stores, not a `memset`.
                for c in 0..MAX_COL_OFFSET {
                    if c < head {
                        row[c] = 0.0;
                    }
                    if c < tail {
                        row[w - 1 - c] = 0.0;
                    }
                }
            }
        }
    }
}

/// Stage 3 of a block stepped whole: the sums of every particle of rows `own` as
/// [`gather_row`] makes them, each entry one long row over all of them. An entry's spring
/// rows above the grid are the zeros in front of each plane.
#[inline(always)]
fn gather_block<K: RowMethod>(
    stencil: &GridStencil,
    halo: usize,
    own: Range<usize>,
    whole: &mut WholeBlock,
    wide: bool,
) {
    let w = stencil.width;
    let n = own.len() * w;
    let end_channel = K::END_CHANNEL;
    if K::SCALED_TERMS && !stencil.order.is_empty() {
        let mut taken: Vec<Vec<f64>> = std::mem::take(&mut whole.sums);
        {
            let mut sums: [&mut [f64]; 6] = scratch_sums(&mut taken, n);
            for (g, group) in stencil.order.chunks(SCALED_GROUP).enumerate() {
                let zeros = &whole.zeros[..n];
                let mut rows: [[&[f64]; 5]; SCALED_GROUP] = [[zeros; 5]; SCALED_GROUP];
                let mut signs = [1.0; SCALED_GROUP];
                for (k, e) in group.iter().enumerate() {
                    let dir = stencil.directions[e.direction];
                    let (shift, first) = if e.end { ((dir.dr, dir.dc), end_channel) } else { ((0, 0), 0) };
                    let at = |term_row: usize| whole.entry_row(e.direction, term_row, w, own.start - halo, shift, n);
                    let channels = K::CHANNELS;
                    rows[k] = [at(first), at(first + 1), at(channels), at(channels + 1), at(channels + 2)];
                    signs[k] = if e.end { -1.0 } else { 1.0 };
                }
                sum_scaled_entries(&mut sums, &rows, &signs, g == 0, wide);
            }
        }
        whole.sums = taken;
        return;
    }
    for k_sum in 0..whole.sums.len() {
        let (term, axis) = (k_sum / 3, k_sum % 3);
        let mut sum = std::mem::take(&mut whole.sums[k_sum]);
        if stencil.order.is_empty() {
            sum[..n].fill(0.0);
        }
        for (g, group) in stencil.order.chunks(GATHER_GROUP).enumerate() {
            let mut t: [&[f64]; GATHER_GROUP] = [&whole.zeros[..n]; GATHER_GROUP];
            let mut signs = [1.0; GATHER_GROUP];
            for (k, e) in group.iter().enumerate() {
                let dir = stencil.directions[e.direction];
                let (shift, channel) = if e.end { ((dir.dr, dir.dc), end_channel + term) } else { ((0, 0), term) };
                t[k] = whole.entry_row(e.direction, channel * 3 + axis, w, own.start - halo, shift, n);
                signs[k] = if e.end { -1.0 } else { 1.0 };
            }
            sum_entries(&mut sum[..n], &t, &signs, g == 0);
        }
        whole.sums[k_sum] = sum;
    }
}

/// Copies `src` into `dst` with non-temporal stores where the CPU has them: the next state of
/// a grid larger than the caches goes straight to memory, without first reading the lines it
/// overwrites (a third of a large step's traffic). Bit-exact: a copy.
#[inline(never)]
fn stream_copy(src: &[DVec3], dst: &mut [DVec3]) {
    assert_eq!(src.len(), dst.len(), "rows of one length");
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_loadu_pd, _mm_stream_pd};
        let n = src.len() * 3;
        // SAFETY: `DVec3` is `repr(C)` of three `f64`s, so each slice is `3 × len` of them;
        // every access below is inside `0..n`, and `_mm_stream_pd` gets 16-byte aligned
        // addresses (the head is copied plainly up to the first one).
        unsafe {
            let (s, d) = (src.as_ptr().cast::<f64>(), dst.as_mut_ptr().cast::<f64>());
            let mut k = 0;
            while k < n && !(d.add(k) as usize).is_multiple_of(16) {
                *d.add(k) = *s.add(k);
                k += 1;
            }
            while k + 2 <= n {
                _mm_stream_pd(d.add(k), _mm_loadu_pd(s.add(k)));
                k += 2;
            }
            while k < n {
                *d.add(k) = *s.add(k);
                k += 1;
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    dst.copy_from_slice(src);
}

/// Orders the non-temporal stores of [`stream_copy`] before whatever follows (another
/// thread's reads after a barrier or a join).
fn stream_fence() {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `sfence` has no preconditions (SSE, part of x86-64).
    unsafe {
        std::arch::x86_64::_mm_sfence();
    }
}

/// Whether the stages run their AVX-512F builds: only ever `Wide(true)` on a CPU with it.
#[derive(Debug, Clone, Copy)]
struct Wide(bool);

impl Wide {
    fn detect(isa: Isa) -> Self {
        #[cfg(target_arch = "x86_64")]
        if isa == Isa::Avx2 && std::arch::is_x86_feature_detected!("avx512f") {
            return Wide(true);
        }
        let _ = isa;
        Wide(false)
    }
}

/// For each stage, its baseline and AVX-512F builds and the dispatch between them (a stage
/// generic over its [`RowMethod`] `K`, or with `plain`, one that is not).
macro_rules! stage {
    ($stage:ident, $baseline:ident, $avx512:ident, ($($arg:ident: $ty:ty),*)) => {
        stage!($stage, $baseline, $avx512, ($($arg: $ty),*) -> ());
    };
    ($stage:ident, $baseline:ident, $avx512:ident, ($($arg:ident: $ty:ty),*) -> $ret:ty) => {
        stage!(@build [K: RowMethod] [K] $stage, $baseline, $avx512, ($($arg: $ty),*) -> $ret);
    };
    (plain $stage:ident, $baseline:ident, $avx512:ident, ($($arg:ident: $ty:ty),*) -> $ret:ty) => {
        stage!(@build [] [] $stage, $baseline, $avx512, ($($arg: $ty),*) -> $ret);
    };
    (@build [$($generics:tt)*] [$($names:tt)*] $stage:ident, $baseline:ident, $avx512:ident, ($($arg:ident: $ty:ty),*) -> $ret:ty) => {
        #[inline(never)]
        #[allow(clippy::too_many_arguments)]
        fn $baseline<$($generics)*>($($arg: $ty),*) -> $ret {
            $stage::<$($names)*>($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,avx512f")]
        #[inline(never)]
        #[allow(clippy::too_many_arguments)]
        unsafe fn $avx512<$($generics)*>($($arg: $ty),*) -> $ret {
            $stage::<$($names)*>($($arg),*)
        }

        impl Wide {
            #[inline(always)]
            #[allow(clippy::too_many_arguments)]
            fn $stage<$($generics)*>(self, $($arg: $ty),*) -> $ret {
                #[cfg(target_arch = "x86_64")]
                if self.0 {
                    // SAFETY: `Wide(true)` only when the CPU has AVX-512F and AVX2 (`Wide::detect`).
                    return unsafe { $avx512::<$($names)*>($($arg),*) };
                }
                $baseline::<$($names)*>($($arg),*)
            }
        }
    };
}

stage!(load_row, load_row_baseline, load_row_avx512, (method: &K, system: &System, state: State<'_>, dt: f64, source_row: usize, r: usize, w: usize, row: &mut StateRow, unchanged: Option<&mut StateRow>));
stage!(spring_rows, spring_rows_baseline, spring_rows_avx512, (stencil: &GridStencil, method: &K, r: usize, first_own: usize, scratch: &mut BlockScratch, max_stretch_squared: Option<f64>, wide: bool) -> bool);
stage!(gather_row, gather_row_baseline, gather_row_avx512, (stencil: &GridStencil, r: usize, scratch: &mut BlockScratch, wide: bool));
stage!(load_block, load_block_baseline, load_block_avx512, (method: &K, system: &System, state: State<'_>, state_first: usize, dt: f64, first: usize, n: usize, at: usize, block: &mut StateRow));
stage!(spring_block, spring_block_baseline, spring_block_avx512, (stencil: &GridStencil, method: &K, rows: Range<usize>, first_own: usize, whole: &mut WholeBlock, wide: bool));
stage!(gather_block, gather_block_baseline, gather_block_avx512, (stencil: &GridStencil, halo: usize, own: Range<usize>, whole: &mut WholeBlock, wide: bool));
stage!(update_row, update_row_baseline, update_row_avx512, (method: &K, system: &System, dt: f64, first: usize, state: Columns<'_>, sums: &[Vec<f64>], next_x: &mut [DVec3], next_v: &mut [DVec3]));
stage!(update_row_kept, update_row_kept_baseline, update_row_kept_avx512, (method: &K, system: &System, dt: f64, first: usize, state: ColumnsMut<'_>, sums: &[Vec<f64>], next_x: &mut [DVec3], next_v: &mut [DVec3]));

stage!(plain rows_within, rows_within_baseline, rows_within_avx512, (stencil: &GridStencil, bounds: &StateBounds, state: State<'_>, first_row: usize, rows: Range<usize>) -> bool);
stage!(plain ring_particles_within, ring_particles_within_baseline, ring_particles_within_avx512, (bounds: &StateBounds, r: usize, w: usize, ring: &[StateRow]) -> bool);
stage!(plain ring_springs_within, ring_springs_within_baseline, ring_springs_within_avx512, (stencil: &GridStencil, bounds: &StateBounds, r: usize, ring: &[StateRow]) -> bool);

/// Whether the particles of row `r` (of width `w`) keep within `bounds`, read from the state
/// ring, where they are already in structure-of-arrays form: the particle check of
/// [`StencilRunner::steps_within`] (its stretch check runs in [`spring_rows`]). The predicate
/// of [`StateBounds::holds`].
#[inline(always)]
fn ring_particles_within(bounds: &StateBounds, r: usize, w: usize, ring: &[StateRow]) -> bool {
    let ([x, y, z], [vx, vy, vz]) = ring[r % RING].columns(0..w);
    let speed2 = bounds.max_speed_squared();
    !any_column([x, y, z, vx, vy, vz], |[x, y, z, vx, vy, vz]| {
        !StateBounds::particle_within(DVec3::new(x, y, z), DVec3::new(vx, vy, vz), speed2)
    })
}

/// Whether the springs starting on row `r` keep within `bounds`, read from a ring of rows
/// `r..=r + 2` (the stretch check of [`StencilRunner::steps_within`] on the rows as they are,
/// for a method whose load changes them; the other methods' check runs in [`spring_rows`]).
#[inline(always)]
fn ring_springs_within(stencil: &GridStencil, bounds: &StateBounds, r: usize, ring: &[StateRow]) -> bool {
    if !bounds.checks_stretch() {
        return true;
    }
    let (w, h) = (stencil.width, stencil.height);
    let stretch2 = bounds.max_stretch_squared();
    for d in stencil.directions.iter().filter(|d| r + d.dr < h) {
        let cols = d.columns(w);
        let b_first = (cols.start as isize + d.dc) as usize;
        let n = cols.len();
        let ([xa, ya, za], _) = ring[r % RING].columns(cols);
        let ([xb, yb, zb], _) = ring[(r + d.dr) % RING].columns(b_first..b_first + n);
        let rest = d.class.rest_length;
        let too_long = any_column([xa, ya, za, xb, yb, zb], |[xa, ya, za, xb, yb, zb]| {
            StateBounds::spring_too_long(DVec3::new(xa, ya, za), DVec3::new(xb, yb, zb), rest, stretch2)
        });
        if too_long {
            return false;
        }
    }
    true
}

/// Whether `test` holds for any column of the six rows `rows` (of one length), in chunks of
/// [`CHUNK`] columns through fixed-size arrays with no early exit, so that the loop
/// vectorises (as [`spring_terms`]); the last chunk overlaps the one before it, which leaves
/// an "any" unchanged.
#[inline(always)]
fn any_column(rows: [&[f64]; 6], test: impl Fn([f64; 6]) -> bool) -> bool {
    let n = rows[0].len();
    if n < CHUNK {
        return (0..n).fold(false, |any, c| {
            any | test([rows[0][c], rows[1][c], rows[2][c], rows[3][c], rows[4][c], rows[5][c]])
        });
    }
    let last = n - CHUNK;
    let mut any = false;
    for c0 in (0..last).step_by(CHUNK).chain([last]) {
        let lane = |k: usize| -> &[f64; CHUNK] { rows[k][c0..c0 + CHUNK].try_into().expect("a full chunk") };
        let (a, b, c, d, e, f) = (lane(0), lane(1), lane(2), lane(3), lane(4), lane(5));
        let mut hits = [false; CHUNK];
        for l in 0..CHUNK {
            hits[l] = test([a[l], b[l], c[l], d[l], e[l], f[l]]);
        }
        any |= hits.iter().fold(false, |a, &h| a | h);
    }
    any
}

/// Whether rows `rows` of the grid keep within `bounds`: their particles, and the springs that
/// start on them. `state` holds the grid's rows from `first_row` on (the whole state, or a
/// window of it that holds these rows and the rows their springs reach). The predicates of
/// [`StateBounds::holds`], so over any split of the rows the answer is the same as its answer
/// for the whole state. Each row's loop has no early exit (a break is rare), so it vectorises.
#[inline(always)]
fn rows_within(
    stencil: &GridStencil,
    bounds: &StateBounds,
    state: State<'_>,
    first_row: usize,
    rows: Range<usize>,
) -> bool {
    let (w, h) = (stencil.width, stencil.height);
    let x = state.position;
    let rows = rows.start - first_row..rows.end - first_row;
    let h = h - first_row;
    let particles = rows.start * w..rows.end * w;
    let speed2 = bounds.max_speed_squared();
    let within = x[particles.clone()]
        .iter()
        .zip(&state.velocity[particles])
        .fold(true, |ok, (&p, &v)| ok & StateBounds::particle_within(p, v, speed2));
    if !within || !bounds.checks_stretch() {
        return within;
    }
    let stretch2 = bounds.max_stretch_squared();
    for d in &stencil.directions {
        let (cols, rest) = (d.columns(w), d.class.rest_length);
        for r in rows.start..rows.end.min(h.saturating_sub(d.dr)) {
            let starts = &x[r * w..][cols.clone()];
            let first_end = ((r + d.dr) * w + cols.start).wrapping_add_signed(d.dc);
            let ends = &x[first_end..][..cols.len()];
            let too_long = starts
                .iter()
                .zip(ends)
                .fold(false, |long, (&p, &q)| long | StateBounds::spring_too_long(p, q, rest, stretch2));
            if too_long {
                return false;
            }
        }
    }
    true
}

/// Stage 1: row `r` of the grid, row `source_row` of `state`, as `method` loads it.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn load_row<K: RowMethod>(
    method: &K,
    system: &System,
    state: State<'_>,
    dt: f64,
    source_row: usize,
    r: usize,
    w: usize,
    row: &mut StateRow,
    unchanged: Option<&mut StateRow>,
) {
    row.load(state, source_row, w);
    if !K::RING_HOLDS_STATE {
        if let Some(copy) = unchanged {
            copy.copy_from(row, w);
        }
        method.adjust_row(system, dt, r * w, row.columns_mut(0..w));
    }
}

/// Stage 4: the next state of row `r`, as `method` updates it.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn update_row<K: RowMethod>(
    method: &K,
    system: &System,
    dt: f64,
    first: usize,
    state: Columns<'_>,
    sums: &[Vec<f64>],
    next_x: &mut [DVec3],
    next_v: &mut [DVec3],
) {
    method.update_row(system, dt, first, state, sums, next_x, next_v);
}

/// Stage 4 of a block that keeps its state: [`update_row`], and the next state written over
/// `state` too ([`RowMethod::update_row_kept`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn update_row_kept<K: RowMethod>(
    method: &K,
    system: &System,
    dt: f64,
    first: usize,
    state: ColumnsMut<'_>,
    sums: &[Vec<f64>],
    next_x: &mut [DVec3],
    next_v: &mut [DVec3],
) {
    method.update_row_kept(system, dt, first, state, sums, next_x, next_v);
}

/// Stage 2: the terms of the springs starting on row `r` into the spring ring (zeros for a
/// direction whose springs from row `r` would leave the grid). A halo row (above `first_own`,
/// the block's first row) gets only the directions whose springs reach the block: the others
/// are the block above's, and no row of this block reads them. With `max_stretch_squared`
/// (see [`StateBounds`]), returns whether every spring it computed is short enough; otherwise
/// true.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn spring_rows<K: RowMethod>(
    stencil: &GridStencil,
    method: &K,
    r: usize,
    first_own: usize,
    scratch: &mut BlockScratch,
    max_stretch_squared: Option<f64>,
    wide: bool,
) -> bool {
    let mut within = true;
    let (w, h) = (stencil.width, stencil.height);
    let slot = r % RING;
    let rows = scratch.term_rows;
    for (d, dir) in stencil.directions.iter().enumerate() {
        if r + dir.dr < first_own {
            continue;
        }
        let cols = dir.columns(w);
        let n = cols.len();
        let start = scratch.at(stencil, r, d, 0);
        let region = &mut scratch.springs[start..start + rows * padded(w)];
        let mut out: [&mut [f64]; MAX_CHANNELS * 3] = Default::default();
        for (k, row) in region.chunks_exact_mut(padded(w)).enumerate() {
            out[k] = &mut row[LINE + cols.start..][..n];
        }
        let out = &mut out[..rows];
        if r + dir.dr >= h {
            for row in out.iter_mut() {
                row.fill(0.0);
            }
            continue;
        }
        let b_first = (cols.start as isize + dir.dc) as usize;
        let (a, b) = (&scratch.state[slot], &scratch.state[(r + dir.dr) % RING]);
        match max_stretch_squared {
            Some(stretch2) => {
                let mut longest = f64::NEG_INFINITY;
                spring_row(method, wide, d, a, b, cols, b_first, out, Some(&mut longest));
                within &= !StateBounds::length_squared_too_long(longest, dir.class.rest_length, stretch2);
            }
            None => spring_row(method, wide, d, a, b, cols, b_first, out, None),
        }
    }
    within
}

/// One direction's row of stage 2: the method's AVX-512F form where `wide` and it has one,
/// else its generic form.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn spring_row<K: RowMethod>(
    method: &K,
    wide: bool,
    direction: usize,
    a: &StateRow,
    b: &StateRow,
    cols: Range<usize>,
    b_first: usize,
    out: &mut [&mut [f64]],
    mut longest: Option<&mut f64>,
) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `wide` only in the AVX-512F build of the stage, on a CPU with it (`Wide`).
    if wide && unsafe { method.spring_row_avx512(direction, a, b, cols.clone(), b_first, out, longest.as_deref_mut()) }
    {
        return;
    }
    let _ = wide;
    method.spring_row(direction, a, b, cols, b_first, out, longest);
}

/// Stage 3: the sums of every particle of row `r`, in the stencil's order.
///
/// [`GATHER_GROUP`] entries per pass over the row, each as `s + σ·t` with `σ = ±1` (exact:
/// `−1·t` is `−t` and `s + (−t)` is `s − t`); an entry whose spring row lies above the grid is a
/// zero row.
#[inline(always)]
fn gather_row<K: RowMethod>(stencil: &GridStencil, r: usize, scratch: &mut BlockScratch, wide: bool) {
    let w = stencil.width;
    const ZERO_ROW: usize = usize::MAX;
    let end_channel = K::END_CHANNEL;
    if K::SCALED_TERMS && !stencil.order.is_empty() {
        let mut sums: [&mut [f64]; 6] = scratch_sums(&mut scratch.sums, w);
        for (g, group) in stencil.order.chunks(SCALED_GROUP).enumerate() {
            // Per entry: its two scalar rows, then the three rows of `u` (zeros above the grid).
            let zeros = &scratch.zeros[..w];
            let mut rows: [[&[f64]; 5]; SCALED_GROUP] = [[zeros; 5]; SCALED_GROUP];
            let mut signs = [1.0; SCALED_GROUP];
            for (k, e) in group.iter().enumerate() {
                let dir = stencil.directions[e.direction];
                let (row, shift) = if e.end { (r.checked_sub(dir.dr), -dir.dc) } else { (Some(r), 0) };
                if let Some(row) = row {
                    let first = if e.end { end_channel } else { 0 };
                    let at0 = ring_offset(
                        &scratch.springs,
                        stencil,
                        scratch.term_rows,
                        &scratch.ring_slots,
                        row,
                        e.direction,
                        0,
                    );
                    let at = |term_row: usize| {
                        &scratch.springs[at0 + term_row * padded(w) + (LINE as isize + shift) as usize..][..w]
                    };
                    let channels = K::CHANNELS;
                    rows[k] = [at(first), at(first + 1), at(channels), at(channels + 1), at(channels + 2)];
                    signs[k] = if e.end { -1.0 } else { 1.0 };
                }
            }
            sum_scaled_entries(&mut sums, &rows, &signs, g == 0, wide);
        }
        return;
    }
    // Each entry's first term row (channel 0, x) in the ring, from the entry's column 0: the
    // same for every sum, so found once a row.
    let mut entry_at = [ZERO_ROW; MAX_ENTRIES];
    for (at, e) in entry_at.iter_mut().zip(&stencil.order) {
        let dir = stencil.directions[e.direction];
        let (row, shift) = if e.end { (r.checked_sub(dir.dr), -dir.dc) } else { (Some(r), 0) };
        if let Some(row) = row {
            let first =
                ring_offset(&scratch.springs, stencil, scratch.term_rows, &scratch.ring_slots, row, e.direction, 0);
            *at = first + (LINE as isize + shift) as usize;
        }
    }
    for (k_sum, sum) in scratch.sums.iter_mut().enumerate() {
        let sum = &mut sum[..w];
        if stencil.order.is_empty() {
            sum.fill(0.0);
        }
        let (term, axis) = (k_sum / 3, k_sum % 3);
        for (g, group) in stencil.order.chunks(GATHER_GROUP).enumerate() {
            let mut starts = [ZERO_ROW; GATHER_GROUP];
            let mut signs = [1.0; GATHER_GROUP];
            for (k, e) in group.iter().enumerate() {
                let at = entry_at[g * GATHER_GROUP + k];
                if at != ZERO_ROW {
                    let channel = if e.end { end_channel + term } else { term };
                    starts[k] = at + (channel * 3 + axis) * padded(w);
                    signs[k] = if e.end { -1.0 } else { 1.0 };
                }
            }
            let (springs, zeros) = (&scratch.springs, &scratch.zeros[..w]);
            let row = |k: usize| if starts[k] == ZERO_ROW { zeros } else { &springs[starts[k]..][..w] };
            let t: [&[f64]; GATHER_GROUP] = std::array::from_fn(row);
            sum_entries(sum, &t, &signs, g == 0);
        }
    }
}

/// The six sum rows `[sum][axis]` of a method with two sums, each cut to `n` columns.
#[inline(always)]
fn scratch_sums(sums: &mut [Vec<f64>], n: usize) -> [&mut [f64]; 6] {
    let [a, b, c, d, e, f] = sums else { unreachable!("two sums of three axes") };
    [&mut a[..n], &mut b[..n], &mut c[..n], &mut d[..n], &mut e[..n], &mut f[..n]]
}

/// [`sum_entries`] for scaled terms ([`RowMethod::SCALED_TERMS`]): with `rows[k]` entry `k`'s
/// `[s₀, s₁, u_x, u_y, u_z]` rows, sum row `3j + a` gets `± s_j · u_a` for each entry in order
/// (from `+0` for the `first` group), the product the spring stage of an unscaled method would
/// have stored. With `wide`, the sign
/// patterns of the built-in cloths run the AVX-512F kernel (`scaled_gather_avx512`).
#[inline(always)]
fn sum_scaled_entries(
    sums: &mut [&mut [f64]; 6],
    rows: &[[&[f64]; 5]; SCALED_GROUP],
    signs: &[f64; SCALED_GROUP],
    first: bool,
    wide: bool,
) {
    let negative = (0..SCALED_GROUP).filter(|&k| signs[k] < 0.0).fold(0, |mask, k| mask | 1 << k);
    match (negative, first) {
        // Structural, shear and bend springs (end, end, start, start each), and the first two.
        (0b0011_0011_0011, true) => sum_scaled_group::<0b0011_0011_0011, true>(sums, rows, wide),
        (0b0011_0011, true) => sum_scaled_group::<0b0011_0011, true>(sums, rows, wide),
        (_, true) => sum_scaled_group_signed::<true>(sums, rows, signs),
        (_, false) => sum_scaled_group_signed::<false>(sums, rows, signs),
    }
}

/// [`sum_scaled_entries`] for one sign pattern: `−` where bit `k` of `NEGATIVE` is set. With
/// `wide`, the whole chunks of columns run the AVX-512F kernel; the rest (all of them without
/// it) run in chunks of [`CHUNK`] through fixed-size arrays, then one by one.
#[inline(always)]
fn sum_scaled_group<const NEGATIVE: u32, const FROM_ZERO: bool>(
    sums: &mut [&mut [f64]; 6],
    rows: &[[&[f64]; 5]; SCALED_GROUP],
    wide: bool,
) {
    let n = sums[0].len();
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if wide {
        // SAFETY: `wide` only in the AVX-512F build of the stage, on a CPU with it (`Wide`).
        done = unsafe { super::scaled_gather_avx512::scaled_group::<NEGATIVE, FROM_ZERO>(sums, rows) };
    }
    let _ = wide;
    let whole = n - n % CHUNK;
    for c in (done..whole).step_by(CHUNK) {
        scaled_columns::<NEGATIVE, FROM_ZERO, CHUNK>(sums, rows, c);
    }
    for c in whole.max(done)..n {
        scaled_columns::<NEGATIVE, FROM_ZERO, 1>(sums, rows, c);
    }
}

/// Columns `c..c + L` of [`sum_scaled_group`].
#[inline(always)]
fn scaled_columns<const NEGATIVE: u32, const FROM_ZERO: bool, const L: usize>(
    sums: &mut [&mut [f64]; 6],
    rows: &[[&[f64]; 5]; SCALED_GROUP],
    c: usize,
) {
    let lanes = |row: &[f64]| -> [f64; L] { row[c..c + L].try_into().expect("L columns") };
    let mut acc: [[f64; L]; 6] = if FROM_ZERO { [[0.0; L]; 6] } else { std::array::from_fn(|j| lanes(&sums[j][..])) };
    for (k, entry) in rows.iter().enumerate() {
        let [s0, s1, ux, uy, uz] = entry.map(lanes);
        let (scalars, axes) = ([s0, s1], [ux, uy, uz]);
        let negative = NEGATIVE >> k & 1 == 1;
        for j in 0..2 {
            for a in 0..3 {
                for l in 0..L {
                    let term = scalars[j][l] * axes[a][l];
                    if negative {
                        acc[3 * j + a][l] -= term;
                    } else {
                        acc[3 * j + a][l] += term;
                    }
                }
            }
        }
    }
    for (sum, values) in sums.iter_mut().zip(acc) {
        sum[c..c + L].copy_from_slice(&values);
    }
}

/// [`sum_scaled_entries`] for any sign pattern: `+ σ_k · (s · u)`.
#[inline(always)]
fn sum_scaled_group_signed<const FROM_ZERO: bool>(
    sums: &mut [&mut [f64]; 6],
    rows: &[[&[f64]; 5]; SCALED_GROUP],
    signs: &[f64; SCALED_GROUP],
) {
    let n = sums[0].len();
    for c in 0..n {
        let mut acc: [f64; 6] = if FROM_ZERO { [0.0; 6] } else { std::array::from_fn(|j| sums[j][c]) };
        for (entry, sign) in rows.iter().zip(signs) {
            for j in 0..2 {
                for a in 0..3 {
                    acc[3 * j + a] += sign * (entry[j][c] * entry[2 + a][c]);
                }
            }
        }
        for (sum, value) in sums.iter_mut().zip(acc) {
            sum[c] = value;
        }
    }
}

/// `sum ± t[k]` for each entry `k` of a group in order, from `+0` for the `first` group (a
/// sum is `0 + t₁ + t₂ + …`) or from `sum`.
#[inline(always)]
fn sum_entries(sum: &mut [f64], t: &[&[f64]; GATHER_GROUP], signs: &[f64; GATHER_GROUP], first: bool) {
    let negative = (0..GATHER_GROUP).filter(|&k| signs[k] < 0.0).fold(0, |mask, k| mask | 1 << k);
    // The sign patterns of the built-in cloths' order (structural, shear, bend, each as end,
    // end, start, start) get their own loops: a subtraction is one operation, a
    // multiplication by −1 and an addition two.
    match (negative, first) {
        (0b11_0011, true) => sum_group::<0b11_0011, true>(sum, t),
        (0b11_0011, false) => sum_group::<0b11_0011, false>(sum, t),
        (0b00_1100, true) => sum_group::<0b00_1100, true>(sum, t),
        (0b00_1100, false) => sum_group::<0b00_1100, false>(sum, t),
        (_, true) => sum_group_signed::<true>(sum, t, signs),
        (_, false) => sum_group_signed::<false>(sum, t, signs),
    }
}

/// `sum[c] ± t[k][c]` for each entry `k` in order, `−` where bit `k` of `NEGATIVE` is set;
/// from `+0` instead of `sum[c]` when `FROM_ZERO`.
#[inline(always)]
fn sum_group<const NEGATIVE: u32, const FROM_ZERO: bool>(sum: &mut [f64], t: &[&[f64]; GATHER_GROUP]) {
    for c in 0..sum.len() {
        let mut s = if FROM_ZERO { 0.0 } else { sum[c] };
        for (k, t) in t.iter().enumerate() {
            if NEGATIVE >> k & 1 == 1 {
                s -= t[c];
            } else {
                s += t[c];
            }
        }
        sum[c] = s;
    }
}

/// `sum[c] + σ_k·t[k][c]` for each entry `k` in order: any sign pattern (from `+0` when
/// `FROM_ZERO`).
#[inline(always)]
fn sum_group_signed<const FROM_ZERO: bool>(sum: &mut [f64], t: &[&[f64]; GATHER_GROUP], signs: &[f64; GATHER_GROUP]) {
    for c in 0..sum.len() {
        let mut s = if FROM_ZERO { 0.0 } else { sum[c] };
        for k in 0..GATHER_GROUP {
            s += signs[k] * t[k][c];
        }
        sum[c] = s;
    }
}

/// Entries summed per pass of [`gather_row`].
const GATHER_GROUP: usize = 6;

/// Entries summed per pass for scaled terms: every entry of the built-in cloths' order at once,
/// so that a row's sums are set up and written once.
pub(crate) const SCALED_GROUP: usize = 12;

/// Checks that blocks stepped whole give the bits of blocks stepped row by row for `method`
/// (whose per-direction data must cover six directions, and whose per-particle data, 2000
/// particles): on cloths of odd and even widths, one with the bend springs left out, on 1, 2
/// and 3 threads (uneven blocks), by `step` and by `steps_within`, whose verdict on bounds that
/// break must agree too (part-way, for the reference); several blocks both meeting at a barrier
/// and handing off.
#[cfg(test)]
pub(crate) fn assert_whole_blocks_match<K: RowMethod>(method: &K) {
    for mut sys in test_cloths() {
        for (p, v) in sys.particles.velocity.iter_mut().enumerate() {
            *v = DVec3::new((p as f64 * 0.37).sin(), (p as f64 * 0.11).cos(), 0.2);
        }
        sys.particles.external_force[3] = DVec3::new(0.5, -2.0, 0.25);
        let dt = 2e-3;
        // Speeds start below 1.5 m/s: gravity raises them past it part-way through the
        // reference's run; the learnt test models break it at once.
        let bounds = StateBounds { max_speed: 1.5, max_stretch_ratio: 10.0 };
        let run = |whole: bool, hand_off: bool, threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut s = sys.clone();
                let mut runner = runner_for::<K>(&s, crate::stepper::Strategy::Stencil).unwrap().unwrap();
                runner.set_whole_blocks(whole);
                runner.set_hand_off(hand_off);
                for _ in 0..3 {
                    runner.step(Isa::detect(), method, &mut s, dt);
                }
                runner.steps(Isa::detect(), method, &mut s, dt, 4);
                let mut broken = s.clone();
                let verdict = runner.steps_within(Isa::detect(), method, &mut broken, dt, 400, Some(&bounds));
                (s, broken, verdict)
            })
        };
        let bits = bits_of;
        let (rows, rows_broken, rows_verdict) = run(false, false, 1);
        assert!(rows_verdict.is_some(), "the bound breaks");
        for (threads, hand_off) in [(1, false), (2, false), (3, false), (2, true), (3, true)] {
            let (whole, whole_broken, verdict) = run(true, hand_off, threads);
            let case = format!("{} particles, {threads} threads, hand-off {hand_off}", sys.len());
            assert_eq!(bits(&whole), bits(&rows), "{case}");
            assert_eq!(verdict, rows_verdict, "{case}");
            assert_eq!(bits(&whole_broken), bits(&rows_broken), "{case}");
        }
    }
}

/// Checks that stepping two steps at a time ([`step_pair_block`], with the compact ring) gives
/// the bits of stepping one at a time for `method` (per-direction data for six directions,
/// per-particle data for 2000 particles): on the cloths of [`assert_whole_blocks_match`], on 1,
/// 2 and 3 threads, streamed or not, for odd and even counts of `steps`, and for
/// `steps_within` with bounds that break at even and at odd steps of the run (where the
/// intermediate state, only handed on between the sweeps, must be stepped again).
#[cfg(test)]
pub(crate) fn assert_pairs_match<K: RowMethod>(method: &K) {
    let mut parities = [false; 2];
    for mut sys in test_cloths() {
        for (p, v) in sys.particles.velocity.iter_mut().enumerate() {
            *v = DVec3::new((p as f64 * 0.37).sin(), (p as f64 * 0.11).cos(), 0.2);
        }
        sys.particles.external_force[3] = DVec3::new(0.5, -2.0, 0.25);
        let dt = 2e-3;
        let run = |pairs: bool, stream: bool, threads: usize, lead: usize, max_speed: f64| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut s = sys.clone();
                let mut runner = runner_for::<K>(&s, crate::stepper::Strategy::Stencil).unwrap().unwrap();
                runner.set_whole_blocks(false);
                runner.set_pairs(pairs);
                runner.set_streaming(stream);
                runner.steps(Isa::detect(), method, &mut s, dt, lead);
                let mut broken = s.clone();
                let bounds = StateBounds { max_speed, max_stretch_ratio: max_speed.max(10.0) };
                let verdict = runner.steps_within(Isa::detect(), method, &mut broken, dt, 400, Some(&bounds));
                runner.steps(Isa::detect(), method, &mut s, dt, 4);
                (bits_of(&s), bits_of(&broken), verdict)
            })
        };
        for lead in [5, 6] {
            // Gravity breaks the lower speeds part-way through the reference's run; the
            // superposed test model grows tenfold a step and breaks the higher ones.
            for max_speed in [1.5, 1.6, 1.8, 2.5, 1e3, 1e4, 1e6] {
                let single = run(false, false, 1, lead, max_speed);
                if let Some(k) = single.2 {
                    parities[k % 2] |= k > 0;
                }
                for (threads, stream) in [(1, false), (2, false), (3, false), (1, true), (2, true)] {
                    let case = format!(
                        "{} particles, {threads} threads, stream {stream}, {lead} steps first, max speed {max_speed}",
                        sys.len()
                    );
                    assert_eq!(run(true, stream, threads, lead, max_speed), single, "{case}");
                }
            }
        }
    }
    assert_eq!(parities, [true, true], "the bounds break at even and odd steps past the first");
}

/// The cloths the stencil's equivalence checks run on: odd and even widths, narrow and wide
/// blocks, and one without its bend springs (the other sign patterns of the gather).
#[cfg(test)]
fn test_cloths() -> Vec<System> {
    use crate::system::Springs;
    let full = |name: &str| crate::scene::load(name).unwrap().build().unwrap();
    let unbent = {
        let sys = full("cloth-21x30");
        let (sp, mut kept) = (&sys.springs, Springs::default());
        for s in 0..sp.len() {
            let (i, j) = (sp.i[s] as usize, sp.j[s] as usize);
            if (i / 21).abs_diff(j / 21) < 2 && (i % 21).abs_diff(j % 21) < 2 {
                kept.push(i, j, sp.rest_length[s], sp.stiffness[s], sp.damping[s]);
            }
        }
        System::new(sys.particles.clone(), kept, sys.gravity, sys.topology).unwrap()
    };
    vec![full("cloth-37x23"), full("warp-cloth-32"), full("cloth-64x24"), unbent]
}

/// The bits of a system's positions and velocities.
#[cfg(test)]
fn bits_of(s: &System) -> Vec<[u64; 3]> {
    let (x, v) = (&s.particles.position, &s.particles.velocity);
    x.iter().chain(v).map(|p| p.to_array().map(f64::to_bits)).collect()
}

/// Checks that `method`'s AVX-512F spring rows give the bits of its generic ones, and the same
/// longest spring, on rows of 1 to 40 springs with random states, some holding a NaN or an
/// infinity (nothing to check on a CPU without AVX-512F).
#[cfg(all(test, target_arch = "x86_64"))]
pub(crate) fn assert_avx512_spring_rows_match<K: RowMethod>(method: &K, directions: usize) {
    if !std::arch::is_x86_feature_detected!("avx512f") {
        return;
    }
    let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
    let mut random = move || {
        seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (seed >> 11) as f64 / (1_u64 << 53) as f64 * 2.0 - 1.0
    };
    let same = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
    for n in 1..=40 {
        for special in [None, Some(f64::NAN), Some(f64::INFINITY)] {
            let w = n + 4;
            let mut row = |dy: f64| StateRow {
                x: [
                    (0..w).map(|c| c as f64 + 0.1 * random()).collect(),
                    (0..w).map(|_| dy + 0.1 * random()).collect(),
                    (0..w).map(|_| 0.3 * random()).collect(),
                ],
                v: std::array::from_fn(|_| (0..w).map(|_| random()).collect()),
            };
            let (mut a, b) = (row(0.0), row(-1.0));
            if let Some(value) = special {
                a.x[1][n / 2 + 1] = value;
            }
            for direction in 0..directions {
                let rows = K::TERM_ROWS;
                let (mut generic, mut wide) = (vec![vec![0.0; n]; rows], vec![vec![0.0; n]; rows]);
                let (mut longest_generic, mut longest_wide) = (-1.0, -1.0);
                let mut out: Vec<&mut [f64]> = generic.iter_mut().map(|r| &mut r[..]).collect();
                method.spring_row(direction, &a, &b, 1..1 + n, 2, &mut out, Some(&mut longest_generic));
                let mut out: Vec<&mut [f64]> = wide.iter_mut().map(|r| &mut r[..]).collect();
                // SAFETY: the CPU has AVX-512F (checked above).
                let done = unsafe {
                    method.spring_row_avx512(direction, &a, &b, 1..1 + n, 2, &mut out, Some(&mut longest_wide))
                };
                assert_eq!(done, n >= CHUNK, "a row of {n} springs");
                if done {
                    for (k, (g, v)) in generic.iter().zip(&wide).enumerate() {
                        for c in 0..n {
                            assert!(
                                same(g[c], v[c]),
                                "n {n}, {special:?}, direction {direction}, row {k}, column {c}: {} against {}",
                                g[c],
                                v[c]
                            );
                        }
                    }
                    assert!(same(longest_generic, longest_wide), "longest: {longest_generic} against {longest_wide}");
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene;
    use crate::system::Springs;

    fn cloth(name: &str) -> System {
        scene::load(name).unwrap().build().unwrap()
    }

    /// The system with its springs replaced by `springs`.
    fn with_springs(sys: &System, springs: Springs) -> System {
        System::new(sys.particles.clone(), springs, sys.gravity, sys.topology).unwrap()
    }

    fn spring_list(sys: &System, order: impl Iterator<Item = usize>) -> Springs {
        let sp = &sys.springs;
        let mut out = Springs::default();
        for s in order {
            out.push(sp.i[s] as usize, sp.j[s] as usize, sp.rest_length[s], sp.stiffness[s], sp.damping[s]);
        }
        out
    }

    /// Timing the stages changes no bit of the steps, and times every stage.
    #[test]
    fn timed_stages_give_the_same_bits() {
        use crate::stepper::{SemiImplicitEuler, Stepper};
        let mut sys = cloth("cloth-40x30");
        for (p, v) in sys.particles.velocity.iter_mut().enumerate() {
            *v = DVec3::new((p as f64 * 0.37).sin(), 0.1, (p as f64 * 0.11).cos());
        }
        let run = |timed: bool| {
            let mut s = sys.clone();
            let mut stepper = SemiImplicitEuler::default();
            stepper.prepare(&s, 1e-3).unwrap();
            assert!(stepper.time_stages(timed));
            let bounds = StateBounds { max_speed: 1e3, max_stretch_ratio: 10.0 };
            assert_eq!(stepper.steps_within(&mut s, 1e-3, 9, Some(&bounds)), None);
            stepper.steps(&mut s, 1e-3, 4);
            (s, stepper.stage_times().unwrap())
        };
        let ((plain, untimed), (timed, times)) = (run(false), run(true));
        assert_eq!(untimed, StageTimes::default());
        assert!(
            [times.load, times.springs, times.gather, times.update, times.check].iter().all(|&t| t > 0.0),
            "{times:?}"
        );
        let bits = |s: &System| s.particles.position.iter().map(|x| x.to_array().map(f64::to_bits)).collect::<Vec<_>>();
        assert_eq!(bits(&plain), bits(&timed));
    }

    /// Stepping allocates nothing: on 1 and 2 threads, row by row, whole, and in pairs of steps
    /// (streamed), for single steps and frames (`steps`, with and without bounds). On one thread
    /// nothing is allocated at all; on two, rayon's `broadcast` allocates once a frame, never
    /// once a step: a frame of 64 steps makes fewer than 16 allocations.
    #[test]
    fn steps_allocate_nothing() {
        use crate::alloc_count::{during, watch, watched_pool};
        use crate::stepper::semi_implicit_euler::SpringForceRows;
        let _counting = watch();
        let sys = cloth("cloth-37x23");
        let bounds = StateBounds { max_speed: 1e9, max_stretch_ratio: 1e9 };
        for threads in [1, 2] {
            // One pool for all modes: a pool's threads, as they end, allocate too.
            let pool = watched_pool(threads);
            for mode in ["rows", "whole", "pairs"] {
                pool.install(|| {
                    let mut s = sys.clone();
                    let mut runner =
                        runner_for::<SpringForceRows>(&s, crate::stepper::Strategy::Stencil).unwrap().unwrap();
                    runner.set_whole_blocks(mode == "whole");
                    runner.set_pairs(mode == "pairs");
                    runner.set_streaming(mode == "pairs");
                    let method = SpringForceRows { classes: runner.stencil().classes() };
                    let isa = Isa::detect();
                    runner.steps(isa, &method, &mut s, 1e-3, 4);
                    let frame = during(|| runner.steps(isa, &method, &mut s, 1e-3, 64));
                    let guarded = during(|| {
                        let _ = runner.steps_within(isa, &method, &mut s, 1e-3, 64, Some(&bounds));
                    });
                    let single = during(|| runner.step(isa, &method, &mut s, 1e-3));
                    let case = format!("{threads} threads, {mode}: {frame}, {guarded} and {single} allocations");
                    let most = if threads == 1 { 0 } else { 15 };
                    assert!(frame <= most && guarded <= most, "{case}");
                    assert!(threads > 1 || single == 0, "{case}");
                });
            }
        }
    }

    /// The CPUID bit read for PREFETCHW is the one Linux reports as `3dnowprefetch`.
    #[cfg(all(target_arch = "x86_64", target_os = "linux"))]
    #[test]
    fn prefetchw_detection_agrees_with_the_kernel() {
        let Ok(cpuinfo) = std::fs::read_to_string("/proc/cpuinfo") else { return };
        let Some(flags) = cpuinfo.lines().find(|l| l.starts_with("flags")) else { return };
        let kernel = flags.split_whitespace().any(|f| f == "3dnowprefetch");
        assert_eq!(has_prefetchw(), kernel, "CPUID 8000_0001h ECX bit 8 against /proc/cpuinfo");
        assert_eq!(has_prefetchw(), kernel, "the cached answer");
    }

    /// Both ring layouts keep apart the spring rows the gather of a row reads (rows `r − dr`
    /// to `r` of each direction), in slots inside the ring, across the slots' period.
    #[test]
    fn ring_slots_keep_every_live_spring_row_apart() {
        let stencil = GridStencil::detect(&cloth("warp-cloth-32")).unwrap();
        for (compact, slots) in [(false, 18), (true, 11)] {
            let table = ring_slot_table(&stencil, compact);
            for r in MAX_ROW_OFFSET..40 {
                let mut live: Vec<usize> = (stencil.directions.iter().enumerate())
                    .flat_map(|(d, dir)| (r - dir.dr..=r).map(move |q| (d, q)))
                    .map(|(d, q)| table[d][q % SLOT_PERIOD])
                    .collect();
                let count = live.len();
                live.sort_unstable();
                live.dedup();
                assert_eq!(live.len(), count, "row {r}, compact {compact}: a slot holds two live rows");
                assert!(live.iter().all(|&slot| slot < slots), "row {r}, compact {compact}: {live:?}");
            }
        }
    }

    #[test]
    fn a_full_cloth_has_six_offsets_and_twelve_entries() {
        let st = GridStencil::detect(&cloth("cloth-12x9")).unwrap();
        assert_eq!((st.width, st.height), (12, 9));
        let mut offsets: Vec<_> = st.directions.iter().map(|d| (d.dr, d.dc)).collect();
        offsets.sort();
        assert_eq!(offsets, [(0, 1), (0, 2), (1, -1), (1, 0), (1, 1), (2, 0)]);
        assert_eq!(st.order.len(), 12);
    }

    #[test]
    fn every_reason_to_refuse_a_stencil_is_named() {
        let sys = cloth("cloth-12x9");
        let n = sys.springs.len();
        let mut points = sys.clone();
        points.topology = Topology::Points;
        let missing = with_springs(&sys, spring_list(&sys, 1..n));
        let repeated = with_springs(&sys, spring_list(&sys, (0..n).chain([7])));
        // A spring that reaches three columns.
        let mut far = spring_list(&sys, 0..n);
        far.push(0, 3, 0.3, 1.0, 0.0);
        let far = with_springs(&sys, far);
        // Interleave the spring list so that particles list their springs in different orders.
        let shuffled = with_springs(&sys, spring_list(&sys, (0..n).map(|s| (s * 7919) % n)));
        for (what, system, reason) in [
            ("points", points, "not a grid"),
            ("missing", missing, "not one at each"),
            ("repeated", repeated, "repeats a spring"),
            ("far", far, "spans the offset (0, 3)"),
            ("shuffled", shuffled, "in another order"),
        ] {
            let err = GridStencil::detect(&system).unwrap_err();
            assert!(err.contains(reason), "{what}: {err}");
        }
    }

    #[test]
    fn a_reversed_spring_list_still_has_a_stencil_in_the_reversed_order() {
        let sys = cloth("cloth-12x9");
        let forward = GridStencil::detect(&sys).unwrap();
        let reversed = GridStencil::detect(&with_springs(&sys, spring_list(&sys, (0..sys.springs.len()).rev())))
            .expect("one common order, reversed");
        let key = |st: &GridStencil| {
            st.order
                .iter()
                .map(|e| (st.directions[e.direction].dr, st.directions[e.direction].dc, e.end))
                .collect::<Vec<_>>()
        };
        let mut back = key(&reversed);
        back.reverse();
        assert_eq!(key(&forward), back);
    }

    /// A method whose update panics on one particle of the second block.
    struct PanicsOnRow(usize);

    impl RowMethod for PanicsOnRow {
        const CHANNELS: usize = 1;
        const END_CHANNEL: usize = 0;
        const SUMS: usize = 1;
        fn spring_row(
            &self,
            _: usize,
            _: &StateRow,
            _: &StateRow,
            _: std::ops::Range<usize>,
            _: usize,
            out: &mut [&mut [f64]],
            _: Option<&mut f64>,
        ) {
            for row in out.iter_mut() {
                row.fill(0.0);
            }
        }
        #[allow(clippy::too_many_arguments)]
        fn update_row(
            &self,
            _: &System,
            _: f64,
            first: usize,
            _: Columns<'_>,
            _: &[Vec<f64>],
            x: &mut [DVec3],
            v: &mut [DVec3],
        ) {
            assert!(!(first..first + x.len()).contains(&self.0), "a bug at particle {}", self.0);
            x.fill(DVec3::ONE);
            v.fill(DVec3::ZERO);
        }
    }

    /// A panic in one thread of `steps` reaches the caller (the other thread leaves the
    /// barrier instead of spinning forever), and the system keeps its state buffers.
    #[test]
    fn a_panic_inside_steps_reaches_the_caller_and_the_state_stays() {
        let mut sys = cloth("warp-cloth-32");
        let n = sys.len();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let outcome = pool.install(|| {
            let mut runner = runner_for::<PanicsOnRow>(&sys, crate::stepper::Strategy::Stencil).unwrap().unwrap();
            assert!(runner.blocks.len() == 2, "two blocks on two threads");
            // A particle of the second block's fourth row.
            let particle = (runner.block_rows + 3) * 32 + 5;
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                runner.steps(Isa::detect(), &PanicsOnRow(particle), &mut sys, 1e-3, 5);
            }))
        });
        assert!(outcome.is_err(), "the panic reaches the caller");
        assert_eq!((sys.particles.position.len(), sys.particles.velocity.len()), (n, n));
    }

    /// A block's border rows: the first and last two where a neighbour reads them, apart from
    /// its other rows, for blocks at the top, in the middle, at the bottom, and short.
    #[test]
    fn border_rows_come_first_where_a_neighbour_reads_them() {
        assert_eq!(border_first(0..16, 0, 2), [0..0, 14..16, 0..14]);
        assert_eq!(border_first(16..32, 1, 2), [16..18, 32..32, 18..32]);
        assert_eq!(border_first(8..16, 1, 3), [8..10, 14..16, 10..14]);
        // A last block of one row: all border.
        assert_eq!(border_first(16..17, 2, 3), [16..17, 17..17, 17..17]);
        // One block alone has no neighbour.
        assert_eq!(border_first(0..9, 0, 1), [0..0, 9..9, 0..9]);
        for (own, b, count) in [(0..16, 0, 2), (8..16, 1, 3), (16..17, 2, 3), (24..27, 3, 4)] {
            let [top, bottom, rest] = border_first(own.clone(), b, count);
            let mut rows: Vec<usize> = top.chain(rest).chain(bottom).collect();
            rows.sort_unstable();
            assert_eq!(rows, own.collect::<Vec<_>>(), "every row once");
        }
    }

    /// Where blocks hand off, a break that one block alone finds (a particle pushed past the
    /// speed bound, in the first, the middle or the last of three blocks) stops every block after
    /// the same step, the neighbours' neighbours too, with the state of a single thread.
    #[test]
    fn a_break_one_block_finds_stops_every_block_after_the_same_step() {
        use crate::stepper::semi_implicit_euler::SpringForceRows;
        let bounds = StateBounds { max_speed: 3.0, max_stretch_ratio: 10.0 };
        for particle in [64 * 3 + 5, 64 * 12 + 40, 64 * 21 + 60] {
            let mut sys = cloth("cloth-64x24");
            sys.particles.external_force[particle] = DVec3::new(0.0, 0.0, 40.0);
            let run = |threads: usize, whole_hand_off: bool| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                pool.install(|| {
                    let mut s = sys.clone();
                    let mut runner =
                        runner_for::<SpringForceRows>(&s, crate::stepper::Strategy::Stencil).unwrap().unwrap();
                    runner.set_whole_blocks(whole_hand_off);
                    runner.set_hand_off(whole_hand_off);
                    assert_eq!(runner.hands_off(), whole_hand_off && threads > 1);
                    let method = SpringForceRows { classes: runner.stencil().classes() };
                    let verdict = runner.steps_within(Isa::detect(), &method, &mut s, 2e-3, 200, Some(&bounds));
                    (bits_of(&s), verdict, runner.blocks.len())
                })
            };
            let (alone, alone_verdict, _) = run(1, false);
            assert!(alone_verdict.is_some_and(|k| k > 2), "particle {particle}: the bound breaks part-way");
            let (handed, verdict, blocks) = run(3, true);
            assert_eq!(blocks, 3, "three blocks");
            assert_eq!(verdict, alone_verdict, "particle {particle}");
            assert!(handed == alone, "particle {particle}: the state kept");
        }
    }

    /// Small blocks stepped whole hand off on several threads (`warp-cloth-32` on two); larger
    /// blocks, one block, and blocks stepped row by row meet at the barrier.
    #[test]
    fn small_whole_blocks_on_several_threads_hand_off() {
        use crate::stepper::semi_implicit_euler::SpringForceRows;
        let runner_on = |name: &str, threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| runner_for::<SpringForceRows>(&cloth(name), crate::stepper::Strategy::Stencil))
                .unwrap()
                .unwrap()
        };
        assert!(runner_on("warp-cloth-32", 2).hands_off());
        assert!(!runner_on("warp-cloth-32", 1).hands_off());
        assert!(!runner_on("warp-cloth-64", 2).hands_off(), "blocks of 2048 particles");
        let mut rows = runner_on("warp-cloth-32", 2);
        rows.set_whole_blocks(false);
        assert!(!rows.hands_off());
    }

    /// Which blocks are stepped whole: short rows that fit, wider rows whose ring would leave
    /// the L1 cache, and any block whose scratch fits [`WHOLE_BLOCK_KEPT_MAX_BYTES`]; never a
    /// grid too large for the L2 cache.
    #[test]
    fn small_blocks_with_short_rows_a_large_ring_or_a_kept_state_are_stepped_whole() {
        use crate::stepper::semi_implicit_euler::SpringForceRows;
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        #[derive(Clone, Copy)]
        enum Method {
            Reference,
            FourChannels,
        }
        let whole = |name: &str, method: Method| {
            let sys = cloth(name);
            pool.install(|| {
                let stencil = GridStencil::detect(&sys).unwrap();
                match method {
                    Method::Reference => StencilRunner::new::<SpringForceRows>(&sys, stencil).whole_blocks(),
                    // Four unscaled channels: twelve rows a spring, the largest ring.
                    Method::FourChannels => StencilRunner::new::<FourChannels>(&sys, stencil).whole_blocks(),
                }
            })
        };
        assert!(whole("warp-cloth-32", Method::Reference), "32 wide");
        assert!(whole("cloth-48x48", Method::Reference), "48 wide, a 22 KB ring, kept: 0.5 MB");
        assert!(whole("warp-cloth-64", Method::Reference), "64 wide, a 35 KB ring, kept: 0.95 MB");
        assert!(!whole("cloth-80x80", Method::Reference), "80 wide, a 43 KB ring, kept but 1.5 MB");
        assert!(whole("cloth-64x12", Method::FourChannels), "64 wide, a 138 KB ring, 12 rows");
        assert!(!whole("warp-cloth-64", Method::FourChannels), "64 × 64 with four channels: 2.9 MB");
        assert!(!whole("warp-cloth-128", Method::Reference), "128 × 128: 1.9 MB");
    }

    /// A method with the averaged assembly's channel counts, for sizing its scratch.
    struct FourChannels;

    impl RowMethod for FourChannels {
        const CHANNELS: usize = 4;
        const END_CHANNEL: usize = 2;
        const SUMS: usize = 2;
        fn spring_row(
            &self,
            _: usize,
            _: &StateRow,
            _: &StateRow,
            _: std::ops::Range<usize>,
            _: usize,
            _: &mut [&mut [f64]],
            _: Option<&mut f64>,
        ) {
            unreachable!("only sized")
        }
        #[allow(clippy::too_many_arguments)]
        fn update_row(
            &self,
            _: &System,
            _: f64,
            _: usize,
            _: Columns<'_>,
            _: &[Vec<f64>],
            _: &mut [DVec3],
            _: &mut [DVec3],
        ) {
            unreachable!("only sized")
        }
    }

    #[test]
    fn blocks_cover_the_grid_and_respect_the_minimum_size() {
        for (w, h, threads) in [(128, 128, 2), (32, 32, 2), (1024, 1024, 2), (70, 40, 3), (5, 3, 8)] {
            let (rows, count) = blocks(w, h, threads);
            assert!(rows * count >= h && rows * (count - 1) < h, "{w}x{h}: {rows} x {count}");
            assert!(count == 1 || rows * w >= MIN_BLOCK_PARTICLES, "{w}x{h}: blocks of {rows} rows");
        }
        assert_eq!(blocks(32, 32, 2), (16, 2), "a 32² cloth is two blocks of 512 particles");
        assert_eq!(blocks(16, 16, 2).1, 1, "a 16² cloth is one block");
        assert_eq!(blocks(128, 128, 2), (64, 2));
    }
}
