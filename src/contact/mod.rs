//! Contact: cloth against rigid colliders (with Coulomb friction), against itself, and in
//! wind.
//!
//! A [`ContactStage`] runs around every step of any stepper, from [`crate::Simulation`]:
//!
//! 1. **before the step**, the air forces of [`aero`] (drag and lift per triangle, in the
//!    scene's wind) are added to the velocities as `Δt f/m` (operator splitting);
//! 2. the stepper takes its step as it would without contact;
//! 3. **after the step**, particles too close to each other are pushed apart
//!    ([`self_collision`]), then every particle closer than `thickness` to a collider is
//!    projected out and its velocity corrected (below).
//!
//! # Why a projection after the step
//!
//! The contact stage has to work with every stepper, including the learnt ones, whose step is
//! a predictor with no force interface to add a penalty or a constraint to, and implicit
//! Euler, whose solve would need its system changed. A projection after the step needs
//! nothing from the step: it only reads and corrects the state the step produced. It also
//! gives the guarantee a penalty cannot give: a particle never ends a step inside a collider
//! or closer than `thickness`, whatever the stiffness and the step. The cost is that contact
//! is resolved at the end of the step (first order in Δt, like the semi-implicit step).
//!
//! # The projection and the friction
//!
//! For a particle at `x` with velocity `v` after the step, and a collider at its pose at the
//! end of the step with signed distance `d(x)` (negative inside) and outward normal `n`: if
//! `d < thickness`,
//!
//! * `x ← x + (thickness − d) n` (onto the shell at `thickness` from the surface);
//! * relative to the collider's material velocity `v_c = v_lin + ω × (x − c)`, the normal
//!   velocity into the collider `v_n = (v − v_c)·n < 0` is removed: `Δv_n = −min(v_n, 0)`;
//! * Coulomb friction on the tangential relative velocity `v_t`: if `|v_t| ≤ μ_s Δv_n` the
//!   particle sticks (`v_t ← 0`), else `v_t ← v_t (1 − μ_d Δv_n/|v_t|)`. `Δv_n` is the normal
//!   impulse per unit mass of this step, so this is the friction bound `|J_t| ≤ μ J_n`;
//! * the position is moved by `−Δt (v_t,old − v_t,new)` along the surface, so that the step's
//!   displacement along the surface is `Δt v_t,new`, as a semi-implicit step with the friction
//!   force would give. A particle at rest on a plane inclined at θ then receives, per step,
//!   `Δv_n = g cos θ Δt`, and either sticks (`μ_s ≥ tan θ`) or slides with acceleration
//!   `g (sin θ − μ_d cos θ)` exactly.
//!
//! A particle touching several colliders is projected out of each in turn, then the
//! projections are repeated (positions only) until it is clear of all or after
//! [`COLLIDER_PASSES`] passes. A sticking particle takes the velocity of the collider's
//! surface, so moving colliders carry the particles they touch. Pinned particles are left
//! alone.
//!
//! Every particle's correction reads only its own state and the colliders, in collider order,
//! and the self-collision pass is serial: the results are the same bits on any number of
//! threads. All buffers are sized by [`ContactStage::prepare`]: a step allocates nothing.

pub mod aero;
pub mod collider;
pub mod obj;
pub mod self_collision;

pub use aero::Air;
pub use collider::{Collider, ColliderGeometry};

use crate::error::{Error, Result};
use crate::system::System;
use collider::PlacedCollider;
use glam::DVec3;
use std::time::{Duration, Instant};

/// Most position-only passes over the colliders after the first, for a particle that touches
/// several.
pub const COLLIDER_PASSES: usize = 4;

/// The scene's contact settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactSettings {
    /// Distance particles keep from colliders and from each other, m.
    pub thickness: f64,
    /// Dynamic Coulomb coefficient.
    pub friction: f64,
    /// Static Coulomb coefficient.
    pub static_friction: f64,
    /// Whether particles of the cloth keep `thickness` from each other.
    pub self_collision: bool,
}

/// Contacts resolved over some steps: their number and the deepest penetration of the
/// `thickness` shell found before resolving.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactReport {
    /// Particle–collider and particle–particle contacts resolved.
    pub contacts: usize,
    /// Particle–collider contacts among them.
    pub collider_contacts: usize,
    /// Largest `thickness − distance` found, m (0 when there was no contact).
    pub deepest_penetration: f64,
}

