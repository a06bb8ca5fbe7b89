//! Stage 3 of the grid stencil for scaled terms ([`super::RowMethod::SCALED_TERMS`])
//! on a CPU with AVX-512F, written with intrinsics: six sums of a chunk of eight particles in
//! registers, over a group of twelve entries, each `± s · u` from an entry's two scalar rows and
//! the three rows of its spring's `u`.
//!
//! The compiler's vectoriser turned the same loop into scalar code, or kept the six sums in
//! arrays that it shuffled lane by lane; this is the loop as it is meant to run. Each product
//! and each addition is the scalar one per lane (nothing fused), in the entries' order, so the
//! sums are the generic gather's bits (`tests/learnt_perf_equivalence.rs`).

use super::spring_rows_avx512::{add, mul, sub};
use super::CHUNK;
use std::arch::x86_64::*;

/// Entries of one group: the twelve of a built-in cloth's particle (structural, shear and
/// bend springs, each from both ends).
pub const ENTRIES: usize = super::SCALED_GROUP;
const _: () = assert!(ENTRIES == 12, "twelve entries written out below");

/// The whole chunks of columns of `sums` (row `3j + a`, each `n` long): `± s_j · u_a` for each
/// entry `k` in order, with `rows[k] = [s₀, s₁, u_x, u_y, u_z]`, `−` where bit `k` of
/// `NEGATIVE` is set, from `+0` when `FROM_ZERO` or else from the sums. Returns the columns done, `n − n % 8`; the
/// caller sums
/// the rest.
///
/// # Safety
/// The CPU must have AVX-512F.
#[target_feature(enable = "avx512f")]
pub unsafe fn scaled_group<const NEGATIVE: u32, const FROM_ZERO: bool>(
    sums: &mut [&mut [f64]; 6],
    rows: &[[&[f64]; 5]; ENTRIES],
) -> usize {
    let n = sums[0].len();
    assert!(
        sums.iter().all(|row| row.len() == n) && rows.iter().flatten().all(|row| row.len() >= n),
        "every row at least as long as the sums"
    );
    let whole = n - n % CHUNK;
    let out: [*mut f64; 6] = std::array::from_fn(|j| sums[j].as_mut_ptr());
    let p: [[*const f64; 5]; ENTRIES] = std::array::from_fn(|k| std::array::from_fn(|j| rows[k][j].as_ptr()));
    let mut c = 0;
    while c < whole {
        // SAFETY: `c + 8 <= whole <= n`, and every row holds at least `n` values (asserted).
        unsafe {
            let mut acc: [__m512d; 6] = if FROM_ZERO {
                [_mm512_setzero_pd(); 6]
            } else {
                std::array::from_fn(|j| _mm512_loadu_pd(out[j].add(c)))
            };
            macro_rules! entries {
                ($($k:literal)*) => {$(
                    let axes = [
                        _mm512_loadu_pd(p[$k][2].add(c)),
                        _mm512_loadu_pd(p[$k][3].add(c)),
                        _mm512_loadu_pd(p[$k][4].add(c)),
                    ];
                    for j in 0..2 {
                        let scalar = _mm512_loadu_pd(p[$k][j].add(c));
                        for a in 0..3 {
                            let term = mul(scalar, axes[a]);
                            acc[3 * j + a] = if NEGATIVE >> $k & 1 == 1 {
                                sub(acc[3 * j + a], term)
                            } else {
                                add(acc[3 * j + a], term)
                            };
                        }
                    }
                )*};
            }
            entries!(0 1 2 3 4 5 6 7 8 9 10 11);
            for (j, value) in acc.into_iter().enumerate() {
                _mm512_storeu_pd(out[j].add(c), value);
            }
        }
        c += CHUNK;
    }
    whole
}
