//! Step-speed benchmark: the library side of `regcloth bench`.
//!
//! A [`Case`] is a scene, a [`Method`] and a thread count. [`run_case`] builds the scene,
//! builds a dedicated rayon pool of that many threads and, inside it (`pool.install`), warms
//! the stepper up, picks how many frames one sample times so that a sample lasts at least
//! [`Timing::min_sample_ms`], and times [`Timing::samples`] samples with
//! [`std::time::Instant`]. The result is the **median** ms per step over the samples, with
//! the minimum and every sample kept.
//!
//! With [`Timing::rounds`] above one, [`run_cases`] runs every case once per round, round after
//! round, and merges each case's rounds ([`CaseResult::merge_rounds`]): the median and minimum
//! over all the samples of all the rounds. A host whose load changes from one minute to the
//! next then disturbs one round of a case instead of all of its samples, and the cases of one
//! round (the reference and the learnt steps of one scene, say) run minutes apart from nothing.
//!
//! A frame is the scene's substeps in one `Stepper::steps` call, as a user steps a frame
//! (and as Warp's benchmark launches a frame's substeps): a threaded stepper keeps its
//! threads for the whole frame. Only the steps are timed: no recording, and no divergence
//! guard unless [`Timing::guarded`] asks for its check.
//! A result also says whether the state was still finite at the end, so a diverging
//! (meaningless) timing shows.
//!
//! * `ms_per_frame = ms_per_step × substeps` (the scene's substeps: 16 for the Warp scenes,
//!   which is how Warp's `benchmark_cloth.py` reports its time);
//! * `spring_updates_per_s = springs / (ms_per_step / 1000)`.
//!
//! Stage times (`--stages`) come from the steppers that report them
//! ([`crate::stepper::Profiled`], reached through [`Stepper::as_profiled`]), as
//! [`StageTimes`] scaled to ms per step.
//!
//! `machine.rs` describes the machine a benchmark runs on ([`Machine`]); `bounds.rs` measures
//! what bounds a step there ([`Bounds`]: memory, divider, caches).
//!
//! Tests never assert on times: timings depend on the machine and its load.

use crate::error::{Error, Result};
use crate::learning::{LinearSpring, TrainingFrame};
use crate::scene::{self, SceneSpec};
use crate::stepper::{Assembly, Integrator, StageTimes, StateBounds, Stepper, StepperInfo, STEPPERS};
use crate::system::System;
use std::sync::Arc;
use std::time::Instant;

mod bounds;
mod machine;

pub use bounds::{Bounds, CacheBandwidth};
pub use machine::Machine;

/// The scenes of the full benchmark, smallest first.
pub const DEFAULT_SCENES: [&str; 6] =
    ["warp-cloth-32", "warp-cloth-64", "warp-cloth-128", "cloth-256x256", "cloth-512x512", "cloth-1024x1024"];

/// The scenes of `--quick` (what CI runs).
pub const QUICK_SCENES: [&str; 2] = ["warp-cloth-32", "warp-cloth-64"];

/// Divergence bounds no state reaches, checked at the cost of real ones (both the particle and
/// the stretch passes run, neither bound being infinite): what [`Timing::guarded`] times, so
/// that a scene the default guard would stop still gets a whole timing.
pub const UNREACHED_BOUNDS: StateBounds = StateBounds { max_speed: 1e300, max_stretch_ratio: 1e150 };

