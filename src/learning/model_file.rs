//! The model file: versioned JSON, tagged by the kind of model it holds. See
//! `docs/model-format.md`.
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
//! # Layout
//!
//! Every file has the common fields `format`, `version`, `model` (the kind tag, default
//! `"linear"`) and `training` (the settings of the training data, a [`TrainingInfo`]). The
//! other top-level fields are the kind's payload, which the kind's loader parses: for
//! [`LINEAR`], `coefficients` and `metrics` (a [`LinearFit`]). The kinds this regcloth reads
//! are the registry [`KINDS`]; [`load`] reads a file of any of them into a [`LoadedModel`].
//!
//! # Checks
//!
//! Loading checks, in this order, and names the problem: valid JSON (and no `NaN`/`Infinity`
//! tokens, which JSON does not have), `format`, `version`, `model`, the required fields (by
//! their dotted path, e.g. `training.dt`), unknown fields, the values of the training
//! settings, then the payload (for a linear model: a 2×3 array of finite coefficients, then
//! finite metrics). Floats are written with the shortest representation that reads back to the
//! same bits, so a save/load round trip is exact.

use super::dataset::{training_field, TrainingInfo};
use super::ols::{FitMetrics, LinearFit};
use super::{LinearSpring, SpringModel, TrainingFrame};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::path::Path;

/// The `"format"` of a model file.
pub const FORMAT: &str = "regcloth-model";
/// The `"version"` written, and the only one read.
pub const VERSION: u64 = 1;
/// The `"model"` kind of a linear learnt spring.
pub const LINEAR: &str = "linear";

/// The fields every model file has, whatever its kind, in the order they are written.
const COMMON_FIELDS: [&str; 4] = ["format", "version", "model", "training"];

/// Required fields of `"training"`.
const TRAINING_FIELDS: [&str; 9] =
    ["stiffness", "damping", "dt", "mass", "rest_length", "stretches", "steps", "noise", "seed"];

/// The loader of a kind's payload: the file's object without the common fields, the training
/// settings, and the origin that error messages name.
pub type LoadFn =
    fn(payload: Map<String, Value>, training: &TrainingInfo, origin: &str) -> Result<Box<dyn SpringModel>>;

/// One kind of model a file can hold: its `"model"` tag, its payload's top-level fields and
/// its loader.
#[derive(Debug, Clone, Copy)]
pub struct ModelKind {
    /// The `"model"` tag of the kind's files.
    pub name: &'static str,
    /// The top-level fields of the kind's payload, all required, in the order written.
    pub fields: &'static [&'static str],
    /// Parses the payload (the file's object without the common fields) of a file trained
    /// with `training`; `origin` names the source in error messages.
    pub load: LoadFn,
}

/// The model kinds this regcloth reads, keyed by the file's `"model"` tag.
pub const KINDS: &[ModelKind] = &[ModelKind { name: LINEAR, fields: &LINEAR_FIELDS, load: load_linear }];

/// The payload fields of a [`LINEAR`] model.
const LINEAR_FIELDS: [&str; 2] = ["coefficients", "metrics"];

/// The kind named `name`, if this regcloth knows it.
#[must_use]
pub fn kind(name: &str) -> Option<&'static ModelKind> {
    KINDS.iter().find(|k| k.name == name)
}

/// A model read from a file: its kind, its training settings and the model.
pub struct LoadedModel {
    kind: &'static ModelKind,
    training: TrainingInfo,
    model: Box<dyn SpringModel>,
}

impl LoadedModel {
    /// The kind of the model (its file's `"model"` tag).
    #[must_use]
    pub fn kind(&self) -> &'static str {
        self.kind.name
    }

    /// The settings of the data the model was trained on.
    #[must_use]
    pub fn training(&self) -> &TrainingInfo {
        &self.training
    }

    /// The model.
    #[must_use]
    pub fn model(&self) -> &dyn SpringModel {
        self.model.as_ref()
    }

    /// The model, for a learnt stepper.
    #[must_use]
    pub fn into_model(self) -> Box<dyn SpringModel> {
        self.model
    }
}

impl std::fmt::Debug for LoadedModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoadedModel")
            .field("kind", &self.kind.name)
            .field("training", &self.training)
            .field("affine", &self.model.affine())
            .finish_non_exhaustive()
    }
}

impl SpringModel for LoadedModel {
    #[inline(always)]
    fn predict(&self, e: f64, v: f64) -> [f64; 2] {
        self.model.predict(e, v)
    }

    fn frame(&self) -> TrainingFrame {
        self.model.frame()
    }

    fn affine(&self) -> Option<LinearSpring> {
        self.model.affine()
    }

    fn predict_batch(&self, e: &[f64], v: &[f64], de: &mut [f64], dv: &mut [f64]) {
        self.model.predict_batch(e, v, de, dv);
    }
}

/// Reads and checks a model file of any kind in [`KINDS`].
pub fn load(path: &Path) -> Result<LoadedModel> {
    let text = crate::io::read_to_string(path)?;
    from_json(&text, &path.display().to_string())
}

