//! Scenes: editable descriptions of a mass-spring system plus its time settings.
//!
//! A [`SceneSpec`] is what a TOML scene file holds and what `regcloth scenes --dump NAME`
//! prints. It describes the structure with exactly one generator (`[spring1d]`, `[rope]`,
//! `[cloth]`) or with explicit `[[particles]]` and `[[springs]]` lists, plus optional
//! `[[forces]]` and `[[pins]]`. [`SceneSpec::build`] checks every field and returns a
//! [`System`].
//!
//! Built-in scenes are listed in [`builtin`]; [`load`] accepts a built-in name or a file path.
//!
//! # Scene file format
//!
//! ```toml
//! name = "my-cloth"
//! description = "a 10x8 cloth hanging from its top corners, one moved 0.2 m in and 0.1 m up"
//! dt = 0.001          # s, time step of one substep (> 0)
//! substeps = 10       # substeps per frame (default 1)
//! frames = 300        # frames a plain `simulate` runs (default 100)
//! gravity = [0.0, -9.8, 0.0]   # m/s² (default zero)
//!
//! [cloth]             # exactly one of [spring1d], [rope], [cloth] or [[particles]]
//! width = 10          # particles per row (>= 2)
//! height = 8          # rows (>= 2)
//! spacing = 0.1       # m, also the rest length of structural springs
//! mass = 0.1          # kg per particle
//! stiffness = 1000.0  # N/m, every spring
//! damping = 10.0      # N·s/m, every spring
//! springs = ["structural", "shear", "bend"]
//! pins = "top-corners"   # or "top-row", "none", { list = [0, 9] }
//! plane = "xy"        # "xy": hanging along −y (default); "xz": horizontal, rows along +z
//!
//! [[forces]]          # constant external force on one particle, N (adds up)
//! particle = 75
//! force = [0.0, 0.0, 2.0]
//!
//! [[pins]]            # pin a particle; `position` (m) optionally prescribes where
//! particle = 9
//! position = [0.7, 0.1, 0.0]
//! ```
//!
//! * `[spring1d]`: `mass`, `stiffness`, `damping`, `rest_length`, `stretch` (the initial
//!   elongation d; negative compresses). Particle 0 is the fixed anchor at the origin,
//!   particle 1 starts at `(rest_length + stretch, 0, 0)`.
//! * `[rope]`: `nodes` (>= 2), `spacing`, `mass`, `stiffness`, `damping`; node `n` at
//!   `(0, −n·spacing, 0)`, node 0 pinned.
//! * `[[particles]]`: `position`, `velocity` (default zero), `mass`, `pinned` (default false),
//!   with `[[springs]]`: `i`, `j`, `stiffness`, `damping` (default 0), `rest_length` (default:
//!   the initial distance).
//!
//! A pin sets the particle's inverse mass to zero, so no force moves it; a pinned particle
//! keeps its mass for energies. `[[pins]]` entries come on top of the generator's own pins
//! (the rope's node 0, the cloth's `pins`) and may move any pinned particle, for instance to
//! bring a cloth's corners closer together. They are applied last, so a pin's `position` is
//! where the particle starts and stays. Unknown keys are rejected, and every value is checked
//! with an error naming its field.

pub mod builtin;
pub mod contact;

pub use contact::{AeroSpec, ColliderSpec, ContactSpec, ShapeName, WindSpec};

use crate::error::{check_non_negative, check_positive, Error, Result};
use crate::system::{Particles, Springs, System, Topology};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A scene: structure, gravity and time settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    /// Short name.
    pub name: String,
    /// One line for `regcloth scenes`.
    #[serde(default)]
    pub description: String,
    /// Time step Δt of one substep, s.
    pub dt: f64,
    /// Substeps per frame. Default 1.
    #[serde(default = "one")]
    pub substeps: usize,
    /// Frames to run by default.
    #[serde(default = "default_frames")]
    pub frames: usize,
    /// Gravity acceleration, m/s². Default zero.
    #[serde(default)]
    pub gravity: [f64; 3],
    /// The paper's 1D learning scenario.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spring1d: Option<Spring1dSpec>,
    /// A chain of springs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rope: Option<RopeSpec>,
    /// A rectangular cloth grid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cloth: Option<ClothSpec>,
    /// Explicit particles (when no generator is given).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub particles: Vec<ParticleSpec>,
    /// Explicit springs (when no generator is given).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub springs: Vec<SpringSpec>,
    /// Constant external forces on particles.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub forces: Vec<ForceSpec>,
    /// Extra pins, applied after the generator: each fixes a particle, optionally at a
    /// prescribed position.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pins: Vec<PinSpec>,
    /// Contact settings (see [`contact`]). Default: thickness 0.01 m, friction 0.5, no
    /// self-collision.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact: Option<ContactSpec>,
    /// Rigid colliders.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub colliders: Vec<ColliderSpec>,
    /// Wind velocity (acts through `[aero]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wind: Option<WindSpec>,
    /// Aerodynamic drag and lift of a cloth's triangles.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub aero: Option<AeroSpec>,
    /// The folder of the scene file, that mesh collider paths are relative to (set by
    /// [`load`]; `None`: the working directory).
    #[serde(skip)]
    pub source_dir: SourceDir,
}

