//! Wind and air: per-triangle aerodynamic drag and lift on a grid cloth.
//!
//! Every cell of a `[cloth]` grid is two triangles. For a triangle of vertices `x₀, x₁, x₂`
//! with unit normal `n`, area `A` and mean velocity relative to the air
//! `u = (v₀ + v₁ + v₂)/3 − w(t)`, the force, as in Newton's (and Warp's) `tri_drag` and
//! `tri_lift`, is
//!
//! ```text
//! f_drag = −k_drag · A · |n·u| · u
//! f_lift = −k_lift · A · (π/2 − acos(n·û)) · |u|² · n
//! ```
//!
//! (the lift term does not depend on which way `n` points: flipping `n` flips both factors).
//! It is shared equally by the three vertices.
//!
//! The wind `w(t)` is the scene's constant velocity plus, when `gust > 0`, a smooth seeded
//! noise: per axis a sum of [`GUST_TERMS`] sines of random phases and frequencies between
//! 0.5 and 2 times `gust_frequency`, scaled so that each axis has RMS `gust` m/s.
//!
//! # Operator splitting
//!
//! The aerodynamic force is applied before the stepper's step as a velocity kick,
//! `v ← v + Δt f/m`, from the state at the start of the step (Lie splitting: first order in
//! Δt, like the semi-implicit step itself). The stepper then runs unchanged, so every stepper,
//! learnt or not, gets the same air forces without code of its own.

use crate::system::{System, Topology};
use glam::DVec3;
use rand::SeedableRng;
use rand_distr::{Distribution, Uniform};

/// Sines in each axis of the gust noise.
pub const GUST_TERMS: usize = 4;

/// The scene's wind and air coefficients.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Air {
    /// Mean wind velocity, m/s.
    pub wind: DVec3,
    /// RMS gust speed per axis, m/s (zero: steady wind).
    pub gust: f64,
    /// Typical gust frequency, Hz.
    pub gust_frequency: f64,
    /// Seed of the gust noise.
    pub seed: u64,
    /// Drag coefficient `k_drag`, kg/m³.
    pub drag: f64,
    /// Lift coefficient `k_lift`, kg/m³.
    pub lift: f64,
}

/// The aerodynamic force stage of a grid cloth, with its buffers.
#[derive(Debug, Clone)]
pub(crate) struct AeroStage {
    air: Air,
    /// `(frequency Hz, phase rad)` per axis and term.
    terms: [[(f64, f64); GUST_TERMS]; 3],
    triangles: Vec<[u32; 3]>,
    force: Vec<DVec3>,
}

impl AeroStage {
    /// The stage for `system`; `None` unless it is a grid cloth.
    pub(crate) fn new(air: Air, system: &System) -> Option<Self> {
        let Topology::Grid { width, height } = system.topology else { return None };
        let mut triangles = Vec::with_capacity(2 * (width - 1) * (height - 1));
        for r in 0..height - 1 {
            for c in 0..width - 1 {
                let a = (r * width + c) as u32;
                let (b, d, e) = (a + 1, a + width as u32, a + width as u32 + 1);
                triangles.push([a, d, b]);
                triangles.push([b, d, e]);
            }
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(air.seed);
        let unit = Uniform::new(0.0, 1.0).expect("a valid range");
        let mut terms = [[(0.0, 0.0); GUST_TERMS]; 3];
        for axis in &mut terms {
            for t in axis.iter_mut() {
                let f = air.gust_frequency * (0.5 + 1.5 * unit.sample(&mut rng));
                *t = (f, std::f64::consts::TAU * unit.sample(&mut rng));
            }
        }
        Some(AeroStage { air, terms, triangles, force: vec![DVec3::ZERO; system.len()] })
    }

    /// The wind velocity at time `t`, m/s.
    pub(crate) fn wind_at(&self, t: f64) -> DVec3 {
        if self.air.gust == 0.0 {
            return self.air.wind;
        }
        // Each sine has RMS 1/√2; GUST_TERMS of them, RMS √(GUST_TERMS/2).
        let scale = self.air.gust / (GUST_TERMS as f64 / 2.0).sqrt();
        let axis = |k: usize| -> f64 {
            self.terms[k].iter().map(|(f, phase)| (std::f64::consts::TAU * f * t + phase).sin()).sum::<f64>() * scale
        };
        self.air.wind + DVec3::new(axis(0), axis(1), axis(2))
    }

    /// Adds `Δt f/m` of the air forces at time `t` to the free particles' velocities.
    pub(crate) fn kick(&mut self, system: &mut System, dt: f64, t: f64) {
        let wind = self.wind_at(t);
        self.force.fill(DVec3::ZERO);
        let ps = &mut system.particles;
        for tri in &self.triangles {
            let [a, b, c] = tri.map(|i| i as usize);
            let (xa, xb, xc) = (ps.position[a], ps.position[b], ps.position[c]);
            let cross = (xb - xa).cross(xc - xa);
            let twice_area = cross.length();
            let u = (ps.velocity[a] + ps.velocity[b] + ps.velocity[c]) / 3.0 - wind;
            let speed = u.length();
            if twice_area == 0.0 || speed == 0.0 {
                continue;
            }
            let (n, area) = (cross / twice_area, 0.5 * twice_area);
            let cos = n.dot(u) / speed;
            let drag = u * (-self.air.drag * area * n.dot(u).abs());
            let lift = n
                * (-self.air.lift * area * (std::f64::consts::FRAC_PI_2 - cos.clamp(-1.0, 1.0).acos()) * speed * speed);
            let share = (drag + lift) / 3.0;
            self.force[a] += share;
            self.force[b] += share;
            self.force[c] += share;
        }
        for p in 0..ps.len() {
            ps.velocity[p] += self.force[p] * (dt * ps.inv_mass[p]);
        }
    }
}
