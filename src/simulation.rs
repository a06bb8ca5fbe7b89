//! Running a stepper over time, with divergence detection and trajectory recording.
//!
//! A [`Simulation`] owns a [`System`], a boxed [`Stepper`] and the step `dt`. After every step
//! its [`DivergenceGuard`] checks the new state; a failing step returns [`Error::Diverged`]
//! naming the step and the particle, so stability sweeps can inspect it as a value.
//!
//! # The divergence guard
//!
//! After each step, in this order, the first violation found is reported:
//!
//! 1. **non-finite**: a position or velocity is NaN or infinite (this also catches two
//!    connected particles that came to coincide, whose spring direction is NaN);
//! 2. **speed**: a particle moves faster than [`DivergenceGuard::max_speed`];
//! 3. **stretch**: a spring is longer than [`DivergenceGuard::max_stretch_ratio`] times its
//!    rest length; the particle named is the spring's first free end;
//! 4. **energy** (off by default): the total energy `E = kinetic + elastic + external` rose
//!    more than [`DivergenceGuard::max_energy_gain`] above its value before the first step.
//!    A passive mass-spring system never gains energy (springs and damping are conservative or
//!    dissipative, pins are fixed), so a gain is a numerical artefact; a stable semi-implicit
//!    Euler run only oscillates about `E(0)` by `O(Δt)`.
//!
//! Cost: checks 1–2 are one pass over the particles; check 3 one pass over the springs with no
//! square root (`|d|² > (ratio·L)²`); check 4, when enabled, one energy evaluation. All are
//! O(particles + springs) and allocate nothing.
//!
//! # Running many steps
//!
//! [`Simulation::run`] (and the frame loops built on it) hands all its steps to the stepper
//! at once, through [`Stepper::steps_within`] with the guard's first three checks as
//! [`StateBounds`]: the stepper checks every new state as it goes, on its own threads (the
//! grid stencil checks each block's rows as it loads them), and stops at the first state
//! that breaks them. The guard then names the violation of that state. The result, the count
//! and the bits are those of calling [`Simulation::step`] once per step, which checks with
//! [`DivergenceGuard::check`] after each (`tests/guarded_steps.rs`); only the energy bound
//! makes `run` step one step at a time.
//!
//! # Contact
//!
//! With a [`ContactStage`] ([`Simulation::set_contact`]) every step is the stage's part
//! before it (air forces), the stepper's step, and the stage's part after it (self-collision
//! and colliders), then the guard's check: `run` steps one step at a time, so that every
//! stepper, on every strategy, gets the contact stage after each of its steps.

use crate::contact::ContactStage;
use crate::error::{Divergence, DivergenceReason, Error, Result};
use crate::stepper::{StateBounds, Stepper};
use crate::system::System;
use crate::trajectory::Trajectory;

/// Bounds beyond which a run counts as diverged. See the [module docs](self).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DivergenceGuard {
    /// Largest allowed `|x_i − x_j| / L` of any spring, dimensionless. Default 10.
    pub max_stretch_ratio: f64,
    /// Largest allowed particle speed, m/s. Default 1e4.
    pub max_speed: f64,
    /// Largest allowed rise of the total energy above its value before the first step, J.
    /// Default `None` (not checked).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_energy_gain: Option<f64>,
}

impl Default for DivergenceGuard {
    fn default() -> Self {
        DivergenceGuard { max_stretch_ratio: 10.0, max_speed: 1e4, max_energy_gain: None }
    }
}

impl DivergenceGuard {
    /// Checks that every bound is a positive number (infinity turns a bound off).
    pub fn validate(&self) -> Result<()> {
        let positive = |field: &str, v: f64| {
            if v > 0.0 {
                Ok(())
            } else {
                Err(Error::invalid(field, v, "must be a positive number (inf disables the check)"))
            }
        };
        positive("guard.max_stretch_ratio", self.max_stretch_ratio)?;
        positive("guard.max_speed", self.max_speed)?;
        if let Some(g) = self.max_energy_gain {
            positive("guard.max_energy_gain", g)?;
        }
        Ok(())
    }

    /// The speed and stretch bounds (with the non-finite check), as steppers check them.
    #[must_use]
    pub fn state_bounds(&self) -> StateBounds {
        StateBounds { max_speed: self.max_speed, max_stretch_ratio: self.max_stretch_ratio }
    }

