//! The flags that choose a stepper: `--integrator`, or `--model` with `--assembly`.

use anyhow::Context;
use regcloth::learning::{LinearFit, LinearSpring, TrainingFrame};
use regcloth::stepper::{Assembly, Integrator, Stepper};
use regcloth::System;
use std::path::PathBuf;

/// Stepper selection, shared by `simulate`, `compare` and `measure`.
#[derive(Debug, Clone, clap::Args)]
pub struct StepperArgs {
    /// Physics integrator (ignored when --model is given).
    #[arg(long, default_value = "semi-implicit-euler")]
    pub integrator: Integrator,
    /// A learnt spring: a model file from `regcloth fit`, or `exact` for the exact
    /// semi-implicit Euler map of the scene's springs (what a fit of clean data recovers).
    #[arg(long, value_name = "MODEL.json|exact")]
    pub model: Option<String>,
    /// How the learnt spring is assembled into the structure.
    #[arg(long, default_value = "superposed", requires = "model")]
    pub assembly: Assembly,
}

/// A learnt spring from `--model`: a file, or `exact` for `system`'s springs at step `dt`.
pub fn load_model(spec: &str, system: &System, dt: f64) -> anyhow::Result<LinearSpring> {
    if spec == "exact" {
        let sp = &system.springs;
        anyhow::ensure!(!sp.is_empty(), "--model exact needs a scene with springs");
        let (k, c) = (sp.stiffness[0], sp.damping[0]);
        anyhow::ensure!(
            sp.stiffness.iter().all(|&x| x == k) && sp.damping.iter().all(|&x| x == c),
            "--model exact needs springs that all share one stiffness and damping (use --stiffness/--damping)"
        );
        return Ok(LinearSpring::analytic(k, c, TrainingFrame { dt, mass: 1.0, rest_length: 1.0 }));
    }
    let path = PathBuf::from(spec);
    let fit = LinearFit::load(&path).with_context(|| format!("loading --model {spec}"))?;
    Ok(fit.into())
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
