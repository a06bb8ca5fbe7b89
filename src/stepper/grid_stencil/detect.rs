//! Whether a system is a grid stencil: its spring offsets and the order each particle sums them.

use super::{MAX_COL_OFFSET, MAX_ROW_OFFSET};
use crate::stepper::kernels::SpringClass;
use crate::system::System;
use crate::system::Topology;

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
    pub(super) fn columns(&self, width: usize) -> std::ops::Range<usize> {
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
