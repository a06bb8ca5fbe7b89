//! Learning: the learnt spring, its training data and its regressors.
//!
//! A learnt spring maps the 1D state `(e, v)` of the training scenario (elongation and
//! velocity of a particle of mass `m` on one spring) to the change `(Δe, Δv)` over one step
//! `Δt`. Any regressor that implements [`SpringModel`] can drive the learnt steppers.
//!
//! # The pipeline
//!
//! 1. [`dataset`]: [`GenerateSettings`] → [`generate`] → one [`Dataset`] per stiffness, from the
//!    `spring1d` reference scene stepped by semi-implicit Euler; CSV / NPY files with a JSON
//!    settings sidecar.
//! 2. [`ols`]: [`OlsSettings`] (the estimator, i.e. the fitting settings) → [`Fit::fit`] →
//!    [`LinearFit`] (the fitted model, a [`SpringModel`] that converts into a [`LinearSpring`]).
//!    The split follows linfa's `Fit`/`Predict`: a later nonlinear regressor is another
//!    settings type implementing [`Fit`] whose `Model` implements [`SpringModel`].
//! 3. [`model_file`]: the versioned JSON model file ([`LinearFit::save`], [`LinearFit::load`]).
//! 4. [`check_dt`]: a learnt stepper refuses a simulation Δt other than the training Δt.
//!
//! [`train_linear`] runs 1 and 2 in memory.
//!
//! # Derivation of the exact linear map
//!
//! The reference is semi-implicit Euler on `m ë = −k e − c ė` (paper eqs. 1–2, with m = 1
//! there):
//!
//! ```text
//! v(t+Δt) = v(t) − (Δt/m) (k e(t) + c v(t))                                   (1)
//! e(t+Δt) = e(t) + Δt v(t+Δt)                                                 (2)
//! ```
//!
//! Substituting (1) into (2):
//!
//! ```text
//! e(t+Δt) = (1 − kΔt²/m) e(t) + Δt (1 − cΔt/m) v(t)
//! ```
//!
//! so the changes are linear in the state, with no intercept:
//!
//! ```text
//! Δe = −(kΔt²/m) e + Δt (1 − cΔt/m) v
//! Δv = −(kΔt/m)  e −    (cΔt/m)     v
//! ```
//!
//! An OLS fit with intercept of clean data therefore recovers these six coefficients to
//! rounding, and the learnt stiffness and damping follow from the Δv row:
//! `k = −β_{Δv,e} m / Δt`, `c = −β_{Δv,v} m / Δt`.
//!
//! **The paper's eq. 3 has a typo:** its Δe velocity coefficient reads `Δt(1 − c)`; it
//! should be `Δt(1 − cΔt)` (with m = 1), as the substitution above shows.

pub mod dataset;
mod linear;
pub mod model_file;
pub mod npy;
pub mod ols;

pub use dataset::{generate, generate_one, Dataset, GenerateSettings, TrainingInfo};
pub use linear::LinearSpring;
pub use ols::{FitMetrics, LinearFit, OlsSettings, OutputMetrics, Solver};

use crate::error::{Error, Result};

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

/// A fitted next-state predictor of one spring, in its 1D training frame.
pub trait SpringModel: Send + Sync {
    /// Predicted `[Δe, Δv]` over one step from elongation `e` and velocity `v`.
    fn predict(&self, e: f64, v: f64) -> [f64; 2];

    /// The scenario the model was trained in.
    fn frame(&self) -> TrainingFrame;

    /// The model as a [`LinearSpring`], if it is one: the learnt steppers then run vector
    /// kernels with its coefficients (the same bits as [`SpringModel::predict`]).
    fn as_linear(&self) -> Option<&LinearSpring> {
        None
    }
}

impl<T: SpringModel + ?Sized> SpringModel for std::sync::Arc<T> {
    fn predict(&self, e: f64, v: f64) -> [f64; 2] {
        (**self).predict(e, v)
    }
    fn frame(&self) -> TrainingFrame {
        (**self).frame()
    }
    fn as_linear(&self) -> Option<&LinearSpring> {
        (**self).as_linear()
    }
}

/// A regressor's settings (the unfitted estimator): fitting them to a data set gives a model.
pub trait Fit {
    /// The fitted model.
    type Model: SpringModel;

    /// Checks the settings and the data, and fits.
    fn fit(&self, data: &Dataset) -> Result<Self::Model>;
}

/// Relative tolerance of [`check_dt`].
pub const DT_TOLERANCE: f64 = 1e-12;

/// Checks that a model trained with step `model_dt` may drive a simulation stepping `sim_dt`.
///
/// A learnt spring predicts one step of its training Δt, so any other step is refused: the
/// two must agree to a relative [`DT_TOLERANCE`]. The error names both values.
pub fn check_dt(model_dt: f64, sim_dt: f64) -> Result<()> {
    if !(model_dt.is_finite() && model_dt > 0.0) {
        return Err(Error::Model(format!("training dt = {model_dt}: must be a positive finite number of seconds")));
    }
    crate::stepper::check_dt(sim_dt)?;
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

/// Generates the data sets of `settings` and fits each with the default [`OlsSettings`], in
/// memory: one fitted model per stiffness, in the order of `settings.stiffness`.
pub fn train_linear(settings: &GenerateSettings) -> Result<Vec<LinearFit>> {
    let ols = OlsSettings::default();
    generate(settings)?.iter().map(|d| ols.fit(d)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_dt_accepts_rounding_and_names_both_values() {
        assert!(check_dt(0.01, 0.01).is_ok());
        assert!(check_dt(0.01, 0.01 * (1.0 + 1e-14)).is_ok());
        let err = check_dt(0.01, 0.005).unwrap_err().to_string();
        assert!(err.contains("0.01") && err.contains("0.005"), "{err}");
        assert!(check_dt(0.01, 0.01 * (1.0 + 1e-9)).is_err());
        assert!(check_dt(f64::NAN, 0.01).is_err());
        assert!(check_dt(0.01, 0.0).is_err());
    }
}