/// Where a scene file lies, for the paths inside it. Not part of what the scene is: two
/// scenes with the same fields are equal wherever they were read from.
#[derive(Debug, Clone, Default)]
pub struct SourceDir(pub Option<std::path::PathBuf>);

impl PartialEq for SourceDir {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

fn one() -> usize {
    1
}
fn default_frames() -> usize {
    100
}

/// One particle of mass `mass` on one spring to a fixed anchor, moving along x.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spring1dSpec {
    /// Particle mass m, kg. The paper uses 1.
    pub mass: f64,
    /// Spring stiffness k, N/m.
    pub stiffness: f64,
    /// Spring damping c, N·s/m.
    pub damping: f64,
    /// Rest length L, m.
    pub rest_length: f64,
    /// Initial stretch d (positive extends, negative compresses), m.
    pub stretch: f64,
}

/// A rope of `nodes` particles along −y, node 0 pinned.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RopeSpec {
    /// Number of particles (≥ 2).
    pub nodes: usize,
    /// Distance between nodes, which is also the rest length, m.
    pub spacing: f64,
    /// Mass of each particle, kg.
    pub mass: f64,
    /// Spring stiffness, N/m.
    pub stiffness: f64,
    /// Spring damping, N·s/m.
    pub damping: f64,
}

/// Which springs a cloth grid has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SpringSet {
    /// Neighbours along rows and columns.
    Structural,
    /// Both diagonals of every cell.
    Shear,
    /// Neighbours at distance 2 along rows and columns.
    Bend,
}

/// The plane a cloth grid starts in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum GridPlane {
    /// Vertical: columns along +x, rows going down along −y (a hanging cloth).
    #[default]
    Xy,
    /// Horizontal: columns along +x, rows along +z at y = 0 (Warp's benchmark cloth).
    Xz,
}

/// Which particles of a cloth are pinned.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Pins {
    /// No pins.
    None,
    /// The whole first row.
    TopRow,
    /// The two corners of the first row.
    TopCorners,
    /// Explicit particle indices.
    List(Vec<usize>),
}

/// A `width × height` grid, particle `row * width + col`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClothSpec {
    /// Particles per row (≥ 2).
    pub width: usize,
    /// Rows (≥ 2).
    pub height: usize,
    /// Grid spacing, m.
    pub spacing: f64,
    /// Mass of each particle, kg.
    pub mass: f64,
    /// Stiffness of every spring, N/m.
    pub stiffness: f64,
    /// Damping of every spring, N·s/m.
    pub damping: f64,
    /// Spring sets, e.g. `["structural", "shear"]`.
    pub springs: Vec<SpringSet>,
    /// Pinned particles.
    pub pins: Pins,
    /// Starting plane. Default `xy`.
    #[serde(default)]
    pub plane: GridPlane,
}

/// An explicit particle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticleSpec {
    /// Position, m.
    pub position: [f64; 3],
    /// Velocity, m/s. Default zero.
    #[serde(default)]
    pub velocity: [f64; 3],
    /// Mass, kg.
    pub mass: f64,
    /// Pinned particles never move. Default false.
    #[serde(default)]
    pub pinned: bool,
}

/// An explicit spring.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpringSpec {
    /// First particle index.
    pub i: usize,
    /// Second particle index.
    pub j: usize,
    /// Rest length, m. Default: the initial distance.
    #[serde(default)]
    pub rest_length: Option<f64>,
    /// Stiffness, N/m.
    pub stiffness: f64,
    /// Damping, N·s/m. Default 0.
    #[serde(default)]
    pub damping: f64,
}

