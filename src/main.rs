//! The `regcloth` command: a thin layer over the library.

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    restore_default_sigpipe();
    let args = cli::Cli::parse();
    // What is still buffered on stdout is flushed here, where a failure is an error, not at exit.
    match cli::run(args).and_then(|()| std::io::Write::flush(&mut std::io::stdout()).map_err(cli::stdout_error)) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", cli::error_message(&err));
            std::process::ExitCode::from(cli::exit_code(&err))
        }
    }
}

/// Rust ignores SIGPIPE, so `regcloth ... | head` would panic on a closed pipe; a command-line
/// tool should instead end quietly, as the default signal action does.
fn restore_default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called first thing in main, before any thread exists; resets one signal action.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