impl ContactReport {
    fn add(&mut self, penetration: f64) {
        self.contacts += 1;
        self.deepest_penetration = self.deepest_penetration.max(penetration);
    }
}

/// Colliders, self-collision and air, applied around every step (see the module docs).
#[derive(Debug, Clone)]
pub struct ContactStage {
    settings: ContactSettings,
    colliders: Vec<Collider>,
    placed: Vec<PlacedCollider>,
    air: Option<Air>,
    aero: Option<aero::AeroStage>,
    grid: Option<self_collision::SelfCollision>,
    /// Per particle: touched a collider in this step.
    touching: Vec<bool>,
    last_step: ContactReport,
    window: ContactReport,
    timing: Option<StageTimes>,
}

/// Time spent in the contact stage's parts since timing was turned on.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StageTimes {
    /// Air forces.
    pub air: Duration,
    /// Self-collision.
    pub self_collision: Duration,
    /// Colliders.
    pub colliders: Duration,
    /// Steps timed.
    pub steps: u64,
}

impl ContactStage {
    /// A stage with these settings, colliders and air (checked by the scene).
    #[must_use]
    pub fn new(settings: ContactSettings, colliders: Vec<Collider>, air: Option<Air>) -> Self {
        let placed = colliders.iter().map(|c| c.placed(0.0, settings.thickness)).collect();
        ContactStage {
            settings,
            colliders,
            placed,
            air,
            aero: None,
            grid: None,
            touching: Vec::new(),
            last_step: ContactReport::default(),
            window: ContactReport::default(),
            timing: None,
        }
    }

    /// The settings.
    #[must_use]
    pub fn settings(&self) -> &ContactSettings {
        &self.settings
    }

    /// The colliders.
    #[must_use]
    pub fn colliders(&self) -> &[Collider] {
        &self.colliders
    }

    /// Sizes every buffer for `system`. Air needs a grid cloth (its triangles).
    pub fn prepare(&mut self, system: &System) -> Result<()> {
        self.aero = match self.air {
            None => None,
            Some(air) => Some(aero::AeroStage::new(air, system).ok_or_else(|| {
                Error::invalid("wind", "a scene without a [cloth] grid", "wind and air need a [cloth] grid's triangles")
            })?),
        };
        self.grid = self.settings.self_collision.then(|| self_collision::SelfCollision::new(system.len()));
        self.touching = vec![false; system.len()];
        Ok(())
    }

    /// The wind velocity at time `t`, m/s (`None` without air).
    #[must_use]
    pub fn wind_at(&self, t: f64) -> Option<DVec3> {
        self.aero.as_ref().map(|a| a.wind_at(t))
    }

    /// Turns the timing of the stage's parts on (from zero) or off.
    pub fn time_stages(&mut self, on: bool) {
        self.timing = on.then(StageTimes::default);
    }

    /// The times since timing was turned on.
    #[must_use]
    pub fn stage_times(&self) -> Option<StageTimes> {
        self.timing
    }

    /// What the last step resolved.
    #[must_use]
    pub fn last_step(&self) -> ContactReport {
        self.last_step
    }

    /// What the steps since [`ContactStage::reset_window`] resolved: the most contacts of one
    /// step and the deepest penetration of all.
    #[must_use]
    pub fn window(&self) -> ContactReport {
        self.window
    }

    /// Starts a new window (the simulation does at every frame).
    pub fn reset_window(&mut self) {
        self.window = ContactReport::default();
    }

    /// The part before the step that starts at time `t`: air forces into the velocities.
    pub fn before_step(&mut self, system: &mut System, dt: f64, t: f64) {
        if let Some(aero) = &mut self.aero {
            let start = self.timing.map(|_| Instant::now());
            aero.kick(system, dt, t);
            if let (Some(times), Some(s)) = (&mut self.timing, start) {
                times.air += s.elapsed();
            }
        }
    }

