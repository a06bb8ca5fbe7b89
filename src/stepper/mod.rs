//! Steppers advance a [`System`] by one time step `Δt`.
//!
//! Physics-based integrators (semi-implicit and explicit Euler) and the learnt next-state
//! predictors sit behind the one [`Stepper`] trait, so every experiment, exporter and benchmark
//! runs any of them the same way. A stepper owns its scratch buffers; `step` does not allocate.
//!
//! | stepper | file | method |
//! |---|---|---|
//! | [`SemiImplicitEuler`] | `semi_implicit_euler.rs` | `v ← v + Δt f/m`, then `x ← x + Δt v` (the paper's reference), parallel; [`SimpleSemiImplicitEuler`] is its plain serial twin |
//! | [`ExplicitEuler`] | `explicit_euler.rs` | `x ← x + Δt v`, then `v ← v + Δt f/m`, both from the old state |
//! | [`ImplicitEuler`] | `implicit_euler/` | backward Euler after Baraff & Witkin: `(M − Δt ∂f/∂v − Δt² ∂f/∂x) Δv = Δt (f + Δt ∂f/∂x v)` by matrix-free PCG |
//! | [`LearntAveraged`] | `learnt_averaged.rs` | the paper's learnt spring, predictions averaged per particle |
//! | [`LearntSuperposed`] | `learnt_superposed.rs` | our correction: learnt spring terms summed like forces |
//! | [`LearntImplicit`] | `learnt_implicit.rs` | a learnt spring's force, `f = m Δv/Δt`, integrated by backward Euler |
//!
//! The three fast steppers are one engine, [`FastStepper`] (`engine.rs`), over their methods
//! ([`StepMethod`]: each method's terms and update). How they run a step is their
//! [`Strategy`]: on a grid cloth all three use the row stencil of [`grid_stencil`] (no index
//! lists, every loop vectorised); elsewhere the per-spring or per-particle kernels of
//! `kernels.rs` and `learnt_kernels.rs`. Every strategy gives the bits of the stepper's simple
//! twin, on any number of threads.
//!
//! [`Stepper`] holds only what stepping needs. What a stepper reports about its steps (its
//! strategy, its stages' times) is the separate [`Profiled`] trait of [`diagnostics`],
//! reached from a `dyn Stepper` through [`Stepper::as_profiled`].

pub mod diagnostics;
mod engine;
mod explicit_euler;
pub mod grid_stencil;
mod implicit_euler;
pub mod isa;
pub(crate) mod kernels;
mod learnt_averaged;
pub(crate) mod learnt_frame;
mod learnt_implicit;
pub(crate) mod learnt_kernels;
mod learnt_superposed;
pub mod registry;
mod semi_implicit_euler;
pub mod semi_implicit_fast;
mod state_bounds;

pub use diagnostics::{Profiled, StageTimes, StepDiagnostics};
pub use engine::{FastStepper, StepMethod, Strategy};
pub use explicit_euler::ExplicitEuler;
pub use implicit_euler::{
    spring_jacobian, Hooke, ImplicitEuler, ImplicitSettings, LearntForce, SolveReport, SpringJacobian, SpringLaw,
    SpringTerm,
};
pub use learnt_implicit::LearntImplicit;
// The stencil's AVX-512F kernels, at the paths the methods' files use.
pub use grid_stencil::StencilTuning;
#[cfg(target_arch = "x86_64")]
use grid_stencil::{load_avx512, spring_rows_avx512};
pub use isa::Isa;
pub use learnt_averaged::{averaged_increment, AveragedMethod, LearntAveraged, SimpleLearntAveraged};
pub use learnt_superposed::{superposed_increment, LearntSuperposed, SimpleLearntSuperposed, SuperposedMethod};
pub use registry::{Assembly, Integrator, StepperInfo, STEPPERS};
pub use semi_implicit_euler::{
    SemiImplicitEuler, SemiImplicitMethod, SimpleSemiImplicitEuler, AUTO_PER_SPRING_MAX_BYTES,
};
pub use semi_implicit_fast::{SemiImplicitFastEuler, SemiImplicitFastMethod};
pub use state_bounds::StateBounds;

use crate::error::Result;
use crate::system::System;

/// Advances a system by one step. Implementations own their scratch memory.
pub trait Stepper: Send {
    /// A stable, kebab-case name (`msm-semi-implicit`, `learnt-averaged`, ...).
    fn name(&self) -> &'static str;

