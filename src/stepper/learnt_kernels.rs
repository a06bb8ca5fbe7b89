//! Fast kernels of the learnt-spring steppers ([`super::LearntSuperposed`],
//! [`super::LearntAveraged`]).
//!
//! They evaluate the simple per-particle paths ([`super::superposed_increment`],
//! [`super::averaged_increment`]) with the same operations in the same order, so the fast
//! steppers are **bit-identical** to them and to themselves on any number of threads: every
//! per-particle sum runs over the particle's springs in adjacency order and belongs to one
//! particle. The techniques are those of [`super::kernels`], whose layout
//! ([`super::kernels::StepLayout`]), chunking and instruction-set detection they reuse.
//!
//! Why one evaluation per spring is exact. Seen from `j`, a spring `(i, j)` has `d_j = −d_i`
//! exactly, so `|d|` and `e` are unchanged and `u_j = −u_i` exactly; a dot product of a
//! vector with `−u` is the exact negation of its dot with `u` (each product and sum rounds
//! symmetrically), and so is its scaling. Hence:
//!
//! * **superposed**: `w = σ (v_i − v_j)·u` is the same from both ends (two negated factors),
//!   so are `e`, `1/|d|` and the prediction. One pass computes each spring's two scaled
//!   predictions and `1/|d|` ([`SuperposedBlock`]); each particle then rebuilds its own
//!   `u = (x_p − x_q)·(1/|d|)` (the simple path's bits) and sums `c u` in adjacency order.
//! * **averaged**: `u` and `e` are shared; the own-velocity inputs are `w_i = σ v_i·u` and
//!   `w_j = −(σ v_j·u)`. One pass computes `u` and the four scalars `σ⁻¹Δe`, `σ⁻¹Δv` of both
//!   ends ([`AveragedBlock`]); the gather multiplies its end's scalars by `±u`.
//!
//! Per-spring parameters: the rest length `L`, `σ = L_t/L` and `σ⁻¹ = L/L_t` are read from a
//! table per spring class ([`ClassFrames`]), computed with the operations of
//! [`super::learnt_frame::to_training_frame`].
//!
//! For large scenes the per-spring buffers leave the cache, and the per-particle form (each
//! particle evaluates its own springs, as the simple path) is used instead, as the reference
//! stepper does. The learnt terms cost more arithmetic per spring than a force, so the
//! per-spring form wins up to larger scenes than the reference's: measured on this machine,
//! the superposed form (24 bytes a spring, as the reference's buffer) at every benchmark
//! size up to cloth-1024x1024 ([`SUPERPOSED_PER_SPRING_MAX_SPRINGS`], 8 M springs), the
//! averaged one (56 bytes a spring) up to cloth-256x256 ([`AVERAGED_PER_SPRING_MAX_SPRINGS`],
//! 0.5 M springs).
//!
//! Which form a model runs is decided in one place, [`ModelKernel`], from the instruction set
//! and the model's capabilities: the AVX2 forms need the model's coefficients and run for an
//! affine model ([`SpringModel::affine`]), whatever its type (a [`LinearSpring`], a fit, or a
//! linear model loaded from a file behind a `Box<dyn SpringModel>`); other models take the
//! scalar forms, which call [`SpringModel::predict`].

use super::kernels::{Isa, Neighbour, LANES, SIGN_BIT};
use crate::spring_model::{LinearSpring, SpringModel};
use crate::system::Springs;
use glam::DVec3;

/// Rest length and training-frame scales of one spring class.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ClassFrame {
    /// Rest length `L_s`, m.
    pub rest_length: f64,
    /// `σ = L_t / L_s`.
    pub scale: f64,
    /// `σ⁻¹ = L_s / L_t`.
    pub unscale: f64,
}

/// A linear model that looks fitted (intercepts, and no exact relation between its rows), and
/// two class frames, one of them scaled: the learnt steppers' unit tests.
#[cfg(test)]
pub(crate) fn fitted_looking_model() -> (LinearSpring, [ClassFrame; 2]) {
    let frame = crate::spring_model::TrainingFrame { dt: 0.01, mass: 1.0, rest_length: 1.0 };
    let model = LinearSpring { coefficients: [[1e-4, -0.031, 0.0097], [2e-3, -3.1, -0.021]], frame };
    let frames = [
        ClassFrame { rest_length: 1.0, scale: 1.0, unscale: 1.0 },
        ClassFrame { rest_length: 1.5, scale: 1.0 / 1.5, unscale: 1.5 },
    ];
    (model, frames)
}

