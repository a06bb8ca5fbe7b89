//! The flags that choose a stepper: `--integrator`, or `--model` with `--assembly`.

use anyhow::Context;
use clap::builder::TypedValueParser;
use regcloth::learning::{LinearSpring, SpringModel, TrainingFrame, TrainingInfo};
use regcloth::stepper::{Assembly, ImplicitSettings, Integrator, Stepper};
use regcloth::System;
use std::path::PathBuf;

/// Stepper selection, shared by `simulate`, `compare` and `measure`.
#[derive(Debug, Clone, clap::Args)]
pub struct StepperArgs {
    /// Physics integrator (ignored when --model is given).
    #[arg(long, default_value = "semi-implicit-euler", value_parser = integrators())]
    pub integrator: Integrator,
    /// A learnt spring: a model file from `regcloth fit`, or `exact` for the exact
    /// semi-implicit Euler map of the scene's springs (what a fit of clean data recovers).
    #[arg(long, value_name = "MODEL.json|exact")]
    pub model: Option<String>,
    /// How the learnt spring is assembled into the structure.
    #[arg(long, default_value = "superposed", requires = "model", value_parser = assemblies())]
    pub assembly: Assembly,
}

/// The accepted values of `--integrator` (and `compare --reference`), from the stepper
/// registry, each with its description in `--help`.
pub fn integrators() -> impl TypedValueParser<Value = Integrator> {
    choices(Integrator::all().map(|i| (i.name(), i.info().description)))
        .map(|name| name.parse::<Integrator>().expect("clap accepted one of the registry's names"))
}

/// The accepted values of `--assembly`, from the stepper registry.
pub fn assemblies() -> impl TypedValueParser<Value = Assembly> {
    choices(Assembly::all().map(|a| (a.name(), a.info().description)))
        .map(|name| name.parse::<Assembly>().expect("clap accepted one of the registry's names"))
}

/// A clap parser that accepts `names` and lists each with its help.
pub fn choices(names: impl Iterator<Item = (&'static str, &'static str)>) -> clap::builder::PossibleValuesParser {
    clap::builder::PossibleValuesParser::new(
        names.map(|(name, help)| clap::builder::PossibleValue::new(name).help(help)),
    )
}

/// A learnt spring from `--model`: a model file of any kind regcloth reads
/// ([`regcloth::learning::load`]), or `exact` for the analytic linear spring of `system`'s
/// springs at step `dt`.
pub fn load_model(spec: &str, system: &System, dt: f64) -> anyhow::Result<Box<dyn SpringModel>> {
    if spec == "exact" {
        let sp = &system.springs;
        anyhow::ensure!(!sp.is_empty(), "--model exact needs a scene with springs");
        let (k, c) = (sp.stiffness[0], sp.damping[0]);
        anyhow::ensure!(
            sp.stiffness.iter().all(|&x| x == k) && sp.damping.iter().all(|&x| x == c),
            "--model exact needs springs that all share one stiffness and damping (use --stiffness/--damping)"
        );
        return Ok(Box::new(LinearSpring::analytic(k, c, TrainingFrame { dt, mass: 1.0, rest_length: 1.0 })));
    }
    let path = PathBuf::from(spec);
    let loaded = regcloth::learning::load(&path).with_context(|| format!("loading --model {spec}"))?;
    if let Some(note) = replaced_springs_note(spec, loaded.training(), system) {
        eprintln!("{note}");
    }
    Ok(loaded.into_model())
}

