//! Stiffness of a structure under any stepper: apply a constant force, find the steady state,
//! and read the stiffness off the elongation.
//!
//! | structure | load | stiffness |
//! |---|---|---|
//! | single spring (`spring1d`) | `F` on the free particle, along the spring | `k = F/e` |
//! | rope of `n` nodes | `F` on the free end, along the rope | `k = F(n−1)/Σ elongations` |
//! | cloth `W×H`, top row pinned | `F` on every particle of the lowest row, from the top row towards the bottom | `k = F(H−1)/δ` |
//!
//! `δ` is the displacement of the centre particle of the lowest row (the mean of the two centre
//! particles when `W` is even) along the load. For `W = 1` the cloth formula is the rope's.
//! Gravity is switched off during a measurement.
//!
//! The steady state is a fixed point of the stepper's one-step map `Φ(x, v)`: a state whose
//! per-step change of position and velocity is below a tolerance. Two ways to reach it:
//! * [`Settle::Run`] steps until the per-step change is below the tolerance;
//! * [`Settle::Newton`] (default) solves `Φ(s) − s = 0` with Newton's method on the black-box
//!   step (Jacobian by finite differences of one step), then verifies by stepping that the
//!   state stays put. Lightly damped structures need millions of steps to settle by running;
//!   Newton needs a few dozen steps per unknown. Either way the returned state is one the
//!   stepper itself keeps still.

use crate::error::{Error, Result};
use crate::simulation::DivergenceGuard;
use crate::stepper::Stepper;
use crate::system::{System, Topology};
use glam::DVec3;
use nalgebra::{DMatrix, DVector};

/// How to reach the steady state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Settle {
    /// Step until the per-step change is below the tolerance.
    Run,
    /// Newton's method on the one-step map, then a verification run.
    Newton,
}

/// Settings of a stiffness measurement.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StiffnessSettings {
    /// Load magnitudes F, N. Default: the paper's 5, 10, …, 50.
    pub forces: Vec<f64>,
    /// Steady-state tolerance on the per-step change of position (relative to the mean rest
    /// length) and of velocity (relative to mean rest length per second). Default 1e-11.
    pub tolerance: f64,
    /// Step limit of [`Settle::Run`]. Default 2 000 000.
    pub max_steps: u64,
    /// Method. Default [`Settle::Newton`].
    pub settle: Settle,
    /// Steps of the verification run after Newton. Default 200.
    pub verify_steps: u64,
}

impl Default for StiffnessSettings {
    fn default() -> Self {
        StiffnessSettings {
            forces: (1..=10).map(|i| 5.0 * i as f64).collect(),
            tolerance: 1e-11,
            max_steps: 2_000_000,
            settle: Settle::Newton,
            verify_steps: 200,
        }
    }
}

impl StiffnessSettings {
    /// Checks the settings.
    pub fn check(&self) -> Result<()> {
        if self.forces.is_empty() {
            return Err(Error::invalid("forces", "[]", "give at least one force"));
        }
        for (n, &f) in self.forces.iter().enumerate() {
            if !(f.is_finite() && f > 0.0) {
                return Err(Error::invalid(format!("forces[{n}]"), f, "must be a positive finite force"));
            }
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(Error::invalid("tolerance", self.tolerance, "must be positive"));
        }
        if self.max_steps == 0 {
            return Err(Error::invalid("max_steps", 0, "must be at least 1"));
        }
        Ok(())
    }
}

/// The stiffness measured at each force, with mean and (population) standard deviation.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StiffnessStats {
    /// Load magnitudes, N.
    pub forces: Vec<f64>,
    /// Measured stiffness at each load, N/m.
    pub stiffness: Vec<f64>,
    /// Mean of `stiffness`.
    pub mean: f64,
    /// Standard deviation of `stiffness` (population, as the paper's σ).
    pub std: f64,
}