    /// Returns the first non-finite value, speed or stretch violation in `system`, if any.
    /// `step` is the number of completed steps before the checked one. The energy bound needs
    /// the starting energy: see [`DivergenceGuard::check_energy`].
    ///
    /// The violation reported is the one of the lowest particle index, then of the lowest
    /// spring index. It finds one exactly when [`StateBounds::holds`] is false (the same
    /// predicates).
    #[must_use]
    pub fn check(&self, system: &System, step: u64) -> Option<Divergence> {
        let ps = &system.particles;
        let bounds = self.state_bounds();
        let max_speed2 = bounds.max_speed_squared();
        let bad_particle = |p: usize| !StateBounds::particle_within(ps.position[p], ps.velocity[p], max_speed2);
        if let Some(p) = first(ps.len(), bad_particle) {
            let v = ps.velocity[p];
            let reason = if !(ps.position[p].is_finite() && v.is_finite()) {
                DivergenceReason::NonFinite
            } else {
                DivergenceReason::Speed { speed: v.length(), limit: self.max_speed }
            };
            return Some(Divergence { step, particle: p, reason });
        }
        if !bounds.checks_stretch() {
            // No finite length exceeds it, and every position is finite here.
            return None;
        }
        let (sp, ratio2) = (&system.springs, bounds.max_stretch_squared());
        let too_long = |s: usize| {
            let (xi, xj) = (ps.position[sp.i[s] as usize], ps.position[sp.j[s] as usize]);
            StateBounds::spring_too_long(xi, xj, sp.rest_length[s], ratio2)
        };
        let s = first(sp.len(), too_long)?;
        let (i, j) = (sp.i[s] as usize, sp.j[s] as usize);
        let particle = if ps.is_pinned(i) { j } else { i };
        let ratio = ps.position[i].distance(ps.position[j]) / sp.rest_length[s];
        let reason = DivergenceReason::Stretch { spring: s, ratio, limit: self.max_stretch_ratio };
        Some(Divergence { step, particle, reason })
    }

    /// Checks the energy bound against `initial_energy`, the total energy before the first
    /// step, J. Returns `None` when the bound is off.
    #[must_use]
    pub fn check_energy(&self, system: &System, step: u64, initial_energy: f64) -> Option<Divergence> {
        let limit = self.max_energy_gain?;
        let gain = system.energy().total() - initial_energy;
        if gain.is_nan() || gain > limit {
            let ps = &system.particles;
            let ke = |p: usize| if ps.is_pinned(p) { 0.0 } else { ps.mass[p] * ps.velocity[p].length_squared() };
            let particle = (0..ps.len()).max_by(|&a, &b| ke(a).total_cmp(&ke(b))).unwrap_or(0);
            return Some(Divergence { step, particle, reason: DivergenceReason::Energy { gain, limit } });
        }
        None
    }
}

/// The lowest index in `0..n` for which `bad` holds.
///
/// Sequential on purpose: on this 2-core machine a rayon `find_first` over the particles and
/// springs of a 128² cloth was three times slower than this loop.
fn first(n: usize, bad: impl Fn(usize) -> bool) -> Option<usize> {
    (0..n).find(|&k| bad(k))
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
    /// Total energy before the first step (for the energy bound), J.
    initial_energy: Option<f64>,
    /// Colliders, self-collision and air, around every step.
    contact: Option<ContactStage>,
}

