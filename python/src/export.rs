//! The exporters of a recorded trajectory (`write_gif`, `write_glb`, `write_obj`,
//! `write_html`, `write_png`) and the paper's report (`reproduce`).
//!
//! A trajectory is what `Simulation.record` returns: a `(F, N, 3)` float64 array of positions,
//! with its `topology` (`Simulation.topology`: `"grid:WxH"`, `"line"` or `"points"`; inferred
//! from frame 0 when left out, as `regcloth render` infers it) and its `frame_dt`
//! (`Simulation.frame_dt`; 0 when unknown, and each frame then plays for `1 / fps`).

use crate::{float_array, guard, invalid, Interrupted, IntoPy};
use glam::DVec3;
use numpy::ndarray::Ix3;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use regcloth::experiments::reproduce::{self as report, Part, ReproduceConfig};
use regcloth::export::gif::{sample_frames, AnimationSettings};
use regcloth::export::render::{render_panels, save_png, Panel, RenderSettings};
use regcloth::export::scalars::{range, ColorBy};
use regcloth::export::viewer::ViewerSettings;
use regcloth::export::{gif, glb, mesh, obj, viewer};
use regcloth::Trajectory;
use std::path::PathBuf;

/// The trajectory of a `(F, N, 3)` array, its topology and frame interval, checked.
fn trajectory(
    py: Python<'_>,
    frames: &Bound<'_, PyAny>,
    topology: Option<&str>,
    frame_dt: f64,
) -> PyResult<Trajectory> {
    let frames = float_array::<Ix3>(frames, "frames")?;
    let a = frames.as_array();
    let (f, n, three) = a.dim();
    if three != 3 || f == 0 || n == 0 {
        return Err(invalid(
            "frames",
            format!("an array of shape ({f}, {n}, {three})"),
            "must have shape (F, N, 3) with F >= 1 frames of N >= 1 particles",
        ));
    }
    if !(frame_dt.is_finite() && frame_dt >= 0.0) {
        return Err(invalid("frame_dt", frame_dt, "must be a non-negative finite number of seconds (0: unknown)"));
    }
    let mut positions = Vec::with_capacity(f * n);
    for (k, frame) in a.outer_iter().enumerate() {
        for (p, x) in frame.outer_iter().enumerate() {
            let v = DVec3::new(x[0], x[1], x[2]);
            if !v.is_finite() {
                return Err(invalid(
                    &format!("frames[{k}, {p}]"),
                    format!("[{}, {}, {}]", v.x, v.y, v.z),
                    "must be finite",
                ));
            }
            positions.push(v);
        }
    }
    let topology = match topology {
        Some(t) => mesh::parse_topology(t, n).py_err(py)?,
        None => mesh::infer_topology(&positions[..n]),
    };
    Ok(Trajectory { topology, frame_dt, particles: n, positions })
}

fn animation(fps: f64, max_frames: usize) -> AnimationSettings {
    AnimationSettings { fps, max_frames }
}

fn render_settings(size: (u32, u32), camera: (f64, f64)) -> RenderSettings {
    RenderSettings {
        width: size.0,
        height: size.1,
        azimuth_deg: camera.0,
        elevation_deg: camera.1,
        ..RenderSettings::default()
    }
}

fn color_by(py: Python<'_>, name: &str) -> PyResult<ColorBy> {
    name.parse::<ColorBy>().py_err(py)
}

/// Writes an animated GIF of a recorded trajectory (``regcloth simulate --gif``).
#[pyfunction]
#[pyo3(signature = (path, frames, *, topology=None, frame_dt=0.0, fps=30.0, max_frames=300,
    size=(800, 600), camera=(30.0, 20.0), color_by="none", label="regcloth"))]
