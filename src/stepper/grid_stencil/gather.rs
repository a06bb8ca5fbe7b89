//! Stage 3: each particle's sums over its springs, in the stencil's order.

use super::{
    detect::GridStencil,
    method::RowMethod,
    rows::CHUNK,
    scratch::{padded, ring_offset, BlockScratch, LINE, MAX_ENTRIES},
    stages::Wide,
};

/// Stage 3: the sums of every particle of row `r`, in the stencil's order.
///
/// [`GATHER_GROUP`] entries per pass over the row, each as `s + σ·t` with `σ = ±1` (exact:
/// `−1·t` is `−t` and `s + (−t)` is `s − t`); an entry whose spring row lies above the grid is a
/// zero row.
#[inline(always)]
pub(super) fn gather_row<K: RowMethod>(stencil: &GridStencil, r: usize, scratch: &mut BlockScratch, wide: Wide) {
    let w = stencil.width;
    const ZERO_ROW: usize = usize::MAX;
    let end_channel = K::END_CHANNEL;
    if K::SCALED_TERMS && !stencil.order.is_empty() {
        let mut sums: [&mut [f64]; 6] = scratch_sums(&mut scratch.sums, w);
        for (g, group) in stencil.order.chunks(SCALED_GROUP).enumerate() {
            // Per entry: its two scalar rows, then the three rows of `u` (zeros above the grid).
            let zeros = &scratch.zeros[..w];
            let mut rows: [[&[f64]; 5]; SCALED_GROUP] = [[zeros; 5]; SCALED_GROUP];
            let mut signs = [1.0; SCALED_GROUP];
            for (k, e) in group.iter().enumerate() {
                let dir = stencil.directions[e.direction];
                let (row, shift) = if e.end { (r.checked_sub(dir.dr), -dir.dc) } else { (Some(r), 0) };
                if let Some(row) = row {
                    let first = if e.end { end_channel } else { 0 };
                    let at0 = ring_offset(
                        &scratch.springs,
                        stencil,
                        scratch.term_rows,
                        &scratch.ring_slots,
                        row,
                        e.direction,
                        0,
                    );
                    let at = |term_row: usize| {
                        &scratch.springs[at0 + term_row * padded(w) + (LINE as isize + shift) as usize..][..w]
                    };
                    let channels = K::CHANNELS;
                    rows[k] = [at(first), at(first + 1), at(channels), at(channels + 1), at(channels + 2)];
                    signs[k] = if e.end { -1.0 } else { 1.0 };
                }
            }
            sum_scaled_entries(&mut sums, &rows, &signs, g == 0, wide);
        }
        return;
    }
    // Each entry's first term row (channel 0, x) in the ring, from the entry's column 0: the
    // same for every sum, so found once a row.
    let mut entry_at = [ZERO_ROW; MAX_ENTRIES];
    for (at, e) in entry_at.iter_mut().zip(&stencil.order) {
        let dir = stencil.directions[e.direction];
        let (row, shift) = if e.end { (r.checked_sub(dir.dr), -dir.dc) } else { (Some(r), 0) };
        if let Some(row) = row {
            let first =
                ring_offset(&scratch.springs, stencil, scratch.term_rows, &scratch.ring_slots, row, e.direction, 0);
            *at = first + (LINE as isize + shift) as usize;
        }
    }
    for (k_sum, sum) in scratch.sums.iter_mut().enumerate() {
        let sum = &mut sum[..w];
        if stencil.order.is_empty() {
            sum.fill(0.0);
        }
        let (term, axis) = (k_sum / 3, k_sum % 3);
        for (g, group) in stencil.order.chunks(GATHER_GROUP).enumerate() {
            let mut starts = [ZERO_ROW; GATHER_GROUP];
            let mut signs = [1.0; GATHER_GROUP];
            for (k, e) in group.iter().enumerate() {
                let at = entry_at[g * GATHER_GROUP + k];
                if at != ZERO_ROW {
                    let channel = if e.end { end_channel + term } else { term };
                    starts[k] = at + (channel * 3 + axis) * padded(w);
                    signs[k] = if e.end { -1.0 } else { 1.0 };
                }
            }
            let (springs, zeros) = (&scratch.springs, &scratch.zeros[..w]);
            let row = |k: usize| if starts[k] == ZERO_ROW { zeros } else { &springs[starts[k]..][..w] };
            // Written out rather than `array::from_fn`, which LLVM does not always inline here.
            let t: [&[f64]; GATHER_GROUP] = [row(0), row(1), row(2), row(3), row(4), row(5)];
            sum_entries(sum, &t, &signs, g == 0);
        }
    }
}

