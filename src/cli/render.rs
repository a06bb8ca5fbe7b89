//! `regcloth render TRAJ.csv`: pictures, animations and meshes of a saved trajectory.

use crate::cli::export_args::ExportArgs;
use anyhow::Context;
use regcloth::export::mesh::{infer_topology, parse_topology};
use regcloth::{Topology, Trajectory};
use std::path::{Path, PathBuf};

/// Arguments of `regcloth render`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A trajectory CSV (`frame,particle,x,y,z`, as written by `simulate --out`).
    trajectory: PathBuf,
    /// A second trajectory to show beside the first (e.g. the learnt run beside the reference).
    #[arg(long, value_name = "OTHER.csv")]
    compare: Option<PathBuf>,
    #[command(flatten)]
    source: SourceArgs,
    #[command(flatten)]
    export: ExportArgs,
    /// Allow pictures larger than the --size limit.
    #[arg(long)]
    allow_large: bool,
}

/// How to read saved trajectories: shared by `render` and `view`.
#[derive(Debug, Clone, clap::Args)]
pub struct SourceArgs {
    /// Layout of the particles: grid:WxH, line or points (default: inferred from frame 0: a
    /// rope at rest is a line, a square count a square grid, else points).
    #[arg(long, value_name = "grid:WxH|line|points")]
    pub topology: Option<String>,
    /// Time between recorded frames, s (the CSV does not store it; default: unknown, frames
    /// play at --fps).
    #[arg(long, value_name = "SECONDS")]
    pub frame_dt: Option<f64>,
    /// Labels of the runs (default: the file names), comma-separated.
    #[arg(long, value_name = "A[,B]")]
    pub labels: Option<String>,
}

impl SourceArgs {
    /// Loads one or two trajectories with their labels.
    pub fn load(&self, paths: &[&Path]) -> anyhow::Result<Vec<(String, Trajectory)>> {
        if let Some(dt) = self.frame_dt {
            if !(dt.is_finite() && dt > 0.0) {
                anyhow::bail!("invalid --frame-dt = {dt}: must be a positive number of seconds");
            }
        }
        let labels: Vec<String> = match &self.labels {
            Some(l) => l.split(',').map(|s| s.trim().to_string()).collect(),
            None => {
                paths.iter().map(|p| p.file_stem().map_or("run".into(), |s| s.to_string_lossy().into_owned())).collect()
            }
        };
        if labels.len() != paths.len() {
            anyhow::bail!(
                "invalid --labels '{}': give {} comma-separated labels",
                self.labels.as_deref().unwrap_or(""),
                paths.len()
            );
        }
        let mut out: Vec<(String, Trajectory)> = Vec::new();
        for (path, label) in paths.iter().zip(labels) {
            let mut t = Trajectory::load_csv(path, Topology::Points)?;
            t.topology = match (&self.topology, out.first()) {
                (Some(text), _) => {
                    parse_topology(text, t.particles).with_context(|| format!("for {}", path.display()))?
                }
                (None, Some((_, first))) if first.particles == t.particles => first.topology,
                (None, _) => {
                    let topo = infer_topology(t.frame(0));
                    eprintln!("{}: topology {topo} (inferred; set --topology to override)", path.display());
                    topo
                }
            };
            t.frame_dt = self.frame_dt.unwrap_or(0.0);
            out.push((label, t));
        }
        Ok(out)
    }
}

/// Runs `regcloth render`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !args.export.any() {
        anyhow::bail!("nothing to do: give at least one of --png, --gif, --obj, --glb, --html");
    }
    args.export.check(None, 1 + usize::from(args.compare.is_some()), args.allow_large)?;
    let mut paths = vec![args.trajectory.as_path()];
    if let Some(c) = &args.compare {
        paths.push(c);
    }
    let runs = args.source.load(&paths)?;
    let longest = runs.iter().map(|(_, t)| t.frames()).max();
    args.export.check(longest, runs.len(), args.allow_large)?;
    let refs: Vec<(&str, &Trajectory)> = runs.iter().map(|(l, t)| (l.as_str(), t)).collect();
    args.export.write(&refs)
}
