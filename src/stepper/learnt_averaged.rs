//! The paper's assembly of a learnt spring into a structure: predictions averaged per particle.
//!
//! Stages of one step, exactly as the paper's Sections 2 and 6 describe them:
//! 1. **External step.** Semi-implicit Euler with external forces only:
//!    `v ← v + Δt f_ext/m`, then `x ← x + Δt v`.
//! 2. **Per-spring prediction.** For particle `i` and each spring `s = (i, j)` attached to it,
//!    rotate and scale into the 1D frame ([`to_training_frame`]): `u`, `e`, and the particle's
//!    own velocity along the spring `v = v_i·u` (Section 6 feeds `v_i(t)`). Predict `(Δe, Δv)`
//!    and rotate back to the contributions `Δe u` and `Δv u`.
//! 3. **Average.** Add the mean of the contributions over the `n` springs of the particle to its
//!    position and velocity. Pinned particles do not move.
//!
//! The learnt map already contains the free flight `Δt v` in `Δe`, and stage 1 drifted the
//! particle too, so each step moves a particle twice along its velocity. For one spring with
//! an exact model of `(k, c)` the map has the fixed point (with `F` the constant external force)
//!
//! ```text
//! e* = F/k · (1 − cΔt/2 − kΔt²/2),   so   k_learnt = F/e* = k / (1 − cΔt/2 − kΔt²/2),
//! ```
//!
//! a learnt spring stiffer than `k` by an excess that grows with `k`: the paper's Table 1.
//! Averaging over `n` springs divides every spring term by `n`, which softens particles with
//! many springs: the factor ≈ 4 of the paper's Table 3.
//!
//! The paper also describes computing each spring once and applying the opposite prediction to
//! the other particle ("being a linear model"). That per-spring form equals this per-particle
//! form only when the other end is at rest (the anchor of `spring1d`): the prediction depends on
//! the velocity of the particle it is evaluated for, and its `Δt v` drift does not change sign.
//! We follow the per-particle form of Section 6. Like the paper, this assembly treats every
//! particle as having the training mass; it ignores the scene's spring stiffness and damping
//! (the model is the spring) but uses each spring's rest length.

//!
//! # Implementations
//!
//! [`averaged_increment`] is the simple per-particle form of stage 2, kept as the reference
//! ([`SimpleLearntAveraged`] steps with it). [`LearntAveraged`] is the fast stepper every
//! command uses: the engine of [`super::engine`] over [`AveragedMethod`]. On a grid cloth it runs as the row stencil of [`super::grid_stencil`]
//! ([`Strategy::Stencil`], which [`Strategy::Auto`] takes wherever it applies; AVX-512F
//! where the CPU has it): no index lists, each spring once, the stages row by row. On other
//! systems stage 1 runs in parallel chunks; stage 2 computes each spring's geometry
//! once, with the predictions of both of its ends, into a per-spring buffer that each particle
//! gathers in adjacency order ([`Strategy::PerSpring`]), or, for scenes whose buffer leaves the
//! cache, each particle evaluates its own springs ([`Strategy::PerParticle`]); stage 3 is
//! fused into the gather. An affine model ([`crate::spring_model::SpringModel::affine`]) runs
//! AVX2 kernels. All give the simple path's bits, on any number of threads (see
//! `learnt_kernels.rs`).

use super::engine::{FastStepper, StepMethod, Strategy};
use super::grid_stencil::{self, Columns, ColumnsMut, GridStencil, RowMethod, StateRow};
use super::kernels::{self, StepLayout, PARTICLE_CHUNK, SPRING_CHUNK};
use super::learnt_frame::to_training_frame;
use super::learnt_kernels::{self as lk, AveragedBlock, ClassFrame, ClassFrames};
use super::Stepper;
use crate::error::Result;
use crate::spring_model::SpringModel;
use crate::system::System;
use glam::DVec3;
use rayon::prelude::*;

