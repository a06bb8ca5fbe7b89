//! Stage 2 of the grid stencil on a CPU with AVX-512F, written with intrinsics: the spring
//! terms of a row, eight springs per instruction, with the lengths of each chunk computed two
//! chunks ahead of its terms.
//!
//! A spring's square root and division run on the divider, which takes about 35 cycles per
//! chunk of eight and cannot overlap itself. When each chunk computes its own lengths and then
//! its terms, the terms wait some 50 cycles for the division, and the out-of-order window fills
//! with waiting terms before the next chunk's square root is reached: the divider idles. The
//! learnt terms, which do the most work after the division, lose the most. Here the lengths of
//! chunk `i + 2` are computed before the terms of chunk `i`, so the divider's next work is
//! always early in program order, and the terms of chunk `i` find their lengths ready. On
//! one-thread `warp-cloth-128` this took the superposed spring stage from 2.2 to 1.9 ns a
//! spring (the divider alone: 1.47) and both learnt steps 5 % faster. The reference's force,
//! short after its division, gained nothing (its compiled form was 2 % faster) and keeps the
//! generic stage; one chunk or three ahead did no better than two.
//!
//! The compiler's vectoriser could not be made to keep that order (it scalarised the terms or
//! moved the lengths back), so the learnt methods' stage is written with intrinsics. Each method's
//! [`WideTerm`] sits beside its scalar term in the method's file and performs the scalar term's
//! operations in the same order: IEEE addition, multiplication, division and square root are
//! exact per lane and nothing is fused, so every lane gives the bits of the scalar term
//! (`tests/perf_equivalence.rs` and `tests/learnt_perf_equivalence.rs` compare them).

use super::{StateRow, CHUNK};
use std::arch::x86_64::*;

/// Eight `f64` lanes.
pub type V = __m512d;

/// `x` in every lane.
#[inline]
#[target_feature(enable = "avx512f")]
pub fn splat(x: f64) -> V {
    _mm512_set1_pd(x)
}

/// `a + b`, `a − b`, `a · b` per lane (rounded once each, as the scalar operations).
#[inline]
#[target_feature(enable = "avx512f")]
pub fn add(a: V, b: V) -> V {
    _mm512_add_pd(a, b)
}

/// See [`add`].
#[inline]
#[target_feature(enable = "avx512f")]
pub fn sub(a: V, b: V) -> V {
    _mm512_sub_pd(a, b)
}

/// See [`add`].
#[inline]
#[target_feature(enable = "avx512f")]
pub fn mul(a: V, b: V) -> V {
    _mm512_mul_pd(a, b)
}

/// `−a` (the sign bit flipped, as the scalar negation).
#[inline]
#[target_feature(enable = "avx512f")]
pub fn neg(a: V) -> V {
    _mm512_castsi512_pd(_mm512_xor_si512(_mm512_castpd_si512(a), _mm512_set1_epi64(i64::MIN)))
}

/// `a · b` as glam's `DVec3::dot`: `(a_x b_x + a_y b_y) + a_z b_z`.
#[inline]
#[target_feature(enable = "avx512f")]
pub fn dot(a: [V; 3], b: [V; 3]) -> V {
    add(add(mul(a[0], b[0]), mul(a[1], b[1])), mul(a[2], b[2]))
}

/// `s · u` per axis, as `f64 × DVec3`.
#[inline]
#[target_feature(enable = "avx512f")]
pub fn scale(s: V, u: [V; 3]) -> [V; 3] {
    [mul(s, u[0]), mul(s, u[1]), mul(s, u[2])]
}

/// `a − b` per axis.
#[inline]
#[target_feature(enable = "avx512f")]
pub fn sub3(a: [V; 3], b: [V; 3]) -> [V; 3] {
    [sub(a[0], b[0]), sub(a[1], b[1]), sub(a[2], b[2])]
}

/// `(r₀ + r_e e) + r_v w`, as [`crate::spring_model::LinearSpring`] predicts a row.
#[inline]
#[target_feature(enable = "avx512f")]
pub fn predict(r: [f64; 3], e: V, w: V) -> V {
    add(add(splat(r[0]), mul(splat(r[1]), e)), mul(splat(r[2]), w))
}

/// A chunk of springs' geometry: `d = x_a − x_b`, `|d|²`, `|d|` and `1/|d|`, as
/// `DVec3::length` and the scalar terms compute them.
#[derive(Clone, Copy)]
pub struct Lengths {
    /// `x_a − x_b`, per axis.
    pub d: [V; 3],
    /// `|d|² = (d_x² + d_y²) + d_z²`.
    pub squared: V,
    /// `|d| = √|d|²`.
    pub len: V,
    /// `1/|d|`.
    pub inv_len: V,
}

