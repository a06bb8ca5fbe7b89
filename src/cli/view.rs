//! `regcloth view TRAJ.csv [OTHER.csv] --out FILE.html`: a self-contained browser viewer.

use crate::cli::render::SourceArgs;
use regcloth::export::viewer::{write_html, ViewerSettings};
use regcloth::Trajectory;
use std::path::PathBuf;

/// Arguments of `regcloth view`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A trajectory CSV (`frame,particle,x,y,z`).
    trajectory: PathBuf,
    /// A second trajectory, shown side by side (colouring by the difference).
    other: Option<PathBuf>,
    /// The HTML file to write.
    #[arg(long, value_name = "FILE.html")]
    out: PathBuf,
    /// Playback (and sampling) rate, frames per second (0 < FPS <= 100).
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Most frames to embed (sampled evenly beyond it).
    #[arg(long, default_value_t = 300)]
    max_frames: usize,
    /// Page title (default: the labels).
    #[arg(long)]
    title: Option<String>,
    #[command(flatten)]
    source: SourceArgs,
}

/// Runs `regcloth view`.
pub fn run(args: Args) -> anyhow::Result<()> {
    crate::cli::export_args::check_fps(args.fps)?;
    regcloth::io::check_output(&args.out).map_err(|e| anyhow::Error::from(e).context("--out"))?;
    let mut paths = vec![args.trajectory.as_path()];
    if let Some(o) = &args.other {
        paths.push(o);
    }
    let runs = args.source.load(&paths)?;
    let refs: Vec<(&str, &Trajectory)> = runs.iter().map(|(l, t)| (l.as_str(), t)).collect();
    let title = args.title.unwrap_or_else(|| refs.iter().map(|(l, _)| *l).collect::<Vec<_>>().join(" | "));
    let settings = ViewerSettings { title, fps: args.fps, max_frames: args.max_frames };
    if settings.max_frames == 0 {
        anyhow::bail!("invalid --max-frames 0: must be at least 1");
    }
    write_html(&args.out, &settings, &refs)?;
    out!("html             {}", args.out.display());
    Ok(())
}
