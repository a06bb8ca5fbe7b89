//! Our correction of the paper's assembly: learnt spring terms superposed, not averaged.
//!
//! Forces add. Split the learnt map of one spring into the free flight of the particle and the
//! part the spring causes. With coefficients `Δe: α₀, α_e, α_v` and `Δv: γ₀, γ_e, γ_v` fitted at
//! step `Δt` on the training mass `m_t`:
//!
//! ```text
//! Δe = Δt v + [α₀ + α_e e + (α_v − Δt) v]      Δv = γ₀ + γ_e e + γ_v v
//!      ^^^^^   ^^^^^^^^^^^^^^^^^^^^^^^^^^^
//!      drift   spring term (for semi-implicit Euler: −Δt²(k e + c v)/m_t, i.e. Δt² f/m_t)
//! ```
//!
//! The drift is applied once per particle; the spring terms of all springs of particle `i` are
//! summed, each evaluated with the relative velocity along its spring `w_s = (v_i − v_j)·u_s`
//! (a spring's force depends on the relative motion of its ends), and scaled by `m_t/m_i` so
//! the learnt spring acts as a force on a particle of any mass. External forces are added with
//! the same semi-implicit Euler step:
//!
//! ```text
//! Δx_i = Δt v_i + (m_t/m_i) Σ_s (α₀ + α_e e_s + (α_v − Δt) w_s) u_s + Δt² f_ext/m_i
//! Δv_i =          (m_t/m_i) Σ_s (γ₀ + γ_e e_s + γ_v w_s) u_s        + Δt  f_ext/m_i
//! ```
//!
//! With the exact coefficients of a spring `(k, c)` this is `Δv_i = Δt f_i/m_i` and
//! `Δx_i = Δt (v_i + Δv_i)`: the reference semi-implicit Euler step, to round-off. The model is
//! evaluated through [`SpringModel::predict`], so the split works for nonlinear regressors too:
//! the spring term of `Δe` is `predict(e, w)[0] − Δt w`.
//!
//! It conserves momentum with no pins and no external forces when the model has no intercept
//! and equal masses (each spring's terms are odd in `u`), is invariant under rigid motions
//! (only differences of positions and velocities enter the spring terms), and is as stable as
//! semi-implicit Euler for an exact model.

//!
//! # Implementations
//!
//! [`superposed_increment`] is the simple per-particle form of the formulas above, kept as
//! the reference ([`SimpleLearntSuperposed`] steps with it). [`LearntSuperposed`] is the fast
//! stepper every command uses, the engine of [`super::engine`] over [`SuperposedMethod`]. On a grid cloth it runs as the row stencil of
//! [`super::grid_stencil`] ([`Strategy::Stencil`], which [`Strategy::Auto`] takes wherever it
//! applies; AVX-512F where the CPU has it). On other systems each spring is evaluated once
//! into a per-spring buffer and each particle gathers `±` its terms in adjacency order
//! ([`Strategy::PerSpring`]), or, for scenes whose buffer leaves the cache, each particle
//! evaluates its own springs ([`Strategy::PerParticle`]); an affine model
//! ([`crate::spring_model::SpringModel::affine`]) runs AVX2 kernels. All give the simple path's
//! bits, on any number of threads (see `learnt_kernels.rs`).

use super::engine::{FastStepper, StepMethod, Strategy};
use super::grid_stencil::{self, Columns, ColumnsMut, GridStencil, RowMethod, StateRow};
use super::kernels::{self, StepLayout, PARTICLE_CHUNK, SPRING_CHUNK};
use super::learnt_averaged::{apply, PARTICLES_PER_TASK};
use super::learnt_frame::to_training_frame;
use super::learnt_kernels::{self as lk, ClassFrame, ClassFrames, SuperposedBlock};
use super::Stepper;
use crate::error::Result;
use crate::spring_model::SpringModel;
use crate::system::System;
use glam::DVec3;
use rayon::prelude::*;

