//! Semi-implicit Euler with a fast spring formula: `msm-semi-implicit-fast`, opt-in.
//!
//! The reference spring force ([`crate::forces::spring_force`], Warp's arithmetic) takes one
//! square root and one division per spring in `f64`, `|d| = √s` and `1/|d|` with `s = d·d`.
//! Both run on the divider, which does not pipeline. This stepper computes the same force with
//! `r ≈ 1/√s` from an `f32` seed and two Newton steps in `f64`, and then `|d| = s·r`, `u = d·r`:
//!
//! ```text
//! seed:    r₀ = f64(1 / √f32(s))                    (f32 IEEE square root and division)
//! Newton:  r_{k+1} = r_k · (3/2 − (s/2 · r_k) · r_k),  k = 0, 1
//! ```
//!
//! The seed's relative error is at most about `1.5 · 2⁻²⁴ ≈ 1e-7` (the rounding of `s` to
//! `f32`, of its square root and of the division). Each Newton step takes a relative error `e`
//! to about `3e²/2`: `1e-7 → 1.5e-14 → 3e-28`, so two steps reach the rounding of the `f64`
//! operations themselves. `tests/fast_formula.rs` checks over a million values of `s` from
//! `1e-300` to `1e300` that `r` and `|d|` are within 3 ulps of the reference's `1/√s` and `√s`
//! (themselves rounded twice and once), and over a million random springs (`|d|` from `1e-150`
//! to `1e150` m, a tenth with the rest length equal to the length) that the force is within
//! 8 ulps (6 seen) of the exact formula's on the scale of its terms, `k|d| + kL + c|v_i − v_j|`
//! (the scale against which the cancellations in `|d| − L` and in the closing speed are
//! measured). Where `s` is not a normal `f32` (`|d|` below about `1.1e-19` or above
//! `1.8e19` m, zero, infinite or NaN) the reference's `√s` and `1/√s` are used, per lane, so
//! such springs give the reference's bits.
//!
//! The divider's work per spring is then two `f32` operations, four lanes to an SSE register,
//! instead of two `f64` ones: the rest is multiplications and additions, which pipeline.
//!
//! **Why it is opt-in.** The result is not the reference's bits (a few ulps per spring), so
//! it does not reproduce Warp's trajectories bit for bit, or `msm-semi-implicit`'s; over a
//! run the difference grows as any rounding difference does in a cloth (`tests/fast_formula.rs`
//! bounds it on a moving cloth over 400 steps). It is deterministic: the seed is IEEE `f32`
//! arithmetic, correctly rounded on every CPU, and every other operation a rounded `f64`
//! multiplication or subtraction (nothing fused), so it gives the same bits on every
//! instruction set (plain, AVX2, AVX-512F), CPU, strategy and thread count. A seed from the
//! CPU's approximate reciprocal square roots (`rsqrtps`, `vrsqrt14pd`) would differ between
//! instruction sets and between Intel and AMD, and with it the last bits of `r`.
//!
//! The stencil's spring rows evaluate blocks of sixteen springs: the differences and `s`, then
//! `r` and `|d|` of every lane (vectorised), then, only when a lane's `s` is out of range, the
//! exact lengths of those lanes, then the force. The stages' baseline, AVX2 and AVX-512F
//! builds compile this one code. Per spring and per particle, the same formula runs one
//! spring at a time.

use super::engine::{FastStepper, StepMethod, Strategy};
use super::grid_stencil::{Columns, ColumnsMut, GridStencil, RowMethod, StateRow, CHUNK};
use super::kernels::{Neighbour, SpringClass, SpringClasses, StepLayout};
use super::semi_implicit_euler::{
    step_per_particle_with, step_per_spring_with, ForceScratch, SemiImplicitMethod, SpringForceRows,
};
use crate::error::Result;
use crate::system::{Springs, System};
use glam::DVec3;

/// Newton steps after the seed: two take its `1e-7` to the rounding of `f64`.
pub const NEWTON_STEPS: usize = 2;

