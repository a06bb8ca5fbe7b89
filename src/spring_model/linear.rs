//! The linear (affine) learnt spring.
//!
//! ```text
//! Δe = α₀ + α_e e + α_v v
//! Δv = γ₀ + γ_e e + γ_v v
//! ```
//!
//! For data from semi-implicit Euler (paper eqs. 1–2) the exact coefficients are
//!
//! ```text
//! α = [0, −kΔt²/m, Δt(1 − cΔt/m)]     γ = [0, −kΔt/m, −cΔt/m]
//! ```
//!
//! The paper's eq. 3 prints the Δe velocity coefficient as `Δt(1 − c)`: a typo for
//! `Δt(1 − cΔt)` (with m = 1). Substituting eq. 1 into eq. 2 gives
//! `e(t+Δt) = (1 − kΔt²) e + Δt(1 − cΔt) v`.

use super::{AxialForce, SpringModel, TrainingFrame};

/// A linear learnt spring: `coefficients[row] = [intercept, coef_e, coef_v]`, rows `[Δe, Δv]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LinearSpring {
    /// Rows `[Δe, Δv]`, columns `[intercept, e, v]`.
    pub coefficients: [[f64; 3]; 2],
    /// The training scenario.
    pub frame: TrainingFrame,
}

impl LinearSpring {
    /// The exact semi-implicit Euler map of a spring `(k, c)` on mass `m` at step `dt`:
    /// what a fit of clean data recovers.
    #[must_use]
    pub fn analytic(stiffness: f64, damping: f64, frame: TrainingFrame) -> Self {
        let TrainingFrame { dt, mass, .. } = frame;
        let (k, c) = (stiffness / mass, damping / mass);
        LinearSpring { coefficients: [[0.0, -k * dt * dt, dt * (1.0 - c * dt)], [0.0, -k * dt, -c * dt]], frame }
    }

    /// Stiffness implied by the Δv row: `k = −γ_e m / Δt`.
    #[must_use]
    pub fn stiffness(&self) -> f64 {
        -self.coefficients[1][1] * self.frame.mass / self.frame.dt
    }

    /// Damping implied by the Δv row: `c = −γ_v m / Δt`.
    #[must_use]
    pub fn damping(&self) -> f64 {
        -self.coefficients[1][2] * self.frame.mass / self.frame.dt
    }
}

impl SpringModel for LinearSpring {
    #[inline(always)]
    fn predict(&self, e: f64, v: f64) -> [f64; 2] {
        let [a, g] = self.coefficients;
        [a[0] + a[1] * e + a[2] * v, g[0] + g[1] * e + g[2] * v]
    }

    fn frame(&self) -> TrainingFrame {
        self.frame
    }

    #[inline]
    fn affine(&self) -> Option<LinearSpring> {
        Some(*self)
    }

    /// The velocity row times `m/Δt`: `f = (m/Δt)(γ₀ + γ_e e + γ_v v)`, `∂f/∂e = m γ_e/Δt`,
    /// `∂f/∂v = m γ_v/Δt` (exact: for the analytic map of a spring `(k, c)`, `−k` and `−c` to
    /// round-off).
    #[inline]
    fn axial_force(&self, e: f64, v: f64) -> AxialForce {
        let g = self.coefficients[1];
        let scale = self.frame.mass / self.frame.dt;
        AxialForce { force: scale * (g[0] + g[1] * e + g[2] * v), d_de: scale * g[1], d_dv: scale * g[2] }
    }

    /// The rows of [`SpringModel::predict`] over the slices, one loop per call (it vectorises).
    fn predict_batch(&self, e: &[f64], v: &[f64], de: &mut [f64], dv: &mut [f64]) {
        super::check_batch(e, v, de, dv);
        let [a, g] = self.coefficients;
        for (((e, v), de), dv) in e.iter().zip(v).zip(de.iter_mut()).zip(dv.iter_mut()) {
            *de = a[0] + a[1] * e + a[2] * v;
            *dv = g[0] + g[1] * e + g[2] * v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn analytic_map_is_one_semi_implicit_euler_step() {
        let frame = TrainingFrame { dt: 0.01, mass: 2.0, rest_length: 1.0 };
        let (k, c) = (300.0, 1.5);
        let m = LinearSpring::analytic(k, c, frame);
        let (e, v) = (0.2, -0.7);
        let v1 = v + frame.dt * (-k * e - c * v) / frame.mass;
        let e1 = e + frame.dt * v1;
        let [de, dv] = m.predict(e, v);
        assert!((de - (e1 - e)).abs() < 1e-15);
        assert!((dv - (v1 - v)).abs() < 1e-15);
        assert!((m.stiffness() - k).abs() < 1e-9);
        assert!((m.damping() - c).abs() < 1e-12);
    }
}
