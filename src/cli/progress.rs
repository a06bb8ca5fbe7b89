//! Progress reporting: a bar on a terminal, plain lines otherwise.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;

/// A progress reporter for `total` units of work labelled `label`.
pub struct Progress {
    bar: Option<ProgressBar>,
    label: String,
    total: u64,
    last_line: u64,
}

impl Progress {
    /// A bar on a terminal stderr; plain lines at each 25 % otherwise.
    pub fn new(label: &str, total: u64) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template("{prefix:>12} [{bar:30}] {pos}/{len} {elapsed_precise} eta {eta}")
                    .expect("static template")
                    .progress_chars("=> "),
            );
            b.set_prefix(label.to_owned());
            b
        });
        Progress { bar, label: label.to_owned(), total, last_line: 0 }
    }

    /// Sets the position.
    pub fn set(&mut self, pos: u64) {
        match &self.bar {
            Some(b) => b.set_position(pos),
            None => {
                let quarter = (pos * 4).checked_div(self.total).unwrap_or(4);
                if quarter > self.last_line {
                    self.last_line = quarter;
                    eprintln!("{}: {pos}/{}", self.label, self.total);
                }
            }
        }
    }

    /// Ends the bar.
    pub fn finish(self) {
        if let Some(b) = self.bar {
            b.finish_and_clear();
        }
    }
}
