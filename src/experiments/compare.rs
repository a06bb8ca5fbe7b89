//! Side-by-side rollouts of two steppers on one scene, and the metrics that compare them.
//!
//! The rollout position RMSE at step `n` is `sqrt(mean_p |x_p^a(n) − x_p^b(n)|²)` over all
//! particles, the metric MeshGraphNets and GNS report for learnt simulators.

use crate::error::{Error, Result};
use crate::simulation::Simulation;
use crate::stepper::Stepper;
use crate::system::{Energy, System};
use crate::trajectory::Trajectory;
use glam::DVec3;

/// Steps at which the rollout RMSE is reported.
pub const RMSE_STEPS: [u64; 4] = [1, 10, 100, 1000];

/// The comparison of a run `b` against a reference run `a`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Comparison {
    /// Name of stepper `a` (the reference).
    pub reference: String,
    /// Name of stepper `b`.
    pub candidate: String,
    /// Steps run.
    pub steps: u64,
    /// `(step, rmse)` at each of [`RMSE_STEPS`] within `steps`, m.
    pub rollout_rmse: Vec<(u64, f64)>,
    /// Largest particle distance between the runs at any step, m.
    pub max_deviation: f64,
    /// Step of `max_deviation`.
    pub max_deviation_step: u64,
    /// Energies of the reference at the end.
    pub reference_energy: Energy,
    /// Energies of the candidate at the end.
    pub candidate_energy: Energy,
    /// Position RMSE of the final frame, m.
    pub final_rmse: f64,
    /// Largest particle distance in the final frame, m.
    pub final_max_distance: f64,
}

/// Position RMSE between two states.
#[must_use]
pub fn rmse(a: &[DVec3], b: &[DVec3]) -> f64 {
    let sum: f64 = a.iter().zip(b).map(|(x, y)| x.distance_squared(*y)).sum();
    (sum / a.len().max(1) as f64).sqrt()
}

/// Largest per-particle distance between two states.
#[must_use]
pub fn max_distance(a: &[DVec3], b: &[DVec3]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x.distance(*y)).fold(0.0, f64::max)
}

/// One of the two runs of a comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Run {
    /// The run of the reference stepper (`a`).
    Reference,
    /// The run of the candidate stepper (`b`).
    Candidate,
}

/// The error of one run of [`compare_runs`]: which run, its stepper, and the error (an
/// [`Error::Diverged`] names the step and the particle).
#[derive(Debug)]
pub struct RunError {
    /// The run that failed.
    pub run: Run,
    /// Name of that run's stepper.
    pub stepper: &'static str,
    /// What failed.
    pub error: Error,
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let run = match self.run {
            Run::Reference => "reference",
            Run::Candidate => "candidate",
        };
        write!(f, "{run} run ({}): {}", self.stepper, self.error)
    }
}

impl std::error::Error for RunError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.error)
    }
}

/// Runs `reference` and `candidate` on copies of `system` for `frames` frames of `substeps`
/// steps, and returns the comparison with both trajectories. [`compare_runs`] also says which
/// run failed.
pub fn compare(
    system: &System,
    reference: Box<dyn Stepper>,
    candidate: Box<dyn Stepper>,
    dt: f64,
    frames: usize,
    substeps: usize,
    on_frame: impl FnMut(usize),
) -> Result<(Comparison, Trajectory, Trajectory)> {
    compare_runs(system, reference, candidate, dt, frames, substeps, on_frame).map_err(|e| e.error)
}

/// [`compare`], with an error that names the run (reference or candidate) it comes from.
/// Each step runs the reference first: when both would diverge at the same step, the
/// reference is the one named.
pub fn compare_runs(
    system: &System,
    reference: Box<dyn Stepper>,
    candidate: Box<dyn Stepper>,
    dt: f64,
    frames: usize,
    substeps: usize,
    on_frame: impl FnMut(usize),
) -> std::result::Result<(Comparison, Trajectory, Trajectory), RunError> {
    compare_recorded(system, (reference, candidate), dt, (frames, substeps), true, on_frame)
}

/// [`compare_runs`], keeping every frame of both runs in their trajectories when `record`, and
/// only frame 0 otherwise: the comparison is computed as the runs go, so a comparison without
/// exports takes memory for two states whatever its length.
pub fn compare_recorded(
    system: &System,
    (reference, candidate): (Box<dyn Stepper>, Box<dyn Stepper>),
    dt: f64,
    (frames, substeps): (usize, usize),
    record: bool,
    mut on_frame: impl FnMut(usize),
) -> std::result::Result<(Comparison, Trajectory, Trajectory), RunError> {
    let (name_a, name_b) = (reference.name(), candidate.name());
    let fail_a = |error| RunError { run: Run::Reference, stepper: name_a, error };
    let fail_b = |error| RunError { run: Run::Candidate, stepper: name_b, error };
    let mut a = Simulation::new(system.clone(), reference, dt).map_err(fail_a)?;
    let mut b = Simulation::new(system.clone(), candidate, dt).map_err(fail_b)?;
    let frame_dt = dt * substeps as f64;
    let mut ta = Trajectory::new(system.topology, frame_dt);
    let mut tb = Trajectory::new(system.topology, frame_dt);
    ta.push(&a.system.particles.position);
    tb.push(&b.system.particles.position);
    let mut rollout_rmse = Vec::new();
    let (mut max_deviation, mut max_deviation_step) = (0.0, 0);
    for f in 1..=frames {
        for _ in 0..substeps {
            a.step().map_err(fail_a)?;
            b.step().map_err(fail_b)?;
            let (xa, xb) = (&a.system.particles.position, &b.system.particles.position);
            let step = a.steps();
            if RMSE_STEPS.contains(&step) {
                rollout_rmse.push((step, rmse(xa, xb)));
            }
            let d = max_distance(xa, xb);
            if d > max_deviation {
                (max_deviation, max_deviation_step) = (d, step);
            }
        }
        if record {
            ta.push(&a.system.particles.position);
            tb.push(&b.system.particles.position);
        }
        on_frame(f);
    }
    let (xa, xb) = (&a.system.particles.position, &b.system.particles.position);
    let comparison = Comparison {
        reference: a.stepper_name().into(),
        candidate: b.stepper_name().into(),
        steps: a.steps(),
        rollout_rmse,
        max_deviation,
        max_deviation_step,
        reference_energy: a.system.energy(),
        candidate_energy: b.system.energy(),
        final_rmse: rmse(xa, xb),
        final_max_distance: max_distance(xa, xb),
    };
    Ok((comparison, ta, tb))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stepper::Integrator;

    /// Without recording, the comparison is the same and the trajectories hold frame 0 only.
    #[test]
    fn a_comparison_without_recording_is_the_same_and_keeps_one_frame() {
        let spec = crate::scene::load("paper-cloth-5").unwrap();
        let system = spec.build().unwrap();
        let run = |record| {
            let steppers = (Integrator::SEMI_IMPLICIT_EULER.stepper(), Integrator::EXPLICIT_EULER.stepper());
            compare_recorded(&system, steppers, spec.dt, (30, spec.substeps), record, |_| {}).unwrap()
        };
        let (kept, ta, tb) = run(true);
        let (streamed, sa, sb) = run(false);
        assert_eq!(kept, streamed);
        assert_eq!((ta.frames(), tb.frames()), (31, 31));
        assert_eq!((sa.frames(), sb.frames()), (1, 1));
    }
}
