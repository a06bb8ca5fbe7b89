//! The scene tables of contact: `[contact]`, `[[colliders]]`, `[wind]` and `[aero]`.
//!
//! ```toml
//! [contact]
//! thickness = 0.01          # m (default 0.01): the distance particles keep from colliders and each other
//! friction = 0.5            # Coulomb coefficient (default 0.5); static = dynamic unless given
//! static_friction = 0.6     # optional
//! self_collision = true     # default false
//!
//! [[colliders]]
//! shape = "sphere"          # "plane", "sphere", "capsule", "box" or "mesh"
//! center = [0.0, -1.0, 0.0]
//! radius = 0.5
//! # plane: point, normal; capsule: a, b, radius; box: center, half_extents, rotation
//! # (axis-angle, rad, default zero); mesh: path (a closed OBJ, relative to the scene file);
//! # any shape: velocity, angular_velocity (about the center, the capsule's midpoint, the
//! # plane's point or the mesh's origin), friction
//!
//! [wind]
//! velocity = [4.0, 0.0, 1.0]   # m/s
//! gust = 1.0                   # m/s RMS per axis (default 0)
//! gust_frequency = 0.5         # Hz (default 1)
//! seed = 7                     # default 0
//!
//! [aero]                       # per-triangle drag and lift of a [cloth] (Newton's tri_drag, tri_lift)
//! drag = 0.5                   # kg/m³ (default 0)
//! lift = 0.2                   # kg/m³ (default 0)
//! ```
//!
//! Any of `[[colliders]]`, `self_collision = true` or `[aero]` turns the contact stage on.
//! Every value is checked with an error naming its field (`colliders[1].radius`).

use super::SceneSpec;
use crate::contact::{obj, Air, Collider, ColliderGeometry, ContactSettings, ContactStage};
use crate::error::{check_non_negative, check_positive, Error, Result};
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// `[contact]`: the distance kept and the friction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// Distance particles keep from colliders and from each other, m. Default 0.01.
    #[serde(default = "default_thickness")]
    pub thickness: f64,
    /// Coulomb coefficient (dynamic, and static unless `static_friction`). Default 0.5.
    #[serde(default = "default_friction")]
    pub friction: f64,
    /// Static Coulomb coefficient. Default: `friction`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub static_friction: Option<f64>,
    /// Particles of the cloth keep `thickness` apart. Default false.
    #[serde(default)]
    pub self_collision: bool,
}

impl Default for ContactSpec {
    fn default() -> Self {
        ContactSpec {
            thickness: default_thickness(),
            friction: default_friction(),
            static_friction: None,
            self_collision: false,
        }
    }
}

fn default_thickness() -> f64 {
    0.01
}
fn default_friction() -> f64 {
    0.5
}
fn default_gust_frequency() -> f64 {
    1.0
}

/// A collider's shape name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShapeName {
    /// A half-space: `point`, `normal`.
    Plane,
    /// A ball: `center`, `radius`.
    Sphere,
    /// A capsule: `a`, `b`, `radius`.
    Capsule,
    /// A box: `center`, `half_extents`, `rotation`.
    Box,
    /// A closed OBJ mesh: `path`.
    Mesh,
}

/// One `[[colliders]]` entry; which fields it needs depends on `shape`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct ColliderSpec {
    pub shape: ShapeName,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_extents: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angular_velocity: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<f64>,
}

impl ColliderSpec {
    /// A collider of `shape` with no fields set.
    #[must_use]
    pub fn new(shape: ShapeName) -> Self {
        ColliderSpec {
            shape,
            point: None,
            normal: None,
            center: None,
            radius: None,
            a: None,
            b: None,
            half_extents: None,
            rotation: None,
            path: None,
            velocity: None,
            angular_velocity: None,
            friction: None,
        }
    }
}

/// `[wind]`: the air's velocity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindSpec {
    /// Mean wind velocity, m/s.
    pub velocity: [f64; 3],
    /// RMS gust speed per axis, m/s. Default 0.
    #[serde(default)]
    pub gust: f64,
    /// Typical gust frequency, Hz. Default 1.
    #[serde(default = "default_gust_frequency")]
    pub gust_frequency: f64,
    /// Seed of the gust noise. Default 0.
    #[serde(default)]
    pub seed: u64,
}