/// A constant external force on one particle. Several forces on one particle add up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceSpec {
    /// Particle index.
    pub particle: usize,
    /// Force, N.
    pub force: [f64; 3],
}

/// A pin: the particle gets an inverse mass of zero and never moves. With `position`, it is
/// first moved there: the pin prescribes the particle's position.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PinSpec {
    /// Particle index.
    pub particle: usize,
    /// Prescribed position, m. Default: where the generator or the particle list put it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<[f64; 3]>,
}

/// Largest particle count a generator accepts: 2²⁴, a 4096 × 4096 cloth, which takes about
/// 10 GB with a fast stepper (a 1024 × 1024 cloth takes 0.6 GB). A larger scene is refused
/// before anything is allocated, rather than aborting when memory runs out.
pub const MAX_PARTICLES: usize = 1 << 24;

impl SceneSpec {
    /// Parses a TOML scene. `origin` names the source in error messages.
    pub fn from_toml(text: &str, origin: &Path) -> Result<Self> {
        toml::from_str(text)
            .map_err(|e| Error::Parse { path: origin.to_owned(), message: e.to_string().trim_end().to_owned() })
    }

    /// The TOML form, as `scenes --dump` prints it: a comment line, then the fields.
    /// [`SceneSpec::from_toml`] reads it back to an equal scene.
    #[must_use]
    pub fn to_toml(&self) -> String {
        let body = toml::to_string(self).expect("a scene always serialises");
        format!("# regcloth scene file; SI units (m, kg, s, N). Format: README.md, \"Scene files\".\n{body}")
    }

    /// Frame interval, s.
    #[must_use]
    pub fn frame_dt(&self) -> f64 {
        self.dt * self.substeps as f64
    }

    /// Checks the time settings.
    pub fn check_time(&self) -> Result<()> {
        crate::spring_model::check_step(self.dt)?;
        if self.substeps == 0 {
            return Err(Error::invalid("substeps", 0, "must be at least 1"));
        }
        Ok(())
    }

    /// Checks every field and builds the system.
    pub fn build(&self) -> Result<System> {
        self.check_time()?;
        let generators =
            [self.spring1d.is_some(), self.rope.is_some(), self.cloth.is_some()].iter().filter(|b| **b).count();
        let explicit = !self.particles.is_empty();
        if generators + usize::from(explicit) != 1 {
            return Err(Error::invalid(
                "scene",
                &self.name,
                "needs exactly one of [spring1d], [rope], [cloth] or a [[particles]] list",
            ));
        }
        if !explicit && !self.springs.is_empty() {
            return Err(Error::invalid("springs", self.springs.len(), "explicit springs need explicit [[particles]]"));
        }
        let gravity = DVec3::from_array(self.gravity);
        let (mut particles, springs, topology) = if let Some(s) = &self.spring1d {
            build_spring1d(s)?
        } else if let Some(r) = &self.rope {
            build_rope(r)?
        } else if let Some(c) = &self.cloth {
            build_cloth(c)?
        } else {
            build_explicit(&self.particles, &self.springs)?
        };
        for (n, f) in self.forces.iter().enumerate() {
            if f.particle >= particles.len() {
                return Err(Error::invalid(
                    format!("forces[{n}].particle"),
                    f.particle,
                    format!("particle index out of range (there are {} particles)", particles.len()),
                ));
            }
            let force = DVec3::from_array(f.force);
            if !force.is_finite() {
                return Err(Error::invalid(format!("forces[{n}].force"), format!("{:?}", f.force), "must be finite"));
            }
            particles.external_force[f.particle] += force;
        }
        for (n, pin) in self.pins.iter().enumerate() {
            let p = pin.particle;
            if p >= particles.len() {
                return Err(Error::invalid(
                    format!("pins[{n}].particle"),
                    p,
                    format!("particle index out of range (there are {} particles)", particles.len()),
                ));
            }
            if let Some(first) = self.pins[..n].iter().position(|q| q.particle == p) {
                return Err(Error::invalid(
                    format!("pins[{n}].particle"),
                    p,
                    format!("particle already pinned by pins[{first}]"),
                ));
            }
            if let Some(x) = pin.position {
                let x = DVec3::from_array(x);
                if !x.is_finite() {
                    return Err(Error::invalid(
                        format!("pins[{n}].position"),
                        format!("{:?}", x.to_array()),
                        "must be finite",
                    ));
                }
                particles.position[p] = x;
            }
            particles.inv_mass[p] = 0.0;
            particles.velocity[p] = DVec3::ZERO;
        }
        // The contact tables are checked here too, so that a bad collider fails before a run.
        self.contact_stage()?;
        System::new(particles, springs, gravity, topology)
    }
}

