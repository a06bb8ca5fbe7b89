//! The learnt-spring model interface, below both [`crate::learning`] (which fits models) and
//! [`crate::stepper`] (which runs them): neither imports the other for it.
//!
//! A learnt spring maps the 1D state `(e, v)` of its training scenario (elongation and
//! velocity of a particle of mass `m` on one spring, the [`TrainingFrame`]) to the change
//! `(Δe, Δv)` over one step `Δt`. Anything that implements [`SpringModel`] drives the learnt
//! steppers: a concrete model, a `Box<dyn SpringModel>` loaded from a file at run time, or an
//! `Arc` shared between steppers.
//!
//! # Capabilities and fast kernels
//!
//! [`SpringModel::predict`] is all a model must provide. A model that is affine in `(e, v)`
//! says so with [`SpringModel::affine`], which returns its coefficient rows as a
//! [`LinearSpring`]: the learnt steppers then run vector kernels with those rows, which give
//! the bits of `predict` (the same operations in the same order, per lane). The choice is made
//! by the stepper's kernels from this capability, never by the concrete type, so a linear model
//! behind a `Box<dyn SpringModel>` runs the same vector kernels as the bare [`LinearSpring`].
//! [`SpringModel::predict_batch`] evaluates many states at once; its default calls `predict`
//! per state, and a regressor with a faster batch form overrides it.
//!
//! # The force of a learnt spring
//!
//! [`SpringModel::axial_force`] gives the force along the spring that the model implies, and
//! its derivatives, for the implicit integrator (`learnt-implicit`). A model fitted to
//! semi-implicit Euler data has `Δv = Δt f(e, v)/m` exactly (the velocity update uses the force
//! at the start of the step), so the force is recovered from the velocity row at any state:
//! `f = m Δv/Δt`, whatever the training step. The default differentiates `predict` by central
//! differences; an affine model gives its coefficients.
//!
//! # Time steps
//!
//! [`check_step`] checks a simulation step; [`check_training_dt`] checks that a model trained
//! with one step may drive a simulation stepping another (a learnt spring predicts one step of
//! its training Δt only).

mod linear;

pub use linear::LinearSpring;

use crate::error::{Error, Result};
use std::sync::Arc;

/// The 1D training scenario a learnt spring was fitted in.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainingFrame {
    /// Time step of the training data, s.
    pub dt: f64,
    /// Mass of the training particle, kg (the paper uses 1).
    pub mass: f64,
    /// Rest length of the training spring, m.
    pub rest_length: f64,
}

/// A learnt spring's force along its axis in its training frame, and its derivatives
/// ([`SpringModel::axial_force`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxialForce {
    /// The force on the particle along the spring, `f = m Δv/Δt`, N (negative pulls it back).
    pub force: f64,
    /// `∂f/∂e`, N/m (minus the stiffness).
    pub d_de: f64,
    /// `∂f/∂v`, N·s/m (minus the damping).
    pub d_dv: f64,
}

/// Relative step of the central differences of [`SpringModel::axial_force`]'s default:
/// about the cube root of the `f64` epsilon, which balances truncation (`O(η²)`) against
/// round-off (`O(ε/η)`), for a relative error of about `ε^(2/3)` ≈ 4e-11.
pub const FORCE_DIFFERENCE_STEP: f64 = 6e-6;

/// A fitted next-state predictor of one spring, in its 1D training frame.
pub trait SpringModel: Send + Sync {
    /// Predicted `[Δe, Δv]` over one step from elongation `e` and velocity `v`.
    fn predict(&self, e: f64, v: f64) -> [f64; 2];

    /// The scenario the model was trained in.
    fn frame(&self) -> TrainingFrame;

    /// The model's affine form, if it is affine in `(e, v)`: a [`LinearSpring`] whose
    /// [`SpringModel::predict`] gives the bits of this model's. The learnt steppers then run
    /// vector kernels with its coefficients. `None` (the default) for other models, which take
    /// the scalar kernels.
    fn affine(&self) -> Option<LinearSpring> {
        None
    }

