//! Explicit (forward) Euler, for comparison: unconditionally unstable for an undamped spring.
//!
//! ```text
//! x(t+Δt) = x(t) + Δt v(t)
//! v(t+Δt) = v(t) + Δt f(x(t), v(t)) / m
//! ```

use super::Stepper;
use crate::error::Result;
use crate::system::System;
use glam::DVec3;

/// Explicit Euler. Owns one per-particle force buffer.
#[derive(Debug, Default, Clone)]
pub struct ExplicitEuler {
    force: Vec<DVec3>,
}

impl Stepper for ExplicitEuler {
    fn name(&self) -> &'static str {
        "msm-explicit"
    }

    fn prepare(&mut self, system: &System, dt: f64) -> Result<()> {
        super::check_dt(dt)?;
        self.force.resize(system.len(), DVec3::ZERO);
        Ok(())
    }

    fn step(&mut self, system: &mut System, dt: f64) {
        system.spring_forces_into(&mut self.force);
        let gravity = system.gravity;
        let ps = &mut system.particles;
        for p in 0..ps.position.len() {
            let w = ps.inv_mass[p];
            if w == 0.0 {
                continue;
            }
            let f = self.force[p] + ps.mass[p] * gravity + ps.external_force[p];
            ps.position[p] += dt * ps.velocity[p];
            ps.velocity[p] += dt * w * f;
        }
    }
}
