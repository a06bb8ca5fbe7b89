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
//! * [`SemiImplicitEuler`]: the fast stepper every command uses. It runs on the current rayon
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

use super::grid_stencil::{self, Columns, ColumnsMut, GridStencil, RowMethod, StateRow, StencilRunner};
use super::kernels::{self, Isa, SpringForces, StepLayout, PARTICLE_CHUNK, SPRING_CHUNK};
use super::{StageTimes, StateBounds, Stepper};
use crate::error::{Error, Result};
use crate::system::System;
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

/// How [`SemiImplicitEuler`] gets the spring forces. All give the same bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Strategy {
    /// [`Strategy::Stencil`] where it applies, else [`Strategy::PerSpring`] while the
    /// per-spring force buffer is at most [`AUTO_PER_SPRING_MAX_BYTES`], else
    /// [`Strategy::PerParticle`].
    #[default]
    Auto,
    /// A grid cloth as a row stencil ([`GridStencil`]): each spring once per row block, no
    /// index lists. `prepare` fails on a system that is not such a grid.
    Stencil,
    /// Each spring once into a buffer, then a per-particle signed gather with kick and drift.
    PerSpring,
    /// Each particle evaluates its own springs (each spring twice), kick and drift fused,
    /// into a second state buffer that is then swapped in.
    PerParticle,
}

impl Strategy {
    /// The name in benchmark results: `auto`, `stencil`, `per-spring`, `per-particle`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Auto => "auto",
            Strategy::Stencil => "stencil",
            Strategy::PerSpring => "per-spring",
            Strategy::PerParticle => "per-particle",
        }
    }
}

/// Largest per-spring force buffer (24 bytes a spring) for which [`Strategy::Auto`] computes
/// each spring once: about half of this machine's 2 MiB of L2 cache per core, times the two
/// cores.
pub const AUTO_PER_SPRING_MAX_BYTES: usize = 4 << 20;

/// The fast semi-implicit Euler. Owns its layout and scratch buffers; `step` does not
/// allocate.
///
/// `prepare` reads the springs' parameters and topology into its [`StepLayout`]: call it again
/// (as [`crate::Simulation::new`] does) after changing them. Particle masses, pins and
/// external forces are read at every step.
#[derive(Debug, Default, Clone)]
pub struct SemiImplicitEuler {
    strategy: Strategy,
    force_plain: bool,
    chosen: Option<Strategy>,
    layout: StepLayout,
    spring_force: SpringForces,
    next_position: Vec<DVec3>,
    next_velocity: Vec<DVec3>,
    stencil: Option<(StencilRunner, SpringForceRows)>,
}

impl SemiImplicitEuler {
    /// A stepper with a fixed strategy (benchmarks and tests).
    #[must_use]
    pub fn with_strategy(strategy: Strategy) -> Self {
        SemiImplicitEuler { strategy, ..Default::default() }
    }

    /// Runs the plain scalar kernels instead of the vector ones (tests; the same bits).
    /// Takes effect at the next `prepare`.
    #[must_use]
    pub fn plain_kernels(mut self) -> Self {
        self.force_plain = true;
        self
    }

    /// The strategy `prepare` settled on (`None` before the first `prepare`).
    #[must_use]
    pub fn chosen_strategy(&self) -> Option<Strategy> {
        self.chosen
    }

    fn step_per_spring(&mut self, system: &mut System, dt: f64) {
        let layout = &self.layout;
        {
            let (x, v) = (&system.particles.position, &system.particles.velocity);
            let springs = &system.springs;
            let f = &mut self.spring_force;
            kernels::for_each_chunk3(&mut f.x, &mut f.y, &mut f.z, SPRING_CHUNK, |first, fx, fy, fz| {
                kernels::spring_pass(layout.isa, first, fx, fy, fz, springs, &layout.classes, x, v);
            });
        }
        let gravity = system.gravity;
        let adj = &system.adjacency;
        let ps = &mut system.particles;
        let (mass, inv_mass, ext) = (&ps.mass, &ps.inv_mass, &ps.external_force);
        let force = &self.spring_force;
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

    fn step_stencil(&mut self, system: &mut System, dt: f64) {
        let isa = self.layout.isa;
        let (runner, method) = self.stencil.as_mut().expect("prepared for a stencil");
        runner.step(isa, &*method, system, dt);
    }

    fn step_per_particle(&mut self, system: &mut System, dt: f64) {
        let layout = &self.layout;
        let gravity = system.gravity;
        let adj = &system.adjacency;
        let ps = &system.particles;
        let (x, v) = (&ps.position, &ps.velocity);
        kernels::for_each_chunk2(&mut self.next_position, &mut self.next_velocity, PARTICLE_CHUNK, |first, xs, vs| {
            for k in 0..xs.len() {
                let p = first + k;
                let (xp, vp) = (x[p], v[p]);
                let w = ps.inv_mass[p];
                if w == 0.0 {
                    (xs[k], vs[k]) = (xp, vp);
                    continue;
                }
                let nb = &layout.neighbours[adj.range(p)];
                let f = kernels::gather_twice(layout.isa, xp, vp, nb, x, v, &layout.classes.classes);
                (xs[k], vs[k]) = kernels::kick_drift(xp, vp, f, ps.mass[p], w, ps.external_force[p], gravity, dt);
            }
        });
        std::mem::swap(&mut system.particles.position, &mut self.next_position);
        std::mem::swap(&mut system.particles.velocity, &mut self.next_velocity);
    }
}

impl Stepper for SemiImplicitEuler {
    fn name(&self) -> &'static str {
        "msm-semi-implicit"
    }