/// Where the load goes and how the elongation is read.
#[derive(Debug, Clone, PartialEq)]
pub struct Probe {
    /// Loaded particles.
    pub loaded: Vec<usize>,
    /// Unit direction of the load.
    pub direction: DVec3,
    /// What the elongation is.
    pub kind: ProbeKind,
}

/// How elongation turns into stiffness.
#[derive(Debug, Clone, PartialEq)]
pub enum ProbeKind {
    /// `k = F (n − 1) / Σ_s (|d_s| − L_s)` over a chain of `n` nodes.
    Chain { nodes: usize },
    /// `k = F (H − 1) / δ`, with `δ` the mean displacement of `centre` along the load.
    Grid { height: usize, centre: Vec<usize>, rest: Vec<DVec3> },
}

impl Probe {
    /// The probe for a system's topology: ropes (and `spring1d`) and grids.
    pub fn for_system(system: &System) -> Result<Probe> {
        let x = &system.particles.position;
        match system.topology {
            Topology::Line { nodes } => {
                let last = nodes - 1;
                let direction = (x[last] - x[0]).normalize();
                if !direction.is_finite() {
                    return Err(Error::invalid("topology", "line", "the end nodes coincide"));
                }
                Ok(Probe { loaded: vec![last], direction, kind: ProbeKind::Chain { nodes } })
            }
            Topology::Grid { width, height } => {
                let bottom = (height - 1) * width;
                let centre: Vec<usize> = if width % 2 == 1 {
                    vec![bottom + width / 2]
                } else {
                    vec![bottom + width / 2 - 1, bottom + width / 2]
                };
                let top_centre = (x[(width - 1) / 2] + x[width / 2]) / 2.0;
                let bottom_centre = centre.iter().map(|&p| x[p]).sum::<DVec3>() / centre.len() as f64;
                let direction = (bottom_centre - top_centre).normalize();
                if !direction.is_finite() {
                    return Err(Error::invalid("topology", "grid", "the top and bottom rows coincide"));
                }
                let rest = centre.iter().map(|&p| x[p]).collect();
                Ok(Probe {
                    loaded: (bottom..bottom + width).collect(),
                    direction,
                    kind: ProbeKind::Grid { height, centre, rest },
                })
            }
            Topology::Points => Err(Error::invalid(
                "topology",
                "points",
                "stiffness is measured on a rope (line) or a cloth grid; this scene has neither",
            )),
        }
    }

    /// Stiffness implied by the current state of `system` under load `force`.
    #[must_use]
    pub fn stiffness(&self, system: &System, force: f64) -> f64 {
        match &self.kind {
            ProbeKind::Chain { nodes } => {
                let sp = &system.springs;
                let x = &system.particles.position;
                let total: f64 =
                    (0..sp.len()).map(|s| x[sp.i[s] as usize].distance(x[sp.j[s] as usize]) - sp.rest_length[s]).sum();
                force * (*nodes as f64 - 1.0) / total
            }
            ProbeKind::Grid { height, centre, rest } => {
                let x = &system.particles.position;
                let delta = centre.iter().zip(rest).map(|(&p, r)| (x[p] - *r).dot(self.direction)).sum::<f64>()
                    / centre.len() as f64;
                force * (*height as f64 - 1.0) / delta
            }
        }
    }
}