/// Whether the seed and Newton steps hold for `s`: a normal, finite, positive `f64` that is
/// also one as an `f32` (`|d|` from about `1.1e-19` to `1.8e19` m).
#[inline(always)]
#[must_use]
pub fn in_fast_range(s: f64) -> bool {
    (f64::from(f32::MIN_POSITIVE)..=f64::from(f32::MAX)).contains(&s)
}

/// `1/√s` from the `f32` seed and [`NEWTON_STEPS`] Newton steps, for `s` in [`in_fast_range`]
/// (elsewhere the result means nothing).
#[inline(always)]
#[must_use]
pub fn fast_inv_sqrt(s: f64) -> f64 {
    let half = 0.5 * s;
    // `s as f32` rounds to nearest (out of range it saturates, and `in_fast_range` is false).
    #[allow(clippy::cast_possible_truncation)]
    let mut r = f64::from(1.0 / (s as f32).sqrt());
    for _ in 0..NEWTON_STEPS {
        r *= 1.5 - (half * r) * r;
    }
    r
}

/// `(|d|, 1/|d|)` of a spring with `s = d·d`: `(s·r, r)` with `r` = [`fast_inv_sqrt`] where
/// `s` is in [`in_fast_range`], else the reference's `(√s, 1/√s)`.
#[inline(always)]
#[must_use]
pub fn fast_lengths(s: f64) -> (f64, f64) {
    if in_fast_range(s) {
        let r = fast_inv_sqrt(s);
        (s * r, r)
    } else {
        exact_lengths(s)
    }
}

/// The reference's `(√s, 1/√s)`.
#[inline(always)]
fn exact_lengths(s: f64) -> (f64, f64) {
    let len = s.sqrt();
    (len, 1.0 / len)
}

/// The force of one spring on its first particle, [`crate::forces::spring_force`]'s formula
/// with [`fast_lengths`]: `−(k (|d| − L) + c (v_i − v_j)·u) u`, `u = d · r`. Swapping the ends
/// negates it exactly, as the reference's.
#[inline(always)]
#[must_use]
pub fn fast_spring_force(
    xi: DVec3,
    xj: DVec3,
    vi: DVec3,
    vj: DVec3,
    rest_length: f64,
    stiffness: f64,
    damping: f64,
) -> DVec3 {
    let d = xi - xj;
    let (len, inv_len) = fast_lengths(d.dot(d));
    force_from(d, len, inv_len, vi - vj, rest_length, stiffness, damping)
}

/// The force from a spring's `d`, `|d|`, `1/|d|` and relative velocity, in the reference's
/// order.
#[inline(always)]
fn force_from(d: DVec3, len: f64, inv_len: f64, dv: DVec3, rest_length: f64, stiffness: f64, damping: f64) -> DVec3 {
    let u = d * inv_len;
    let elongation = len - rest_length;
    let closing_speed = dv.dot(u);
    -(stiffness * elongation + damping * closing_speed) * u
}

/// [`fast_spring_force`] with a class's parameters.
#[inline(always)]
fn force_of(xi: DVec3, xj: DVec3, vi: DVec3, vj: DVec3, c: SpringClass) -> DVec3 {
    fast_spring_force(xi, xj, vi, vj, c.rest_length, c.stiffness, c.damping)
}

/// The fast semi-implicit Euler: the [`FastStepper`] engine over [`SemiImplicitFastMethod`].
pub type SemiImplicitFastEuler = FastStepper<SemiImplicitFastMethod>;

impl FastStepper<SemiImplicitFastMethod> {
    /// A stepper with a fixed strategy (benchmarks and tests).
    #[must_use]
    pub fn with_strategy(strategy: Strategy) -> Self {
        FastStepper::with_method(SemiImplicitFastMethod, strategy)
    }
}

/// Semi-implicit Euler with [`fast_spring_force`] as a [`StepMethod`]: the reference's kick
/// and drift, its strategies and its scratch.
#[derive(Debug, Clone, Copy, Default)]
pub struct SemiImplicitFastMethod;

