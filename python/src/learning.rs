//! `regcloth.generate`, `regcloth.fit` and `regcloth.Model`: training data from the 1D
//! reference spring, the least-squares fit, and learnt spring models (fitted here, loaded from a
//! model file, or built from coefficients fitted elsewhere, e.g. by scikit-learn).
//!
//! A model's coefficients follow the model file: `coefficients[row] = [intercept, coef_e,
//! coef_v]` for the rows `[Δe, Δv]`, so scikit-learn's `LinearRegression` fitted on
//! `X = [e, v]`, `Y = [Δe, Δv]` gives `coef_` (the `(2, 2)` block) and `intercept_`.

use crate::simulation::flatten_rows;
use crate::{dict, float_array, guard, invalid, IntoPy};
use numpy::ndarray::{Array2, ArrayView2, Ix2};
use numpy::{PyArray1, PyArray2, ToPyArray};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use regcloth::learning::{
    self, generate_one, Dataset, Fit, FitMetrics, GenerateSettings, LinearFit, LinearSpring, OlsSettings,
    OutputMetrics, SpringModel, TrainingFrame, TrainingInfo,
};
use regcloth::stepper::registry::SharedModel;
use regcloth::System;
use std::path::PathBuf;
use std::sync::Arc;

/// A learnt spring: predicts the change ``(Δe, Δv)`` of the 1D training spring over one step
/// from its state ``(e, v)``, and drives the learnt steppers (``Simulation(scene, model=m)``).
#[pyclass(module = "regcloth", frozen)]
pub struct Model {
    model: SharedModel,
    /// The fitted linear model, when the model is one (the only kind a file can hold today).
    linear: Option<LinearFit>,
    training: TrainingInfo,
    kind: &'static str,
}

impl Model {
    /// The model, shared with the steppers built from it.
    pub(crate) fn shared(&self) -> SharedModel {
        Arc::clone(&self.model)
    }

    fn from_linear(fit: LinearFit) -> Self {
        let training = fit.training.clone();
        Model { model: Arc::new(fit.clone()), linear: Some(fit), training, kind: learning::model_file::LINEAR }
    }

    fn from_loaded(py: Python<'_>, loaded: learning::LoadedModel, text: &str, origin: &str) -> PyResult<Self> {
        if loaded.kind() == learning::model_file::LINEAR {
            return Ok(Model::from_linear(LinearFit::from_json(text, origin).py_err(py)?));
        }
        let (kind, training) = (loaded.kind(), loaded.training().clone());
        Ok(Model { model: Arc::from(loaded.into_model()), linear: None, training, kind })
    }
}

/// The training settings of a `training=` dict: the paper's defaults (k = 100 N/m, c = 1 N·s/m,
/// Δt = 0.01 s, m = 1 kg, L = 1 m, ...) with the dict's keys over them, checked.
fn training_info(py: Python<'_>, training: Option<&Bound<'_, PyDict>>) -> PyResult<TrainingInfo> {
    let mut info = GenerateSettings::default().info(regcloth::scene::builtin::PAPER_STIFFNESS);
    if let Some(d) = training {
        for (key, value) in d.iter() {
            let key: String = key.extract()?;
            let bad = |_| {
                invalid(
                    &format!("training[{key:?}]"),
                    value.repr().map_or(String::new(), |r| r.to_string()),
                    "has the wrong type",
                )
            };
            match key.as_str() {
                "stiffness" => info.stiffness = value.extract().map_err(bad)?,
                "damping" => info.damping = value.extract().map_err(bad)?,
                "dt" => info.dt = value.extract().map_err(bad)?,
                "mass" => info.mass = value.extract().map_err(bad)?,
                "rest_length" => info.rest_length = value.extract().map_err(bad)?,
                "stretches" => info.stretches = value.extract().map_err(bad)?,
                "steps" => info.steps = value.extract().map_err(bad)?,
                "noise" => info.noise = value.extract().map_err(bad)?,
                "seed" => info.seed = value.extract().map_err(bad)?,
                _ => return Err(invalid(
                    "training",
                    format!("{key:?}"),
                    "unknown key; expected stiffness, damping, dt, mass, rest_length, stretches, steps, noise or seed",
                )),
            }
        }
    }
    info.check().py_err(py)?;
    Ok(info)
}

