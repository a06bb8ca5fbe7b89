//! Rows of the state in structure-of-arrays form, and the spring terms of a row for any method.

use crate::stepper::isa;
use crate::system::System;
use glam::DVec3;

/// The positions and velocities a step reads (the system's, or the other state buffer of
/// [`StencilRunner::steps`](super::StencilRunner::steps)).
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
    pub(super) fn new(width: usize) -> Self {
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
        let done = if isa::has_avx512f() {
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

/// Columns per chunk of [`spring_terms`]: two AVX-512 or four AVX2 registers.
pub const CHUNK: usize = 8;

/// Stage 2 for any method: `term(x_a, x_b, v_a, v_b)` of every spring `a[c] → b[b_first + c]`
/// (`c` in `a_cols`), component `k` into `out[k]`; with `longest`, also raises it to the
/// largest `|x_a − x_b|²` of the springs (for the stretch check of
/// [`StencilRunner::steps_within`](super::StencilRunner::steps_within): the compiler shares `x_a − x_b` and its
/// square with a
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
pub(super) fn spring_terms_into<const K: usize, const LONGEST: bool>(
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
