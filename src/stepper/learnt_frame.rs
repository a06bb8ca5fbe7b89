//! The rotation and scaling of one spring into the 1D training frame (the paper's Figure 1).
//!
//! A spring `s = (i, j)` of rest length `L_s` seen from particle `i` has direction
//! `u = (x_i − x_j)/|x_i − x_j|` and elongation `e = |x_i − x_j| − L_s`. The training spring has
//! rest length `L_t`, so lengths are scaled by `σ = L_t / L_s` into the frame and by `1/σ` back
//! out. For a linear model the scale cancels in every term but the intercept, so a learnt spring
//! keeps its stiffness per unit elongation whatever the rest length of the spring it drives.
//!
//! The direction is computed as `u = d · (1/|d|)`, as the reference force computes it (one
//! division per spring; the divider bounds the kernels). The learnt superposed step with an
//! exact model still equals semi-implicit Euler only to round-off: its terms are computed in
//! another order (the training-frame scalings and the split of the drift).

use glam::DVec3;

/// One spring seen from one of its particles, in the training frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameSample {
    /// Unit direction from the other particle to this one.
    pub u: DVec3,
    /// Elongation in the training frame, `σ (|x_i − x_j| − L_s)`.
    pub e: f64,
    /// Scale out of the training frame, `1/σ = L_s / L_t`.
    pub unscale: f64,
    /// Scale into the training frame, `σ = L_t / L_s`.
    pub scale: f64,
}

/// Rotates and scales the spring `(x_i, x_j, L_s)` into a training frame of rest length `L_t`.
#[must_use]
#[inline]
pub fn to_training_frame(xi: DVec3, xj: DVec3, rest_length: f64, training_rest_length: f64) -> FrameSample {
    let d = xi - xj;
    let len = d.length();
    let scale = training_rest_length / rest_length;
    // One division: `u = d · (1/|d|)`, as in the reference force.
    let inv_len = 1.0 / len;
    FrameSample { u: d * inv_len, e: scale * (len - rest_length), unscale: rest_length / training_rest_length, scale }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_rest_length_is_the_identity_scale() {
        let s = to_training_frame(DVec3::new(0.0, -1.5, 0.0), DVec3::ZERO, 1.0, 1.0);
        assert_eq!(s.u, DVec3::NEG_Y);
        assert_eq!(s.e, 0.5);
        assert_eq!(s.unscale, 1.0);
    }

    #[test]
    fn scaling_maps_strain_to_training_strain() {
        // A diagonal spring of rest length √2 stretched by 10 % has a 10 % training strain.
        let l = std::f64::consts::SQRT_2;
        let s = to_training_frame(DVec3::new(1.1, 1.1, 0.0), DVec3::ZERO, l, 1.0);
        assert!((s.e - 0.1).abs() < 1e-12);
        assert!((s.e * s.unscale - 0.1 * l).abs() < 1e-12);
    }
}
