//! The stages' baseline, AVX2 and AVX-512F builds and the dispatch between them ([`Wide`]), and the
//! stages of one row: load, springs and update.

use super::bounds::{ring_particles_within, ring_springs_within, rows_within};
use super::gather::gather_row;
use super::whole::{gather_block, load_block, spring_block};
use super::{
    detect::GridStencil,
    method::RowMethod,
    rows::{Columns, ColumnsMut, State, StateRow},
    scratch::{padded, BlockScratch, WholeBlock, LINE, MAX_CHANNELS},
    RING,
};
use crate::stepper::isa;
use crate::stepper::isa::Isa;
use crate::stepper::StateBounds;
use crate::system::System;
use glam::DVec3;
use std::ops::Range;

/// Which build of the stages runs: chosen once from the stepper's [`Isa`] ([`Wide::detect`]),
/// and only ever a build the CPU has.
///
/// Each stage is one generic function compiled three times ([`stage!`]): for the baseline
/// target (SSE2), under `#[target_feature(enable = "avx2")]` (four `f64` lanes, no FMA: a
/// fused multiply-add would round once where the reference rounds twice) and under
/// `avx2,avx512f` (eight lanes). Inside a build, the stages call the method's intrinsics
/// kernels of that width where it has them ([`RowMethod::spring_row_avx512`],
/// [`RowMethod::spring_row_avx2`], the load's axis split and the scaled gather). Every build
/// performs the same IEEE operations per lane in the same order: the same bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Wide {
    /// The baseline target's build: what the compiler vectorises for SSE2.
    Baseline,
    /// The AVX2 build.
    Avx2,
    /// The AVX-512F (with AVX2) build.
    Avx512,
}

impl Wide {
    /// The stages' AVX-512F builds where `isa` lets the kernels use vector forms (not
    /// [`Isa::Plain`]) and the CPU has AVX-512F (with AVX2); their AVX2 builds where it has
    /// AVX2 only (or [`isa::limit`] allows no more); else the baseline.
    pub(super) fn detect(isa: Isa) -> Self {
        if !isa.has_avx2() || !isa::has_avx2() {
            Wide::Baseline
        } else if isa::has_avx512f() {
            Wide::Avx512
        } else {
            Wide::Avx2
        }
    }

    /// Whether this is the AVX-512F build (its intrinsics kernels may run).
    #[inline(always)]
    pub(super) fn avx512(self) -> bool {
        self == Wide::Avx512
    }

    /// Whether this is the AVX2 build (its intrinsics kernels may run).
    #[inline(always)]
    pub(super) fn avx2(self) -> bool {
        self == Wide::Avx2
    }
}

