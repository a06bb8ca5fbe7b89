//! Semi-implicit Euler on a structured grid, as a stencil over rows.
//!
//! A cloth built as a `width × height` grid has its springs on a few fixed offsets: structural
//! `(0, 1)` and `(1, 0)`, shear `(1, 1)` and `(1, −1)`, bend `(0, 2)` and `(2, 0)` (row,
//! column). When every offset holds one spring class at every site where it fits, the spring
//! list and the adjacency carry no information the offsets do not, and the step can run as a
//! stencil: no indices are read, rows are contiguous, and every loop below vectorises.
//!
//! # Stages of one step, per block of rows (blocks run in parallel)
//!
//! 1. **Load** the old state of a row into a ring of three structure-of-arrays rows
//!    (a spring starting on row `r` reaches at most row `r + 2`).
//! 2. **Springs**: the force of every spring starting on row `r`, one direction at a time, into a
//!    ring of three spring rows per direction (padded with zeros where a spring does not fit).
//! 3. **Gather**: the force on each particle of row `r`, summed over its springs in the order
//!    of its adjacency list: `+F` for a spring it starts, `−F` for one it ends (rows `r − 2 ..= r`).
//! 4. **Kick and drift** row `r` as [`super::kernels::kick_drift`] does, into the next-state buffers.
//!
//! A block that starts at row `r₀ > 0` first computes the springs of rows `r₀ − 2` and
//! `r₀ − 1` (its halo) from the old state, so each spring is computed once per block that needs
//! it and nothing is shared between blocks.
//!
//! # Why it gives the reference's bits
//!
//! Each spring force is [`forces::spring_force`] with the same operations in the same order.
//! The force on a particle is `0 + t₁ + t₂ + …` over its adjacency entries in adjacency order,
//! as in [`System::spring_forces_into`]: [`GridStencil::detect`] checks that every particle's
//! entries follow one order of the offsets. A spring seen from its end is `−F` exactly (see
//! [`super::kernels`]), and a term for a spring that does not exist is a padded `±0`, which
//! leaves a sum unchanged: a sum that starts at `+0` is never `−0`, and `s + 0 = s − 0 = s`
//! for every other `s`. The result is the same bits as [`super::SimpleSemiImplicitEuler`],
//! for any number of blocks and threads (`tests/perf_equivalence.rs`).

use super::kernels::{Isa, SpringClass};
use crate::forces;
use crate::system::{System, Topology};
use glam::DVec3;

/// Largest row offset of a stencil spring.
pub const MAX_ROW_OFFSET: usize = 2;
/// Largest column offset (either sign) of a stencil spring; also the zero padding of a row.
pub const MAX_COL_OFFSET: usize = 2;
/// Rows held by the state and spring rings.
const RING: usize = MAX_ROW_OFFSET + 1;
/// Smallest block of rows a parallel task takes.
const MIN_BLOCK_ROWS: usize = 8;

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

/// Old state of one grid row, structure of arrays (positions and velocities, per axis).
#[derive(Debug, Clone, Default)]
struct StateRow {
    x: [Vec<f64>; 3],
    v: [Vec<f64>; 3],
}

/// Scratch of one block of rows: the state ring, the spring ring and one force row.
#[derive(Debug, Clone, Default)]
pub struct BlockScratch {
    state: [StateRow; RING],
    /// `[slot][direction][axis][MAX_COL_OFFSET + column]`, padded with zeros.
    springs: Vec<f64>,
    force: [Vec<f64>; 3],
    /// A row of zeros: the spring row of an entry that lies outside the grid.
    zeros: Vec<f64>,
}

impl BlockScratch {
    fn new(stencil: &GridStencil) -> Self {
        let w = stencil.width;
        let row = || StateRow {
            x: [vec![0.0; w], vec![0.0; w], vec![0.0; w]],
            v: [vec![0.0; w], vec![0.0; w], vec![0.0; w]],
        };
        BlockScratch {
            state: [row(), row(), row()],
            springs: vec![0.0; RING * stencil.directions.len() * 3 * padded(w)],
            force: [vec![0.0; w], vec![0.0; w], vec![0.0; w]],
            zeros: vec![0.0; w],
        }
    }
}

