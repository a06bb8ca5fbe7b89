//! The built-in scenes.
//!
//! | name | what |
//! |---|---|
//! | `spring1d` | the paper's learning scenario: m = 1 on one spring to a fixed anchor |
//! | `rope-2`, `rope-5`, `rope-10` | the paper's ropes (Table 2), node 0 pinned |
//! | `paper-cloth-5`, `paper-cloth-25` | the paper's hanging cloths, 8-neighbour springs, top row pinned |
//! | `warp-cloth-32`, `-64`, `-128` | NVIDIA Warp's `benchmark_cloth.py` cloth |
//! | `stiff-cloth-64`, `-128` | Warp's cloth with every spring at k = 1e5, one step per frame at 60 fps: for implicit steppers |
//! | `cloth-WxH` | a general cloth: structural + shear + bend, Warp's parameters, e.g. `cloth-256x256` |
//!
//! The paper gives no masses, lengths or time step; the paper scenes use m = 1 and unit rest
//! length (its 1D derivation has m = 1), Δt = 0.01 s (the value that reproduces its Table 1,
//! see `regcloth reproduce`) and a small damping so that runs settle.

use super::{ClothSpec, GridPlane, Pins, RopeSpec, SceneSpec, Spring1dSpec, SpringSet};

/// Default time step of the paper scenes, s.
pub const PAPER_DT: f64 = 0.01;
/// Default spring stiffness of the paper scenes, N/m (the first of its Table 1).
pub const PAPER_STIFFNESS: f64 = 100.0;
/// Default spring damping of the paper scenes, N·s/m.
pub const PAPER_DAMPING: f64 = 1.0;

/// Names of the fixed built-in scenes, in listing order. The stiff cloths are meant for
/// implicit steppers: semi-implicit Euler diverges on them at their default step.
pub const NAMES: [&str; 11] = [
    "spring1d",
    "rope-2",
    "rope-5",
    "rope-10",
    "paper-cloth-5",
    "paper-cloth-25",
    "warp-cloth-32",
    "warp-cloth-64",
    "warp-cloth-128",
    "stiff-cloth-64",
    "stiff-cloth-128",
];

fn base(name: &str, description: &str, dt: f64, substeps: usize, frames: usize, gravity: [f64; 3]) -> SceneSpec {
    SceneSpec {
        name: name.into(),
        description: description.into(),
        dt,
        substeps,
        frames,
        gravity,
        spring1d: None,
        rope: None,
        cloth: None,
        particles: vec![],
        springs: vec![],
        forces: vec![],
        pins: vec![],
    }
}

/// The paper's learning scenario.
#[must_use]
pub fn spring1d() -> SceneSpec {
    let mut s = base(
        "spring1d",
        "the paper's learning scenario: one particle (m = 1) on one spring to a fixed anchor, along x",
        PAPER_DT,
        1,
        500,
        [0.0; 3],
    );
    s.spring1d =
        Some(Spring1dSpec { mass: 1.0, stiffness: PAPER_STIFFNESS, damping: 0.0, rest_length: 1.0, stretch: 0.5 });
    s
}

/// A rope of `nodes` unit-mass particles hanging along −y, node 0 pinned, no gravity.
#[must_use]
pub fn rope(nodes: usize) -> SceneSpec {
    let name = format!("rope-{nodes}");
    let desc =
        format!("the paper's rope of {nodes} nodes and {} springs, node 0 pinned (Table 2)", nodes.saturating_sub(1));
    let mut s = base(&name, &desc, PAPER_DT, 1, 1000, [0.0; 3]);
    s.rope = Some(RopeSpec { nodes, spacing: 1.0, mass: 1.0, stiffness: PAPER_STIFFNESS, damping: PAPER_DAMPING });
    s
}

/// The paper's hanging cloth of `dim × dim` unit-mass particles with 8-neighbour springs.
#[must_use]
pub fn paper_cloth(dim: usize) -> SceneSpec {
    let name = format!("paper-cloth-{dim}");
    let desc =
        format!("the paper's {dim}x{dim} cloth: 8-neighbour (structural + shear) springs, top row pinned, gravity");
    let mut s = base(&name, &desc, PAPER_DT, 10, 300, [0.0, -9.8, 0.0]);
    s.cloth = Some(ClothSpec {
        width: dim,
        height: dim,
        spacing: 1.0,
        mass: 1.0,
        stiffness: PAPER_STIFFNESS,
        damping: PAPER_DAMPING,
        springs: vec![SpringSet::Structural, SpringSet::Shear],
        pins: Pins::TopRow,
        plane: GridPlane::Xy,
    });
    s
}