/// The six sum rows `[sum][axis]` of a method with two sums, each cut to `n` columns.
#[inline(always)]
pub(super) fn scratch_sums(sums: &mut [Vec<f64>], n: usize) -> [&mut [f64]; 6] {
    let [a, b, c, d, e, f] = sums else { unreachable!("two sums of three axes") };
    [&mut a[..n], &mut b[..n], &mut c[..n], &mut d[..n], &mut e[..n], &mut f[..n]]
}

/// [`sum_entries`] for scaled terms ([`RowMethod::SCALED_TERMS`]): with `rows[k]` entry `k`'s
/// `[s₀, s₁, u_x, u_y, u_z]` rows, sum row `3j + a` gets `± s_j · u_a` for each entry in order
/// (from `+0` for the `first` group), the product the spring stage of an unscaled method would
/// have stored. In the AVX-512F build (`wide`), the sign
/// patterns of the built-in cloths run the AVX-512F kernel (`scaled_gather_avx512`).
#[inline(always)]
pub(super) fn sum_scaled_entries(
    sums: &mut [&mut [f64]; 6],
    rows: &[[&[f64]; 5]; SCALED_GROUP],
    signs: &[f64; SCALED_GROUP],
    first: bool,
    wide: Wide,
) {
    let negative = (0..SCALED_GROUP).filter(|&k| signs[k] < 0.0).fold(0, |mask, k| mask | 1 << k);
    match (negative, first) {
        // Structural, shear and bend springs (end, end, start, start each), and the first two.
        (0b0011_0011_0011, true) => sum_scaled_group::<0b0011_0011_0011, true>(sums, rows, wide),
        (0b0011_0011, true) => sum_scaled_group::<0b0011_0011, true>(sums, rows, wide),
        (_, true) => sum_scaled_group_signed::<true>(sums, rows, signs),
        (_, false) => sum_scaled_group_signed::<false>(sums, rows, signs),
    }
}

/// [`sum_scaled_entries`] for one sign pattern: `−` where bit `k` of `NEGATIVE` is set. In the
/// AVX-512F build (`wide`), the whole chunks of columns run the AVX-512F kernel; the rest (all of them without
/// it) run in chunks of [`CHUNK`] through fixed-size arrays, then one by one.
#[inline(always)]
pub(super) fn sum_scaled_group<const NEGATIVE: u32, const FROM_ZERO: bool>(
    sums: &mut [&mut [f64]; 6],
    rows: &[[&[f64]; 5]; SCALED_GROUP],
    wide: Wide,
) {
    let n = sums[0].len();
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if wide.avx512() {
        // SAFETY: `Wide::Avx512` only in the AVX-512F build of the stage, on a CPU with it (`Wide`).
        done = unsafe { super::scaled_gather_avx512::scaled_group::<NEGATIVE, FROM_ZERO>(sums, rows) };
    }
    let _ = wide;
    let whole = n - n % CHUNK;
    for c in (done..whole).step_by(CHUNK) {
        scaled_columns::<NEGATIVE, FROM_ZERO, CHUNK>(sums, rows, c);
    }
    for c in whole.max(done)..n {
        scaled_columns::<NEGATIVE, FROM_ZERO, 1>(sums, rows, c);
    }
}

/// Columns `c..c + L` of [`sum_scaled_group`].
#[inline(always)]
pub(super) fn scaled_columns<const NEGATIVE: u32, const FROM_ZERO: bool, const L: usize>(
    sums: &mut [&mut [f64]; 6],
    rows: &[[&[f64]; 5]; SCALED_GROUP],
    c: usize,
) {
    let lanes = |row: &[f64]| -> [f64; L] { row[c..c + L].try_into().expect("L columns") };
    let mut acc: [[f64; L]; 6] = if FROM_ZERO { [[0.0; L]; 6] } else { std::array::from_fn(|j| lanes(&sums[j][..])) };
    for (k, entry) in rows.iter().enumerate() {
        let [s0, s1, ux, uy, uz] = entry.map(lanes);
        let (scalars, axes) = ([s0, s1], [ux, uy, uz]);
        let negative = NEGATIVE >> k & 1 == 1;
        for j in 0..2 {
            for a in 0..3 {
                for l in 0..L {
                    let term = scalars[j][l] * axes[a][l];
                    if negative {
                        acc[3 * j + a][l] -= term;
                    } else {
                        acc[3 * j + a][l] += term;
                    }
                }
            }
        }
    }
    for (sum, values) in sums.iter_mut().zip(acc) {
        sum[c..c + L].copy_from_slice(&values);
    }
}