impl StepMethod for SemiImplicitFastMethod {
    const NAME: &'static str = "msm-semi-implicit-fast";
    const PER_SPRING_MAX_SPRINGS: usize = SemiImplicitMethod::PER_SPRING_MAX_SPRINGS;

    type Rows<'a> = &'a FastForceRows;
    type Stencil = FastForceRows;
    type Scratch = ForceScratch;

    fn check_dt(&self, dt: f64) -> Result<()> {
        super::check_dt(dt)
    }

    fn stencil(&self, _system: &System, grid: &GridStencil) -> FastForceRows {
        FastForceRows { exact: SpringForceRows { classes: grid.classes() } }
    }

    fn rows<'a>(&'a self, stencil: &'a FastForceRows) -> &'a FastForceRows {
        stencil
    }

    fn prepare_scratch(&self, system: &System, layout: &StepLayout, chosen: Strategy, scratch: &mut ForceScratch) {
        SemiImplicitMethod.prepare_scratch(system, layout, chosen, scratch);
    }

    fn scratch_fits(scratch: &ForceScratch, system: &System, chosen: Strategy) -> bool {
        SemiImplicitMethod::scratch_fits(scratch, system, chosen)
    }

    fn step_per_spring(&self, layout: &StepLayout, scratch: &mut ForceScratch, system: &mut System, dt: f64) {
        step_per_spring_with(layout, scratch, system, dt, fast_spring_pass);
    }

    fn step_per_particle(&self, layout: &StepLayout, scratch: &mut ForceScratch, system: &mut System, dt: f64) {
        step_per_particle_with(layout, scratch, system, dt, fast_gather_twice);
    }
}

/// Forces of springs `first..first + fx.len()` on their `i`, one [`fast_spring_force`] each.
#[allow(clippy::too_many_arguments)]
fn fast_spring_pass(
    first: usize,
    fx: &mut [f64],
    fy: &mut [f64],
    fz: &mut [f64],
    springs: &Springs,
    classes: &SpringClasses,
    x: &[DVec3],
    v: &[DVec3],
) {
    let n = fx.len();
    let (ii, jj) = (&springs.i[first..first + n], &springs.j[first..first + n]);
    let cc = &classes.of_spring[first..first + n];
    for k in 0..n {
        let (i, j) = (ii[k] as usize, jj[k] as usize);
        let f = force_of(x[i], x[j], v[i], v[j], classes.classes[cc[k] as usize]);
        (fx[k], fy[k], fz[k]) = (f.x, f.y, f.z);
    }
}

/// The sum of a particle's spring forces, each from its side, in adjacency order.
fn fast_gather_twice(
    xp: DVec3,
    vp: DVec3,
    neighbours: &[Neighbour],
    x: &[DVec3],
    v: &[DVec3],
    classes: &[SpringClass],
) -> DVec3 {
    let mut sum = DVec3::ZERO;
    for nb in neighbours {
        let q = nb.other as usize;
        sum += force_of(xp, x[q], vp, v[q], classes[nb.class as usize]);
    }
    sum
}

/// The fast formula as a [`RowMethod`]: [`fast_spring_force`] per spring, the reference's
/// update ([`SpringForceRows`]).
#[derive(Debug, Clone, Default)]
pub struct FastForceRows {
    /// The reference's rows: the spring classes and the update.
    exact: SpringForceRows,
}

impl FastForceRows {
    /// The rows of a stencil with these spring classes, one per direction.
    #[must_use]
    pub fn new(classes: Vec<SpringClass>) -> Self {
        FastForceRows { exact: SpringForceRows { classes } }
    }
}

impl RowMethod for FastForceRows {
    const CHANNELS: usize = 1;
    const END_CHANNEL: usize = 0;
    const SUMS: usize = 1;

