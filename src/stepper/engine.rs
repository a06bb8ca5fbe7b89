//! The fast-stepper engine: one wrapper for every stepping method, [`FastStepper`].
//!
//! A fast stepper runs a method (its spring terms and its per-particle update) one of three
//! exact ways, its [`Strategy`]:
//!
//! * [`Strategy::Stencil`]: a grid cloth as the row stencil of [`super::grid_stencil`] (no
//!   index lists, every loop vectorised), through the method's [`RowMethod`]
//!   ([`StepMethod::Rows`]) and a [`StencilRunner`] built by [`grid_stencil::runner_for`];
//! * [`Strategy::PerSpring`]: each spring once into a buffer, then a per-particle gather
//!   ([`StepMethod::step_per_spring`]);
//! * [`Strategy::PerParticle`]: each particle evaluates its own springs
//!   ([`StepMethod::step_per_particle`]).
//!
//! [`Strategy::Auto`] (the default) takes the stencil wherever it applies, else the
//! per-spring form while the system has at most [`StepMethod::PER_SPRING_MAX_SPRINGS`]
//! springs (its buffer in cache), else the per-particle form.
//!
//! The engine owns the choice, the layout ([`StepLayout`]) and the runner; it checks at each
//! `step` that they were built for the system's shape (and rebuilds them, allocating once,
//! where not), and runs a frame's steps ([`Stepper::steps_within`]) on the stencil's threads
//! for all of them. The method owns its terms and its update, and its scratch buffers
//! ([`StepMethod::Scratch`]). `FastStepper<K>` is generic over the method, so every call into
//! it is monomorphised: no dynamic dispatch runs in a step (a learnt model behind a `dyn`
//! pointer, which the registry builds only for a model that is not affine, is called through it).
//!
//! `SemiImplicitEuler`, `LearntAveraged<M>` and `LearntSuperposed<M>` are this engine over
//! their methods. Every strategy gives the bits of the method's simple stepper, on any number
//! of threads.

use super::diagnostics::{Profiled, StageTimes, StepDiagnostics};
use super::grid_stencil::{self, Columns, ColumnsMut, GridStencil, RowMethod, StateRow, StencilRunner};
use super::kernels::{Isa, StepLayout};
use super::{StateBounds, Stepper};
use crate::error::Result;
use crate::system::System;
use glam::DVec3;

/// How a fast stepper runs a step ([`FastStepper`]). All give the same bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Strategy {
    /// [`Strategy::Stencil`] where it applies, else [`Strategy::PerSpring`] up to the
    /// method's [`StepMethod::PER_SPRING_MAX_SPRINGS`] springs (for the reference,
    /// [`super::AUTO_PER_SPRING_MAX_BYTES`] of spring forces), else [`Strategy::PerParticle`].
    #[default]
    Auto,
    /// A grid cloth as a row stencil ([`GridStencil`]): each spring once per row block, no
    /// index lists. `prepare` fails on a system that is not such a grid.
    Stencil,
    /// Each spring once into a buffer, then a per-particle signed gather with the update.
    PerSpring,
    /// Each particle evaluates its own springs (each spring twice), the update fused, into a
    /// second state buffer that is then swapped in.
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

/// A stepping method the [`FastStepper`] engine runs: its spring terms and its update, as a
/// row method of the grid stencil and as per-spring and per-particle kernels.
pub trait StepMethod: Send + Sync {
    /// The stepper's name ([`Stepper::name`]).
    const NAME: &'static str;
    /// Most springs for which [`Strategy::Auto`] takes [`Strategy::PerSpring`].
    const PER_SPRING_MAX_SPRINGS: usize;

    /// The method as a row method of the grid stencil, borrowing it and its stencil data.
    type Rows<'a>: RowMethod
    where
        Self: 'a;
    /// What the stencil form reads besides the state (per-direction classes or frames), built
    /// once per `prepare`.
    type Stencil: std::fmt::Debug + Clone + Send + Sync;
    /// The scratch of the per-spring and per-particle forms (spring buffers, next state).
    type Scratch: std::fmt::Debug + Clone + Default + Send;

    /// Checks the step `dt`.
    fn check_dt(&self, dt: f64) -> Result<()>;

    /// The stencil data of `system`, whose grid is `grid`.
    fn stencil(&self, system: &System, grid: &GridStencil) -> Self::Stencil;

    /// Whether `stencil` was built for a system of this shape (its runner fits it).
    fn stencil_fits(_stencil: &Self::Stencil, _system: &System) -> bool {
        true
    }

    /// The row method of one step.
    fn rows<'a>(&'a self, stencil: &'a Self::Stencil) -> Self::Rows<'a>;

