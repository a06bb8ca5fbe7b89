//! `regcloth generate` and `regcloth fit` refuse bad input with a clear error (exit 1), never a
//! panic or an abort, and `generate` leaves no partial output.
#![cfg(feature = "cli")]

use std::path::Path;
use std::process::Command;

/// Runs the binary in `dir`: (exit code, stdout, stderr).
fn regcloth(dir: &Path, args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_regcloth")).current_dir(dir).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// Asserts a clean error: exit code 1, no panic, and `needles` in stderr.
fn assert_error(what: &str, (rc, _, err): &(i32, String, String), needles: &[&str]) {
    assert_eq!(*rc, 1, "{what}: exit code {rc}, stderr: {err}");
    assert!(!err.contains("panicked") && !err.contains("memory allocation"), "{what}: {err}");
    for n in needles {
        assert!(err.contains(n), "{what}: stderr lacks {n:?}: {err}");
    }
}

/// The small, fast campaign of one stiffness that the tests start from.
const SMALL: [&str; 6] = ["--stiffness", "100", "--stretch", "0.2,-0.3", "--steps", "40"];

fn generate_small(dir: &Path, out: &str) {
    let mut args = vec!["generate"];
    args.extend(SMALL);
    args.extend(["--out", out]);
    let (rc, _, err) = regcloth(dir, &args);
    assert_eq!(rc, 0, "{err}");
}

/// The sorted names in `dir`.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

/// Defect 1: a huge finite value in the data panicked nalgebra's SVD.
#[test]
fn fit_refuses_values_that_would_overflow() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    generate_small(d, "data.csv");
    let text = std::fs::read_to_string(d.join("data.csv")).unwrap();
    for value in ["1e308", "1e200"] {
        // line 5 = sample 3 (the header is line 1)
        let patched: Vec<String> = text
            .lines()
            .enumerate()
            .map(|(n, l)| if n == 4 { format!("1,{value},3,4") } else { l.to_string() })
            .collect();
        std::fs::write(d.join("data.csv"), patched.join("\n") + "\n").unwrap();
        for extra in [&[][..], &["--solver", "svd"], &["--no-scale"], &["--no-scale", "--solver", "svd"]] {
            let mut args = vec!["fit", "data.csv", "--out", "m.json"];
            args.extend(extra);
            let out = regcloth(d, &args);
            let what = format!("{value} {extra:?}");
            assert_error(&what, &out, &["data.csv", "sample 3", "column v", &format!("v = {value}"), "out of range"]);
            assert!(!d.join("m.json").exists(), "{what}");
        }
    }
    // the .npy reader gives the same data set, and the same check
    generate_small(d, "data.npy");
    let mut bytes = std::fs::read(d.join("data.npy")).unwrap();
    let start = 10 + u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let at = start + 2 * 32 + 24; // sample 2, column dv
    bytes[at..at + 8].copy_from_slice(&1e300_f64.to_le_bytes());
    std::fs::write(d.join("data.npy"), bytes).unwrap();
    let out = regcloth(d, &["fit", "data.npy", "--solver", "svd"]);
    assert_error("npy", &out, &["data.npy", "sample 2", "column dv", "dv = 1e300", "out of range"]);
}

/// Defect 2: a huge `--steps` panicked (capacity overflow) or aborted (allocation failure).
#[test]
fn generate_limits_the_number_of_samples() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = regcloth(d, &["generate", "--steps", "18446744073709551615", "--out", "d.csv"]);
    assert_error("u64::MAX steps", &out, &["invalid steps = 18446744073709551615", "10^8"]);
    let out = regcloth(d, &["generate", "--steps", "1000000000", "--out", "big.csv"]);
    assert_error("1e9 steps", &out, &["invalid steps = 1000000000", "30000000000 samples", "10^8"]);
    let out = regcloth(d, &["generate", "--stiffness", "100", "--steps", "20000000", "--out", "one.csv"]);
    assert_error("one stiffness", &out, &["invalid steps = 20000000", "120000000 samples", "10^8"]);
    assert!(names(d).is_empty(), "{:?}", names(d));
}

/// Defect 3: an overflowing stretch was blamed on the stiffness.
#[test]
fn an_overflowing_stretch_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = regcloth(d, &["generate", "--stretch", "0.1,1e308", "--out", "d.csv"]);
    assert_error("1e308", &out, &["invalid stretches[1] = 1e308"]);
    assert!(!out.2.contains("invalid stiffness"), "{}", out.2);
    assert!(names(d).is_empty(), "{:?}", names(d));
}

/// Defect 4: a failed `generate` left data files without sidecars.
#[test]
fn a_failed_generate_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir(d.join("side.csv.json")).unwrap();
    let mut args = vec!["generate"];
    args.extend(SMALL);
    args.extend(["--out", "side.csv"]);
    assert_error("sidecar is a folder", &regcloth(d, &args), &["side.csv.json"]);
    assert_eq!(names(d), ["side.csv.json"]);

    // several stiffnesses: the second one's sidecar is in the way; the first one's old data
    // file keeps its contents
    std::fs::create_dir(d.join("m_k250.npy.json")).unwrap();
    std::fs::write(d.join("m_k100.npy"), "old").unwrap();
    let args = ["generate", "--stiffness", "100,250", "--steps", "40", "--out", "m.npy"];
    assert_error("second sidecar is a folder", &regcloth(d, &args), &["m_k250.npy.json"]);
    assert_eq!(names(d), ["m_k100.npy", "m_k250.npy.json", "side.csv.json"]);
    assert_eq!(std::fs::read_to_string(d.join("m_k100.npy")).unwrap(), "old");

    // and where nothing is in the way, every file is written
    std::fs::remove_dir(d.join("m_k250.npy.json")).unwrap();
    assert_eq!(regcloth(d, &args).0, 0);
    let want = ["m_k100.npy", "m_k100.npy.json", "m_k250.npy", "m_k250.npy.json", "side.csv.json"];
    assert_eq!(names(d), want);
    assert_eq!(regcloth(d, &["fit", "m_k250.npy"]).0, 0);
}

/// Defect 5: garbled (`training.invalid dt`) and doubled (`invalid dataset: ...: invalid
/// dataset:`) messages for a bad data set.
#[test]
fn bad_data_set_messages_name_the_file_and_field_once() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    generate_small(d, "data.csv");
    let side = d.join("data.csv.json");
    let json = std::fs::read_to_string(&side).unwrap();
    assert!(json.contains("\"dt\": 0.01"), "{json}");
    std::fs::write(&side, json.replace("\"dt\": 0.01", "\"dt\": -1")).unwrap();
    let out = regcloth(d, &["fit", "data.csv"]);
    assert_error("dt = -1", &out, &["data.csv.json: invalid training.dt = -1: must be"]);
    assert!(!out.2.contains("training.invalid"), "{}", out.2);

    generate_small(d, "nan.csv");
    let text = std::fs::read_to_string(d.join("nan.csv")).unwrap();
    let patched: Vec<String> =
        text.lines().enumerate().map(|(n, l)| if n == 3 { "0.1,NaN,0,0".to_string() } else { l.to_string() }).collect();
    std::fs::write(d.join("nan.csv"), patched.join("\n") + "\n").unwrap();
    let out = regcloth(d, &["fit", "nan.csv"]);
    assert_error("NaN", &out, &["nan.csv: sample 2", "column v", "not finite"]);
    assert_eq!(out.2.matches("invalid dataset").count(), 1, "{}", out.2);
}
