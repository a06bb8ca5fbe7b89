//! `regcloth.Simulation`: a system, a stepper and its time step, stepped from Python.
//!
//! The stepper is chosen as the command line chooses it (`--integrator NAME`, or
//! `--model M --assembly NAME`, from the one stepper registry), the system is built as its scene
//! flags build it, and frames are run by the library's [`regcloth::Simulation::run`]: a run from
//! Python gives the bits of the same run of `regcloth simulate`.
//!
//! Each frame runs with the interpreter released; between frames the call checks for signals,
//! so Ctrl-C raises `KeyboardInterrupt` after the frame in progress (the simulation keeps the
//! state of the last whole frame... and of the frames before it: nothing is rolled back).

use crate::learning::{exact_model, Model};
use crate::scene::Scene;
use crate::{dict, float_array, guard, invalid, IntoPy};
use glam::DVec3;
use numpy::ndarray::Ix2;
use numpy::ndarray::{Array2, Array3, ArrayView2};
use numpy::{PyArray2, PyArray3, ToPyArray};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use regcloth::stepper::registry::{self, SharedModel};
use regcloth::stepper::{Assembly, ImplicitSettings, Integrator, StepperInfo};
use regcloth::{DivergenceGuard, System};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Instant;

/// Steps per interpreter release in [`Simulation::step`]: Ctrl-C is honoured after at most
/// this many steps. The chunks give the bits of one call (the library's `run` contract).
const STEP_CHUNK: u64 = 1024;

/// A simulation: the system of a scene, a stepper and the scene's time step.
///
/// ``stepper`` names an integrator as ``--integrator`` does (``"semi-implicit-euler"``, the
/// default, ``"explicit-euler"``, ``"implicit-euler"``) or any stepper of the registry by its
/// stable name (``"msm-semi-implicit"``, ``"msm-per-spring"``, ``"learnt-averaged"``, ...).
/// ``model`` (a ``Model``, a model file's path, or ``"exact"`` for the exact linear spring of
/// the scene's springs) selects a learnt stepper, assembled as ``assembly`` says
/// (``"superposed"``, the default, or ``"averaged"``). ``threads`` runs the steps on a pool of
/// that many threads (default: rayon's global pool, every core); the bits are the same for any
/// number. ``newton_iterations``, ``cg_tolerance`` and ``cg_max_iterations`` set the implicit
/// integrator's solver; ``max_stretch``, ``max_speed`` and ``max_energy_gain`` the divergence
/// bounds (``math.inf`` disables one).
///
/// One call at a time: while a call steps it (with the GIL released), another thread's call on
/// the same simulation raises ``RuntimeError`` (already borrowed) instead of waiting.
#[pyclass(module = "regcloth")]
pub struct Simulation {
    sim: Mutex<regcloth::Simulation>,
    pool: Option<Arc<rayon::ThreadPool>>,
    substeps: usize,
    scene_name: String,
}

/// The registry entry that `stepper` and `model` select, as the command line selects it.
fn select(stepper: Option<&str>, learnt: bool, assembly: Option<&str>) -> PyResult<&'static StepperInfo> {
    let by_name = |name: &str| -> PyResult<&'static StepperInfo> {
        if let Ok(i) = name.parse::<Integrator>() {
            return Ok(i.info());
        }
        registry::find(name).map_err(|_| {
            let mut names: Vec<&str> = Integrator::all().map(Integrator::name).collect();
            names.extend(registry::STEPPERS.iter().map(|s| s.name));
            invalid("stepper", name, &format!("expected one of {}", names.join(", ")))
        })
    };
    if let Some(a) = assembly {
        if !learnt {
            return Err(invalid("assembly", a, "needs a learnt model (model=...)"));
        }
        if stepper.is_some() {
            return Err(PyValueError::new_err("give either stepper or assembly for a learnt model, not both"));
        }
        return a.parse::<Assembly>().map(Assembly::info).map_err(|e| PyValueError::new_err(e.to_string()));
    }
    match (stepper, learnt) {
        (None, false) => Ok(Integrator::SEMI_IMPLICIT_EULER.info()),
        (None, true) => Ok(Assembly::SUPERPOSED.info()),
        (Some(name), _) => by_name(name),
    }
}

