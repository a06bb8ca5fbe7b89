//! The flags that load and adjust a scene, shared by `simulate`, `compare` and `measure`.

use regcloth::scene::{self, SceneSpec};
use regcloth::System;

/// A scene and its overrides.
#[derive(Debug, Clone, clap::Args)]
pub struct SceneArgs {
    /// A built-in scene name (see `regcloth scenes`) or a TOML scene file.
    pub scene: String,
    /// Time step of one substep, s (default: the scene's).
    #[arg(long, allow_hyphen_values = true)]
    pub dt: Option<f64>,
    /// Substeps per frame (default: the scene's).
    #[arg(long)]
    pub substeps: Option<usize>,
    /// Override the stiffness of every spring, N/m.
    #[arg(long, allow_hyphen_values = true)]
    pub stiffness: Option<f64>,
    /// Override the damping of every spring, N·s/m.
    #[arg(long, allow_hyphen_values = true)]
    pub damping: Option<f64>,
}

impl SceneArgs {
    /// Loads the scene, applies the overrides and builds the system.
    pub fn load(&self) -> anyhow::Result<(SceneSpec, System)> {
        let mut spec = scene::load(&self.scene)?;
        if let Some(dt) = self.dt {
            spec.dt = dt;
        }
        if let Some(n) = self.substeps {
            spec.substeps = n;
        }
        // A scene file's error is named with the file (a built-in's name is in its fields).
        let named = |e: regcloth::Error| match std::path::Path::new(&self.scene).exists() {
            true => anyhow::Error::from(e).context(format!("scene {}", self.scene)),
            false => anyhow::Error::from(e),
        };
        spec.check_time().map_err(named)?;
        let mut system = spec.build().map_err(named)?;
        system.set_spring_parameters(self.stiffness, self.damping)?;
        Ok((spec, system))
    }
}