/// A training info as a dict (the `"training"` section of a model file).
fn training_dict<'py>(py: Python<'py>, t: &TrainingInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = dict(
        py,
        &[
            ("stiffness", t.stiffness),
            ("damping", t.damping),
            ("dt", t.dt),
            ("mass", t.mass),
            ("rest_length", t.rest_length),
            ("noise", t.noise),
        ],
    )?;
    d.set_item("stretches", t.stretches.clone())?;
    d.set_item("steps", t.steps)?;
    d.set_item("seed", t.seed)?;
    Ok(d)
}

/// A data set as a dict of arrays.
fn dataset_dict<'py>(py: Python<'py>, data: &Dataset) -> PyResult<Bound<'py, PyDict>> {
    let column = |c: usize| -> Vec<f64> { data.samples.iter().map(|s| s[c]).collect() };
    let n = data.samples.len();
    let d = PyDict::new(py);
    for (c, name) in ["e", "v", "de", "dv"].into_iter().enumerate() {
        d.set_item(name, PyArray1::from_vec(py, column(c)))?;
    }
    let pairs = |a: usize| -> Vec<f64> { data.samples.iter().flat_map(|s| [s[a], s[a + 1]]).collect() };
    d.set_item("X", PyArray2::from_owned_array(py, Array2::from_shape_vec((n, 2), pairs(0)).expect("2 columns")))?;
    d.set_item("Y", PyArray2::from_owned_array(py, Array2::from_shape_vec((n, 2), pairs(2)).expect("2 columns")))?;
    d.set_item("training", training_dict(py, &data.info)?)?;
    Ok(d)
}

/// Training data of the 1D reference spring (``regcloth generate``): one particle of mass
/// ``mass`` on a spring of stiffness ``stiffness`` to a fixed anchor, stepped by semi-implicit
/// Euler from each initial stretch for ``steps`` steps. Returns a dict of arrays: ``e``, ``v``,
/// ``de``, ``dv`` (``(N,)`` each), ``X = [e, v]`` and ``Y = [de, dv]`` (``(N, 2)`` each), and
/// ``training`` (the settings, for ``fit`` and ``Model.linear``). A list of stiffnesses gives a
/// list of such dicts.
#[pyfunction]
#[pyo3(signature = (stiffness=100.0_f64.into(), *, damping=1.0, dt=0.01, mass=1.0, rest_length=1.0,
    stretches=None, steps=500, noise=0.0, seed=0))]
#[allow(clippy::too_many_arguments)]
fn generate<'py>(
    py: Python<'py>,
    stiffness: StiffnessArg,
    damping: f64,
    dt: f64,
    mass: f64,
    rest_length: f64,
    stretches: Option<Vec<f64>>,
    steps: usize,
    noise: f64,
    seed: u64,
) -> PyResult<Bound<'py, PyAny>> {
    let mut settings = GenerateSettings { damping, dt, mass, rest_length, steps, noise, seed, ..Default::default() };
    if let Some(s) = stretches {
        settings.stretches = s;
    }
    guard(|| match stiffness {
        StiffnessArg::One(k) => {
            let info = settings.info(k);
            let data = py.detach(|| generate_one(&info)).py_err(py)?;
            Ok(dataset_dict(py, &data)?.into_any())
        }
        StiffnessArg::Many(ks) => {
            settings.stiffness = ks;
            let sets = py.detach(|| learning::generate(&settings)).py_err(py)?;
            let list = PyList::empty(py);
            for d in &sets {
                list.append(dataset_dict(py, d)?)?;
            }
            Ok(list.into_any())
        }
    })
}

/// One stiffness or a list of them.
#[derive(FromPyObject)]
enum StiffnessArg {
    One(f64),
    Many(Vec<f64>),
}

impl From<f64> for StiffnessArg {
    fn from(k: f64) -> Self {
        StiffnessArg::One(k)
    }
}

