//! Semi-implicit (symplectic) Euler, the paper's reference integrator.
//!
//! ```text
//! v(t+Δt) = v(t) + Δt f(x(t), v(t)) / m
//! x(t+Δt) = x(t) + Δt v(t+Δt)
//! ```
//!
//! For one 1D spring of mass m this is the paper's eqs. 1–2. Stages of a step:
//! 1. spring forces gathered per particle over the adjacency (fixed order, thread-independent);
//! 2. velocity kick with spring and external forces, skipping pinned particles;
//! 3. position drift with the new velocity.

use super::Stepper;
use crate::error::Result;
use crate::system::System;
use glam::DVec3;

/// Semi-implicit Euler. Owns one per-particle force buffer.
#[derive(Debug, Default, Clone)]
pub struct SemiImplicitEuler {
    force: Vec<DVec3>,
}

impl Stepper for SemiImplicitEuler {
    fn name(&self) -> &'static str {
        "msm-semi-implicit"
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
            ps.velocity[p] += dt * w * f;
            ps.position[p] += dt * ps.velocity[p];
        }
    }
}