    fn strategy(&self) -> Option<Strategy> {
        self.chosen_strategy()
    }

    fn time_stages(&mut self, on: bool) -> bool {
        self.stencil.as_mut().map(|(runner, _)| runner).map(|runner| runner.time_stages(on)).is_some()
    }

    fn stage_times(&self) -> Option<StageTimes> {
        self.stencil.as_ref().map(|(runner, _)| runner).map(StencilRunner::stage_times)
    }

    fn block_stage_times(&self) -> Vec<StageTimes> {
        self.stencil.as_ref().map(|(runner, _)| runner.block_stage_times()).unwrap_or_default()
    }

    fn prepare(&mut self, system: &System, dt: f64) -> Result<()> {
        super::check_dt(dt)?;
        self.prepare_layout(system)
    }

    fn step(&mut self, system: &mut System, dt: f64) {
        if !self.fits(system) {
            // Not prepared for this system: prepare now (allocates, once) rather than fail.
            self.prepare_layout(system).expect("the system's springs fit the fast layout");
        }
        match self.chosen {
            Some(Strategy::Stencil) => self.step_stencil(system, dt),
            Some(Strategy::PerSpring) => self.step_per_spring(system, dt),
            _ => self.step_per_particle(system, dt),
        }
    }

    fn steps_within(&mut self, system: &mut System, dt: f64, n: usize, bounds: Option<&StateBounds>) -> Option<usize> {
        if !self.fits(system) {
            self.prepare_layout(system).expect("the system's springs fit the fast layout");
        }
        if let (Some(Strategy::Stencil), Some((runner, method))) = (self.chosen, self.stencil.as_mut()) {
            return runner.steps_within(self.layout.isa, &*method, system, dt, n, bounds);
        }
        super::steps_one_by_one(self, system, dt, n, bounds)
    }
}

impl SemiImplicitEuler {
    /// True if the layout and buffers were built for a system of this shape.
    fn fits(&self, system: &System) -> bool {
        let buffers = match self.chosen {
            Some(Strategy::Stencil) => return self.stencil.as_ref().is_some_and(|(r, _)| r.fits(system)),
            Some(Strategy::PerSpring) => self.spring_force.len() == system.springs.len(),
            Some(_) => self.next_position.len() == system.len() && self.next_velocity.len() == system.len(),
            None => false,
        };
        buffers
            && self.layout.neighbours.len() == system.adjacency.spring.len()
            && self.layout.classes.of_spring.len() == system.springs.len()
    }

    fn prepare_layout(&mut self, system: &System) -> Result<()> {
        self.stencil = None;
        if matches!(self.strategy, Strategy::Auto | Strategy::Stencil) {
            match GridStencil::detect(system) {
                Ok(stencil) => return self.prepare_stencil(system, stencil),
                Err(why) if self.strategy == Strategy::Stencil => {
                    return Err(Error::invalid("strategy", "stencil", why));
                }
                Err(_) => {}
            }
        }
        self.layout = StepLayout::build(system)?;
        if self.force_plain {
            self.layout.isa = Isa::Plain;
        }
        let chosen = match self.strategy {
            Strategy::Auto if system.springs.len() * std::mem::size_of::<DVec3>() <= AUTO_PER_SPRING_MAX_BYTES => {
                Strategy::PerSpring
            }
            Strategy::Auto => Strategy::PerParticle,
            s => s,
        };
        self.chosen = Some(chosen);
        let (n, m) = match chosen {
            Strategy::PerSpring => (0, system.springs.len()),
            _ => (system.len(), 0),
        };
        self.spring_force.resize(m);
        self.next_position.clear();
        self.next_position.resize(n, DVec3::ZERO);
        self.next_velocity.clear();
        self.next_velocity.resize(n, DVec3::ZERO);
        Ok(())
    }

    fn prepare_stencil(&mut self, system: &System, stencil: GridStencil) -> Result<()> {
        self.layout =
            StepLayout { isa: if self.force_plain { Isa::Plain } else { Isa::detect() }, ..Default::default() };
        let method = SpringForceRows { classes: stencil.classes() };
        self.stencil = Some((StencilRunner::new::<SpringForceRows>(system, stencil), method));
        self.chosen = Some(Strategy::Stencil);
        self.spring_force.resize(0);
        self.next_position = Vec::new();
        self.next_velocity = Vec::new();
        Ok(())
    }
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
fn next_particle(g: DVec3, dt: f64, x: DVec3, v: DVec3, f: DVec3, m: f64, inv: f64, e: DVec3) -> (DVec3, DVec3) {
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