/// `[e, v, Δe, Δv]` samples from `X` and `Y`, `(N, 2)` each.
fn samples(x: ArrayView2<'_, f64>, y: ArrayView2<'_, f64>) -> PyResult<Vec<[f64; 4]>> {
    if x.ncols() != 2 {
        return Err(invalid("X", format!("an array of shape {:?}", x.dim()), "must have shape (N, 2): columns e, v"));
    }
    if y.dim() != (x.nrows(), 2) {
        return Err(invalid(
            "Y",
            format!("an array of shape {:?}", y.dim()),
            &format!("must have shape ({}, 2): columns de, dv, one row per row of X", x.nrows()),
        ));
    }
    Ok(x.outer_iter().zip(y.outer_iter()).map(|(a, b)| [a[0], a[1], b[0], b[1]]).collect())
}

/// Fits a learnt spring to samples ``X = [e, v]`` → ``Y = [de, dv]`` (``(N, 2)`` arrays) by
/// ordinary least squares with intercept (``regcloth fit``). ``training`` gives the settings of
/// the data (a dict as ``generate`` returns in ``"training"``; missing keys take the paper's
/// values): its ``dt``, ``mass`` and ``rest_length`` are the frame the model runs in.
#[pyfunction]
#[pyo3(signature = (X, Y, regressor="linear", *, training=None, solver="qr", scale_columns=true, rcond=1e-10))]
#[allow(non_snake_case, clippy::too_many_arguments)]
fn fit(
    py: Python<'_>,
    X: &Bound<'_, PyAny>,
    Y: &Bound<'_, PyAny>,
    regressor: &str,
    training: Option<&Bound<'_, PyDict>>,
    solver: &str,
    scale_columns: bool,
    rcond: f64,
) -> PyResult<Model> {
    if regressor != "linear" {
        return Err(invalid("regressor", regressor, "expected one of linear"));
    }
    let solver = solver.parse().py_err(py)?;
    let settings = OlsSettings { solver, scale_columns, rcond };
    let info = training_info(py, training)?;
    let (x, y) = (float_array::<Ix2>(X, "X")?, float_array::<Ix2>(Y, "Y")?);
    let data = Dataset { info, samples: samples(x.as_array(), y.as_array())? };
    guard(|| {
        let fitted = py.detach(|| settings.fit(&data)).py_err(py)?;
        Ok(Model::from_linear(fitted))
    })
}

/// The analytic linear spring of `system`'s springs, as `--model exact` builds it.
pub(crate) fn exact_model(system: &System, dt: f64) -> PyResult<SharedModel> {
    let sp = &system.springs;
    if sp.is_empty() {
        return Err(PyValueError::new_err("model=\"exact\" needs a scene with springs"));
    }
    let (k, c) = (sp.stiffness[0], sp.damping[0]);
    if !(sp.stiffness.iter().all(|&x| x == k) && sp.damping.iter().all(|&x| x == c)) {
        return Err(PyValueError::new_err(
            "model=\"exact\" needs springs that all share one stiffness and damping (set scene.stiffness and scene.damping)",
        ));
    }
    Ok(Arc::new(LinearSpring::analytic(k, c, TrainingFrame { dt, mass: 1.0, rest_length: 1.0 })))
}

/// The metrics of `spring` on the training data that `info` describes, as a fit computes them.
fn metrics_on_training(py: Python<'_>, spring: &LinearSpring, info: &TrainingInfo) -> PyResult<FitMetrics> {
    let data = py.detach(|| generate_one(info)).py_err(py)?;
    let settings = OlsSettings::default();
    let solution = learning::ols::solve(&data.samples, &settings).py_err(py)?;
    let [de, dv] = learning::ols::output_metrics(spring, &data.samples);
    Ok(FitMetrics {
        samples: data.samples.len(),
        solver: settings.solver,
        condition_number: solution.condition_number,
        scaled_condition_number: solution.scaled_condition_number,
        de,
        dv,
        learnt_stiffness: spring.stiffness(),
        learnt_damping: spring.damping(),
    })
}