#[allow(clippy::too_many_arguments)]
fn write_gif(
    py: Python<'_>,
    path: PathBuf,
    frames: &Bound<'_, PyAny>,
    topology: Option<&str>,
    frame_dt: f64,
    fps: f64,
    max_frames: usize,
    size: (u32, u32),
    camera: (f64, f64),
    color_by: &str,
    label: &str,
) -> PyResult<()> {
    let t = trajectory(py, frames, topology, frame_dt)?;
    let (render, anim, color) =
        (render_settings(size, camera), animation(fps, max_frames), self::color_by(py, color_by)?);
    guard(|| py.detach(|| gif::write_gif(&path, &render, &anim, &[(label, &t)], color, &mut |_, _| {})).py_err(py))
}

/// Writes one glTF 2.0 binary with the animation as morph targets (``--glb``; Blender imports
/// it).
#[pyfunction]
#[pyo3(signature = (path, frames, *, topology=None, frame_dt=0.0, fps=30.0, max_frames=300, label="regcloth"))]
#[allow(clippy::too_many_arguments)]
fn write_glb(
    py: Python<'_>,
    path: PathBuf,
    frames: &Bound<'_, PyAny>,
    topology: Option<&str>,
    frame_dt: f64,
    fps: f64,
    max_frames: usize,
    label: &str,
) -> PyResult<()> {
    let t = trajectory(py, frames, topology, frame_dt)?;
    animation(fps, max_frames).validate().py_err(py)?;
    let shown = sample_frames(t.frames(), frame_dt, fps, max_frames);
    guard(|| py.detach(|| glb::write_glb(&path, &[(label, &t)], &shown, fps)).py_err(py))
}

/// Writes an OBJ sequence ``directory/frame_0000.obj``, ... (``--obj``); returns the paths
/// written.
#[pyfunction]
#[pyo3(signature = (directory, frames, *, topology=None, frame_dt=0.0, fps=30.0, max_frames=300, label="regcloth"))]
#[allow(clippy::too_many_arguments)]
fn write_obj(
    py: Python<'_>,
    directory: PathBuf,
    frames: &Bound<'_, PyAny>,
    topology: Option<&str>,
    frame_dt: f64,
    fps: f64,
    max_frames: usize,
    label: &str,
) -> PyResult<Vec<PathBuf>> {
    let t = trajectory(py, frames, topology, frame_dt)?;
    animation(fps, max_frames).validate().py_err(py)?;
    if directory.exists() && !directory.is_dir() {
        return Err(invalid("directory", directory.display(), "not a directory"));
    }
    let shown = sample_frames(t.frames(), frame_dt, fps, max_frames);
    guard(|| py.detach(|| obj::write_obj_sequence(&directory, &t, label, &shown)).py_err(py))
}

/// Writes a self-contained HTML page with a WebGL player of the trajectory (``--html``; no
/// network needed to view it).
#[pyfunction]
#[pyo3(signature = (path, frames, *, topology=None, frame_dt=0.0, fps=30.0, max_frames=300, title="regcloth"))]
#[allow(clippy::too_many_arguments)]
fn write_html(
    py: Python<'_>,
    path: PathBuf,
    frames: &Bound<'_, PyAny>,
    topology: Option<&str>,
    frame_dt: f64,
    fps: f64,
    max_frames: usize,
    title: &str,
) -> PyResult<()> {
    let t = trajectory(py, frames, topology, frame_dt)?;
    let settings = ViewerSettings { title: title.to_owned(), fps, max_frames };
    guard(|| py.detach(|| viewer::write_html(&path, &settings, &[(title, &t)])).py_err(py))
}

/// Renders one frame of a trajectory (default: the last) as a PNG picture (``--png``).
#[pyfunction]
#[pyo3(signature = (path, frames, *, frame=None, topology=None, frame_dt=0.0, size=(800, 600),
    camera=(30.0, 20.0), color_by="none", label="regcloth"))]
