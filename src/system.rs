//! The data of a mass-spring system: particles and springs as parallel arrays.
//!
//! * [`Particles`] holds positions, velocities, masses, inverse masses (zero for a pinned
//!   particle) and a constant external force per particle, all in f64.
//! * [`Springs`] holds `(i, j, rest length, stiffness, damping)` per spring.
//! * [`Adjacency`] is a CSR list of the springs attached to each particle, in increasing spring
//!   order. Steppers gather per particle over it, so that every sum has a fixed order and the
//!   results are bit-identical whatever the number of threads.
//! * [`System`] ties them together with the gravity vector and the [`Topology`] used by the
//!   renderers and the stiffness measurements.

use crate::error::{Error, Result};
use crate::forces;
use glam::DVec3;

/// Particle state and properties, as parallel arrays indexed by particle.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Particles {
    /// Position, m.
    pub position: Vec<DVec3>,
    /// Velocity, m/s.
    pub velocity: Vec<DVec3>,
    /// Mass, kg. Kept for pinned particles too (energies and momenta skip them).
    pub mass: Vec<f64>,
    /// Inverse mass, 1/kg. Zero for a pinned particle.
    pub inv_mass: Vec<f64>,
    /// Constant external force, N, applied every step.
    pub external_force: Vec<DVec3>,
}

impl Particles {
    /// Number of particles.
    #[must_use]
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// True when there are no particles.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Appends a particle. `pinned` particles get an inverse mass of zero and never move.
    pub fn push(&mut self, position: DVec3, mass: f64, pinned: bool) {
        self.position.push(position);
        self.velocity.push(DVec3::ZERO);
        self.mass.push(mass);
        self.inv_mass.push(if pinned { 0.0 } else { 1.0 / mass });
        self.external_force.push(DVec3::ZERO);
    }

    /// True if particle `p` is pinned.
    #[must_use]
    pub fn is_pinned(&self, p: usize) -> bool {
        self.inv_mass[p] == 0.0
    }
}

/// Springs as parallel arrays indexed by spring.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Springs {
    /// First particle.
    pub i: Vec<u32>,
    /// Second particle.
    pub j: Vec<u32>,
    /// Rest length L, m.
    pub rest_length: Vec<f64>,
    /// Stiffness k, N/m.
    pub stiffness: Vec<f64>,
    /// Damping c along the spring, N·s/m.
    pub damping: Vec<f64>,
}

impl Springs {
    /// Number of springs.
    #[must_use]
    pub fn len(&self) -> usize {
        self.i.len()
    }

    /// True when there are no springs.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.i.is_empty()
    }

    /// Appends a spring.
    pub fn push(&mut self, i: usize, j: usize, rest_length: f64, stiffness: f64, damping: f64) {
        self.i.push(i as u32);
        self.j.push(j as u32);
        self.rest_length.push(rest_length);
        self.stiffness.push(stiffness);
        self.damping.push(damping);
    }
}

/// The springs attached to each particle, in compressed sparse row form.
///
/// For particle `p`, `entries[offsets[p]..offsets[p + 1]]` lists the attached springs in
/// increasing spring index. Each entry carries the sign of the spring's force on `p`:
/// `+1` when `p` is the spring's `i`, `-1` when it is its `j`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Adjacency {
    /// Row offsets, `len = particles + 1`.
    pub offsets: Vec<u32>,
    /// Attached spring indices.
    pub spring: Vec<u32>,
    /// `+1.0` if the particle is the spring's `i`, `-1.0` if it is its `j`.
    pub sign: Vec<f64>,
    /// The other particle of the spring.
    pub other: Vec<u32>,
}

impl Adjacency {
    /// Builds the adjacency of `springs` over `n` particles.
    #[must_use]
    pub fn build(n: usize, springs: &Springs) -> Self {
        let mut counts = vec![0u32; n + 1];
        for s in 0..springs.len() {
            counts[springs.i[s] as usize + 1] += 1;
            counts[springs.j[s] as usize + 1] += 1;
        }
        for p in 0..n {
            counts[p + 1] += counts[p];
        }
        let offsets = counts.clone();
        let total = offsets[n] as usize;
        let mut fill = offsets.clone();
        let mut spring = vec![0u32; total];
        let mut sign = vec![0.0; total];
        let mut other = vec![0u32; total];
        for s in 0..springs.len() {
            let (i, j) = (springs.i[s] as usize, springs.j[s] as usize);
            for (p, q, sg) in [(i, j, 1.0), (j, i, -1.0)] {
                let slot = fill[p] as usize;
                spring[slot] = s as u32;
                sign[slot] = sg;
                other[slot] = q as u32;
                fill[p] += 1;
            }
        }
        Adjacency { offsets, spring, sign, other }
    }

