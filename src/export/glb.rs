//! glTF 2.0 binary (`.glb`) holding a whole run as a morph-target animation.
//!
//! # Layout
//! * One node and one mesh per run (named by the run's label); a second run is placed beside
//!   the first, shifted along +x by 1.2 times the first run's width, for a side-by-side
//!   comparison.
//! * The mesh's base shape is the first exported frame: `POSITION` (f32, with `min`/`max`),
//!   and for a grid `NORMAL`, `TEXCOORD_0` (`u = col/(W−1)`, `v = row/(H−1)`) and triangle
//!   indices (u32). A rope is a `LINES` primitive, points a `POINTS` primitive.
//! * Every further exported frame `k` is a morph target holding the displacement
//!   `x_k − x_0` (and, for a grid, the normal change), named `frame_NNNN` in
//!   `mesh.extras.targetNames` (Blender turns them into shape keys with these names).
//! * One animation, `simulation`, drives each node's morph `weights` with a `LINEAR` sampler:
//!   at time `t_k` weight `k` is 1 and the others 0, so playback interpolates linearly between
//!   recorded frames. Times are simulated seconds (recorded frame × `frame_dt`), or `k / fps`
//!   when the interval is unknown.
//! * A double-sided material, as cloth is seen from both sides.
//!
//! Blender's importer (File › Import › glTF 2.0) turns this into a mesh with one shape key per
//! frame and an action that plays them. Everything lives in one 4-byte-aligned binary buffer.

use super::gif::check_runs;
use super::mesh::{triangles, uvs, vertex_normals, Bounds};
use crate::error::{Error, Result};
use crate::system::Topology;
use crate::Trajectory;
use serde_json::{json, Value};
use std::path::Path;

const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;

/// The glTF document being assembled: JSON arrays plus the binary buffer.
#[derive(Default)]
struct Builder {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Builder {
    /// Appends a buffer view; returns its index.
    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        debug_assert_eq!(self.bin.len() % 4, 0);
        let mut v = json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.bin.extend_from_slice(bytes);
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        self.views.push(v);
        self.views.len() - 1
    }