/// [`sum_scaled_entries`] for any sign pattern: `+ σ_k · (s · u)`.
#[inline(always)]
pub(super) fn sum_scaled_group_signed<const FROM_ZERO: bool>(
    sums: &mut [&mut [f64]; 6],
    rows: &[[&[f64]; 5]; SCALED_GROUP],
    signs: &[f64; SCALED_GROUP],
) {
    let n = sums[0].len();
    for c in 0..n {
        let mut acc: [f64; 6] = if FROM_ZERO { [0.0; 6] } else { std::array::from_fn(|j| sums[j][c]) };
        for (entry, sign) in rows.iter().zip(signs) {
            for j in 0..2 {
                for a in 0..3 {
                    acc[3 * j + a] += sign * (entry[j][c] * entry[2 + a][c]);
                }
            }
        }
        for (sum, value) in sums.iter_mut().zip(acc) {
            sum[c] = value;
        }
    }
}

/// `sum ± t[k]` for each entry `k` of a group in order, from `+0` for the `first` group (a
/// sum is `0 + t₁ + t₂ + …`) or from `sum`.
#[inline(always)]
pub(super) fn sum_entries(sum: &mut [f64], t: &[&[f64]; GATHER_GROUP], signs: &[f64; GATHER_GROUP], first: bool) {
    let negative = (0..GATHER_GROUP).filter(|&k| signs[k] < 0.0).fold(0, |mask, k| mask | 1 << k);
    // The sign patterns of the built-in cloths' order (structural, shear, bend, each as end,
    // end, start, start) get their own loops: a subtraction is one operation, a
    // multiplication by −1 and an addition two.
    match (negative, first) {
        (0b11_0011, true) => sum_group::<0b11_0011, true>(sum, t),
        (0b11_0011, false) => sum_group::<0b11_0011, false>(sum, t),
        (0b00_1100, true) => sum_group::<0b00_1100, true>(sum, t),
        (0b00_1100, false) => sum_group::<0b00_1100, false>(sum, t),
        (_, true) => sum_group_signed::<true>(sum, t, signs),
        (_, false) => sum_group_signed::<false>(sum, t, signs),
    }
}

/// `sum[c] ± t[k][c]` for each entry `k` in order, `−` where bit `k` of `NEGATIVE` is set;
/// from `+0` instead of `sum[c]` when `FROM_ZERO`.
#[inline(always)]
pub(super) fn sum_group<const NEGATIVE: u32, const FROM_ZERO: bool>(sum: &mut [f64], t: &[&[f64]; GATHER_GROUP]) {
    for c in 0..sum.len() {
        let mut s = if FROM_ZERO { 0.0 } else { sum[c] };
        for (k, t) in t.iter().enumerate() {
            if NEGATIVE >> k & 1 == 1 {
                s -= t[c];
            } else {
                s += t[c];
            }
        }
        sum[c] = s;
    }
}

/// `sum[c] + σ_k·t[k][c]` for each entry `k` in order: any sign pattern (from `+0` when
/// `FROM_ZERO`).
#[inline(always)]
pub(super) fn sum_group_signed<const FROM_ZERO: bool>(
    sum: &mut [f64],
    t: &[&[f64]; GATHER_GROUP],
    signs: &[f64; GATHER_GROUP],
) {
    for c in 0..sum.len() {
        let mut s = if FROM_ZERO { 0.0 } else { sum[c] };
        for k in 0..GATHER_GROUP {
            s += signs[k] * t[k][c];
        }
        sum[c] = s;
    }
}

/// Entries summed per pass of [`gather_row`].
pub(super) const GATHER_GROUP: usize = 6;
const _: () = assert!(GATHER_GROUP == 6, "six rows written out in gather_row");

/// Entries summed per pass for scaled terms: every entry of the built-in cloths' order at once,
/// so that a row's sums are set up and written once.
pub(crate) const SCALED_GROUP: usize = 12;
