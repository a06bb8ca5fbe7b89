//! `regcloth fit DATA --out model.json`: least-squares fit of a linear learnt spring.
//!
//! Reads a data file written by `regcloth generate` (CSV or NPY, with its `DATA.json`
//! settings sidecar), fits `[Δe, Δv] = β [1, e, v]` by OLS, prints for each output the
//! coefficients beside the analytic semi-implicit Euler ones, R², the RMS residual, the
//! condition number and the learnt stiffness and damping, and writes the model file.

use regcloth::learning::{Dataset, Fit, LinearFit, OlsSettings, Solver};
use std::path::PathBuf;

/// Arguments of `regcloth fit`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Training data: a `.csv` or `.npy` file from `regcloth generate`, with its `.json` sidecar.
    data: PathBuf,
    /// Write the model file (JSON) here.
    #[arg(long, value_name = "MODEL.json")]
    out: Option<PathBuf>,
    /// Least-squares solver: qr or svd.
    #[arg(long, default_value = "qr")]
    solver: Solver,
    /// Do not centre and scale the columns before factorising.
    #[arg(long)]
    no_scale: bool,
    /// Reject data whose design matrix has σ_min/σ_max below this.
    #[arg(long, default_value = "1e-10", allow_negative_numbers = true)]
    rcond: f64,
}

/// Runs `regcloth fit`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let settings = OlsSettings { solver: args.solver, scale_columns: !args.no_scale, rcond: args.rcond };
    settings.check()?;
    let data = Dataset::load(&args.data)?;
    let fit = settings.fit(&data)?;
    print_report(&args.data.display().to_string(), &fit)?;
    if let Some(out) = &args.out {
        fit.save(out)?;
        out!("model            {}", out.display());
    }
    Ok(())
}

fn print_report(source: &str, fit: &LinearFit) -> anyhow::Result<()> {
    let t = &fit.training;
    let m = &fit.metrics;
    let analytic = fit.analytic();
    out!("data             {source} ({} samples)", m.samples);
    out!(
        "training         k = {} N/m, c = {} N·s/m, dt = {} s, m = {} kg, noise = {}",
        t.stiffness,
        t.damping,
        t.dt,
        t.mass,
        t.noise
    );
    out!(
        "solver           {} (condition number {:.4e}; {:.4e} after column scaling)",
        m.solver.name(),
        m.condition_number,
        m.scaled_condition_number
    );
    for (row, (name, unit, om)) in [("de", "m", &m.de), ("dv", "m/s", &m.dv)].into_iter().enumerate() {
        out!();
        out!("output {name:<4}      {:>24} {:>24} {:>12}", "fitted", "analytic", "difference");
        for (col, term) in ["intercept", "e", "v"].into_iter().enumerate() {
            let (f, a) = (fit.spring.coefficients[row][col], analytic.coefficients[row][col]);
            out!("  {term:<14} {f:>24.16e} {a:>24.16e} {:>12.3e}", f - a);
        }
        out!("  R² = {:.12}   RMS = {:.4e} {unit}   max |residual| = {:.4e} {unit}", om.r2, om.rms, om.max_abs);
    }
    out!();
    let rel =
        |x: f64, r: f64| if r != 0.0 { format!("{:+.3e} %", (x - r) / r * 100.0) } else { format!("{:+.3e}", x - r) };
    out!(
        "learnt k         {:.9} N/m    (reference {}, {})",
        m.learnt_stiffness,
        t.stiffness,
        rel(m.learnt_stiffness, t.stiffness)
    );
    out!(
        "learnt c         {:.9} N·s/m  (reference {}, {})",
        m.learnt_damping,
        t.damping,
        rel(m.learnt_damping, t.damping)
    );
    Ok(())
}