/// The superposed assembly of a learnt spring model `M`: the fast stepper, the
/// [`FastStepper`] engine over [`SuperposedMethod`].
///
/// `prepare` reads the springs' topology and rest lengths into its layout: call it again
/// after changing them (a `step` on a system of another shape rebuilds it, allocating once).
/// Particle masses, pins and external forces are read at every step. `step` does not
/// allocate.
pub type LearntSuperposed<M> = FastStepper<SuperposedMethod<M>>;

impl<M: SpringModel> FastStepper<SuperposedMethod<M>> {
    /// Wraps a fitted model.
    #[must_use]
    pub fn new(model: M) -> Self {
        Self::with_strategy(model, Strategy::Auto)
    }

    /// A stepper with a fixed strategy (benchmarks and tests).
    #[must_use]
    pub fn with_strategy(model: M, strategy: Strategy) -> Self {
        FastStepper::with_method(SuperposedMethod { model }, strategy)
    }
}

/// The superposed assembly of a learnt spring model `M` as a [`StepMethod`].
#[derive(Debug, Clone)]
pub struct SuperposedMethod<M> {
    model: M,
}

/// The scratch of the superposed assembly's per-spring and per-particle forms.
#[derive(Debug, Clone, Default)]
pub struct SuperposedScratch {
    /// Training-frame scales per spring class.
    frames: ClassFrames,
    /// Per-spring terms ([`Strategy::PerSpring`]).
    terms: Vec<SuperposedBlock>,
    /// The next state (both forms: the gather reads the other ends' old positions).
    next_position: Vec<DVec3>,
    next_velocity: Vec<DVec3>,
}

/// The per-particle update of the superposed assembly from the spring sums `(sx, sv)`: the
/// operations of [`superposed_increment`]. Returns the new `(x, v)`.
#[must_use]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn superposed_update(
    x: DVec3,
    v: DVec3,
    sx: DVec3,
    sv: DVec3,
    training_mass: f64,
    inv_mass: f64,
    external_force: DVec3,
    gravity: DVec3,
    dt: f64,
) -> (DVec3, DVec3) {
    let spring_scale = training_mass * inv_mass;
    let a_ext = gravity + inv_mass * external_force;
    let dv = spring_scale * sv + dt * a_ext;
    let dx = dt * v + spring_scale * sx + dt * dt * a_ext;
    (x + dx, v + dv)
}

impl<M: SpringModel> StepMethod for SuperposedMethod<M> {
    const NAME: &'static str = "learnt-superposed";
    const PER_SPRING_MAX_SPRINGS: usize = lk::SUPERPOSED_PER_SPRING_MAX_SPRINGS;

    type Rows<'a>
        = SuperposedRows<'a, M>
    where
        M: 'a;
    /// The frame of each stencil direction.
    type Stencil = Vec<ClassFrame>;
    type Scratch = SuperposedScratch;

    fn check_dt(&self, dt: f64) -> Result<()> {
        crate::spring_model::check_training_dt(self.model.frame().dt, dt)
    }

    fn stencil(&self, _system: &System, grid: &GridStencil) -> Vec<ClassFrame> {
        lk::class_frames(&grid.classes(), self.model.frame().rest_length)
    }

    fn rows<'a>(&'a self, frames: &'a Vec<ClassFrame>) -> SuperposedRows<'a, M> {
        let frame = self.model.frame();
        SuperposedRows { model: &self.model, frames, train_dt: frame.dt, training_mass: frame.mass }
    }

    fn prepare_scratch(&self, system: &System, layout: &StepLayout, chosen: Strategy, scratch: &mut SuperposedScratch) {
        let n = system.len();
        let m = if chosen == Strategy::PerSpring { system.springs.len() } else { 0 };
        scratch.frames = lk::class_frames(&layout.classes.classes, self.model.frame().rest_length);
        scratch.terms.clear();
        scratch.terms.resize(lk::blocks(m), [[0.0; kernels::LANES]; 3]);
        scratch.next_position.clear();
        scratch.next_position.resize(n, DVec3::ZERO);
        scratch.next_velocity.clear();
        scratch.next_velocity.resize(n, DVec3::ZERO);
    }