/// `[aero]`: per-triangle drag and lift coefficients.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AeroSpec {
    /// Drag coefficient, kg/m³. Default 0.
    #[serde(default)]
    pub drag: f64,
    /// Lift coefficient, kg/m³. Default 0.
    #[serde(default)]
    pub lift: f64,
}

fn finite_vec(field: &str, v: [f64; 3]) -> Result<DVec3> {
    let x = DVec3::from_array(v);
    if x.is_finite() {
        Ok(x)
    } else {
        Err(Error::invalid(field, format!("{v:?}"), "must be finite"))
    }
}

fn required<T: Copy>(field: &str, shape: ShapeName, v: Option<T>) -> Result<T> {
    v.ok_or_else(|| Error::invalid(field, "missing", format!("a {} collider needs it", shape_word(shape))))
}

fn shape_word(shape: ShapeName) -> &'static str {
    match shape {
        ShapeName::Plane => "plane",
        ShapeName::Sphere => "sphere",
        ShapeName::Capsule => "capsule",
        ShapeName::Box => "box",
        ShapeName::Mesh => "mesh",
    }
}

fn positive(field: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(Error::invalid(field, v, "must be positive"))
    }
}

impl ColliderSpec {
    /// Checks the entry (`at`: its field prefix, `colliders[n]`) and builds its collider;
    /// mesh paths are relative to `dir`.
    pub fn build(&self, at: &str, dir: Option<&std::path::Path>) -> Result<Collider> {
        let f = |name: &str| format!("{at}.{name}");
        let allowed: &[&str] = match self.shape {
            ShapeName::Plane => &["point", "normal"],
            ShapeName::Sphere => &["center", "radius"],
            ShapeName::Capsule => &["a", "b", "radius"],
            ShapeName::Box => &["center", "half_extents", "rotation"],
            ShapeName::Mesh => &["path"],
        };
        let given = [
            ("point", self.point.is_some()),
            ("normal", self.normal.is_some()),
            ("center", self.center.is_some()),
            ("radius", self.radius.is_some()),
            ("a", self.a.is_some()),
            ("b", self.b.is_some()),
            ("half_extents", self.half_extents.is_some()),
            ("rotation", self.rotation.is_some()),
            ("path", self.path.is_some()),
        ];
        if let Some((name, _)) = given.iter().find(|(name, set)| *set && !allowed.contains(name)) {
            return Err(Error::invalid(
                f(name),
                "given",
                format!("not a field of a {} collider (it takes {})", shape_word(self.shape), allowed.join(", ")),
            ));
        }
        let vec = |name: &str, v: Option<[f64; 3]>| -> Result<DVec3> {
            finite_vec(&f(name), required(&f(name), self.shape, v)?)
        };
        let geometry = match self.shape {
            ShapeName::Plane => {
                let normal = vec("normal", self.normal)?;
                if normal.length() < 1e-12 {
                    return Err(Error::invalid(f("normal"), format!("{:?}", normal.to_array()), "must not be zero"));
                }
                ColliderGeometry::Plane { point: vec("point", self.point)?, normal: normal.normalize() }
            }
            ShapeName::Sphere => ColliderGeometry::Sphere {
                center: vec("center", self.center)?,
                radius: positive(&f("radius"), required(&f("radius"), self.shape, self.radius)?)?,
            },
            ShapeName::Capsule => ColliderGeometry::Capsule {
                a: vec("a", self.a)?,
                b: vec("b", self.b)?,
                radius: positive(&f("radius"), required(&f("radius"), self.shape, self.radius)?)?,
            },
            ShapeName::Box => {
                let h = vec("half_extents", self.half_extents)?;
                if h.min_element().is_nan() || h.min_element() <= 0.0 {
                    return Err(Error::invalid(
                        f("half_extents"),
                        format!("{:?}", h.to_array()),
                        "every half extent must be positive (a degenerate box)",
                    ));
                }
                let rotation = finite_vec(&f("rotation"), self.rotation.unwrap_or([0.0; 3]))?;
                ColliderGeometry::Box { center: vec("center", self.center)?, half_extents: h, rotation }
            }
            ShapeName::Mesh => load_mesh(&f("path"), required(&f("path"), self.shape, self.path.as_ref())?, dir)?,
        };
        let velocity = finite_vec(&f("velocity"), self.velocity.unwrap_or([0.0; 3]))?;
        let angular_velocity = finite_vec(&f("angular_velocity"), self.angular_velocity.unwrap_or([0.0; 3]))?;
        let friction = match self.friction {
            Some(mu) => {
                check_non_negative(&f("friction"), mu)?;
                Some((mu, mu))
            }
            None => None,
        };
        Ok(Collider::new(geometry, velocity, angular_velocity, friction))
    }
}

