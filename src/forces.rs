//! Forces of the reference mass-spring model, as pure functions.
//!
//! The spring convention is the one of NVIDIA Warp and Newton: with `d = x_i − x_j`,
//! `u = d/|d|`, the force on particle `i` is
//!
//! ```text
//! f_i = −( k (|d| − L) + c (v_i − v_j)·u ) u,     f_j = −f_i.
//! ```
//!
//! The arithmetic is Warp's too (`eval_springs` in `warp/sim/integrator_euler.py`): the unit
//! vector is `u = d · (1/|d|)`, one division per spring rather than one per axis. The divider
//! bounds a cloth step, and the same operations in the same order as Warp's kernel make the
//! comparison with it like for like. Swapping the ends negates the force exactly, bit for bit
//! (`d`, `u` and the relative velocity are negated, `|d|` and the closing speed are not), which
//! the fast steppers rely on.

use glam::DVec3;

/// Force of one damped spring on its first particle `i`, N. The force on `j` is its negation.
///
/// When the two particles coincide the direction is undefined and the result is NaN; scenes
/// that start so are rejected by [`crate::System::new`], and the divergence guard reports one
/// that gets there during a run.
#[must_use]
#[inline(always)]
pub fn spring_force(
    xi: DVec3,
    xj: DVec3,
    vi: DVec3,
    vj: DVec3,
    rest_length: f64,
    stiffness: f64,
    damping: f64,
) -> DVec3 {
    let d = xi - xj;
    let len = d.length();
    let u = d * (1.0 / len);
    let elongation = len - rest_length;
    let closing_speed = (vi - vj).dot(u);
    -(stiffness * elongation + damping * closing_speed) * u
}

/// Elastic energy of one spring, J.
#[must_use]
#[inline]
pub fn spring_energy(xi: DVec3, xj: DVec3, rest_length: f64, stiffness: f64) -> f64 {
    let e = xi.distance(xj) - rest_length;
    0.5 * stiffness * e * e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stretched_spring_pulls_particles_together() {
        let f = spring_force(DVec3::new(2.0, 0.0, 0.0), DVec3::ZERO, DVec3::ZERO, DVec3::ZERO, 1.0, 10.0, 0.0);
        assert_eq!(f, DVec3::new(-10.0, 0.0, 0.0));
    }

    #[test]
    fn damping_opposes_relative_velocity_along_spring() {
        let f = spring_force(DVec3::X, DVec3::ZERO, DVec3::new(3.0, 5.0, 0.0), DVec3::ZERO, 1.0, 0.0, 2.0);
        assert_eq!(f, DVec3::new(-6.0, 0.0, 0.0));
    }

    #[test]
    fn force_is_minus_gradient_of_energy() {
        let xi = DVec3::new(0.3, 1.2, -0.4);
        let xj = DVec3::new(-0.1, 0.2, 0.5);
        let f = spring_force(xi, xj, DVec3::ZERO, DVec3::ZERO, 0.7, 40.0, 0.0);
        let h = 1e-6;
        for axis in 0..3 {
            let mut dx = DVec3::ZERO;
            dx[axis] = h;
            let g = (spring_energy(xi + dx, xj, 0.7, 40.0) - spring_energy(xi - dx, xj, 0.7, 40.0)) / (2.0 * h);
            assert!((f[axis] + g).abs() < 1e-6, "axis {axis}: {} vs {}", f[axis], -g);
        }
    }
}
