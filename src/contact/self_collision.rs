//! Self-collision: particles of one cloth keep `thickness` apart, except the pairs a spring
//! joins.
//!
//! # Finding the pairs: a spatial hash grid
//!
//! Cells are cubes of side `h = 2·thickness`, hashed into a table of a power-of-two size at
//! least twice the particle count; the particles are counting-sorted by bucket (O(n), no
//! allocation once sized). Two particles closer than `thickness` differ by less than `h/2` on
//! every axis, so on each axis the other particle's cell is the particle's own or the
//! neighbour on the side of the cell's half it sits in: eight cells hold every neighbour of a
//! particle (not the 27 of a grid of side `thickness`). Each pair is taken once, from its
//! lower index: a bucket lists its particles in increasing index, so the scan of a bucket
//! starts after `p` (a binary search). Buckets shared by several cells only add candidates
//! that the distance test rejects, and a bucket met twice finds its pairs already resolved.
//!
//! # Resolving them
//!
//! Each pair closer than `thickness` is pushed apart along the line between them to exactly
//! `thickness`, the correction shared by inverse mass (position-based dynamics), and the
//! approaching part of their relative normal velocity is removed the same way (a perfectly
//! inelastic, momentum-conserving impulse). The pairs are resolved one after another in
//! particle order (Gauss–Seidel), and the whole pass is repeated, with the grid rebuilt, until
//! no pair is closer than `thickness (1 − 10⁻⁶)` or after [`ITERATIONS`] passes.
//!
//! The work is serial, in the fixed order of particle indices and of the sorted buckets, so
//! its result does not depend on the number of threads.

use super::ContactReport;
use crate::system::System;
use glam::DVec3;

/// Most passes over the pairs in one step.
pub const ITERATIONS: usize = 4;

/// The hash grid's buffers, sized once.
#[derive(Debug, Clone, Default)]
pub(crate) struct SelfCollision {
    mask: usize,
    bucket: Vec<u32>,
    start: Vec<u32>,
    cursor: Vec<u32>,
    sorted: Vec<u32>,
}

fn cell_of(x: DVec3, inv_h: f64) -> (DVec3, [i64; 3]) {
    let s = x * inv_h;
    let c = s.floor();
    (s - c, [c.x as i64, c.y as i64, c.z as i64])
}

fn hash(c: [i64; 3], mask: usize) -> usize {
    let h = (c[0] as u64).wrapping_mul(73_856_093)
        ^ (c[1] as u64).wrapping_mul(19_349_663)
        ^ (c[2] as u64).wrapping_mul(83_492_791);
    (h as usize) & mask
}

impl SelfCollision {
    /// Sizes the buffers for `n` particles.
    pub(crate) fn new(n: usize) -> Self {
        let table = (2 * n.max(1)).next_power_of_two();
        SelfCollision {
            mask: table - 1,
            bucket: vec![0; n],
            start: vec![0; table + 1],
            cursor: vec![0; table],
            sorted: vec![0; n],
        }
    }

    fn rebuild(&mut self, x: &[DVec3], inv_h: f64) {
        self.start.fill(0);
        for (p, &xp) in x.iter().enumerate() {
            let b = hash(cell_of(xp, inv_h).1, self.mask);
            self.bucket[p] = b as u32;
            self.start[b + 1] += 1;
        }
        for b in 0..self.mask + 1 {
            self.start[b + 1] += self.start[b];
        }
        self.cursor.copy_from_slice(&self.start[..self.mask + 1]);
        for p in 0..x.len() {
            let b = self.bucket[p] as usize;
            self.sorted[self.cursor[b] as usize] = p as u32;
            self.cursor[b] += 1;
        }
    }

    /// Pushes apart every pair of particles closer than `thickness` that no spring joins.
    /// Returns the number of pairs resolved in the first pass and adds them to `report`.
    /// Particles marked in `fixed` are not moved (they rest on a collider).
    pub(crate) fn resolve(
        &mut self,
        system: &mut System,
        thickness: f64,
        fixed: &[bool],
        report: &mut ContactReport,
    ) -> usize {
        let n = system.len();
        if self.bucket.len() != n {
            *self = SelfCollision::new(n);
        }
        let inv_h = 0.5 / thickness;
        let detect2 = (thickness * (1.0 - 1e-6)).powi(2);
        let mut first = 0;
        for pass in 0..ITERATIONS {
            self.rebuild(&system.particles.position, inv_h);
            let found = self.pass(system, (thickness, detect2, inv_h), fixed, pass == 0, report);
            if pass == 0 {
                first = found;
            }
            if found == 0 {
                break;
            }
        }
        first
    }

    fn pass(
        &self,
        system: &mut System,
        (thickness, detect2, inv_h): (f64, f64, f64),
        fixed: &[bool],
        count: bool,
        report: &mut ContactReport,
    ) -> usize {
        let mut found = 0;
        let adjacency = &system.adjacency;
        let ps = &mut system.particles;
        for p in 0..ps.len() {
            let (frac, c) = cell_of(ps.position[p], inv_h);
            let side = [frac.x, frac.y, frac.z].map(|f| if f >= 0.5 { 1 } else { -1 });
            for k in 0..8 {
                let cell = [
                    c[0] + side[0] * (k & 1) as i64,
                    c[1] + side[1] * ((k >> 1) & 1) as i64,
                    c[2] + side[2] * ((k >> 2) & 1) as i64,
                ];
                let b = hash(cell, self.mask);
                let bucket = &self.sorted[self.start[b] as usize..self.start[b + 1] as usize];
                let after = bucket.partition_point(|&q| q as usize <= p);
                for &q in &bucket[after..] {
                    let q = q as usize;
                    let d = ps.position[p] - ps.position[q];
                    let d2 = d.length_squared();
                    if d2 >= detect2 || adjacency.other[adjacency.range(p)].contains(&(q as u32)) {
                        continue;
                    }
                    let weight = |k: usize| if fixed.get(k).copied().unwrap_or(false) { 0.0 } else { ps.inv_mass[k] };
                    let (wp, wq) = (weight(p), weight(q));
                    let w = wp + wq;
                    if w == 0.0 {
                        continue;
                    }
                    found += 1;
                    let dist = d2.sqrt();
                    if count {
                        report.add(thickness - dist);
                    }
                    let normal = if dist > 1e-12 * thickness { d / dist } else { DVec3::Y };
                    let push = normal * (thickness - dist);
                    ps.position[p] += push * (wp / w);
                    ps.position[q] -= push * (wq / w);
                    let approach = (ps.velocity[p] - ps.velocity[q]).dot(normal);
                    if approach < 0.0 {
                        ps.velocity[p] -= normal * (approach * wp / w);
                        ps.velocity[q] += normal * (approach * wq / w);
                    }
                }
            }
        }
        found
    }
}
