//! Mesh views of a particle state, shared by every exporter.
//!
//! A [`Topology::Grid`] `width × height` (particle `row * width + col`, row 0 at the top) becomes
//! `(width − 1)(height − 1)` quads, each split into two triangles `(a, c, d)` and `(a, d, b)`
//! with `a = (r, c)`, `b = (r, c + 1)`, `c = (r + 1, c)`, `d = (r + 1, c + 1)`: counter-clockwise
//! seen from +z for a cloth that starts in the xy plane, so the front face looks at +z (and +y
//! for a cloth that starts in the xz plane). A [`Topology::Line`] becomes its segments; points
//! have neither.

use crate::error::{Error, Result};
use crate::system::Topology;
use glam::DVec3;

/// Axis-aligned bounding box, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Smallest corner.
    pub min: DVec3,
    /// Largest corner.
    pub max: DVec3,
}

impl Bounds {
    /// The box of `points`; `None` when there are none.
    #[must_use]
    pub fn of(points: &[DVec3]) -> Option<Self> {
        let first = *points.first()?;
        let mut b = Bounds { min: first, max: first };
        for p in points {
            b.min = b.min.min(*p);
            b.max = b.max.max(*p);
        }
        Some(b)
    }

    /// The smallest box holding both.
    #[must_use]
    pub fn union(self, other: Bounds) -> Self {
        Bounds { min: self.min.min(other.min), max: self.max.max(other.max) }
    }

    /// Centre of the box.
    #[must_use]
    pub fn center(&self) -> DVec3 {
        0.5 * (self.min + self.max)
    }

    /// Size of the box along each axis.
    #[must_use]
    pub fn size(&self) -> DVec3 {
        self.max - self.min
    }
}

/// The box of every frame of every trajectory (a fixed camera for an animation).
#[must_use]
pub fn trajectory_bounds(runs: &[&crate::Trajectory]) -> Option<Bounds> {
    runs.iter().filter_map(|t| Bounds::of(&t.positions)).reduce(Bounds::union)
}

/// Checks that a state has the particle count its topology needs.
pub fn check_state(state: &[DVec3], topology: &Topology) -> Result<()> {
    let need = match *topology {
        Topology::Points => state.len(),
        Topology::Line { nodes } => nodes,
        Topology::Grid { width, height } => width * height,
    };
    if state.len() != need {
        return Err(Error::invalid(
            "topology",
            format!("{topology:?}"),
            format!("needs {need} particles but the state has {}", state.len()),
        ));
    }
    if state.is_empty() {
        return Err(Error::invalid("state", "[]", "has no particles"));
    }
    if let Some(i) = state.iter().position(|p| !p.is_finite()) {
        return Err(Error::invalid(format!("state[{i}]"), state[i], "position is not finite"));
    }
    Ok(())
}

/// Triangles of a grid, two per cell, as particle indices; empty for other topologies.
#[must_use]
pub fn triangles(topology: &Topology) -> Vec<[u32; 3]> {
    let mut out = Vec::new();
    if let Topology::Grid { width: w, height: h } = *topology {
        let idx = |r: usize, c: usize| (r * w + c) as u32;
        for r in 0..h.saturating_sub(1) {
            for c in 0..w.saturating_sub(1) {
                let (a, b, cc, d) = (idx(r, c), idx(r, c + 1), idx(r + 1, c), idx(r + 1, c + 1));
                out.push([a, cc, d]);
                out.push([a, d, b]);
            }
        }
    }
    out
}

/// Quads of a grid `(a, c, d, b)` (counter-clockwise like [`triangles`]); empty otherwise.
#[must_use]
pub fn quads(topology: &Topology) -> Vec<[u32; 4]> {
    triangles(topology).chunks_exact(2).map(|t| [t[0][0], t[0][1], t[0][2], t[1][2]]).collect()
}

/// Segments of a line, as particle index pairs; empty for other topologies.
#[must_use]
pub fn segments(topology: &Topology) -> Vec<[u32; 2]> {
    match *topology {
        Topology::Line { nodes } => (1..nodes as u32).map(|i| [i - 1, i]).collect(),
        _ => Vec::new(),
    }
}

/// Structural edges: grid rows and columns, or line segments. Used for stretch colouring.
#[must_use]
pub fn structural_edges(topology: &Topology) -> Vec<[u32; 2]> {
    match *topology {
        Topology::Grid { width: w, height: h } => {
            let mut e = Vec::new();
            for r in 0..h {
                for c in 0..w {
                    let i = (r * w + c) as u32;
                    if c + 1 < w {
                        e.push([i, i + 1]);
                    }
                    if r + 1 < h {
                        e.push([i, i + w as u32]);
                    }
                }
            }
            e
        }
        _ => segments(topology),
    }
}

/// Unit normal of triangle `(a, b, c)` by the right-hand rule, times twice its area.
#[must_use]
pub fn face_normal(a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    (b - a).cross(c - a)
}

/// Area-weighted vertex normals of a grid (unit; +z for a flat cloth in the xy plane).
///
/// A vertex whose faces are all degenerate gets +z. Non-grid topologies give +z everywhere.
#[must_use]
pub fn vertex_normals(state: &[DVec3], topology: &Topology) -> Vec<DVec3> {
    let mut n = vec![DVec3::ZERO; state.len()];
    for t in triangles(topology) {
        let [a, b, c] = t.map(|i| i as usize);
        let f = face_normal(state[a], state[b], state[c]);
        n[a] += f;
        n[b] += f;
        n[c] += f;
    }
    n.iter().map(|v| v.try_normalize().unwrap_or(DVec3::Z)).collect()
}