    /// The force along the spring at `(e, v)` that the velocity row implies, `f = m Δv/Δt`
    /// (see the module docs), and its derivatives.
    ///
    /// The default takes the derivatives of `predict` by central differences with steps
    /// [`FORCE_DIFFERENCE_STEP`] times `max(|e|, L)` and `max(|v|, L/Δt)` (`L`, `Δt` and `m` of
    /// the training frame); a model with analytic derivatives overrides it.
    fn axial_force(&self, e: f64, v: f64) -> AxialForce {
        let TrainingFrame { dt, mass, rest_length } = self.frame();
        let scale = mass / dt;
        let force = scale * self.predict(e, v)[1];
        let (he, hv) =
            (FORCE_DIFFERENCE_STEP * e.abs().max(rest_length), FORCE_DIFFERENCE_STEP * v.abs().max(rest_length / dt));
        let d_de = scale * (self.predict(e + he, v)[1] - self.predict(e - he, v)[1]) / (2.0 * he);
        let d_dv = scale * (self.predict(e, v + hv)[1] - self.predict(e, v - hv)[1]) / (2.0 * hv);
        AxialForce { force, d_de, d_dv }
    }

    /// Predicts `[de[k], dv[k]] = predict(e[k], v[k])` for every `k`: the same bits as
    /// [`SpringModel::predict`] per state. The default calls `predict` per state.
    ///
    /// # Panics
    ///
    /// If the four slices differ in length.
    fn predict_batch(&self, e: &[f64], v: &[f64], de: &mut [f64], dv: &mut [f64]) {
        check_batch(e, v, de, dv);
        for (((e, v), de), dv) in e.iter().zip(v).zip(de.iter_mut()).zip(dv.iter_mut()) {
            [*de, *dv] = self.predict(*e, *v);
        }
    }
}

/// Panics unless the slices of a [`SpringModel::predict_batch`] have one length.
#[inline]
pub(crate) fn check_batch(e: &[f64], v: &[f64], de: &[f64], dv: &[f64]) {
    let n = e.len();
    assert!(
        v.len() == n && de.len() == n && dv.len() == n,
        "predict_batch: slices of lengths e {n}, v {}, de {}, dv {} differ",
        v.len(),
        de.len(),
        dv.len()
    );
}

/// Delegates every method, so a boxed model keeps its capabilities (its affine form included).
macro_rules! delegate_spring_model {
    ($ptr:ident) => {
        impl<T: SpringModel + ?Sized> SpringModel for $ptr<T> {
            #[inline(always)]
            fn predict(&self, e: f64, v: f64) -> [f64; 2] {
                (**self).predict(e, v)
            }

            #[inline]
            fn frame(&self) -> TrainingFrame {
                (**self).frame()
            }

            #[inline]
            fn affine(&self) -> Option<LinearSpring> {
                (**self).affine()
            }

            #[inline]
            fn predict_batch(&self, e: &[f64], v: &[f64], de: &mut [f64], dv: &mut [f64]) {
                (**self).predict_batch(e, v, de, dv)
            }

            #[inline]
            fn axial_force(&self, e: f64, v: f64) -> AxialForce {
                (**self).axial_force(e, v)
            }
        }
    };
}

delegate_spring_model!(Box);
delegate_spring_model!(Arc);

/// Checks a simulation time step: a positive finite number of seconds.
pub fn check_step(dt: f64) -> Result<()> {
    if dt.is_finite() && dt > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid("dt", dt, "must be a positive finite number of seconds"))
    }
}

/// Relative tolerance of [`check_training_dt`].
pub const DT_TOLERANCE: f64 = 1e-12;

