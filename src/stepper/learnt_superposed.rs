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

use super::learnt_averaged::{apply, PARTICLES_PER_TASK};
use super::learnt_frame::to_training_frame;
use super::Stepper;
use crate::error::Result;
use crate::learning::SpringModel;
use crate::system::System;
use glam::DVec3;
use rayon::prelude::*;

/// The superposed assembly of a learnt spring model `M`.
#[derive(Debug, Clone)]
pub struct LearntSuperposed<M> {
    model: M,
    dx: Vec<DVec3>,
    dv: Vec<DVec3>,
}

impl<M: SpringModel> LearntSuperposed<M> {
    /// Wraps a fitted model.
    #[must_use]
    pub fn new(model: M) -> Self {
        LearntSuperposed { model, dx: Vec::new(), dv: Vec::new() }
    }
}

impl<M: SpringModel> Stepper for LearntSuperposed<M> {
    fn name(&self) -> &'static str {
        "learnt-superposed"
    }

    fn prepare(&mut self, system: &System, dt: f64) -> Result<()> {
        crate::learning::check_dt(self.model.frame().dt, dt)?;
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
