//! The linear solve of a step: matrix-free preconditioned conjugate gradients over the springs,
//! and the fixed-chunk reductions that make it give the same bits on any number of threads.

use super::law::SpringTerm;
use super::{ImplicitSettings, Scratch, Solved, DOT_CHUNK};
use crate::system::System;
use glam::{DMat3, DVec3};
use rayon::prelude::*;

/// Runs `body(first, chunk, partial)` over [`DOT_CHUNK`]-particle chunks of `a` and returns
/// the serial sum of the partials' first entries.
pub(super) fn chunked<A: Send>(
    a: &mut [A],
    partials: &mut [[f64; 2]],
    body: impl Fn(usize, &mut [A], &mut [f64; 2]) + Sync,
) -> [f64; 2] {
    let partials = &mut partials[..a.len().div_ceil(DOT_CHUNK)];
    if a.len() <= DOT_CHUNK || rayon::current_num_threads() == 1 {
        for (c, (chunk, part)) in a.chunks_mut(DOT_CHUNK).zip(partials.iter_mut()).enumerate() {
            body(c * DOT_CHUNK, chunk, part);
        }
    } else {
        a.par_chunks_mut(DOT_CHUNK)
            .zip(partials.par_iter_mut())
            .enumerate()
            .for_each(|(c, (chunk, part))| body(c * DOT_CHUNK, chunk, part));
    }
    partials.iter().fold([0.0; 2], |acc, p| [acc[0] + p[0], acc[1] + p[1]])
}

/// `|a|`, summed by chunks.
pub(super) fn norm(a: &[DVec3], partials: &mut [[f64; 2]]) -> f64 {
    chunked_read(a.len(), partials, |range| range.map(|p| a[p].length_squared()).sum()).sqrt()
}

/// `Σ body(chunk)` over [`DOT_CHUNK`]-particle chunks of `0..n`, each chunk summed by `body`
/// in particle order, then the chunks serially.
fn chunked_read(n: usize, partials: &mut [[f64; 2]], body: impl Fn(std::ops::Range<usize>) -> f64 + Sync) -> f64 {
    let partials = &mut partials[..n.div_ceil(DOT_CHUNK)];
    let run = |c: usize, part: &mut [f64; 2]| part[0] = body(c * DOT_CHUNK..((c + 1) * DOT_CHUNK).min(n));
    if n <= DOT_CHUNK || rayon::current_num_threads() == 1 {
        partials.iter_mut().enumerate().for_each(|(c, part)| run(c, part));
    } else {
        partials.par_iter_mut().enumerate().for_each(|(c, part)| run(c, part));
    }
    partials.iter().fold(0.0, |acc, p| acc + p[0])
}

/// `q = A p` on the free particles (0 on pinned ones), and `p·q`.
fn apply(system: &System, springs: &[SpringTerm], p: &[DVec3], q: &mut [DVec3], partials: &mut [[f64; 2]]) -> f64 {
    let ps = &system.particles;
    let adj = &system.adjacency;
    let sum = chunked(q, partials, |first, chunk, part| {
        let mut dot = 0.0;
        for (k, out) in chunk.iter_mut().enumerate() {
            let i = first + k;
            if ps.inv_mass[i] == 0.0 {
                *out = DVec3::ZERO;
                continue;
            }
            let mut y = ps.mass[i] * p[i];
            for slot in adj.range(i) {
                let t = &springs[adj.spring[slot] as usize];
                let w = p[i] - p[adj.other[slot] as usize];
                y += t.alpha * t.u.dot(w) * t.u + t.beta * w;
            }
            *out = y;
            dot += p[i].dot(y);
        }
        *part = [dot, 0.0];
    });
    sum[0]
}

/// The inverse 3×3 diagonal blocks of `A` (zero on pinned particles).
fn precondition(system: &System, springs: &[SpringTerm], inv_block: &mut [DMat3]) {
    let ps = &system.particles;
    let adj = &system.adjacency;
    crate::stepper::kernels::for_each_chunk(inv_block, DOT_CHUNK, |first, chunk| {
        for (k, out) in chunk.iter_mut().enumerate() {
            let i = first + k;
            if ps.inv_mass[i] == 0.0 {
                *out = DMat3::ZERO;
                continue;
            }
            let mut m = DMat3::from_diagonal(DVec3::splat(ps.mass[i]));
            for slot in adj.range(i) {
                let t = &springs[adj.spring[slot] as usize];
                let u = t.u;
                m += t.alpha * DMat3::from_cols(u * u.x, u * u.y, u * u.z) + DMat3::from_diagonal(DVec3::splat(t.beta));
            }
            *out = m.inverse();
        }
    });
}

