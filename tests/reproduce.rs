//! `regcloth reproduce` on the small configuration: files and columns, and the paper's effects.

use regcloth::experiments::reproduce::{self, Part, ReproduceConfig};
use std::collections::HashMap;
use std::path::Path;
use std::sync::OnceLock;

/// Runs the small configuration once for all tests; returns the output folder.
fn output() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let mut labels = Vec::new();
        let mut progress = |label: &str, done: u64, total: u64| {
            assert!(done <= total, "{label}: {done} > {total}");
            if !labels.iter().any(|l: &String| l == label) {
                labels.push(label.to_owned());
            }
        };
        let summary = reproduce::run(&ReproduceConfig::small(), &Part::ALL, dir.path(), &mut progress).unwrap();
        assert!(summary.seconds > 0.0);
        assert!(labels.len() >= 5, "progress labels {labels:?}");
        dir
    })
    .path()
}

/// Rows of a CSV as maps column → cell, after checking the exact header.
fn read_csv(name: &str, header: &[&str]) -> Vec<HashMap<String, String>> {
    let text = std::fs::read_to_string(output().join(name)).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(head, header, "{name} columns");
    let rows: Vec<HashMap<String, String>> =
        lines.map(|l| head.iter().map(|h| h.to_string()).zip(l.split(',').map(str::to_owned)).collect()).collect();
    assert!(!rows.is_empty(), "{name} has no rows");
    rows
}

fn f(row: &HashMap<String, String>, col: &str) -> f64 {
    row[col].parse().unwrap_or_else(|_| panic!("{col} = {:?}", row[col]))
}

const T1: [&str; 5] = ["k", "method", "k_measured_mean", "k_measured_std", "paper_k_learnt"];
const T2: [&str; 6] = ["nodes", "k", "method", "k_measured_mean", "k_measured_std", "paper_k_learnt"];
const T3: [&str; 7] = ["k", "k_msm", "method", "k_learnt", "ratio", "paper_k_msm", "paper_k_learnt"];
const ST: [&str; 5] = ["method", "k", "dt", "stable", "steps_completed"];
const F3: [&str; 6] = ["k", "method", "sag", "rmse_to_reference", "max_distance_to_reference", "diverged_at_step"];

#[test]
fn files_exist_with_the_exact_columns() {
    read_csv("table1.csv", &T1);
    read_csv("table2.csv", &T2);
    read_csv("table3.csv", &T3);
    read_csv("stability.csv", &ST);
    read_csv("figure3.csv", &F3);
    for name in
        ["table1.json", "table2.json", "table3.json", "stability.json", "figure3.json", "report.md", "report.html"]
    {
        assert!(output().join(name).is_file(), "{name} missing");
    }
    for stem in ["table1", "table1_search", "figure2", "figure3", "figure3_large", "stability"] {
        for ext in ["png", "svg"] {
            let p = output().join(format!("{stem}.{ext}"));
            assert!(std::fs::metadata(&p).map(|m| m.len() > 1000).unwrap_or(false), "{} missing or empty", p.display());
        }
    }
    for name in ["figure3_render_k100.png", "figure3_large_render.png"] {
        assert!(output().join(name).is_file(), "{name} missing");
    }
    let html = std::fs::read_to_string(output().join("report.html")).unwrap();
    assert!(html.contains("data:image/png;base64,"), "images must be embedded");
    assert!(!html.contains("src=\"figure") && !html.contains("<link"), "the page must be self-contained");
    let md = std::fs::read_to_string(output().join("report.md")).unwrap();
    for needle in ["Table 1", "Table 2", "Table 3", "Figure 3", "Stability", "Total run time", "0.06 %"] {
        assert!(md.contains(needle), "report.md lacks {needle:?}");
    }
}

#[test]
fn table1_msm_equals_k_superposed_equals_k_averaged_above_and_growing() {
    let rows = read_csv("table1.csv", &T1);
    let mut prev_excess = 0.0;
    let mut averaged = 0;
    for r in &rows {
        let (k, mean) = (f(r, "k"), f(r, "k_measured_mean"));
        match r["method"].as_str() {
            "msm" | "superposed" => assert!((mean / k - 1.0).abs() < 1e-6, "{} k={k}: {mean}", r["method"]),
            "averaged" => {
                let excess = mean / k - 1.0;
                assert!(excess > 0.0 && excess > prev_excess, "averaged k={k}: excess {excess} after {prev_excess}");
                prev_excess = excess;
                averaged += 1;
            }
            m => panic!("unknown method {m}"),
        }
    }
    assert_eq!(averaged, ReproduceConfig::small().stiffness.len());
}