/// One method's spring terms, eight springs at a time.
pub trait WideTerm<const K: usize> {
    /// The `K` term rows of the springs with geometry `g` and end velocities `va`, `vb`: the
    /// scalar term's operations, in its order.
    ///
    /// # Safety
    /// The CPU must have AVX-512F.
    unsafe fn terms(&self, g: Lengths, va: [V; 3], vb: [V; 3]) -> [V; K];
}

/// The three rows of `cols` at column `c`.
#[inline]
#[target_feature(enable = "avx512f")]
fn load3(rows: [&[f64]; 3], c: usize) -> [V; 3] {
    // `c + CHUNK <= len` is checked by the slice; the load itself is unaligned.
    rows.map(|row| {
        let lanes: &[f64; CHUNK] = row[c..c + CHUNK].try_into().expect("a full chunk");
        // SAFETY: `lanes` is eight readable `f64`s.
        unsafe { _mm512_loadu_pd(lanes.as_ptr()) }
    })
}

/// The geometry of the springs `a[c..c + 8] → b[c..c + 8]`.
#[inline]
#[target_feature(enable = "avx512f")]
fn lengths(xa: [&[f64]; 3], xb: [&[f64]; 3], c: usize) -> Lengths {
    let d = sub3(load3(xa, c), load3(xb, c));
    let squared = dot(d, d);
    let len = _mm512_sqrt_pd(squared);
    Lengths { d, squared, len, inv_len: _mm512_div_pd(splat(1.0), len) }
}

/// The terms of every spring `a[c] → b[b_first + c]` (`c` in `a_cols`), row `k` into
/// `out[k]`, as [`super::spring_terms`] computes them; with `longest`, also
/// raises it to the largest `|x_a − x_b|²` (a NaN skipped). Returns false, having done
/// nothing, for a row shorter than a chunk (the caller's scalar path then runs).
///
/// # Safety
/// The CPU must have AVX-512F.
#[target_feature(enable = "avx512f")]
pub unsafe fn spring_row<const K: usize>(
    method: &impl WideTerm<K>,
    a: &StateRow,
    b: &StateRow,
    a_cols: std::ops::Range<usize>,
    b_first: usize,
    out: &mut [&mut [f64]],
    longest: Option<&mut f64>,
) -> bool {
    let n = a_cols.len();
    if n < CHUNK {
        return false;
    }
    assert!(out.len() == K && out.iter().all(|row| row.len() == n), "K rows of the row's length");
    let (xa, va) = a.columns(a_cols);
    let (xb, vb) = b.columns(b_first..b_first + n);
    // Whole chunks, then one that ends at `n` and overlaps the one before it (its columns
    // computed twice, to the same bits).
    let whole = n / CHUNK;
    let chunks = whole + usize::from(!n.is_multiple_of(CHUNK));
    let start = |i: usize| if i < whole { i * CHUNK } else { n - CHUNK };
    let mut now = lengths(xa, xb, start(0));
    let mut next = if chunks > 1 { lengths(xa, xb, start(1)) } else { now };
    // `max(d², m)` is `d²` when `d² > m`, and `m` otherwise (a NaN `d²` included), as the
    // scalar maximum.
    let mut most = splat(f64::NEG_INFINITY);
    for i in 0..chunks {
        // Past the last chunk there is nothing to compute ahead (on a row of 8 chunks, two
        // more would cost a quarter more divisions).
        let after_next = if i + 2 < chunks { lengths(xa, xb, start(i + 2)) } else { next };
        let c = start(i);
        // SAFETY: the CPU has AVX-512F (this function's contract).
        let terms = unsafe { method.terms(now, load3(va, c), load3(vb, c)) };
        for (row, term) in out.iter_mut().zip(terms) {
            let lanes: &mut [f64; CHUNK] = (&mut row[c..c + CHUNK]).try_into().expect("a full chunk");
            // SAFETY: `lanes` is eight writable `f64`s.
            unsafe { _mm512_storeu_pd(lanes.as_mut_ptr(), term) };
        }
        most = _mm512_max_pd(now.squared, most);
        (now, next) = (next, after_next);
    }
    if let Some(longest) = longest {
        let mut lanes = [0.0; CHUNK];
        // SAFETY: `lanes` is eight writable `f64`s.
        unsafe { _mm512_storeu_pd(lanes.as_mut_ptr(), most) };
        *longest = lanes.into_iter().fold(*longest, |m, d2| if d2 > m { d2 } else { m });
    }
    true
}