/// The frames of the six stencil directions of a full `cloth-37x23` for a model trained at
/// `rest_length` (tests of the stencil forms on several cloths: all have those directions).
#[cfg(test)]
pub(crate) fn full_cloth_frames(rest_length: f64) -> ClassFrames {
    let cloth = crate::scene::load("cloth-37x23").unwrap().build().unwrap();
    class_frames(&super::grid_stencil::GridStencil::detect(&cloth).unwrap().classes(), rest_length)
}

/// The [`ClassFrame`] of every spring class, in class order.
pub type ClassFrames = Vec<ClassFrame>;

/// The frames of the classes `classes` for a training rest length `training_rest_length`.
#[must_use]
pub fn class_frames(classes: &[super::kernels::SpringClass], training_rest_length: f64) -> ClassFrames {
    classes
        .iter()
        .map(|c| ClassFrame {
            rest_length: c.rest_length,
            scale: training_rest_length / c.rest_length,
            unscale: c.rest_length / training_rest_length,
        })
        .collect()
}

/// The coefficients of a [`LinearSpring`] as the vector kernels read them.
#[derive(Debug, Clone, Copy)]
pub struct Linear {
    /// `[Δe, Δv]` rows of `[intercept, e, v]`.
    pub a: [f64; 3],
    /// Δv row.
    pub g: [f64; 3],
}

impl From<&LinearSpring> for Linear {
    fn from(m: &LinearSpring) -> Self {
        Linear { a: m.coefficients[0], g: m.coefficients[1] }
    }
}

/// The kernels one model runs, chosen once from the instruction set and the model's
/// capabilities: the AVX2 forms with the coefficients of [`SpringModel::affine`] for an affine
/// model on an AVX2 CPU, the scalar forms (which call [`SpringModel::predict`]) otherwise.
/// Both give the same bits. A linear model behind a `Box<dyn SpringModel>` reports the same
/// affine form as the bare [`LinearSpring`], so it runs the same vector kernels.
///
/// Build it once per step (or per chunk) and call its passes and gathers: the choice then
/// costs nothing per spring or per particle.
pub struct ModelKernel<'m, M: ?Sized> {
    model: &'m M,
    train_dt: f64,
    /// The coefficients of the AVX2 forms: `Some` only for an affine model on an AVX2 CPU.
    linear: Option<LinearSpring>,
}

impl<M: ?Sized> Clone for ModelKernel<'_, M> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<M: ?Sized> Copy for ModelKernel<'_, M> {}

impl<'m, M: SpringModel + ?Sized> ModelKernel<'m, M> {
    /// The kernel of `model` on `isa` (the AVX2 forms need AVX2 and an affine model).
    #[must_use]
    #[inline]
    pub fn new(isa: Isa, model: &'m M) -> Self {
        let linear = if isa.has_avx2() && cfg!(target_arch = "x86_64") { model.affine() } else { None };
        ModelKernel { model, train_dt: model.frame().dt, linear }
    }

    /// True if this kernel runs the AVX2 forms (an affine model on an AVX2 CPU).
    #[must_use]
    #[cfg(test)]
    pub fn is_vector(&self) -> bool {
        self.linear.is_some()
    }

