//! `regcloth simulate SCENE`: run a scene and print a summary.
//!
//! With `--out FILE.csv` the trajectory is streamed, frame by frame, into a temporary file
//! beside `FILE.csv`. Every output (the CSV and the pictures, meshes and viewer) is staged
//! ([`regcloth::io::Staging`]) and renamed into place together only when all of them were
//! written: a diverged, failed or interrupted run leaves none of them (and existing files
//! untouched). SIGINT and SIGTERM are honoured between chunks of steps, within a frame.

use crate::cli::progress::Progress;
use crate::cli::scene_args::SceneArgs;
use crate::cli::stepper_args::{SolverArgs, StepperArgs};
use regcloth::trajectory::{write_csv_frame, write_csv_header};
use regcloth::{DivergenceGuard, Simulation, Trajectory};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Arguments of `regcloth simulate`.
///
/// Numeric flags take negative values (`--stiffness -1`, `--dt -1e-3`) so that the library's
/// validation, not the argument parser, rejects them with the field and the value.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    scene: SceneArgs,
    /// Frames to run (default: the scene's). A frame is `substeps` steps.
    #[arg(long, conflicts_with = "duration", allow_negative_numbers = true)]
    frames: Option<usize>,
    /// Simulated time to run, s (rounded up to whole frames).
    #[arg(long, allow_hyphen_values = true)]
    duration: Option<f64>,
    #[command(flatten)]
    stepper: StepperArgs,
    #[command(flatten)]
    solver: SolverArgs,
    /// Write the trajectory as CSV (`frame,particle,x,y,z`, frame 0 the initial state).
    #[arg(long, value_name = "FILE.csv")]
    out: Option<PathBuf>,
    /// Divergence bound: largest spring length over rest length (default 10; `inf` disables).
    #[arg(long, value_name = "RATIO", allow_hyphen_values = true)]
    max_stretch: Option<f64>,
    /// Divergence bound: largest particle speed, m/s (default 1e4; `inf` disables).
    #[arg(long, value_name = "M_PER_S", allow_hyphen_values = true)]
    max_speed: Option<f64>,
    /// Divergence bound: largest rise of the total energy above its start, J (default: off).
    #[arg(long, value_name = "JOULES", allow_hyphen_values = true)]
    max_energy_gain: Option<f64>,
    #[command(flatten)]
    export: crate::cli::export_args::ExportArgs,
    #[command(flatten)]
    pub threads: crate::cli::threads_arg::ThreadsArg,
    #[command(flatten)]
    isa: crate::cli::isa_arg::IsaArg,
}

impl Args {
    fn guard(&self) -> regcloth::Result<DivergenceGuard> {
        let mut g = DivergenceGuard::default();
        if let Some(r) = self.max_stretch {
            g.max_stretch_ratio = r;
        }
        if let Some(v) = self.max_speed {
            g.max_speed = v;
        }
        if self.max_energy_gain.is_some() {
            g.max_energy_gain = self.max_energy_gain;
        }
        // The library names the guard's fields; the flags are what a user typed.
        g.validate().map_err(|e| match e {
            regcloth::Error::InvalidParameter { field, value, reason } => regcloth::Error::InvalidParameter {
                field: field
                    .replace("guard.max_stretch_ratio", "--max-stretch")
                    .replace("guard.", "--")
                    .replace('_', "-"),
                value,
                reason,
            },
            e => e,
        })?;
        Ok(g)
    }
}