/// The implicit solver's settings from the keyword arguments, checked.
fn solver_settings(
    py: Python<'_>,
    newton_iterations: Option<usize>,
    cg_tolerance: Option<f64>,
    cg_max_iterations: Option<usize>,
) -> PyResult<Option<ImplicitSettings>> {
    if newton_iterations.is_none() && cg_tolerance.is_none() && cg_max_iterations.is_none() {
        return Ok(None);
    }
    let mut s = ImplicitSettings::default();
    s.newton_iterations = newton_iterations.unwrap_or(s.newton_iterations);
    s.cg_tolerance = cg_tolerance.unwrap_or(s.cg_tolerance);
    s.cg_max_iterations = cg_max_iterations.unwrap_or(s.cg_max_iterations);
    s.check().py_err(py)?;
    Ok(Some(s))
}

/// The divergence bounds from the keyword arguments, checked (the error names the keyword).
fn divergence_guard(
    py: Python<'_>,
    max_stretch: Option<f64>,
    max_speed: Option<f64>,
    max_energy_gain: Option<f64>,
) -> PyResult<DivergenceGuard> {
    let mut g = DivergenceGuard::default();
    g.max_stretch_ratio = max_stretch.unwrap_or(g.max_stretch_ratio);
    g.max_speed = max_speed.unwrap_or(g.max_speed);
    g.max_energy_gain = max_energy_gain;
    g.validate()
        .map_err(|e| match e {
            regcloth::Error::InvalidParameter { field, value, reason } => regcloth::Error::InvalidParameter {
                field: field.replace("guard.max_stretch_ratio", "max_stretch").replace("guard.", ""),
                value,
                reason,
            },
            e => e,
        })
        .py_err(py)?;
    Ok(g)
}

/// Positions or velocities as an `(N, 3)` float64 array (a copy).
pub(crate) fn vectors_to_array<'py>(py: Python<'py>, v: &[DVec3]) -> Bound<'py, PyArray2<f64>> {
    let flat = flatten(v);
    PyArray2::from_owned_array(py, Array2::from_shape_vec((v.len(), 3), flat).expect("3 values per vector"))
}

/// `x, y, z` of each vector, row-major: one copy of the vectors' memory (`DVec3` is three
/// `f64`, `#[repr(C)]`).
pub(crate) fn flatten(v: &[DVec3]) -> Vec<f64> {
    bytemuck::cast_slice::<DVec3, f64>(v).to_vec()
}

/// The vectors of an `(n, 3)` array, each value checked to be finite; `field` names the
/// argument in errors.
pub(crate) fn array_to_vectors(field: &str, a: ArrayView2<'_, f64>, n: Option<usize>) -> PyResult<Vec<DVec3>> {
    let (rows, cols) = a.dim();
    if cols != 3 || n.is_some_and(|n| rows != n) {
        let want = n.map_or("(N, 3)".to_owned(), |n| format!("({n}, 3)"));
        return Err(invalid(field, format!("an array of shape ({rows}, {cols})"), &format!("must have shape {want}")));
    }
    let mut out = Vec::with_capacity(rows);
    for (p, row) in a.outer_iter().enumerate() {
        for (axis, &x) in row.iter().enumerate() {
            if !x.is_finite() {
                return Err(invalid(&format!("{field}[{p}, {axis}]"), x, "must be a finite number"));
            }
        }
        out.push(DVec3::new(row[0], row[1], row[2]));
    }
    Ok(out)
}

impl Simulation {
    fn sim(&mut self) -> &mut regcloth::Simulation {
        self.sim.get_mut().unwrap_or_else(PoisonError::into_inner)
    }

    fn system(&self) -> std::sync::MutexGuard<'_, regcloth::Simulation> {
        self.sim.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Runs `frames` chunks of `steps` steps each with the interpreter released, checking for
    /// signals between chunks; `after` sees the simulation after each chunk.
    fn run_chunks(
        &mut self,
        py: Python<'_>,
        chunks: impl Iterator<Item = u64>,
        mut after: impl FnMut(&regcloth::Simulation),
    ) -> PyResult<()> {
        let pool = self.pool.clone();
        let sim = self.sim.get_mut().unwrap_or_else(PoisonError::into_inner);
        for steps in chunks {
            let result = py.detach(|| match &pool {
                Some(pool) => pool.install(|| sim.run(steps)),
                None => sim.run(steps),
            });
            result.py_err(py)?;
            after(sim);
            py.check_signals()?;
        }
        Ok(())
    }
}

