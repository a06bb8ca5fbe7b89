//! Each block's scratch: the state and spring rings and their slots, the rows of a block
//! stepped whole, and a lead sweep's rows.

use super::{
    detect::GridStencil, rows::StateRow, timing::STAGES, tuning::StencilTuning, MAX_COL_OFFSET, MAX_ROW_OFFSET, RING,
};
use glam::DVec3;

/// `f64`s in a cache line.
pub(super) const LINE: usize = 8;

/// Most vector terms a spring may write.
pub const MAX_CHANNELS: usize = 4;

/// Scratch of one block of rows: the state ring, the spring ring and one row of sums.
///
/// Every step rewrites what it reads, and the padding must stay zero; where the spring rows
/// start depends on the buffer's address (see `ring_offset`), so a clone is a fresh scratch
/// of the same shape, not a copy of the buffer.
#[derive(Debug, Default)]
pub(crate) struct BlockScratch {
    pub(super) state: [StateRow; RING],
    /// The spring ring, `[slot][term row][LINE + column]`, padded with zeros (see [`padded`]); the
    /// slot of each direction's row is `ring_slots`'.
    pub(super) springs: Vec<f64>,
    /// `[direction][r % SLOT_PERIOD]`: the ring slot of the springs of row `r` (see
    /// [`ring_offset`] and [`ring_slot_table`]). Full, `[r % RING][direction]`, or compact
    /// ([`BlockScratch::set_compact_ring`]).
    pub(super) ring_slots: Vec<[usize; SLOT_PERIOD]>,
    /// `[sum][axis][column]`.
    pub(super) sums: Vec<Vec<f64>>,
    /// A row of zeros: the spring row of an entry that lies outside the grid.
    pub(super) zeros: Vec<f64>,
    /// Rows a spring writes per direction ([`RowMethod::TERM_ROWS`](super::RowMethod::TERM_ROWS)).
    pub(super) term_rows: usize,
    pub(super) width: usize,
    /// Whether the next state is written through `out_x`, `out_v` and streamed to memory.
    pub(super) stream: bool,
    /// A row of the next state, before it is streamed.
    pub(super) out_x: Vec<DVec3>,
    pub(super) out_v: Vec<DVec3>,
    /// Whether each stage is timed ([`StencilRunner::time_stages`](super::StencilRunner::time_stages)), and its
    /// times so far.
    pub(super) timing: bool,
    pub(super) stage_ns: [u64; STAGES],
    /// The state rows as they are, for checking a method whose load changes them (empty for
    /// the others, see [`RowMethod::RING_HOLDS_STATE`](super::RowMethod::RING_HOLDS_STATE)).
    pub(super) unchanged: Vec<StateRow>,
    /// The scratch of the block stepped whole, where it fits
    /// [`StencilTuning::whole_block_max_bytes`].
    pub(super) whole: Option<WholeBlock>,
}

/// The scratch of a block stepped whole ([`step_whole_block`](super::whole::step_whole_block)), for up to `rows` rows.
///
/// Rows are unpadded and follow each other, so that a direction's springs over all the rows
/// are one long row: spring `(r, c) → (r + dr, c + dc)` is `i → i + dr·w + dc` for `i = r·w + c`.
/// The long row also computes springs between the end of a row and the start of the next that
/// do not exist; [`spring_block`](super::whole::spring_block) sets their terms to zero, as a ring row's padding is.
#[derive(Debug)]
pub(super) struct WholeBlock {
    pub(super) rows: usize,
    /// Rows a spring writes per direction ([`RowMethod::TERM_ROWS`](super::RowMethod::TERM_ROWS)).
    pub(super) term_rows: usize,
    /// The state of rows `halo..` (up to `rows + 2 · MAX_ROW_OFFSET` of them): particle
    /// `(r, c)` at column `(r − halo)·w + c`.
    pub(super) state: StateRow,
    /// `[direction][term row]` planes of `plane` values, from the buffer's first cache
    /// line: `front` zeros (the two rows above the grid, for the first block), then the spring
    /// rows from `halo` on, like the state.
    pub(super) springs: Vec<f64>,
    pub(super) plane: usize,
    pub(super) front: usize,
    /// `[sum][axis]` rows of the block's particles.
    pub(super) sums: Vec<Vec<f64>>,
    /// Zeros as long as a sum row: an entry of the stencil's order that a group lacks.
    pub(super) zeros: Vec<f64>,
    /// Whether the update writes the next state of the block's own rows back into `state`
    /// too, as the next step of the same frame loads it
    /// ([`RowMethod::update_row_kept`](super::RowMethod::update_row_kept)): set
    /// for [`StencilRunner::steps_within`](super::StencilRunner::steps_within), where more steps follow, not for
    /// [`StencilRunner::step`](super::StencilRunner::step).
    pub(super) keep: bool,
    /// Whether `state`'s own rows hold the state the next step reads, written back by the
    /// step before: that step loads only the halo rows, its neighbours' (the same values as
    /// a full load: the same bits).
    pub(super) kept: bool,
}