/// Checks that a model trained with step `model_dt` may drive a simulation stepping `sim_dt`.
///
/// A learnt spring predicts one step of its training Δt, so any other step is refused: the
/// two must agree to a relative [`DT_TOLERANCE`]. The error names both values.
pub fn check_training_dt(model_dt: f64, sim_dt: f64) -> Result<()> {
    if !(model_dt.is_finite() && model_dt > 0.0) {
        return Err(Error::Model(format!("training dt = {model_dt}: must be a positive finite number of seconds")));
    }
    check_step(sim_dt)?;
    if (model_dt - sim_dt).abs() <= DT_TOLERANCE * model_dt.max(sim_dt) {
        Ok(())
    } else {
        Err(Error::Model(format!(
            "the model was trained with dt = {model_dt} s but the simulation steps with dt = {sim_dt} s: a learnt \
             spring predicts one step of its training dt only (retrain with dt = {sim_dt} or simulate with \
             dt = {model_dt})"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_training_dt_accepts_rounding_and_names_both_values() {
        assert!(check_training_dt(0.01, 0.01).is_ok());
        assert!(check_training_dt(0.01, 0.01 * (1.0 + 1e-14)).is_ok());
        let err = check_training_dt(0.01, 0.005).unwrap_err().to_string();
        assert!(err.contains("0.01") && err.contains("0.005"), "{err}");
        assert!(check_training_dt(0.01, 0.01 * (1.0 + 1e-9)).is_err());
        assert!(check_training_dt(f64::NAN, 0.01).is_err());
        assert!(check_training_dt(0.01, 0.0).is_err());
    }

    #[test]
    fn check_step_refuses_non_positive_and_non_finite_steps() {
        assert!(check_step(0.01).is_ok());
        for dt in [0.0, -0.01, f64::NAN, f64::INFINITY] {
            assert!(check_step(dt).is_err(), "{dt}");
        }
    }

    fn fitted() -> LinearSpring {
        let frame = TrainingFrame { dt: 0.01, mass: 1.0, rest_length: 1.0 };
        LinearSpring { coefficients: [[1e-4, -0.031, 0.0097], [2e-3, -3.1, -0.021]], frame }
    }

    #[test]
    fn a_boxed_linear_model_reports_its_affine_form() {
        let linear = fitted();
        let boxed: Box<dyn SpringModel> = Box::new(linear);
        assert_eq!(boxed.affine(), Some(linear));
        let shared: Arc<dyn SpringModel> = Arc::new(linear);
        assert_eq!(shared.affine(), Some(linear));
        assert_eq!(boxed.frame(), linear.frame);
        assert_eq!(Box::new(boxed).affine(), Some(linear));
    }

    /// A model that is not affine: the default capabilities.
    struct Cubic(LinearSpring);

    impl SpringModel for Cubic {
        fn predict(&self, e: f64, v: f64) -> [f64; 2] {
            let [de, dv] = self.0.predict(e, v);
            [de, dv - e * e * e]
        }
        fn frame(&self) -> TrainingFrame {
            self.0.frame
        }
    }

    #[test]
    fn batch_prediction_gives_the_bits_of_predict() {
        let e: Vec<f64> = (0..37).map(|k| (k as f64 * 0.37).sin() * 0.3).collect();
        let v: Vec<f64> = (0..37).map(|k| (k as f64 * 0.91).cos() * 2.0).collect();
        let models: [Box<dyn SpringModel>; 2] = [Box::new(fitted()), Box::new(Cubic(fitted()))];
        for m in &models {
            let (mut de, mut dv) = (vec![0.0; 37], vec![0.0; 37]);
            m.predict_batch(&e, &v, &mut de, &mut dv);
            for k in 0..37 {
                let [a, b] = m.predict(e[k], v[k]);
                assert_eq!((de[k].to_bits(), dv[k].to_bits()), (a.to_bits(), b.to_bits()));
            }
        }
        assert_eq!(models[1].affine(), None);
    }

    #[test]
    #[should_panic(expected = "predict_batch")]
    fn batch_prediction_refuses_slices_of_different_lengths() {
        let (mut de, mut dv) = ([0.0; 2], [0.0; 3]);
        fitted().predict_batch(&[0.0; 2], &[0.0; 2], &mut de, &mut dv);
    }
}
