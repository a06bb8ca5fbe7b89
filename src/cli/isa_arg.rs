//! `--isa auto|plain|avx2|avx512`: the widest instruction set the kernels may use.

use regcloth::stepper::{isa, Isa};

/// The `--isa` flag.
#[derive(Debug, Clone, clap::Args)]
pub struct IsaArg {
    /// Widest instruction set the kernels may use: `auto` (all the CPU has), `plain`, `avx2`
    /// or `avx512`; a set the CPU lacks is refused. Every set gives the same bits.
    #[arg(long, value_name = "ISA", default_value = "auto", value_parser = ["auto", "plain", "avx2", "avx512"])]
    isa: String,
}

impl IsaArg {
    /// Sets the process's limit ([`isa::limit`]) before any stepper is prepared.
    pub fn apply(&self) -> anyhow::Result<()> {
        let level = match isa::FLAG_NAMES.iter().position(|&n| n == self.isa) {
            Some(0) => Some(Isa::Plain),
            Some(1) => Some(Isa::Avx2),
            Some(_) => Some(Isa::Avx512),
            None => None, // auto
        };
        isa::limit(level)?;
        Ok(())
    }
}