    /// The part after the step that ends at time `t`: self-collision, then the colliders at
    /// their poses at `t`; with both, self-collision once more with the particles that touch
    /// a collider held still, and the colliders once more, so that a collider's projection
    /// does not push a particle into its neighbour.
    pub fn after_step(&mut self, system: &mut System, dt: f64, t: f64) {
        let mut report = ContactReport::default();
        let thickness = self.settings.thickness;
        for (placed, c) in self.placed.iter_mut().zip(&self.colliders) {
            *placed = c.placed(t, thickness);
        }
        if self.touching.len() != system.len() {
            self.touching = vec![false; system.len()];
        }
        self.touching.fill(false);
        self.self_collision(system, &mut report, false);
        self.colliders_timed(system, dt, &mut report);
        if self.grid.is_some() && !self.colliders.is_empty() {
            let mut again = ContactReport::default();
            self.self_collision(system, &mut again, true);
            self.colliders_timed(system, dt, &mut again);
            report.deepest_penetration = report.deepest_penetration.max(again.deepest_penetration);
        }
        if let Some(times) = &mut self.timing {
            times.steps += 1;
        }
        self.last_step = report;
        self.window.contacts = self.window.contacts.max(report.contacts);
        self.window.collider_contacts = self.window.collider_contacts.max(report.collider_contacts);
        self.window.deepest_penetration = self.window.deepest_penetration.max(report.deepest_penetration);
    }

    fn self_collision(&mut self, system: &mut System, report: &mut ContactReport, hold_touching: bool) {
        let Some(grid) = &mut self.grid else { return };
        let start = self.timing.map(|_| Instant::now());
        let fixed: &[bool] = if hold_touching { &self.touching } else { &[] };
        grid.resolve(system, self.settings.thickness, fixed, report);
        if let (Some(times), Some(s)) = (&mut self.timing, start) {
            times.self_collision += s.elapsed();
        }
    }

    fn colliders_timed(&mut self, system: &mut System, dt: f64, report: &mut ContactReport) {
        if self.colliders.is_empty() {
            return;
        }
        let start = self.timing.map(|_| Instant::now());
        self.resolve_colliders(system, dt, report);
        if let (Some(times), Some(s)) = (&mut self.timing, start) {
            times.colliders += s.elapsed();
        }
    }

    fn resolve_colliders(&mut self, system: &mut System, dt: f64, report: &mut ContactReport) {
        let ps = &mut system.particles;
        let default = (self.settings.static_friction, self.settings.friction);
        for p in 0..ps.len() {
            if ps.inv_mass[p] == 0.0 {
                continue;
            }
            let (mut x, mut v) = (ps.position[p], ps.velocity[p]);
            let mut touched = false;
            for (c, placed) in self.colliders.iter().zip(&self.placed) {
                if !placed.may_touch(x) {
                    continue;
                }
                let s = c.surface(placed, x);
                if s.distance >= self.settings.thickness {
                    continue;
                }
                touched = true;
                report.add(self.settings.thickness - s.distance);
                report.collider_contacts += 1;
                let friction = c.friction.unwrap_or(default);
                respond(&mut x, &mut v, s, self.settings.thickness, placed, friction, dt);
            }
            if touched {
                self.touching[p] = true;
                self.separate(&mut x);
                ps.position[p] = x;
                ps.velocity[p] = v;
            }
        }
    }

    /// Position-only projections until `x` is clear of every collider.
    fn separate(&self, x: &mut DVec3) {
        for _ in 0..COLLIDER_PASSES {
            let mut clear = true;
            for (c, placed) in self.colliders.iter().zip(&self.placed) {
                if !placed.may_touch(*x) {
                    continue;
                }
                let s = c.surface(placed, *x);
                if s.distance < self.settings.thickness {
                    *x += s.normal * (self.settings.thickness - s.distance);
                    clear = false;
                }
            }
            if clear {
                return;
            }
        }
    }
}

/// The projection and Coulomb velocity correction of one particle against one collider.
fn respond(
    x: &mut DVec3,
    v: &mut DVec3,
    s: collider::SurfacePoint,
    thickness: f64,
    placed: &PlacedCollider,
    (mu_s, mu_d): (f64, f64),
    dt: f64,
) {
    let n = s.normal;
    *x += n * (thickness - s.distance);
    let vc = placed.velocity_at(*x);
    let rel = *v - vc;
    let vn = rel.dot(n);
    let dvn = (-vn).max(0.0);
    let vt = rel - n * vn;
    let speed = vt.length();
    let vt_new = if speed <= mu_s * dvn { DVec3::ZERO } else { vt * (1.0 - mu_d * dvn / speed).max(0.0) };
    *v = vc + vt_new + n * vn.max(0.0);
    *x -= (vt - vt_new) * dt;
}