/// Measures the stiffness of `system` (in its initial, unloaded state) under `stepper` at one
/// load `force`. Returns [`Error::NotSettled`] if no steady state is reached.
pub fn measure_at(
    system: &System,
    stepper: &mut dyn Stepper,
    dt: f64,
    force: f64,
    settings: &StiffnessSettings,
) -> Result<f64> {
    settings.check()?;
    let probe = Probe::for_system(system)?;
    let mut sys = system.clone();
    sys.gravity = DVec3::ZERO;
    sys.particles.external_force.fill(DVec3::ZERO);
    for &p in &probe.loaded {
        sys.particles.external_force[p] = force * probe.direction;
    }
    sys.particles.velocity.fill(DVec3::ZERO);
    stepper.prepare(&sys, dt)?;
    let scale = sys.springs.rest_length.iter().sum::<f64>() / sys.springs.len().max(1) as f64;
    let tol_x = settings.tolerance * scale;
    let tol_v = settings.tolerance * scale;
    match settings.settle {
        Settle::Run => settle_by_running(&mut sys, stepper, dt, settings.max_steps, tol_x, tol_v)?,
        Settle::Newton => {
            settle_by_newton(&mut sys, stepper, dt, tol_x.min(tol_v))?;
            settle_by_running(&mut sys, stepper, dt, settings.verify_steps, tol_x, tol_v).map_err(|e| match e {
                Error::NotSettled { change, tolerance, .. } => {
                    Error::NotSettled { steps: settings.verify_steps, change, tolerance }
                }
                other => other,
            })?;
        }
    }
    let k = probe.stiffness(&sys, force);
    if !k.is_finite() {
        return Err(Error::invalid(
            "stiffness",
            k,
            format!("at F = {force} N the steady state gives no finite stiffness"),
        ));
    }
    Ok(k)
}

/// Measures the stiffness at every load of `settings`.
pub fn measure(
    system: &System,
    stepper: &mut dyn Stepper,
    dt: f64,
    settings: &StiffnessSettings,
) -> Result<StiffnessStats> {
    settings.check()?;
    let stiffness =
        settings.forces.iter().map(|&f| measure_at(system, stepper, dt, f, settings)).collect::<Result<Vec<_>>>()?;
    let (mean, std) = mean_std(&stiffness);
    Ok(StiffnessStats { forces: settings.forces.clone(), stiffness, mean, std })
}

/// Mean and population standard deviation.
#[must_use]
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Largest per-step change of position and velocity over free particles.
/// Infinite where the change is NaN: `f64::max` drops a NaN, which would make a state that
/// went NaN read as settled.
fn step_change(before_x: &[DVec3], before_v: &[DVec3], sys: &System) -> (f64, f64) {
    let ps = &sys.particles;
    let mut dx = 0.0_f64;
    let mut dv = 0.0_f64;
    let nan_max = |a: f64, b: f64| if b.is_nan() { f64::INFINITY } else { a.max(b) };
    for p in 0..ps.len() {
        dx = nan_max(dx, ps.position[p].distance(before_x[p]));
        dv = nan_max(dv, ps.velocity[p].distance(before_v[p]));
    }
    (dx, dv)
}

fn check_finite(sys: &System, step: u64) -> Result<()> {
    let ps = &sys.particles;
    for p in 0..ps.len() {
        if !(ps.position[p].is_finite() && ps.velocity[p].is_finite()) {
            return Err(Error::Diverged(crate::Divergence {
                step,
                particle: p,
                reason: crate::DivergenceReason::NonFinite,
            }));
        }
    }
    Ok(())
}

fn settle_by_running(
    sys: &mut System,
    stepper: &mut dyn Stepper,
    dt: f64,
    max_steps: u64,
    tol_x: f64,
    tol_v: f64,
) -> Result<()> {
    let mut bx = sys.particles.position.clone();
    let mut bv = sys.particles.velocity.clone();
    let mut change = f64::INFINITY;
    for step in 0..max_steps {
        bx.copy_from_slice(&sys.particles.position);
        bv.copy_from_slice(&sys.particles.velocity);
        stepper.step(sys, dt);
        // The checks of `simulate`'s guard (non-finite values, speed, stretch): a stiffness is
        // never read off a state that diverged.
        if let Some(d) = DivergenceGuard::default().check(sys, step) {
            return Err(Error::Diverged(d));
        }
        let (dx, dv) = step_change(&bx, &bv, sys);
        change = (dx / tol_x).max(dv / tol_v);
        if change <= 1.0 {
            return Ok(());
        }
    }
    Err(Error::NotSettled { steps: max_steps, change: change * tol_x, tolerance: tol_x })
}

