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
//! | [`LearntAveraged`] | `learnt_averaged.rs` | the paper's learnt spring, predictions averaged per particle |
//! | [`LearntSuperposed`] | `learnt_superposed.rs` | our correction: learnt spring terms summed like forces |
//!
//! How the fast steppers run a step is their [`Strategy`]: on a grid cloth all three use the
//! row stencil of [`grid_stencil`] (no index lists, every loop vectorised); elsewhere the
//! per-spring or per-particle kernels of [`kernels`] and [`learnt_kernels`]. Every strategy
//! gives the bits of the stepper's simple twin, on any number of threads.

mod explicit_euler;
pub mod grid_stencil;
pub mod kernels;
mod learnt_averaged;
pub mod learnt_frame;
pub mod learnt_kernels;
mod learnt_superposed;
#[cfg(target_arch = "x86_64")]
mod load_avx512;
pub mod registry;
#[cfg(target_arch = "x86_64")]
mod scaled_gather_avx512;
mod semi_implicit_euler;
#[cfg(target_arch = "x86_64")]
mod spring_rows_avx512;
mod state_bounds;

pub use explicit_euler::ExplicitEuler;
pub use grid_stencil::StageTimes;
pub use learnt_averaged::{averaged_increment, LearntAveraged, SimpleLearntAveraged};
pub use learnt_superposed::{superposed_increment, LearntSuperposed, SimpleLearntSuperposed};
pub use registry::{Assembly, Integrator, StepperInfo, STEPPERS};
pub use semi_implicit_euler::{SemiImplicitEuler, SimpleSemiImplicitEuler, Strategy, AUTO_PER_SPRING_MAX_BYTES};
pub use state_bounds::StateBounds;

use crate::error::{Error, Result};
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

    /// How `prepare` chose to run the step, for steppers that choose ([`Strategy`]); `None`
    /// for the others and before `prepare`.
    fn strategy(&self) -> Option<Strategy> {
        None
    }

    /// Turns on (from zero) or off the timing of each stage of the steps, for steppers whose
    /// step runs in stages (the grid stencil, [`Strategy::Stencil`]); returns whether this one
    /// does. A later `prepare` turns it off.
    fn time_stages(&mut self, _on: bool) -> bool {
        false
    }

    /// The stage times since [`Stepper::time_stages`] turned timing on; `None` where the
    /// step has no stages.
    fn stage_times(&self) -> Option<StageTimes> {
        None
    }

    /// [`Stepper::stage_times`] block by block, one per thread that steps a block; empty where
    /// the step has no stages.
    fn block_stage_times(&self) -> Vec<StageTimes> {
        Vec::new()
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

/// Checks a time step.
pub fn check_dt(dt: f64) -> Result<()> {
    if dt.is_finite() && dt > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid("dt", dt, "must be a positive finite number of seconds"))
    }
}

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