    #[inline(always)]
    fn spring_row(
        &self,
        direction: usize,
        a: &StateRow,
        b: &StateRow,
        a_cols: std::ops::Range<usize>,
        b_first: usize,
        out: &mut [&mut [f64]],
        longest: Option<&mut f64>,
    ) {
        let class = self.exact.classes[direction];
        match longest {
            Some(longest) => fast_force_row::<true>(class, a, b, a_cols, b_first, out, longest),
            None => fast_force_row::<false>(class, a, b, a_cols, b_first, out, &mut 0.0),
        }
    }

    #[inline(always)]
    fn update_row(
        &self,
        system: &System,
        dt: f64,
        first: usize,
        state: Columns<'_>,
        sums: &[Vec<f64>],
        next_x: &mut [DVec3],
        next_v: &mut [DVec3],
    ) {
        self.exact.update_row(system, dt, first, state, sums, next_x, next_v);
    }

    #[inline(always)]
    fn update_row_kept(
        &self,
        system: &System,
        dt: f64,
        first: usize,
        state: ColumnsMut<'_>,
        sums: &[Vec<f64>],
        next_x: &mut [DVec3],
        next_v: &mut [DVec3],
    ) {
        self.exact.update_row_kept(system, dt, first, state, sums, next_x, next_v);
    }
}

/// Springs whose lengths one pass of [`fast_force_row`] computes together: the seed and Newton
/// steps of one lane are a chain of some forty cycles, so four AVX2 registers' worth are in
/// flight at once.
const LENGTH_BLOCK: usize = 2 * CHUNK;

/// Stage 2 of the fast formula: the forces of the springs `a[c] → b[b_first + c]` (`c` in
/// `a_cols`) into `out` (x, y, z), in blocks of [`LENGTH_BLOCK`], then chunks of [`CHUNK`] (the
/// last one overlapping the one before, to the same bits: each lane is a pure function of its
/// spring), a row shorter than a chunk one by one; with `LONGEST`, also raises `longest` to
/// the largest `s = |x_a − x_b|²` (a NaN skipped).
#[inline(always)]
fn fast_force_row<const LONGEST: bool>(
    class: SpringClass,
    a: &StateRow,
    b: &StateRow,
    a_cols: std::ops::Range<usize>,
    b_first: usize,
    out: &mut [&mut [f64]],
    longest: &mut f64,
) {
    let n = a_cols.len();
    let (xa, va) = a.columns(a_cols);
    let (xb, vb) = b.columns(b_first..b_first + n);
    let [ox, oy, oz] = out else { unreachable!("three term rows") };
    let mut out = [&mut **ox, &mut **oy, &mut **oz];
    let rows = ([xa, xb], [va, vb]);
    let mut most = [*longest; CHUNK];
    let blocks = n / LENGTH_BLOCK * LENGTH_BLOCK;
    for c0 in (0..blocks).step_by(LENGTH_BLOCK) {
        let block_most = fast_lanes::<LENGTH_BLOCK, LONGEST>(class, rows, &mut out, c0);
        most[0] = max_skipping_nan(most[0], block_most);
    }
    let full = n - n % CHUNK;
    let last = if n >= CHUNK && n > full { Some(n - CHUNK) } else { None };
    for c0 in (blocks..full).step_by(CHUNK).chain(last) {
        let chunk_most = fast_lanes::<CHUNK, LONGEST>(class, rows, &mut out, c0);
        most[1] = max_skipping_nan(most[1], chunk_most);
    }
    let rest = if last.is_some() { n..n } else { full..n };
    let SpringClass { rest_length, stiffness, damping } = class;
    for c in rest {
        let at = |s: [&[f64]; 3]| DVec3::new(s[0][c], s[1][c], s[2][c]);
        let (pa, pb) = (at(xa), at(xb));
        let f = fast_spring_force(pa, pb, at(va), at(vb), rest_length, stiffness, damping);
        (out[0][c], out[1][c], out[2][c]) = (f.x, f.y, f.z);
        if LONGEST {
            most[2] = max_skipping_nan(most[2], (pa - pb).length_squared());
        }
    }
    if LONGEST {
        *longest = most.into_iter().fold(*longest, max_skipping_nan);
    }
}

