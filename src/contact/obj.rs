//! Mesh colliders from Wavefront OBJ files: `v x y z` vertices and `f` faces (polygons are
//! split into fans; `v/vt/vn` forms and negative indices are accepted; everything else is
//! ignored).
//!
//! A mesh collider must bound a solid, since a particle's side (inside or out) comes from the
//! mesh's pseudo-normals: [`check_closed_mesh`] wants every edge shared by exactly two
//! triangles that run along it in opposite directions (closed, manifold, consistently
//! oriented), no triangle of zero area, and a non-zero enclosed volume. A mesh wound inwards
//! (negative volume) is turned outwards.

use glam::DVec3;
use std::collections::HashMap;

/// Reads an OBJ text into vertices and triangles. Errors say what is wrong and on which line.
pub fn parse_obj(text: &str) -> Result<(Vec<DVec3>, Vec<[u32; 3]>), String> {
    let mut vertices = Vec::new();
    let mut faces: Vec<(usize, Vec<i64>)> = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line_no = n + 1;
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let xs: Vec<f64> = words
                    .take(3)
                    .map(|w| {
                        w.parse::<f64>().map_err(|_| format!("line {line_no}: vertex coordinate {w:?} is not a number"))
                    })
                    .collect::<Result<_, _>>()?;
                if xs.len() != 3 {
                    return Err(format!("line {line_no}: a vertex needs three coordinates"));
                }
                let v = DVec3::new(xs[0], xs[1], xs[2]);
                if !v.is_finite() {
                    return Err(format!("line {line_no}: vertex {:?} is not finite", v.to_array()));
                }
                vertices.push(v);
            }
            Some("f") => {
                let idx: Vec<i64> = words
                    .map(|w| {
                        let first = w.split('/').next().unwrap_or("");
                        first.parse::<i64>().map_err(|_| format!("line {line_no}: face index {w:?} is not an integer"))
                    })
                    .collect::<Result<_, _>>()?;
                if idx.len() < 3 {
                    return Err(format!("line {line_no}: a face needs at least three vertices"));
                }
                faces.push((line_no, idx));
            }
            _ => {}
        }
    }
    let mut triangles = Vec::new();
    for (line_no, idx) in faces {
        let resolve = |i: i64| -> Result<u32, String> {
            let k = if i > 0 { i - 1 } else { vertices.len() as i64 + i };
            if i == 0 || k < 0 || k >= vertices.len() as i64 {
                return Err(format!(
                    "line {line_no}: face index {i} out of range (there are {} vertices)",
                    vertices.len()
                ));
            }
            Ok(k as u32)
        };
        let first = resolve(idx[0])?;
        for w in idx[1..].windows(2) {
            triangles.push([first, resolve(w[0])?, resolve(w[1])?]);
        }
    }
    if triangles.is_empty() {
        return Err("has no faces".to_owned());
    }
    Ok((vertices, triangles))
}

/// Checks that the mesh is closed, manifold and consistently oriented with no degenerate
/// triangle, and orients it outwards. Returns why not otherwise.
pub fn check_closed_mesh(vertices: &[DVec3], triangles: &mut [[u32; 3]]) -> Result<(), String> {
    let mut directed: HashMap<(u32, u32), usize> = HashMap::with_capacity(triangles.len() * 3);
    for (t, tri) in triangles.iter().enumerate() {
        let [a, b, c] = tri.map(|i| vertices[i as usize]);
        if (b - a).cross(c - a).length() <= 1e-14 * (b - a).length_squared().max((c - a).length_squared()) {
            return Err(format!("triangle {t} has zero area"));
        }
        for (p, q) in [(tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])] {
            if let Some(other) = directed.insert((p, q), t) {
                return Err(format!(
                    "non-manifold or inconsistently oriented: edge {p}-{q} is used in the same direction by triangles {other} and {t}"
                ));
            }
        }
    }
    let mut keys: Vec<_> = directed.keys().copied().collect();
    keys.sort_unstable();
    if let Some((p, q)) = keys.into_iter().find(|(p, q)| !directed.contains_key(&(*q, *p))) {
        return Err(format!("not closed: edge {p}-{q} of triangle {} has no neighbour across it", directed[&(p, q)]));
    }
    let volume: f64 = triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| vertices[i as usize]);
            a.dot(b.cross(c)) / 6.0
        })
        .sum();
    if volume.abs() <= 1e-15 {
        return Err("encloses no volume".to_owned());
    }
    if volume < 0.0 {
        for t in triangles.iter_mut() {
            t.swap(1, 2);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const CUBE: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
        f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";

    #[test]
    fn a_cube_is_closed_and_one_face_less_is_not() {
        let (v, mut t) = parse_obj(CUBE).unwrap();
        assert_eq!((v.len(), t.len()), (8, 12));
        check_closed_mesh(&v, &mut t).unwrap();
        let open = CUBE.lines().take(13).collect::<Vec<_>>().join("\n");
        let (v, mut t) = parse_obj(&open).unwrap();
        assert!(check_closed_mesh(&v, &mut t).unwrap_err().contains("not closed"));
        assert!(parse_obj("v 0 0 0\n").unwrap_err().contains("no faces"));
        assert!(parse_obj("v 0 0 0\nf 1 2 3\n").unwrap_err().contains("out of range"));
    }

    #[test]
    fn an_inward_cube_is_turned_outwards() {
        let (v, mut t) = parse_obj(CUBE).unwrap();
        for tri in &mut t {
            tri.swap(1, 2);
        }
        check_closed_mesh(&v, &mut t).unwrap();
        let vol: f64 = t.iter().map(|t| v[t[0] as usize].dot(v[t[1] as usize].cross(v[t[2] as usize])) / 6.0).sum();
        assert!((vol - 1.0).abs() < 1e-12, "{vol}");
    }
}