impl WholeBlock {
    /// The scratch for blocks of `rows` rows, where a block is stepped whole: it fits
    /// [`StencilTuning::whole_block_max_bytes`], and its rows are short
    /// ([`StencilTuning::whole_block_short_row`]), or their ring would not fit in the L1 cache,
    /// or its scratch fits [`StencilTuning::whole_block_kept_max_bytes`] (a block stepped whole
    /// keeps its state between the steps of a frame).
    pub(super) fn for_block(
        stencil: &GridStencil,
        tuning: &StencilTuning,
        term_rows: usize,
        sums: usize,
        rows: usize,
    ) -> Option<Self> {
        let w = stencil.width;
        let shape = WholeShape::of(stencil, term_rows, rows);
        let values = shape.springs + 6 * shape.state + (sums * 3 + 1) * rows * w;
        let ring = RING * shape.planes * padded(w);
        let size = std::mem::size_of::<f64>();
        let bytes = values * size;
        let kept = bytes <= tuning.whole_block_kept_max_bytes;
        let short = w <= tuning.whole_block_short_row;
        (bytes <= tuning.whole_block_max_bytes && (short || ring * size > tuning.l1_bytes || kept))
            .then(|| WholeBlock::new(stencil, term_rows, sums, rows))
    }

    /// The scratch for blocks of `rows` rows, whatever its size.
    pub(super) fn new(stencil: &GridStencil, term_rows: usize, sums: usize, rows: usize) -> Self {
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
    pub(super) fn plane_at(&self, direction: usize, row: usize) -> usize {
        let aligned = self.springs.as_ptr().align_offset(LINE * std::mem::size_of::<f64>());
        aligned + (direction * self.term_rows + row) * self.plane
    }

    /// The `n` values an entry of the gather reads from `direction`'s term row `row`, on rows
    /// `w` wide: from local row `local` (the first row the gather sums, counted from the halo)
    /// moved up by `dr` rows and left by `dc` columns for a spring's end. The first block's
    /// rows above the grid are the zeros in front of each plane (at least two rows and two
    /// columns of them).
    pub(super) fn entry_row(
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
pub(super) struct WholeShape {
    pub(super) front: usize,
    pub(super) plane: usize,
    pub(super) planes: usize,
    /// Values in the spring planes, with a cache line of slack to align them.
    pub(super) springs: usize,
    /// Columns of the state.
    pub(super) state: usize,
}

impl WholeShape {
    pub(super) fn of(stencil: &GridStencil, term_rows: usize, rows: usize) -> Self {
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
    /// The scratch of a block of `rows` rows: it streams its next state where the grid
    /// streams ([`StencilTuning::stream_min_bytes`]), and is stepped whole where the grid
    /// neither streams nor steps in pairs and the block fits ([`WholeBlock::for_block`]).
    pub(super) fn new(
        stencil: &GridStencil,
        tuning: &StencilTuning,
        term_rows: usize,
        sums: usize,
        unchanged_rows: bool,
        rows: usize,
    ) -> Self {
        let w = stencil.width;
        let particles = stencil.width * stencil.height;
        let stream = tuning.streams(particles);
        let ring_slots = ring_slot_table(stencil, false);
        let stepped_whole = !stream && !tuning.pairs(particles);
        BlockScratch {
            whole: if stepped_whole { WholeBlock::for_block(stencil, tuning, term_rows, sums, rows) } else { None },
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
    pub(super) fn at(&self, stencil: &GridStencil, r: usize, direction: usize, row: usize) -> usize {
        ring_offset(&self.springs, stencil, self.term_rows, &self.ring_slots, r, direction, row)
    }

    /// Reshapes the spring ring: compact or not.
    ///
    /// A compact ring keeps, per direction `dr` rows down, the springs of its last `dr + 1`
    /// rows (the gather of row `r` reads rows `r − dr` and `r`): 11 slots a full cloth instead
    /// of `RING` = 3 for every direction (18). [`step_pair_block`](super::sweep::step_pair_block)'s two sweeps use
    /// it, so that
    /// both rings stay in the L2 cache (measured at 1024², one thread: the learnt steps 7–8 %
    /// faster). Smaller grids keep the full ring: there the compact one measured within ±3 % of
    /// it (64²–512², one and two threads).
    pub(super) fn set_compact_ring(&mut self, stencil: &GridStencil, on: bool) {
        self.ring_slots = ring_slot_table(stencil, on);
        self.springs = vec![0.0; ring_len(&self.ring_slots, self.term_rows, self.width)];
    }
}

/// Offset in the spring ring `springs` of the padded term row `row` of `direction` in `slot`
/// (of `term_rows` a direction): the first cache line of the buffer, then whole rows.
#[inline(always)]
pub(super) fn ring_offset(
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
pub(super) const MAX_ENTRIES: usize = 24;

/// The length of a spring ring with these slots: one cache line of slack, so that every row
/// can start on a line (see [`ring_offset`]), then `term_rows` padded rows a slot.
pub(super) fn ring_len(slots: &[[usize; SLOT_PERIOD]], term_rows: usize, width: usize) -> usize {
    let count = slots.iter().flatten().max().map_or(0, |&slot| slot + 1);
    count * term_rows * padded(width) + LINE
}

/// A period of every ring's slots: `RING` and each compact ring's `dr + 1` divide it. A
/// constant, so that `r % SLOT_PERIOD` compiles to a multiplication: the gather looks up 60
/// slots a row, and a branch on the ring's shape there made the step 5 % slower at 64².
pub(super) const SLOT_PERIOD: usize = 6;

/// The ring slot of each direction's springs of row `r`, at `[direction][r % SLOT_PERIOD]`:
/// `[slot][direction]` in order, or with `compact`, each direction's `dr + 1` slots in turn.
pub(super) fn ring_slot_table(stencil: &GridStencil, compact: bool) -> Vec<[usize; SLOT_PERIOD]> {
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
pub(super) fn padded(width: usize) -> usize {
    (LINE + width + MAX_COL_OFFSET).next_multiple_of(LINE)
}

/// The scratch of a block's lead sweep in [`step_pair_block`](super::sweep::step_pair_block), and the rows it hands on.
#[derive(Debug, Clone, Default)]
pub(super) struct PairScratch {
    /// The lead's rings (it never streams, and is never stepped whole).
    pub(super) lead: BlockScratch,
    /// `[slot][column]`: the rows of the intermediate state, [`RING`] of them.
    pub(super) hand_x: Vec<DVec3>,
    pub(super) hand_v: Vec<DVec3>,
}

impl PairScratch {
    pub(super) fn new(
        stencil: &GridStencil,
        tuning: &StencilTuning,
        term_rows: usize,
        sums: usize,
        unchanged_rows: bool,
        rows: usize,
    ) -> Self {
        let mut lead = BlockScratch::new(stencil, tuning, term_rows, sums, unchanged_rows, rows);
        lead.set_compact_ring(stencil, true);
        (lead.stream, lead.whole) = (false, None);
        let hand = vec![DVec3::ZERO; RING * stencil.width];
        PairScratch { lead, hand_x: hand.clone(), hand_v: hand }
    }
}