#[test]
fn figure3_superposed_hangs_like_the_reference_and_averaged_sags_lower() {
    let rows = read_csv("figure3.csv", &F3);
    let of = |k: &str, method: &str| {
        rows.iter()
            .find(|r| r["k"] == k && r["method"] == method)
            .unwrap_or_else(|| panic!("no {method} row at k = {k}"))
    };
    let ks: Vec<&String> = rows.iter().filter(|r| r["method"] == "msm").map(|r| &r["k"]).collect();
    assert_eq!(ks.len(), ReproduceConfig::small().figure3.stiffness.len());
    for k in ks {
        let (msm, avg, sup) = (of(k, "msm"), of(k, "averaged"), of(k, "superposed"));
        assert_eq!(f(msm, "rmse_to_reference"), 0.0, "k = {k}");
        assert!(f(sup, "max_distance_to_reference") < 1e-9, "k = {k}: superposed {:?}", sup);
        assert!(f(avg, "sag") > 1.5 * f(msm, "sag"), "k = {k}: averaged sag {} against {}", avg["sag"], msm["sag"]);
        assert!(msm["diverged_at_step"].is_empty() && sup["diverged_at_step"].is_empty(), "k = {k}");
    }
    let json: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(output().join("figure3.json")).unwrap()).unwrap();
    assert_eq!(json.len(), rows.len());
}

#[test]
fn table2_superposed_equals_k() {
    let rows = read_csv("table2.csv", &T2);
    let sup: Vec<_> = rows.iter().filter(|r| r["method"] == "superposed").collect();
    assert_eq!(sup.len(), 2 * 3);
    for r in sup {
        let (k, mean) = (f(r, "k"), f(r, "k_measured_mean"));
        assert!((mean / k - 1.0).abs() < 1e-6, "nodes {} k={k}: {mean}", r["nodes"]);
    }
}

#[test]
fn table3_superposed_matches_reference_and_averaged_is_several_times_softer() {
    let rows = read_csv("table3.csv", &T3);
    for r in &rows {
        let ratio = f(r, "ratio");
        match r["method"].as_str() {
            "superposed" => assert!((ratio - 1.0).abs() < 1e-3, "k={}: superposed/msm = {ratio}", r["k"]),
            "averaged" => {
                assert!(ratio < 1.0 / 3.0, "k={}: averaged/msm = {ratio}, expected several times softer", r["k"])
            }
            m => panic!("unknown method {m}"),
        }
    }
}

#[test]
fn calibrated_cloth_reaches_its_target_within_2_percent() {
    let rows = read_csv("calibration.csv", &["k_train", "k_cloth_averaged", "target"]);
    let checks: Vec<_> = rows.iter().filter(|r| !r["target"].is_empty()).collect();
    assert_eq!(checks.len(), ReproduceConfig::small().stiffness.len());
    for r in checks {
        let err = f(r, "k_cloth_averaged") / f(r, "target") - 1.0;
        assert!(err.abs() < 0.02, "k_train {}: error {:.3} %", r["k_train"], 100.0 * err);
    }
}

#[test]
fn stability_rows_cover_the_grid_and_superposed_matches_semi_implicit() {
    let rows = read_csv("stability.csv", &ST);
    let small = ReproduceConfig::small();
    let steppers = regcloth::stepper::registry::chosen().count();
    assert_eq!(rows.len(), steppers * small.stability.k_count * small.stability.dts.len());
    // Backward Euler, with the scene's springs or the learnt spring's force, is stable in
    // every cell.
    for r in rows.iter().filter(|r| r["method"].ends_with("implicit") && r["method"] != "msm-semi-implicit") {
        assert_eq!(r["stable"], "true", "{} k={} dt={}", r["method"], r["k"], r["dt"]);
    }
    assert!(rows.iter().any(|r| r["method"] == "learnt-implicit"));
    let key = |r: &HashMap<String, String>| (r["k"].clone(), r["dt"].clone());
    for r in rows.iter().filter(|r| r["method"] == "learnt-superposed") {
        let sie = rows.iter().find(|q| q["method"] == "msm-semi-implicit" && key(q) == key(r)).unwrap();
        assert_eq!(r["stable"], sie["stable"], "k={} dt={}", r["k"], r["dt"]);
    }
    // The stiffest, coarsest cell diverges for the reference.
    assert!(rows.iter().any(|r| r["stable"] == "false"));
    assert!(rows.iter().any(|r| r["stable"] == "true"));
}