/// Runs `regcloth simulate`.
pub fn run(args: Args) -> anyhow::Result<()> {
    args.isa.apply()?;
    let (spec, system) = args.scene.load()?;
    let guard = args.guard()?;
    let frames = frames_of(&args, &spec)?;
    args.scene.check_frames(frames, system.len(), usize::from(args.export.any()))?;
    // Every output is checked before the run, not after it.
    args.export.check(Some(frames + 1), 1, args.scene.allow_large)?;
    if let Some(path) = &args.out {
        anyhow::Context::context(regcloth::io::check_output(path), "--out")?;
    }
    let stepper = args.solver.stepper(&args.stepper, &system, spec.dt)?;
    let mut sim = Simulation::new(system, stepper, spec.dt)?;
    if let Some(stage) = spec.contact_stage()? {
        sim.set_contact(stage)?;
    }
    sim.guard = guard;
    // Every output is staged and renamed into place together at the end: a failed or
    // interrupted run leaves none of them (and the files they would replace untouched).
    let mut staging = regcloth::io::Staging::empty();
    let watch = crate::cli::interrupt::InterruptWatch::install();
    let mut progress = Progress::new("simulate", frames as u64);
    let start = Instant::now();
    let mut stepping = Duration::ZERO;
    let stepper_name = sim.stepper_name();
    let context = || format!("{} with {}", spec.name, stepper_name);
    let mut run = Run { sim: &mut sim, watch: &watch, stepping: &mut stepping, context: &context };
    let result = match &args.out {
        _ if args.export.any() => record(&mut run, frames, spec.substeps, &mut progress).and_then(|trajectory| {
            if let Some(path) = &args.out {
                staging.stage_file(path, |w| trajectory.write_csv(w))?;
            }
            Ok(Some(trajectory))
        }),
        None => (1..=frames)
            .try_for_each(|f| {
                run.frame(spec.substeps)?;
                progress.set(f as u64);
                Ok(())
            })
            .map(|()| None),
        Some(path) => stream_csv(&mut run, &mut staging, path, (frames, spec.substeps), &mut progress).map(|()| None),
    };
    progress.finish();
    let recorded = result?;
    let wall = start.elapsed();
    let staged = match &recorded {
        Some(trajectory) => args.export.stage(&[(spec.name.as_str(), trajectory)], &mut staging)?,
        None => Vec::new(),
    };
    if let Some(interrupted) = watch.received() {
        return Err(interrupted.into());
    }
    staging.commit()?;
    drop(watch);
    print_summary(&args, &spec, &sim, frames, wall, stepping)?;
    crate::cli::export_args::report(staged)?;
    let report = sim.stepper_mut().as_profiled().and_then(|p| p.solve_report());
    if let Some(r) = report {
        out!(
            "linear solves    {} ({:.1} CG iterations a solve, at most {}; worst relative residual {:.3e})",
            r.solves,
            r.mean_iterations(),
            r.max_iterations,
            r.worst_relative_residual
        );
    }
    check_solves(report, args.solver.strict)
}

/// Most particle-steps handed to the stepper in one call: between two calls the run looks for
/// SIGINT and SIGTERM, so that a frame of very many substeps still stops within a fraction of
/// a second. Frames of fewer steps than this run in one call, as before; splitting a frame's
/// steps does not change their bits ([`Simulation::run`] gives those of single steps).
const STEPS_BETWEEN_CHECKS: usize = 1 << 22;

/// A running simulation with what it reports to: the signal watch, the stepping time and the
/// name of the run for its errors.
struct Run<'a> {
    sim: &'a mut Simulation,
    watch: &'a crate::cli::interrupt::InterruptWatch,
    stepping: &'a mut Duration,
    context: &'a dyn Fn() -> String,
}

impl Run<'_> {
    /// One frame of `substeps` steps, in chunks of at most [`STEPS_BETWEEN_CHECKS`]
    /// particle-steps, stopping with [`Interrupted`](crate::cli::interrupt::Interrupted)
    /// between two chunks after a signal.
    fn frame(&mut self, substeps: usize) -> anyhow::Result<()> {
        let chunk = (STEPS_BETWEEN_CHECKS / self.sim.system.len().max(1)).max(1) as u64;
        let mut left = substeps as u64;
        loop {
            if let Some(interrupted) = self.watch.received() {
                return Err(interrupted.into());
            }
            if left == 0 {
                return Ok(());
            }
            let n = left.min(chunk);
            let t = Instant::now();
            let r = self.sim.run(n);
            *self.stepping += t.elapsed();
            r.map_err(|e| anyhow::Error::from(e).context((self.context)()))?;
            left -= n;
        }
    }
}

/// Records frame 0, then `frames` frames of `substeps` steps.
fn record(run: &mut Run<'_>, frames: usize, substeps: usize, progress: &mut Progress) -> anyhow::Result<Trajectory> {
    let sim = &mut *run.sim;
    let mut traj = Trajectory::new(sim.system.topology, sim.dt() * substeps as f64);
    let _ = traj.positions.try_reserve(frames.saturating_add(1).saturating_mul(sim.system.len()));
    traj.push(&sim.system.particles.position);
    for f in 1..=frames {
        run.frame(substeps)?;
        traj.push(&run.sim.system.particles.position);
        progress.set(f as u64);
    }
    Ok(traj)
}

