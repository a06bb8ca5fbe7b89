//! A learnt spring inside backward Euler: the learnt model supplies the force, the implicit
//! integrator integrates it.
//!
//! # Why the force can be learnt from next-state data
//!
//! The paper's regressor predicts one step `(Δe, Δv)` of a 1D spring integrated with
//! semi-implicit Euler at the training step `Δt`. That integrator's velocity update uses the
//! force at the start of the step,
//!
//! ```text
//! v₁ = v₀ + Δt f(e₀, v₀)/m     ⇒     f(e, v) = m Δv(e, v)/Δt,
//! ```
//!
//! so the velocity row of a fit to such data *is* the spring's force law, scaled by `Δt/m`,
//! at every state in the data, and for any training step. A linear fit
//! `Δv = γ₀ + γ_e e + γ_v v` gives `f = (m/Δt)(γ₀ + γ_e e + γ_v v)`: stiffness `−m γ_e/Δt`
//! and damping `−m γ_v/Δt`, the spring's `k` and `c` for clean data. The implicit solve also
//! needs `∂f/∂e` and `∂f/∂v`: [`SpringModel::axial_force`] gives them, the coefficients for an
//! affine model, central differences of `predict` otherwise (or a regressor's own analytic
//! derivatives).
//!
//! # The stepper
//!
//! Each spring of the cloth is rotated and scaled into the training frame as in the explicit
//! learnt assemblies ([`super::learnt_frame`]), its force is `f(e, w) u` with the elongation
//! rate `w` (relative velocity along the spring, as the superposed assembly uses), and
//! backward Euler integrates those forces exactly as [`ImplicitEuler`] integrates Hooke's
//! springs ([`LearntForce`], see the law's docs for the Jacobian). Because the force is
//! recovered rather than the step, the simulation may step with any `Δt`, not only the
//! training one: this is what makes a learnt spring usable on stiff cloth at large steps,
//! where the explicit learnt assemblies, which predict one training step, diverge as
//! semi-implicit Euler does.
//!
//! With an exact linear fit `learnt-implicit` equals `msm-implicit` to round-off
//! (`tests/learnt_implicit.rs`); the scene's stiffness and damping are not read.
//!
//! [`SpringModel::axial_force`]: crate::spring_model::SpringModel::axial_force

use super::implicit_euler::{ImplicitEuler, ImplicitSettings, LearntForce};
use crate::spring_model::SpringModel;

/// Backward Euler over a learnt spring's force (see the module docs).
pub type LearntImplicit<M> = ImplicitEuler<LearntForce<M>>;

impl<M: SpringModel> ImplicitEuler<LearntForce<M>> {
    /// Backward Euler over the force of `model`, with these solver settings.
    #[must_use]
    pub fn learnt(model: M, settings: ImplicitSettings) -> Self {
        ImplicitEuler::with_law(LearntForce { model }, settings)
    }
}