    /// One chunk of the superposed per-spring pass: springs from `first` (a multiple of
    /// [`LANES`]) into the blocks `out`, up to the last spring.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn superposed_pass(
        &self,
        first: usize,
        out: &mut [SuperposedBlock],
        springs: &Springs,
        class_of: &[u32],
        frames: &[ClassFrame],
        x: &[DVec3],
        v: &[DVec3],
    ) {
        let (model, train_dt) = (self.model, self.train_dt);
        let n = (out.len() * LANES).min(springs.len() - first);
        #[cfg(target_arch = "x86_64")]
        if let Some(lin) = &self.linear {
            // SAFETY: `linear` is only set for `Isa::Avx2`, which is only chosen when the CPU
            // has AVX2 (`Isa::detect`).
            unsafe { avx2::superposed_pass(lin, train_dt, first, n, out, springs, class_of, frames, x, v) };
            return;
        }
        superposed_pass_plain(model, train_dt, first, 0, n, out, springs, class_of, frames, x, v);
    }

    /// One chunk of the averaged per-spring pass: springs from `first` (a multiple of
    /// [`LANES`]) into the blocks `out`, up to the last spring.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn averaged_pass(
        &self,
        first: usize,
        out: &mut [AveragedBlock],
        springs: &Springs,
        class_of: &[u32],
        frames: &[ClassFrame],
        x: &[DVec3],
        v: &[DVec3],
    ) {
        let n = (out.len() * LANES).min(springs.len() - first);
        #[cfg(target_arch = "x86_64")]
        if let Some(lin) = &self.linear {
            // SAFETY: as in `superposed_pass`.
            unsafe { avx2::averaged_pass(lin, first, n, out, springs, class_of, frames, x, v) };
            return;
        }
        averaged_pass_plain(self.model, first, 0, n, out, springs, class_of, frames, x, v);
    }

    /// The superposed sums `(Σ Δx terms, Σ Δv terms)` of a particle at `(xp, vp)` over its
    /// neighbours, each spring evaluated from its side (the per-particle form).
    #[must_use]
    #[inline(always)]
    pub fn superposed_gather_twice(
        &self,
        xp: DVec3,
        vp: DVec3,
        neighbours: &[Neighbour],
        frames: &[ClassFrame],
        x: &[DVec3],
        v: &[DVec3],
    ) -> (DVec3, DVec3) {
        let (model, train_dt) = (self.model, self.train_dt);
        #[cfg(target_arch = "x86_64")]
        if let Some(lin) = &self.linear {
            // SAFETY: as in `superposed_pass`.
            return unsafe { avx2::gather_twice::<true>(lin, train_dt, xp, vp, neighbours, frames, x, v) };
        }
        let (mut sx, mut sv) = (DVec3::ZERO, DVec3::ZERO);
        for nb in neighbours {
            let q = nb.other as usize;
            let (a, b) = superposed_term(model, train_dt, xp - x[q], vp - v[q], frames[nb.class as usize]);
            sx += a;
            sv += b;
        }
        (sx, sv)
    }

    /// The averaged sums (before the division by the valence) of a particle at `(xp, vp)`
    /// over its neighbours, each spring evaluated from its side (the per-particle form).
    #[must_use]
    #[inline(always)]
    pub fn averaged_gather_twice(
        &self,
        xp: DVec3,
        vp: DVec3,
        neighbours: &[Neighbour],
        frames: &[ClassFrame],
        x: &[DVec3],
        v: &[DVec3],
    ) -> (DVec3, DVec3) {
        #[cfg(target_arch = "x86_64")]
        if let Some(lin) = &self.linear {
            // SAFETY: as in `superposed_pass`.
            return unsafe { avx2::gather_twice::<false>(lin, 0.0, xp, vp, neighbours, frames, x, v) };
        }
        let _ = v;
        let (mut sx, mut sv) = (DVec3::ZERO, DVec3::ZERO);
        for nb in neighbours {
            let q = nb.other as usize;
            let (a, b) = averaged_term(self.model, xp - x[q], vp, frames[nb.class as usize]);
            sx += a;
            sv += b;
        }
        (sx, sv)
    }
}

/// `u`, `e` of `d = x_i − x_j` in the training frame of `c`: the operations of
/// [`super::learnt_frame::to_training_frame`].
#[inline(always)]
fn frame(d: DVec3, c: ClassFrame) -> (DVec3, f64) {
    let len = d.length();
    let inv_len = 1.0 / len;
    (d * inv_len, c.scale * (len - c.rest_length))
}

/// The superposed `(Δx, Δv)` contributions of one spring to the particle at the `d` end, with
/// relative velocity `dv`: `σ⁻¹(predict(e, w)[0] − Δt w) u` and `σ⁻¹ predict(e, w)[1] u`.
#[must_use]
#[inline(always)]
pub fn superposed_term<M: SpringModel + ?Sized>(
    model: &M,
    train_dt: f64,
    d: DVec3,
    dv: DVec3,
    c: ClassFrame,
) -> (DVec3, DVec3) {
    let (u, e) = frame(d, c);
    let w = c.scale * dv.dot(u);
    let [de, dvel] = model.predict(e, w);
    ((c.unscale * (de - train_dt * w)) * u, (c.unscale * dvel) * u)
}

