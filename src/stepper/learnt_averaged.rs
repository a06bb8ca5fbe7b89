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

use super::learnt_frame::to_training_frame;
use super::Stepper;
use crate::error::Result;
use crate::learning::SpringModel;
use crate::system::System;
use glam::DVec3;
use rayon::prelude::*;

/// The paper's averaged assembly of a learnt spring model `M`.
#[derive(Debug, Clone)]
pub struct LearntAveraged<M> {
    model: M,
    dx: Vec<DVec3>,
    dv: Vec<DVec3>,
}

impl<M: SpringModel> LearntAveraged<M> {
    /// Wraps a fitted model.
    #[must_use]
    pub fn new(model: M) -> Self {
        LearntAveraged { model, dx: Vec::new(), dv: Vec::new() }
    }
}

/// Minimum particles per rayon task: smaller scenes run on the calling thread.
pub(crate) const PARTICLES_PER_TASK: usize = 2048;

impl<M: SpringModel> Stepper for LearntAveraged<M> {
    fn name(&self) -> &'static str {
        "learnt-averaged"
    }

    fn prepare(&mut self, system: &System, dt: f64) -> Result<()> {
        crate::learning::check_dt(self.model.frame().dt, dt)?;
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