#[pymethods]
impl Simulation {
    #[new]
    #[pyo3(signature = (scene, stepper=None, model=None, assembly=None, threads=None, *,
        newton_iterations=None, cg_tolerance=None, cg_max_iterations=None,
        max_stretch=None, max_speed=None, max_energy_gain=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        scene: &Bound<'_, PyAny>,
        stepper: Option<&str>,
        model: Option<&Bound<'_, PyAny>>,
        assembly: Option<&str>,
        threads: Option<usize>,
        newton_iterations: Option<usize>,
        cg_tolerance: Option<f64>,
        cg_max_iterations: Option<usize>,
        max_stretch: Option<f64>,
        max_speed: Option<f64>,
        max_energy_gain: Option<f64>,
    ) -> PyResult<Self> {
        guard(|| {
            let scene: Scene = match scene.cast::<Scene>() {
                Ok(s) => s.borrow().clone(),
                Err(_) => crate::scene::load(py, scene)?,
            };
            let system = scene.build(py)?;
            let dt = scene.spec.dt;
            let info = select(stepper, model.is_some(), assembly)?;
            let shared: Option<SharedModel> = match model {
                None => None,
                Some(m) => Some(model_for(py, m, &system, dt)?),
            };
            let settings = solver_settings(py, newton_iterations, cg_tolerance, cg_max_iterations)?;
            let built = match settings {
                Some(s) if info.takes_solver_settings() => info.build_with_settings(shared, s),
                Some(_) => {
                    return Err(PyValueError::new_err(format!(
                        "newton_iterations, cg_tolerance and cg_max_iterations apply to an implicit stepper \
                         (stepper=\"implicit-euler\", or assembly=\"implicit\" with a model), not to {}",
                        info.name
                    )))
                }
                None => info.build(shared),
            };
            let stepper = built.py_err(py)?;
            let guard_bounds = divergence_guard(py, max_stretch, max_speed, max_energy_gain)?;
            let pool = match threads {
                None => None,
                Some(0) => return Err(invalid("threads", 0, "must be at least 1")),
                Some(n) => Some(Arc::new(rayon::ThreadPoolBuilder::new().num_threads(n).build().map_err(|e| {
                    pyo3::exceptions::PyRuntimeError::new_err(format!("threads: cannot start {n} threads: {e}"))
                })?)),
            };
            // The stepper sizes its per-thread buffers for the pool it will run on.
            let make = || regcloth::Simulation::new(system, stepper, dt);
            let mut sim = py
                .detach(|| match &pool {
                    Some(p) => p.install(make),
                    None => make(),
                })
                .py_err(py)?;
            // Colliders, self-collision and air, as `simulate` runs them.
            if let Some(stage) = scene.spec.contact_stage().py_err(py)? {
                sim.set_contact(stage).py_err(py)?;
            }
            sim.guard = guard_bounds;
            Ok(Simulation { sim: Mutex::new(sim), pool, substeps: scene.spec.substeps, scene_name: scene.spec.name })
        })
    }

    /// ``n`` steps of ``dt`` (not frames); raises ``DivergenceError`` at the first state out of
    /// the guard's bounds (the state stays as that step left it) and ``KeyboardInterrupt`` on
    /// Ctrl-C (checked every 1024 steps).
    #[pyo3(signature = (n=1))]
    fn step(&mut self, py: Python<'_>, n: u64) -> PyResult<()> {
        guard(|| {
            let chunks = (0..n.div_ceil(STEP_CHUNK)).map(|c| (n - c * STEP_CHUNK).min(STEP_CHUNK));
            self.run_chunks(py, chunks, |_| {})
        })
    }

    /// ``n`` frames of ``substeps`` steps each (the scene's), as ``regcloth simulate --frames n``
    /// runs them. Ctrl-C stops after the frame in progress (``KeyboardInterrupt``).
    fn run_frames(&mut self, py: Python<'_>, n: usize) -> PyResult<()> {
        let substeps = self.substeps as u64;
        guard(|| self.run_chunks(py, std::iter::repeat_n(substeps, n), |_| {}))
    }

    /// Records the current state as frame 0, then runs ``frames`` frames; returns the positions
    /// of every frame as a new ``(frames + 1, N, 3)`` float64 array (the rows of
    /// ``regcloth simulate --out``). A diverged run raises ``DivergenceError`` and returns
    /// nothing; the simulation keeps the failing state.
    fn record<'py>(&mut self, py: Python<'py>, frames: usize) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let substeps = self.substeps as u64;
        let n = self.sim().system.len();
        let total = frames.checked_add(1).and_then(|f| f.checked_mul(n * 3)).filter(|&t| t <= isize::MAX as usize / 8);
        let Some(total) = total else {
            return Err(invalid("frames", frames, "is too many to hold in memory"));
        };
        let mut out: Vec<f64> = Vec::new();
        out.try_reserve_exact(total).map_err(|_| {
            invalid("frames", frames, &format!("needs {} MB; too many to hold in memory", total / 131_072))
        })?;
        out.extend(flatten(&self.sim().system.particles.position));
        guard(|| {
            self.run_chunks(py, std::iter::repeat_n(substeps, frames), |sim| {
                out.extend_from_slice(bytemuck::cast_slice(&sim.system.particles.position));
            })
        })?;
        let array = Array3::from_shape_vec((frames + 1, n, 3), out).expect("one row per particle per frame");
        Ok(PyArray3::from_owned_array(py, array))
    }

    /// Runs ``n`` frames in one call of the library's frame loop, with no signal checks: the
    /// baseline of the stepping benchmark. Returns the seconds measured inside Rust.
    fn _rust_run_frames(&mut self, py: Python<'_>, n: usize) -> PyResult<f64> {
        let substeps = self.substeps;
        let pool = self.pool.clone();
        let sim = self.sim();
        guard(|| {
            let (result, secs) = py.detach(|| {
                let t = Instant::now();
                let r = match &pool {
                    Some(p) => p.install(|| sim.run_frames(n, substeps, |_| {})),
                    None => sim.run_frames(n, substeps, |_| {}),
                };
                (r, t.elapsed().as_secs_f64())
            });
            result.py_err(py)?;
            Ok(secs)
        })
    }

    /// Positions, m: a new ``(N, 3)`` float64 array, a copy (changing it changes nothing until
    /// it is assigned back: ``sim.positions = x``, which copies ``x`` in and moves pinned
    /// particles too).
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        vectors_to_array(py, &self.system().system.particles.position)
    }

    #[setter]
    fn set_positions(&mut self, x: &Bound<'_, PyAny>) -> PyResult<()> {
        let x = float_array::<Ix2>(x, "positions")?;
        let n = self.sim().system.len();
        let v = array_to_vectors("positions", x.as_array(), Some(n))?;
        self.sim().system.particles.position.copy_from_slice(&v);
        Ok(())
    }

    /// Velocities, m/s: a new ``(N, 3)`` float64 array, a copy; assign an array to set them
    /// (a pinned particle's velocity must stay zero).
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        vectors_to_array(py, &self.system().system.particles.velocity)
    }

    #[setter]
    fn set_velocities(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        let v = float_array::<Ix2>(v, "velocities")?;
        let sim = self.sim();
        let n = sim.system.len();
        let v = array_to_vectors("velocities", v.as_array(), Some(n))?;
        let ps = &sim.system.particles;
        if let Some(p) = (0..n).find(|&p| ps.is_pinned(p) && v[p] != DVec3::ZERO) {
            let value = format!("[{}, {}, {}]", v[p].x, v[p].y, v[p].z);
            return Err(invalid(&format!("velocities[{p}]"), value, "particle is pinned; its velocity must be zero"));
        }
        sim.system.particles.velocity.copy_from_slice(&v);
        Ok(())
    }

    /// Particle masses, kg: a new ``(N,)`` array.
    #[getter]
    fn masses<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        self.system().system.particles.mass.to_pyarray(py)
    }

    /// Whether each particle is pinned: a new ``(N,)`` bool array.
    #[getter]
    fn pinned<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<bool>> {
        let sim = self.system();
        let ps = &sim.system.particles;
        let flags: Vec<bool> = (0..ps.len()).map(|p| ps.is_pinned(p)).collect();
        numpy::PyArray1::from_vec(py, flags)
    }

    /// The springs' particle pairs ``(i, j)``: a new ``(S, 2)`` int64 array.
    #[getter]
    fn springs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        let sim = self.system();
        let sp = &sim.system.springs;
        let pairs: Vec<i64> = sp.i.iter().zip(&sp.j).flat_map(|(&i, &j)| [i64::from(i), i64::from(j)]).collect();
        PyArray2::from_owned_array(py, Array2::from_shape_vec((sp.len(), 2), pairs).expect("2 ends per spring"))
    }

    /// The springs' rest lengths, m: a new ``(S,)`` array.
    #[getter]
    fn rest_lengths<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        self.system().system.springs.rest_length.to_pyarray(py)
    }

    /// The triangles of the rendered surface (two per grid cell, none for a rope or loose
    /// particles): a new ``(T, 3)`` int64 array of particle indices.
    #[getter]
    fn triangles<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        let tris = regcloth::export::mesh::triangles(&self.system().system.topology);
        let flat: Vec<i64> = tris.iter().flat_map(|t| t.map(i64::from)).collect();
        PyArray2::from_owned_array(py, Array2::from_shape_vec((tris.len(), 3), flat).expect("3 corners"))
    }

    /// The particles' layout, as the exporters' ``topology`` argument takes it: ``"points"``,
    /// ``"line"`` or ``"grid:WxH"``.
    #[getter]
    fn topology(&self) -> String {
        self.system().system.topology.to_string()
    }

    /// Energies of the current state, J: ``kinetic``, ``elastic``, ``external`` (potential of
    /// gravity and constant forces), ``potential`` and ``total``.
    fn energy<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let e = self.system().system.energy();
        dict(
            py,
            &[
                ("kinetic", e.kinetic),
                ("elastic", e.elastic),
                ("external", e.external),
                ("potential", e.potential()),
                ("total", e.total()),
            ],
        )
    }

    /// Number of particles.
    fn __len__(&self) -> usize {
        self.system().system.len()
    }

    fn __repr__(&self) -> String {
        let sim = self.system();
        format!(
            "Simulation(scene={:?}, stepper={:?}, particles={}, steps={}, time={:?})",
            self.scene_name,
            sim.stepper_name(),
            sim.system.len(),
            sim.steps(),
            sim.time()
        )
    }

    /// The stepper's stable name (``"msm-semi-implicit"``, ``"learnt-superposed"``, ...).
    #[getter]
    fn stepper(&self) -> &'static str {
        self.system().stepper_name()
    }

    /// Time step of one step, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.system().dt()
    }

    /// Steps per frame.
    #[getter]
    fn substeps(&self) -> usize {
        self.substeps
    }

    /// Time between frames, s.
    #[getter]
    fn frame_dt(&self) -> f64 {
        self.system().dt() * self.substeps as f64
    }

    /// Steps completed so far.
    #[getter]
    fn steps(&self) -> u64 {
        self.system().steps()
    }

    /// Simulated time, s.
    #[getter]
    fn time(&self) -> f64 {
        self.system().time()
    }

    /// How the implicit integrator's linear solves went (``None`` for other steppers):
    /// ``solves``, ``iterations``, ``max_iterations``, ``worst_relative_residual``,
    /// ``unconverged``.
    fn solve_report<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(r) = self.sim().stepper_mut().as_profiled().and_then(|p| p.solve_report()) else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        d.set_item("solves", r.solves)?;
        d.set_item("iterations", r.iterations)?;
        d.set_item("max_iterations", r.max_iterations)?;
        d.set_item("worst_relative_residual", r.worst_relative_residual)?;
        d.set_item("unconverged", r.unconverged)?;
        Ok(Some(d))
    }
}

/// The learnt spring of `model=`: a ``Model``, ``"exact"``, or a model file's path.
fn model_for(py: Python<'_>, model: &Bound<'_, PyAny>, system: &System, dt: f64) -> PyResult<SharedModel> {
    if let Ok(m) = model.cast::<Model>() {
        return Ok(m.borrow().shared());
    }
    if let Ok(text) = model.extract::<String>() {
        if text == "exact" {
            return exact_model(system, dt);
        }
    }
    let path: std::path::PathBuf = model
        .extract()
        .map_err(|_| PyValueError::new_err("model must be a regcloth.Model, a model file's path or \"exact\""))?;
    let loaded = regcloth::learning::load(&path).py_err(py)?;
    Ok(Arc::from(loaded.into_model()))
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Simulation>()?;
    Ok(())
}

/// Two columns as the rows of an `(N, 2)` array, row-major.
pub(crate) fn flatten_rows(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).flat_map(|(&x, &y)| [x, y]).collect()
}