/// The paper's averaged assembly of a learnt spring model `M`: the fast stepper, the
/// [`FastStepper`] engine over [`AveragedMethod`].
///
/// `prepare` reads the springs' topology and rest lengths into its layout: call it again
/// after changing them (a `step` on a system of another shape rebuilds it, allocating once).
/// Particle masses, pins and external forces are read at every step. `step` does not
/// allocate.
pub type LearntAveraged<M> = FastStepper<AveragedMethod<M>>;

impl<M: SpringModel> FastStepper<AveragedMethod<M>> {
    /// Wraps a fitted model.
    #[must_use]
    pub fn new(model: M) -> Self {
        Self::with_strategy(model, Strategy::Auto)
    }

    /// A stepper with a fixed strategy (benchmarks and tests).
    #[must_use]
    pub fn with_strategy(model: M, strategy: Strategy) -> Self {
        FastStepper::with_method(AveragedMethod { model }, strategy)
    }
}

/// The averaged assembly of a learnt spring model `M` as a [`StepMethod`].
#[derive(Debug, Clone)]
pub struct AveragedMethod<M> {
    model: M,
}

/// What the stencil form of the averaged assembly reads besides the state.
#[derive(Debug, Clone)]
pub struct AveragedStencil {
    /// The frame of each stencil direction.
    frames: Vec<ClassFrame>,
    /// `1/n` of every particle's valence `n` (0 where `n = 0`), as [`average`] computes it.
    inv_valence: Vec<f64>,
}

/// The scratch of the averaged assembly's per-spring and per-particle forms.
#[derive(Debug, Clone, Default)]
pub struct AveragedScratch {
    /// Training-frame scales per spring class.
    frames: ClassFrames,
    /// Per-spring terms ([`Strategy::PerSpring`]).
    terms: Vec<AveragedBlock>,
    /// The next state ([`Strategy::PerParticle`]).
    next_position: Vec<DVec3>,
    next_velocity: Vec<DVec3>,
}

impl<M: SpringModel> StepMethod for AveragedMethod<M> {
    const NAME: &'static str = "learnt-averaged";
    const PER_SPRING_MAX_SPRINGS: usize = lk::AVERAGED_PER_SPRING_MAX_SPRINGS;

    type Rows<'a>
        = AveragedRows<'a, M>
    where
        M: 'a;
    type Stencil = AveragedStencil;
    type Scratch = AveragedScratch;

    fn check_dt(&self, dt: f64) -> Result<()> {
        crate::spring_model::check_training_dt(self.model.frame().dt, dt)
    }

    fn stencil(&self, system: &System, grid: &GridStencil) -> AveragedStencil {
        let frames = lk::class_frames(&grid.classes(), self.model.frame().rest_length);
        let inv_valence = (0..system.len())
            .map(|p| match system.adjacency.valence(p) {
                0 => 0.0,
                n => 1.0 / n as f64,
            })
            .collect();
        AveragedStencil { frames, inv_valence }
    }

    fn stencil_fits(stencil: &AveragedStencil, system: &System) -> bool {
        stencil.inv_valence.len() == system.len()
    }

    fn rows<'a>(&'a self, stencil: &'a AveragedStencil) -> AveragedRows<'a, M> {
        // All three stages per row (the external step as the rows are loaded).
        AveragedRows { model: &self.model, frames: &stencil.frames, inv_valence: &stencil.inv_valence }
    }

    fn prepare_scratch(&self, system: &System, layout: &StepLayout, chosen: Strategy, scratch: &mut AveragedScratch) {
        let (n, m) = match chosen {
            Strategy::PerSpring => (0, system.springs.len()),
            _ => (system.len(), 0),
        };
        scratch.frames = lk::class_frames(&layout.classes.classes, self.model.frame().rest_length);
        scratch.terms.clear();
        scratch.terms.resize(lk::blocks(m), [[0.0; kernels::LANES]; 7]);
        scratch.next_position.clear();
        scratch.next_position.resize(n, DVec3::ZERO);
        scratch.next_velocity.clear();
        scratch.next_velocity.resize(n, DVec3::ZERO);
    }

