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
    /// Lift the limits on a run's size (--frames, --substeps, the particle count, the memory of
    /// recorded frames, --size), which otherwise refuse a run that would take hours or
    /// gigabytes before it starts.
    #[arg(long)]
    pub allow_large: bool,
}

/// Most substeps per frame without `--allow-large`.
pub const SUBSTEPS_LIMIT: usize = 100_000;
/// Most frames of a run without `--allow-large` (runs that keep their frames in memory are
/// bounded sooner, by [`RECORDED_BYTES_LIMIT`]).
pub const FRAMES_LIMIT: usize = 1_000_000_000;
/// Most particles of a scene without `--allow-large` (a 2048 x 2048 cloth).
pub const PARTICLES_LIMIT: usize = 1 << 22;
/// Memory a built scene takes per particle, bytes, measured on the cloth scenes (particles,
/// springs, adjacency and a stepper's buffers); used to say what a refused scene would take.
const BYTES_PER_PARTICLE: f64 = 560.0;
/// Most memory of the frames a run records (for pictures, or for `compare`) without
/// `--allow-large`, bytes.
pub const RECORDED_BYTES_LIMIT: u64 = 2 << 30;

/// The particle count `spec` builds, from its generators and lists, without building it.
fn particles_of(spec: &SceneSpec) -> usize {
    let cloth = spec.cloth.as_ref().map_or(0, |c| c.width.saturating_mul(c.height));
    let rope = spec.rope.as_ref().map_or(0, |r| r.nodes);
    let spring = if spec.spring1d.is_some() { 2 } else { 0 };
    cloth.saturating_add(rope).saturating_add(spring).saturating_add(spec.particles.len())
}

/// `name` with control and bidirectional-format characters escaped (`\u{7}`), so that a scene
/// name cannot ring the terminal's bell, break a line or reverse the text after it.
pub fn printable(name: &str) -> String {
    let unsafe_char = |c: char| {
        c.is_control()
            || matches!(c, '\u{200e}' | '\u{200f}' | '\u{061c}' | '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}')
    };
    name.chars().map(|c| if unsafe_char(c) { c.escape_unicode().to_string() } else { c.to_string() }).collect()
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
        spec.name = printable(&spec.name);
        if !self.allow_large {
            if spec.substeps > SUBSTEPS_LIMIT {
                anyhow::bail!(
                    "invalid --substeps {}: more than {SUBSTEPS_LIMIT} steps per frame; add --allow-large to run it anyway",
                    spec.substeps
                );
            }
            let n = particles_of(&spec);
            if n > PARTICLES_LIMIT {
                anyhow::bail!(
                    "scene {} has {n} particles, more than {PARTICLES_LIMIT} (about {:.1} GB to build, \
                     {BYTES_PER_PARTICLE} bytes a particle); add --allow-large to build it anyway",
                    spec.name,
                    n as f64 * BYTES_PER_PARTICLE / 1e9
                );
            }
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

impl SceneArgs {
    /// Checks `frames` frames against [`FRAMES_LIMIT`], and, when `recorded` runs keep every
    /// frame of `particles` particles in memory, their size against [`RECORDED_BYTES_LIMIT`]
    /// (both lifted by `--allow-large`).
    pub fn check_frames(&self, frames: usize, particles: usize, recorded: usize) -> anyhow::Result<()> {
        if self.allow_large {
            return Ok(());
        }
        if frames > FRAMES_LIMIT {
            anyhow::bail!(
                "invalid --frames {frames}: more than {FRAMES_LIMIT} frames; add --allow-large to run it anyway"
            );
        }
        let bytes = (frames as u64 + 1) * particles as u64 * 24 * recorded as u64;
        if bytes > RECORDED_BYTES_LIMIT {
            anyhow::bail!(
                "invalid --frames {frames}: keeping every frame of {particles} particles ({recorded} run(s)) takes \
                 {:.1} GB, more than {} GB; record fewer frames or add --allow-large",
                bytes as f64 / 1e9,
                RECORDED_BYTES_LIMIT >> 30
            );
        }
        Ok(())
    }
}