    fn scratch_fits(scratch: &SuperposedScratch, system: &System, chosen: Strategy) -> bool {
        (chosen != Strategy::PerSpring || scratch.terms.len() == lk::blocks(system.springs.len()))
            && scratch.next_position.len() == system.len()
            && scratch.next_velocity.len() == system.len()
    }

    fn step_per_spring(&self, layout: &StepLayout, scratch: &mut SuperposedScratch, system: &mut System, dt: f64) {
        let model = &self.model;
        let SuperposedScratch { frames, terms, next_position, next_velocity } = scratch;
        let frames = &frames[..];
        {
            let (x, v) = (&system.particles.position, &system.particles.velocity);
            let springs = &system.springs;
            let class_of = &layout.classes.of_spring;
            kernels::for_each_chunk(terms, SPRING_CHUNK / kernels::LANES, |first, out| {
                let first = first * kernels::LANES;
                lk::superposed_pass(layout.isa, model, first, out, springs, class_of, frames, x, v);
            });
        }
        let gravity = system.gravity;
        let training_mass = model.frame().mass;
        let adj = &system.adjacency;
        let ps = &system.particles;
        let (x, v) = (&ps.position, &ps.velocity);
        let terms = &*terms;
        // Into the second state buffer: the gather reads the other ends' old positions.
        kernels::for_each_chunk2(next_position, next_velocity, PARTICLE_CHUNK, |first, xs, vs| {
            for k in 0..xs.len() {
                let p = first + k;
                let (xp, vp) = (x[p], v[p]);
                let w = ps.inv_mass[p];
                if w == 0.0 {
                    (xs[k], vs[k]) = (xp, vp);
                    continue;
                }
                let r = adj.range(p);
                let (sx, sv) =
                    lk::gather_superposed(xp, &layout.neighbours[r.clone()], &layout.signed_spring[r], x, terms);
                (xs[k], vs[k]) = superposed_update(xp, vp, sx, sv, training_mass, w, ps.external_force[p], gravity, dt);
            }
        });
        std::mem::swap(&mut system.particles.position, &mut scratch.next_position);
        std::mem::swap(&mut system.particles.velocity, &mut scratch.next_velocity);
    }

    fn step_per_particle(&self, layout: &StepLayout, scratch: &mut SuperposedScratch, system: &mut System, dt: f64) {
        let model = &self.model;
        let gravity = system.gravity;
        let training_mass = model.frame().mass;
        let adj = &system.adjacency;
        let ps = &system.particles;
        let (x, v) = (&ps.position, &ps.velocity);
        let SuperposedScratch { frames, next_position, next_velocity, .. } = scratch;
        let frames = &frames[..];
        kernels::for_each_chunk2(next_position, next_velocity, PARTICLE_CHUNK, |first, xs, vs| {
            for k in 0..xs.len() {
                let p = first + k;
                let (xp, vp) = (x[p], v[p]);
                let w = ps.inv_mass[p];
                if w == 0.0 {
                    (xs[k], vs[k]) = (xp, vp);
                    continue;
                }
                let nb = &layout.neighbours[adj.range(p)];
                let (sx, sv) = lk::superposed_gather_twice(layout.isa, model, xp, vp, nb, frames, x, v);
                (xs[k], vs[k]) = superposed_update(xp, vp, sx, sv, training_mass, w, ps.external_force[p], gravity, dt);
            }
        });
        std::mem::swap(&mut system.particles.position, &mut scratch.next_position);
        std::mem::swap(&mut system.particles.velocity, &mut scratch.next_velocity);
    }
}