/// The averaged `(Δx, Δv)` contributions of one spring to the particle at the `d` end, of
/// velocity `v`: `σ⁻¹ predict(e, σ v·u) u`.
#[must_use]
#[inline(always)]
pub fn averaged_term<M: SpringModel + ?Sized>(model: &M, d: DVec3, v: DVec3, c: ClassFrame) -> (DVec3, DVec3) {
    let (u, e) = frame(d, c);
    let [de, dvel] = model.predict(e, c.scale * v.dot(u));
    ((c.unscale * de) * u, (c.unscale * dvel) * u)
}

/// Per-spring scalars of the superposed assembly, for a block of [`LANES`] springs:
/// `[σ⁻¹(Δe − Δt w), σ⁻¹Δv, 1/|d|][lane]`, the same from both ends. The gather rebuilds each
/// end's `u = (x_p − x_q)·(1/|d|)` from the positions: 24 bytes a spring, as the reference's
/// force buffer, instead of 48 for the two vectors.
pub type SuperposedBlock = [[f64; LANES]; 3];

/// Number of blocks of [`LANES`] springs that hold `n` springs.
#[must_use]
pub fn blocks(n: usize) -> usize {
    n.div_ceil(LANES)
}

/// One chunk of the superposed per-spring pass: springs from `first` (a multiple of
/// [`LANES`]) into the blocks `out`, up to the last spring.
///
/// [`ModelKernel::superposed_pass`] of the kernel of `model` on `isa`, chosen at this call.
#[allow(clippy::too_many_arguments)]
pub fn superposed_pass<M: SpringModel + ?Sized>(
    isa: Isa,
    model: &M,
    first: usize,
    out: &mut [SuperposedBlock],
    springs: &Springs,
    class_of: &[u32],
    frames: &[ClassFrame],
    x: &[DVec3],
    v: &[DVec3],
) {
    ModelKernel::new(isa, model).superposed_pass(first, out, springs, class_of, frames, x, v);
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn superposed_pass_plain<M: SpringModel + ?Sized>(
    model: &M,
    train_dt: f64,
    first: usize,
    from: usize,
    n: usize,
    out: &mut [SuperposedBlock],
    springs: &Springs,
    class_of: &[u32],
    frames: &[ClassFrame],
    x: &[DVec3],
    v: &[DVec3],
) {
    for k in from..n {
        let s = first + k;
        let (i, j) = (springs.i[s] as usize, springs.j[s] as usize);
        let c = frames[class_of[s] as usize];
        let d = x[i] - x[j];
        let len = d.length();
        let inv_len = 1.0 / len;
        let u = d * inv_len;
        let e = c.scale * (len - c.rest_length);
        let w = c.scale * (v[i] - v[j]).dot(u);
        let [de, dvel] = model.predict(e, w);
        let (blk, l) = (&mut out[k / LANES], k % LANES);
        (blk[0][l], blk[1][l], blk[2][l]) = (c.unscale * (de - train_dt * w), c.unscale * dvel, inv_len);
    }
}

/// Sums `(Σ Δx terms, Σ Δv terms)` of a particle at `xp` over its springs, in adjacency
/// order, from the per-spring scalars: `c_x u`, `c_v u` with `u = (x_p − x_q)·(1/|d|)`, the
/// simple path's `u` bit for bit.
#[must_use]
#[inline(always)]
pub fn gather_superposed(
    xp: DVec3,
    neighbours: &[Neighbour],
    signed_spring: &[u32],
    x: &[DVec3],
    terms: &[SuperposedBlock],
) -> (DVec3, DVec3) {
    let (mut sx, mut sv) = (DVec3::ZERO, DVec3::ZERO);
    for (nb, &e) in neighbours.iter().zip(signed_spring) {
        let s = (e & !SIGN_BIT) as usize;
        let (t, l) = (&terms[s / LANES], s % LANES);
        let u = (xp - x[nb.other as usize]) * t[2][l];
        sx += t[0][l] * u;
        sv += t[1][l] * u;
    }
    (sx, sv)
}

/// The superposed sums `(Σ Δx terms, Σ Δv terms)` of a particle at `(xp, vp)` over its
/// neighbours, each spring evaluated from its side (the per-particle form).
///
/// [`ModelKernel::superposed_gather_twice`] of the kernel of `model` on `isa`, chosen at this call.
#[must_use]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn superposed_gather_twice<M: SpringModel + ?Sized>(
    isa: Isa,
    model: &M,
    xp: DVec3,
    vp: DVec3,
    neighbours: &[Neighbour],
    frames: &[ClassFrame],
    x: &[DVec3],
    v: &[DVec3],
) -> (DVec3, DVec3) {
    ModelKernel::new(isa, model).superposed_gather_twice(xp, vp, neighbours, frames, x, v)
}