    /// Range of entries of particle `p`.
    #[must_use]
    #[inline]
    pub fn range(&self, p: usize) -> std::ops::Range<usize> {
        self.offsets[p] as usize..self.offsets[p + 1] as usize
    }

    /// Number of springs attached to particle `p` (its valence).
    #[must_use]
    #[inline]
    pub fn valence(&self, p: usize) -> usize {
        (self.offsets[p + 1] - self.offsets[p]) as usize
    }
}

/// How the particles are laid out, for rendering, export and measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Topology {
    /// Unstructured particles.
    #[default]
    Points,
    /// A chain of `nodes` particles, particle 0 pinned.
    Line { nodes: usize },
    /// A `width × height` grid, particle `row * width + col`, row 0 at the top (pinned side).
    Grid { width: usize, height: usize },
}

impl std::fmt::Display for Topology {
    /// The `--topology` syntax: `points`, `line` or `grid:WxH`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Topology::Points => f.write_str("points"),
            Topology::Line { .. } => f.write_str("line"),
            Topology::Grid { width, height } => write!(f, "grid:{width}x{height}"),
        }
    }
}

/// Connected particles closer than this fraction of their spring's rest length count as
/// coincident, and [`System::new`] rejects the system.
pub const COINCIDENT: f64 = 1e-9;

/// A complete mass-spring system.
#[derive(Debug, Clone, PartialEq)]
pub struct System {
    /// Particle state and properties.
    pub particles: Particles,
    /// The springs.
    pub springs: Springs,
    /// Gravity acceleration, m/s².
    pub gravity: DVec3,
    /// Layout of the particles.
    pub topology: Topology,
    /// Springs attached to each particle.
    pub adjacency: Adjacency,
}

/// Energies of a system state, J.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Energy {
    /// Σ ½ m |v|² over free particles.
    pub kinetic: f64,
    /// Σ ½ k (|x_i − x_j| − L)² over springs.
    pub elastic: f64,
    /// −Σ (m g + f_ext)·x over free particles.
    pub external: f64,
}

impl Energy {
    /// Elastic plus external potential energy.
    #[must_use]
    pub fn potential(&self) -> f64 {
        self.elastic + self.external
    }

    /// Kinetic plus potential energy.
    #[must_use]
    pub fn total(&self) -> f64 {
        self.kinetic + self.potential()
    }
}

impl System {
    /// Checks `particles` and `springs` and builds the adjacency.
    ///
    /// Rejects negative or zero masses, negative stiffness or damping, non-positive or
    /// non-finite rest lengths, spring indices out of range, self-springs and connected
    /// particles that coincide, or nearly: closer than [`COINCIDENT`] times the rest length
    /// (their spring direction would be NaN or pure round-off).
    pub fn new(particles: Particles, springs: Springs, gravity: DVec3, topology: Topology) -> Result<Self> {
        let n = particles.len();
        for p in 0..n {
            let m = particles.mass[p];
            if !(m.is_finite() && m > 0.0) {
                return Err(Error::invalid(format!("particles[{p}].mass"), m, "must be a positive finite number"));
            }
            if !particles.position[p].is_finite() {
                return Err(Error::invalid(
                    format!("particles[{p}].position"),
                    format!("{:?}", particles.position[p].to_array()),
                    "must be finite",
                ));
            }
            if !particles.velocity[p].is_finite() {
                return Err(Error::invalid(
                    format!("particles[{p}].velocity"),
                    format!("{:?}", particles.velocity[p].to_array()),
                    "must be finite",
                ));
            }
            if !particles.external_force[p].is_finite() {
                return Err(Error::invalid(
                    format!("particles[{p}].force"),
                    format!("{:?}", particles.external_force[p].to_array()),
                    "must be finite",
                ));
            }
        }
        if !gravity.is_finite() {
            return Err(Error::invalid("gravity", format!("{:?}", gravity.to_array()), "must be finite"));
        }
        for s in 0..springs.len() {
            let (i, j) = (springs.i[s] as usize, springs.j[s] as usize);
            for (name, idx) in [("i", i), ("j", j)] {
                if idx >= n {
                    return Err(Error::invalid(
                        format!("springs[{s}].{name}"),
                        idx,
                        format!("particle index out of range (there are {n} particles)"),
                    ));
                }
            }
            if i == j {
                return Err(Error::invalid(format!("springs[{s}].j"), j, "a spring must join two different particles"));
            }
            let l = springs.rest_length[s];
            if !(l.is_finite() && l > 0.0) {
                return Err(Error::invalid(format!("springs[{s}].rest_length"), l, "must be a positive finite number"));
            }
            let k = springs.stiffness[s];
            if !(k.is_finite() && k >= 0.0) {
                return Err(Error::invalid(
                    format!("springs[{s}].stiffness"),
                    k,
                    "must be a non-negative finite number",
                ));
            }
            let c = springs.damping[s];
            if !(c.is_finite() && c >= 0.0) {
                return Err(Error::invalid(format!("springs[{s}].damping"), c, "must be a non-negative finite number"));
            }
            let d = particles.position[i].distance(particles.position[j]);
            if d <= COINCIDENT * l {
                return Err(Error::invalid(
                    format!("springs[{s}]"),
                    format!("({i}, {j})"),
                    "the two particles coincide, so the spring has no direction",
                ));
            }
        }
        let adjacency = Adjacency::build(n, &springs);
        let mut particles = particles;
        for p in 0..n {
            if particles.inv_mass[p] == 0.0 {
                particles.velocity[p] = DVec3::ZERO;
            }
        }
        Ok(System { particles, springs, gravity, topology, adjacency })
    }