/// A general cloth with Warp's benchmark parameters: `width × height` in the x–z plane,
/// spacing 0.1 m, mass 0.1 kg, k = 1000, c = 10, structural + shear + bend springs, the two
/// corners of the first row pinned, 60 frames/s of 16 substeps, and 60 frames by default (1 s,
/// the length of Warp's benchmark run): hung from two corners, so soft a cloth goes on
/// stretching, and `warp-cloth-128` passes the guard's 10 rest lengths after some 68 frames.
#[must_use]
pub fn warp_style_cloth(name: &str, description: &str, width: usize, height: usize) -> SceneSpec {
    let mut s = base(name, description, 1.0 / 60.0 / 16.0, 16, 60, [0.0, -9.8, 0.0]);
    s.cloth = Some(ClothSpec {
        width,
        height,
        spacing: 0.1,
        mass: 0.1,
        stiffness: 1000.0,
        damping: 10.0,
        springs: vec![SpringSet::Structural, SpringSet::Bend, SpringSet::Shear],
        pins: Pins::TopCorners,
        plane: GridPlane::Xz,
    });
    s
}

/// NVIDIA Warp's `benchmark_cloth.py` cloth of `dim × dim` particles.
#[must_use]
pub fn warp_cloth(dim: usize) -> SceneSpec {
    let name = format!("warp-cloth-{dim}");
    let desc =
        format!("NVIDIA Warp's benchmark_cloth.py cloth, {dim}x{dim}, x-z plane, corners pinned, 60 fps x 16 substeps");
    warp_style_cloth(&name, &desc, dim, dim)
}

/// Warp's cloth of `dim × dim` particles with every spring at k = 1e5 N/m (c = 10 N·s/m), one
/// step per frame at 60 frames/s, 60 frames: a step far beyond explicit stability
/// (`Δt √(k/m) ≈ 17`), for implicit steppers (`--integrator implicit-euler`).
#[must_use]
pub fn stiff_cloth(dim: usize) -> SceneSpec {
    let name = format!("stiff-cloth-{dim}");
    let desc =
        format!("Warp's {dim}x{dim} cloth with k = 1e5 on every spring, one 1/60 s step per frame: for implicit-euler");
    let mut s = warp_style_cloth(&name, &desc, dim, dim);
    s.dt = 1.0 / 60.0;
    s.substeps = 1;
    if let Some(cloth) = s.cloth.as_mut() {
        cloth.stiffness = 1e5;
        cloth.damping = 10.0;
    }
    s
}

/// The built-in scene called `name`, if any. Accepts the fixed names and `cloth-WxH`.
#[must_use]
pub fn get(name: &str) -> Option<SceneSpec> {
    match name {
        "spring1d" => Some(spring1d()),
        "rope-2" => Some(rope(2)),
        "rope-5" => Some(rope(5)),
        "rope-10" => Some(rope(10)),
        "paper-cloth-5" => Some(paper_cloth(5)),
        "paper-cloth-25" => Some(paper_cloth(25)),
        "warp-cloth-32" => Some(warp_cloth(32)),
        "warp-cloth-64" => Some(warp_cloth(64)),
        "warp-cloth-128" => Some(warp_cloth(128)),
        "stiff-cloth-64" => Some(stiff_cloth(64)),
        "stiff-cloth-128" => Some(stiff_cloth(128)),
        _ => {
            let dims = name.strip_prefix("cloth-")?;
            let (w, h) = dims.split_once('x')?;
            let (w, h) = (w.parse().ok()?, h.parse().ok()?);
            let desc = format!(
                "general {w}x{h} cloth with Warp's parameters: structural + shear + bend springs, corners pinned"
            );
            Some(warp_style_cloth(name, &desc, w, h))
        }
    }
}

/// Every fixed built-in scene, in listing order.
#[must_use]
pub fn all() -> Vec<SceneSpec> {
    NAMES.iter().filter_map(|n| get(n)).collect()
}
