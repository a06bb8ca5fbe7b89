//! The model file: versioned JSON holding a [`LinearFit`]. See `docs/model-format.md`.
//!
//! ```json
//! {
//!   "format": "regcloth-model",
//!   "version": 1,
//!   "model": "linear",
//!   "training": { "stiffness": 100.0, "damping": 1.0, "dt": 0.01, "mass": 1.0, "rest_length": 1.0,
//!                 "stretches": [-0.5, 0.5], "steps": 500, "noise": 0.0, "seed": 0 },
//!   "coefficients": [[0.0, -0.01, 0.0099], [0.0, -1.0, -0.01]],
//!   "metrics": { "samples": 1000, "solver": "qr", ... }
//! }
//! ```
//!
//! Loading checks, in this order, and names the problem: valid JSON (and no `NaN`/`Infinity`
//! tokens, which JSON does not have), `format`, `version`, `model`, the required fields (by
//! their dotted path, e.g. `training.dt`), unknown fields, finite coefficients, then the
//! values of the training settings. Floats are written with the shortest representation that
//! reads back to the same bits, so a save/load round trip is exact.

use super::dataset::{training_field, TrainingInfo};
use super::ols::{FitMetrics, LinearFit};
use super::LinearSpring;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::Path;

/// The `"format"` of a model file.
pub const FORMAT: &str = "regcloth-model";
/// The `"version"` written, and the only one read.
pub const VERSION: u64 = 1;
/// The `"model"` kind of a linear learnt spring.
pub const LINEAR: &str = "linear";

/// Required fields of `"training"`.
const TRAINING_FIELDS: [&str; 9] =
    ["stiffness", "damping", "dt", "mass", "rest_length", "stretches", "steps", "noise", "seed"];

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileV1 {
    format: String,
    version: u64,
    #[serde(default = "linear")]
    model: String,
    training: TrainingInfo,
    coefficients: [[f64; 3]; 2],
    metrics: FitMetrics,
}

fn linear() -> String {
    LINEAR.into()
}

fn fail(origin: &str, msg: impl std::fmt::Display) -> Error {
    Error::Model(format!("{origin}: {msg}"))
}

fn check_finite(origin: &str, fit: &LinearFit) -> Result<()> {
    match non_finite_field(fit) {
        Some(msg) => Err(fail(origin, msg)),
        None => Ok(()),
    }
}

/// The first coefficient or metric of `fit` that is not finite, as `field = value: must be a
/// finite number`; `None` if all are finite.
pub(super) fn non_finite_field(fit: &LinearFit) -> Option<String> {
    for (r, row) in fit.spring.coefficients.iter().enumerate() {
        for (c, x) in row.iter().enumerate() {
            if !x.is_finite() {
                return Some(format!("coefficients[{r}][{c}] = {x}: must be a finite number"));
            }
        }
    }
    let m = &fit.metrics;
    let named = [
        ("metrics.condition_number", m.condition_number),
        ("metrics.scaled_condition_number", m.scaled_condition_number),
        ("metrics.de.r2", m.de.r2),
        ("metrics.de.rms", m.de.rms),
        ("metrics.de.max_abs", m.de.max_abs),
        ("metrics.dv.r2", m.dv.r2),
        ("metrics.dv.rms", m.dv.rms),
        ("metrics.dv.max_abs", m.dv.max_abs),
        ("metrics.learnt_stiffness", m.learnt_stiffness),
        ("metrics.learnt_damping", m.learnt_damping),
    ];
    named.into_iter().find(|(_, x)| !x.is_finite()).map(|(name, x)| format!("{name} = {x}: must be a finite number"))
}

impl LinearFit {
    /// The model file text (pretty JSON, ending with a newline). Refuses non-finite values.
    pub fn to_json(&self) -> Result<String> {
        check_finite("model", self)?;
        let file = FileV1 {
            format: FORMAT.into(),
            version: VERSION,
            model: LINEAR.into(),
            training: self.training.clone(),
            coefficients: self.spring.coefficients,
            metrics: self.metrics,
        };
        Ok(serde_json::to_string_pretty(&file).expect("a model always serialises") + "\n")
    }

    /// Writes the model file atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = self.to_json().map_err(|e| match e {
            Error::Model(m) => Error::Model(format!("{}: {}", path.display(), m.trim_start_matches("model: "))),
            e => e,
        })?;
        crate::io::write_bytes_atomic(path, text.as_bytes())
    }

    /// Reads and checks a model file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = crate::io::read_to_string(path)?;
        Self::from_json(&text, &path.display().to_string())
    }

    /// Parses and checks model file text. `origin` names the source in error messages.
    pub fn from_json(text: &str, origin: &str) -> Result<Self> {
        let value: Value = serde_json::from_str(text).map_err(|e| {
            let has_token = |t: &str| text.contains(t);
            if has_token("NaN") || has_token("Infinity") {
                fail(origin, format!("contains NaN or Infinity, which JSON does not allow: coefficients and metrics must be finite numbers ({e})"))
            } else {
                fail(origin, format!("not valid JSON: {e}"))
            }
        })?;
        let obj = value.as_object().ok_or_else(|| fail(origin, "expected a JSON object"))?;
        let format = obj.get("format").ok_or_else(|| fail(origin, "missing field `format`"))?;
        if format.as_str() != Some(FORMAT) {
            return Err(fail(origin, format!("unknown format {format} (expected \"{FORMAT}\")")));
        }
        let version = obj.get("version").ok_or_else(|| fail(origin, "missing field `version`"))?;
        if version.as_u64() != Some(VERSION) {
            return Err(fail(origin, format!("unsupported version {version} (this regcloth reads version {VERSION})")));
        }
        if let Some(model) = obj.get("model") {
            if model.as_str() != Some(LINEAR) {
                return Err(fail(origin, format!("unknown model {model} (this regcloth knows \"{LINEAR}\")")));
            }
        }
        for key in ["training", "coefficients", "metrics"] {
            if !obj.contains_key(key) {
                return Err(fail(origin, format!("missing field `{key}`")));
            }
        }
        let training = obj["training"].as_object().ok_or_else(|| fail(origin, "`training` must be an object"))?;
        for key in TRAINING_FIELDS {
            if !training.contains_key(key) {
                return Err(fail(origin, format!("missing field `training.{key}`")));
            }
        }
        let rows = obj["coefficients"].as_array().filter(|r| r.len() == 2).ok_or_else(|| {
            fail(origin, "`coefficients` must be a 2x3 array: rows [de, dv], columns [intercept, e, v]")
        })?;
        for (r, row) in rows.iter().enumerate() {
            let row = row.as_array().filter(|c| c.len() == 3).ok_or_else(|| {
                fail(origin, format!("`coefficients[{r}]` must be an array of 3 numbers [intercept, e, v]"))
            })?;
            for (c, x) in row.iter().enumerate() {
                if !x.as_f64().is_some_and(f64::is_finite) {
                    return Err(fail(origin, format!("coefficients[{r}][{c}] = {x}: must be a finite number")));
                }
            }
        }
        let file: FileV1 = serde_json::from_value(value).map_err(|e| fail(origin, e))?;
        file.training.check().map_err(|e| fail(origin, training_field(e)))?;
        let spring = LinearSpring { coefficients: file.coefficients, frame: file.training.frame() };
        let fit = LinearFit { spring, training: file.training, metrics: file.metrics };
        check_finite(origin, &fit)?;
        Ok(fit)
    }
}