/// A stepping method that can be benchmarked: any stepper of the registry
/// ([`crate::stepper::STEPPERS`]), by its stepper name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(transparent)]
pub struct Method(pub &'static StepperInfo);

impl Method {
    /// The fast reference semi-implicit Euler, as every command uses it: the row every other
    /// method is compared with.
    pub const REFERENCE: Method = Method(Integrator::SEMI_IMPLICIT_EULER.info());
    /// The paper's learnt spring, averaged assembly.
    pub const AVERAGED: Method = Method(Assembly::AVERAGED.info());
    /// The learnt spring, superposed assembly.
    pub const SUPERPOSED: Method = Method(Assembly::SUPERPOSED.info());

    /// The methods of the default benchmark.
    pub const DEFAULT: [Method; 3] = [Method::REFERENCE, Method::AVERAGED, Method::SUPERPOSED];

    /// Every method, in registry order.
    pub fn all() -> impl Iterator<Item = Method> {
        STEPPERS.iter().map(Method)
    }

    /// The name on the command line and in results.
    #[must_use]
    pub fn name(self) -> &'static str {
        self.0.name
    }

    /// A stepper of this method for `spec`, whose system is `system`.
    ///
    /// The learnt methods get the exact linear map of the system's first spring
    /// ([`LinearSpring::analytic`] of its `k`, `c`, the scene's `dt`, the first particle's mass
    /// and the first spring's rest length): what a fit of clean data recovers.
    pub fn stepper(self, spec: &SceneSpec, system: &System) -> Result<Box<dyn Stepper>> {
        if !self.0.is_learnt() {
            return self.0.build(None);
        }
        if system.springs.is_empty() {
            return Err(Error::invalid("scene", &spec.name, "the learnt methods need at least one spring"));
        }
        let sp = &system.springs;
        let frame = TrainingFrame { dt: spec.dt, mass: system.particles.mass[0], rest_length: sp.rest_length[0] };
        self.0.build(Some(Arc::new(LinearSpring::analytic(sp.stiffness[0], sp.damping[0], frame))))
    }
}

impl std::str::FromStr for Method {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Method::all().find(|m| m.name() == s).ok_or_else(|| {
            let names: Vec<&str> = Method::all().map(Method::name).collect();
            Error::invalid("method", s, format!("expected one of {}", names.join(", ")))
        })
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How long and how often to time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Samples per case; the result is their median. Default 15.
    pub samples: usize,
    /// Shortest wall time of one sample, ms; a sample runs as many whole steps as that
    /// takes (at least one). Default 50.
    pub min_sample_ms: f64,
    /// Wall time spent stepping before timing, ms (at least one step). Default 300.
    pub warmup_ms: f64,
    /// Whether every step's state is checked, as `simulate` checks it
    /// ([`Stepper::steps_within`] with the divergence guard's non-finite, speed and stretch
    /// checks), so the time includes the check's cost. The bounds are set where no state
    /// reaches them (a timing is not cut short by a scene that the guard would stop).
    /// Default false.
    pub guarded: bool,
    /// Whether, after the samples, one more sample's worth of frames runs with each stage of
    /// the step timed ([`crate::stepper::Profiled::time_stages`], for steppers that report
    /// their stages), for [`CaseResult::stage_ms_per_step`].
    /// Default false.
    pub stages: bool,
    /// Rounds over all the cases ([`run_cases`]); each case's result merges the samples of
    /// all its rounds. Default 1.
    pub rounds: usize,
}

impl Default for Timing {
    fn default() -> Self {
        Timing { samples: 15, min_sample_ms: 50.0, warmup_ms: 300.0, guarded: false, stages: false, rounds: 1 }
    }
}

impl Timing {
    /// The short timing of `--quick`: 3 samples of at least 5 ms after 20 ms of warm-up.
    #[must_use]
    pub fn quick() -> Self {
        Timing { samples: 3, min_sample_ms: 5.0, warmup_ms: 20.0, guarded: false, stages: false, rounds: 1 }
    }

    /// Checks the fields.
    pub fn check(&self) -> Result<()> {
        if self.samples == 0 {
            return Err(Error::invalid("samples", 0, "must be at least 1"));
        }
        if self.rounds == 0 {
            return Err(Error::invalid("rounds", 0, "must be at least 1"));
        }
        for (name, v) in [("min_sample_ms", self.min_sample_ms), ("warmup_ms", self.warmup_ms)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(name, v, "must be a non-negative number of milliseconds"));
            }
        }
        Ok(())
    }
}

