//! `regcloth simulate SCENE`: run a scene and print a summary.

use crate::cli::progress::Progress;
use crate::cli::stepper_args::StepperArgs;
use anyhow::Context;
use regcloth::{scene, Simulation};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `regcloth simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A built-in scene name (see `regcloth scenes`) or a TOML scene file.
    scene: String,
    /// Frames to run (default: the scene's).
    #[arg(long, conflicts_with = "duration")]
    frames: Option<usize>,
    /// Simulated time to run, s (rounded up to whole frames).
    #[arg(long)]
    duration: Option<f64>,
    /// Time step of one substep, s (default: the scene's).
    #[arg(long)]
    dt: Option<f64>,
    /// Substeps per frame (default: the scene's).
    #[arg(long)]
    substeps: Option<usize>,
    /// Override the stiffness of every spring, N/m.
    #[arg(long)]
    stiffness: Option<f64>,
    /// Override the damping of every spring, N·s/m.
    #[arg(long)]
    damping: Option<f64>,
    #[command(flatten)]
    stepper: StepperArgs,
    /// Write the trajectory as CSV (`frame,particle,x,y,z`).
    #[arg(long, value_name = "FILE.csv")]
    out: Option<PathBuf>,
    #[command(flatten)]
    export: crate::cli::export_args::ExportArgs,
}

/// Runs `regcloth simulate`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut spec = scene::load(&args.scene)?;
    if let Some(dt) = args.dt {
        spec.dt = dt;
    }
    if let Some(n) = args.substeps {
        spec.substeps = n;
    }
    spec.check_time()?;
    let mut system = spec.build()?;
    system.set_spring_parameters(args.stiffness, args.damping)?;
    let frames = match (args.frames, args.duration) {
        (Some(f), _) => f,
        (None, Some(d)) => {
            if !(d.is_finite() && d >= 0.0) {
                anyhow::bail!("invalid --duration = {d}: must be a non-negative number of seconds");
            }
            (d / spec.frame_dt()).ceil() as usize
        }
        (None, None) => spec.frames,
    };
    let stepper = args.stepper.stepper(&system, spec.dt)?;
    let mut sim = Simulation::new(system, stepper, spec.dt)?;
    let mut progress = Progress::new("simulate", frames as u64);
    let start = Instant::now();
    let result = sim.record(frames, spec.substeps, |f| progress.set(f as u64));
    let wall = start.elapsed();
    progress.finish();
    let trajectory = result.with_context(|| format!("{} with {}", spec.name, sim.stepper_name()))?;
    if let Some(path) = &args.out {
        trajectory.save_csv(path)?;
    }
    let energy = sim.system.energy();
    let (stretch, spring) = sim.system.max_stretch();
    println!("scene            {}", spec.name);
    println!("stepper          {}", sim.stepper_name());
    println!("particles        {}", sim.system.len());
    println!("springs          {}", sim.system.springs.len());
    println!("steps            {} ({} frames x {} substeps, dt = {} s)", sim.steps(), frames, spec.substeps, spec.dt);
    println!("simulated time   {:.6} s", sim.time());
    println!("kinetic energy   {:.6e} J", energy.kinetic);
    println!(
        "potential energy {:.6e} J (elastic {:.6e}, external {:.6e})",
        energy.potential(),
        energy.elastic,
        energy.external
    );
    match spring {
        Some(s) => println!("max stretch      {:+.4}% (spring {s})", stretch * 100.0),
        None => println!("max stretch      - (no springs)"),
    }
    println!(
        "wall time        {:.3} ms ({:.4} ms/step)",
        wall.as_secs_f64() * 1e3,
        wall.as_secs_f64() * 1e3 / sim.steps().max(1) as f64
    );
    if let Some(path) = &args.out {
        println!("trajectory       {}", path.display());
    }
    args.export.write(&[(spec.name.as_str(), &trajectory)])?;
    Ok(())
}