/// Free particles' `(x, v)` as one vector.
fn gather_state(sys: &System, free: &[usize], out: &mut DVector<f64>) {
    for (k, &p) in free.iter().enumerate() {
        let (x, v) = (sys.particles.position[p], sys.particles.velocity[p]);
        for a in 0..3 {
            out[6 * k + a] = x[a];
            out[6 * k + 3 + a] = v[a];
        }
    }
}

fn scatter_state(sys: &mut System, free: &[usize], s: &DVector<f64>) {
    for (k, &p) in free.iter().enumerate() {
        sys.particles.position[p] = DVec3::new(s[6 * k], s[6 * k + 1], s[6 * k + 2]);
        sys.particles.velocity[p] = DVec3::new(s[6 * k + 3], s[6 * k + 4], s[6 * k + 5]);
    }
}

/// Largest system Newton solves (free particles); larger ones must use [`Settle::Run`].
pub const NEWTON_MAX_PARTICLES: usize = 200;

/// Checks that `settle` can measure `system`: [`Settle::Newton`] solves at most
/// [`NEWTON_MAX_PARTICLES`] free particles.
pub fn check_settle(system: &System, settle: Settle) -> Result<()> {
    let free = (0..system.len()).filter(|&p| !system.particles.is_pinned(p)).count();
    if settle == Settle::Newton && free > NEWTON_MAX_PARTICLES {
        return Err(Error::invalid(
            "settle",
            "newton",
            format!(
                "the structure has {free} free particles and Newton's method settles at most \
                 {NEWTON_MAX_PARTICLES}; use settle = \"run\""
            ),
        ));
    }
    Ok(())
}

fn settle_by_newton(sys: &mut System, stepper: &mut dyn Stepper, dt: f64, tol: f64) -> Result<()> {
    check_settle(sys, Settle::Newton)?;
    let free: Vec<usize> = (0..sys.len()).filter(|&p| !sys.particles.is_pinned(p)).collect();
    let n = 6 * free.len();
    let mut s = DVector::zeros(n);
    let mut phi = DVector::zeros(n);
    let mut work = sys.clone();
    let mut map = |state: &DVector<f64>, out: &mut DVector<f64>| -> Result<()> {
        scatter_state(&mut work, &free, state);
        stepper.step(&mut work, dt);
        check_finite(&work, 0)?;
        gather_state(&work, &free, out);
        Ok(())
    };
    gather_state(sys, &free, &mut s);
    let scale = sys.springs.rest_length.iter().sum::<f64>() / sys.springs.len().max(1) as f64;
    let h = 1e-6 * scale;
    let mut jac = DMatrix::zeros(n, n);
    let mut probe = DVector::zeros(n);
    let mut residual = f64::INFINITY;
    for _ in 0..30 {
        map(&s, &mut phi)?;
        let r = &phi - &s;
        residual = r.amax();
        if residual <= tol {
            scatter_state(sys, &free, &s);
            return Ok(());
        }
        // Jacobian of Φ(s) − s by forward differences.
        for col in 0..n {
            let mut sp = s.clone();
            sp[col] += h;
            map(&sp, &mut probe)?;
            for row in 0..n {
                jac[(row, col)] = (probe[row] - phi[row]) / h - if row == col { 1.0 } else { 0.0 };
            }
        }
        let Some(delta) = jac.clone().lu().solve(&(-r)) else {
            return Err(Error::invalid(
                "settle",
                "newton",
                format!(
                    "Newton's method found no steady state: the Jacobian of the step map is singular (residual \
                     {residual:.3e}, tolerance {tol:.1e}), so the load has no unique steady state; use settle = \"run\""
                ),
            ));
        };
        s += delta;
    }
    Err(Error::invalid(
        "settle",
        "newton",
        format!(
            "Newton's method found no steady state in 30 iterations (residual {residual:.3e}, tolerance {tol:.1e}); \
             use settle = \"run\""
        ),
    ))
}
