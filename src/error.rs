//! The one error type of the library.
//!
//! Every variant that comes from a user's input names the field (or file) and the value, so
//! that the CLI can print it as is.

use std::path::PathBuf;

/// Why a run stopped: the first non-finite value or the first bound that was exceeded.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    /// Number of steps that completed before the failing one (the failing step is `step + 1`).
    pub step: u64,
    /// Index of the offending particle.
    pub particle: usize,
    /// What went wrong.
    pub reason: DivergenceReason,
}

/// The kind of divergence found by the guard.
#[derive(Debug, Clone, PartialEq)]
pub enum DivergenceReason {
    /// A position or velocity became NaN or infinite.
    NonFinite,
    /// A spring attached to the particle is stretched beyond the guard's ratio.
    Stretch { spring: usize, ratio: f64, limit: f64 },
    /// The particle's speed exceeds the guard's bound.
    Speed { speed: f64, limit: f64 },
    /// The total energy rose more than the guard's bound above its value at the start of the
    /// run; the particle is the one with the largest kinetic energy.
    Energy { gain: f64, limit: f64 },
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let step = self.step + 1;
        let p = self.particle;
        match &self.reason {
            DivergenceReason::NonFinite => {
                write!(f, "step {step}: particle {p} has a non-finite position or velocity")
            }
            DivergenceReason::Stretch { spring, ratio, limit } => write!(
                f,
                "step {step}: spring {spring} at particle {p} is stretched to {ratio:.3e} times its rest length (limit {limit})"
            ),
            DivergenceReason::Speed { speed, limit } => write!(
                f,
                "step {step}: particle {p} moves at {speed:.3e} m/s (limit {limit})"
            ),
            DivergenceReason::Energy { gain, limit } => write!(
                f,
                "step {step}: the total energy rose by {gain:.3e} J since the start (limit {limit}); particle {p} has the largest kinetic energy"
            ),
        }
    }
}

/// Errors of the regcloth library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter has an invalid value. `field` is the dotted path a user would write.
    #[error("invalid {field} = {value}: {reason}")]
    InvalidParameter { field: String, value: String, reason: String },

    /// A file could not be read or written.
    #[error("{path}: {error}")]
    Io { path: PathBuf, error: std::io::Error },

    /// A scene or configuration file is not valid TOML or has unknown or missing keys.
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },

    /// The name is neither a built-in scene nor an existing file.
    #[error("unknown scene '{0}': not a built-in scene (see `regcloth scenes`) and no such file")]
    UnknownScene(String),

    /// The simulation produced NaN/inf or left the guard's bounds.
    #[error("simulation diverged at {0}")]
    Diverged(Divergence),

    /// A model file or model is invalid.
    #[error("invalid model: {0}")]
    Model(String),

    /// A data set is invalid.
    #[error("invalid dataset: {0}")]
    Dataset(String),

    /// Fitting failed (rank deficiency, too few samples...).
    #[error("fit failed: {0}")]
    Fit(String),

    /// An exporter (renderer, encoder) failed for a reason that is not an input error.
    #[error("export failed: {0}")]
    Export(String),

    /// A stiffness measurement did not reach a steady state.
    #[error("did not settle within {steps} steps (last change {change:.3e}, tolerance {tolerance:.1e})")]
    NotSettled { steps: u64, change: f64, tolerance: f64 },
}

/// Short-hand result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An [`Error::InvalidParameter`] built from displayable parts.
    pub fn invalid(field: impl Into<String>, value: impl std::fmt::Display, reason: impl Into<String>) -> Self {
        Error::InvalidParameter {
            field: field.into(),
            value: readable_number(value.to_string()),
            reason: reason.into(),
        }
    }

    /// An [`Error::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), error: source }
    }
}

/// A number for a message: Rust's shortest form, in exponent form where that form is long
/// (`1e308`, not 309 digits).
pub(crate) fn readable_f64(x: f64) -> String {
    let a = x.abs();
    if x.is_finite() && a != 0.0 && !(1e-5..1e16).contains(&a) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// `value` as it is, but a long decimal number (an `f64` such as 1e300 or 1e-300, which
/// `Display` writes digit by digit) as [`readable_f64`] writes it.
fn readable_number(value: String) -> String {
    let digits = value.trim_start_matches('-').bytes().filter(u8::is_ascii_digit).count();
    let decimal = value.bytes().all(|b| b.is_ascii_digit() || b == b'.' || b == b'-');
    match value.parse::<f64>() {
        Ok(x) if decimal && digits > 24 => readable_f64(x),
        _ => value,
    }
}

/// Checks that `value` is a positive finite number; the error names `field` and the value.
pub fn check_positive(field: &str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(field, value, "must be a positive finite number"))
    }
}

/// Checks that `value` is a non-negative finite number; the error names `field` and the value.
pub fn check_non_negative(field: &str, value: f64) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(field, value, "must be a non-negative finite number"))
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn long_numbers_are_shown_in_exponent_form() {
        let shown = |v: f64| super::Error::invalid("dt", v, "why").to_string();
        assert_eq!(shown(1e300), "invalid dt = 1e300: why");
        assert_eq!(shown(-1e-300), "invalid dt = -1e-300: why");
        assert_eq!(shown(0.001), "invalid dt = 0.001: why");
        assert_eq!(shown(-2.5), "invalid dt = -2.5: why");
        assert_eq!(super::Error::invalid("n", u64::MAX, "why").to_string(), "invalid n = 18446744073709551615: why");
        assert_eq!(super::Error::invalid("s", "'1x2'", "why").to_string(), "invalid s = '1x2': why");
    }
}
