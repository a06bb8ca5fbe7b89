//! `--threads N`: the worker threads of a command that steps simulations.

use anyhow::Context;

/// The `--threads` flag.
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct ThreadsArg {
    /// Worker threads (default: every core, or RAYON_NUM_THREADS). The results are the same bits
    /// for any number
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    threads: Option<u16>,
}

impl ThreadsArg {
    /// Runs `command` on a pool of the requested threads (on rayon's global pool without the
    /// flag).
    pub fn install(self, command: impl FnOnce() -> anyhow::Result<()> + Send) -> anyhow::Result<()> {
        let Some(threads) = self.threads else { return command() };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.into())
            .build()
            .with_context(|| format!("threads: cannot start {threads} threads"))?;
        pool.install(command)
    }
}