    /// Checks that this stepper can run `system` with step `dt`, and sizes scratch buffers.
    ///
    /// Called once before the first step, and again whenever the system or `dt` changes.
    fn prepare(&mut self, system: &System, dt: f64) -> Result<()>;

    /// Advances `system` by `dt`. Pinned particles (inverse mass zero) never move.
    fn step(&mut self, system: &mut System, dt: f64);

    /// Advances `system` by `n` steps of `dt`: the same bits as `n` calls of
    /// [`Stepper::step`]. Steppers that run on several threads keep them for all `n` steps
    /// (a frame's substeps, say) instead of waking them at every step.
    fn steps(&mut self, system: &mut System, dt: f64, n: usize) {
        let _all_ran = self.steps_within(system, dt, n, None);
    }

    /// Advances `system` by up to `n` steps of `dt`, checking every new state against
    /// `bounds` (when given), and stops after the first step whose state breaks them.
    ///
    /// Returns `Some(k)` when step `k` (of `0..n`) was that step: the system then holds its
    /// state, and no later step ran. `None` when all `n` steps ran within the bounds. The
    /// steps are the same bits as calls of [`Stepper::step`]; a stepper on several threads
    /// keeps them for all the steps and checks its share of each state on each thread.
    #[must_use]
    fn steps_within(&mut self, system: &mut System, dt: f64, n: usize, bounds: Option<&StateBounds>) -> Option<usize> {
        steps_one_by_one(self, system, dt, n, bounds)
    }

    /// This stepper's diagnostics ([`Profiled`]: its strategy and its stages' times), for
    /// steppers that report them; `None` (the default) for the others. A capability hook, not
    /// part of stepping: see [`diagnostics`].
    fn as_profiled(&mut self) -> Option<&mut dyn Profiled> {
        None
    }
}

/// [`Stepper::steps_within`] as `n` calls of [`Stepper::step`], each followed by
/// [`StateBounds::holds`]: the default, and the fallback of steppers that only sometimes do
/// better.
pub fn steps_one_by_one<S: Stepper + ?Sized>(
    stepper: &mut S,
    system: &mut System,
    dt: f64,
    n: usize,
    bounds: Option<&StateBounds>,
) -> Option<usize> {
    for k in 0..n {
        stepper.step(system, dt);
        if bounds.is_some_and(|b| !b.holds(system)) {
            return Some(k);
        }
    }
    None
}

/// Checks a time step ([`crate::spring_model::check_step`]).
pub use crate::spring_model::check_step as check_dt;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::alloc_count::{during, watch};

    /// After `prepare`, the fast steppers allocate nothing a step, on every strategy, on a grid
    /// cloth and on a rope (one thread: the stencil's pairs, whole blocks and two threads are
    /// checked in `grid_stencil`'s `steps_allocate_nothing`).
    #[test]
    fn fast_steppers_allocate_nothing_a_step() {
        let _counting = watch();
        let model = learnt_kernels::fitted_looking_model().0;
        let pool = crate::alloc_count::watched_pool(1);
        for name in ["cloth-37x23", "rope-10"] {
            let sys = crate::scene::load(name).unwrap().build().unwrap();
            for strategy in [Strategy::Auto, Strategy::Stencil, Strategy::PerSpring, Strategy::PerParticle] {
                let steppers: [Box<dyn Stepper>; 3] = [
                    Box::new(SemiImplicitEuler::with_strategy(strategy)),
                    Box::new(LearntSuperposed::with_strategy(model, strategy)),
                    Box::new(LearntAveraged::with_strategy(model, strategy)),
                ];
                for mut stepper in steppers {
                    let mut s = sys.clone();
                    if stepper.prepare(&s, 1e-3).is_err() {
                        continue; // the stencil on a rope
                    }
                    pool.install(|| {
                        stepper.steps(&mut s, 1e-3, 3);
                        let case = format!("{name}, {strategy:?}, {}", stepper.name());
                        assert_eq!(during(|| stepper.step(&mut s, 1e-3)), 0, "{case}: a step allocates");
                        assert_eq!(during(|| stepper.steps(&mut s, 1e-3, 9)), 0, "{case}: a frame allocates");
                    });
                }
            }
        }
    }
}
