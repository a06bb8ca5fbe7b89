//! What a stepping method gives the stencil engine ([`RowMethod`]).

use super::rows::{Columns, ColumnsMut, StateRow};
use crate::system::System;
use glam::DVec3;

/// A stepping method the stencil engine can run: per-spring vector terms, summed per
/// particle, then a per-particle update. Every method must reproduce its simple path's
/// operations (see the module docs).
pub trait RowMethod: Sync {
    /// Whether [`RowMethod::adjust_row`] leaves the rows as they are (a copy of the state),
    /// so that [`StencilRunner::steps_within`](super::StencilRunner::steps_within) can check the state in the ring,
    /// as it is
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
    /// also the largest `|x_a − x_b|²` (both through [`spring_terms`](super::spring_terms)).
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
    /// intrinsics (see `src/stepper/grid_stencil/spring_rows_avx512.rs`). Returns false, having done nothing,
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

    /// Stage 2 on a CPU with AVX2, in the stages' AVX2 build: [`RowMethod::spring_row`]'s terms
    /// written with intrinsics, four springs per instruction. Returns false, having done
    /// nothing, where the method has no such form (the default: the generic form compiled for
    /// AVX2 runs) or the row is too short.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn spring_row_avx2(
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
