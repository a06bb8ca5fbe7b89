//! `regcloth measure SCENE`: the stiffness of a rope or cloth under a stepper.

use crate::cli::scene_args::SceneArgs;
use crate::cli::stepper_args::StepperArgs;
use regcloth::experiments::stiffness::{check_settle, mean_std, measure_at, Settle, StiffnessSettings, StiffnessStats};

/// Arguments of `regcloth measure`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    stepper: StepperArgs,
    /// Loads F, N (comma-separated; default the paper's 5,10,...,50).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    forces: Option<Vec<f64>>,
    /// How the steady state is found: `newton` (fixed point of the step map, verified by
    /// stepping) or `run` (step until the per-step change is below the tolerance).
    #[arg(long, default_value = "newton", value_parser = parse_settle)]
    settle: Settle,
    /// Steady-state tolerance, relative to the mean rest length.
    #[arg(long, default_value_t = 1e-11)]
    tolerance: f64,
    /// Step limit of `--settle run`.
    #[arg(long, default_value_t = 2_000_000)]
    max_steps: u64,
    /// Print the result as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    pub threads: crate::cli::threads_arg::ThreadsArg,
}

fn parse_settle(s: &str) -> Result<Settle, String> {
    match s {
        "newton" => Ok(Settle::Newton),
        "run" => Ok(Settle::Run),
        _ => Err(format!("'{s}' is not a settle method: expected newton or run")),
    }
}

/// The library's error with its settings named as the command line names them: `settle`
/// (`settle = "run"` in a settings file) is `--settle` here.
fn flag_error(err: regcloth::Error) -> anyhow::Error {
    match err {
        regcloth::Error::InvalidParameter { field, value, reason } if field == "settle" => {
            anyhow::anyhow!("--settle {value}: {}", reason.replace("settle = \"run\"", "--settle run"))
        }
        other => other.into(),
    }
}

/// Most steps of the free run that must stay within the divergence guard before a stiffness
/// is measured.
const STABILITY_STEPS: u64 = 10_000;

/// Refuses settings under which the scene's own run diverges: the steady state of an unstable
/// step is a fixed point no run reaches, and the stiffness read from it means nothing.
fn check_stable(
    stepper_args: &StepperArgs,
    spec: &regcloth::scene::SceneSpec,
    system: &regcloth::System,
) -> anyhow::Result<()> {
    let stepper = stepper_args.stepper(system, spec.dt)?;
    let mut sim = regcloth::Simulation::new(system.clone(), stepper, spec.dt)?;
    let steps = (spec.frames as u64).saturating_mul(spec.substeps as u64).clamp(1, STABILITY_STEPS);
    sim.run(steps).map_err(|e| {
        // Still a divergence (exit 3), with what it means for the measurement first.
        anyhow::Error::from(e).context(
            "cannot measure a stiffness: the steady state was found, but the scene's own run diverges with \
             these settings (lower --dt or the stiffness)",
        )
    })
}

/// Runs `regcloth measure`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let (spec, system) = args.scene.load()?;
    let mut settings = StiffnessSettings {
        settle: args.settle,
        tolerance: args.tolerance,
        max_steps: args.max_steps,
        ..StiffnessSettings::default()
    };
    if let Some(f) = args.forces {
        settings.forces = f;
    }
    settings.check()?;
    let mut stepper = args.stepper.stepper(&system, spec.dt)?;
    let context = format!("{} with {}", spec.name, stepper.name());
    check_settle(&system, settings.settle).map_err(|e| flag_error(e).context(context.clone()))?;
    // One force at a time, so that an error names the force it happened at.
    let mut stiffness = Vec::with_capacity(settings.forces.len());
    for &force in &settings.forces {
        let k = measure_at(&system, stepper.as_mut(), spec.dt, force, &settings)
            .map_err(|e| flag_error(e).context(format!("{context} at F = {force} N")))?;
        if !(k.is_finite() && k > 0.0) {
            anyhow::bail!(
                "{context} at F = {force} N: cannot measure a stiffness: the steady state gives k = {k:.6e} N/m, \
                 not a positive stiffness (the step's stiffness response is unstable or reversed at these settings)"
            );
        }
        stiffness.push(k);
    }
    // After the measurement, so that a failure under load is reported as it was.
    check_stable(&args.stepper, &spec, &system).map_err(|e| e.context(context.clone()))?;
    let (mean, std) = mean_std(&stiffness);
    let stats = StiffnessStats { forces: settings.forces.clone(), stiffness, mean, std };
    if args.json {
        let out = serde_json::json!({
            "scene": spec.name,
            "stepper": stepper.name(),
            "dt": spec.dt,
            "forces": stats.forces,
            "stiffness": stats.stiffness,
            "mean": stats.mean,
            "std": stats.std,
        });
        out!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    out!("scene {} with {}, dt = {} s", spec.name, stepper.name(), spec.dt);
    out!("{:>10} {:>16}", "force (N)", "k (N/m)");
    for (f, k) in stats.forces.iter().zip(&stats.stiffness) {
        out!("{f:>10} {k:>16.6}");
    }
    out!("{:>10} {:>16.6}", "mean", stats.mean);
    out!("{:>10} {:>16.3e}", "std", stats.std);
    Ok(())
}