/// The simple superposed stepper: [`superposed_increment`] per particle into two buffers,
/// then applied. The reference the fast [`LearntSuperposed`] is tested against.
#[derive(Debug, Clone)]
pub struct SimpleLearntSuperposed<M> {
    model: M,
    dx: Vec<DVec3>,
    dv: Vec<DVec3>,
}

impl<M: SpringModel> SimpleLearntSuperposed<M> {
    /// Wraps a fitted model.
    #[must_use]
    pub fn new(model: M) -> Self {
        SimpleLearntSuperposed { model, dx: Vec::new(), dv: Vec::new() }
    }
}

impl<M: SpringModel> Stepper for SimpleLearntSuperposed<M> {
    fn name(&self) -> &'static str {
        "learnt-superposed-simple"
    }

    fn prepare(&mut self, system: &System, dt: f64) -> Result<()> {
        crate::spring_model::check_training_dt(self.model.frame().dt, dt)?;
        self.dx.resize(system.len(), DVec3::ZERO);
        self.dv.resize(system.len(), DVec3::ZERO);
        Ok(())
    }

    fn step(&mut self, system: &mut System, dt: f64) {
        let model = &self.model;
        let sys: &System = system;
        self.dx
            .par_iter_mut()
            .zip(self.dv.par_iter_mut())
            .enumerate()
            .with_min_len(PARTICLES_PER_TASK)
            .for_each(|(p, (dx, dv))| (*dx, *dv) = superposed_increment(sys, model, dt, p));
        apply(&mut system.particles, &self.dx, &self.dv);
    }
}

/// The superposed `(Δx, Δv)` of particle `p` (zero for pinned particles).
#[must_use]
#[inline]
pub fn superposed_increment<M: SpringModel>(system: &System, model: &M, dt: f64, p: usize) -> (DVec3, DVec3) {
    let ps = &system.particles;
    let inv_m = ps.inv_mass[p];
    if inv_m == 0.0 {
        return (DVec3::ZERO, DVec3::ZERO);
    }
    let frame = model.frame();
    let (mut sx, mut sv) = (DVec3::ZERO, DVec3::ZERO);
    for slot in system.adjacency.range(p) {
        let s = system.adjacency.spring[slot] as usize;
        let q = system.adjacency.other[slot] as usize;
        let f = to_training_frame(ps.position[p], ps.position[q], system.springs.rest_length[s], frame.rest_length);
        let w = f.scale * (ps.velocity[p] - ps.velocity[q]).dot(f.u);
        let [de, dvel] = model.predict(f.e, w);
        sx += (f.unscale * (de - frame.dt * w)) * f.u;
        sv += (f.unscale * dvel) * f.u;
    }
    let spring_scale = frame.mass * inv_m;
    let a_ext = system.gravity + inv_m * ps.external_force[p];
    let dv = spring_scale * sv + dt * a_ext;
    let dx = dt * ps.velocity[p] + spring_scale * sx + dt * dt * a_ext;
    (dx, dv)
}

/// The superposed assembly as a [`RowMethod`] of the grid stencil: two terms per spring,
/// [`lk::superposed_term`] (the same from both ends but for the sign of `u`), and the update
/// of [`superposed_update`].
pub struct SuperposedRows<'a, M> {
    model: &'a M,
    /// The frame of each stencil direction.
    frames: &'a [ClassFrame],
    train_dt: f64,
    training_mass: f64,
}

