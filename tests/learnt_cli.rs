//! `regcloth compare`, `measure` and `simulate --model` end to end.
#![cfg(feature = "cli")]

use std::process::Command;

fn regcloth(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_regcloth")).args(args).output().expect("run regcloth")
}

#[test]
fn compare_exact_superposed_reports_round_off_differences() {
    let out = regcloth(&["compare", "paper-cloth-5", "--model", "exact", "--assembly", "superposed", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["reference"], "msm-semi-implicit");
    assert_eq!(v["candidate"], "learnt-superposed");
    let steps: Vec<u64> = v["rollout_rmse"].as_array().unwrap().iter().map(|p| p[0].as_u64().unwrap()).collect();
    assert_eq!(steps, [1, 10, 100, 1000]);
    assert!(v["max_deviation"].as_f64().unwrap() < 1e-9);
}

#[test]
fn measure_averaged_spring1d_prints_the_fixed_point_stiffness() {
    let out = regcloth(&[
        "measure",
        "spring1d",
        "--stiffness",
        "1000",
        "--damping",
        "0",
        "--model",
        "exact",
        "--assembly",
        "averaged",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let dt = v["dt"].as_f64().unwrap();
    let expected = 1000.0 / (1.0 - 1000.0 * dt * dt / 2.0);
    assert!((v["mean"].as_f64().unwrap() - expected).abs() < 1e-6 * expected, "{v}");
}

#[test]
fn simulate_with_missing_model_file_names_it() {
    let out = regcloth(&["simulate", "rope-5", "--model", "no/such/model.json", "--frames", "1"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no/such/model.json"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn measure_rejects_a_bad_force() {
    let out = regcloth(&["measure", "rope-5", "--forces", "5,-1"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("forces[1]") && err.contains("-1"), "{err}");
}

#[test]
fn a_model_trained_on_other_springs_is_named_on_stderr_and_still_runs() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).to_str().unwrap().to_owned();
    for k in ["100", "250"] {
        let data = path(&format!("k{k}.csv"));
        assert!(regcloth(&["generate", "--stiffness", k, "--steps", "50", "--out", &data]).status.success());
        assert!(regcloth(&["fit", &data, "--out", &path(&format!("k{k}.json"))]).status.success());
    }
    let run = |model: &str| regcloth(&["simulate", "paper-cloth-5", "--model", model, "--frames", "2"]);
    let other = run(&path("k250.json"));
    assert!(other.status.success(), "{}", String::from_utf8_lossy(&other.stderr));
    let err = String::from_utf8_lossy(&other.stderr);
    assert!(
        err.contains("note: the learnt spring") && err.contains("k = 250 N/m") && err.contains("(k = 100 N/m"),
        "{err}"
    );
    let same = run(&path("k100.json"));
    assert!(same.status.success());
    assert!(!String::from_utf8_lossy(&same.stderr).contains("note:"), "no note when the springs match");
}
