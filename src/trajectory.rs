//! Recorded particle positions over frames, and their CSV form.
//!
//! The CSV has the header `frame,particle,x,y,z`, one row per particle per frame, frame 0
//! being the initial state. Floats are written with Rust's shortest round-trip formatting, so
//! reading a file back gives the same bits.

use crate::error::{Error, Result};
use crate::system::Topology;
use glam::DVec3;
use std::io::Write;
use std::path::Path;

/// The CSV header line.
pub const CSV_HEADER: &str = "frame,particle,x,y,z";

/// Writes the CSV header line, for writers that stream frames with [`write_csv_frame`].
pub fn write_csv_header(w: &mut dyn Write) -> std::io::Result<()> {
    writeln!(w, "{CSV_HEADER}")
}

/// Writes the rows of frame `frame`: one `frame,particle,x,y,z` row per particle, floats in
/// shortest round-trip form.
pub fn write_csv_frame(w: &mut dyn Write, frame: usize, positions: &[DVec3]) -> std::io::Result<()> {
    for (p, x) in positions.iter().enumerate() {
        writeln!(w, "{frame},{p},{:?},{:?},{:?}", x.x, x.y, x.z)?;
    }
    Ok(())
}

/// Positions of every particle at every recorded frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Layout of the particles, for renderers and exporters.
    pub topology: Topology,
    /// Time between frames, s (0 when unknown).
    pub frame_dt: f64,
    /// Number of particles per frame.
    pub particles: usize,
    /// `frames × particles` positions, frame-major.
    pub positions: Vec<DVec3>,
}

impl Trajectory {
    /// An empty trajectory.
    #[must_use]
    pub fn new(topology: Topology, frame_dt: f64) -> Self {
        Trajectory { topology, frame_dt, particles: 0, positions: Vec::new() }
    }

    /// Appends a frame. All frames must have the same number of particles.
    pub fn push(&mut self, frame: &[DVec3]) {
        if self.positions.is_empty() {
            self.particles = frame.len();
        }
        assert_eq!(frame.len(), self.particles, "all frames of a trajectory have the same particle count");
        self.positions.extend_from_slice(frame);
    }

    /// Number of frames.
    #[must_use]
    pub fn frames(&self) -> usize {
        self.positions.len().checked_div(self.particles).unwrap_or(0)
    }

    /// Positions of frame `f`.
    #[must_use]
    pub fn frame(&self, f: usize) -> &[DVec3] {
        &self.positions[f * self.particles..(f + 1) * self.particles]
    }

    /// The last frame.
    #[must_use]
    pub fn last(&self) -> &[DVec3] {
        self.frame(self.frames() - 1)
    }

    /// Writes the CSV form.
    pub fn write_csv(&self, w: &mut dyn Write) -> std::io::Result<()> {
        write_csv_header(w)?;
        for f in 0..self.frames() {
            write_csv_frame(w, f, self.frame(f))?;
        }
        Ok(())
    }

    /// Writes the CSV form to `path` atomically.
    pub fn save_csv(&self, path: &Path) -> Result<()> {
        crate::io::write_atomic(path, |w| self.write_csv(w))
    }

    /// Reads a trajectory CSV. The topology is not stored in the CSV; pass it if known.
    pub fn load_csv(path: &Path, topology: Topology) -> Result<Self> {
        let text = crate::io::read_to_string(path)?;
        Self::parse_csv(&text, topology).map_err(|message| Error::Parse { path: path.to_owned(), message })
    }

    /// Parses the CSV form; the error message names the line.
    pub fn parse_csv(text: &str, topology: Topology) -> std::result::Result<Self, String> {
        let mut lines = text.lines().enumerate();
        match lines.next() {
            Some((_, h)) if h.trim() == CSV_HEADER => {}
            Some((_, h)) => return Err(format!("line 1: expected header 'frame,particle,x,y,z', found '{h}'")),
            None => return Err("empty file: expected the header line `frame,particle,x,y,z`".into()),
        }
        let mut traj = Trajectory::new(topology, 0.0);
        let mut current: Vec<DVec3> = Vec::new();
        let mut current_frame = 0usize;
        for (n, line) in lines {
            let line_no = n + 1;
            if line.trim().is_empty() {
                continue;
            }
            let cols: Vec<&str> = line.split(',').collect();
            if cols.len() != 5 {
                return Err(format!("line {line_no}: expected 5 columns, found {}", cols.len()));
            }
            let int = |s: &str, name: &str| {
                s.trim()
                    .parse::<usize>()
                    .map_err(|_| format!("line {line_no}: {name} = '{s}' is not a non-negative integer"))
            };
            let float = |s: &str, name: &str| {
                s.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| format!("line {line_no}: {name} = '{s}' is not a finite number"))
            };
            let frame = int(cols[0], "frame")?;
            let particle = int(cols[1], "particle")?;
            let x = DVec3::new(float(cols[2], "x")?, float(cols[3], "y")?, float(cols[4], "z")?);
            if frame != current_frame {
                if frame != current_frame + 1 {
                    return Err(format!("line {line_no}: frame {frame} follows frame {current_frame}"));
                }
                if traj.frames() > 0 && current.len() != traj.particles {
                    return Err(format!(
                        "line {line_no}: frame {current_frame} has {} particles, frame 0 has {}",
                        current.len(),
                        traj.particles
                    ));
                }
                traj.push(&current);
                current.clear();
                current_frame = frame;
            }
            if particle != current.len() {
                return Err(format!("line {line_no}: particle {particle} out of order (expected {})", current.len()));
            }
            current.push(x);
        }
        if current.is_empty() {
            return Err("no rows".into());
        }
        if traj.frames() > 0 && current.len() != traj.particles {
            return Err(format!("last frame has {} particles, frame 0 has {}", current.len(), traj.particles));
        }
        traj.push(&current);
        Ok(traj)
    }
}