    /// An f32 accessor of `kind` ("SCALAR", "VEC2", "VEC3") over `data`; `min_max` adds the
    /// per-component bounds.
    fn floats(&mut self, data: &[f32], kind: &str, target: Option<u32>, min_max: bool) -> usize {
        let comps = match kind {
            "SCALAR" => 1,
            "VEC2" => 2,
            _ => 3,
        };
        let bytes: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
        let view = self.view(&bytes, target);
        let mut a = json!({"bufferView": view, "componentType": FLOAT, "count": data.len() / comps, "type": kind});
        if min_max {
            let mut lo = vec![f32::INFINITY; comps];
            let mut hi = vec![f32::NEG_INFINITY; comps];
            for c in data.chunks_exact(comps) {
                for k in 0..comps {
                    lo[k] = lo[k].min(c[k]);
                    hi[k] = hi[k].max(c[k]);
                }
            }
            a["min"] = json!(lo);
            a["max"] = json!(hi);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    fn indices(&mut self, data: &[u32]) -> usize {
        let bytes: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
        let view = self.view(&bytes, Some(ELEMENT_ARRAY_BUFFER));
        self.accessors
            .push(json!({"bufferView": view, "componentType": UNSIGNED_INT, "count": data.len(), "type": "SCALAR"}));
        self.accessors.len() - 1
    }
}

fn vec3s(points: impl Iterator<Item = glam::DVec3>) -> Vec<f32> {
    points.flat_map(|p| [p.x as f32, p.y as f32, p.z as f32]).collect()
}

/// Builds the GLB bytes of one run, or two side by side; `frames` are the recorded frame
/// indices to export (the first is the base shape), e.g. from
/// [`sample_frames`](super::gif::sample_frames). A shorter run holds its last frame. `fps` is
/// used for times only when the runs' `frame_dt` is unknown.
pub fn glb_bytes(runs: &[(&str, &Trajectory)], frames: &[usize], fps: f64) -> Result<Vec<u8>> {
    check_export(runs, frames, fps)?;
    let dt = runs.iter().map(|(_, t)| t.frame_dt).find(|d| *d > 0.0).unwrap_or(0.0);
    let times: Vec<f32> =
        frames.iter().enumerate().map(|(k, &f)| if dt > 0.0 { f as f64 * dt } else { k as f64 / fps } as f32).collect();
    let n_targets = frames.len() - 1;

    let mut b = Builder::default();
    let mut meshes = Vec::new();
    let mut nodes = Vec::new();
    let mut channels = Vec::new();
    let mut samplers = Vec::new();
    let time_acc = (n_targets > 0).then(|| b.floats(&times, "SCALAR", None, true));
    let mut offset_x = 0.0;
    for (r, (label, run)) in runs.iter().enumerate() {
        let frame = |f: usize| run.frame(f.min(run.frames() - 1));
        let mesh = run_mesh(&mut b, label, run, frames);
        meshes.push(mesh);
        let mut node = json!({"name": label, "mesh": r});
        if offset_x != 0.0 {
            node["translation"] = json!([offset_x as f32, 0.0f32, 0.0f32]);
        }
        nodes.push(node);
        if r == 0 {
            let all: Vec<glam::DVec3> = frames.iter().flat_map(|&f| frame(f).iter().copied()).collect();
            let bx = Bounds::of(&all).expect("non-empty run");
            offset_x = 1.2 * bx.size().x.max(bx.size().y).max(1e-3);
        }
        if let Some(time_acc) = time_acc {
            let out = keyframe_weights(&mut b, frames.len());
            samplers.push(json!({"input": time_acc, "output": out, "interpolation": "LINEAR"}));
            channels.push(json!({"sampler": samplers.len() - 1, "target": {"node": r, "path": "weights"}}));
        }
    }
    let mut doc = json!({
        "asset": {"version": "2.0", "generator": concat!("regcloth ", env!("CARGO_PKG_VERSION"))},
        "scene": 0,
        "scenes": [{"name": "regcloth", "nodes": (0..runs.len()).collect::<Vec<_>>()}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": [{
            "name": "cloth",
            "doubleSided": true,
            "pbrMetallicRoughness": {"baseColorFactor": [0.29, 0.5, 0.77, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.8}
        }],
        "accessors": b.accessors,
        "bufferViews": b.views,
        "buffers": [{"byteLength": b.bin.len()}],
    });
    if !channels.is_empty() {
        doc["animations"] = json!([{"name": "simulation", "channels": channels, "samplers": samplers}]);
    }
    let json_text = serde_json::to_vec(&doc).map_err(|e| Error::Export(format!("glTF JSON: {e}")))?;
    Ok(assemble_glb(&json_text, &b.bin))
}

/// Checks the runs, the frames to export (at least one, increasing, within the longest run)
/// and the frame rate.
fn check_export(runs: &[(&str, &Trajectory)], frames: &[usize], fps: f64) -> Result<()> {
    check_runs(runs)?;
    if frames.is_empty() {
        return Err(Error::invalid("frames", "[]", "need at least one frame to export"));
    }
    if !(fps.is_finite() && fps > 0.0) {
        return Err(Error::invalid("fps", fps, "must be a positive number"));
    }
    if let Some(w) = frames.windows(2).find(|w| w[1] <= w[0]) {
        return Err(Error::invalid("frames", format!("{} then {}", w[0], w[1]), "must increase"));
    }
    let longest = runs.iter().map(|(_, t)| t.frames()).max().unwrap_or(0);
    if let Some(&f) = frames.iter().find(|&&f| f >= longest) {
        return Err(Error::invalid("frames", f, format!("the longest run has {longest} frames")));
    }
    Ok(())
}

/// The mesh of one run: its first exported frame as the base mesh (positions; normals and UVs
/// for a grid), each later frame as a morph target of position (and normal) differences.
fn run_mesh(b: &mut Builder, label: &str, run: &Trajectory, frames: &[usize]) -> serde_json::Value {
    let n_targets = frames.len() - 1;
    let frame = |f: usize| run.frame(f.min(run.frames() - 1));
    let topo = &run.topology;
    let base = frame(frames[0]);
    let is_grid = matches!(topo, Topology::Grid { .. });
    let base_pos = vec3s(base.iter().copied());
    let pos_acc = b.floats(&base_pos, "VEC3", Some(ARRAY_BUFFER), true);
    let mut attributes = json!({"POSITION": pos_acc});
    let base_n = vertex_normals(base, topo);
    if is_grid {
        attributes["NORMAL"] = json!(b.floats(&vec3s(base_n.iter().copied()), "VEC3", Some(ARRAY_BUFFER), false));
        let uv: Vec<f32> = uvs(topo, base.len()).iter().flat_map(|[u, v]| [*u as f32, *v as f32]).collect();
        attributes["TEXCOORD_0"] = json!(b.floats(&uv, "VEC2", Some(ARRAY_BUFFER), false));
    }
    let (mode, index_data): (u32, Vec<u32>) = match *topo {
        Topology::Grid { .. } => (4, triangles(topo).into_iter().flatten().collect()),
        Topology::Line { .. } => (1, super::mesh::segments(topo).into_iter().flatten().collect()),
        Topology::Points => (0, Vec::new()),
    };
    let mut targets = Vec::with_capacity(n_targets);
    let mut names = Vec::with_capacity(n_targets);
    for (k, &f) in frames.iter().enumerate().skip(1) {
        let s = frame(f);
        let d = vec3s(s.iter().zip(base).map(|(p, p0)| *p - *p0));
        let mut t = json!({"POSITION": b.floats(&d, "VEC3", Some(ARRAY_BUFFER), true)});
        if is_grid {
            let n = vertex_normals(s, topo);
            let dn = vec3s(n.iter().zip(&base_n).map(|(a, a0)| *a - *a0));
            t["NORMAL"] = json!(b.floats(&dn, "VEC3", Some(ARRAY_BUFFER), false));
        }
        targets.push(t);
        names.push(format!("frame_{k:04}"));
    }
    let mut prim = json!({"attributes": attributes, "mode": mode, "material": 0});
    if !index_data.is_empty() {
        prim["indices"] = json!(b.indices(&index_data));
    }
    let mut mesh = json!({"name": label, "primitives": [prim]});
    if n_targets > 0 {
        mesh["primitives"][0]["targets"] = json!(targets);
        mesh["weights"] = json!(vec![0.0f32; n_targets]);
        mesh["extras"] = json!({"targetNames": names});
    }
    mesh
}

/// The morph weights of the animation's sampler: weight k−1 rises to 1 at time k, a one-hot
/// row per keyframe (row 0 all zero).
fn keyframe_weights(b: &mut Builder, keyframes: usize) -> usize {
    let n_targets = keyframes - 1;
    let mut w = vec![0.0f32; keyframes * n_targets];
    for k in 1..keyframes {
        w[k * n_targets + (k - 1)] = 1.0;
    }
    b.floats(&w, "SCALAR", None, false)
}

/// Packs a JSON chunk (padded with spaces) and a BIN chunk (padded with zeros) into a GLB
/// container: 12-byte header `glTF`, version 2, total length.
#[must_use]
pub fn assemble_glb(json_text: &[u8], bin: &[u8]) -> Vec<u8> {
    let pad = |n: usize| (4 - n % 4) % 4;
    let jlen = json_text.len() + pad(json_text.len());
    let blen = bin.len() + pad(bin.len());
    let total = 12 + 8 + jlen + if bin.is_empty() { 0 } else { 8 + blen };
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(jlen as u32).to_le_bytes());
    out.extend_from_slice(&0x4E4F_534Au32.to_le_bytes());
    out.extend_from_slice(json_text);
    out.resize(out.len() + pad(json_text.len()), b' ');
    if !bin.is_empty() {
        out.extend_from_slice(&(blen as u32).to_le_bytes());
        out.extend_from_slice(&0x004E_4942u32.to_le_bytes());
        out.extend_from_slice(bin);
        out.resize(out.len() + pad(bin.len()), 0);
    }
    out
}

/// Writes [`glb_bytes`] to `path`, atomically.
pub fn write_glb(path: &Path, runs: &[(&str, &Trajectory)], frames: &[usize], fps: f64) -> Result<()> {
    crate::io::write_bytes_atomic(path, &glb_bytes(runs, frames, fps)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn container_is_aligned() {
        let g = assemble_glb(b"{}", &[1, 2, 3]);
        assert_eq!(&g[0..4], b"glTF");
        assert_eq!(g.len() % 4, 0);
        assert_eq!(u32::from_le_bytes(g[8..12].try_into().unwrap()) as usize, g.len());
        assert_eq!(u32::from_le_bytes(g[12..16].try_into().unwrap()), 4);
        assert_eq!(&g[20..24], b"{}  ");
    }
}
