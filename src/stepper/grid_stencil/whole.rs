//! One block's step whole: each stage once over all the block's rows, laid end to end.

use super::{
    detect::GridStencil,
    gather::{scratch_sums, sum_entries, sum_scaled_entries, GATHER_GROUP, SCALED_GROUP},
    method::RowMethod,
    rows::{State, StateRow},
    scratch::{BlockScratch, WholeBlock, MAX_CHANNELS},
    stages::{spring_row, Wide},
    timing::{StageClock, CHECK, GATHER, LOAD, SPRINGS, UPDATE},
    MAX_COL_OFFSET, MAX_ROW_OFFSET,
};
use crate::stepper::isa::Isa;
use crate::stepper::StateBounds;
use crate::system::System;
use glam::DVec3;
use std::ops::Range;

/// [`step_block`](super::sweep::step_block) for a block whose scratch fits
/// [`StencilTuning::whole_block_max_bytes`](super::StencilTuning::whole_block_max_bytes): the same stages,
/// each once over all the block's rows (see [`WholeBlock`]), with the same bits.
///
/// With `bounds`, the state is checked in a pass of its own before the step
/// ([`rows_within`](super::bounds::rows_within) on the block's rows): its verdict over the blocks is the fused check's.
#[allow(clippy::too_many_arguments)]
pub(super) fn step_whole_block<K: RowMethod>(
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
pub(super) fn rows_read(stencil: &GridStencil, own: Range<usize>) -> Range<usize> {
    own.start.saturating_sub(MAX_ROW_OFFSET)..(own.end + MAX_ROW_OFFSET).min(stencil.height)
}

/// The first stages of a block stepped whole, on its rows `own`: the check (with `bounds`),
/// the load and the springs. `state` holds the grid's rows from `first_row` on, at least
/// [`rows_read`]. The last read of the state: what follows reads the block's scratch.
#[allow(clippy::too_many_arguments)]
pub(super) fn whole_block_springs<K: RowMethod>(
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
    wide.spring_block(stencil, method, loaded.start..own.end, own.start, whole, wide);
    clock.lap(SPRINGS);
    clock.add_to(&mut scratch.stage_ns);
    within
}

/// The last stages of a block stepped whole (its first row `first_row`), after
/// [`whole_block_springs`]: the gather and the update of its rows `rows`, into `next_x` and
/// `next_v` (those rows alone). A row's sums and update do not depend on which rows go with
/// it: the same bits in one call or several.
#[allow(clippy::too_many_arguments)]
pub(super) fn whole_block_rows<K: RowMethod>(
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
    wide.gather_block::<K>(stencil, halo, rows.clone(), whole, wide);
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
pub(super) fn load_block<K: RowMethod>(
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
/// [`spring_rows`](super::stages::spring_rows) leaves them out.
#[inline(always)]
pub(super) fn spring_block<K: RowMethod>(
    stencil: &GridStencil,
    method: &K,
    rows: Range<usize>,
    first_own: usize,
    whole: &mut WholeBlock,
    wide: Wide,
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
/// [`gather_row`](super::gather::gather_row) makes them, each entry one long row over all of them. An entry's spring
/// rows above the grid are the zeros in front of each plane.
#[inline(always)]
pub(super) fn gather_block<K: RowMethod>(
    stencil: &GridStencil,
    halo: usize,
    own: Range<usize>,
    whole: &mut WholeBlock,
    wide: Wide,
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