    fn scratch_fits(scratch: &AveragedScratch, system: &System, chosen: Strategy) -> bool {
        match chosen {
            Strategy::PerSpring => scratch.terms.len() == lk::blocks(system.springs.len()),
            _ => scratch.next_position.len() == system.len() && scratch.next_velocity.len() == system.len(),
        }
    }

    /// Stage 1, the external step, then stages 2 and 3: each spring's predictions for both
    /// its ends once, averaged per particle by a gather, applied.
    fn step_per_spring(&self, layout: &StepLayout, scratch: &mut AveragedScratch, system: &mut System, dt: f64) {
        external_step(system, dt);
        let model = &self.model;
        let AveragedScratch { frames, terms, .. } = scratch;
        let frames = &frames[..];
        {
            let (x, v) = (&system.particles.position, &system.particles.velocity);
            let springs = &system.springs;
            let class_of = &layout.classes.of_spring;
            kernels::for_each_chunk(terms, SPRING_CHUNK / kernels::LANES, |first, out| {
                let first = first * kernels::LANES;
                lk::averaged_pass(layout.isa, model, first, out, springs, class_of, frames, x, v);
            });
        }
        let adj = &system.adjacency;
        let ps = &mut system.particles;
        let inv_mass = &ps.inv_mass;
        let terms = &*terms;
        kernels::for_each_chunk2(&mut ps.position, &mut ps.velocity, PARTICLE_CHUNK, |first, xs, vs| {
            for k in 0..xs.len() {
                let p = first + k;
                if inv_mass[p] == 0.0 {
                    continue;
                }
                let r = adj.range(p);
                let n = r.len();
                let (sx, sv) = lk::gather_averaged(&layout.signed_spring[r], terms);
                let (dx, dv) = average(sx, sv, n);
                xs[k] += dx;
                vs[k] += dv;
            }
        });
    }

    /// Stage 1, the external step, then stages 2 and 3: each particle's predictions of its
    /// own springs, averaged, applied.
    fn step_per_particle(&self, layout: &StepLayout, scratch: &mut AveragedScratch, system: &mut System, dt: f64) {
        external_step(system, dt);
        let model = &self.model;
        let adj = &system.adjacency;
        let ps = &system.particles;
        let (x, v) = (&ps.position, &ps.velocity);
        let AveragedScratch { frames, next_position, next_velocity, .. } = scratch;
        let frames = &frames[..];
        kernels::for_each_chunk2(next_position, next_velocity, PARTICLE_CHUNK, |first, xs, vs| {
            for k in 0..xs.len() {
                let p = first + k;
                let (xp, vp) = (x[p], v[p]);
                if ps.inv_mass[p] == 0.0 {
                    (xs[k], vs[k]) = (xp, vp);
                    continue;
                }
                let r = adj.range(p);
                let n = r.len();
                let (sx, sv) =
                    lk::averaged_gather_twice(layout.isa, model, xp, vp, &layout.neighbours[r], frames, x, v);
                let (dx, dv) = average(sx, sv, n);
                (xs[k], vs[k]) = (xp + dx, vp + dv);
            }
        });
        std::mem::swap(&mut system.particles.position, &mut scratch.next_position);
        std::mem::swap(&mut system.particles.velocity, &mut scratch.next_velocity);
    }
}

/// The mean `(sx/n, sv/n)` of a particle's `n` spring contributions (zero when `n = 0`): the
/// operations of [`averaged_increment`].
#[must_use]
#[inline(always)]
pub fn average(sx: DVec3, sv: DVec3, n: usize) -> (DVec3, DVec3) {
    if n == 0 {
        return (DVec3::ZERO, DVec3::ZERO);
    }
    let inv_n = 1.0 / n as f64;
    (sx * inv_n, sv * inv_n)
}

/// Stage 1, the external semi-implicit Euler step of the free particles, in parallel chunks.
fn external_step(system: &mut System, dt: f64) {
    let gravity = system.gravity;
    let ps = &mut system.particles;
    let (inv_mass, ext) = (&ps.inv_mass, &ps.external_force);
    kernels::for_each_chunk2(&mut ps.position, &mut ps.velocity, PARTICLE_CHUNK, |first, xs, vs| {
        for k in 0..xs.len() {
            let w = inv_mass[first + k];
            if w != 0.0 {
                vs[k] += dt * (gravity + w * ext[first + k]);
                xs[k] += dt * vs[k];
            }
        }
    });
}

