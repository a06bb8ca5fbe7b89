//! Semi-implicit (symplectic) Euler, the paper's reference integrator.
//!
//! ```text
//! v(t+Δt) = v(t) + Δt f(x(t), v(t)) / m
//! x(t+Δt) = x(t) + Δt v(t+Δt)
//! ```
//!
//! For one 1D spring of mass m this is the paper's eqs. 1–2. Pinned particles (inverse mass
//! zero) never move. Two implementations give the same bits:
//!
//! * [`SimpleSemiImplicitEuler`]: the plain reference. Spring forces gathered per particle
//!   over the adjacency by [`System::spring_forces_into`], then a serial kick and drift.
//! * [`SemiImplicitEuler`]: the fast stepper every command uses, the engine of
//!   [`super::engine`] over [`SemiImplicitMethod`]. It runs on the current rayon
//!   pool and picks one of three exact methods: [`Strategy::Stencil`] (see
//!   [`super::grid_stencil`]) runs a grid cloth as a row stencil with no index lists; on other
//!   systems (see [`super::kernels`]) [`Strategy::PerSpring`] computes each spring once into a
//!   buffer and gathers it, and [`Strategy::PerParticle`] has each particle evaluate its own
//!   springs and fuses the kick and drift into that gather. [`Strategy::Auto`] (the default)
//!   takes the stencil where it applies, else the per-spring method while its spring buffer
//!   fits in cache and the per-particle one beyond.
//!
//! All are bit-identical to the simple path and for any number of threads: every sum runs in
//! the fixed adjacency order and belongs to one particle, whatever thread computes it.
//! `tests/perf_equivalence.rs` checks both claims.
//!

use super::engine::{FastStepper, StepMethod, Strategy};
use super::grid_stencil::{self, Columns, ColumnsMut, GridStencil, RowMethod, StateRow};
use super::kernels::{
    self, Neighbour, SpringClass, SpringClasses, SpringForces, StepLayout, PARTICLE_CHUNK, SPRING_CHUNK,
};
use super::Stepper;
use crate::error::Result;
use crate::system::{Springs, System};
use glam::DVec3;

/// The simple reference semi-implicit Euler: serial, one per-particle force buffer.
#[derive(Debug, Default, Clone)]
pub struct SimpleSemiImplicitEuler {
    force: Vec<DVec3>,
}

impl Stepper for SimpleSemiImplicitEuler {
    fn name(&self) -> &'static str {
        "msm-semi-implicit-simple"
    }

    fn prepare(&mut self, system: &System, dt: f64) -> Result<()> {
        super::check_dt(dt)?;
        self.force.resize(system.len(), DVec3::ZERO);
        Ok(())
    }

    fn step(&mut self, system: &mut System, dt: f64) {
        system.spring_forces_into(&mut self.force);
        let gravity = system.gravity;
        let ps = &mut system.particles;
        for p in 0..ps.position.len() {
            let w = ps.inv_mass[p];
            if w == 0.0 {
                continue;
            }
            let f = self.force[p] + ps.mass[p] * gravity + ps.external_force[p];
            ps.velocity[p] += dt * w * f;
            ps.position[p] += dt * ps.velocity[p];
        }
    }
}

/// Largest per-spring force buffer (24 bytes a spring) for which [`Strategy::Auto`] computes
/// each spring once: about half of this machine's 2 MiB of L2 cache per core, times the two
/// cores.
pub const AUTO_PER_SPRING_MAX_BYTES: usize = 4 << 20;

/// The fast semi-implicit Euler: the [`FastStepper`] engine over [`SemiImplicitMethod`].
/// Owns its layout and scratch buffers; `step` does not allocate.
///
/// `prepare` reads the springs' parameters and topology into its layout: call it again
/// (as [`crate::Simulation::new`] does) after changing them. Particle masses, pins and
/// external forces are read at every step.
pub type SemiImplicitEuler = FastStepper<SemiImplicitMethod>;

impl FastStepper<SemiImplicitMethod> {
    /// A stepper with a fixed strategy (benchmarks and tests).
    #[must_use]
    pub fn with_strategy(strategy: Strategy) -> Self {
        FastStepper::with_method(SemiImplicitMethod, strategy)
    }
}

/// The reference semi-implicit Euler as a [`StepMethod`]: spring forces, then the kick and
/// drift of `kernels::kick_drift`.
#[derive(Debug, Clone, Copy, Default)]
pub struct SemiImplicitMethod;