fn build_spring1d(s: &Spring1dSpec) -> Result<(Particles, Springs, Topology)> {
    check_positive("spring1d.mass", s.mass)?;
    check_non_negative("spring1d.stiffness", s.stiffness)?;
    check_non_negative("spring1d.damping", s.damping)?;
    check_positive("spring1d.rest_length", s.rest_length)?;
    if !(s.stretch.is_finite() && s.stretch > -s.rest_length) {
        return Err(Error::invalid("spring1d.stretch", s.stretch, "must be finite and greater than -rest_length"));
    }
    let mut p = Particles::default();
    p.push(DVec3::ZERO, s.mass, true);
    p.push(DVec3::new(s.rest_length + s.stretch, 0.0, 0.0), s.mass, false);
    let mut sp = Springs::default();
    // i = the moving particle, so that the spring's u points from the anchor to it.
    sp.push(1, 0, s.rest_length, s.stiffness, s.damping);
    Ok((p, sp, Topology::Line { nodes: 2 }))
}

fn build_rope(r: &RopeSpec) -> Result<(Particles, Springs, Topology)> {
    if r.nodes < 2 {
        return Err(Error::invalid("rope.nodes", r.nodes, "a rope needs at least 2 nodes"));
    }
    if r.nodes > MAX_PARTICLES {
        return Err(Error::invalid("rope.nodes", r.nodes, format!("at most {MAX_PARTICLES} nodes")));
    }
    check_positive("rope.spacing", r.spacing)?;
    check_positive("rope.mass", r.mass)?;
    check_non_negative("rope.stiffness", r.stiffness)?;
    check_non_negative("rope.damping", r.damping)?;
    let mut p = Particles::default();
    for n in 0..r.nodes {
        p.push(DVec3::new(0.0, -(n as f64) * r.spacing, 0.0), r.mass, n == 0);
    }
    let mut sp = Springs::default();
    for n in 1..r.nodes {
        sp.push(n, n - 1, r.spacing, r.stiffness, r.damping);
    }
    Ok((p, sp, Topology::Line { nodes: r.nodes }))
}

fn build_cloth(c: &ClothSpec) -> Result<(Particles, Springs, Topology)> {
    if c.width < 2 {
        return Err(Error::invalid("cloth.width", c.width, "a cloth needs at least 2 columns"));
    }
    if c.height < 2 {
        return Err(Error::invalid("cloth.height", c.height, "a cloth needs at least 2 rows"));
    }
    if c.width.checked_mul(c.height).is_none_or(|n| n > MAX_PARTICLES) {
        return Err(Error::invalid(
            "cloth.width x cloth.height",
            format!("{} x {}", c.width, c.height),
            format!("at most {MAX_PARTICLES} particles (4096 x 4096)"),
        ));
    }
    check_positive("cloth.spacing", c.spacing)?;
    check_positive("cloth.mass", c.mass)?;
    check_non_negative("cloth.stiffness", c.stiffness)?;
    check_non_negative("cloth.damping", c.damping)?;
    if c.springs.is_empty() {
        return Err(Error::invalid("cloth.springs", "[]", "list at least one of structural, shear, bend"));
    }
    let (w, h) = (c.width, c.height);
    let n = w * h;
    let mut pinned = vec![false; n];
    match &c.pins {
        Pins::None => {}
        Pins::TopRow => pinned[..w].fill(true),
        Pins::TopCorners => {
            pinned[0] = true;
            pinned[w - 1] = true;
        }
        Pins::List(list) => {
            for (k, &p) in list.iter().enumerate() {
                if p >= n {
                    return Err(Error::invalid(
                        format!("cloth.pins.list[{k}]"),
                        p,
                        format!("particle index out of range (there are {n} particles)"),
                    ));
                }
                if pinned[p] {
                    let first = list.iter().position(|&q| q == p).unwrap_or(k);
                    return Err(Error::invalid(
                        format!("cloth.pins.list[{k}]"),
                        p,
                        format!("particle already listed at cloth.pins.list[{first}]"),
                    ));
                }
                pinned[p] = true;
            }
        }
    }
    let row_axis = match c.plane {
        GridPlane::Xy => DVec3::NEG_Y,
        GridPlane::Xz => DVec3::Z,
    };
    let mut p = Particles::default();
    for row in 0..h {
        for col in 0..w {
            let x = DVec3::X * (col as f64 * c.spacing) + row_axis * (row as f64 * c.spacing);
            p.push(x, c.mass, pinned[row * w + col]);
        }
    }
    let idx = |row: usize, col: usize| row * w + col;
    let mut sp = Springs::default();
    let (k, d, l) = (c.stiffness, c.damping, c.spacing);
    let has = |s: SpringSet| c.springs.contains(&s);
    // Spring order: per set, row-major. Kept stable: golden runs depend on it.
    if has(SpringSet::Structural) {
        for row in 0..h {
            for col in 0..w {
                if col + 1 < w {
                    sp.push(idx(row, col), idx(row, col + 1), l, k, d);
                }
                if row + 1 < h {
                    sp.push(idx(row, col), idx(row + 1, col), l, k, d);
                }
            }
        }
    }
    if has(SpringSet::Shear) {
        let diag = l * std::f64::consts::SQRT_2;
        for row in 0..h - 1 {
            for col in 0..w - 1 {
                sp.push(idx(row, col), idx(row + 1, col + 1), diag, k, d);
                sp.push(idx(row, col + 1), idx(row + 1, col), diag, k, d);
            }
        }
    }
    if has(SpringSet::Bend) {
        for row in 0..h {
            for col in 0..w {
                if col + 2 < w {
                    sp.push(idx(row, col), idx(row, col + 2), 2.0 * l, k, d);
                }
                if row + 2 < h {
                    sp.push(idx(row, col), idx(row + 2, col), 2.0 * l, k, d);
                }
            }
        }
    }
    Ok((p, sp, Topology::Grid { width: w, height: h }))
}