/// The averaged sums (before the division by the valence) of a particle at `(xp, vp)` over its
/// neighbours, each spring evaluated from its side (the per-particle form).
///
/// [`ModelKernel::averaged_gather_twice`] of the kernel of `model` on `isa`, chosen at this call.
#[must_use]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn averaged_gather_twice<M: SpringModel + ?Sized>(
    isa: Isa,
    model: &M,
    xp: DVec3,
    vp: DVec3,
    neighbours: &[Neighbour],
    frames: &[ClassFrame],
    x: &[DVec3],
    v: &[DVec3],
) -> (DVec3, DVec3) {
    ModelKernel::new(isa, model).averaged_gather_twice(xp, vp, neighbours, frames, x, v)
}

/// Per-spring quantities of the averaged assembly for a block of [`LANES`] springs: `u` seen
/// from `i`, then the scaled predictions of both ends,
/// `[u_x, u_y, u_z, σ⁻¹Δe_i, σ⁻¹Δv_i, σ⁻¹Δe_j, σ⁻¹Δv_j][lane]`.
pub type AveragedBlock = [[f64; LANES]; 7];

/// One chunk of the averaged per-spring pass: springs from `first` (a multiple of
/// [`LANES`]) into the blocks `out`, up to the last spring.
///
/// [`ModelKernel::averaged_pass`] of the kernel of `model` on `isa`, chosen at this call.
#[allow(clippy::too_many_arguments)]
pub fn averaged_pass<M: SpringModel + ?Sized>(
    isa: Isa,
    model: &M,
    first: usize,
    out: &mut [AveragedBlock],
    springs: &Springs,
    class_of: &[u32],
    frames: &[ClassFrame],
    x: &[DVec3],
    v: &[DVec3],
) {
    ModelKernel::new(isa, model).averaged_pass(first, out, springs, class_of, frames, x, v);
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn averaged_pass_plain<M: SpringModel + ?Sized>(
    model: &M,
    first: usize,
    from: usize,
    n: usize,
    out: &mut [AveragedBlock],
    springs: &Springs,
    class_of: &[u32],
    frames: &[ClassFrame],
    x: &[DVec3],
    v: &[DVec3],
) {
    for k in from..n {
        let s = first + k;
        let (i, j) = (springs.i[s] as usize, springs.j[s] as usize);
        let f = frames[class_of[s] as usize];
        let (uu, e) = frame(x[i] - x[j], f);
        let [dei, dvi] = model.predict(e, f.scale * v[i].dot(uu));
        let [dej, dvj] = model.predict(e, -(f.scale * v[j].dot(uu)));
        let (blk, l) = (&mut out[k / LANES], k % LANES);
        let vals = [uu.x, uu.y, uu.z, f.unscale * dei, f.unscale * dvi, f.unscale * dej, f.unscale * dvj];
        for (r, val) in vals.into_iter().enumerate() {
            blk[r][l] = val;
        }
    }
}

/// The averaged sums (before the division by the valence) of a particle over its signed
/// springs, in adjacency order: `Σ c_end (±u)`.
#[must_use]
#[inline(always)]
pub fn gather_averaged(signed_spring: &[u32], terms: &[AveragedBlock]) -> (DVec3, DVec3) {
    let (mut sx, mut sv) = (DVec3::ZERO, DVec3::ZERO);
    for &e in signed_spring {
        let s = (e & !SIGN_BIT) as usize;
        let (c, l) = (&terms[s / LANES], s % LANES);
        let u = DVec3::new(c[0][l], c[1][l], c[2][l]);
        if e & SIGN_BIT == 0 {
            sx += c[3][l] * u;
            sv += c[4][l] * u;
        } else {
            sx += -(c[5][l] * u);
            sv += -(c[6][l] * u);
        }
    }
    (sx, sv)
}

/// The AVX2 forms for a [`LinearSpring`]: the scalar operations in their order, four springs
/// per instruction (IEEE square root, division, multiplication and addition are exact per
/// lane, nothing is fused), so every lane gives the scalar bits.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::needless_range_loop)] // lane loops read clearer with the lane index
mod avx2 {
    use super::{ClassFrame, Linear};
    use crate::spring_model::LinearSpring;
    use crate::stepper::kernels::{Neighbour, LANES};
    use crate::system::Springs;
    use glam::DVec3;
    use std::arch::x86_64::*;

    type V = __m256d;

    #[inline(always)]
    unsafe fn lanes(a: [f64; LANES]) -> V {
        _mm256_setr_pd(a[0], a[1], a[2], a[3])
    }

    #[inline(always)]
    unsafe fn splat(a: f64) -> V {
        _mm256_set1_pd(a)
    }

    #[inline(always)]
    unsafe fn neg(a: V) -> V {
        _mm256_xor_pd(a, _mm256_set1_pd(-0.0))
    }

    /// `(u, e)` of `d`: `len = sqrt((dx² + dy²) + dz²)`, `u = d·(1/len)`, `e = σ(len − L)`.
    #[inline(always)]
    unsafe fn frame4(d: [V; 3], rest: V, scale: V) -> ([V; 3], V, V) {
        let len = _mm256_sqrt_pd(_mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(d[0], d[0]), _mm256_mul_pd(d[1], d[1])),
            _mm256_mul_pd(d[2], d[2]),
        ));
        let inv = _mm256_div_pd(_mm256_set1_pd(1.0), len);
        let u = [_mm256_mul_pd(d[0], inv), _mm256_mul_pd(d[1], inv), _mm256_mul_pd(d[2], inv)];
        (u, _mm256_mul_pd(scale, _mm256_sub_pd(len, rest)), inv)
    }

    /// `σ (a·u)`, dot as `(a_x u_x + a_y u_y) + a_z u_z`.
    #[inline(always)]
    unsafe fn sdot(a: [V; 3], u: [V; 3], scale: V) -> V {
        let dot = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(a[0], u[0]), _mm256_mul_pd(a[1], u[1])),
            _mm256_mul_pd(a[2], u[2]),
        );
        _mm256_mul_pd(scale, dot)
    }

    /// `(r₀ + r_e e) + r_v w`.
    #[inline(always)]
    unsafe fn row(r: [f64; 3], e: V, w: V) -> V {
        _mm256_add_pd(_mm256_add_pd(splat(r[0]), _mm256_mul_pd(splat(r[1]), e)), _mm256_mul_pd(splat(r[2]), w))
    }

    /// The scaled predictions: superposed `σ⁻¹(Δe − Δt w)` (when `DRIFT`) or `σ⁻¹Δe`, and `σ⁻¹Δv`.
    #[inline(always)]
    unsafe fn scaled<const DRIFT: bool>(m: &Linear, train_dt: f64, e: V, w: V, unscale: V) -> (V, V) {
        let mut de = row(m.a, e, w);
        if DRIFT {
            de = _mm256_sub_pd(de, _mm256_mul_pd(splat(train_dt), w));
        }
        (_mm256_mul_pd(unscale, de), _mm256_mul_pd(unscale, row(m.g, e, w)))
    }

    #[inline(always)]
    unsafe fn scale_u(c: V, u: [V; 3]) -> [V; 3] {
        [_mm256_mul_pd(c, u[0]), _mm256_mul_pd(c, u[1]), _mm256_mul_pd(c, u[2])]
    }

    #[inline(always)]
    unsafe fn class_lanes(frames: &[ClassFrame], class_of: [u32; LANES]) -> (V, V, V) {
        let mut p = [[0.0; LANES]; 3];
        for l in 0..LANES {
            let f = frames[class_of[l] as usize];
            (p[0][l], p[1][l], p[2][l]) = (f.rest_length, f.scale, f.unscale);
        }
        (lanes(p[0]), lanes(p[1]), lanes(p[2]))
    }

    /// Differences `a[i] − b[j]` of four spring ends, per axis.
    #[inline(always)]
    unsafe fn diff4(a: &[DVec3], b: &[DVec3], i: &[u32], j: &[u32]) -> [V; 3] {
        let mut d = [[0.0; LANES]; 3];
        for l in 0..LANES {
            let (p, q) = (a[i[l] as usize], b[j[l] as usize]);
            (d[0][l], d[1][l], d[2][l]) = (p.x - q.x, p.y - q.y, p.z - q.z);
        }
        [lanes(d[0]), lanes(d[1]), lanes(d[2])]
    }

    #[inline(always)]
    unsafe fn axes4(a: &[DVec3], i: &[u32]) -> [V; 3] {
        let mut d = [[0.0; LANES]; 3];
        for l in 0..LANES {
            let p = a[i[l] as usize];
            (d[0][l], d[1][l], d[2][l]) = (p.x, p.y, p.z);
        }
        [lanes(d[0]), lanes(d[1]), lanes(d[2])]
    }

    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn superposed_pass(
        lin: &LinearSpring,
        train_dt: f64,
        first: usize,
        n: usize,
        out: &mut [super::SuperposedBlock],
        springs: &Springs,
        class_of: &[u32],
        frames: &[ClassFrame],
        x: &[DVec3],
        v: &[DVec3],
    ) {
        let m = &Linear::from(lin);
        let (ii, jj) = (&springs.i[first..first + n], &springs.j[first..first + n]);
        let cc = &class_of[first..first + n];
        let full = n - n % LANES;
        for k in (0..full).step_by(LANES) {
            let (i, j) = (&ii[k..k + LANES], &jj[k..k + LANES]);
            let (rest, scale, unscale) = class_lanes(frames, [cc[k], cc[k + 1], cc[k + 2], cc[k + 3]]);
            let (u, e, inv) = frame4(diff4(x, x, i, j), rest, scale);
            let w = sdot(diff4(v, v, i, j), u, scale);
            let (cx, cv) = scaled::<true>(m, train_dt, e, w, unscale);
            let blk = &mut out[k / LANES];
            for (r, val) in [cx, cv, inv].into_iter().enumerate() {
                _mm256_storeu_pd(blk[r].as_mut_ptr(), val);
            }
        }
        super::superposed_pass_plain(lin, train_dt, first, full, n, out, springs, class_of, frames, x, v);
    }

    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn averaged_pass(
        lin: &LinearSpring,
        first: usize,
        n: usize,
        out: &mut [super::AveragedBlock],
        springs: &Springs,
        class_of: &[u32],
        frames: &[ClassFrame],
        x: &[DVec3],
        v: &[DVec3],
    ) {
        let m = &Linear::from(lin);
        let (ii, jj) = (&springs.i[first..first + n], &springs.j[first..first + n]);
        let cc = &class_of[first..first + n];
        let full = n - n % LANES;
        for k in (0..full).step_by(LANES) {
            let (i, j) = (&ii[k..k + LANES], &jj[k..k + LANES]);
            let (rest, scale, unscale) = class_lanes(frames, [cc[k], cc[k + 1], cc[k + 2], cc[k + 3]]);
            let (u, e, _) = frame4(diff4(x, x, i, j), rest, scale);
            let wi = sdot(axes4(v, i), u, scale);
            let wj = neg(sdot(axes4(v, j), u, scale));
            let (xi, vi) = scaled::<false>(m, 0.0, e, wi, unscale);
            let (xj, vj) = scaled::<false>(m, 0.0, e, wj, unscale);
            let blk = &mut out[k / LANES];
            for (r, val) in [u[0], u[1], u[2], xi, vi, xj, vj].into_iter().enumerate() {
                _mm256_storeu_pd(blk[r].as_mut_ptr(), val);
            }
        }
        super::averaged_pass_plain(lin, first, full, n, out, springs, class_of, frames, x, v);
    }

    /// The per-particle sums of either assembly (`SUPERPOSED`: relative velocity and the
    /// drift split; otherwise the particle's own velocity).
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn gather_twice<const SUPERPOSED: bool>(
        lin: &LinearSpring,
        train_dt: f64,
        xp: DVec3,
        vp: DVec3,
        neighbours: &[Neighbour],
        frames: &[ClassFrame],
        x: &[DVec3],
        v: &[DVec3],
    ) -> (DVec3, DVec3) {
        let m = &Linear::from(lin);
        let xs = [splat(xp.x), splat(xp.y), splat(xp.z)];
        let vs = [splat(vp.x), splat(vp.y), splat(vp.z)];
        let (mut sx, mut sv) = (DVec3::ZERO, DVec3::ZERO);
        let mut groups = neighbours.chunks_exact(LANES);
        for g in &mut groups {
            let q = [g[0].other, g[1].other, g[2].other, g[3].other];
            let (rest, scale, unscale) = class_lanes(frames, [g[0].class, g[1].class, g[2].class, g[3].class]);
            let xq = axes4(x, &q);
            let d = [_mm256_sub_pd(xs[0], xq[0]), _mm256_sub_pd(xs[1], xq[1]), _mm256_sub_pd(xs[2], xq[2])];
            let (u, e, _) = frame4(d, rest, scale);
            let w = if SUPERPOSED {
                let vq = axes4(v, &q);
                sdot([_mm256_sub_pd(vs[0], vq[0]), _mm256_sub_pd(vs[1], vq[1]), _mm256_sub_pd(vs[2], vq[2])], u, scale)
            } else {
                sdot(vs, u, scale)
            };
            let (cx, cv) = scaled::<SUPERPOSED>(m, train_dt, e, w, unscale);
            let (a, b) = (scale_u(cx, u), scale_u(cv, u));
            let mut o = [[0.0; LANES]; 6];
            for (k, r) in [a[0], a[1], a[2], b[0], b[1], b[2]].into_iter().enumerate() {
                _mm256_storeu_pd(o[k].as_mut_ptr(), r);
            }
            // The sums stay sequential, in adjacency order, as in the simple path.
            for l in 0..LANES {
                sx += DVec3::new(o[0][l], o[1][l], o[2][l]);
                sv += DVec3::new(o[3][l], o[4][l], o[5][l]);
            }
        }
        for nb in groups.remainder() {
            let qi = nb.other as usize;
            let f = frames[nb.class as usize];
            let (a, b) = if SUPERPOSED {
                super::superposed_term(lin, train_dt, xp - x[qi], vp - v[qi], f)
            } else {
                super::averaged_term(lin, xp - x[qi], vp, f)
            };
            sx += a;
            sv += b;
        }
        (sx, sv)
    }
}