/// Length of a padded spring row.
fn padded(width: usize) -> usize {
    width + 2 * MAX_COL_OFFSET
}

/// Offset of a padded spring row in [`BlockScratch::springs`].
fn spring_row_at(stencil: &GridStencil, slot: usize, direction: usize, axis: usize) -> usize {
    ((slot * stencil.directions.len() + direction) * 3 + axis) * padded(stencil.width)
}

/// The blocks of rows of a `height`-row grid for `threads` threads: `(rows per block, count)`.
#[must_use]
pub fn blocks(height: usize, threads: usize) -> (usize, usize) {
    let rows = height.div_ceil(threads.max(1)).max(MIN_BLOCK_ROWS).min(height.max(1));
    (rows, height.div_ceil(rows).max(1))
}

/// Scratch for the blocks of a step, one per block.
#[must_use]
pub fn scratch(stencil: &GridStencil, block_count: usize) -> Vec<BlockScratch> {
    vec![BlockScratch::new(stencil); block_count]
}

/// Steps rows `first_row..first_row + rows` of `system` by `dt` into `next_x` and `next_v`
/// (that many rows of the next state). Reads only the old state of `system`.
#[allow(clippy::too_many_arguments)]
pub fn step_block(
    isa: Isa,
    stencil: &GridStencil,
    system: &System,
    dt: f64,
    first_row: usize,
    next_x: &mut [DVec3],
    next_v: &mut [DVec3],
    scratch: &mut BlockScratch,
) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2` is only chosen when the CPU has AVX2 (`Isa::detect`).
        Isa::Avx2 => unsafe { step_block_avx2(stencil, system, dt, first_row, next_x, next_v, scratch) },
        _ => step_block_body(stencil, system, dt, first_row, next_x, next_v, scratch),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f")]
unsafe fn step_block_avx2(
    stencil: &GridStencil,
    system: &System,
    dt: f64,
    first_row: usize,
    next_x: &mut [DVec3],
    next_v: &mut [DVec3],
    scratch: &mut BlockScratch,
) {
    step_block_body(stencil, system, dt, first_row, next_x, next_v, scratch);
}

/// The stages of one block, in order (see the module docs).
#[inline(always)]
fn step_block_body(
    stencil: &GridStencil,
    system: &System,
    dt: f64,
    first_row: usize,
    next_x: &mut [DVec3],
    next_v: &mut [DVec3],
    scratch: &mut BlockScratch,
) {
    let (w, h) = (stencil.width, stencil.height);
    let end_row = first_row + next_x.len() / w;
    let halo = first_row.saturating_sub(MAX_ROW_OFFSET);
    for r in halo..(halo + RING).min(h) {
        load_row(system, r, w, &mut scratch.state[r % RING]);
    }
    for r in halo..end_row {
        spring_rows(stencil, r, scratch);
        if r >= first_row {
            gather_row(stencil, r, scratch);
            kick_drift_row(
                system,
                r,
                w,
                dt,
                &scratch.state[r % RING],
                &scratch.force,
                &mut next_x[(r - first_row) * w..][..w],
                &mut next_v[(r - first_row) * w..][..w],
            );
        }
        if r + RING < h {
            load_row(system, r + RING, w, &mut scratch.state[r % RING]);
        }
    }
}

/// Stage 1: the old state of row `r` into `row`.
#[inline(always)]
fn load_row(system: &System, r: usize, w: usize, row: &mut StateRow) {
    let ps = &system.particles;
    let (x, v) = (&ps.position[r * w..][..w], &ps.velocity[r * w..][..w]);
    let [rx, ry, rz] = &mut row.x;
    let [rvx, rvy, rvz] = &mut row.v;
    let (rx, ry, rz) = (&mut rx[..w], &mut ry[..w], &mut rz[..w]);
    let (rvx, rvy, rvz) = (&mut rvx[..w], &mut rvy[..w], &mut rvz[..w]);
    for c in 0..w {
        (rx[c], ry[c], rz[c]) = (x[c].x, x[c].y, x[c].z);
        (rvx[c], rvy[c], rvz[c]) = (v[c].x, v[c].y, v[c].z);
    }
}

/// Stage 2: the forces of the springs starting on row `r`, on their start, into the spring
/// ring (zeros for a direction whose springs from row `r` would leave the grid).
#[inline(always)]
fn spring_rows(stencil: &GridStencil, r: usize, scratch: &mut BlockScratch) {
    let (w, h) = (stencil.width, stencil.height);
    let slot = r % RING;
    for (d, dir) in stencil.directions.iter().enumerate() {
        let cols = dir.columns(w);
        let n = cols.len();
        let at = |axis| spring_row_at(stencil, slot, d, axis) + MAX_COL_OFFSET + cols.start;
        let (ax, ay, az) = (at(0), at(1), at(2));
        // Split the three axis rows out of the ring (they are disjoint and in this order).
        let (head, rest) = scratch.springs.split_at_mut(ay);
        let (mid, tail) = rest.split_at_mut(az - ay);
        let (fx, fy, fz) = (&mut head[ax..][..n], &mut mid[..n], &mut tail[..n]);
        if r + dir.dr >= h {
            fx.fill(0.0);
            fy.fill(0.0);
            fz.fill(0.0);
            continue;
        }
        let a = &scratch.state[slot];
        let b = &scratch.state[(r + dir.dr) % RING];
        let bc = (cols.start as isize + dir.dc) as usize;
        spring_row(
            [&a.x[0][cols.clone()], &a.x[1][cols.clone()], &a.x[2][cols.clone()]],
            [&a.v[0][cols.clone()], &a.v[1][cols.clone()], &a.v[2][cols.clone()]],
            [&b.x[0][bc..bc + n], &b.x[1][bc..bc + n], &b.x[2][bc..bc + n]],
            [&b.v[0][bc..bc + n], &b.v[1][bc..bc + n], &b.v[2][bc..bc + n]],
            dir.class,
            [fx, fy, fz],
        );
    }
}

/// [`forces::spring_force`] of the springs `a[c] → b[c]` of one class, on `a`, per axis.
#[inline(always)]
fn spring_row(
    xa: [&[f64]; 3],
    va: [&[f64]; 3],
    xb: [&[f64]; 3],
    vb: [&[f64]; 3],
    class: SpringClass,
    f: [&mut [f64]; 3],
) {
    let n = f[0].len();
    let [fx, fy, fz] = f;
    let (fx, fy, fz) = (&mut fx[..n], &mut fy[..n], &mut fz[..n]);
    let (xax, xay, xaz) = (&xa[0][..n], &xa[1][..n], &xa[2][..n]);
    let (xbx, xby, xbz) = (&xb[0][..n], &xb[1][..n], &xb[2][..n]);
    let (vax, vay, vaz) = (&va[0][..n], &va[1][..n], &va[2][..n]);
    let (vbx, vby, vbz) = (&vb[0][..n], &vb[1][..n], &vb[2][..n]);
    let SpringClass { rest_length, stiffness, damping } = class;
    for c in 0..n {
        let f = forces::spring_force(
            DVec3::new(xax[c], xay[c], xaz[c]),
            DVec3::new(xbx[c], xby[c], xbz[c]),
            DVec3::new(vax[c], vay[c], vaz[c]),
            DVec3::new(vbx[c], vby[c], vbz[c]),
            rest_length,
            stiffness,
            damping,
        );
        (fx[c], fy[c], fz[c]) = (f.x, f.y, f.z);
    }
}

/// Stage 3: the spring force on every particle of row `r`, summed in the stencil's order.
///
/// Four entries per pass over the row, each as `f + s·g` with `s = ±1` (exact: `−1·g` is `−g`
/// and `f + (−g)` is `f − g`); an entry whose spring row lies above the grid is a zero row.
#[inline(always)]
fn gather_row(stencil: &GridStencil, r: usize, scratch: &mut BlockScratch) {
    let w = stencil.width;
    const ZERO_ROW: usize = usize::MAX;
    for (axis, f) in scratch.force.iter_mut().enumerate() {
        let f = &mut f[..w];
        f.fill(0.0);
        for group in stencil.order.chunks(GATHER_GROUP) {
            let mut starts = [ZERO_ROW; GATHER_GROUP];
            let mut signs = [1.0; GATHER_GROUP];
            for (k, e) in group.iter().enumerate() {
                let dir = stencil.directions[e.direction];
                let (row, shift) = if e.end { (r.checked_sub(dir.dr), -dir.dc) } else { (Some(r), 0) };
                if let Some(row) = row {
                    starts[k] = spring_row_at(stencil, row % RING, e.direction, axis)
                        + (MAX_COL_OFFSET as isize + shift) as usize;
                    signs[k] = if e.end { -1.0 } else { 1.0 };
                }
            }
            let springs = &scratch.springs;
            let zeros = &scratch.zeros[..w];
            let row = |k: usize| if starts[k] == ZERO_ROW { zeros } else { &springs[starts[k]..][..w] };
            let g: [&[f64]; GATHER_GROUP] = std::array::from_fn(row);
            for c in 0..w {
                let mut sum = f[c];
                for k in 0..GATHER_GROUP {
                    sum += signs[k] * g[k][c];
                }
                f[c] = sum;
            }
        }
    }
}

/// Entries summed per pass of [`gather_row`].
const GATHER_GROUP: usize = 12;

/// Stage 4: semi-implicit Euler of row `r` from its spring forces, into the next state.
///
/// [`super::kernels::kick_drift`] per axis on the row's old state in `old` (so the loop vectorises);
/// a pinned particle keeps its state.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn kick_drift_row(
    system: &System,
    r: usize,
    w: usize,
    dt: f64,
    old: &StateRow,
    force: &[Vec<f64>; 3],
    next_x: &mut [DVec3],
    next_v: &mut [DVec3],
) {
    let ps = &system.particles;
    let range = r * w..(r + 1) * w;
    let (mass, inv_mass, ext) = (&ps.mass[range.clone()], &ps.inv_mass[range.clone()], &ps.external_force[range]);
    let g = system.gravity;
    let (next_x, next_v) = (&mut next_x[..w], &mut next_v[..w]);
    let [x0, y0, z0] = &old.x;
    let [vx0, vy0, vz0] = &old.v;
    let (x0, y0, z0, vx0, vy0, vz0) = (&x0[..w], &y0[..w], &z0[..w], &vx0[..w], &vy0[..w], &vz0[..w]);
    let [fx, fy, fz] = force;
    let (fx, fy, fz) = (&fx[..w], &fy[..w], &fz[..w]);
    for c in 0..w {
        let (m, inv) = (mass[c], inv_mass[c]);
        let e = ext[c];
        let kick = dt * inv;
        let vx = vx0[c] + kick * ((fx[c] + m * g.x) + e.x);
        let vy = vy0[c] + kick * ((fy[c] + m * g.y) + e.y);
        let vz = vz0[c] + kick * ((fz[c] + m * g.z) + e.z);
        let moved = DVec3::new(x0[c] + dt * vx, y0[c] + dt * vy, z0[c] + dt * vz);
        let (old_x, old_v) = (DVec3::new(x0[c], y0[c], z0[c]), DVec3::new(vx0[c], vy0[c], vz0[c]));
        let pinned = inv == 0.0;
        next_x[c] = if pinned { old_x } else { moved };
        next_v[c] = if pinned { old_v } else { DVec3::new(vx, vy, vz) };
    }
}