#[test]
fn only_and_config_errors_name_the_field() {
    let e = Part::parse_list("table1,bogus").unwrap_err().to_string();
    assert!(e.contains("bogus") && e.contains("only"), "{e}");
    assert_eq!(Part::parse_list("table3, table1").unwrap(), vec![Part::Table3, Part::Table1]);
    let e = ReproduceConfig::from_toml("[search]\ngrid = 1", Path::new("c.toml")).unwrap_err().to_string();
    assert!(e.contains("search.grid"), "{e}");
    let e = ReproduceConfig::from_toml("[cloth]\nscene = \"spring1d\"", Path::new("c.toml")).unwrap_err().to_string();
    assert!(e.contains("cloth.scene"), "{e}");
    // Sizes that would not fit in memory are refused by the check, before any part runs.
    for (toml, field) in [
        ("rope_nodes = [100000000]", "rope_nodes[0] = 100000000"),
        ("[figure3]\nlarge_scene = \"cloth-20000x20000\"", "figure3.large_scene = cloth-20000x20000"),
        ("train_steps = 1000000000000", "train_steps = 1000000000000"),
    ] {
        let e = ReproduceConfig::from_toml(toml, Path::new("c.toml")).and_then(|c| c.check()).unwrap_err().to_string();
        assert!(e.contains(field), "{toml}: {e}");
    }
}

#[test]
fn only_runs_a_subset() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = ReproduceConfig { stiffness: vec![250.0], forces: vec![20.0], ..ReproduceConfig::small() };
    reproduce::run(&cfg, &[Part::Table3], dir.path(), &mut |_, _, _| {}).unwrap();
    assert!(dir.path().join("table3.csv").is_file());
    assert!(!dir.path().join("table1.csv").exists());
    assert!(dir.path().join("report.html").is_file());
}

/// The implicit part: both implicit steppers measure the exact stiffness on one spring and the
/// rope and the semi-implicit cloth's on the cloth; semi-implicit Euler keeps the undamped
/// cloth's energy where it is stable, backward Euler loses more of it at larger steps.
#[test]
fn implicit_statics_are_exact_and_its_damping_grows_with_the_step() {
    let header = ["scene", "k", "k_semi_implicit", "k_implicit", "k_learnt_implicit"];
    for r in read_csv("implicit_statics.csv", &header) {
        let want = if r["scene"] == "paper-cloth-5" { f(&r, "k_semi_implicit") } else { f(&r, "k") };
        for col in ["k_implicit", "k_learnt_implicit"] {
            assert!((f(&r, col) / want - 1.0).abs() < 1e-9, "{}: {col} {} against {want}", r["scene"], f(&r, col));
        }
    }
    let rows = read_csv("implicit_damping.csv", &["dt", "energy_lost_semi_implicit", "energy_lost_implicit"]);
    let mut last = 0.0;
    for r in &rows {
        let implicit = f(r, "energy_lost_implicit");
        assert!(implicit > last && implicit < 1.0, "dt {}: {implicit} after {last}", r["dt"]);
        last = implicit;
        if r["energy_lost_semi_implicit"] != "diverged" {
            assert!(f(r, "energy_lost_semi_implicit").abs() < 0.05, "dt {}", r["dt"]);
        }
    }
    assert_ne!(rows[0]["energy_lost_semi_implicit"], "diverged", "the smallest step is stable");
}

/// A run's files are all written or none: a target that cannot be replaced (a folder named like
/// an output) fails the run after every part has run, and `out` keeps exactly what it had, with
/// no staging folder left; a successful run leaves no staging folder either.
#[test]
fn a_failed_run_leaves_its_folder_as_it_was() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir_all(out.join("table1.png")).unwrap();
    std::fs::write(out.join("keep.txt"), "mine").unwrap();
    let cfg = ReproduceConfig { stiffness: vec![250.0], forces: vec![20.0], ..ReproduceConfig::small() };
    let e = reproduce::run(&cfg, &[Part::Table1], &out, &mut |_, _, _| {}).unwrap_err().to_string();
    assert!(e.contains("table1.png"), "{e}");
    let mut left: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    left.sort();
    assert_eq!(left, ["keep.txt", "table1.png"]);
    let fresh = dir.path().join("fresh");
    reproduce::run(&cfg, &[Part::Table1], &fresh, &mut |_, _, _| {}).unwrap();
    let names: Vec<String> =
        std::fs::read_dir(&fresh).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    assert!(names.iter().all(|n| !n.starts_with('.')) && names.contains(&"report.md".to_owned()), "{names:?}");
}