    /// Number of particles.
    #[must_use]
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    /// True when the system has no particles.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    /// Overrides the stiffness and/or damping of every spring.
    pub fn set_spring_parameters(&mut self, stiffness: Option<f64>, damping: Option<f64>) -> Result<()> {
        if let Some(k) = stiffness {
            if !(k.is_finite() && k >= 0.0) {
                return Err(Error::invalid("stiffness", k, "must be a non-negative finite number"));
            }
            self.springs.stiffness.fill(k);
        }
        if let Some(c) = damping {
            if !(c.is_finite() && c >= 0.0) {
                return Err(Error::invalid("damping", c, "must be a non-negative finite number"));
            }
            self.springs.damping.fill(c);
        }
        Ok(())
    }

    /// Total external force on particle `p`: gravity plus its constant force, N.
    #[must_use]
    #[inline]
    pub fn external_force(&self, p: usize) -> DVec3 {
        self.particles.mass[p] * self.gravity + self.particles.external_force[p]
    }

    /// Kinetic, elastic and external potential energy.
    #[must_use]
    pub fn energy(&self) -> Energy {
        let ps = &self.particles;
        let mut e = Energy::default();
        for p in 0..ps.len() {
            if ps.is_pinned(p) {
                continue;
            }
            e.kinetic += 0.5 * ps.mass[p] * ps.velocity[p].length_squared();
            e.external -= self.external_force(p).dot(ps.position[p]);
        }
        for s in 0..self.springs.len() {
            let (i, j) = (self.springs.i[s] as usize, self.springs.j[s] as usize);
            let stretch = ps.position[i].distance(ps.position[j]) - self.springs.rest_length[s];
            e.elastic += 0.5 * self.springs.stiffness[s] * stretch * stretch;
        }
        e
    }

    /// Total linear momentum of the free particles, kg·m/s.
    #[must_use]
    pub fn momentum(&self) -> DVec3 {
        let ps = &self.particles;
        (0..ps.len()).filter(|&p| !ps.is_pinned(p)).map(|p| ps.mass[p] * ps.velocity[p]).sum()
    }

    /// Largest relative stretch `(|x_i − x_j| − L)/L` over all springs, and its spring.
    #[must_use]
    pub fn max_stretch(&self) -> (f64, Option<usize>) {
        let mut best = (0.0_f64, None);
        for s in 0..self.springs.len() {
            let (i, j) = (self.springs.i[s] as usize, self.springs.j[s] as usize);
            let l = self.springs.rest_length[s];
            let r = (self.particles.position[i].distance(self.particles.position[j]) - l) / l;
            if best.1.is_none() || r.abs() > best.0.abs() {
                best = (r, Some(s));
            }
        }
        best
    }

    /// Spring forces summed per particle (no external forces), N.
    ///
    /// The reference evaluation: one [`forces::spring_force`] per attached spring, gathered in
    /// adjacency order.
    pub fn spring_forces_into(&self, out: &mut [DVec3]) {
        let ps = &self.particles;
        let sp = &self.springs;
        for (p, f) in out.iter_mut().enumerate() {
            let mut sum = DVec3::ZERO;
            for slot in self.adjacency.range(p) {
                let s = self.adjacency.spring[slot] as usize;
                let (i, j) = (sp.i[s] as usize, sp.j[s] as usize);
                let fi = forces::spring_force(
                    ps.position[i],
                    ps.position[j],
                    ps.velocity[i],
                    ps.velocity[j],
                    sp.rest_length[s],
                    sp.stiffness[s],
                    sp.damping[s],
                );
                sum += self.adjacency.sign[slot] * fi;
            }
            *f = sum;
        }
    }
}
