//! The built-in scenes.
//!
//! | name | what |
//! |---|---|
//! | `spring1d` | the paper's learning scenario: m = 1 on one spring to a fixed anchor |
//! | `rope-2`, `rope-5`, `rope-10` | the paper's ropes (Table 2), node 0 pinned |
//! | `paper-cloth-5`, `paper-cloth-25` | the paper's hanging cloths, 8-neighbour springs, top row pinned |
//! | `warp-cloth-32`, `-64`, `-128` | NVIDIA Warp's `benchmark_cloth.py` cloth |
//! | `stiff-cloth-64`, `-128` | Warp's cloth with every spring at k = 1e5, one step per frame at 60 fps: for implicit steppers |
//! | `drape-sphere` | a 64² cloth dropped onto a sphere resting on a ground plane (`drape-sphere-128`: 128²) |
//! | `drape-box` | a 64² tablecloth dropped over a box standing on the ground |
//! | `flag` | a 40x24 cloth pinned along one edge in a gusty wind (drag and lift) |
//! | `fold` | a 48² cloth standing on its edge that falls onto the ground and onto itself, with self-collision (`fold-128`: 128²) |
//! | `cloth-WxH` | a general cloth: structural + shear + bend, Warp's parameters, e.g. `cloth-256x256` |
//!
//! The paper gives no masses, lengths or time step; the paper scenes use m = 1 and unit rest
//! length (its 1D derivation has m = 1), Δt = 0.01 s (the value that reproduces its Table 1,
//! see `regcloth reproduce`) and a small damping so that runs settle.

use super::{
    AeroSpec, ClothSpec, ColliderSpec, ContactSpec, ForceSpec, GridPlane, Pins, RopeSpec, SceneSpec, ShapeName,
    Spring1dSpec, SpringSet, WindSpec,
};

/// Default time step of the paper scenes, s.
pub const PAPER_DT: f64 = 0.01;
/// Default spring stiffness of the paper scenes, N/m (the first of its Table 1).
pub const PAPER_STIFFNESS: f64 = 100.0;
/// Default spring damping of the paper scenes, N·s/m.
pub const PAPER_DAMPING: f64 = 1.0;