    /// Sizes `scratch` for `chosen` ([`Strategy::PerSpring`] or [`Strategy::PerParticle`]) on
    /// `system`, laid out as `layout`.
    fn prepare_scratch(&self, system: &System, layout: &StepLayout, chosen: Strategy, scratch: &mut Self::Scratch);

    /// Whether `scratch` was sized for `chosen` on a system of this shape.
    fn scratch_fits(scratch: &Self::Scratch, system: &System, chosen: Strategy) -> bool;

    /// One step, [`Strategy::PerSpring`].
    fn step_per_spring(&self, layout: &StepLayout, scratch: &mut Self::Scratch, system: &mut System, dt: f64);

    /// One step, [`Strategy::PerParticle`].
    fn step_per_particle(&self, layout: &StepLayout, scratch: &mut Self::Scratch, system: &mut System, dt: f64);
}

/// A fast stepper: the method `K` run by the strategy `prepare` chooses (see the module
/// docs). Owns its layout and scratch buffers; `step` does not allocate.
///
/// `prepare` reads the springs' parameters and topology into its layout: call it again (as
/// [`crate::Simulation::new`] does) after changing them (a `step` on a system of another
/// shape rebuilds it, allocating once). Particle masses, pins and external forces are read at
/// every step.
#[derive(Debug, Clone)]
pub struct FastStepper<K: StepMethod> {
    method: K,
    strategy: Strategy,
    plain: bool,
    /// The strategy `prepare` settled on.
    chosen: Option<Strategy>,
    /// The per-spring and per-particle forms' layout; for the stencil, only its `isa`.
    layout: StepLayout,
    scratch: K::Scratch,
    /// The grid stencil and the method's data for it, when it runs.
    stencil: Option<(StencilRunner, K::Stencil)>,
}

impl<K: StepMethod + Default> Default for FastStepper<K> {
    fn default() -> Self {
        FastStepper::with_method(K::default(), Strategy::Auto)
    }
}

impl<K: StepMethod> FastStepper<K> {
    /// The engine over `method`, with `strategy`.
    #[must_use]
    pub fn with_method(method: K, strategy: Strategy) -> Self {
        FastStepper {
            method,
            strategy,
            plain: false,
            chosen: None,
            layout: StepLayout::default(),
            scratch: K::Scratch::default(),
            stencil: None,
        }
    }

    /// The method.
    #[must_use]
    pub fn method(&self) -> &K {
        &self.method
    }

    /// Runs the plain scalar kernels instead of the vector ones (tests; the same bits).
    /// Takes effect at the next `prepare`.
    #[must_use]
    pub fn plain_kernels(mut self) -> Self {
        self.plain = true;
        self
    }

    /// The strategy `prepare` settled on (`None` before the first `prepare`).
    #[must_use]
    pub fn chosen_strategy(&self) -> Option<Strategy> {
        self.chosen
    }

    /// Turns on (from zero) or off the timing of each stage of the steps; returns whether the
    /// step, as prepared, runs in stages (the stencil). [`Profiled::time_stages`], on the
    /// concrete type.
    pub fn time_stages(&mut self, on: bool) -> bool {
        self.stencil.as_mut().map(|(runner, _)| runner.time_stages(on)).is_some()
    }

    /// The stage times since timing was turned on, summed over the blocks; `None` where the
    /// step has no stages. [`StepDiagnostics::stages`], on the concrete type.
    #[must_use]
    pub fn stage_times(&self) -> Option<StageTimes> {
        self.stencil.as_ref().map(|(runner, _)| runner.stage_times())
    }

    /// True if the layout, the runner and the buffers were built for a system of this shape.
    fn fits(&self, system: &System) -> bool {
        if let Some((runner, stencil)) = &self.stencil {
            return runner.fits(system) && K::stencil_fits(stencil, system);
        }
        let Some(chosen) = self.chosen else { return false };
        K::scratch_fits(&self.scratch, system, chosen)
            && self.layout.neighbours.len() == system.adjacency.spring.len()
            && self.layout.classes.of_spring.len() == system.springs.len()
    }

    /// Prepares for `system` where the stepper was not (allocates, once) rather than fail.
    fn ensure_prepared(&mut self, system: &System) {
        if !self.fits(system) {
            self.prepare_layout(system).expect("the system's springs fit the fast layout");
        }
    }