/// Minimum particles per rayon task of the simple steppers: smaller scenes run on the calling
/// thread.
pub(crate) const PARTICLES_PER_TASK: usize = 2048;

/// The simple averaged stepper: a serial external step, [`averaged_increment`] per particle
/// into two buffers, then applied. The reference the fast [`LearntAveraged`] is tested against.
#[derive(Debug, Clone)]
pub struct SimpleLearntAveraged<M> {
    model: M,
    dx: Vec<DVec3>,
    dv: Vec<DVec3>,
}

impl<M: SpringModel> SimpleLearntAveraged<M> {
    /// Wraps a fitted model.
    #[must_use]
    pub fn new(model: M) -> Self {
        SimpleLearntAveraged { model, dx: Vec::new(), dv: Vec::new() }
    }
}

impl<M: SpringModel> Stepper for SimpleLearntAveraged<M> {
    fn name(&self) -> &'static str {
        "learnt-averaged-simple"
    }

    fn prepare(&mut self, system: &System, dt: f64) -> Result<()> {
        crate::spring_model::check_training_dt(self.model.frame().dt, dt)?;
        self.dx.resize(system.len(), DVec3::ZERO);
        self.dv.resize(system.len(), DVec3::ZERO);
        Ok(())
    }

    fn step(&mut self, system: &mut System, dt: f64) {
        // 1. External step.
        let gravity = system.gravity;
        let ps = &mut system.particles;
        for p in 0..ps.position.len() {
            let w = ps.inv_mass[p];
            if w != 0.0 {
                ps.velocity[p] += dt * (gravity + w * ps.external_force[p]);
                ps.position[p] += dt * ps.velocity[p];
            }
        }
        // 2. Per-spring predictions, averaged per particle (gathered in adjacency order).
        let model = &self.model;
        let sys: &System = system;
        self.dx
            .par_iter_mut()
            .zip(self.dv.par_iter_mut())
            .enumerate()
            .with_min_len(PARTICLES_PER_TASK)
            .for_each(|(p, (dx, dv))| (*dx, *dv) = averaged_increment(sys, model, p));
        // 3. Apply.
        apply(&mut system.particles, &self.dx, &self.dv);
    }
}

/// The averaged `(Δx, Δv)` of particle `p` over its springs (zero for pinned or free-floating
/// particles).
#[must_use]
#[inline]
pub fn averaged_increment<M: SpringModel>(system: &System, model: &M, p: usize) -> (DVec3, DVec3) {
    let ps = &system.particles;
    let n = system.adjacency.valence(p);
    if ps.inv_mass[p] == 0.0 || n == 0 {
        return (DVec3::ZERO, DVec3::ZERO);
    }
    let training_rest = model.frame().rest_length;
    let (mut sx, mut sv) = (DVec3::ZERO, DVec3::ZERO);
    for slot in system.adjacency.range(p) {
        let s = system.adjacency.spring[slot] as usize;
        let q = system.adjacency.other[slot] as usize;
        let f = to_training_frame(ps.position[p], ps.position[q], system.springs.rest_length[s], training_rest);
        let [de, dvel] = model.predict(f.e, f.scale * ps.velocity[p].dot(f.u));
        sx += (f.unscale * de) * f.u;
        sv += (f.unscale * dvel) * f.u;
    }
    let inv_n = 1.0 / n as f64;
    (sx * inv_n, sv * inv_n)
}

/// Adds the per-particle increments to free particles.
pub(crate) fn apply(ps: &mut crate::system::Particles, dx: &[DVec3], dv: &[DVec3]) {
    for p in 0..ps.position.len() {
        if ps.inv_mass[p] != 0.0 {
            ps.position[p] += dx[p];
            ps.velocity[p] += dv[p];
        }
    }
}