/// The scratch of the reference's per-spring and per-particle forms.
#[derive(Debug, Clone, Default)]
pub struct ForceScratch {
    /// Per-spring forces ([`Strategy::PerSpring`]).
    spring_force: SpringForces,
    /// The next state ([`Strategy::PerParticle`]).
    next_position: Vec<DVec3>,
    next_velocity: Vec<DVec3>,
}

impl StepMethod for SemiImplicitMethod {
    const NAME: &'static str = "msm-semi-implicit";
    /// [`AUTO_PER_SPRING_MAX_BYTES`] of forces: `24 s ≤ B` exactly when `s ≤ ⌊B / 24⌋`.
    const PER_SPRING_MAX_SPRINGS: usize = AUTO_PER_SPRING_MAX_BYTES / std::mem::size_of::<DVec3>();

    type Rows<'a> = &'a SpringForceRows;
    type Stencil = SpringForceRows;
    type Scratch = ForceScratch;

    fn check_dt(&self, dt: f64) -> Result<()> {
        super::check_dt(dt)
    }

    fn stencil(&self, _system: &System, grid: &GridStencil) -> SpringForceRows {
        SpringForceRows { classes: grid.classes() }
    }

    fn rows<'a>(&'a self, stencil: &'a SpringForceRows) -> &'a SpringForceRows {
        stencil
    }

    fn prepare_scratch(&self, system: &System, _layout: &StepLayout, chosen: Strategy, scratch: &mut ForceScratch) {
        let (n, m) = match chosen {
            Strategy::PerSpring => (0, system.springs.len()),
            _ => (system.len(), 0),
        };
        scratch.spring_force.resize(m);
        scratch.next_position.clear();
        scratch.next_position.resize(n, DVec3::ZERO);
        scratch.next_velocity.clear();
        scratch.next_velocity.resize(n, DVec3::ZERO);
    }

    fn scratch_fits(scratch: &ForceScratch, system: &System, chosen: Strategy) -> bool {
        match chosen {
            Strategy::PerSpring => scratch.spring_force.len() == system.springs.len(),
            _ => scratch.next_position.len() == system.len() && scratch.next_velocity.len() == system.len(),
        }
    }

    fn step_per_spring(&self, layout: &StepLayout, scratch: &mut ForceScratch, system: &mut System, dt: f64) {
        let isa = layout.isa;
        step_per_spring_with(layout, scratch, system, dt, |first, fx, fy, fz, springs, classes, x, v| {
            kernels::spring_pass(isa, first, fx, fy, fz, springs, classes, x, v);
        });
    }

    fn step_per_particle(&self, layout: &StepLayout, scratch: &mut ForceScratch, system: &mut System, dt: f64) {
        let isa = layout.isa;
        step_per_particle_with(layout, scratch, system, dt, |xp, vp, nb, x, v, classes| {
            kernels::gather_twice(isa, xp, vp, nb, x, v, classes)
        });
    }
}

/// [`Strategy::PerSpring`] for a spring formula: `pass(first, fx, fy, fz, springs, classes,
/// x, v)` writes the forces of springs `first..first + fx.len()` on their `i`; then each
/// particle sums `±F[s]` in adjacency order and is kicked and drifted.
#[inline(always)]
pub(crate) fn step_per_spring_with(
    layout: &StepLayout,
    scratch: &mut ForceScratch,
    system: &mut System,
    dt: f64,
    pass: impl Fn(usize, &mut [f64], &mut [f64], &mut [f64], &Springs, &SpringClasses, &[DVec3], &[DVec3]) + Sync,
) {
    {
        let (x, v) = (&system.particles.position, &system.particles.velocity);
        let springs = &system.springs;
        let f = &mut scratch.spring_force;
        kernels::for_each_chunk3(&mut f.x, &mut f.y, &mut f.z, SPRING_CHUNK, |first, fx, fy, fz| {
            pass(first, fx, fy, fz, springs, &layout.classes, x, v);
        });
    }
    let gravity = system.gravity;
    let adj = &system.adjacency;
    let ps = &mut system.particles;
    let (mass, inv_mass, ext) = (&ps.mass, &ps.inv_mass, &ps.external_force);
    let force = &scratch.spring_force;
    kernels::for_each_chunk2(&mut ps.position, &mut ps.velocity, PARTICLE_CHUNK, |first, xs, vs| {
        for k in 0..xs.len() {
            let p = first + k;
            let w = inv_mass[p];
            if w == 0.0 {
                continue;
            }
            let f = kernels::gather_signed(&layout.signed_spring[adj.range(p)], force);
            (xs[k], vs[k]) = kernels::kick_drift(xs[k], vs[k], f, mass[p], w, ext[p], gravity, dt);
        }
    });
}

