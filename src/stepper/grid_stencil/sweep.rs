//! One block's step as a sweep down its rows, row by row, and two steps at a time (a lead and a
//! trail sweep, temporal blocking); the streamed stores of large grids.

use super::{
    detect::GridStencil,
    method::RowMethod,
    rows::State,
    scratch::{BlockScratch, PairScratch},
    stages::Wide,
    timing::{StageClock, CHECK, GATHER, LOAD, SPRINGS, UPDATE},
    whole::{rows_read, step_whole_block},
    MAX_ROW_OFFSET, RING,
};
use crate::stepper::isa;
use crate::stepper::isa::Isa;
use crate::stepper::StateBounds;
use crate::system::System;
use glam::DVec3;
use std::ops::Range;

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
pub(super) fn step_block<K: RowMethod>(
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
pub(super) fn claim_border_rows(stencil: &GridStencil, first_row: usize, next_x: &[DVec3], next_v: &[DVec3]) {
    #[cfg(target_arch = "x86_64")]
    {
        let w = stencil.width;
        let rows = next_x.len() / w.max(1);
        if rows == stencil.height || !isa::has_prefetchw() {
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

/// PREFETCHW of every cache line of `span`.
///
/// # Safety
/// The CPU has PREFETCHW ([`isa::has_prefetchw`]).
#[cfg(target_arch = "x86_64")]
pub(super) unsafe fn prefetch_for_write(span: &[DVec3]) {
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
pub(super) fn step_pair_block<K: RowMethod>(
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

/// Where a [`Sweep`] loads its rows from: a state buffer (row `r` at particles `r·w..`), or
/// the ring of rows a lead sweep hands on (row `r` in slot `r % RING`).
#[derive(Clone, Copy)]
pub(super) struct RowSource<'a> {
    pub(super) state: State<'a>,
    pub(super) ring: bool,
}

impl<'a> RowSource<'a> {
    pub(super) fn buffer(state: State<'a>) -> Self {
        RowSource { state, ring: false }
    }

    pub(super) fn hand_off(x: &'a [DVec3], v: &'a [DVec3]) -> Self {
        RowSource { state: State { position: x, velocity: v }, ring: true }
    }

    /// The row of `state` that holds grid row `r`.
    pub(super) fn row(&self, r: usize) -> usize {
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
pub(super) struct Sweep<'a, K> {
    pub(super) wide: Wide,
    pub(super) stencil: &'a GridStencil,
    pub(super) method: &'a K,
    pub(super) system: &'a System,
    pub(super) dt: f64,
    /// The rows it updates.
    pub(super) own: Range<usize>,
    /// The first row whose springs it computes, `MAX_ROW_OFFSET` above `own` (its halo).
    pub(super) halo: usize,
    /// The end of the rows it loads: a spring of its last row reaches `MAX_ROW_OFFSET` rows
    /// further (a row beyond is the next block's: loading it would fetch it from the other core).
    pub(super) loads_end: usize,
    pub(super) bounds: Option<&'a StateBounds>,
    /// A method whose load changes the rows is checked on a second copy of them, as they are.
    pub(super) check_unchanged: bool,
    pub(super) stretch2: Option<f64>,
    /// Whether the checked state kept within the bounds so far (true without bounds).
    pub(super) within: bool,
}

impl<'a, K: RowMethod> Sweep<'a, K> {
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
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
    pub(super) fn start(&mut self, source: RowSource<'_>, scratch: &mut BlockScratch, clock: &mut StageClock) {
        for r in self.halo..(self.halo + RING).min(self.loads_end) {
            self.load(r, source, scratch);
        }
        clock.lap(LOAD);
    }

    /// Row `r`'s checks and the terms of the springs starting on it.
    #[inline(always)]
    pub(super) fn springs(&mut self, r: usize, scratch: &mut BlockScratch, clock: &mut StageClock) {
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
        self.within &= wide.spring_rows(stencil, self.method, r, self.own.start, scratch, self.stretch2, wide);
        clock.lap(SPRINGS);
    }

    /// The sums of own row `r` (after the springs of row `r`) and its next state, into `x`
    /// and `v` (through the scratch's out row and streamed, where the scratch streams).
    #[inline(always)]
    pub(super) fn update(
        &self,
        r: usize,
        scratch: &mut BlockScratch,
        x: &mut [DVec3],
        v: &mut [DVec3],
        clock: &mut StageClock,
    ) {
        debug_assert!(self.own.contains(&r));
        let (wide, w) = (self.wide, self.stencil.width);
        wide.gather_row::<K>(self.stencil, r, scratch, wide);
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
    pub(super) fn loads(&self, r: usize) -> bool {
        r < self.loads_end && r >= self.halo + RING
    }

    /// After row `r`, the row `RING` rows below it into the slot row `r` leaves.
    #[inline(always)]
    pub(super) fn load_after(
        &self,
        r: usize,
        source: RowSource<'_>,
        scratch: &mut BlockScratch,
        clock: &mut StageClock,
    ) {
        if self.loads(r + RING) {
            self.load(r + RING, source, scratch);
            clock.lap(LOAD);
        }
    }

    #[inline(always)]
    pub(super) fn load(&self, r: usize, source: RowSource<'_>, scratch: &mut BlockScratch) {
        let copy = self.check_unchanged.then(|| &mut scratch.unchanged[r % RING]);
        let (w, row) = (self.stencil.width, &mut scratch.state[r % RING]);
        self.wide.load_row(self.method, self.system, source.state, self.dt, source.row(r), r, w, row, copy);
    }

    /// Ends the sweep: its streamed stores fenced.
    pub(super) fn finish(&self, scratch: &BlockScratch, clock: &mut StageClock) {
        if scratch.stream {
            stream_fence();
            clock.lap(UPDATE);
        }
    }
}

/// Copies `src` into `dst` with non-temporal stores where the CPU has them: the next state of
/// a grid larger than the caches goes straight to memory, without first reading the lines it
/// overwrites (a third of a large step's traffic). Bit-exact: a copy.
#[inline(never)]
pub(super) fn stream_copy(src: &[DVec3], dst: &mut [DVec3]) {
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
pub(super) fn stream_fence() {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `sfence` has no preconditions (SSE, part of x86-64).
    unsafe {
        std::arch::x86_64::_mm_sfence();
    }
}