/// The averaged assembly as a [`RowMethod`] of the grid stencil. Stage 1 (the external step)
/// runs as a row is loaded; each spring writes four terms, the start's
/// `σ⁻¹ predict(e, σ v_i·u) u` pair and the end's pair seen from the end (`u → −u`), negated
/// so that the engine's `−` gives the end's own terms; the update averages and applies them.
/// The terms are scaled ([`RowMethod::SCALED_TERMS`]): a spring stores the four scalars
/// `σ⁻¹ predict(…)` and `u` once, seven rows instead of twelve, and the gather forms each
/// `σ⁻¹ predict(…) · u` (its spring stage was bound by the twelve rows' stores).
pub struct AveragedRows<'a, M> {
    model: &'a M,
    /// The frame of each stencil direction.
    frames: &'a [ClassFrame],
    /// `1/n` per particle.
    inv_valence: &'a [f64],
}

impl<M: SpringModel> RowMethod for AveragedRows<'_, M> {
    // The ring holds the state after the external step.
    const RING_HOLDS_STATE: bool = false;

    const CHANNELS: usize = 4;
    const SCALED_TERMS: bool = true;
    const END_CHANNEL: usize = 2;
    const SUMS: usize = 2;

    /// The row's state after the external step: `v ← v + Δt (g + f_ext/m)`, `x ← x + Δt v`
    /// (the operations of [`external_step`]; pinned particles keep theirs).
    #[inline(always)]
    fn adjust_row(&self, system: &System, dt: f64, first: usize, row: ColumnsMut<'_>) {
        let ([x, y, z], [vx, vy, vz]) = row;
        let w = x.len();
        let ps = &system.particles;
        let range = first..first + w;
        let (inv_mass, ext) = (&ps.inv_mass[range.clone()], &ps.external_force[range]);
        let g = system.gravity;
        let (y, z, vx, vy, vz) = (&mut y[..w], &mut z[..w], &mut vx[..w], &mut vy[..w], &mut vz[..w]);
        // Every particle computed, and a pinned one's state kept by selects instead of a branch
        // per particle (measured: 2.7 % off the one-thread 128² averaged step); on AVX-512F, in
        // intrinsics for all but the last `w % 8` columns.
        #[cfg(target_arch = "x86_64")]
        let done = if super::isa::has_avx512f() {
            let (xs, vs) = ([&mut *x, &mut *y, &mut *z], [&mut *vx, &mut *vy, &mut *vz]);
            // SAFETY: the CPU has AVX-512F.
            unsafe { super::load_avx512::external_step(xs, vs, inv_mass, ext, g, dt) }
        } else {
            0
        };
        #[cfg(not(target_arch = "x86_64"))]
        let done = 0;
        for c in done..w {
            let (p, v) = (DVec3::new(x[c], y[c], z[c]), DVec3::new(vx[c], vy[c], vz[c]));
            let (p, v) = external_step_of(g, dt, p, v, inv_mass[c], ext[c]);
            (x[c], y[c], z[c]) = (p.x, p.y, p.z);
            (vx[c], vy[c], vz[c]) = (v.x, v.y, v.z);
        }
    }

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
        let f = self.frames[direction];
        grid_stencil::spring_terms(a, b, a_cols, b_first, out, longest, |xa, xb, va, vb| {
            // One frame for both ends: from the end, `d` and `u` are negated exactly, so its
            // velocity along the spring is `σ v_b·(−u) = −(σ v_b·u)` and its terms
            // `σ⁻¹Δ (−u) = −(σ⁻¹Δ u)`: the gather subtracts `σ⁻¹Δ u`. Both are exact, and save
            // the negations.
            let d = xa - xb;
            let len = d.length();
            let u = d * (1.0 / len);
            let e = f.scale * (len - f.rest_length);
            // The scalars of `(σ⁻¹Δ) u`, which the gather multiplies by `u`.
            let [de, dvel] = self.model.predict(e, f.scale * va.dot(u));
            let (s, t) = (f.unscale * de, f.unscale * dvel);
            let [de, dvel] = self.model.predict(e, -(f.scale * vb.dot(u)));
            let (p, q) = (f.unscale * de, f.unscale * dvel);
            [s, t, p, q, u.x, u.y, u.z]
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
        let term = wide::Averaged { model: linear.coefficients, frame: self.frames[direction] };
        // SAFETY: the CPU has AVX-512F (this method's contract).
        unsafe { super::spring_rows_avx512::spring_row(&term, a, b, a_cols, b_first, out, longest) }
    }

    /// [`average`] and apply, per axis; a pinned particle keeps its state.
    #[inline(always)]
    fn update_row(
        &self,
        system: &System,
        _dt: f64,
        first: usize,
        state: Columns<'_>,
        sums: &[Vec<f64>],
        next_x: &mut [DVec3],
        next_v: &mut [DVec3],
    ) {
        let w = next_x.len();
        let range = first..first + w;
        let (inv_mass, inv_n) = (&system.particles.inv_mass[range.clone()], &self.inv_valence[range]);
        let next_v = &mut next_v[..w];
        let ([x0, y0, z0], [vx0, vy0, vz0]) = state;
        let (x0, y0, z0, vx0, vy0, vz0) = (&x0[..w], &y0[..w], &z0[..w], &vx0[..w], &vy0[..w], &vz0[..w]);
        let [sx, sy, sz, tx, ty, tz] = sums else { unreachable!("two sums") };
        let (sx, sy, sz, tx, ty, tz) = (&sx[..w], &sy[..w], &sz[..w], &tx[..w], &ty[..w], &tz[..w]);
        for c in 0..w {
            let (x, v) = (DVec3::new(x0[c], y0[c], z0[c]), DVec3::new(vx0[c], vy0[c], vz0[c]));
            let sums = (DVec3::new(sx[c], sy[c], sz[c]), DVec3::new(tx[c], ty[c], tz[c]));
            (next_x[c], next_v[c]) = averaged_step_of(x, v, sums, inv_n[c], inv_mass[c]);
        }
    }

    /// [`AveragedRows::update_row`], with the next step's external step of the new state (as
    /// [`AveragedRows::adjust_row`] would apply it when loading it) stored over `state`, from
    /// the same registers.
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
        let (inv_mass, ext, inv_n) =
            (&ps.inv_mass[range.clone()], &ps.external_force[range.clone()], &self.inv_valence[range]);
        let g = system.gravity;
        let next_v = &mut next_v[..w];
        let ([x0, y0, z0], [vx0, vy0, vz0]) = state;
        let (x0, y0, z0) = (&mut x0[..w], &mut y0[..w], &mut z0[..w]);
        let (vx0, vy0, vz0) = (&mut vx0[..w], &mut vy0[..w], &mut vz0[..w]);
        let [sx, sy, sz, tx, ty, tz] = sums else { unreachable!("two sums") };
        let (sx, sy, sz, tx, ty, tz) = (&sx[..w], &sy[..w], &sz[..w], &tx[..w], &ty[..w], &tz[..w]);
        for c in 0..w {
            let (x, v) = (DVec3::new(x0[c], y0[c], z0[c]), DVec3::new(vx0[c], vy0[c], vz0[c]));
            let sums = (DVec3::new(sx[c], sy[c], sz[c]), DVec3::new(tx[c], ty[c], tz[c]));
            let (x, v) = averaged_step_of(x, v, sums, inv_n[c], inv_mass[c]);
            (next_x[c], next_v[c]) = (x, v);
            let (x, v) = external_step_of(g, dt, x, v, inv_mass[c], ext[c]);
            (x0[c], y0[c], z0[c]) = (x.x, x.y, x.z);
            (vx0[c], vy0[c], vz0[c]) = (v.x, v.y, v.z);
        }
    }
}

