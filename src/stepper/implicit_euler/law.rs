//! The spring law of the backward-Euler system: what one spring contributes to it.
//!
//! The solve needs, of every spring `s = (i, j)` at the current iterate, its force on `i` and
//! its Jacobians in the split form of the module docs (`∂f_i/∂x_i = −k_uu u uᵀ − k_I I`,
//! `∂f_i/∂v_i = −c u uᵀ`). [`SpringLaw`] gives them: [`Hooke`] from the scene's linear
//! springs (stiffness and damping per spring), and [`LearntForce`] from a learnt spring model's
//! force along its axis and that force's derivatives ([`SpringModel::axial_force`]).
//!
//! # A spring law in general
//!
//! Let the force on `i` be `f(e, w) u`, with `u = (x_i − x_j)/|d|`, the elongation
//! `e = |d| − L` and the elongation rate `w = (v_i − v_j)·u`. Then
//!
//! ```text
//! ∂f_i/∂x_i = f_e u uᵀ + (f_el/|d|) (I − u uᵀ)       ∂f_i/∂v_i = f_w u uᵀ
//! ```
//!
//! where `f_e = ∂f/∂e`, `f_w = ∂f/∂w` and `f_el = f − f_w w` is the force less its damping part
//! (the elastic force for a law affine in `w`); the damping's position derivative is left out,
//! as in the module docs. For Hooke's spring, `f = −k e − c w`: `f_e = −k`, `f_w = −c`,
//! `f_el/|d| = −k (1 − L/|d|)`, the Jacobian of the module docs. So in the split form
//! `k_I = max(0, −f_el/|d|)` (clamped in compression, as there), `k_uu = max(0, −f_e) − k_I`
//! and `c = max(0, −f_w)`: a law whose stiffness or damping turns negative somewhere (a
//! regressor outside its data) is clamped there in the Jacobian, never in the force, so the
//! system stays symmetric positive definite; Newton then converges more slowly to the same root.

use crate::spring_model::{SpringModel, TrainingFrame};
use crate::system::System;
use glam::DVec3;
use rayon::prelude::*;

/// Springs per chunk of the spring pass.
const SPRING_CHUNK: usize = 1024;

/// One spring's state for a step: its force on `i`, direction, and its Jacobians split as
/// `∂f_i/∂x_i = −k_axial u uᵀ − k_cross I`, `∂f_i/∂v_i = −c u uᵀ`, with the system block
/// `B = −h ∂f/∂v − h² ∂f/∂x = alpha u uᵀ + beta I`.
#[derive(Debug, Clone, Copy, Default)]
pub struct SpringTerm {
    /// Force on `i`, N.
    pub(super) force: DVec3,
    /// `u = d/|d|`.
    pub(super) u: DVec3,
    /// The stiffness along `u` less the stiffness across, N/m.
    pub(super) k_axial: f64,
    /// The stiffness across, N/m.
    pub(super) k_cross: f64,
    /// `α = h c + h² k_axial`, kg.
    pub(super) alpha: f64,
    /// `β = h² k_cross`, kg.
    pub(super) beta: f64,
}

/// What the springs contribute to the backward-Euler system (see the module docs).
pub trait SpringLaw: Send + Sync {
    /// The stepper's name in tables and benchmarks.
    const NAME: &'static str;

    /// Spring `s`'s term at the system's state, for a step `h`.
    fn term(&self, system: &System, s: usize, h: f64) -> SpringTerm;
}

/// The scene's linear springs: stiffness and damping per spring (the reference).
#[derive(Debug, Clone, Copy, Default)]
pub struct Hooke;

impl SpringLaw for Hooke {
    const NAME: &'static str = "msm-implicit";

    #[inline]
    fn term(&self, system: &System, s: usize, h: f64) -> SpringTerm {
        let (ps, sp) = (&system.particles, &system.springs);
        let (i, j) = (sp.i[s] as usize, sp.j[s] as usize);
        let (xi, xj) = (ps.position[i], ps.position[j]);
        let (l, stiffness) = (sp.rest_length[s], sp.stiffness[s]);
        let force = crate::forces::spring_force(xi, xj, ps.velocity[i], ps.velocity[j], l, stiffness, sp.damping[s]);
        let d = xi - xj;
        let len = d.length();
        let g = (1.0 - l / len).max(0.0);
        let (k_axial, k_cross) = (stiffness * (1.0 - g), stiffness * g);
        let (alpha, beta) = (h * sp.damping[s] + h * h * k_axial, h * h * k_cross);
        SpringTerm { force, u: d * (1.0 / len), k_axial, k_cross, alpha, beta }
    }
}

/// A learnt spring model's force (see [`LearntImplicit`](crate::stepper::LearntImplicit)): each spring is
/// rotated and scaled into the model's training frame, and the model's
/// [`SpringModel::axial_force`] gives the force along it and its derivatives. The scene's
/// stiffness and damping are not read.
#[derive(Debug, Clone)]
pub struct LearntForce<M> {
    /// The learnt spring.
    pub model: M,
}

impl<M: SpringModel> SpringLaw for LearntForce<M> {
    const NAME: &'static str = "learnt-implicit";

    #[inline]
    fn term(&self, system: &System, s: usize, h: f64) -> SpringTerm {
        let (ps, sp) = (&system.particles, &system.springs);
        let (i, j) = (sp.i[s] as usize, sp.j[s] as usize);
        let TrainingFrame { rest_length: l_t, .. } = self.model.frame();
        let sample =
            crate::stepper::learnt_frame::to_training_frame(ps.position[i], ps.position[j], sp.rest_length[s], l_t);
        let w = sample.scale * (ps.velocity[i] - ps.velocity[j]).dot(sample.u);
        let a = self.model.axial_force(sample.e, w);
        // Out of the training frame: the force by 1/σ; `∂f/∂e` and `∂f/∂w` are per unit of the
        // frame's lengths, so the σ of the arguments cancels the 1/σ of the force.
        let force = sample.unscale * a.force;
        let elastic = sample.unscale * (a.force - a.d_dv * w);
        let len = sp.rest_length[s] + sample.unscale * sample.e;
        let k_cross = (-elastic / len).max(0.0);
        let k_axial = (-a.d_de).max(0.0) - k_cross;
        let c = (-a.d_dv).max(0.0);
        SpringTerm {
            force: force * sample.u,
            u: sample.u,
            k_axial,
            k_cross,
            alpha: h * c + h * h * k_axial,
            beta: h * h * k_cross,
        }
    }
}

/// Every spring's term at the system's state, in parallel over fixed chunks of springs.
pub(super) fn spring_pass<L: SpringLaw>(law: &L, system: &System, h: f64, out: &mut [SpringTerm]) {
    let body = |first: usize, chunk: &mut [SpringTerm]| {
        for (k, t) in chunk.iter_mut().enumerate() {
            *t = law.term(system, first + k, h);
        }
    };
    if out.len() <= SPRING_CHUNK || rayon::current_num_threads() == 1 {
        body(0, out);
    } else {
        out.par_chunks_mut(SPRING_CHUNK).enumerate().for_each(|(c, chunk)| body(c * SPRING_CHUNK, chunk));
    }
}
