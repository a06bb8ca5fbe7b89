//! `regcloth generate --out FILE`: training data from the 1D spring.
//!
//! One data set per stiffness. With one stiffness the data go to `FILE` itself; with several,
//! to one file per stiffness named `STEM_k{K}.EXT` beside it (e.g. `--out data.csv` with the
//! default stiffnesses writes `data_k100.csv`, `data_k250.csv`, ..., `data_k1000.csv`). Each
//! data file gets its settings sidecar `FILE.json` (e.g. `data_k100.csv.json`).
//!
//! All or nothing: the output paths are checked before the data are generated, and the files
//! are written by [`save_all`], which stages every data file and sidecar in a temporary file
//! and renames them into place only once all are written. When `generate` fails it leaves none
//! of the files it would have written (and existing files keep their contents).

use regcloth::learning::dataset::{check_targets, save_all, sidecar_path, DataFormat};
use regcloth::learning::{generate, GenerateSettings};
use std::path::{Path, PathBuf};

/// Arguments of `regcloth generate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Spring stiffness k, N/m: a comma-separated list or a repeated flag, one data set each
    /// [default: 100,250,500,750,1000, the paper's].
    #[arg(long, value_delimiter = ',', num_args = 1, allow_hyphen_values = true)]
    stiffness: Vec<f64>,
    /// Spring damping c, N·s/m [default: 1].
    #[arg(long, allow_negative_numbers = true)]
    damping: Option<f64>,
    /// Time step Δt, s [default: 0.01].
    #[arg(long, allow_negative_numbers = true)]
    dt: Option<f64>,
    /// Particle mass m, kg [default: 1].
    #[arg(long, allow_negative_numbers = true)]
    mass: Option<f64>,
    /// Spring rest length L, m [default: 1].
    #[arg(long, allow_negative_numbers = true)]
    rest_length: Option<f64>,
    /// Initial stretches d, m (negative compresses): a comma-separated list or a repeated flag,
    /// one trajectory each [default: -0.5,-0.3,-0.1,0.1,0.3,0.5].
    #[arg(long, value_delimiter = ',', num_args = 1, allow_hyphen_values = true)]
    stretch: Vec<f64>,
    /// Steps (samples) per trajectory [default: 500]. At most 10^8 samples in all
    /// (steps x stretches x stiffnesses).
    #[arg(long)]
    steps: Option<usize>,
    /// Standard deviation of Gaussian noise added to both targets Δe, Δv [default: 0].
    #[arg(long, allow_negative_numbers = true)]
    noise: Option<f64>,
    /// Seed of the noise generator [default: 0].
    #[arg(long)]
    seed: Option<u64>,
    /// Output file, `.csv` or `.npy` (the extension chooses the format). With several
    /// stiffnesses, one file per stiffness named `STEM_k{K}.EXT` beside it. Each data file gets
    /// a settings sidecar `FILE.json`.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

/// The data file of stiffness `k` when several are written: `STEM_k{k}.EXT` beside `out`.
pub fn per_stiffness_path(out: &Path, k: f64) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = out.extension().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    // A stiffness whose plain form is long (1e308 has 309 digits) is named in exponent form.
    let plain = format!("{k}");
    let k = if plain.len() > 12 { format!("{k:e}") } else { plain };
    out.with_file_name(format!("{stem}_k{k}.{ext}"))
}

/// Runs `regcloth generate`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let d = GenerateSettings::default();
    let settings = GenerateSettings {
        stiffness: if args.stiffness.is_empty() { d.stiffness } else { args.stiffness },
        damping: args.damping.unwrap_or(d.damping),
        dt: args.dt.unwrap_or(d.dt),
        mass: args.mass.unwrap_or(d.mass),
        rest_length: args.rest_length.unwrap_or(d.rest_length),
        stretches: if args.stretch.is_empty() { d.stretches } else { args.stretch },
        steps: args.steps.unwrap_or(d.steps),
        noise: args.noise.unwrap_or(d.noise),
        seed: args.seed.unwrap_or(d.seed),
    };
    DataFormat::from_path(&args.out)?;
    settings.check()?;
    let several = settings.stiffness.len() > 1;
    let paths: Vec<PathBuf> = settings
        .stiffness
        .iter()
        .map(|&k| if several { per_stiffness_path(&args.out, k) } else { args.out.clone() })
        .collect();
    // Refuse unwritable outputs (a folder in the way) before the computation.
    check_targets(&paths.iter().map(PathBuf::as_path).collect::<Vec<_>>())?;
    let datasets = generate(&settings)?;
    save_all(&datasets.iter().zip(&paths).map(|(d, p)| (d, p.as_path())).collect::<Vec<_>>())?;
    for (ds, path) in datasets.iter().zip(&paths) {
        out!(
            "k = {:<8} {} samples ({} trajectories x {} steps) -> {} (settings {})",
            ds.info.stiffness,
            ds.len(),
            ds.info.stretches.len(),
            ds.info.steps,
            path.display(),
            sidecar_path(path).display()
        );
    }
    Ok(())
}
