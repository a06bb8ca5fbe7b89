//! Learning: the learnt spring, its training data and its regressors.
//!
//! A learnt spring maps the 1D state `(e, v)` of the training scenario (elongation and
//! velocity of a particle of mass `m` on one spring) to the change `(Δe, Δv)` over one step
//! `Δt`. Any regressor that implements [`SpringModel`] can drive the learnt steppers. The
//! interface itself ([`SpringModel`], [`TrainingFrame`], [`LinearSpring`], [`check_dt`]) lives
//! in [`crate::spring_model`], below both this module and [`crate::stepper`], and is
//! re-exported here.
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
//! 3. [`model_file`]: the versioned JSON model file, tagged by its `"model"` kind
//!    ([`LinearFit::save`], [`LinearFit::load`]); [`load`] reads a file of any known kind
//!    ([`KINDS`]) into a [`LoadedModel`], a [`SpringModel`] behind a `Box<dyn SpringModel>`.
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
pub mod model_file;
pub mod npy;
pub mod ols;

/// The model/simulation step check ([`crate::spring_model::check_training_dt`]).
pub use crate::spring_model::check_training_dt as check_dt;
pub use crate::spring_model::{LinearSpring, SpringModel, TrainingFrame, DT_TOLERANCE};
pub use dataset::{generate, generate_one, Dataset, GenerateSettings, TrainingInfo};
pub use model_file::{load, LoadedModel, ModelKind, KINDS};
pub use ols::{FitMetrics, LinearFit, OlsSettings, OutputMetrics, Solver};

use crate::error::Result;

/// A regressor's settings (the unfitted estimator): fitting them to a data set gives a model.
pub trait Fit {
    /// The fitted model.
    type Model: SpringModel;

    /// Checks the settings and the data, and fits.
    fn fit(&self, data: &Dataset) -> Result<Self::Model>;
}

/// Generates the data sets of `settings` and fits each with the default [`OlsSettings`], in
/// memory: one fitted model per stiffness, in the order of `settings.stiffness`.
pub fn train_linear(settings: &GenerateSettings) -> Result<Vec<LinearFit>> {
    let ols = OlsSettings::default();
    generate(settings)?.iter().map(|d| ols.fit(d)).collect()
}