/// Largest scene, in springs, that [`super::LearntSuperposed`] steps per spring under
/// [`super::Strategy::Auto`].
pub const SUPERPOSED_PER_SPRING_MAX_SPRINGS: usize = 1 << 23;

/// Largest scene, in springs, that [`super::LearntAveraged`] steps per spring under
/// [`super::Strategy::Auto`].
pub const AVERAGED_PER_SPRING_MAX_SPRINGS: usize = 1 << 19;

#[cfg(test)]
mod model_kernel_tests {
    use super::*;
    use crate::spring_model::TrainingFrame;

    /// A model that is not affine.
    struct Cubic(LinearSpring);

    impl SpringModel for Cubic {
        fn predict(&self, e: f64, v: f64) -> [f64; 2] {
            let [de, dv] = self.0.predict(e, v);
            [de - 0.1 * e * e * e, dv]
        }
        fn frame(&self) -> TrainingFrame {
            self.0.frame
        }
    }

    /// A linear model runs the vector kernels on an AVX2 CPU, boxed or not; a model that is not
    /// affine, or the plain ISA, the scalar ones.
    #[test]
    fn affine_models_and_only_they_run_the_vector_kernels() {
        let linear = fitted_looking_model().0;
        let boxed: Box<dyn SpringModel> = Box::new(linear);
        let isa = Isa::detect();
        let expected = isa == Isa::Avx2 && cfg!(target_arch = "x86_64");
        assert_eq!(ModelKernel::new(isa, &linear).is_vector(), expected);
        assert_eq!(ModelKernel::new(isa, &boxed).is_vector(), expected, "a boxed linear model runs the vector kernels");
        assert_eq!(ModelKernel::new(isa, boxed.as_ref()).is_vector(), expected);
        assert!(!ModelKernel::new(Isa::Plain, &boxed).is_vector());
        let cubic: Box<dyn SpringModel> = Box::new(Cubic(linear));
        assert!(!ModelKernel::new(isa, &cubic).is_vector(), "a model that is not affine takes the scalar kernels");
    }
}