/// Solves `A sol = b` by PCG from the guess in `sol` (filtered: zero on pinned particles).
pub(super) fn solve(system: &System, settings: ImplicitSettings, s: &mut Scratch) -> Solved {
    let springs = &s.springs;
    precondition(system, springs, &mut s.inv_block);
    let b_norm = norm(&s.b, &mut s.partials);
    if b_norm == 0.0 {
        s.sol.fill(DVec3::ZERO);
        return (0, 0.0, true);
    }
    apply(system, springs, &s.sol, &mut s.q, &mut s.partials);
    let [mut rz, mut rr] = update_residual(&mut s.r, &mut s.z, &s.b, &s.q, &s.inv_block, &mut s.partials);
    s.p.copy_from_slice(&s.z);
    let target = settings.cg_tolerance * b_norm;
    let mut it = 0;
    while rr.sqrt() > target && it < settings.cg_max_iterations {
        let pq = apply(system, springs, &s.p, &mut s.q, &mut s.partials);
        let alpha = rz / pq;
        let [rz_new, rr_new] =
            step_cg(alpha, &mut s.sol, &mut s.r, &mut s.z, &s.p, &s.q, &s.inv_block, &mut s.partials);
        let beta = rz_new / rz;
        (rz, rr) = (rz_new, rr_new);
        crate::stepper::kernels::for_each_chunk2(&mut s.p, &mut s.z, DOT_CHUNK, |_, p, z| {
            for (p, z) in p.iter_mut().zip(z.iter()) {
                *p = *z + beta * *p;
            }
        });
        it += 1;
    }
    let relative = rr.sqrt() / b_norm;
    (it, relative, relative <= settings.cg_tolerance)
}

/// `r = b − q`, `z = P⁻¹ r`; returns `[r·z, r·r]`.
fn update_residual(
    r: &mut [DVec3],
    z: &mut [DVec3],
    b: &[DVec3],
    q: &[DVec3],
    inv_block: &[DMat3],
    partials: &mut [[f64; 2]],
) -> [f64; 2] {
    let partials = &mut partials[..r.len().div_ceil(DOT_CHUNK)];
    let body = |first: usize, r: &mut [DVec3], z: &mut [DVec3], part: &mut [f64; 2]| {
        let (mut rz, mut rr) = (0.0, 0.0);
        for k in 0..r.len() {
            let i = first + k;
            r[k] = b[i] - q[i];
            z[k] = inv_block[i] * r[k];
            rz += r[k].dot(z[k]);
            rr += r[k].length_squared();
        }
        *part = [rz, rr];
    };
    zip_chunks(r, z, partials, body)
}

/// One CG update: `sol += α p`, `r −= α q`, `z = P⁻¹ r`; returns `[r·z, r·r]`.
#[allow(clippy::too_many_arguments)]
fn step_cg(
    alpha: f64,
    sol: &mut [DVec3],
    r: &mut [DVec3],
    z: &mut [DVec3],
    p: &[DVec3],
    q: &[DVec3],
    inv_block: &[DMat3],
    partials: &mut [[f64; 2]],
) -> [f64; 2] {
    let partials = &mut partials[..r.len().div_ceil(DOT_CHUNK)];
    let body = |c: usize, ((sol, r), z): ((&mut [DVec3], &mut [DVec3]), &mut [DVec3]), part: &mut [f64; 2]| {
        let first = c * DOT_CHUNK;
        let (mut rz, mut rr) = (0.0, 0.0);
        for k in 0..r.len() {
            let i = first + k;
            sol[k] += alpha * p[i];
            r[k] -= alpha * q[i];
            z[k] = inv_block[i] * r[k];
            rz += r[k].dot(z[k]);
            rr += r[k].length_squared();
        }
        *part = [rz, rr];
    };
    if r.len() <= DOT_CHUNK || rayon::current_num_threads() == 1 {
        let chunks = sol.chunks_mut(DOT_CHUNK).zip(r.chunks_mut(DOT_CHUNK)).zip(z.chunks_mut(DOT_CHUNK));
        for (c, (parts, part)) in chunks.zip(partials.iter_mut()).enumerate() {
            body(c, parts, part);
        }
    } else {
        sol.par_chunks_mut(DOT_CHUNK)
            .zip(r.par_chunks_mut(DOT_CHUNK))
            .zip(z.par_chunks_mut(DOT_CHUNK))
            .zip(partials.par_iter_mut())
            .enumerate()
            .for_each(|(c, (parts, part))| body(c, parts, part));
    }
    partials.iter().fold([0.0; 2], |acc, p| [acc[0] + p[0], acc[1] + p[1]])
}

/// Runs `body` over matching [`DOT_CHUNK`] chunks of `a`, `b` and the partials; returns the
/// partials summed serially.
fn zip_chunks(
    a: &mut [DVec3],
    b: &mut [DVec3],
    partials: &mut [[f64; 2]],
    body: impl Fn(usize, &mut [DVec3], &mut [DVec3], &mut [f64; 2]) + Sync,
) -> [f64; 2] {
    if a.len() <= DOT_CHUNK || rayon::current_num_threads() == 1 {
        for (c, ((a, b), part)) in
            a.chunks_mut(DOT_CHUNK).zip(b.chunks_mut(DOT_CHUNK)).zip(partials.iter_mut()).enumerate()
        {
            body(c * DOT_CHUNK, a, b, part);
        }
    } else {
        a.par_chunks_mut(DOT_CHUNK)
            .zip(b.par_chunks_mut(DOT_CHUNK))
            .zip(partials.par_iter_mut())
            .enumerate()
            .for_each(|(c, ((a, b), part))| body(c * DOT_CHUNK, a, b, part));
    }
    partials.iter().fold([0.0; 2], |acc, p| [acc[0] + p[0], acc[1] + p[1]])
}