impl<M: SpringModel> RowMethod for SuperposedRows<'_, M> {
    const CHANNELS: usize = 2;
    const END_CHANNEL: usize = 0;
    const SUMS: usize = 2;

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
        let frame = self.frames[direction];
        grid_stencil::spring_terms(a, b, a_cols, b_first, out, longest, |xa, xb, va, vb| {
            let (s, t) = lk::superposed_term(self.model, self.train_dt, xa - xb, va - vb, frame);
            [s.x, s.y, s.z, t.x, t.y, t.z]
        });
    }

    #[cfg(target_arch = "x86_64")]
    unsafe fn spring_row_avx512(
        &self,
        direction: usize,
        a: &StateRow,
        b: &StateRow,
        a_cols: std::ops::Range<usize>,
        b_first: usize,
        out: &mut [&mut [f64]],
        longest: Option<&mut f64>,
    ) -> bool {
        let Some(linear) = self.model.affine() else { return false };
        let term =
            wide::Superposed { model: linear.coefficients, train_dt: self.train_dt, frame: self.frames[direction] };
        // SAFETY: the CPU has AVX-512F (this method's contract).
        unsafe { super::spring_rows_avx512::spring_row(&term, a, b, a_cols, b_first, out, longest) }
    }

    /// [`superposed_update`] per axis (so the loop vectorises); a pinned particle keeps its
    /// state.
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
        let w = next_x.len();
        let ps = &system.particles;
        let range = first..first + w;
        let (inv_mass, ext) = (&ps.inv_mass[range.clone()], &ps.external_force[range]);
        let next_v = &mut next_v[..w];
        let ([x0, y0, z0], [vx0, vy0, vz0]) = state;
        let (x0, y0, z0, vx0, vy0, vz0) = (&x0[..w], &y0[..w], &z0[..w], &vx0[..w], &vy0[..w], &vz0[..w]);
        let [sx, sy, sz, tx, ty, tz] = sums else { unreachable!("two sums") };
        let (sx, sy, sz, tx, ty, tz) = (&sx[..w], &sy[..w], &sz[..w], &tx[..w], &ty[..w], &tz[..w]);
        for c in 0..w {
            let (x, v) = (DVec3::new(x0[c], y0[c], z0[c]), DVec3::new(vx0[c], vy0[c], vz0[c]));
            let sums = (DVec3::new(sx[c], sy[c], sz[c]), DVec3::new(tx[c], ty[c], tz[c]));
            (next_x[c], next_v[c]) = self.next_particle(system.gravity, dt, x, v, sums, inv_mass[c], ext[c]);
        }
    }

    /// [`SuperposedRows::update_row`], the next state also stored over `state`, from the same
    /// registers.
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
        let w = next_x.len();
        let ps = &system.particles;
        let range = first..first + w;
        let (inv_mass, ext) = (&ps.inv_mass[range.clone()], &ps.external_force[range]);
        let next_v = &mut next_v[..w];
        let ([x0, y0, z0], [vx0, vy0, vz0]) = state;
        let (x0, y0, z0) = (&mut x0[..w], &mut y0[..w], &mut z0[..w]);
        let (vx0, vy0, vz0) = (&mut vx0[..w], &mut vy0[..w], &mut vz0[..w]);
        let [sx, sy, sz, tx, ty, tz] = sums else { unreachable!("two sums") };
        let (sx, sy, sz, tx, ty, tz) = (&sx[..w], &sy[..w], &sz[..w], &tx[..w], &ty[..w], &tz[..w]);
        for c in 0..w {
            let (x, v) = (DVec3::new(x0[c], y0[c], z0[c]), DVec3::new(vx0[c], vy0[c], vz0[c]));
            let sums = (DVec3::new(sx[c], sy[c], sz[c]), DVec3::new(tx[c], ty[c], tz[c]));
            let (x, v) = self.next_particle(system.gravity, dt, x, v, sums, inv_mass[c], ext[c]);
            (next_x[c], next_v[c]) = (x, v);
            (x0[c], y0[c], z0[c]) = (x.x, x.y, x.z);
            (vx0[c], vy0[c], vz0[c]) = (v.x, v.y, v.z);
        }
    }
}