fn build_explicit(ps: &[ParticleSpec], ss: &[SpringSpec]) -> Result<(Particles, Springs, Topology)> {
    let mut p = Particles::default();
    for (n, q) in ps.iter().enumerate() {
        check_positive(&format!("particles[{n}].mass"), q.mass)?;
        p.push(DVec3::from_array(q.position), q.mass, q.pinned);
        p.velocity[n] = DVec3::from_array(q.velocity);
    }
    let mut sp = Springs::default();
    for (n, s) in ss.iter().enumerate() {
        for (name, idx) in [("i", s.i), ("j", s.j)] {
            if idx >= ps.len() {
                return Err(Error::invalid(
                    format!("springs[{n}].{name}"),
                    idx,
                    format!("particle index out of range (there are {} particles)", ps.len()),
                ));
            }
        }
        if s.i == s.j {
            return Err(Error::invalid(format!("springs[{n}].j"), s.j, "a spring must join two different particles"));
        }
        let rest = match s.rest_length {
            Some(l) => l,
            None => {
                let d = p.position[s.i].distance(p.position[s.j]);
                if d == 0.0 {
                    return Err(Error::invalid(
                        format!("springs[{n}]"),
                        format!("({}, {})", s.i, s.j),
                        "the two particles coincide, so the spring has no direction and no default rest length",
                    ));
                }
                d
            }
        };
        check_positive(&format!("springs[{n}].rest_length"), rest)?;
        check_non_negative(&format!("springs[{n}].stiffness"), s.stiffness)?;
        check_non_negative(&format!("springs[{n}].damping"), s.damping)?;
        sp.push(s.i, s.j, rest, s.stiffness, s.damping);
    }
    Ok((p, sp, Topology::Points))
}

/// Resolves `name_or_path`: a built-in scene name, or a TOML scene file.
pub fn load(name_or_path: &str) -> Result<SceneSpec> {
    if let Some(spec) = builtin::get(name_or_path) {
        return Ok(spec);
    }
    let path = Path::new(name_or_path);
    if path.exists() {
        let text = crate::io::read_to_string(path)?;
        let mut spec = SceneSpec::from_toml(&text, path)?;
        spec.source_dir = SourceDir(Some(path.parent().map_or_else(|| Path::new(".").to_owned(), Path::to_owned)));
        return Ok(spec);
    }
    if name_or_path.ends_with(".toml") || name_or_path.contains('/') {
        return Err(Error::io(path, std::io::Error::new(std::io::ErrorKind::NotFound, "no such file")));
    }
    Err(Error::UnknownScene(name_or_path.to_owned()))
}