fn load_mesh(field: &str, path: &str, dir: Option<&std::path::Path>) -> Result<ColliderGeometry> {
    let full = match dir {
        Some(d) if std::path::Path::new(path).is_relative() => d.join(path),
        _ => std::path::PathBuf::from(path),
    };
    let text = std::fs::read_to_string(&full)
        .map_err(|e| Error::invalid(field, path, format!("cannot read {}: {e}", full.display())))?;
    let (vertices, mut triangles) =
        obj::parse_obj(&text).map_err(|e| Error::invalid(field, path, format!("not a usable OBJ mesh: {e}")))?;
    obj::check_closed_mesh(&vertices, &mut triangles).map_err(|e| {
        Error::invalid(field, path, format!("a mesh collider must be a closed, manifold, oriented surface: {e}"))
    })?;
    crate::contact::collider::mesh_shape(&vertices, &triangles)
        .map_err(|e| Error::invalid(field, path, format!("parry refuses the mesh: {e}")))?;
    Ok(ColliderGeometry::Mesh { vertices, triangles })
}

impl SceneSpec {
    /// True when the scene has colliders, self-collision or air.
    #[must_use]
    pub fn has_contact(&self) -> bool {
        !self.colliders.is_empty() || self.contact.as_ref().is_some_and(|c| c.self_collision) || self.aero.is_some()
    }

    /// Checks `[contact]`, `[[colliders]]`, `[wind]` and `[aero]` and builds the contact stage;
    /// `None` when the scene has none of them. Mesh paths are relative to the scene file's
    /// folder ([`SceneSpec::source_dir`]).
    pub fn contact_stage(&self) -> Result<Option<ContactStage>> {
        let spec = self.contact.clone().unwrap_or_default();
        check_positive("contact.thickness", spec.thickness)?;
        check_non_negative("contact.friction", spec.friction)?;
        let static_friction = spec.static_friction.unwrap_or(spec.friction);
        check_non_negative("contact.static_friction", static_friction)?;
        let air = self.air()?;
        if !self.has_contact() {
            return Ok(None);
        }
        let settings = ContactSettings {
            thickness: spec.thickness,
            friction: spec.friction,
            static_friction,
            self_collision: spec.self_collision,
        };
        let colliders = self
            .colliders
            .iter()
            .enumerate()
            .map(|(n, c)| c.build(&format!("colliders[{n}]"), self.source_dir.0.as_deref()))
            .collect::<Result<Vec<_>>>()?;
        if air.is_some() && self.cloth.is_none() {
            return Err(Error::invalid("aero", "given", "air forces need a [cloth] grid's triangles"));
        }
        Ok(Some(ContactStage::new(settings, colliders, air)))
    }

    fn air(&self) -> Result<Option<Air>> {
        if self.wind.is_some() && self.aero.is_none() {
            return Err(Error::invalid("wind", "given", "wind acts through [aero] drag and lift: add an [aero] table"));
        }
        let Some(aero) = &self.aero else { return Ok(None) };
        check_non_negative("aero.drag", aero.drag)?;
        check_non_negative("aero.lift", aero.lift)?;
        let (wind, gust, gust_frequency, seed) = match &self.wind {
            None => (DVec3::ZERO, 0.0, 1.0, 0),
            Some(w) => {
                check_non_negative("wind.gust", w.gust)?;
                check_positive("wind.gust_frequency", w.gust_frequency)?;
                (finite_vec("wind.velocity", w.velocity)?, w.gust, w.gust_frequency, w.seed)
            }
        };
        Ok(Some(Air { wind, gust, gust_frequency, seed, drag: aero.drag, lift: aero.lift }))
    }
}