/// One benchmark case.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    /// A built-in scene name or a scene file.
    pub scene: String,
    /// The stepping method.
    pub method: Method,
    /// Threads of the dedicated pool (≥ 1).
    pub threads: usize,
}

/// The timing of one case. `ms_per_step` is the median over the samples.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CaseResult {
    /// Scene name.
    pub scene: String,
    /// Method name.
    pub method: Method,
    /// Threads of the pool.
    pub threads: usize,
    /// Particles of the scene.
    pub particles: usize,
    /// Springs of the scene.
    pub springs: usize,
    /// Substeps per frame of the scene.
    pub substeps: usize,
    /// Median wall time of one step, ms.
    pub ms_per_step: f64,
    /// `ms_per_step × substeps`, ms.
    pub ms_per_frame: f64,
    /// Springs updated per second at the median: `springs / ms_per_step × 1000`.
    pub spring_updates_per_s: f64,
    /// Median ms per step (the same as `ms_per_step`).
    pub median_ms_per_step: f64,
    /// Fastest sample, ms per step.
    pub min_ms_per_step: f64,
    /// Number of samples (over all the rounds).
    pub samples: usize,
    /// Rounds the samples come from ([`Timing::rounds`]).
    pub rounds: usize,
    /// Steps timed by each sample (the fewest of any round: each round sizes its samples
    /// after its own warm-up).
    pub steps_per_sample: usize,
    /// Every sample, ms per step, in the order they ran (round after round).
    pub sample_ms_per_step: Vec<f64>,
    /// Each round's median ms per step, in round order ([`paired_ratio`] pairs them).
    pub round_ms_per_step: Vec<f64>,
    /// Whether every position and velocity was finite after the last sample.
    pub finite: bool,
    /// How the stepper ran (`stencil`, `per-spring`, `per-particle`), for steppers that choose.
    pub strategy: Option<&'static str>,
    /// Whether every step's state was checked ([`Timing::guarded`]).
    pub guarded: bool,
    /// CPU time per step in each stage, summed over the threads ([`Timing::stages`]; `None`
    /// when not asked for, or for a stepper whose step has no stages); over several rounds,
    /// each stage's median over the rounds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stage_ms_per_step: Option<StageTimes>,
    /// [`CaseResult::stage_ms_per_step`] block by block, one per thread that steps a block
    /// (empty when not asked for); over several rounds, each block's stages' medians.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub block_stage_ms_per_step: Vec<StageTimes>,
    /// Mean conjugate-gradient iterations per linear solve, over every step of the case
    /// (warm-up included), for a stepper that solves one ([`Profiled::solve_report`]); `None`
    /// for the others.
    ///
    /// [`Profiled::solve_report`]: crate::stepper::Profiled::solve_report
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cg_iterations: Option<f64>,
}

/// Each stage's median over `rounds` (not empty).
fn median_stages(rounds: &[StageTimes]) -> StageTimes {
    let stage = |pick: fn(&StageTimes) -> f64| median(&rounds.iter().map(pick).collect::<Vec<_>>());
    StageTimes {
        load: stage(|s| s.load),
        springs: stage(|s| s.springs),
        gather: stage(|s| s.gather),
        update: stage(|s| s.update),
        check: stage(|s| s.check),
        wait: stage(|s| s.wait),
    }
}

/// The median of the values, `None` when any is `None` (or there are none).
fn median_of(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let v = values.collect::<Option<Vec<f64>>>()?;
    (!v.is_empty()).then(|| median(&v))
}

