//! `regcloth reproduce`: every experiment of the paper in one report.

use crate::cli::progress::Progress;
use anyhow::Context;
use regcloth::experiments::reproduce::{self, Part, ReproduceConfig, Summary};
use std::path::{Path, PathBuf};

/// Arguments of `regcloth reproduce`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output folder for report.md, report.html, the CSV/JSON tables and the figures.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// TOML file overriding any of the defaults (see --dump-config).
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Print the default configuration as TOML and exit.
    #[arg(long)]
    dump_config: bool,
    /// Run only these parts: comma-separated table1, table2, figure2, table3, figure3, stability.
    #[arg(long, value_name = "LIST")]
    only: Option<String>,
    #[command(flatten)]
    pub threads: crate::cli::threads_arg::ThreadsArg,
}

/// Runs `regcloth reproduce`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.dump_config {
        crate::cli::out_text(&ReproduceConfig::default().to_toml())?;
        return Ok(());
    }
    let cfg = match &args.config {
        Some(path) => ReproduceConfig::load(path)?,
        None => ReproduceConfig::default(),
    };
    let parts = match &args.only {
        Some(list) => Part::parse_list(list)?,
        None => Part::ALL.to_vec(),
    };
    regcloth::io::check_output_dir(&args.out).map_err(|e| anyhow::Error::from(e).context("--out"))?;
    let summary = run_with_progress(&cfg, &parts, &args.out)?;
    print_summary(&args.out, &summary)
}

/// Runs the report with one progress bar per label of the library's progress callback.
fn run_with_progress(cfg: &ReproduceConfig, parts: &[Part], out: &Path) -> anyhow::Result<Summary> {
    let mut bar: Option<(String, Progress)> = None;
    let mut on_progress = |label: &str, done: u64, total: u64| {
        if bar.as_ref().is_none_or(|(l, _)| l != label) {
            if let Some((_, b)) = bar.take() {
                b.finish();
            }
            bar = Some((label.to_owned(), Progress::new(label, total)));
        }
        if let Some((_, b)) = bar.as_mut() {
            b.set(done);
        }
    };
    let summary = reproduce::run(cfg, parts, out, &mut on_progress)
        .with_context(|| format!("reproduce into {}", out.display()))?;
    if let Some((_, b)) = bar.take() {
        b.finish();
    }
    Ok(summary)
}

/// The section times on standard error, the report's two files on standard output.
fn print_summary(out: &Path, summary: &Summary) -> anyhow::Result<()> {
    for (name, secs) in &summary.sections {
        eprintln!("{name:>22}: {secs:6.2} s");
    }
    eprintln!("{:>22}: {:6.2} s", "total", summary.seconds);
    out!("{}", out.join("report.md").display());
    out!("{}", out.join("report.html").display());
    Ok(())
}
