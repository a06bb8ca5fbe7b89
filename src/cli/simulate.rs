//! `regcloth simulate SCENE`: run a scene and print a summary.
//!
//! With `--out FILE.csv` the trajectory is streamed, frame by frame, into a temporary file
//! beside `FILE.csv` that is renamed into place only when the run completes: a diverged or
//! failed run leaves no file (and an existing file untouched).

use crate::cli::progress::Progress;
use crate::cli::scene_args::SceneArgs;
use crate::cli::stepper_args::{SolverArgs, StepperArgs};
use regcloth::trajectory::{write_csv_frame, write_csv_header};
use regcloth::{DivergenceGuard, Simulation};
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
    // Every output is checked before the run, not after it.
    args.export.check(Some(frames + 1), 1)?;
    if let Some(path) = &args.out {
        anyhow::Context::context(regcloth::io::output_target(path), "--out")?;
    }
    let stepper = args.solver.stepper(&args.stepper, &system, spec.dt)?;
    let mut sim = Simulation::new(system, stepper, spec.dt)?;
    if let Some(stage) = spec.contact_stage()? {
        sim.set_contact(stage)?;
    }
    sim.guard = guard;
    let mut progress = Progress::new("simulate", frames as u64);
    let start = Instant::now();
    let mut stepping = Duration::ZERO;
    let stepper_name = sim.stepper_name();
    let context = || format!("{} with {}", spec.name, stepper_name);
    let mut recorded = None;
    let result = match &args.out {
        _ if args.export.any() => {
            // Exporters need every frame: record in memory, then write the CSV atomically.
            let t = Instant::now();
            let result = sim.record(frames, spec.substeps, |f| progress.set(f as u64));
            stepping += t.elapsed();
            result.map(|trajectory| recorded = Some(trajectory)).map_err(|e| anyhow::Error::from(e).context(context()))
        }
        None => {
            let t = Instant::now();
            let result = sim.run_frames(frames, spec.substeps, |f| progress.set(f as u64));
            stepping += t.elapsed();
            result.map_err(|e| anyhow::Error::from(e).context(context()))
        }
        Some(path) => stream_csv(&mut sim, path, (frames, spec.substeps), &mut stepping, &mut progress, &context),
    };
    if let Err(e) = result {
        progress.finish();
        return Err(e);
    }
    if let (Some(path), Some(trajectory)) = (&args.out, &recorded) {
        trajectory.save_csv(path)?;
    }
    let wall = start.elapsed();
    progress.finish();
    print_summary(&args, &spec, &sim, frames, wall, stepping)?;
    if let Some(trajectory) = &recorded {
        args.export.write(&[(spec.name.as_str(), trajectory)])?;
    }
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

/// Runs `frames` frames of `substeps` steps inside the atomic writer of `path`, one CSV frame
/// after each: on divergence or an interruption the writer is aborted and the temporary file
/// removed. A failed step's error names the run (`context`); an interruption or a failed
/// write comes back as it is.
fn stream_csv(
    sim: &mut Simulation,
    path: &std::path::Path,
    (frames, substeps): (usize, usize),
    stepping: &mut Duration,
    progress: &mut Progress,
    context: &dyn Fn() -> String,
) -> anyhow::Result<()> {
    let mut failure: Option<regcloth::Error> = None;
    let watch = crate::cli::interrupt::InterruptWatch::install();
    let written = regcloth::io::write_atomic(path, |w| {
        write_csv_header(w)?;
        write_csv_frame(w, 0, &sim.system.particles.position)?;
        for f in 1..=frames {
            let t = Instant::now();
            let r = sim.run(substeps as u64);
            *stepping += t.elapsed();
            if let Err(e) = r {
                failure = Some(e);
                return Err(std::io::Error::other("simulation stopped"));
            }
            write_csv_frame(w, f, &sim.system.particles.position)?;
            progress.set(f as u64);
            if watch.received().is_some() {
                return Err(std::io::Error::other("interrupted"));
            }
        }
        Ok(())
    });
    if let Some(interrupted) = watch.received() {
        return Err(interrupted.into());
    }
    drop(watch);
    if let Some(e) = failure {
        return Err(anyhow::Error::from(e).context(context()));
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
