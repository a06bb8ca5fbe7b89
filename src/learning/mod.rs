//! Learning: the learnt spring, its training data and its regressors.
//!
//! A learnt spring maps the 1D state `(e, v)` of the training scenario (elongation and
//! velocity of a particle of mass `m` on one spring) to the change `(Δe, Δv)` over one step
//! `Δt`. Any regressor that implements [`SpringModel`] can drive the learnt steppers.

mod linear;

pub use linear::LinearSpring;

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
}

/// Refuses a model fitted at step `model_dt` for a simulation at step `sim_dt`: the learnt map
/// is a one-step map, valid only at its training step.
pub fn check_model_dt(model_dt: f64, sim_dt: f64) -> crate::Result<()> {
    crate::stepper::check_dt(sim_dt)?;
    if (model_dt - sim_dt).abs() <= 1e-12 * model_dt.abs().max(sim_dt.abs()) {
        Ok(())
    } else {
        Err(crate::Error::invalid(
            "dt",
            sim_dt,
            format!("the learnt model was trained at dt = {model_dt}; a learnt spring is a one-step map and only valid at its training dt"),
        ))
    }
}