/// The external semi-implicit Euler step of one particle, axis by axis: `v ← v + Δt (g +
/// f_ext/m)`, `x ← x + Δt v` (the operations of [`external_step`]); a pinned particle
/// (`inv_mass = 0`) keeps its state.
#[inline(always)]
fn external_step_of(g: DVec3, dt: f64, x: DVec3, v: DVec3, inv: f64, e: DVec3) -> (DVec3, DVec3) {
    let kicked = DVec3::new(v.x + dt * (g.x + inv * e.x), v.y + dt * (g.y + inv * e.y), v.z + dt * (g.z + inv * e.z));
    let moved = DVec3::new(x.x + dt * kicked.x, x.y + dt * kicked.y, x.z + dt * kicked.z);
    if inv != 0.0 {
        (moved, kicked)
    } else {
        (x, v)
    }
}

/// [`average`] of one particle's sums `(s, t)` of its springs' `Δe` and `Δv` terms applied to
/// its state after the external step, axis by axis, with `1/n` of its `n` springs; a pinned
/// particle (`inv_mass = 0`) keeps its state.
#[inline(always)]
fn averaged_step_of(x: DVec3, v: DVec3, (s, t): (DVec3, DVec3), inv_n: f64, inv_mass: f64) -> (DVec3, DVec3) {
    let moved = DVec3::new(x.x + s.x * inv_n, x.y + s.y * inv_n, x.z + s.z * inv_n);
    let sped = DVec3::new(v.x + t.x * inv_n, v.y + t.y * inv_n, v.z + t.z * inv_n);
    if inv_mass == 0.0 {
        (x, v)
    } else {
        (moved, sped)
    }
}