/// Warns on stderr (or, with `--strict`, fails) when a linear solve missed its tolerance.
fn check_solves(report: Option<regcloth::stepper::SolveReport>, strict: bool) -> anyhow::Result<()> {
    let Some(r) = report.filter(|r| !r.converged()) else {
        return Ok(());
    };
    let what = format!(
        "{} of {} linear solves stopped above their tolerance (worst relative residual {:.3e}, \
         at most {} iterations in a solve; raise --cg-max-iterations or --cg-tolerance)",
        r.unconverged, r.solves, r.worst_relative_residual, r.max_iterations
    );
    anyhow::ensure!(!strict, "--strict: {what}");
    eprintln!("warning: {what}");
    Ok(())
}

/// The frames to run: `--frames`, else `--duration` rounded up to whole frames, else the
/// scene's.
fn frames_of(args: &Args, spec: &regcloth::scene::SceneSpec) -> anyhow::Result<usize> {
    Ok(match (args.frames, args.duration) {
        (Some(f), _) => f,
        (None, Some(d)) => {
            if !(d.is_finite() && d >= 0.0) {
                return Err(regcloth::Error::invalid("duration", d, "must be a non-negative number of seconds").into());
            }
            let f = (d / spec.frame_dt()).ceil();
            if f > u32::MAX as f64 {
                return Err(regcloth::Error::invalid("duration", d, format!("needs {f:e} frames; too many")).into());
            }
            f as usize
        }
        (None, None) => spec.frames,
    })
}

/// Runs `frames` frames of `substeps` steps while staging the CSV of `path`, one frame after
/// each: on divergence or an interruption the staged file is removed with the staging. A
/// failed step's error names the run; an interruption or a failed write comes back as it is.
fn stream_csv(
    run: &mut Run<'_>,
    staging: &mut regcloth::io::Staging,
    path: &std::path::Path,
    (frames, substeps): (usize, usize),
    progress: &mut Progress,
) -> anyhow::Result<()> {
    let mut failure: Option<anyhow::Error> = None;
    let written = staging.stage_file(path, |w| {
        write_csv_header(w)?;
        write_csv_frame(w, 0, &run.sim.system.particles.position)?;
        for f in 1..=frames {
            if let Err(e) = run.frame(substeps) {
                failure = Some(e);
                return Err(std::io::Error::other("simulation stopped"));
            }
            write_csv_frame(w, f, &run.sim.system.particles.position)?;
            progress.set(f as u64);
        }
        Ok(())
    });
    if let Some(e) = failure {
        return Err(e);
    }
    Ok(written?)
}

/// Prints the run's summary on stdout.
fn print_summary(
    args: &Args,
    spec: &regcloth::scene::SceneSpec,
    sim: &Simulation,
    frames: usize,
    wall: Duration,
    stepping: Duration,
) -> anyhow::Result<()> {
    let energy = sim.system.energy();
    let (stretch, spring) = sim.system.max_stretch();
    out!("scene            {}", spec.name);
    out!("stepper          {}", sim.stepper_name());
    out!("threads          {}", rayon::current_num_threads());
    out!("particles        {}", sim.system.len());
    out!("springs          {}", sim.system.springs.len());
    out!("steps            {} ({} frames x {} substeps, dt = {} s)", sim.steps(), frames, spec.substeps, spec.dt);
    out!("simulated time   {:.6} s", sim.time());
    out!("kinetic energy   {:.6e} J", energy.kinetic);
    out!(
        "potential energy {:.6e} J (elastic {:.6e}, external {:.6e})",
        energy.potential(),
        energy.elastic,
        energy.external
    );
    match spring {
        Some(s) => out!("max stretch      {:+.4}% (spring {s})", stretch * 100.0),
        None => out!("max stretch      - (no springs)"),
    }
    if let Some(contact) = sim.contact() {
        let w = contact.window();
        out!(
            "contacts         {} in the last frame's busiest step ({} with colliders), deepest penetration {:.3e} m",
            w.contacts,
            w.collider_contacts,
            w.deepest_penetration
        );
    }
    out!(
        "wall time        {:.3} ms ({:.3} ms stepping, {:.4} ms/step)",
        wall.as_secs_f64() * 1e3,
        stepping.as_secs_f64() * 1e3,
        stepping.as_secs_f64() * 1e3 / sim.steps().max(1) as f64
    );
    if let Some(path) = &args.out {
        out!("trajectory       {} ({} frames + frame 0)", path.display(), frames);
    }
    Ok(())
}