/// Parses and checks model file text of any kind in [`KINDS`]. `origin` names the source in
/// error messages.
pub fn from_json(text: &str, origin: &str) -> Result<LoadedModel> {
    let (kind, training, payload) = read_common(text, origin)?;
    let model = (kind.load)(payload, &training, origin)?;
    Ok(LoadedModel { kind, training, model })
}

/// The file text of a model of `kind` trained with `training`: the common fields, then the
/// payload (pretty JSON, ending with a newline).
fn file_text<P: Serialize>(kind: &str, training: &TrainingInfo, payload: &P) -> String {
    #[derive(Serialize)]
    struct File<'a, P> {
        format: &'a str,
        version: u64,
        model: &'a str,
        training: &'a TrainingInfo,
        #[serde(flatten)]
        payload: &'a P,
    }
    let file = File { format: FORMAT, version: VERSION, model: kind, training, payload };
    serde_json::to_string_pretty(&file).expect("a model always serialises") + "\n"
}

fn fail(origin: &str, msg: impl std::fmt::Display) -> Error {
    Error::Model(format!("{origin}: {msg}"))
}

/// `a`, `b` and `c` as serde lists expected fields: "`a`", "`a` or `b`", "one of `a`, `b`, `c`".
fn expected_fields(fields: &[&str]) -> String {
    let quoted: Vec<String> = fields.iter().map(|f| format!("`{f}`")).collect();
    match quoted.as_slice() {
        [] => "there are no fields".into(),
        [a] => format!("expected {a}"),
        [a, b] => format!("expected {a} or {b}"),
        all => format!("expected one of {}", all.join(", ")),
    }
}

/// The common part of a file: checks it and returns the kind, the training settings and the
/// payload (the object without the common fields), for the kind's loader.
fn read_common(text: &str, origin: &str) -> Result<(&'static ModelKind, TrainingInfo, Map<String, Value>)> {
    let value: Value = serde_json::from_str(text).map_err(|e| {
        let has_token = |t: &str| text.contains(t);
        if has_token("NaN") || has_token("Infinity") {
            fail(origin, format!("contains NaN or Infinity, which JSON does not allow: coefficients and metrics must be finite numbers ({e})"))
        } else {
            fail(origin, format!("not valid JSON: {e}"))
        }
    })?;
    let Value::Object(mut obj) = value else { return Err(fail(origin, "expected a JSON object")) };
    let format = obj.get("format").ok_or_else(|| fail(origin, "missing field `format`"))?;
    if format.as_str() != Some(FORMAT) {
        return Err(fail(origin, format!("unknown format {format} (expected \"{FORMAT}\")")));
    }
    let version = obj.get("version").ok_or_else(|| fail(origin, "missing field `version`"))?;
    if version.as_u64() != Some(VERSION) {
        return Err(fail(origin, format!("unsupported version {version} (this regcloth reads version {VERSION})")));
    }
    let kind = match obj.get("model") {
        None => kind(LINEAR).expect("the linear kind is registered"),
        Some(model) => model.as_str().and_then(kind).ok_or_else(|| {
            let known: Vec<String> = KINDS.iter().map(|k| format!("\"{}\"", k.name)).collect();
            fail(origin, format!("unknown model {model} (this regcloth knows {})", known.join(", ")))
        })?,
    };
    for key in std::iter::once("training").chain(kind.fields.iter().copied()) {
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
    let known = |key: &str| COMMON_FIELDS.contains(&key) || kind.fields.contains(&key);
    if let Some(key) = obj.keys().find(|k| !known(k)) {
        let all: Vec<&str> = COMMON_FIELDS.iter().chain(kind.fields).copied().collect();
        return Err(fail(origin, format!("unknown field `{key}`, {}", expected_fields(&all))));
    }
    let training = obj.remove("training").expect("checked above");
    let training: TrainingInfo = serde_json::from_value(training.clone())
        .map_err(|e| fail(origin, shape_error(&training, &training_template(), "training", e)))?;
    training.check().map_err(|e| fail(origin, training_field(e)))?;
    for key in COMMON_FIELDS {
        obj.remove(key);
    }
    Ok((kind, training, obj))
}

/// A value of every field of [`TrainingInfo`], as JSON: the shape a file's `training` must have.
fn training_template() -> Value {
    let t = TrainingInfo {
        stiffness: 0.0,
        damping: 0.0,
        dt: 0.0,
        mass: 0.0,
        rest_length: 0.0,
        stretches: vec![0.0],
        steps: 0,
        noise: 0.0,
        seed: 0,
    };
    serde_json::to_value(t).expect("plain data")
}

/// A value of every field of [`FitMetrics`], as JSON: the shape a file's `metrics` must have.
fn metrics_template() -> Value {
    let output = crate::learning::ols::OutputMetrics { r2: 0.0, rms: 0.0, max_abs: 0.0 };
    let m = FitMetrics {
        samples: 0,
        solver: crate::learning::ols::Solver::Qr,
        condition_number: 0.0,
        scaled_condition_number: 0.0,
        de: output,
        dv: output,
        learnt_stiffness: 0.0,
        learnt_damping: 0.0,
    };
    serde_json::to_value(m).expect("plain data")
}

/// The error of a value that did not deserialize, naming the path of the first field whose
/// JSON type differs from `template` (`metrics.de: must be an object ...`) rather than a Rust
/// type; `err`, with any `struct NAME` removed, where the shapes agree.
fn shape_error(value: &Value, template: &Value, path: &str, err: serde_json::Error) -> String {
    if let Some(m) = mismatch(value, template, path) {
        return m;
    }
    let text = err.to_string();
    let text = match text.find("expected struct ") {
        Some(at) => {
            let rest = &text[at + "expected struct ".len()..];
            let end = rest.find(|c: char| !c.is_alphanumeric()).unwrap_or(rest.len());
            format!("{}expected an object{}", &text[..at], &rest[end..])
        }
        None => text,
    };
    format!("`{path}`: {text}")
}

/// The first place where `value` has another JSON type than `template`, as a message naming its
/// path; fields missing from or unknown to `template` are left to the deserializer.
fn mismatch(value: &Value, template: &Value, path: &str) -> Option<String> {
    let kind = |v: &Value| match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    };
    let shown = |v: &Value| {
        let t = v.to_string();
        if t.len() > 40 {
            format!("{}…", &t[..t.char_indices().nth(40).map_or(t.len(), |(i, _)| i)])
        } else {
            t
        }
    };
    match (template, value) {
        (Value::Object(t), Value::Object(v)) => {
            t.iter().find_map(|(k, tv)| v.get(k).and_then(|vv| mismatch(vv, tv, &format!("{path}.{k}"))))
        }
        (Value::Object(t), other) => {
            let fields: Vec<&str> = t.keys().map(String::as_str).collect();
            Some(format!("`{path}` = {}: must be an object with the fields {}", shown(other), fields.join(", ")))
        }
        (Value::Array(t), Value::Array(v)) => {
            let item = t.first()?;
            v.iter().enumerate().find_map(|(i, vv)| mismatch(vv, item, &format!("{path}[{i}]")))
        }
        (Value::Null, _) => None,
        (t, v) if kind(t) == kind(v) => None,
        (t, v) => Some(format!("`{path}` = {}: must be {}, not {}", shown(v), kind(t), kind(v))),
    }
}

