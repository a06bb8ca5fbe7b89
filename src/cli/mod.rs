//! Command-line interface. Each subcommand lives in its own file with its `Args` and `run`.
//!
//! Exit codes: 0 success, 1 error, 2 invalid command line (clap), 3 the simulation diverged,
//! 128 + the signal for a `simulate` stopped by SIGINT or SIGTERM.

/// `println!` that returns an error instead of panicking when standard output cannot be
/// written (a full disk, a closed file): `out!("...")` in a function that returns
/// `anyhow::Result`.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*).map_err($crate::cli::stdout_error)?
    }};
}

mod bench;
mod compare;
pub mod export_args;
mod fit;
mod generate;
mod interrupt;
mod isa_arg;
mod measure;
mod progress;
mod render;
mod reproduce;
mod scene_args;
mod scenes;
mod simulate;
mod stepper_args;
mod threads_arg;
mod view;

use clap::{Parser, Subcommand};

/// Data-driven cloth simulation: a learnt next-state predictor in place of mass-spring forces.
#[derive(Debug, Parser)]
#[command(name = "regcloth", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run every experiment of the paper and write the report.
    Reproduce(reproduce::Args),
    /// List the built-in scenes, or print one as an editable TOML file.
    Scenes(scenes::Args),
    /// Run a scene with an integrator or a learnt model.
    Simulate(simulate::Args),
    /// Generate training data from the 1D spring.
    Generate(generate::Args),
    /// Fit a learnt spring to training data.
    Fit(fit::Args),
    /// Run the reference and a learnt model side by side and compare them.
    Compare(compare::Args),
    /// Measure the stiffness of a structure under a stepper.
    Measure(measure::Args),
    /// Render a saved trajectory CSV to PNG, GIF, OBJ or GLB.
    Render(render::Args),
    /// Write a self-contained HTML viewer of one or two trajectories.
    View(view::Args),
    /// Measure step speed.
    Bench(bench::Args),
}

/// Runs the parsed command.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Reproduce(a) => a.threads.install(|| reproduce::run(a)),
        Command::Scenes(a) => scenes::run(a),
        Command::Simulate(a) => a.threads.install(|| simulate::run(a)),
        Command::Generate(a) => generate::run(a),
        Command::Fit(a) => fit::run(a),
        Command::Compare(a) => a.threads.install(|| compare::run(a)),
        Command::Measure(a) => a.threads.install(|| measure::run(a)),
        Command::Render(a) => render::run(a),
        Command::View(a) => view::run(a),
        Command::Bench(a) => bench::run(a),
    }
}

/// The error and its causes on one line, `outer: inner: ...`, skipping a cause whose text
/// the message already holds (library errors such as `path: io error` print their source).
pub fn error_message(err: &anyhow::Error) -> String {
    let mut msg = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if msg.is_empty() {
            msg = text;
        } else if !msg.contains(&text) {
            msg.push_str(": ");
            msg.push_str(&text);
        }
    }
    msg
}

/// Maps an error to the process exit code.
pub fn exit_code(err: &anyhow::Error) -> u8 {
    if let Some(i) = err.downcast_ref::<interrupt::Interrupted>() {
        return i.exit_code();
    }
    match err.downcast_ref::<regcloth::Error>() {
        Some(regcloth::Error::Diverged(_)) => 3,
        _ => 1,
    }
}

/// Writes `text` to standard output as it is (no newline added).
pub fn out_text(text: &str) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut stdout = std::io::stdout().lock();
    stdout.write_all(text.as_bytes()).and_then(|()| stdout.flush()).map_err(stdout_error)
}

/// The error of a failed write to standard output.
pub fn stdout_error(err: std::io::Error) -> anyhow::Error {
    anyhow::anyhow!("writing to standard output: {err}")
}