impl Simulation {
    /// Prepares `stepper` for `system` at step `dt`.
    pub fn new(system: System, mut stepper: Box<dyn Stepper>, dt: f64) -> Result<Self> {
        stepper.prepare(&system, dt)?;
        Ok(Simulation {
            system,
            stepper,
            dt,
            steps: 0,
            guard: DivergenceGuard::default(),
            initial_energy: None,
            contact: None,
        })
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

    /// The stepper, to read what it reports ([`Stepper::as_profiled`]). Stepping it directly
    /// bypasses the step count and the divergence guard.
    pub fn stepper_mut(&mut self) -> &mut dyn Stepper {
        self.stepper.as_mut()
    }

    /// Runs `stage` around every later step, sized for this system (see the module docs).
    pub fn set_contact(&mut self, mut stage: ContactStage) -> Result<()> {
        stage.prepare(&self.system)?;
        self.contact = Some(stage);
        Ok(())
    }

    /// The contact stage, if any: its colliders and what the last steps resolved.
    #[must_use]
    pub fn contact(&self) -> Option<&ContactStage> {
        self.contact.as_ref()
    }

    /// The contact stage, to turn its timing on ([`ContactStage::time_stages`]).
    pub fn contact_mut(&mut self) -> Option<&mut ContactStage> {
        self.contact.as_mut()
    }

    /// One step, then the divergence check. A diverged step is not counted in
    /// [`Simulation::steps`]; the system is left in the state that failed the check.
    pub fn step(&mut self) -> Result<()> {
        if self.guard.max_energy_gain.is_some() && self.initial_energy.is_none() {
            self.initial_energy = Some(self.system.energy().total());
        }
        match &mut self.contact {
            None => self.stepper.step(&mut self.system, self.dt),
            Some(stage) => {
                let t = self.steps as f64 * self.dt;
                stage.before_step(&mut self.system, self.dt, t);
                self.stepper.step(&mut self.system, self.dt);
                stage.after_step(&mut self.system, self.dt, (self.steps + 1) as f64 * self.dt);
            }
        }
        if let Some(d) = self.guard.check(&self.system, self.steps) {
            return Err(Error::Diverged(d));
        }
        if let Some(e0) = self.initial_energy {
            if let Some(d) = self.guard.check_energy(&self.system, self.steps, e0) {
                return Err(Error::Diverged(d));
            }
        }
        self.steps += 1;
        Ok(())
    }

    /// `n` steps; stops at the first divergence, as `n` calls of [`Simulation::step`] do
    /// (the same bits, the same error, the same count).
    ///
    /// Without the energy bound the stepper runs all `n` steps in one call
    /// ([`Stepper::steps_within`]), checking each state against the guard's bounds as it
    /// goes, so a stepper on several threads keeps them for the whole run; the guard then
    /// names the violation of the state that broke them. With the energy bound or a contact
    /// stage, step by step; the contact stage's window ([`ContactStage::window`]) then covers
    /// these `n` steps.
    pub fn run(&mut self, n: u64) -> Result<()> {
        if let Some(stage) = &mut self.contact {
            stage.reset_window();
        }
        if self.guard.max_energy_gain.is_some() || self.contact.is_some() {
            for _ in 0..n {
                self.step()?;
            }
            return Ok(());
        }
        let bounds = self.guard.state_bounds();
        // Chunks that fit a `usize` on any target.
        let mut left = n;
        while left > 0 {
            let chunk = left.min(u32::MAX as u64);
            let broken = self.stepper.steps_within(&mut self.system, self.dt, chunk as usize, Some(&bounds));
            if let Some(k) = broken {
                self.steps += k as u64;
                let divergence = self.guard.check(&self.system, self.steps);
                return Err(Error::Diverged(divergence.expect("a state out of the bounds is one the guard rejects")));
            }
            self.steps += chunk;
            left -= chunk;
        }
        Ok(())
    }

    /// Runs `frames` frames of `substeps` steps each without recording. `on_frame` is called
    /// after each frame with its index.
    pub fn run_frames(&mut self, frames: usize, substeps: usize, mut on_frame: impl FnMut(usize)) -> Result<()> {
        for f in 1..=frames {
            self.run(substeps as u64)?;
            on_frame(f);
        }
        Ok(())
    }

    /// Records frame 0, then `frames` frames of `substeps` steps each. `on_frame` is called
    /// after each recorded frame with its index (progress bars).
    pub fn record(&mut self, frames: usize, substeps: usize, mut on_frame: impl FnMut(usize)) -> Result<Trajectory> {
        let mut traj = Trajectory::new(self.system.topology, self.dt * substeps as f64);
        // A hint only: a trajectory too large to reserve fails later, in `push`, if at all.
        let _ = traj.positions.try_reserve(frames.saturating_add(1).saturating_mul(self.system.len()));
        traj.push(&self.system.particles.position);
        for f in 1..=frames {
            self.run(substeps as u64)?;
            traj.push(&self.system.particles.position);
            on_frame(f);
        }
        Ok(traj)
    }
}