/// A note for stderr where the scene's springs differ from the spring a model was trained on:
/// the learnt spring replaces them (their k and c, and `--stiffness`/`--damping`, then change
/// the reference alone), which a user who expects a run of the scene's springs should know.
fn replaced_springs_note(spec: &str, training: &TrainingInfo, system: &System) -> Option<String> {
    let (k, c) = (training.stiffness, training.damping);
    let sp = &system.springs;
    let differs = sp.stiffness.iter().any(|&x| x != k) || sp.damping.iter().any(|&x| x != c);
    let range = |v: &[f64]| {
        let (lo, hi) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| (lo.min(x), hi.max(x)));
        if lo == hi {
            format!("{lo}")
        } else {
            format!("{lo}..{hi}")
        }
    };
    (differs && !sp.is_empty()).then(|| {
        format!(
            "note: the learnt spring of {spec} (trained on k = {k} N/m, c = {c} N·s/m) replaces every spring \
             of the scene (k = {} N/m, c = {} N·s/m)",
            range(&sp.stiffness),
            range(&sp.damping)
        )
    })
}

impl StepperArgs {
    /// The selected stepper for `system` at step `dt`.
    pub fn stepper(&self, system: &System, dt: f64) -> anyhow::Result<Box<dyn Stepper>> {
        match &self.model {
            Some(spec) => Ok(self.assembly.stepper(load_model(spec, system, dt)?)),
            None => Ok(self.integrator.stepper()),
        }
    }
}

/// The linear solver of an implicit integrator (`--integrator implicit-euler`): each flag
/// overrides one field of [`ImplicitSettings`], whose defaults apply otherwise.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SolverArgs {
    /// Newton iterations per step of an implicit integrator (default 1: the linearly implicit
    /// step of Baraff & Witkin).
    #[arg(long, value_name = "N")]
    pub newton_iterations: Option<usize>,
    /// Relative residual at which the implicit integrator's conjugate gradients stop
    /// (default 1e-8).
    #[arg(long, value_name = "REL", allow_hyphen_values = true)]
    pub cg_tolerance: Option<f64>,
    /// Most conjugate-gradient iterations per solve of an implicit integrator (default 1000).
    #[arg(long, value_name = "N")]
    pub cg_max_iterations: Option<usize>,
    /// Fail (after the run) when a linear solve of an implicit integrator missed its
    /// tolerance, instead of warning.
    #[arg(long)]
    pub strict: bool,
}

impl SolverArgs {
    /// Whether any solver setting was given.
    fn any(&self) -> bool {
        self.newton_iterations.is_some() || self.cg_tolerance.is_some() || self.cg_max_iterations.is_some()
    }

    /// The settings with the flags applied, checked (the error names the flag).
    fn settings(&self) -> anyhow::Result<ImplicitSettings> {
        let mut s = ImplicitSettings::default();
        s.newton_iterations = self.newton_iterations.unwrap_or(s.newton_iterations);
        s.cg_tolerance = self.cg_tolerance.unwrap_or(s.cg_tolerance);
        s.cg_max_iterations = self.cg_max_iterations.unwrap_or(s.cg_max_iterations);
        s.check().map_err(|e| match e {
            regcloth::Error::InvalidParameter { field, value, reason } => {
                regcloth::Error::InvalidParameter { field: format!("--{}", field.replace('_', "-")), value, reason }
            }
            e => e,
        })?;
        Ok(s)
    }

    /// The stepper of `args` with these solver settings: an implicit stepper (integrator or
    /// assembly) takes them; any other stepper refuses them, naming the flag.
    pub fn stepper(&self, args: &StepperArgs, system: &System, dt: f64) -> anyhow::Result<Box<dyn Stepper>> {
        let info = match args.model {
            Some(_) => args.assembly.info(),
            None => args.integrator.info(),
        };
        if info.takes_solver_settings() {
            let model = match &args.model {
                Some(spec) => Some(std::sync::Arc::from(load_model(spec, system, dt)?)),
                None => None,
            };
            return Ok(info.build_with_settings(model, self.settings()?)?);
        }
        anyhow::ensure!(
            !self.any(),
            "--newton-iterations, --cg-tolerance and --cg-max-iterations apply to an implicit stepper \
             (--integrator implicit-euler or --assembly implicit), not to {}",
            info.name
        );
        args.stepper(system, dt)
    }
}
