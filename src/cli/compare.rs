//! `regcloth compare SCENE --model MODEL`: the reference MSM and a learnt model side by side.

use crate::cli::progress::Progress;
use crate::cli::scene_args::SceneArgs;
use crate::cli::stepper_args::load_model;
use regcloth::experiments::compare::{compare_recorded, Comparison, Run, RMSE_STEPS};
use regcloth::stepper::{Assembly, Integrator};

/// Arguments of `regcloth compare`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    scene: SceneArgs,
    /// The learnt spring: a model file from `regcloth fit`, or `exact`.
    #[arg(long, value_name = "MODEL.json|exact")]
    model: String,
    /// How the learnt spring is assembled.
    #[arg(long, default_value = "superposed", value_parser = crate::cli::stepper_args::assemblies())]
    assembly: Assembly,
    /// The reference integrator.
    #[arg(long, default_value = "semi-implicit-euler", value_parser = crate::cli::stepper_args::integrators())]
    reference: Integrator,
    /// Frames to run (default: enough for 1000 steps, at least the scene's frames).
    #[arg(long)]
    frames: Option<usize>,
    /// Print the comparison as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    export: crate::cli::export_args::ExportArgs,
    #[command(flatten)]
    pub threads: crate::cli::threads_arg::ThreadsArg,
}

/// Runs `regcloth compare`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let (spec, system) = args.scene.load()?;
    let model = load_model(&args.model, &system, spec.dt)?;
    let frames = args.frames.unwrap_or_else(|| spec.frames.max(1000usize.div_ceil(spec.substeps)));
    // Both runs are kept in memory only for the exports (their size is bounded before they
    // start); the comparison itself is computed as the runs go.
    let record = args.export.any();
    args.scene.check_frames(frames, system.len(), if record { 2 } else { 0 })?;
    // Frame 0, the initial state, and one per frame run.
    args.export.check(Some(frames + 1), 2, args.scene.allow_large)?;
    let mut progress = Progress::new("compare", frames as u64);
    let steppers = (args.reference.stepper(), args.assembly.stepper(model));
    let result =
        compare_recorded(&system, steppers, spec.dt, (frames, spec.substeps), record, |f| progress.set(f as u64));
    progress.finish();
    // The error names the run that failed; a divergence stays an `Error::Diverged` (exit 3).
    let (cmp, reference, learnt) = result.map_err(|e| {
        let run = match e.run {
            Run::Reference => "reference",
            Run::Candidate => "learnt",
        };
        anyhow::Error::from(e.error).context(format!("{run} run ({} with {})", spec.name, e.stepper))
    })?;
    if args.json {
        out!("{}", serde_json::to_string_pretty(&cmp)?);
    } else {
        print_table(&spec.name, &cmp)?;
    }
    args.export.write(&[(cmp.reference.as_str(), &reference), (cmp.candidate.as_str(), &learnt)])?;
    Ok(())
}

fn print_table(scene: &str, c: &Comparison) -> anyhow::Result<()> {
    out!("scene {scene}: {} (reference) vs {}, {} steps", c.reference, c.candidate, c.steps);
    out!("{:<28} {:>14}", "metric", "value");
    for step in RMSE_STEPS {
        match c.rollout_rmse.iter().find(|(s, _)| *s == step) {
            Some((_, r)) => out!("{:<28} {:>14.6e}", format!("rollout RMSE @ step {step}"), r),
            None => out!("{:<28} {:>14}", format!("rollout RMSE @ step {step}"), "-"),
        }
    }
    out!("{:<28} {:>14.6e}  (step {})", "max deviation", c.max_deviation, c.max_deviation_step);
    out!("{:<28} {:>14.6e}", "final-frame RMSE", c.final_rmse);
    out!("{:<28} {:>14.6e}", "final-frame max distance", c.final_max_distance);
    for (name, e) in [("reference", &c.reference_energy), ("learnt", &c.candidate_energy)] {
        out!(
            "{:<28} {:>14.6e}  (kinetic {:.6e}, potential {:.6e})",
            format!("{name} total energy"),
            e.total(),
            e.kinetic,
            e.potential()
        );
    }
    Ok(())
}