/// The payload of a [`LINEAR`] model file.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LinearPayload {
    coefficients: [[f64; 3]; 2],
    metrics: FitMetrics,
}

/// The [`ModelKind::load`] of [`LINEAR`].
fn load_linear(payload: Map<String, Value>, training: &TrainingInfo, origin: &str) -> Result<Box<dyn SpringModel>> {
    Ok(Box::new(linear_fit(payload, training, origin)?))
}

/// Parses and checks the payload of a [`LINEAR`] model file.
fn linear_fit(payload: Map<String, Value>, training: &TrainingInfo, origin: &str) -> Result<LinearFit> {
    let rows = payload["coefficients"]
        .as_array()
        .filter(|r| r.len() == 2)
        .ok_or_else(|| fail(origin, "`coefficients` must be a 2x3 array: rows [de, dv], columns [intercept, e, v]"))?;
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
    let metrics = payload.get("metrics").cloned().unwrap_or(Value::Null);
    let file: LinearPayload = serde_json::from_value(Value::Object(payload))
        .map_err(|e| fail(origin, shape_error(&metrics, &metrics_template(), "metrics", e)))?;
    let spring = LinearSpring { coefficients: file.coefficients, frame: training.frame() };
    let fit = LinearFit { spring, training: training.clone(), metrics: file.metrics };
    match fit.non_finite_field() {
        Some(msg) => Err(fail(origin, msg)),
        None => Ok(fit),
    }
}

impl LinearFit {
    /// The model file text (pretty JSON, ending with a newline). Refuses non-finite values.
    pub fn to_json(&self) -> Result<String> {
        if let Some(msg) = self.non_finite_field() {
            return Err(fail("model", msg));
        }
        let payload = LinearPayload { coefficients: self.spring.coefficients, metrics: self.metrics };
        Ok(file_text(LINEAR, &self.training, &payload))
    }

    /// Writes the model file atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = self.to_json().map_err(|e| match e {
            Error::Model(m) => Error::Model(format!("{}: {}", path.display(), m.trim_start_matches("model: "))),
            e => e,
        })?;
        crate::io::write_bytes_atomic(path, text.as_bytes())
    }

    /// Reads and checks a model file of the [`LINEAR`] kind.
    pub fn load(path: &Path) -> Result<Self> {
        let text = crate::io::read_to_string(path)?;
        Self::from_json(&text, &path.display().to_string())
    }

    /// Parses and checks model file text of the [`LINEAR`] kind. `origin` names the source in
    /// error messages.
    pub fn from_json(text: &str, origin: &str) -> Result<Self> {
        let (kind, training, payload) = read_common(text, origin)?;
        if kind.name != LINEAR {
            return Err(fail(origin, format!("holds a \"{}\" model, not a \"{LINEAR}\" one", kind.name)));
        }
        linear_fit(payload, &training, origin)
    }
}
