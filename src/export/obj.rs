//! Wavefront OBJ sequence: one file per frame, `frame_0000.obj`, `frame_0001.obj`, …
//!
//! Every file holds the same object with the same vertex order, so sequence importers (Blender's
//! "Stop-motion OBJ" / mesh-sequence add-ons, Houdini's file SOP with `$F`) see one deforming
//! mesh. A grid is written as quads `f v/vt/vn` (counter-clockwise, front face towards +z for a
//! cloth that starts in the xy plane) with area-weighted vertex normals and UVs
//! `u = col/(W−1)`, `v = 1 − row/(H−1)` (OBJ's v grows upwards, so row 0 is the top of the
//! texture); a rope as one polyline `l`; points as `p` elements. Frames are numbered
//! consecutively from 0 in the order given; the header comment names the recorded frame.

use super::mesh::{check_state, quads, uvs, vertex_normals};
use crate::error::{Error, Result};
use crate::system::Topology;
use crate::Trajectory;
use glam::DVec3;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes one state as OBJ text. `comment` goes in the header.
pub fn write_obj(
    w: &mut dyn Write,
    state: &[DVec3],
    topology: &Topology,
    name: &str,
    comment: &str,
) -> std::io::Result<()> {
    writeln!(w, "# regcloth OBJ export")?;
    for line in comment.lines() {
        writeln!(w, "# {line}")?;
    }
    writeln!(w, "o {}", sanitize(name))?;
    for p in state {
        writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
    }
    match *topology {
        Topology::Grid { .. } => {
            for [u, v] in uvs(topology, state.len()) {
                writeln!(w, "vt {u} {}", 1.0 - v)?;
            }
            for n in vertex_normals(state, topology) {
                writeln!(w, "vn {} {} {}", n.x, n.y, n.z)?;
            }
            writeln!(w, "s 1")?;
            for q in quads(topology) {
                let [a, b, c, d] = q.map(|i| i + 1);
                writeln!(w, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c} {d}/{d}/{d}")?;
            }
        }
        Topology::Line { nodes } => {
            write!(w, "l")?;
            for i in 1..=nodes {
                write!(w, " {i}")?;
            }
            writeln!(w)?;
        }
        Topology::Points => {
            write!(w, "p")?;
            for i in 1..=state.len() {
                write!(w, " {i}")?;
            }
            writeln!(w)?;
        }
    }
    Ok(())
}

/// A name safe for files and OBJ object names: ASCII letters, digits, `-` and `_`.
#[must_use]
pub fn sanitize(name: &str) -> String {
    let s: String =
        name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect();
    if s.is_empty() {
        "run".into()
    } else {
        s
    }
}

/// Writes `frames` (recorded frame indices) of `run` into `dir` as `frame_NNNN.obj` (at least 4
/// digits, numbered from 0), each atomically; creates `dir`. Returns the paths written.
///
/// Every path is checked before the first is written (a directory in the way fails the call
/// with nothing written), and the `frame_N.obj` files of an older sequence in `dir` that this
/// one does not overwrite are removed afterwards: a mesh-sequence importer reads every
/// `frame_*.obj` of a folder, and stale frames would play after the new ones.
pub fn write_obj_sequence(dir: &Path, run: &Trajectory, name: &str, frames: &[usize]) -> Result<Vec<PathBuf>> {
    let mut staging = crate::io::Staging::empty();
    let out = stage_obj_sequence(&mut staging, dir, run, name, frames)?;
    staging.commit()?;
    remove_stale_frames(dir, &out)?;
    Ok(out)
}

/// Stages the files of [`write_obj_sequence`] in `staging` (nothing appears before its commit)
/// and returns their paths; call [`remove_stale_frames`] after the commit.
pub fn stage_obj_sequence(
    staging: &mut crate::io::Staging,
    dir: &Path,
    run: &Trajectory,
    name: &str,
    frames: &[usize],
) -> Result<Vec<PathBuf>> {
    if run.frames() == 0 {
        return Err(Error::invalid("run", name, "has no frames"));
    }
    check_state(run.frame(0), &run.topology)?;
    if let Some(&f) = frames.iter().find(|&&f| f >= run.frames()) {
        return Err(Error::invalid("frames", f, format!("the run has {} frames", run.frames())));
    }
    if dir.exists() && !dir.is_dir() {
        return Err(Error::io(dir, std::io::Error::other("not a folder: choose a folder for the OBJ sequence")));
    }
    let digits = frames.len().saturating_sub(1).to_string().len().max(4);
    let paths: Vec<PathBuf> = (0..frames.len()).map(|k| dir.join(format!("frame_{k:0digits$}.obj"))).collect();
    for path in &paths {
        crate::io::output_target(path)?;
    }
    for (path, &f) in paths.iter().zip(frames) {
        let time = if run.frame_dt > 0.0 { format!(", t = {} s", f as f64 * run.frame_dt) } else { String::new() };
        let comment = format!("{name}: recorded frame {f} of {}{time}", run.frames());
        staging.stage_file(path, |w| write_obj(w, run.frame(f), &run.topology, name, &comment))?;
    }
    Ok(paths)
}

/// Removes the files `frame_N.obj` (N all digits) of `dir` that are not in `kept`.
pub fn remove_stale_frames(dir: &Path, kept: &[PathBuf]) -> Result<()> {
    let is_frame = |name: &str| {
        name.strip_prefix("frame_")
            .and_then(|n| n.strip_suffix(".obj"))
            .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
    };
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let path = entry.map_err(|e| Error::io(dir, e))?.path();
        let stale = path.file_name().and_then(|n| n.to_str()).is_some_and(is_frame) && !kept.contains(&path);
        if stale && path.is_file() {
            std::fs::remove_file(&path).map_err(|e| Error::io(&path, e))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_counts() {
        let topo = Topology::Grid { width: 3, height: 2 };
        let s: Vec<DVec3> = (0..6).map(|i| DVec3::new((i % 3) as f64, -((i / 3) as f64), 0.0)).collect();
        let mut buf = Vec::new();
        write_obj(&mut buf, &s, &topo, "my cloth", "hello").unwrap();
        let text = String::from_utf8(buf).unwrap();
        let count = |p: &str| text.lines().filter(|l| l.starts_with(p)).count();
        assert_eq!((count("v "), count("vt "), count("vn "), count("f ")), (6, 6, 6, 2));
        assert!(text.contains("o my_cloth"));
        assert!(text.contains("f 1/1/1 4/4/4 5/5/5 2/2/2"));
    }

    #[test]
    fn rope_polyline() {
        let s = vec![DVec3::ZERO, DVec3::X, DVec3::Y];
        let mut buf = Vec::new();
        write_obj(&mut buf, &s, &Topology::Line { nodes: 3 }, "rope", "").unwrap();
        assert!(String::from_utf8(buf).unwrap().contains("\nl 1 2 3\n"));
    }
}
