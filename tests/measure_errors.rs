//! `regcloth measure` and `compare` failures end to end: a diverged measurement is an error
//! (exit 3) that names the step and the particle, never a NaN stiffness; a failed Newton
//! settle says what failed; errors name the command-line flag and the run that failed.
#![cfg(feature = "cli")]

use std::process::{Command, Output};

fn regcloth(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_regcloth")).args(args).output().expect("run regcloth")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Checks that no line of standard output holds a NaN (JSON writes NaN as `null`).
fn assert_no_nan(out: &Output) {
    let stdout = String::from_utf8_lossy(&out.stdout);
    for line in stdout.lines() {
        assert!(!line.contains("NaN") && !line.contains("null"), "stdout line {line:?} in\n{stdout}");
    }
}

/// Checks a divergence: exit 3, the message `simulation diverged at step N: ... particle P`,
/// no NaN on standard output.
fn assert_diverged(out: &Output) -> String {
    let err = stderr(out);
    assert_eq!(out.status.code(), Some(3), "stderr: {err}\nstdout: {}", String::from_utf8_lossy(&out.stdout));
    assert!(err.contains("simulation diverged at step ") && err.contains("particle "), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_no_nan(out);
    err
}

#[test]
fn measure_of_a_diverging_run_exits_3_naming_the_step_settle_run() {
    let out = regcloth(&["measure", "paper-cloth-5", "--stiffness", "1e6", "--settle", "run"]);
    let err = assert_diverged(&out);
    assert!(err.contains("paper-cloth-5 with msm-semi-implicit at F = 5 N"), "{err}");
}

#[test]
fn measure_of_a_diverging_run_exits_3_naming_the_step_settle_newton() {
    for json in [false, true] {
        let mut args = vec!["measure", "paper-cloth-5", "--stiffness", "1e6"];
        if json {
            args.push("--json");
        }
        let out = regcloth(&args);
        let err = assert_diverged(&out);
        // Newton finds the static equilibrium at each force; the run from it diverges at one.
        assert!(err.contains("paper-cloth-5 with msm-semi-implicit at F = "), "{err}");
    }
}

/// A model file fitted to the 1D spring, with `coefficients[1][1]` (the Δv row's stretch
/// coefficient) set to 1e308: every step with a stretched spring overflows.
fn overflowing_model(dir: &tempfile::TempDir) -> String {
    let data = dir.path().join("k100.csv");
    let model = dir.path().join("k100.json");
    let (data, model) = (data.to_str().unwrap(), model.to_str().unwrap());
    assert!(regcloth(&["generate", "--stiffness", "100", "--steps", "50", "--out", data]).status.success());
    assert!(regcloth(&["fit", data, "--out", model]).status.success());
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(model).unwrap()).unwrap();
    v["coefficients"][1][1] = serde_json::json!(1e308);
    std::fs::write(model, serde_json::to_string(&v).unwrap()).unwrap();
    model.to_owned()
}

#[test]
fn measure_with_an_overflowing_model_exits_3_settle_run() {
    let dir = tempfile::tempdir().unwrap();
    let model = overflowing_model(&dir);
    let out = regcloth(&["measure", "spring1d", "--model", &model, "--settle", "run"]);
    let err = assert_diverged(&out);
    assert!(err.contains("simulation diverged at step 1: particle 1"), "{err}");
}

#[test]
fn failed_newton_settle_says_what_failed_and_names_the_alternative() {
    let out = regcloth(&["measure", "paper-cloth-5", "--stiffness", "0"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(!err.contains("within 0 steps"), "{err}");
    assert!(err.contains("paper-cloth-5 with msm-semi-implicit at F = 5 N"), "{err}");
    assert!(err.contains("Newton's method found no steady state") && err.contains("singular"), "{err}");
    assert!(err.contains("use --settle run"), "{err}");
    assert_no_nan(&out);
}

#[test]
fn too_large_for_newton_names_the_flag() {
    let out = regcloth(&["measure", "paper-cloth-25", "--forces", "5"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(!err.contains("settle = "), "{err}");
    assert!(err.contains("paper-cloth-25 with msm-semi-implicit: --settle newton:"), "{err}");
    assert!(err.contains("600 free particles") && err.contains("use --settle run"), "{err}");
    assert!(out.stdout.is_empty());
}

#[test]
fn compare_names_the_run_that_diverged() {
    // The command of the review: it is the reference that diverges (it steps first).
    let out =
        regcloth(&["compare", "paper-cloth-5", "--model", "exact", "--assembly", "averaged", "--stiffness", "15000"]);
    let err = assert_diverged(&out);
    assert!(
        err.contains("reference run (paper-cloth-5 with msm-semi-implicit): simulation diverged at step 7: "),
        "{err}"
    );

    let dir = tempfile::tempdir().unwrap();
    let model = overflowing_model(&dir);
    let out = regcloth(&["compare", "paper-cloth-5", "--model", &model, "--assembly", "averaged"]);
    let err = assert_diverged(&out);
    assert!(err.contains("learnt run (paper-cloth-5 with learnt-averaged): simulation diverged at step 1: "), "{err}");
}