/// Texture coordinates `(u, v)` of a grid with `v` growing downwards from row 0 (glTF's
/// convention; OBJ uses `1 − v`). `u = col / (width − 1)`, `v = row / (height − 1)`.
/// Non-grid topologies give `u` along the particle index and `v = 0`.
#[must_use]
pub fn uvs(topology: &Topology, particles: usize) -> Vec<[f64; 2]> {
    match *topology {
        Topology::Grid { width: w, height: h } => {
            let du = 1.0 / (w.max(2) - 1) as f64;
            let dv = 1.0 / (h.max(2) - 1) as f64;
            (0..w * h).map(|i| [(i % w) as f64 * du, (i / w) as f64 * dv]).collect()
        }
        _ => {
            let du = 1.0 / (particles.max(2) - 1) as f64;
            (0..particles).map(|i| [i as f64 * du, 0.0]).collect()
        }
    }
}

/// Guesses the topology of a state from its particle count and layout (frame 0 of a saved
/// trajectory, whose CSV does not store it).
///
/// * a **line** when every distance between consecutive particles is within 10 % of their
///   median (and non-zero): a rope at rest;
/// * else a **square grid** when the count is `s²` with `s ≥ 2`;
/// * else **points**.
#[must_use]
pub fn infer_topology(frame0: &[DVec3]) -> Topology {
    let n = frame0.len();
    if n >= 2 {
        let mut d: Vec<f64> = frame0.windows(2).map(|w| (w[1] - w[0]).length()).collect();
        d.sort_by(f64::total_cmp);
        let median = d[d.len() / 2];
        if median > 0.0 && d.iter().all(|x| (x - median).abs() <= 0.1 * median) {
            return Topology::Line { nodes: n };
        }
    }
    let s = (n as f64).sqrt().round() as usize;
    if s >= 2 && s * s == n {
        return Topology::Grid { width: s, height: s };
    }
    Topology::Points
}

/// Parses a topology written `grid:WxH`, `line` or `points` (`line` and `points` take the
/// particle count from the data).
pub fn parse_topology(text: &str, particles: usize) -> Result<Topology> {
    let t = text.trim();
    let bad = |why: &str| Error::invalid("topology", format!("'{text}'"), why.to_string());
    match t {
        "line" => Ok(Topology::Line { nodes: particles }),
        "points" => Ok(Topology::Points),
        _ => {
            let dims = t.strip_prefix("grid:").ok_or_else(|| bad("expected grid:WxH, line or points"))?;
            let (w, h) = dims.split_once(['x', 'X']).ok_or_else(|| bad("expected grid:WxH, e.g. grid:25x25"))?;
            let w: usize = w.trim().parse().map_err(|_| bad("grid width is not a positive integer"))?;
            let h: usize = h.trim().parse().map_err(|_| bad("grid height is not a positive integer"))?;
            if w < 2 || h < 2 {
                return Err(bad("a grid needs at least 2x2 particles"));
            }
            if w * h != particles {
                return Err(bad(&format!("grid has {} particles but the trajectory has {particles}", w * h)));
            }
            Ok(Topology::Grid { width: w, height: h })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat_grid(w: usize, h: usize) -> Vec<DVec3> {
        (0..w * h).map(|i| DVec3::new((i % w) as f64, -((i / w) as f64), 0.0)).collect()
    }

    #[test]
    fn grid_triangles_face_plus_z() {
        let topo = Topology::Grid { width: 4, height: 3 };
        let tris = triangles(&topo);
        assert_eq!(tris.len(), 2 * 3 * 2);
        let s = flat_grid(4, 3);
        for t in &tris {
            let n = face_normal(s[t[0] as usize], s[t[1] as usize], s[t[2] as usize]);
            assert!((n.normalize() - DVec3::Z).length() < 1e-12, "{n:?}");
        }
        for n in vertex_normals(&s, &topo) {
            assert!((n - DVec3::Z).length() < 1e-12);
        }
        assert_eq!(quads(&topo).len(), 6);
    }

    #[test]
    fn edges_and_segments() {
        assert_eq!(segments(&Topology::Line { nodes: 4 }), vec![[0, 1], [1, 2], [2, 3]]);
        assert_eq!(structural_edges(&Topology::Grid { width: 3, height: 2 }).len(), 2 * 2 + 3);
        assert!(triangles(&Topology::Points).is_empty());
    }

    #[test]
    fn infers_topologies() {
        assert_eq!(infer_topology(&flat_grid(5, 5)), Topology::Grid { width: 5, height: 5 });
        let rope: Vec<DVec3> = (0..9).map(|i| DVec3::new(0.0, -(i as f64), 0.0)).collect();
        assert_eq!(infer_topology(&rope), Topology::Line { nodes: 9 });
        let pts = vec![DVec3::ZERO, DVec3::X, DVec3::new(5.0, 0.0, 0.0)];
        assert_eq!(infer_topology(&pts), Topology::Points);
    }

    #[test]
    fn parses_topologies() {
        assert_eq!(parse_topology("grid:3x2", 6).unwrap(), Topology::Grid { width: 3, height: 2 });
        assert_eq!(parse_topology("line", 7).unwrap(), Topology::Line { nodes: 7 });
        let e = parse_topology("grid:3x3", 6).unwrap_err().to_string();
        assert!(e.contains("topology") && e.contains("9 particles"), "{e}");
        assert!(parse_topology("mesh", 6).is_err());
    }

    #[test]
    fn check_state_names_the_problem() {
        let e = check_state(&[DVec3::ZERO; 5], &Topology::Grid { width: 2, height: 2 }).unwrap_err();
        assert!(e.to_string().contains("needs 4 particles"));
        let e = check_state(&[DVec3::NAN], &Topology::Points).unwrap_err();
        assert!(e.to_string().contains("state[0]"));
    }
}
