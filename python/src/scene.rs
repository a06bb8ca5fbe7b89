//! `regcloth.Scene`, `regcloth.scenes()` and `regcloth.load_scene()`: a scene description and
//! its overrides, built into a system exactly as the command line's scene flags build it
//! (`--dt`, `--substeps`, `--stiffness`, `--damping`).

use crate::{invalid, IntoPy};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use regcloth::scene::{self, builtin, SceneSpec};
use regcloth::System;
use std::path::{Path, PathBuf};

/// A scene: the structure (a built-in generator or explicit particles and springs), gravity and
/// the time settings, with optional stiffness and damping overrides for every spring.
///
/// Change a field by assigning it (`scene.dt = 5e-4`); each assignment is checked at once and
/// raises ``ValueError`` naming the field and the value. A ``Simulation`` builds its system from
/// the scene as it is when the simulation is made; later changes do not affect it.
#[pyclass(module = "regcloth", from_py_object)]
#[derive(Clone)]
pub struct Scene {
    pub(crate) spec: SceneSpec,
    /// Override of every spring's stiffness, N/m (`--stiffness`).
    pub(crate) stiffness: Option<f64>,
    /// Override of every spring's damping, N·s/m (`--damping`).
    pub(crate) damping: Option<f64>,
    /// The file the scene was read from, which build errors name (as the command line does).
    pub(crate) file: Option<PathBuf>,
}

impl Scene {
    /// The system, as `SceneArgs::load` of the command line builds it: time settings checked,
    /// the structure built, then the stiffness and damping overrides applied.
    pub(crate) fn build(&self, py: Python<'_>) -> PyResult<System> {
        let named = |e: regcloth::Error| {
            let err = crate::to_py(py, e);
            match &self.file {
                Some(path) => {
                    let text = format!("scene {}: {}", path.display(), err.value(py));
                    PyErr::from_type(err.get_type(py), text)
                }
                None => err,
            }
        };
        self.spec.check_time().map_err(named)?;
        let mut system = self.spec.build().map_err(named)?;
        system.set_spring_parameters(self.stiffness, self.damping).py_err(py)?;
        Ok(system)
    }

    fn from_spec(spec: SceneSpec, file: Option<PathBuf>) -> Self {
        Scene { spec, stiffness: None, damping: None, file }
    }

    /// The scene's own stiffness (or damping, with `damping`) when all its springs share one.
    fn uniform(&self, damping: bool) -> Option<f64> {
        let s = &self.spec;
        let pick = |k: f64, c: f64| if damping { c } else { k };
        if let Some(c) = &s.cloth {
            return Some(pick(c.stiffness, c.damping));
        }
        if let Some(r) = &s.rope {
            return Some(pick(r.stiffness, r.damping));
        }
        if let Some(p) = &s.spring1d {
            return Some(pick(p.stiffness, p.damping));
        }
        let mut values = s.springs.iter().map(|sp| pick(sp.stiffness, sp.damping));
        let first = values.next()?;
        values.all(|v| v == first).then_some(first)
    }

    /// The spec with the overrides written into it, so that its TOML builds the same system.
    fn spec_with_overrides(&self) -> SceneSpec {
        let mut s = self.spec.clone();
        if let Some(k) = self.stiffness {
            s.cloth.iter_mut().for_each(|c| c.stiffness = k);
            s.rope.iter_mut().for_each(|r| r.stiffness = k);
            s.spring1d.iter_mut().for_each(|p| p.stiffness = k);
            s.springs.iter_mut().for_each(|sp| sp.stiffness = k);
        }
        if let Some(c) = self.damping {
            s.cloth.iter_mut().for_each(|x| x.damping = c);
            s.rope.iter_mut().for_each(|r| r.damping = c);
            s.spring1d.iter_mut().for_each(|p| p.damping = c);
            s.springs.iter_mut().for_each(|sp| sp.damping = c);
        }
        s
    }
}

/// `value` checked as a spring stiffness or damping override, with the library's message.
fn spring_parameter(field: &str, value: Option<f64>) -> PyResult<Option<f64>> {
    match value {
        Some(v) if !(v.is_finite() && v >= 0.0) => Err(invalid(field, v, "must be a non-negative finite number")),
        v => Ok(v),
    }
}

#[pymethods]
impl Scene {
    /// Parses a TOML scene (the format of ``regcloth scenes --dump NAME``); raises
    /// ``ValueError`` naming the bad key or value.
    #[staticmethod]
    fn from_toml(py: Python<'_>, text: &str) -> PyResult<Self> {
        let spec = SceneSpec::from_toml(text, Path::new("<string>")).py_err(py)?;
        Ok(Scene::from_spec(spec, None))
    }

    /// The TOML text of the scene, with the stiffness and damping overrides written into its
    /// springs: ``Scene.from_toml(scene.to_toml())`` builds the same system.
    fn to_toml(&self) -> String {
        self.spec_with_overrides().to_toml()
    }

    /// A copy; changing it leaves this scene as it is.
    fn copy(&self) -> Self {
        self.clone()
    }

    fn __copy__(&self) -> Self {
        self.clone()
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.clone()
    }