fn output_dict<'py>(py: Python<'py>, m: &OutputMetrics) -> PyResult<Bound<'py, PyDict>> {
    dict(py, &[("r2", m.r2), ("rms", m.rms), ("max_abs", m.max_abs)])
}

#[pymethods]
impl Model {
    /// Reads a model file of any kind regcloth knows (``regcloth fit --out``).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let text = regcloth::io::read_to_string(&path).py_err(py)?;
        Model::from_json_text(py, &text, &path.display().to_string())
    }

    /// Parses model file text.
    #[staticmethod]
    #[pyo3(name = "from_json")]
    fn from_json_py(py: Python<'_>, text: &str) -> PyResult<Self> {
        Model::from_json_text(py, text, "<string>")
    }

    /// The model file text (JSON; floats round-trip exactly).
    fn to_json(&self, py: Python<'_>) -> PyResult<String> {
        match &self.linear {
            Some(fit) => fit.to_json().py_err(py),
            None => Err(PyValueError::new_err(format!("a \"{}\" model cannot be written by this regcloth", self.kind))),
        }
    }

    /// Writes the model file atomically.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        match &self.linear {
            Some(fit) => fit.save(&path).py_err(py),
            None => Err(PyValueError::new_err(format!("a \"{}\" model cannot be written by this regcloth", self.kind))),
        }
    }

    /// A linear model from coefficients fitted elsewhere. ``coefficients`` is either the
    /// ``(2, 3)`` array ``[[b_Δe, a_Δe_e, a_Δe_v], [b_Δv, a_Δv_e, a_Δv_v]]`` (intercept first),
    /// or the ``(2, 2)`` block of slopes with ``intercept`` ``(2,)`` beside it, which is
    /// scikit-learn's ``LinearRegression().fit(X, Y)`` with ``coef_`` and ``intercept_`` for
    /// ``X = [e, v]``, ``Y = [de, dv]``. ``training`` is the settings of the data (the
    /// ``"training"`` dict of ``generate``); the metrics are computed on that data regenerated.
    #[staticmethod]
    #[pyo3(signature = (coefficients, intercept=None, *, training=None))]
    fn linear(
        py: Python<'_>,
        coefficients: &Bound<'_, PyAny>,
        intercept: Option<Vec<f64>>,
        training: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let coefficients = float_array::<Ix2>(coefficients, "coefficients")?;
        let c = coefficients.as_array();
        let rows: [[f64; 3]; 2] = match (c.dim(), intercept) {
            ((2, 3), None) => [[c[[0, 0]], c[[0, 1]], c[[0, 2]]], [c[[1, 0]], c[[1, 1]], c[[1, 2]]]],
            ((2, 3), Some(_)) => {
                return Err(PyValueError::new_err(
                    "coefficients of shape (2, 3) hold the intercept already: leave intercept out",
                ))
            }
            ((2, 2), i) => {
                let i = i.unwrap_or_else(|| vec![0.0, 0.0]);
                if i.len() != 2 {
                    return Err(invalid("intercept", format!("{i:?}"), "must have 2 values: for de and dv"));
                }
                [[i[0], c[[0, 0]], c[[0, 1]]], [i[1], c[[1, 0]], c[[1, 1]]]]
            }
            (dim, _) => {
                return Err(invalid(
                    "coefficients",
                    format!("an array of shape {dim:?}"),
                    "must have shape (2, 3) ([intercept, e, v] per output) or (2, 2) with intercept",
                ))
            }
        };
        for (r, row) in rows.iter().enumerate() {
            for (k, x) in row.iter().enumerate() {
                if !x.is_finite() {
                    return Err(invalid(&format!("coefficients[{r}][{k}]"), x, "must be a finite number"));
                }
            }
        }
        let info = training_info(py, training)?;
        let spring = LinearSpring { coefficients: rows, frame: info.frame() };
        guard(|| {
            let metrics = metrics_on_training(py, &spring, &info)?;
            Ok(Model::from_linear(LinearFit { spring, training: info.clone(), metrics }))
        })
    }

    /// Predicts ``[de, dv]`` for each row ``[e, v]`` of ``X``: a new ``(N, 2)`` array.
    #[allow(non_snake_case)]
    fn predict<'py>(&self, py: Python<'py>, X: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let X = float_array::<Ix2>(X, "X")?;
        let x = X.as_array();
        if x.ncols() != 2 {
            return Err(invalid(
                "X",
                format!("an array of shape {:?}", x.dim()),
                "must have shape (N, 2): columns e, v",
            ));
        }
        let e: Vec<f64> = x.column(0).to_vec();
        let v: Vec<f64> = x.column(1).to_vec();
        let (mut de, mut dv) = (vec![0.0; e.len()], vec![0.0; e.len()]);
        let model = &self.model;
        guard(|| {
            py.detach(|| model.predict_batch(&e, &v, &mut de, &mut dv));
            Ok(())
        })?;
        let out = flatten_rows(&de, &dv);
        Ok(PyArray2::from_owned_array(py, Array2::from_shape_vec((e.len(), 2), out).expect("2 columns")))
    }

    /// The model's kind (its file's ``"model"`` tag), e.g. ``"linear"``.
    #[getter]
    fn kind(&self) -> &'static str {
        self.kind
    }

    /// The settings of the training data, as a dict.
    #[getter]
    fn training<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        training_dict(py, &self.training)
    }

    /// Time step the model was trained at, s: a learnt stepper runs only at this step.
    #[getter]
    fn dt(&self) -> f64 {
        self.model.frame().dt
    }

    /// The ``(2, 3)`` coefficients ``[intercept, e, v]`` of the rows ``[de, dv]`` (a new
    /// array), or ``None`` for a model that is not affine.
    #[getter]
    fn coefficients<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<f64>>> {
        let c = self.model.affine()?.coefficients;
        Some(Array2::from_shape_vec((2, 3), c.concat()).expect("2 x 3").to_pyarray(py))
    }

    /// The stiffness the model has learnt, ``-coef(dv, e) m / dt``, N/m (``None`` when not
    /// affine).
    #[getter]
    fn learnt_stiffness(&self) -> Option<f64> {
        self.model.affine().map(|a| a.stiffness())
    }

    /// The damping the model has learnt, ``-coef(dv, v) m / dt``, N·s/m.
    #[getter]
    fn learnt_damping(&self) -> Option<f64> {
        self.model.affine().map(|a| a.damping())
    }

    /// The fit's metrics (``samples``, ``solver``, ``condition_number``,
    /// ``scaled_condition_number``, ``de`` and ``dv`` with ``r2``, ``rms``, ``max_abs``,
    /// ``learnt_stiffness``, ``learnt_damping``), or ``None``.
    #[getter]
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(fit) = &self.linear else { return Ok(None) };
        let m = &fit.metrics;
        let d = dict(
            py,
            &[
                ("condition_number", m.condition_number),
                ("scaled_condition_number", m.scaled_condition_number),
                ("learnt_stiffness", m.learnt_stiffness),
                ("learnt_damping", m.learnt_damping),
            ],
        )?;
        d.set_item("samples", m.samples)?;
        d.set_item("solver", m.solver.name())?;
        d.set_item("de", output_dict(py, &m.de)?)?;
        d.set_item("dv", output_dict(py, &m.dv)?)?;
        Ok(Some(d))
    }

    fn __repr__(&self) -> String {
        match self.model.affine() {
            Some(a) => format!(
                "Model(kind={:?}, dt={:?}, learnt_stiffness={:?}, learnt_damping={:?})",
                self.kind,
                a.frame.dt,
                a.stiffness(),
                a.damping()
            ),
            None => format!("Model(kind={:?}, dt={:?})", self.kind, self.model.frame().dt),
        }
    }
}

impl Model {
    fn from_json_text(py: Python<'_>, text: &str, origin: &str) -> PyResult<Self> {
        let loaded = learning::model_file::from_json(text, origin).py_err(py)?;
        Model::from_loaded(py, loaded, text, origin)
    }
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Model>()?;
    m.add_function(wrap_pyfunction!(generate, m)?)?;
    m.add_function(wrap_pyfunction!(fit, m)?)?;
    Ok(())
}