/// For each stage, its baseline, AVX2 and AVX-512F builds and the dispatch between them (a
/// stage generic over its [`RowMethod`] `K`, or with `plain`, one that is not).
macro_rules! stage {
    ($stage:ident, $baseline:ident, $avx2:ident, $avx512:ident, ($($arg:ident: $ty:ty),*)) => {
        stage!($stage, $baseline, $avx2, $avx512, ($($arg: $ty),*) -> ());
    };
    ($stage:ident, $baseline:ident, $avx2:ident, $avx512:ident, ($($arg:ident: $ty:ty),*) -> $ret:ty) => {
        stage!(@build [K: RowMethod] [K] $stage, $baseline, $avx2, $avx512, ($($arg: $ty),*) -> $ret);
    };
    (plain $stage:ident, $baseline:ident, $avx2:ident, $avx512:ident, ($($arg:ident: $ty:ty),*) -> $ret:ty) => {
        stage!(@build [] [] $stage, $baseline, $avx2, $avx512, ($($arg: $ty),*) -> $ret);
    };
    (@build [$($generics:tt)*] [$($names:tt)*] $stage:ident, $baseline:ident, $avx2:ident, $avx512:ident, ($($arg:ident: $ty:ty),*) -> $ret:ty) => {
        #[inline(never)]
        #[allow(clippy::too_many_arguments)]
        fn $baseline<$($generics)*>($($arg: $ty),*) -> $ret {
            $stage::<$($names)*>($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        #[inline(never)]
        #[allow(clippy::too_many_arguments)]
        unsafe fn $avx2<$($generics)*>($($arg: $ty),*) -> $ret {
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
            pub(super) fn $stage<$($generics)*>(self, $($arg: $ty),*) -> $ret {
                #[cfg(target_arch = "x86_64")]
                match self {
                    // SAFETY: `Wide::Avx512` only when the CPU has AVX-512F and AVX2 (`Wide::detect`).
                    Wide::Avx512 => return unsafe { $avx512::<$($names)*>($($arg),*) },
                    // SAFETY: `Wide::Avx2` only when the CPU has AVX2 (`Wide::detect`).
                    Wide::Avx2 => return unsafe { $avx2::<$($names)*>($($arg),*) },
                    Wide::Baseline => {}
                }
                $baseline::<$($names)*>($($arg),*)
            }
        }
    };
}

stage!(load_row, load_row_baseline, load_row_avx2, load_row_avx512, (method: &K, system: &System, state: State<'_>, dt: f64, source_row: usize, r: usize, w: usize, row: &mut StateRow, unchanged: Option<&mut StateRow>));
stage!(spring_rows, spring_rows_baseline, spring_rows_avx2, spring_rows_avx512, (stencil: &GridStencil, method: &K, r: usize, first_own: usize, scratch: &mut BlockScratch, max_stretch_squared: Option<f64>, wide: Wide) -> bool);
stage!(gather_row, gather_row_baseline, gather_row_avx2, gather_row_avx512, (stencil: &GridStencil, r: usize, scratch: &mut BlockScratch, wide: Wide));
stage!(load_block, load_block_baseline, load_block_avx2, load_block_avx512, (method: &K, system: &System, state: State<'_>, state_first: usize, dt: f64, first: usize, n: usize, at: usize, block: &mut StateRow));
stage!(spring_block, spring_block_baseline, spring_block_avx2, spring_block_avx512, (stencil: &GridStencil, method: &K, rows: Range<usize>, first_own: usize, whole: &mut WholeBlock, wide: Wide));
stage!(gather_block, gather_block_baseline, gather_block_avx2, gather_block_avx512, (stencil: &GridStencil, halo: usize, own: Range<usize>, whole: &mut WholeBlock, wide: Wide));
stage!(update_row, update_row_baseline, update_row_avx2, update_row_avx512, (method: &K, system: &System, dt: f64, first: usize, state: Columns<'_>, sums: &[Vec<f64>], next_x: &mut [DVec3], next_v: &mut [DVec3]));
stage!(update_row_kept, update_row_kept_baseline, update_row_kept_avx2, update_row_kept_avx512, (method: &K, system: &System, dt: f64, first: usize, state: ColumnsMut<'_>, sums: &[Vec<f64>], next_x: &mut [DVec3], next_v: &mut [DVec3]));

stage!(plain rows_within, rows_within_baseline, rows_within_avx2, rows_within_avx512, (stencil: &GridStencil, bounds: &StateBounds, state: State<'_>, first_row: usize, rows: Range<usize>) -> bool);
stage!(plain ring_particles_within, ring_particles_within_baseline, ring_particles_within_avx2, ring_particles_within_avx512, (bounds: &StateBounds, r: usize, w: usize, ring: &[StateRow]) -> bool);
stage!(plain ring_springs_within, ring_springs_within_baseline, ring_springs_within_avx2, ring_springs_within_avx512, (stencil: &GridStencil, bounds: &StateBounds, r: usize, ring: &[StateRow]) -> bool);

/// Stage 1: row `r` of the grid, row `source_row` of `state`, as `method` loads it.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn load_row<K: RowMethod>(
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
pub(super) fn update_row<K: RowMethod>(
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
pub(super) fn update_row_kept<K: RowMethod>(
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
pub(super) fn spring_rows<K: RowMethod>(
    stencil: &GridStencil,
    method: &K,
    r: usize,
    first_own: usize,
    scratch: &mut BlockScratch,
    max_stretch_squared: Option<f64>,
    wide: Wide,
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

/// One direction's row of stage 2: the method's AVX-512F or AVX2 form in that build of the
/// stage where it has one, else its generic form.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn spring_row<K: RowMethod>(
    method: &K,
    wide: Wide,
    direction: usize,
    a: &StateRow,
    b: &StateRow,
    cols: Range<usize>,
    b_first: usize,
    out: &mut [&mut [f64]],
    mut longest: Option<&mut f64>,
) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `Wide::Avx512` only in the AVX-512F build of the stage, on a CPU with it (`Wide`).
    if wide.avx512()
        && unsafe { method.spring_row_avx512(direction, a, b, cols.clone(), b_first, out, longest.as_deref_mut()) }
    {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `Wide::Avx2` only in the AVX2 build of the stage, on a CPU with it (`Wide`).
    if wide.avx2()
        && unsafe { method.spring_row_avx2(direction, a, b, cols.clone(), b_first, out, longest.as_deref_mut()) }
    {
        return;
    }
    let _ = wide;
    method.spring_row(direction, a, b, cols, b_first, out, longest);
}