#[allow(clippy::too_many_arguments)]
fn write_png(
    py: Python<'_>,
    path: PathBuf,
    frames: &Bound<'_, PyAny>,
    frame: Option<usize>,
    topology: Option<&str>,
    frame_dt: f64,
    size: (u32, u32),
    camera: (f64, f64),
    color_by: &str,
    label: &str,
) -> PyResult<()> {
    let t = trajectory(py, frames, topology, frame_dt)?;
    let f = frame.unwrap_or(t.frames() - 1);
    if f >= t.frames() {
        return Err(invalid("frame", f, &format!("the trajectory has {} frames (0..={})", t.frames(), t.frames() - 1)));
    }
    let color = self::color_by(py, color_by)?;
    if color == ColorBy::Distance {
        return Err(invalid("color_by", "'distance'", "needs two runs; use none, stretch or speed"));
    }
    let mut render = render_settings(size, camera);
    render.validate().py_err(py)?;
    guard(|| {
        py.detach(|| {
            let scalars = color.compute(&t, f, None);
            if let Some(s) = &scalars {
                render.color_range = Some(range(s));
                render.color_label = color.label().to_string();
            }
            let title = if frame_dt > 0.0 {
                format!("{label}   t = {:.2} s", f as f64 * frame_dt)
            } else {
                format!("{label}   frame {f}")
            };
            let panel = Panel { title: &title, state: t.frame(f), topology: &t.topology, scalars: scalars.as_deref() };
            let img = render_panels(&render, &[panel])?;
            save_png(&path, &img)
        })
        .py_err(py)
    })
}

/// Runs the paper's experiments and writes the report into ``out`` (``regcloth reproduce``):
/// ``report.md``, ``report.html``, the CSV/JSON tables and the figures. ``only`` selects parts
/// (a list, or a comma-separated string, of ``table1``, ``table2``, ``figure2``, ``table3``,
/// ``figure3``, ``stability``); ``config`` is a TOML file overriding the defaults
/// (``regcloth reproduce --dump-config``). Returns a dict: ``seconds``, ``sections`` (name →
/// seconds) and ``files``. Ctrl-C stops it (``KeyboardInterrupt``).
#[pyfunction]
#[pyo3(signature = (out=PathBuf::from("out"), only=None, *, config=None))]
fn reproduce<'py>(
    py: Python<'py>,
    out: PathBuf,
    only: Option<&Bound<'py, PyAny>>,
    config: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let cfg = match &config {
        Some(path) => ReproduceConfig::load(path).py_err(py)?,
        None => ReproduceConfig::default(),
    };
    let parts = match only {
        None => Part::ALL.to_vec(),
        Some(o) => {
            let list = match o.extract::<String>() {
                Ok(s) => s,
                Err(_) => o.extract::<Vec<String>>()?.join(","),
            };
            Part::parse_list(&list).py_err(py)?
        }
    };
    let summary = guard(|| {
        py.detach(|| {
            // Ctrl-C between two progress ticks unwinds out of the report (see `guard`).
            let mut on_progress = |_: &str, _: u64, _: u64| {
                if let Err(e) = Python::attach(|py| py.check_signals()) {
                    std::panic::resume_unwind(Box::new(Interrupted(e)));
                }
            };
            report::run(&cfg, &parts, &out, &mut on_progress)
        })
        .py_err(py)
    })?;
    let d = PyDict::new(py);
    d.set_item("seconds", summary.seconds)?;
    let sections = PyDict::new(py);
    for (name, secs) in &summary.sections {
        sections.set_item(name, secs)?;
    }
    d.set_item("sections", sections)?;
    d.set_item("files", summary.files)?;
    Ok(d)
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(write_gif, m)?)?;
    m.add_function(wrap_pyfunction!(write_glb, m)?)?;
    m.add_function(wrap_pyfunction!(write_obj, m)?)?;
    m.add_function(wrap_pyfunction!(write_html, m)?)?;
    m.add_function(wrap_pyfunction!(write_png, m)?)?;
    m.add_function(wrap_pyfunction!(reproduce, m)?)?;
    Ok(())
}