/// The averaged stencil terms of a linear model, eight springs at a time (see
/// [`super::spring_rows_avx512`]).
#[cfg(target_arch = "x86_64")]
mod wide {
    use super::ClassFrame;
    use crate::stepper::spring_rows_avx512::{dot, mul, neg, predict, scale, splat, sub, Lengths, WideTerm, V};

    /// The averaged terms of a linear model's springs of one class.
    pub struct Averaged {
        /// `[Δe, Δv]` rows of `[intercept, e, v]` ([`crate::spring_model::LinearSpring`]).
        pub model: [[f64; 3]; 2],
        pub frame: ClassFrame,
    }

    impl WideTerm<7> for Averaged {
        /// `u = d·(1/|d|)`, `e = σ(|d| − L)`; the scalars of the start's
        /// `σ⁻¹ predict(e, σ v_a·u)` pair, of the end's `σ⁻¹ predict(e, −(σ v_b·u))` pair,
        /// then `u` (the stencil's `spring_row`).
        #[inline]
        #[target_feature(enable = "avx512f")]
        unsafe fn terms(&self, g: Lengths, va: [V; 3], vb: [V; 3]) -> [V; 7] {
            let ClassFrame { rest_length, scale: sigma, unscale } = self.frame;
            let u = scale(g.inv_len, g.d);
            let e = mul(splat(sigma), sub(g.len, splat(rest_length)));
            let (wa, wb) = (mul(splat(sigma), dot(va, u)), neg(mul(splat(sigma), dot(vb, u))));
            let s = mul(splat(unscale), predict(self.model[0], e, wa));
            let t = mul(splat(unscale), predict(self.model[1], e, wa));
            let p = mul(splat(unscale), predict(self.model[0], e, wb));
            let q = mul(splat(unscale), predict(self.model[1], e, wb));
            [s, t, p, q, u[0], u[1], u[2]]
        }
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

    #[test]
    fn avx512_spring_rows_give_the_generic_bits() {
        let (model, frames) = lk::fitted_looking_model();
        let method = AveragedRows { model: &model, frames: &frames, inv_valence: &[] };
        grid_stencil::assert_avx512_spring_rows_match(&method, frames.len());
    }

    /// Blocks stepped whole, and pairs of steps, give the bits of blocks stepped row by row, one
    /// step at a time (external step in the load, checked on the state as it was).
    #[test]
    fn whole_blocks_and_pairs_of_steps_give_the_bits_of_rows() {
        let (model, _) = lk::fitted_looking_model();
        let frames = lk::full_cloth_frames(model.frame.rest_length);
        let inv_valence: Vec<f64> = (0..2000).map(|p| 1.0 / (3 + p % 6) as f64).collect();
        let method = AveragedRows { model: &model, frames: &frames, inv_valence: &inv_valence };
        grid_stencil::assert_whole_blocks_match(&method);
        grid_stencil::assert_pairs_match(&method);
    }
}