/// [`Strategy::PerParticle`] for a spring formula: `gather(x_p, v_p, neighbours, x, v,
/// classes)` sums a particle's spring forces, each from its side, in adjacency order; then the
/// particle is kicked and drifted into the next state.
#[inline(always)]
pub(crate) fn step_per_particle_with(
    layout: &StepLayout,
    scratch: &mut ForceScratch,
    system: &mut System,
    dt: f64,
    gather: impl Fn(DVec3, DVec3, &[Neighbour], &[DVec3], &[DVec3], &[SpringClass]) -> DVec3 + Sync,
) {
    let gravity = system.gravity;
    let adj = &system.adjacency;
    let ps = &system.particles;
    let (x, v) = (&ps.position, &ps.velocity);
    let (next_x, next_v) = (&mut scratch.next_position, &mut scratch.next_velocity);
    kernels::for_each_chunk2(next_x, next_v, PARTICLE_CHUNK, |first, xs, vs| {
        for k in 0..xs.len() {
            let p = first + k;
            let (xp, vp) = (x[p], v[p]);
            let w = ps.inv_mass[p];
            if w == 0.0 {
                (xs[k], vs[k]) = (xp, vp);
                continue;
            }
            let nb = &layout.neighbours[adj.range(p)];
            let f = gather(xp, vp, nb, x, v, &layout.classes.classes);
            (xs[k], vs[k]) = kernels::kick_drift(xp, vp, f, ps.mass[p], w, ps.external_force[p], gravity, dt);
        }
    });
    std::mem::swap(&mut system.particles.position, &mut scratch.next_position);
    std::mem::swap(&mut system.particles.velocity, &mut scratch.next_velocity);
}

/// The reference as a [`RowMethod`]: one term per spring, its force
/// ([`crate::forces::spring_force`]), and the kick and drift of [`kernels::kick_drift`].
#[derive(Debug, Clone, Default)]
pub struct SpringForceRows {
    /// The spring class of each stencil direction.
    pub(crate) classes: Vec<kernels::SpringClass>,
}

impl RowMethod for SpringForceRows {
    const CHANNELS: usize = 1;
    const END_CHANNEL: usize = 0;
    const SUMS: usize = 1;

    #[inline(always)]
    fn spring_row(
        &self,
        direction: usize,
        a: &StateRow,
        b: &StateRow,
        a_cols: std::ops::Range<usize>,
        b_first: usize,
        out: &mut [&mut [f64]],
        longest: Option<&mut f64>,
    ) {
        let kernels::SpringClass { rest_length, stiffness, damping } = self.classes[direction];
        grid_stencil::spring_terms(a, b, a_cols, b_first, out, longest, |xa, xb, va, vb| {
            crate::forces::spring_force(xa, xb, va, vb, rest_length, stiffness, damping).to_array()
        });
    }

    /// [`kernels::kick_drift`] per axis on the row's old state (so the loop vectorises); a
    /// pinned particle keeps its state.
    #[inline(always)]
    fn update_row(
        &self,
        system: &System,
        dt: f64,
        first: usize,
        state: Columns<'_>,
        sums: &[Vec<f64>],
        next_x: &mut [DVec3],
        next_v: &mut [DVec3],
    ) {
        let w = next_x.len();
        let ps = &system.particles;
        let range = first..first + w;
        let (mass, inv_mass, ext) = (&ps.mass[range.clone()], &ps.inv_mass[range.clone()], &ps.external_force[range]);
        let g = system.gravity;
        let next_v = &mut next_v[..w];
        let ([x0, y0, z0], [vx0, vy0, vz0]) = state;
        let (x0, y0, z0, vx0, vy0, vz0) = (&x0[..w], &y0[..w], &z0[..w], &vx0[..w], &vy0[..w], &vz0[..w]);
        let [fx, fy, fz] = sums else { unreachable!("one sum") };
        let (fx, fy, fz) = (&fx[..w], &fy[..w], &fz[..w]);
        for c in 0..w {
            let (x, v) = (DVec3::new(x0[c], y0[c], z0[c]), DVec3::new(vx0[c], vy0[c], vz0[c]));
            let f = DVec3::new(fx[c], fy[c], fz[c]);
            (next_x[c], next_v[c]) = next_particle(g, dt, x, v, f, mass[c], inv_mass[c], ext[c]);
        }
    }

