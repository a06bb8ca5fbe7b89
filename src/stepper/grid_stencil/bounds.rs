//! The divergence checks of [`StencilRunner::steps_within`] on rows of the state.
//!
//! [`StencilRunner::steps_within`]: super::StencilRunner::steps_within

use super::{
    detect::GridStencil,
    rows::{State, StateRow, CHUNK},
    RING,
};
use crate::stepper::StateBounds;
use glam::DVec3;
use std::ops::Range;

/// Whether the particles of row `r` (of width `w`) keep within `bounds`, read from the state
/// ring, where they are already in structure-of-arrays form: the particle check of
/// [`StencilRunner::steps_within`](super::StencilRunner::steps_within) (its stretch check runs in
/// [`spring_rows`](super::stages::spring_rows)). The predicate
/// of [`StateBounds::holds`].
#[inline(always)]
pub(super) fn ring_particles_within(bounds: &StateBounds, r: usize, w: usize, ring: &[StateRow]) -> bool {
    let ([x, y, z], [vx, vy, vz]) = ring[r % RING].columns(0..w);
    let speed2 = bounds.max_speed_squared();
    !any_column([x, y, z, vx, vy, vz], |[x, y, z, vx, vy, vz]| {
        !StateBounds::particle_within(DVec3::new(x, y, z), DVec3::new(vx, vy, vz), speed2)
    })
}

/// Whether the springs starting on row `r` keep within `bounds`, read from a ring of rows
/// `r..=r + 2` (the stretch check of [`StencilRunner::steps_within`](super::StencilRunner::steps_within) on the
/// rows as they are,
/// for a method whose load changes them; the other methods' check runs in [`spring_rows`](super::stages::spring_rows)).
#[inline(always)]
pub(super) fn ring_springs_within(stencil: &GridStencil, bounds: &StateBounds, r: usize, ring: &[StateRow]) -> bool {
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
/// vectorises (as [`spring_terms`](super::spring_terms)); the last chunk overlaps the one before it, which leaves
/// an "any" unchanged.
#[inline(always)]
pub(super) fn any_column(rows: [&[f64]; 6], test: impl Fn([f64; 6]) -> bool) -> bool {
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
pub(super) fn rows_within(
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
