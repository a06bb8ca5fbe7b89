//! Rigid colliders: a parry shape in its own frame, and a prescribed rigid motion.
//!
//! A collider's frame has its origin at the collider's reference point `c` (a sphere's or a
//! box's center, a capsule's midpoint, a plane's point, the origin of a mesh's OBJ file) and its
//! rotation `R`. Under a constant linear velocity `v` and angular velocity `ω` the pose at time
//! `t` is exact: `c(t) = c₀ + v t`, `R(t) = exp([ω] t) R₀` (the rotation by the angle `|ω| t`
//! about `ω`), and a point `x` of the collider moves with `v + ω × (x − c(t))`.
//!
//! Queries go through parry's `PointQuery` on the shape in its own frame: the world point is
//! taken into the frame (`Rᵀ (x − c)`), projected onto the shape's boundary, and the signed
//! distance (negative inside) and the outward normal are taken back to the world.

use glam::{DQuat, DVec3};
use parry3d_f64::math::{Pose, Rotation, Vector};
use parry3d_f64::shape::{Shape, SharedShape};

/// The geometry of a collider, in world coordinates at time zero, as the scene gives it.
#[derive(Debug, Clone, PartialEq)]
pub enum ColliderGeometry {
    /// The half-space below a plane through `point` with unit outward `normal`.
    Plane {
        /// A point of the plane, m.
        point: DVec3,
        /// Unit outward normal.
        normal: DVec3,
    },
    /// A solid ball.
    Sphere {
        /// Center, m.
        center: DVec3,
        /// Radius, m.
        radius: f64,
    },
    /// The points within `radius` of the segment `a`–`b`.
    Capsule {
        /// First end of the axis, m.
        a: DVec3,
        /// Second end of the axis, m.
        b: DVec3,
        /// Radius, m.
        radius: f64,
    },
    /// A box with `half_extents` along its axes, rotated by `rotation` about its center.
    Box {
        /// Center, m.
        center: DVec3,
        /// Half extents along the box's own axes, m.
        half_extents: DVec3,
        /// Axis-angle rotation (the axis scaled by the angle), rad.
        rotation: DVec3,
    },
    /// A closed, consistently oriented triangle mesh.
    Mesh {
        /// Vertices, m.
        vertices: Vec<DVec3>,
        /// Triangles, counter-clockwise seen from outside.
        triangles: Vec<[u32; 3]>,
    },
}

/// A collider: its geometry, its rigid motion and its friction.
#[derive(Clone)]
pub struct Collider {
    /// The geometry at time zero (for drawing and reports).
    pub geometry: ColliderGeometry,
    /// Linear velocity of the reference point, m/s.
    pub velocity: DVec3,
    /// Angular velocity about the reference point, rad/s.
    pub angular_velocity: DVec3,
    /// `(static, dynamic)` Coulomb coefficients for this collider; `None`: the scene's.
    pub friction: Option<(f64, f64)>,
    shape: SharedShape,
    origin: DVec3,
    rotation: DQuat,
    /// False for a half-space: no bounding box to cull with.
    bounded: bool,
}

impl std::fmt::Debug for Collider {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Collider")
            .field("geometry", &self.geometry)
            .field("velocity", &self.velocity)
            .field("angular_velocity", &self.angular_velocity)
            .field("friction", &self.friction)
            .finish_non_exhaustive()
    }
}

/// A collider's pose at one time, with its world bounding box grown by the contact distance.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PlacedCollider {
    pub(crate) origin: DVec3,
    pub(crate) rotation: DQuat,
    pub(crate) velocity: DVec3,
    pub(crate) angular_velocity: DVec3,
    /// Grown bounding box; `None` for an unbounded shape.
    pub(crate) bounds: Option<(DVec3, DVec3)>,
}

/// The signed distance from a point to a collider's surface and the outward normal there.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SurfacePoint {
    /// Signed distance, negative inside, m.
    pub(crate) distance: f64,
    /// Unit outward normal, world.
    pub(crate) normal: DVec3,
}

pub(crate) fn to_parry(v: DVec3) -> Vector {
    Vector::new(v.x, v.y, v.z)
}
pub(crate) fn from_parry(v: Vector) -> DVec3 {
    DVec3::new(v.x, v.y, v.z)
}