    /// [`SpringForceRows::update_row`], the next state also stored over `state`, from the same
    /// registers.
    #[inline(always)]
    fn update_row_kept(
        &self,
        system: &System,
        dt: f64,
        first: usize,
        state: ColumnsMut<'_>,
        sums: &[Vec<f64>],
        next_x: &mut [DVec3],
        next_v: &mut [DVec3],
    ) {
        let w = next_x.len();
        let ps = &system.particles;
        let range = first..first + w;
        let (mass, inv_mass, ext) = (&ps.mass[range.clone()], &ps.inv_mass[range.clone()], &ps.external_force[range]);
        let g = system.gravity;
        let next_v = &mut next_v[..w];
        let ([x0, y0, z0], [vx0, vy0, vz0]) = state;
        let (x0, y0, z0) = (&mut x0[..w], &mut y0[..w], &mut z0[..w]);
        let (vx0, vy0, vz0) = (&mut vx0[..w], &mut vy0[..w], &mut vz0[..w]);
        let [fx, fy, fz] = sums else { unreachable!("one sum") };
        let (fx, fy, fz) = (&fx[..w], &fy[..w], &fz[..w]);
        for c in 0..w {
            let (x, v) = (DVec3::new(x0[c], y0[c], z0[c]), DVec3::new(vx0[c], vy0[c], vz0[c]));
            let f = DVec3::new(fx[c], fy[c], fz[c]);
            let (x, v) = next_particle(g, dt, x, v, f, mass[c], inv_mass[c], ext[c]);
            (next_x[c], next_v[c]) = (x, v);
            (x0[c], y0[c], z0[c]) = (x.x, x.y, x.z);
            (vx0[c], vy0[c], vz0[c]) = (v.x, v.y, v.z);
        }
    }
}

/// The semi-implicit Euler step of one particle, axis by axis, as the simple path takes it:
/// `v' = v + (Δt/m)·((f + m g) + f_ext)`, `x' = x + Δt v'`, from its state `(x, v)`, its spring
/// force `f`, its mass, inverse mass and external force. A pinned particle (`inv_mass = 0`)
/// keeps its state.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn next_particle(
    g: DVec3,
    dt: f64,
    x: DVec3,
    v: DVec3,
    f: DVec3,
    m: f64,
    inv: f64,
    e: DVec3,
) -> (DVec3, DVec3) {
    let kick = dt * inv;
    let vx = v.x + kick * ((f.x + m * g.x) + e.x);
    let vy = v.y + kick * ((f.y + m * g.y) + e.y);
    let vz = v.z + kick * ((f.z + m * g.z) + e.z);
    let moved = DVec3::new(x.x + dt * vx, x.y + dt * vy, x.z + dt * vz);
    if inv == 0.0 {
        (x, v)
    } else {
        (moved, DVec3::new(vx, vy, vz))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene;
    use crate::stepper::kernels::Isa;

    /// Blocks stepped whole, and pairs of steps (temporal blocking), give the bits of blocks
    /// stepped row by row, one step at a time.
    #[test]
    fn whole_blocks_and_pairs_of_steps_give_the_bits_of_rows() {
        let sys = scene::load("cloth-37x23").unwrap().build().unwrap();
        let stencil = grid_stencil::GridStencil::detect(&sys).unwrap();
        grid_stencil::assert_whole_blocks_match(&SpringForceRows { classes: stencil.classes() });
        grid_stencil::assert_pairs_match(&SpringForceRows { classes: stencil.classes() });
    }

    /// The next state streamed to memory (non-temporal stores, used above 64 MiB of state) is
    /// the same bits as the one stored plainly, on one block and on several threads.
    #[test]
    fn the_streamed_next_state_is_the_stored_one() {
        let mut sys = scene::load("cloth-37x23").unwrap().build().unwrap();
        for (p, v) in sys.particles.velocity.iter_mut().enumerate() {
            *v = DVec3::new((p as f64 * 0.37).sin(), (p as f64 * 0.11).cos(), 0.2);
        }
        let dt = 1e-3;
        let run = |stream: bool, threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut s = sys.clone();
                let mut runner = grid_stencil::runner_for::<SpringForceRows>(&s, Strategy::Stencil).unwrap().unwrap();
                runner.set_streaming(stream);
                let method = SpringForceRows { classes: runner.stencil().classes() };
                for _ in 0..5 {
                    runner.step(Isa::detect(), &method, &mut s, dt);
                }
                runner.steps(Isa::detect(), &method, &mut s, dt, 7);
                s
            })
        };
        let bits = |s: &System| {
            s.particles
                .position
                .iter()
                .chain(&s.particles.velocity)
                .map(|x| x.to_array().map(f64::to_bits))
                .collect::<Vec<_>>()
        };
        let plain = run(false, 1);
        for threads in [1, 2, 3] {
            assert_eq!(bits(&run(true, threads)), bits(&plain), "{threads} threads");
        }
    }
}
