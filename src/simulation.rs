//! Running a stepper over time, with divergence detection and trajectory recording.
//!
//! A [`Simulation`] owns a [`System`], a boxed [`Stepper`] and the step `dt`. After every step
//! its [`DivergenceGuard`] checks for NaN/infinity and for springs or speeds beyond bounds; a
//! failing step returns [`Error::Diverged`] naming the step and the particle, so stability
//! sweeps can inspect it as a value.

use crate::error::{Divergence, DivergenceReason, Error, Result};
use crate::stepper::Stepper;
use crate::system::System;
use crate::trajectory::Trajectory;

/// Bounds beyond which a run counts as diverged.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DivergenceGuard {
    /// Largest allowed `|x_i − x_j| / L` of any spring. Default 10.
    pub max_stretch_ratio: f64,
    /// Largest allowed particle speed, m/s. Default 1e4.
    pub max_speed: f64,
}

impl Default for DivergenceGuard {
    fn default() -> Self {
        DivergenceGuard { max_stretch_ratio: 10.0, max_speed: 1e4 }
    }
}

impl DivergenceGuard {
    /// Returns the first violation in `system`, if any. `step` is the number of completed steps
    /// before the checked one.
    #[must_use]
    pub fn check(&self, system: &System, step: u64) -> Option<Divergence> {
        let ps = &system.particles;
        let max_speed2 = self.max_speed * self.max_speed;
        for p in 0..ps.len() {
            let (x, v) = (ps.position[p], ps.velocity[p]);
            if !(x.is_finite() && v.is_finite()) {
                return Some(Divergence { step, particle: p, reason: DivergenceReason::NonFinite });
            }
            let speed2 = v.length_squared();
            if speed2 > max_speed2 {
                let reason = DivergenceReason::Speed { speed: speed2.sqrt(), limit: self.max_speed };
                return Some(Divergence { step, particle: p, reason });
            }
        }
        let sp = &system.springs;
        for s in 0..sp.len() {
            let (i, j) = (sp.i[s] as usize, sp.j[s] as usize);
            let ratio = ps.position[i].distance(ps.position[j]) / sp.rest_length[s];
            if ratio > self.max_stretch_ratio {
                let particle = if ps.is_pinned(i) { j } else { i };
                let reason = DivergenceReason::Stretch { spring: s, ratio, limit: self.max_stretch_ratio };
                return Some(Divergence { step, particle, reason });
            }
        }
        None
    }
}

/// A system, a stepper and a time step.
pub struct Simulation {
    /// The simulated system; read it between steps.
    pub system: System,
    stepper: Box<dyn Stepper>,
    dt: f64,
    steps: u64,
    /// The divergence bounds checked after every step.
    pub guard: DivergenceGuard,
}

impl Simulation {
    /// Prepares `stepper` for `system` at step `dt`.
    pub fn new(system: System, mut stepper: Box<dyn Stepper>, dt: f64) -> Result<Self> {
        stepper.prepare(&system, dt)?;
        Ok(Simulation { system, stepper, dt, steps: 0, guard: DivergenceGuard::default() })
    }

    /// The time step, s.
    #[must_use]
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Steps completed so far.
    #[must_use]
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Simulated time, s.
    #[must_use]
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.dt
    }

    /// The stepper's name.
    #[must_use]
    pub fn stepper_name(&self) -> &'static str {
        self.stepper.name()
    }

    /// One step, then the divergence check.
    pub fn step(&mut self) -> Result<()> {
        self.stepper.step(&mut self.system, self.dt);
        if let Some(d) = self.guard.check(&self.system, self.steps) {
            return Err(Error::Diverged(d));
        }
        self.steps += 1;
        Ok(())
    }

    /// `n` steps; stops at the first divergence.
    pub fn run(&mut self, n: u64) -> Result<()> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// Records frame 0, then `frames` frames of `substeps` steps each. `on_frame` is called
    /// after each recorded frame with its index (progress bars).
    pub fn record(&mut self, frames: usize, substeps: usize, mut on_frame: impl FnMut(usize)) -> Result<Trajectory> {
        let mut traj = Trajectory::new(self.system.topology, self.dt * substeps as f64);
        traj.push(&self.system.particles.position);
        for f in 1..=frames {
            self.run(substeps as u64)?;
            traj.push(&self.system.particles.position);
            on_frame(f);
        }
        Ok(traj)
    }
}
