//! Stage 1 of the grid stencil (the load) on a CPU with AVX-512F, written with intrinsics:
//! each row's state from its `DVec3`s into structure-of-arrays rows
//! ([`super::StateRow`]), and the averaged assembly's external step
//! ([`super::RowMethod::adjust_row`]), eight particles at a time.
//!
//! Eight `DVec3`s are 24 `f64`s, three registers; each axis comes out of them with two
//! permutations. The compiler kept both plain loops scalar (one field at a time, and for the
//! external step a branch per particle), and turned loops over fixed-size chunks into slower
//! code still. Copies are exact; each product and sum of the external step is the scalar one
//! per lane, in its order (nothing fused), and a pinned particle keeps its state by a masked
//! blend, as the scalar select: the same bits (`tests/perf_equivalence.rs`,
//! `tests/learnt_perf_equivalence.rs`).

use super::spring_rows_avx512::{add, mul};
use glam::DVec3;
use std::arch::x86_64::*;

/// Particles per chunk: one AVX-512 register of `f64`s.
pub const LANES: usize = 8;

/// The x, y and z of eight `DVec3`s (`values`, 24 `f64`s in three registers): lane `k` of axis
/// `a` is value `3k + a`. The first permutation takes those among the first 16 values, the
/// second keeps them and adds the rest from the third register.
#[inline]
#[target_feature(enable = "avx512f")]
fn axes_of(values: [__m512d; 3]) -> [__m512d; 3] {
    let from_first = [
        _mm512_setr_epi64(0, 3, 6, 9, 12, 15, 0, 0),
        _mm512_setr_epi64(1, 4, 7, 10, 13, 0, 0, 0),
        _mm512_setr_epi64(2, 5, 8, 11, 14, 0, 0, 0),
    ];
    let with_third = [
        _mm512_setr_epi64(0, 1, 2, 3, 4, 5, 10, 13),
        _mm512_setr_epi64(0, 1, 2, 3, 4, 8, 11, 14),
        _mm512_setr_epi64(0, 1, 2, 3, 4, 9, 12, 15),
    ];
    std::array::from_fn(|a| {
        let first = _mm512_permutex2var_pd(values[0], from_first[a], values[1]);
        _mm512_permutex2var_pd(first, with_third[a], values[2])
    })
}

/// Eight `DVec3`s from `p`.
///
/// # Safety
/// `p` must point to 24 readable `f64`s.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn load_axes(p: *const f64) -> [__m512d; 3] {
    // SAFETY: the caller's contract.
    axes_of([0, 8, 16].map(|k| unsafe { _mm512_loadu_pd(p.add(k)) }))
}

/// Copies the whole chunks of `position` and `velocity` (`n` each, `n − n % 8` of them) into
/// the first columns of the axis rows `x` and `v`. Returns the columns done; the caller copies
/// the rest.
///
/// # Safety
/// The CPU must have AVX-512F.
#[target_feature(enable = "avx512f")]
pub unsafe fn split_axes(position: &[DVec3], velocity: &[DVec3], x: [&mut [f64]; 3], v: [&mut [f64]; 3]) -> usize {
    let n = position.len();
    assert!(velocity.len() == n && x.iter().chain(&v).all(|row| row.len() >= n), "rows as long as the state");
    let whole = n - n % LANES;
    let (sx, sv) = (position.as_ptr().cast::<f64>(), velocity.as_ptr().cast::<f64>());
    let (px, pv): ([*mut f64; 3], [*mut f64; 3]) =
        (std::array::from_fn(|a| x[a].as_ptr().cast_mut()), std::array::from_fn(|a| v[a].as_ptr().cast_mut()));
    let mut c = 0;
    while c < whole {
        // SAFETY: `c + 8 <= whole <= n`: the state holds `3n` values from each pointer (a
        // `DVec3` is three `f64`s, `repr(C)`), every row at least `n` (asserted).
        unsafe {
            let (xs, vs) = (load_axes(sx.add(3 * c)), load_axes(sv.add(3 * c)));
            for a in 0..3 {
                _mm512_storeu_pd(px[a].add(c), xs[a]);
                _mm512_storeu_pd(pv[a].add(c), vs[a]);
            }
        }
        c += LANES;
    }
    whole
}

/// The whole chunks of columns `0..n − n % 8` (`n = inv_mass.len()`, every row as long):
/// `v ← v + dt (g + m⁻¹ f)` and `x ← x + dt v` per axis where `m⁻¹ ≠ 0`, each particle's state
/// kept where `m⁻¹ = 0` (pinned). Returns the columns done; the caller steps the rest.
///
/// # Safety
/// The CPU must have AVX-512F.
#[target_feature(enable = "avx512f")]
pub unsafe fn external_step(
    x: [&mut [f64]; 3],
    v: [&mut [f64]; 3],
    inv_mass: &[f64],
    external_force: &[DVec3],
    gravity: DVec3,
    dt: f64,
) -> usize {
    let n = inv_mass.len();
    assert!(external_force.len() == n && x.iter().chain(&v).all(|row| row.len() == n), "rows of one length");
    let whole = n - n % LANES;
    let dt = _mm512_set1_pd(dt);
    let g = [_mm512_set1_pd(gravity.x), _mm512_set1_pd(gravity.y), _mm512_set1_pd(gravity.z)];
    let forces = external_force.as_ptr().cast::<f64>();
    let (px, pv): ([*mut f64; 3], [*mut f64; 3]) =
        (std::array::from_fn(|a| x[a].as_ptr().cast_mut()), std::array::from_fn(|a| v[a].as_ptr().cast_mut()));
    let mut c = 0;
    while c < whole {
        // SAFETY: `c + 8 <= whole <= n`; every row holds `n` values and the forces `3n` (a
        // `DVec3` is three `f64`s, `repr(C)`), all asserted above.
        unsafe {
            let inv = _mm512_loadu_pd(inv_mass.as_ptr().add(c));
            let moving = _mm512_cmp_pd_mask::<_CMP_NEQ_UQ>(inv, _mm512_setzero_pd());
            let force = load_axes(forces.add(3 * c));
            for a in 0..3 {
                let (pos, vel) = (_mm512_loadu_pd(px[a].add(c)), _mm512_loadu_pd(pv[a].add(c)));
                let kicked = add(vel, mul(dt, add(g[a], mul(inv, force[a]))));
                let moved = add(pos, mul(dt, kicked));
                _mm512_storeu_pd(pv[a].add(c), _mm512_mask_blend_pd(moving, vel, kicked));
                _mm512_storeu_pd(px[a].add(c), _mm512_mask_blend_pd(moving, pos, moved));
            }
        }
        c += LANES;
    }
    whole
}