/// Names of the fixed built-in scenes, in listing order. The stiff cloths are meant for
/// implicit steppers: semi-implicit Euler diverges on them at their default step.
pub const NAMES: [&str; 15] = [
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
    "drape-sphere",
    "drape-box",
    "flag",
    "fold",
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
        contact: None,
        colliders: vec![],
        wind: None,
        aero: None,
        source_dir: super::SourceDir::default(),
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

/// Grid spacing of the contact scenes' cloths, m.
pub const CONTACT_SPACING: f64 = 0.02;

/// The soft cloth of the contact scenes: `dim × dim` (or `width × height`), spacing 2 cm,
/// 10 g a particle, k = 500 N/m, c = 0.1 N·s/m, structural + shear + bend springs, no pins;
/// 60 frames/s of 16 substeps.
fn contact_cloth(
    name: &str,
    description: &str,
    (width, height): (usize, usize),
    plane: GridPlane,
    frames: usize,
) -> SceneSpec {
    let mut s = base(name, description, 1.0 / 60.0 / 16.0, 16, frames, [0.0, -9.8, 0.0]);
    s.cloth = Some(ClothSpec {
        width,
        height,
        spacing: CONTACT_SPACING,
        mass: 0.01,
        stiffness: 500.0,
        damping: 0.1,
        springs: vec![SpringSet::Structural, SpringSet::Shear, SpringSet::Bend],
        pins: Pins::None,
        plane,
    });
    s
}

fn plane(point: [f64; 3], normal: [f64; 3]) -> ColliderSpec {
    ColliderSpec { point: Some(point), normal: Some(normal), ..ColliderSpec::new(ShapeName::Plane) }
}

/// A horizontal `dim²` cloth (x–z, at y = 0) dropped onto a sphere of radius 0.24 of its side
/// that rests on a ground plane, 3 s.
#[must_use]
pub fn drape_sphere(dim: usize) -> SceneSpec {
    let name = if dim == 64 { "drape-sphere".to_owned() } else { format!("drape-sphere-{dim}") };
    let desc = format!("a {dim}x{dim} cloth dropped onto a sphere resting on a ground plane (contact, friction 0.5)");
    let mut s = contact_cloth(&name, &desc, (dim, dim), GridPlane::Xz, 180);
    let side = (dim - 1) as f64 * CONTACT_SPACING;
    let (r, mid) = (0.24 * side, 0.5 * side);
    let top = -0.2 * side;
    s.contact = Some(ContactSpec::default());
    s.colliders = vec![
        ColliderSpec { center: Some([mid, top - r, mid]), radius: Some(r), ..ColliderSpec::new(ShapeName::Sphere) },
        plane([0.0, top - 2.0 * r, 0.0], [0.0, 1.0, 0.0]),
    ];
    s
}

/// A horizontal `dim²` tablecloth dropped over a box standing on the ground, 3 s.
#[must_use]
pub fn drape_box(dim: usize) -> SceneSpec {
    let desc = format!("a {dim}x{dim} tablecloth dropped over a box standing on the ground (contact, friction 0.5)");
    let mut s = contact_cloth("drape-box", &desc, (dim, dim), GridPlane::Xz, 180);
    let side = (dim - 1) as f64 * CONTACT_SPACING;
    let (half, mid, top, height) = (0.28 * side, 0.5 * side, -0.2 * side, 0.3 * side);
    s.contact = Some(ContactSpec::default());
    s.colliders = vec![
        ColliderSpec {
            center: Some([mid, top - 0.5 * height, mid]),
            half_extents: Some([half, 0.5 * height, half]),
            ..ColliderSpec::new(ShapeName::Box)
        },
        plane([0.0, top - height, 0.0], [0.0, 1.0, 0.0]),
    ];
    s
}

/// A 40 × 24 flag hanging from its left edge (pinned), in a gusty wind along +x, with
/// per-triangle drag and lift, 4 s.
#[must_use]
pub fn flag() -> SceneSpec {
    let (w, h) = (40, 24);
    let desc = "a 40x24 flag pinned along its left edge in a gusty wind along +x (drag and lift)";
    let mut s = contact_cloth("flag", desc, (w, h), GridPlane::Xy, 240);
    if let Some(c) = s.cloth.as_mut() {
        c.pins = Pins::List((0..h).map(|r| r * w).collect());
    }
    s.wind = Some(WindSpec { velocity: [6.0, 0.0, 1.0], gust: 1.5, gust_frequency: 0.7, seed: 1 });
    s.aero = Some(AeroSpec { drag: 1.0, lift: 0.5 });
    s
}

/// A vertical `dim²` cloth standing on its lower edge just above the ground, nudged out of
/// its plane at two heights so that it folds as it falls onto the ground and onto itself;
/// self-collision with thickness 1.5 cm, 3 s.
#[must_use]
pub fn fold(dim: usize) -> SceneSpec {
    let name = if dim == 48 { "fold".to_owned() } else { format!("fold-{dim}") };
    let desc =
        format!("a {dim}x{dim} cloth standing on its edge that falls onto the ground and onto itself (self-collision)");
    let mut s = contact_cloth(&name, &desc, (dim, dim), GridPlane::Xy, 180);
    let thickness = 0.015;
    let bottom = -((dim - 1) as f64) * CONTACT_SPACING;
    s.contact = Some(ContactSpec { thickness, friction: 0.5, static_friction: None, self_collision: true });
    s.colliders = vec![plane([0.0, bottom - 2.0 * thickness, 0.0], [0.0, 1.0, 0.0])];
    let (upper, middle) = (dim / 4, dim / 2);
    for col in 0..dim {
        s.forces.push(ForceSpec { particle: upper * dim + col, force: [0.0, 0.0, 0.02] });
        s.forces.push(ForceSpec { particle: middle * dim + col, force: [0.0, 0.0, -0.02] });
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
        "drape-sphere" => Some(drape_sphere(64)),
        "drape-sphere-128" => Some(drape_sphere(128)),
        "drape-box" => Some(drape_box(64)),
        "flag" => Some(flag()),
        "fold" => Some(fold(48)),
        "fold-128" => Some(fold(128)),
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
