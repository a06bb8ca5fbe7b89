//! Bounds on a state that a multi-step call checks after every step.
//!
//! These are the first three checks of the divergence guard
//! ([`crate::simulation::DivergenceGuard`]) as a yes-or-no question: is every position and
//! velocity finite, is every speed at most `max_speed`, is every spring at most
//! `max_stretch_ratio` times its rest length? [`Stepper::steps_within`](super::Stepper::steps_within)
//! asks it after each step and stops at the first state that breaks them, so a simulation
//! can step whole frames (keeping its threads between steps) and still stop at the exact step
//! where the guard would. The guard then reports that state in detail.
//!
//! The guard and every stepper decide with the same two predicates,
//! [`StateBounds::particle_within`] and [`StateBounds::spring_too_long`], so they agree on
//! every state, bit for bit. A stepper may check its own pieces of the state (rows of a
//! grid, in parallel): the answer is the same for any split.

use crate::system::System;
use glam::DVec3;

/// Bounds on positions, speeds and spring stretch: the divergence guard's first three
/// checks as a yes-or-no question, which [`Stepper::steps_within`](super::Stepper::steps_within)
/// asks after every step. The guard and every stepper decide with the same two predicates,
/// [`StateBounds::particle_within`] and [`StateBounds::spring_too_long`], so they agree on
/// every state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateBounds {
    /// Largest allowed particle speed, m/s; `inf` turns the speed bound off (non-finite
    /// values are still caught).
    pub max_speed: f64,
    /// Largest allowed `|x_i − x_j| / L` of any spring, dimensionless; `inf` turns it off.
    pub max_stretch_ratio: f64,
}

impl StateBounds {
    /// `max_speed²`, m²/s².
    #[must_use]
    #[inline]
    pub fn max_speed_squared(&self) -> f64 {
        self.max_speed * self.max_speed
    }

    /// `max_stretch_ratio²`; infinite when the stretch bound is off.
    #[must_use]
    #[inline]
    pub fn max_stretch_squared(&self) -> f64 {
        self.max_stretch_ratio * self.max_stretch_ratio
    }

    /// Whether the stretch bound is on (a pass over the springs is needed).
    #[must_use]
    #[inline]
    pub fn checks_stretch(&self) -> bool {
        self.max_stretch_squared() != f64::INFINITY
    }

    /// True when a particle at `x` moving at `v` keeps within the bounds: `x` finite and
    /// `|v|² ≤ max_speed²` (which also fails for a NaN velocity), and `|v|²` finite even when
    /// the speed bound is off. Branch-free, so a loop over particles vectorises.
    #[must_use]
    #[inline(always)]
    pub fn particle_within(x: DVec3, v: DVec3, max_speed_squared: f64) -> bool {
        let speed2 = v.length_squared();
        let finite = x.x.is_finite() & x.y.is_finite() & x.z.is_finite();
        finite & (speed2 <= max_speed_squared) & (speed2 < f64::INFINITY)
    }

    /// True when the spring `(xi, xj)` of rest length `rest_length` is longer than the bound
    /// allows: `|xi − xj|² > max_stretch² L²` (no square root). The same from either end.
    #[must_use]
    #[inline(always)]
    pub fn spring_too_long(xi: DVec3, xj: DVec3, rest_length: f64, max_stretch_squared: f64) -> bool {
        Self::length_squared_too_long(xi.distance_squared(xj), rest_length, max_stretch_squared)
    }

    /// [`StateBounds::spring_too_long`] of a spring whose `|xi − xj|²` is `length_squared`
    /// (the largest of several springs of one rest length, say).
    #[must_use]
    #[inline(always)]
    pub fn length_squared_too_long(length_squared: f64, rest_length: f64, max_stretch_squared: f64) -> bool {
        length_squared > max_stretch_squared * rest_length * rest_length
    }

    /// True when every particle and spring of `system` keeps within the bounds: the guard's
    /// first three checks finding nothing. One serial pass over the particles, then one over
    /// the springs (skipped when the stretch bound is off).
    #[must_use]
    pub fn holds(&self, system: &System) -> bool {
        let ps = &system.particles;
        let speed2 = self.max_speed_squared();
        let particles_ok = ps.position.iter().zip(&ps.velocity).all(|(&x, &v)| Self::particle_within(x, v, speed2));
        if !particles_ok || !self.checks_stretch() {
            return particles_ok;
        }
        let (sp, stretch2) = (&system.springs, self.max_stretch_squared());
        (0..sp.len()).all(|s| {
            let (xi, xj) = (ps.position[sp.i[s] as usize], ps.position[sp.j[s] as usize]);
            !Self::spring_too_long(xi, xj, sp.rest_length[s], stretch2)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_particle_breaks_the_bounds_when_not_finite_or_too_fast() {
        let limit = 100.0;
        let ok = |x, v| StateBounds::particle_within(x, v, limit);
        assert!(ok(DVec3::ONE, DVec3::new(10.0, 0.0, 0.0)));
        assert!(!ok(DVec3::ONE, DVec3::new(10.0, 0.1, 0.0)), "speed above the bound");
        assert!(!ok(DVec3::new(f64::NAN, 0.0, 0.0), DVec3::ZERO), "NaN position");
        assert!(!ok(DVec3::new(0.0, f64::INFINITY, 0.0), DVec3::ZERO), "infinite position");
        assert!(!ok(DVec3::ZERO, DVec3::new(0.0, 0.0, f64::NAN)), "NaN velocity");
        // With the speed bound off, an infinite velocity is still caught.
        assert!(!StateBounds::particle_within(DVec3::ZERO, DVec3::splat(1e300), f64::INFINITY));
        assert!(StateBounds::particle_within(DVec3::ZERO, DVec3::splat(1e100), f64::INFINITY));
    }

    #[test]
    fn a_spring_is_too_long_beyond_the_ratio_from_either_end() {
        let (a, b) = (DVec3::ZERO, DVec3::new(0.0, 3.0, 4.0));
        assert!(!StateBounds::spring_too_long(a, b, 1.0, 25.0), "exactly 5 L is allowed");
        assert!(StateBounds::spring_too_long(a, b, 1.0, 24.99));
        assert!(StateBounds::spring_too_long(b, a, 1.0, 24.99));
        assert!(!StateBounds::spring_too_long(a, b, 1.0, f64::INFINITY));
    }
}