/// `s` when `s > m`, else `m` (a NaN `s` skipped).
#[inline(always)]
fn max_skipping_nan(m: f64, s: f64) -> f64 {
    if s > m {
        s
    } else {
        m
    }
}

/// Three rows, one per axis.
type Axes<'a> = [&'a [f64]; 3];

/// Columns `c0..c0 + L` of [`fast_force_row`]: the differences and `s` of every lane, then
/// `r` and `|d|` of every lane, then the exact lengths of the lanes whose `s` is not normal
/// (none, nearly always), then the forces. Returns the largest `s` with `LONGEST`.
#[inline(always)]
fn fast_lanes<const L: usize, const LONGEST: bool>(
    class: SpringClass,
    ([xa, xb], [va, vb]): ([Axes<'_>; 2], [Axes<'_>; 2]),
    out: &mut [&mut [f64]; 3],
    c0: usize,
) -> f64 {
    let SpringClass { rest_length, stiffness, damping } = class;
    let lanes = |s: &[f64]| -> [f64; L] { s[c0..c0 + L].try_into().expect("a full chunk") };
    let (pa, pb) = (xa.map(lanes), xb.map(lanes));
    let mut d = [[0.0; L]; 3];
    let mut s = [0.0; L];
    for l in 0..L {
        for k in 0..3 {
            d[k][l] = pa[k][l] - pb[k][l];
        }
        s[l] = (d[0][l] * d[0][l] + d[1][l] * d[1][l]) + d[2][l] * d[2][l];
    }
    let (mut len, mut inv) = ([0.0; L], [0.0; L]);
    let mut all_fast = true;
    for l in 0..L {
        inv[l] = fast_inv_sqrt(s[l]);
        len[l] = s[l] * inv[l];
        all_fast &= in_fast_range(s[l]);
    }
    if !all_fast {
        for l in (0..L).filter(|&l| !in_fast_range(s[l])) {
            (len[l], inv[l]) = exact_lengths(s[l]);
        }
    }
    // `force_from` per lane, written on arrays (the same operations in the same order).
    let (wa, wb) = (va.map(lanes), vb.map(lanes));
    let mut f = [[0.0; L]; 3];
    for l in 0..L {
        let u = [d[0][l] * inv[l], d[1][l] * inv[l], d[2][l] * inv[l]];
        let dv = [wa[0][l] - wb[0][l], wa[1][l] - wb[1][l], wa[2][l] - wb[2][l]];
        let elongation = len[l] - rest_length;
        let closing_speed = (dv[0] * u[0] + dv[1] * u[1]) + dv[2] * u[2];
        let scale = -(stiffness * elongation + damping * closing_speed);
        for k in 0..3 {
            f[k][l] = scale * u[k];
        }
    }
    for (row, values) in out.iter_mut().zip(&f) {
        row[c0..c0 + L].copy_from_slice(values);
    }
    if LONGEST {
        s.into_iter().fold(f64::NEG_INFINITY, max_skipping_nan)
    } else {
        f64::NEG_INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stepper::grid_stencil;
    use crate::{scene, Stepper};

    /// The chunked row gives the one-spring formula's bits, lane for lane, including lanes
    /// whose `s` is zero, subnormal or infinite among normal ones.
    #[test]
    #[allow(clippy::needless_range_loop)] // columns index several rows
    fn the_chunked_row_is_the_formula_per_spring() {
        let n = 21;
        let mut a = StateRow::default();
        let mut b = StateRow::default();
        for axes in [&mut a.x, &mut a.v, &mut b.x, &mut b.v] {
            *axes = [vec![0.0; n + 4], vec![0.0; n + 4], vec![0.0; n + 4]];
        }
        for c in 0..n + 4 {
            let t = c as f64;
            for k in 0..3 {
                a.x[k][c] = (t * 0.37 + k as f64).sin();
                b.x[k][c] = a.x[k][c] + 0.1 * (t * 0.11 + k as f64).cos();
                a.v[k][c] = (t * 0.7 - k as f64).cos();
                b.v[k][c] = (t * 0.3 + k as f64).sin();
            }
        }
        // Lane 3: coincident ends (s = 0); lane 9: s subnormal; lane 12: s infinite.
        for k in 0..3 {
            b.x[k][1 + 3 + 2] = a.x[k][1 + 3];
        }
        b.x[0][1 + 9 + 2] = a.x[0][1 + 9] + 1e-160;
        (b.x[1][1 + 9 + 2], b.x[2][1 + 9 + 2]) = (a.x[1][1 + 9], a.x[2][1 + 9]);
        b.x[0][1 + 12 + 2] = 1e300;
        let class = SpringClass { rest_length: 0.1, stiffness: 300.0, damping: 2.0 };
        let rows = FastForceRows::new(vec![class]);
        let mut out = vec![vec![0.0; n]; 3];
        let mut refs: Vec<&mut [f64]> = out.iter_mut().map(|r| &mut r[..]).collect();
        let mut longest = f64::NEG_INFINITY;
        rows.spring_row(0, &a, &b, 1..1 + n, 3, &mut refs, Some(&mut longest));
        let mut most = f64::NEG_INFINITY;
        for c in 0..n {
            let at = |s: &[Vec<f64>; 3], i: usize| DVec3::new(s[0][i], s[1][i], s[2][i]);
            let (xa, xb) = (at(&a.x, 1 + c), at(&b.x, 3 + c));
            let f = fast_spring_force(xa, xb, at(&a.v, 1 + c), at(&b.v, 3 + c), 0.1, 300.0, 2.0);
            let got = [out[0][c], out[1][c], out[2][c]];
            // A NaN's sign and payload mean nothing (coincident ends): NaN against NaN.
            let same = |x: f64, y: f64| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan());
            assert!(got.iter().zip(f.to_array()).all(|(&x, y)| same(x, y)), "column {c}: {got:?} against {f}");
            let s = (xa - xb).length_squared();
            most = if s > most { s } else { most };
        }
        assert_eq!(longest.to_bits(), most.to_bits());
        assert!(out[0][3].is_nan(), "coincident ends give the reference's NaN");
    }

    /// The stencil, per-spring and per-particle forms give the same bits, on 1, 2 and 4
    /// threads.
    #[test]
    fn every_strategy_and_thread_count_gives_the_same_bits() {
        let spec = scene::load("cloth-37x23").unwrap();
        let mut sys = spec.build().unwrap();
        for (p, v) in sys.particles.velocity.iter_mut().enumerate() {
            *v = DVec3::new((p as f64 * 0.37).sin(), (p as f64 * 0.11).cos(), 0.2);
        }
        let run = |strategy: Strategy, threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut s = sys.clone();
                let mut stepper = SemiImplicitFastEuler::with_strategy(strategy);
                stepper.prepare(&s, spec.dt).unwrap();
                stepper.steps(&mut s, spec.dt, 30);
                s.particles
                    .position
                    .iter()
                    .chain(&s.particles.velocity)
                    .map(|x| x.to_array().map(f64::to_bits))
                    .collect::<Vec<_>>()
            })
        };
        let reference = run(Strategy::PerSpring, 1);
        for strategy in [Strategy::Stencil, Strategy::PerParticle] {
            for threads in [1, 2, 4] {
                assert!(run(strategy, threads) == reference, "{strategy:?} on {threads} threads");
            }
        }
        let stencil = grid_stencil::GridStencil::detect(&sys).unwrap();
        grid_stencil::assert_whole_blocks_match(&FastForceRows::new(stencil.classes()));
        grid_stencil::assert_pairs_match(&FastForceRows::new(stencil.classes()));
    }
}