    fn prepare_layout(&mut self, system: &System) -> Result<()> {
        self.stencil = None;
        self.chosen = None;
        if let Some(runner) = grid_stencil::runner_for::<K::Rows<'_>>(system, self.strategy)? {
            let stencil = self.method.stencil(system, runner.stencil());
            self.layout = StepLayout { isa: if self.plain { Isa::Plain } else { Isa::detect() }, ..Default::default() };
            self.scratch = K::Scratch::default();
            self.stencil = Some((runner, stencil));
            self.chosen = Some(Strategy::Stencil);
            return Ok(());
        }
        let mut layout = StepLayout::build(system)?;
        if self.plain {
            layout.isa = Isa::Plain;
        }
        let chosen = match self.strategy {
            Strategy::Auto if system.springs.len() <= K::PER_SPRING_MAX_SPRINGS => Strategy::PerSpring,
            Strategy::Auto => Strategy::PerParticle,
            s => s,
        };
        self.method.prepare_scratch(system, &layout, chosen, &mut self.scratch);
        self.layout = layout;
        self.chosen = Some(chosen);
        Ok(())
    }
}

impl<K: StepMethod> Stepper for FastStepper<K> {
    fn name(&self) -> &'static str {
        K::NAME
    }

    fn prepare(&mut self, system: &System, dt: f64) -> Result<()> {
        self.method.check_dt(dt)?;
        self.prepare_layout(system)
    }

    fn step(&mut self, system: &mut System, dt: f64) {
        self.ensure_prepared(system);
        let isa = self.layout.isa;
        match (&mut self.stencil, self.chosen) {
            (Some((runner, stencil)), _) => runner.step(isa, &self.method.rows(stencil), system, dt),
            (None, Some(Strategy::PerSpring)) => {
                self.method.step_per_spring(&self.layout, &mut self.scratch, system, dt);
            }
            (None, _) => self.method.step_per_particle(&self.layout, &mut self.scratch, system, dt),
        }
    }

    fn steps_within(&mut self, system: &mut System, dt: f64, n: usize, bounds: Option<&StateBounds>) -> Option<usize> {
        self.ensure_prepared(system);
        if let Some((runner, stencil)) = &mut self.stencil {
            return runner.steps_within(self.layout.isa, &self.method.rows(stencil), system, dt, n, bounds);
        }
        super::steps_one_by_one(self, system, dt, n, bounds)
    }

    fn as_profiled(&mut self) -> Option<&mut dyn Profiled> {
        Some(self)
    }
}

impl<K: StepMethod> Profiled for FastStepper<K> {
    fn time_stages(&mut self, on: bool) -> bool {
        FastStepper::time_stages(self, on)
    }

    fn diagnostics(&self) -> StepDiagnostics {
        StepDiagnostics {
            strategy: self.chosen,
            stages: self.stage_times(),
            blocks: self.stencil.as_ref().map(|(runner, _)| runner.block_stage_times()).unwrap_or_default(),
        }
    }
}

/// A row method by reference is the row method: a method whose rows own their data (the
/// reference's spring classes) lends them to each step instead of copying them.
impl<R: RowMethod> RowMethod for &R {
    const RING_HOLDS_STATE: bool = R::RING_HOLDS_STATE;
    const CHANNELS: usize = R::CHANNELS;
    const SCALED_TERMS: bool = R::SCALED_TERMS;
    const TERM_ROWS: usize = R::TERM_ROWS;
    const END_CHANNEL: usize = R::END_CHANNEL;
    const SUMS: usize = R::SUMS;

    #[inline(always)]
    fn adjust_row(&self, system: &System, dt: f64, first: usize, row: ColumnsMut<'_>) {
        (**self).adjust_row(system, dt, first, row);
    }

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
        (**self).spring_row(direction, a, b, a_cols, b_first, out, longest);
    }

    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn spring_row_avx512(
        &self,
        direction: usize,
        a: &StateRow,
        b: &StateRow,
        a_cols: std::ops::Range<usize>,
        b_first: usize,
        out: &mut [&mut [f64]],
        longest: Option<&mut f64>,
    ) -> bool {
        // SAFETY: the CPU has AVX-512F (this method's contract, passed on).
        unsafe { (**self).spring_row_avx512(direction, a, b, a_cols, b_first, out, longest) }
    }

    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn spring_row_avx2(
        &self,
        direction: usize,
        a: &StateRow,
        b: &StateRow,
        a_cols: std::ops::Range<usize>,
        b_first: usize,
        out: &mut [&mut [f64]],
        longest: Option<&mut f64>,
    ) -> bool {
        // SAFETY: the CPU has AVX2 (this method's contract, passed on).
        unsafe { (**self).spring_row_avx2(direction, a, b, a_cols, b_first, out, longest) }
    }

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
        (**self).update_row(system, dt, first, state, sums, next_x, next_v);
    }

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
        (**self).update_row_kept(system, dt, first, state, sums, next_x, next_v);
    }
}