/// Median of `values` (mean of the two middle ones for an even count). `NaN` when empty.
#[must_use]
pub fn median(values: &[f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// A dedicated rayon pool of `threads` threads.
pub fn thread_pool(threads: usize) -> Result<rayon::ThreadPool> {
    if threads == 0 {
        return Err(Error::invalid("threads", 0, "must be at least 1"));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::invalid("threads", threads, format!("cannot start a thread pool: {e}")))
}

/// The number of threads "all threads" means here: the available parallelism.
#[must_use]
pub fn all_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Times one case.
pub fn run_case(case: &Case, timing: &Timing) -> Result<CaseResult> {
    timing.check()?;
    let spec = scene::load(&case.scene)?;
    let mut system = spec.build()?;
    let mut stepper = case.method.stepper(&spec, &system)?;
    let pool = thread_pool(case.threads)?;
    let dt = spec.dt;
    type Timed = (Vec<f64>, usize, Option<&'static str>, Option<StageTimes>, Vec<StageTimes>);
    let (samples, steps_per_sample, strategy, stages, block_stages) = pool.install(|| -> Result<Timed> {
        stepper.prepare(&system, dt)?;
        let strategy = stepper.as_profiled().and_then(|p| p.diagnostics().strategy).map(|s| s.name());
        // Whole frames of `substeps` steps, as a user (and Warp's benchmark) runs them: a
        // threaded stepper keeps its threads for a frame ([`Stepper::steps`]).
        let substeps = spec.substeps.max(1);
        let bounds = timing.guarded.then_some(&UNREACHED_BOUNDS);
        let frame = |stepper: &mut Box<dyn Stepper>, system: &mut System| {
            let _never_broken = stepper.steps_within(system, dt, substeps, bounds);
        };
        // Warm-up: caches, page faults, thread wake-up, and a first estimate of a frame.
        let start = Instant::now();
        let mut frames = 0usize;
        loop {
            frame(&mut stepper, &mut system);
            frames += 1;
            if start.elapsed().as_secs_f64() * 1e3 >= timing.warmup_ms {
                break;
            }
        }
        let per_frame_ms = start.elapsed().as_secs_f64() * 1e3 / frames as f64;
        let frames_per_sample = ((timing.min_sample_ms / per_frame_ms).ceil() as usize).max(1);
        let steps_per_sample = frames_per_sample * substeps;
        let mut samples = Vec::with_capacity(timing.samples);
        for _ in 0..timing.samples {
            let t = Instant::now();
            for _ in 0..frames_per_sample {
                frame(&mut stepper, &mut system);
            }
            samples.push(t.elapsed().as_secs_f64() * 1e3 / steps_per_sample as f64);
        }
        let (mut stages, mut block_stages) = (None, Vec::new());
        if timing.stages && stepper.as_profiled().is_some_and(|p| p.time_stages(true)) {
            for _ in 0..frames_per_sample {
                frame(&mut stepper, &mut system);
            }
            let profiled = stepper.as_profiled().expect("a stepper that timed its stages");
            let diagnostics = profiled.diagnostics();
            stages = diagnostics.stages.map(|t| t.per_step_ms(steps_per_sample));
            block_stages = diagnostics.blocks.iter().map(|t| t.per_step_ms(steps_per_sample)).collect();
            profiled.time_stages(false);
        }
        Ok((samples, steps_per_sample, strategy, stages, block_stages))
    })?;
    let cg_iterations =
        stepper.as_profiled().and_then(|p| p.solve_report()).filter(|r| r.solves > 0).map(|r| r.mean_iterations());
    let ps = &system.particles;
    let finite = ps.position.iter().chain(&ps.velocity).all(|x| x.is_finite());
    let ms = median(&samples);
    let min = samples.iter().copied().fold(f64::INFINITY, f64::min);
    Ok(CaseResult {
        scene: spec.name.clone(),
        method: case.method,
        threads: case.threads,
        particles: system.len(),
        springs: system.springs.len(),
        substeps: spec.substeps,
        ms_per_step: ms,
        ms_per_frame: ms * spec.substeps as f64,
        spring_updates_per_s: system.springs.len() as f64 / (ms * 1e-3),
        median_ms_per_step: ms,
        min_ms_per_step: min,
        samples: samples.len(),
        rounds: 1,
        steps_per_sample,
        round_ms_per_step: vec![ms],
        sample_ms_per_step: samples,
        finite,
        strategy,
        guarded: timing.guarded,
        stage_ms_per_step: stages,
        block_stage_ms_per_step: block_stages,
        cg_iterations,
    })
}

impl CaseResult {
    /// One result from the results of the same case in several rounds: the median and
    /// minimum over all their samples, the fewest steps per sample, each stage's median over
    /// the rounds, finite only if every round was. `None` when `rounds` is empty or its
    /// results are not all of one case.
    #[must_use]
    pub fn merge_rounds(rounds: &[CaseResult]) -> Option<CaseResult> {
        let first = rounds.first()?;
        let same = |r: &CaseResult| r.scene == first.scene && r.method == first.method && r.threads == first.threads;
        if !rounds.iter().all(same) {
            return None;
        }
        let samples: Vec<f64> = rounds.iter().flat_map(|r| r.sample_ms_per_step.iter().copied()).collect();
        let ms = median(&samples);
        let stage_ms_per_step =
            rounds.iter().map(|r| r.stage_ms_per_step).collect::<Option<Vec<_>>>().map(|v| median_stages(&v));
        let blocks = first.block_stage_ms_per_step.len();
        let block_stage_ms_per_step = if rounds.iter().all(|r| r.block_stage_ms_per_step.len() == blocks) {
            let of_block = |b: usize| rounds.iter().map(|r| r.block_stage_ms_per_step[b]).collect::<Vec<_>>();
            (0..blocks).map(|b| median_stages(&of_block(b))).collect()
        } else {
            Vec::new()
        };
        Some(CaseResult {
            ms_per_step: ms,
            ms_per_frame: ms * first.substeps as f64,
            spring_updates_per_s: first.springs as f64 / (ms * 1e-3),
            median_ms_per_step: ms,
            min_ms_per_step: samples.iter().copied().fold(f64::INFINITY, f64::min),
            samples: samples.len(),
            rounds: rounds.iter().map(|r| r.rounds).sum(),
            steps_per_sample: rounds.iter().map(|r| r.steps_per_sample).min().unwrap_or(0),
            sample_ms_per_step: samples,
            round_ms_per_step: rounds.iter().flat_map(|r| r.round_ms_per_step.iter().copied()).collect(),
            finite: rounds.iter().all(|r| r.finite),
            stage_ms_per_step,
            block_stage_ms_per_step,
            cg_iterations: median_of(rounds.iter().map(|r| r.cg_iterations)),
            ..first.clone()
        })
    }
}

/// `a`'s step over `b`'s: the median over the rounds of each round's ratio of medians, when
/// both ran the same rounds ([`run_cases`]), else the ratio of their medians. Two cases of one
/// round run seconds apart, so a round's ratio sees one load of the host; the rounds' median
/// then discards a round that the load changed half-way.
#[must_use]
pub fn paired_ratio(a: &CaseResult, b: &CaseResult) -> f64 {
    let (ra, rb) = (&a.round_ms_per_step, &b.round_ms_per_step);
    if ra.is_empty() || ra.len() != rb.len() {
        return a.ms_per_step / b.ms_per_step;
    }
    let ratios: Vec<f64> = ra.iter().zip(rb).map(|(x, y)| x / y).collect();
    median(&ratios)
}

/// Times every case, [`Timing::rounds`] times round after round (each round every case once,
/// in order), and merges each case's rounds ([`CaseResult::merge_rounds`]). `done(k)` is called
/// after each of the `cases.len() × rounds` runs, with the number run so far.
pub fn run_cases(cases: &[Case], timing: &Timing, mut done: impl FnMut(usize)) -> Result<Vec<CaseResult>> {
    timing.check()?;
    let mut by_case: Vec<Vec<CaseResult>> = vec![Vec::with_capacity(timing.rounds); cases.len()];
    let mut finished = 0;
    for _ in 0..timing.rounds {
        for (case, results) in cases.iter().zip(&mut by_case) {
            results.push(run_case(case, timing)?);
            finished += 1;
            done(finished);
        }
    }
    Ok(by_case.iter().map(|rounds| CaseResult::merge_rounds(rounds).expect("the rounds of one case")).collect())
}

/// Every combination of `scenes × methods × threads`, in that nesting order.
#[must_use]
pub fn cases(scenes: &[String], methods: &[Method], threads: &[usize]) -> Vec<Case> {
    let mut out = Vec::new();
    for scene in scenes {
        for &method in methods {
            for &t in threads {
                out.push(Case { scene: scene.clone(), method, threads: t });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn method_names_round_trip() {
        for m in Method::all() {
            assert_eq!(m.name().parse::<Method>().unwrap(), m);
        }
        let err = "msm-fast".parse::<Method>().unwrap_err().to_string();
        assert!(err.contains("msm-fast") && err.contains("msm-semi-implicit"), "{err}");
    }

    #[test]
    fn a_quick_case_reports_consistent_fields() {
        let case = Case { scene: "warp-cloth-32".into(), method: Method::REFERENCE, threads: 2 };
        let timing =
            Timing { samples: 3, min_sample_ms: 0.0, warmup_ms: 0.0, guarded: false, stages: false, rounds: 1 };
        let r = run_case(&case, &timing).unwrap();
        assert_eq!(r.particles, 32 * 32);
        assert_eq!(r.samples, 3);
        assert_eq!(r.sample_ms_per_step.len(), 3);
        assert!(r.finite);
        assert_eq!(r.ms_per_step, median(&r.sample_ms_per_step));
        assert!((r.ms_per_frame - 16.0 * r.ms_per_step).abs() <= 1e-12 * r.ms_per_frame);
        assert!(r.min_ms_per_step <= r.ms_per_step);
        assert!((r.spring_updates_per_s * r.ms_per_step * 1e-3 / r.springs as f64 - 1.0).abs() < 1e-12);
    }

    #[test]
    fn every_method_runs_a_quick_case() {
        let timing = Timing { samples: 1, min_sample_ms: 0.0, warmup_ms: 0.0, guarded: true, stages: true, rounds: 1 };
        for method in Method::all() {
            let case = Case { scene: "cloth-12x10".into(), method, threads: 1 };
            let r = run_case(&case, &timing).unwrap();
            assert!(r.finite && r.guarded && r.ms_per_step > 0.0, "{method}");
            let solves = method.0.takes_solver_settings();
            assert_eq!(r.cg_iterations.is_some(), solves, "{method}: {:?}", r.cg_iterations);
            assert!(r.cg_iterations.is_none_or(|it| it >= 1.0), "{method}: {:?}", r.cg_iterations);
            // The stencil's steps have stages; the other strategies' steps do not.
            let stencil = r.strategy == Some("stencil");
            assert_eq!(r.stage_ms_per_step.is_some(), stencil, "{method}: {:?}", r.strategy);
            assert_eq!(r.block_stage_ms_per_step.len(), usize::from(stencil), "{method}: one thread, one block");
            if let Some(st) = r.stage_ms_per_step {
                assert!(st.springs > 0.0 && st.gather > 0.0 && st.update > 0.0 && st.check > 0.0, "{method}: {st:?}");
                assert!(st.total().is_finite(), "{method}: {st:?}");
                assert_eq!(st.wait, 0.0, "{method}: one thread, one block, no barrier to wait at");
            }
        }
    }

    /// On two threads a grid of two blocks waits for the other block every step (at a barrier,
    /// or for its border rows), and `--stages` records the time spent there (whatever it is:
    /// only that it is recorded).
    #[test]
    fn two_threads_record_their_waits_for_each_other() {
        let timing = Timing { samples: 1, min_sample_ms: 0.0, warmup_ms: 0.0, guarded: false, stages: true, rounds: 1 };
        let case = Case { scene: "cloth-32x32".into(), method: Method::REFERENCE, threads: 2 };
        let r = run_case(&case, &timing).unwrap();
        let st = r.stage_ms_per_step.expect("a stencil step has stages");
        assert!(st.wait > 0.0 && st.wait.is_finite(), "{st:?}");
        assert!(st.total() > st.wait, "{st:?}");
        // Block by block, one per thread: together, the stages above.
        assert_eq!(r.block_stage_ms_per_step.len(), 2);
        let (a, b) = (r.block_stage_ms_per_step[0], r.block_stage_ms_per_step[1]);
        let near = |x: f64, y: f64| (x - y).abs() <= 1e-12 * y.abs().max(1e-300);
        for (pick, name) in [
            (StageTimes::total as fn(&StageTimes) -> f64, "total"),
            (|s: &StageTimes| s.springs, "springs"),
            (|s: &StageTimes| s.wait, "wait"),
        ] {
            assert!(near(pick(&a) + pick(&b), pick(&st)), "{name}: {a:?} + {b:?} against {st:?}");
        }
    }

    #[test]
    fn zero_threads_and_samples_are_rejected() {
        let case = Case { scene: "warp-cloth-32".into(), method: Method::REFERENCE, threads: 0 };
        assert!(run_case(&case, &Timing::quick()).unwrap_err().to_string().contains("threads"));
        let case = Case { threads: 1, ..case };
        let timing = Timing { samples: 0, ..Timing::quick() };
        assert!(run_case(&case, &timing).unwrap_err().to_string().contains("samples"));
        let timing = Timing { rounds: 0, ..Timing::quick() };
        let err = run_cases(&[case], &timing, |_| {}).unwrap_err().to_string();
        assert!(err.contains("rounds") && err.contains('0'), "{err}");
    }

    /// A result with the given samples and stage times (the other fields as a run gives them).
    fn result_with(samples: &[f64], steps_per_sample: usize, gather_ms: Option<f64>) -> CaseResult {
        let ms = median(samples);
        CaseResult {
            scene: "warp-cloth-32".into(),
            method: Method::SUPERPOSED,
            threads: 2,
            particles: 1024,
            springs: 5826,
            substeps: 16,
            ms_per_step: ms,
            ms_per_frame: 16.0 * ms,
            spring_updates_per_s: 5826.0 / (ms * 1e-3),
            median_ms_per_step: ms,
            min_ms_per_step: samples.iter().copied().fold(f64::INFINITY, f64::min),
            samples: samples.len(),
            rounds: 1,
            steps_per_sample,
            sample_ms_per_step: samples.to_vec(),
            round_ms_per_step: vec![ms],
            finite: true,
            strategy: Some("stencil"),
            guarded: false,
            stage_ms_per_step: gather_ms.map(|gather| StageTimes {
                load: 1.0,
                springs: 2.0,
                gather,
                update: 0.5,
                check: 0.0,
                wait: 0.0,
            }),
            block_stage_ms_per_step: Vec::new(),
            cg_iterations: None,
        }
    }

    #[test]
    fn rounds_merge_into_the_median_and_minimum_of_all_their_samples() {
        let rounds = [
            result_with(&[1.0, 1.1, 5.0], 40, Some(0.3)),
            result_with(&[0.9, 1.2, 1.3], 32, Some(0.1)),
            result_with(&[1.05], 48, Some(0.2)),
        ];
        let m = CaseResult::merge_rounds(&rounds).unwrap();
        // Sorted: 0.9 1.0 1.05 1.1 1.2 1.3 5.0.
        assert_eq!((m.ms_per_step, m.median_ms_per_step, m.min_ms_per_step), (1.1, 1.1, 0.9));
        assert_eq!((m.samples, m.rounds, m.steps_per_sample), (7, 3, 32));
        assert_eq!(m.sample_ms_per_step, [1.0, 1.1, 5.0, 0.9, 1.2, 1.3, 1.05]);
        assert_eq!(m.round_ms_per_step, [1.1, 1.2, 1.05]);
        assert_eq!(m.ms_per_frame, 16.0 * 1.1);
        assert_eq!(m.spring_updates_per_s, 5826.0 / (1.1 * 1e-3));
        assert_eq!(m.stage_ms_per_step.unwrap().gather, 0.2, "each stage's median over the rounds");
        assert_eq!(m.stage_ms_per_step.unwrap().springs, 2.0);
        // One round without stage times: the merge has none.
        let partly = [rounds[0].clone(), result_with(&[1.0], 40, None)];
        assert!(CaseResult::merge_rounds(&partly).unwrap().stage_ms_per_step.is_none());
        // One round that diverged: the merge is not finite.
        let mut diverged = rounds[1].clone();
        diverged.finite = false;
        assert!(!CaseResult::merge_rounds(&[rounds[0].clone(), diverged]).unwrap().finite);
        // Results of different cases do not merge, nor does nothing.
        let other = CaseResult { threads: 1, ..rounds[1].clone() };
        assert!(CaseResult::merge_rounds(&[rounds[0].clone(), other]).is_none());
        assert!(CaseResult::merge_rounds(&[]).is_none());
    }

    #[test]
    fn paired_ratios_are_the_median_of_each_rounds_ratio() {
        let with_rounds = |rounds: &[f64]| CaseResult {
            round_ms_per_step: rounds.to_vec(),
            ms_per_step: median(rounds),
            ..result_with(rounds, 16, None)
        };
        // Round 2 ran while the host slowed both cases: its ratio is still 1.25. The ratios
        // 1.25, 1.25, 1.3 have the median 1.25; the medians' ratio would be 1.3 / 1.0.
        let learnt = with_rounds(&[1.25, 2.5, 1.3]);
        let reference = with_rounds(&[1.0, 2.0, 1.0]);
        assert_eq!(paired_ratio(&learnt, &reference), 1.25);
        assert_eq!(learnt.ms_per_step / reference.ms_per_step, 1.3);
        // A single round, or rounds that do not pair, give the ratio of the medians.
        let one = with_rounds(&[1.5]);
        assert_eq!(paired_ratio(&one, &reference), 1.5 / 1.0);
        let unpaired = CaseResult { round_ms_per_step: vec![], ..learnt.clone() };
        assert_eq!(paired_ratio(&unpaired, &reference), learnt.ms_per_step / reference.ms_per_step);
    }

    #[test]
    fn run_cases_runs_every_case_once_per_round_and_merges_them() {
        let cases: Vec<Case> = [Method::REFERENCE, Method::SUPERPOSED]
            .into_iter()
            .map(|method| Case { scene: "cloth-12x10".into(), method, threads: 1 })
            .collect();
        let timing =
            Timing { samples: 2, min_sample_ms: 0.0, warmup_ms: 0.0, guarded: false, stages: false, rounds: 3 };
        let mut calls = Vec::new();
        let results = run_cases(&cases, &timing, |k| calls.push(k)).unwrap();
        assert_eq!(calls, [1, 2, 3, 4, 5, 6]);
        assert_eq!(results.len(), 2);
        for (r, case) in results.iter().zip(&cases) {
            assert_eq!((r.method, r.rounds, r.samples, r.sample_ms_per_step.len()), (case.method, 3, 6, 6));
            assert_eq!(r.ms_per_step, median(&r.sample_ms_per_step));
            assert!(r.finite);
        }
    }
}
