//! What a stepper reports about how it steps, when asked: its strategy and its stages' times.
//!
//! Profiling is not part of [`Stepper`](super::Stepper): that trait holds what every stepper
//! needs (`name`, `prepare`, `step`, `steps`, `steps_within`). A stepper that can say more
//! implements [`Profiled`], and hands itself out through the one capability hook
//! [`Stepper::as_profiled`](super::Stepper::as_profiled) (default `None`), in the spirit of
//! avian's `SolverDiagnostics` or salva's counters: a side channel, read by the benchmark,
//! never by a step.
//!
//! The hook is there so that code holding a `Box<dyn Stepper>` (`regcloth bench --stages`,
//! and any stepper built by name) can reach the diagnostics without knowing the concrete type;
//! a separate trait object rather than optional methods on `Stepper` keeps the core trait
//! small and lets a profiled stepper add reports without touching every other stepper.
//!
//! The fast steppers ([`FastStepper`](super::FastStepper): `SemiImplicitEuler`,
//! `LearntAveraged`, `LearntSuperposed`) implement [`Profiled`]. Only their grid stencil
//! ([`Strategy::Stencil`]) runs in timed stages; their other strategies report their strategy
//! and no stages.
//!
//! An implicit stepper ([`ImplicitEuler`](super::ImplicitEuler)) also reports its linear
//! solves, [`Profiled::solve_report`], so that a command can warn when one missed its
//! tolerance.
//!
//! [`StageTimes`] (defined by the grid stencil, which measures it) is the one type of a
//! step's stage times: the stencil reports seconds, summed over the steps since timing was
//! turned on; [`StageTimes::per_step_ms`] scales it to milliseconds per step, the unit in
//! which `regcloth bench` prints and serialises it.

pub use super::grid_stencil::StageTimes;
use super::{SolveReport, Strategy};

/// How a stepper ran its steps: filled by [`Profiled::diagnostics`] when asked.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepDiagnostics {
    /// How `prepare` chose to run the step (never [`Strategy::Auto`]); `None` before
    /// `prepare`.
    pub strategy: Option<Strategy>,
    /// The stage times since [`Profiled::time_stages`] turned timing on, summed over the
    /// blocks (so over the threads: CPU time); `None` where the step has no stages.
    pub stages: Option<StageTimes>,
    /// [`StepDiagnostics::stages`] block by block, one per thread that steps a block; empty
    /// where the step has no stages.
    pub blocks: Vec<StageTimes>,
}

/// A stepper that reports how it steps (see the module docs).
pub trait Profiled {
    /// Turns on (from zero) or off the timing of each stage of the steps; returns whether
    /// this stepper's step, as prepared, runs in stages (the grid stencil). A later
    /// `prepare` turns it off.
    fn time_stages(&mut self, on: bool) -> bool;

    /// The strategy and, where timing is on, the stage times so far. Allocates (the blocks);
    /// call it between steps, not in them.
    fn diagnostics(&self) -> StepDiagnostics;

    /// How the linear solves of an implicit stepper went since `prepare` (iterations, the worst
    /// relative residual, the solves that missed their tolerance); `None` (the default) for a
    /// stepper that solves nothing.
    fn solve_report(&self) -> Option<SolveReport> {
        None
    }
}

impl StageTimes {
    /// The stages' names, in the order of [`StageTimes::values`].
    pub const NAMES: [&'static str; 6] = ["load", "springs", "gather", "update", "check", "wait"];

    /// The stages' times, in the order of [`StageTimes::NAMES`].
    #[must_use]
    pub fn values(&self) -> [f64; 6] {
        [self.load, self.springs, self.gather, self.update, self.check, self.wait]
    }

    /// Each stage through `f`.
    #[must_use]
    pub fn map(&self, mut f: impl FnMut(f64) -> f64) -> Self {
        StageTimes {
            load: f(self.load),
            springs: f(self.springs),
            gather: f(self.gather),
            update: f(self.update),
            check: f(self.check),
            wait: f(self.wait),
        }
    }

    /// Seconds over `steps` steps (at least one) as milliseconds per step.
    #[must_use]
    pub fn per_step_ms(&self, steps: usize) -> Self {
        self.map(|s| s * 1e3 / steps.max(1) as f64)
    }

    /// Each stage's time over `reference`'s same stage, as a fraction of `reference`'s whole
    /// step (the stages' sum): where a method's extra time goes, against the reference step of
    /// the same scene and threads. The fractions add up to `self.total() / reference.total() − 1`.
    #[must_use]
    pub fn excess_over(&self, reference: &StageTimes) -> Self {
        let whole = reference.total().max(f64::MIN_POSITIVE);
        let over = |mine: f64, theirs: f64| (mine - theirs) / whole;
        StageTimes {
            load: over(self.load, reference.load),
            springs: over(self.springs, reference.springs),
            gather: over(self.gather, reference.gather),
            update: over(self.update, reference.update),
            check: over(self.check, reference.check),
            wait: over(self.wait, reference.wait),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn excess_over_the_reference_is_each_stage_over_its_step() {
        let reference = StageTimes { load: 1.0, springs: 1.0, gather: 1.0, update: 0.5, check: 0.0, wait: 0.5 };
        let learnt = StageTimes { load: 1.0, springs: 2.0, gather: 3.0, update: 0.0, check: 0.0, wait: 0.5 };
        let x = learnt.excess_over(&reference);
        assert_eq!(x, StageTimes { load: 0.0, springs: 0.25, gather: 0.5, update: -0.125, check: 0.0, wait: 0.0 });
        assert!((x.total() - (learnt.total() / reference.total() - 1.0)).abs() < 1e-15);
    }
}