impl<M: SpringModel> SuperposedRows<'_, M> {
    /// [`superposed_update`] of one particle, axis by axis: its state `(x, v)` after the step,
    /// from its state before, its sums `(s, t)` of the spring terms of `Δe` and `Δv`, its
    /// inverse mass and its external force. A pinned particle (`inv_mass = 0`) keeps its state.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn next_particle(
        &self,
        g: DVec3,
        dt: f64,
        x: DVec3,
        v: DVec3,
        (s, t): (DVec3, DVec3),
        inv: f64,
        e: DVec3,
    ) -> (DVec3, DVec3) {
        let dt2 = dt * dt;
        let scale = self.training_mass * inv;
        let (ax, ay, az) = (g.x + inv * e.x, g.y + inv * e.y, g.z + inv * e.z);
        let dvx = scale * t.x + dt * ax;
        let dvy = scale * t.y + dt * ay;
        let dvz = scale * t.z + dt * az;
        let dxx = dt * v.x + scale * s.x + dt2 * ax;
        let dxy = dt * v.y + scale * s.y + dt2 * ay;
        let dxz = dt * v.z + scale * s.z + dt2 * az;
        let moved = DVec3::new(x.x + dxx, x.y + dxy, x.z + dxz);
        let kicked = DVec3::new(v.x + dvx, v.y + dvy, v.z + dvz);
        if inv == 0.0 {
            (x, v)
        } else {
            (moved, kicked)
        }
    }
}

/// [`lk::superposed_term`] of a linear model, eight springs at a time (see
/// [`super::spring_rows_avx512`]).
#[cfg(target_arch = "x86_64")]
mod wide {
    use super::ClassFrame;
    use crate::stepper::spring_rows_avx512::{dot, mul, predict, scale, splat, sub, sub3, Lengths, WideTerm, V};

    /// The superposed terms of a linear model's springs of one class.
    pub struct Superposed {
        /// `[Δe, Δv]` rows of `[intercept, e, v]` ([`crate::spring_model::LinearSpring`]).
        pub model: [[f64; 3]; 2],
        pub train_dt: f64,
        pub frame: ClassFrame,
    }

    impl WideTerm<6> for Superposed {
        /// `u = d·(1/|d|)`, `e = σ(|d| − L)`, `w = σ (v_a − v_b)·u`, then
        /// `σ⁻¹(Δe(e, w) − Δt w) u` and `σ⁻¹ Δv(e, w) u`.
        #[inline]
        #[target_feature(enable = "avx512f")]
        unsafe fn terms(&self, g: Lengths, va: [V; 3], vb: [V; 3]) -> [V; 6] {
            let ClassFrame { rest_length, scale: sigma, unscale } = self.frame;
            let u = scale(g.inv_len, g.d);
            let e = mul(splat(sigma), sub(g.len, splat(rest_length)));
            let w = mul(splat(sigma), dot(sub3(va, vb), u));
            let de = sub(predict(self.model[0], e, w), mul(splat(self.train_dt), w));
            let s = scale(mul(splat(unscale), de), u);
            let t = scale(mul(splat(unscale), predict(self.model[1], e, w)), u);
            [s[0], s[1], s[2], t[0], t[1], t[2]]
        }
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

    #[test]
    fn avx512_spring_rows_give_the_generic_bits() {
        let (model, frames) = lk::fitted_looking_model();
        let method = SuperposedRows {
            model: &model,
            frames: &frames,
            train_dt: model.frame.dt,
            training_mass: model.frame.mass,
        };
        grid_stencil::assert_avx512_spring_rows_match(&method, frames.len());
    }

    /// Blocks stepped whole, and pairs of steps (temporal blocking), give the bits of blocks
    /// stepped row by row, one step at a time.
    #[test]
    fn whole_blocks_and_pairs_of_steps_give_the_bits_of_rows() {
        let (model, _) = lk::fitted_looking_model();
        let frames = lk::full_cloth_frames(model.frame.rest_length);
        let method = SuperposedRows {
            model: &model,
            frames: &frames,
            train_dt: model.frame.dt,
            training_mass: model.frame.mass,
        };
        grid_stencil::assert_whole_blocks_match(&method);
        grid_stencil::assert_pairs_match(&method);
    }
}