    fn __repr__(&self) -> String {
        let mut s = format!(
            "Scene(name={:?}, dt={:?}, substeps={}, frames={}",
            self.spec.name, self.spec.dt, self.spec.substeps, self.spec.frames
        );
        if let Some(k) = self.stiffness {
            s.push_str(&format!(", stiffness={k:?}"));
        }
        if let Some(c) = self.damping {
            s.push_str(&format!(", damping={c:?}"));
        }
        s + ")"
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.spec_with_overrides() == other.spec_with_overrides()
    }

    /// The scene's short name.
    #[getter]
    fn name(&self) -> String {
        self.spec.name.clone()
    }

    #[setter]
    fn set_name(&mut self, name: String) {
        self.spec.name = name;
    }

    /// One line describing the scene.
    #[getter]
    fn description(&self) -> String {
        self.spec.description.clone()
    }

    /// Time step of one substep, s (positive).
    #[getter]
    fn dt(&self) -> f64 {
        self.spec.dt
    }

    #[setter]
    fn set_dt(&mut self, py: Python<'_>, dt: f64) -> PyResult<()> {
        regcloth::spring_model::check_step(dt).py_err(py)?;
        self.spec.dt = dt;
        Ok(())
    }

    /// Substeps per frame (at least 1): ``Simulation.run_frames`` and ``record`` run this many
    /// steps per frame.
    #[getter]
    fn substeps(&self) -> usize {
        self.spec.substeps
    }

    #[setter]
    fn set_substeps(&mut self, substeps: usize) -> PyResult<()> {
        if substeps == 0 {
            return Err(invalid("substeps", 0, "must be at least 1"));
        }
        self.spec.substeps = substeps;
        Ok(())
    }

    /// Frames of the scene's default run (``regcloth simulate`` without ``--frames``).
    #[getter]
    fn frames(&self) -> usize {
        self.spec.frames
    }

    #[setter]
    fn set_frames(&mut self, frames: usize) {
        self.spec.frames = frames;
    }

    /// Time between frames, ``dt * substeps``, s.
    #[getter]
    fn frame_dt(&self) -> f64 {
        self.spec.frame_dt()
    }

    /// Gravity acceleration ``(x, y, z)``, m/s².
    #[getter]
    fn gravity(&self) -> (f64, f64, f64) {
        let [x, y, z] = self.spec.gravity;
        (x, y, z)
    }

    #[setter]
    fn set_gravity(&mut self, g: (f64, f64, f64)) -> PyResult<()> {
        for (axis, v) in ["gravity[0]", "gravity[1]", "gravity[2]"].iter().zip([g.0, g.1, g.2]) {
            if !v.is_finite() {
                return Err(invalid(axis, v, "must be a finite number"));
            }
        }
        self.spec.gravity = [g.0, g.1, g.2];
        Ok(())
    }

    /// Stiffness of every spring, N/m: the override if one is set, else the scene's own when
    /// all its springs share one (``None`` otherwise). Assign a number to override every
    /// spring (``--stiffness``), ``None`` to remove the override.
    #[getter]
    fn stiffness(&self) -> Option<f64> {
        self.stiffness.or_else(|| self.uniform(false))
    }

    #[setter]
    fn set_stiffness(&mut self, k: Option<f64>) -> PyResult<()> {
        self.stiffness = spring_parameter("stiffness", k)?;
        Ok(())
    }

    /// Damping of every spring, N·s/m; see ``stiffness`` (``--damping``).
    #[getter]
    fn damping(&self) -> Option<f64> {
        self.damping.or_else(|| self.uniform(true))
    }

    #[setter]
    fn set_damping(&mut self, c: Option<f64>) -> PyResult<()> {
        self.damping = spring_parameter("damping", c)?;
        Ok(())
    }

    /// Number of particles of the built system (builds it: raises ``ValueError`` for an
    /// invalid scene).
    #[getter]
    fn particles(&self, py: Python<'_>) -> PyResult<usize> {
        Ok(self.build(py)?.len())
    }
}

/// The built-in scenes: a dict from each name to its one-line description, in listing order.
#[pyfunction]
fn scenes(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    for name in builtin::NAMES {
        let spec = builtin::get(name).expect("every listed built-in scene exists");
        d.set_item(name, spec.description)?;
    }
    Ok(d)
}

/// A built-in scene by name (see ``scenes()``), or a TOML scene file by path.
#[pyfunction]
fn load_scene(py: Python<'_>, name_or_path: PathBuf) -> PyResult<Scene> {
    let text = name_or_path.to_string_lossy().into_owned();
    let spec = scene::load(&text).py_err(py)?;
    let file = (builtin::get(&text).is_none() && name_or_path.exists()).then_some(name_or_path);
    Ok(Scene::from_spec(spec, file))
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Scene>()?;
    m.add_function(wrap_pyfunction!(scenes, m)?)?;
    m.add_function(wrap_pyfunction!(load_scene, m)?)?;
    Ok(())
}

/// The scene of a `scene=` argument that is a name or a path rather than a ``Scene``.
pub(crate) fn load(py: Python<'_>, name_or_path: &Bound<'_, PyAny>) -> PyResult<Scene> {
    let path: PathBuf = name_or_path.extract().map_err(|_| {
        pyo3::exceptions::PyTypeError::new_err("scene must be a regcloth.Scene, a built-in scene name or a path")
    })?;
    load_scene(py, path)
}