impl Collider {
    /// A collider over `geometry`, already checked (see `scene::contact`). A mesh is expected
    /// closed and consistently oriented (outward).
    ///
    /// # Panics
    /// Never for checked geometry; a mesh that parry refuses is reported by the scene's checks.
    #[must_use]
    pub fn new(
        geometry: ColliderGeometry,
        velocity: DVec3,
        angular_velocity: DVec3,
        friction: Option<(f64, f64)>,
    ) -> Self {
        let (shape, origin, rotation, bounded) = match &geometry {
            ColliderGeometry::Plane { point, normal } => {
                (SharedShape::halfspace(to_parry(*normal)), *point, DQuat::IDENTITY, false)
            }
            ColliderGeometry::Sphere { center, radius } => (SharedShape::ball(*radius), *center, DQuat::IDENTITY, true),
            ColliderGeometry::Capsule { a, b, radius } => {
                let mid = (*a + *b) * 0.5;
                (SharedShape::capsule(to_parry(*a - mid), to_parry(*b - mid), *radius), mid, DQuat::IDENTITY, true)
            }
            ColliderGeometry::Box { center, half_extents, rotation } => (
                SharedShape::cuboid(half_extents.x, half_extents.y, half_extents.z),
                *center,
                DQuat::from_scaled_axis(*rotation),
                true,
            ),
            ColliderGeometry::Mesh { vertices, triangles } => {
                let shape = mesh_shape(vertices, triangles).expect("a checked mesh builds");
                (shape, DVec3::ZERO, DQuat::IDENTITY, true)
            }
        };
        Collider { geometry, velocity, angular_velocity, friction, shape, origin, rotation, bounded }
    }

    /// The pose at time `t` (exact for constant velocities), with the world bounding box
    /// grown by `margin`.
    pub(crate) fn placed(&self, t: f64, margin: f64) -> PlacedCollider {
        let origin = self.origin + self.velocity * t;
        let rotation = (DQuat::from_scaled_axis(self.angular_velocity * t) * self.rotation).normalize();
        let bounds = self.bounded.then(|| {
            let aabb = self.shape.compute_aabb(&pose(origin, rotation));
            (from_parry(aabb.mins) - DVec3::splat(margin), from_parry(aabb.maxs) + DVec3::splat(margin))
        });
        PlacedCollider { origin, rotation, velocity: self.velocity, angular_velocity: self.angular_velocity, bounds }
    }

    /// Signed distance and outward normal at world point `x` for the collider at `placed`.
    ///
    /// A plane and a sphere are the closed forms `n·(x − p)` and `|x − c| − r` (the same
    /// values parry gives, an order of magnitude faster than a query through `dyn Shape`);
    /// the other shapes go through parry.
    pub(crate) fn surface(&self, placed: &PlacedCollider, x: DVec3) -> SurfacePoint {
        match self.geometry {
            ColliderGeometry::Plane { normal, .. } => {
                let n = placed.rotation * normal;
                return SurfacePoint { distance: n.dot(x - placed.origin), normal: n };
            }
            ColliderGeometry::Sphere { radius, .. } => {
                let r = x - placed.origin;
                let len = r.length();
                let normal = if len > 1e-12 { r / len } else { placed.rotation * DVec3::Y };
                return SurfacePoint { distance: len - radius, normal };
            }
            _ => {}
        }
        let local = placed.rotation.inverse() * (x - placed.origin);
        let (proj, feature) = self.shape.project_local_point_and_get_feature(to_parry(local));
        let offset = local - from_parry(proj.point);
        let len = offset.length();
        let sign = if proj.is_inside { -1.0 } else { 1.0 };
        let normal_local = if len > 1e-12 {
            offset * (sign / len)
        } else {
            self.shape.feature_normal_at_point(proj.subshape, feature, proj.point).map_or(DVec3::Y, from_parry)
        };
        SurfacePoint { distance: sign * len, normal: placed.rotation * normal_local }
    }

    /// The parry shape, in the collider's frame.
    #[must_use]
    pub fn shape(&self) -> &dyn Shape {
        self.shape.as_ref()
    }
}

impl PlacedCollider {
    /// Velocity of the collider's material point at `x`, m/s.
    pub(crate) fn velocity_at(&self, x: DVec3) -> DVec3 {
        self.velocity + self.angular_velocity.cross(x - self.origin)
    }

    /// False when `x` is outside the grown bounding box (so farther than the margin).
    pub(crate) fn may_touch(&self, x: DVec3) -> bool {
        match self.bounds {
            None => true,
            Some((lo, hi)) => x.cmpge(lo).all() && x.cmple(hi).all(),
        }
    }
}

fn pose(origin: DVec3, rotation: DQuat) -> Pose {
    let r = Rotation::from_xyzw(rotation.x, rotation.y, rotation.z, rotation.w);
    Pose::from_parts(to_parry(origin), r)
}

/// The parry triangle mesh of a checked mesh, with pseudo-normals for inside tests.
pub(crate) fn mesh_shape(vertices: &[DVec3], triangles: &[[u32; 3]]) -> Result<SharedShape, String> {
    use parry3d_f64::shape::TriMeshFlags;
    let verts = vertices.iter().map(|v| to_parry(*v)).collect();
    SharedShape::trimesh_with_flags(verts, triangles.to_vec(), TriMeshFlags::ORIENTED).map_err(|e| e.to_string())
}
