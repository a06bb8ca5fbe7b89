//! `regcloth bench`: the JSON lines carry the documented fields; bad flags are clear errors.
//! No timing is asserted.
#![cfg(feature = "cli")]

use std::process::Command;

fn bench(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_regcloth")).arg("bench").args(args).output().expect("runs")
}

/// Two samples of the reference and the superposed step on warp-cloth-32, on `threads`.
fn quick_warp_cloth_32(threads: &str, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["--quick", "--scenes", "warp-cloth-32", "--methods", "msm-semi-implicit,learnt-superposed"];
    args.extend(["--threads", threads, "--samples", "2", "--min-sample-ms", "0"]);
    args.extend_from_slice(extra);
    bench(&args)
}

#[test]
fn json_has_one_object_per_case_with_the_documented_fields() {
    let out = quick_warp_cloth_32("1,2", &["--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 4);
    for v in &lines {
        for key in [
            "scene",
            "method",
            "threads",
            "ms_per_step",
            "ms_per_frame",
            "spring_updates_per_s",
            "median_ms_per_step",
            "min_ms_per_step",
            "samples",
        ] {
            assert!(v.get(key).is_some(), "missing {key} in {v}");
        }
        assert_eq!(v["scene"], "warp-cloth-32");
        assert_eq!(v["strategy"], "stencil", "a grid cloth runs as a stencil: {v}");
        assert_eq!(v["samples"], 2);
        assert_eq!(v["guarded"], false);
        let (step, frame) = (v["ms_per_step"].as_f64().unwrap(), v["ms_per_frame"].as_f64().unwrap());
        assert!(step > 0.0 && (frame / step - 16.0).abs() < 1e-9);
    }
    let methods: Vec<&str> = lines.iter().map(|v| v["method"].as_str().unwrap()).collect();
    assert_eq!(methods, ["msm-semi-implicit", "msm-semi-implicit", "learnt-superposed", "learnt-superposed"]);
}

/// `--guarded` times steps with the divergence guard's check, and says so.
#[test]
fn guarded_cases_say_so() {
    let out = quick_warp_cloth_32("2", &["--json", "--guarded"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        assert_eq!(v["guarded"], true, "{v}");
        assert_eq!(v["finite"], true, "{v}");
    }
    assert_eq!(text.lines().count(), 2);
    let table = String::from_utf8(quick_warp_cloth_32("1", &["--guarded"]).stdout).unwrap();
    assert!(table.lines().nth(1).is_some_and(|l| l.starts_with("guarded: every step's state is checked")), "{table}");
}

/// `--stages` adds the stage table (and `stage_ms_per_step` in JSON).
#[test]
fn stages_show_where_the_step_goes() {
    let out = quick_warp_cloth_32("1", &["--stages"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let table = text.split("stages:").nth(1).unwrap_or_else(|| panic!("no stage table:\n{text}"));
    for name in ["load", "springs", "gather", "update", "check", "wait", "msm-semi-implicit", "learnt-superposed"] {
        assert!(table.contains(name), "{name} missing:\n{table}");
    }
    // The learnt step's excess over the reference, stage by stage: one row, six fractions (the
    // five stages and the barrier's wait) that add up to its total.
    let excess = text.split("over the reference:").nth(1).unwrap_or_else(|| panic!("no excess table:\n{text}"));
    let rows: Vec<&str> = excess.lines().filter(|l| l.starts_with("warp-cloth-32")).collect();
    assert_eq!(rows.len(), 1, "{excess}");
    let fields: Vec<&str> = rows[0].split_whitespace().collect();
    assert_eq!(fields[1], "learnt-superposed");
    let x: Vec<f64> = fields[3..].iter().map(|f| f.parse().unwrap_or_else(|_| panic!("{f} in {}", rows[0]))).collect();
    assert_eq!(x.len(), 7);
    assert!(
        (x[..6].iter().sum::<f64>() - x[6]).abs() <= 0.004,
        "stages add up to the total (each printed to 0.001): {x:?}"
    );
    let out = quick_warp_cloth_32("1", &["--stages", "--json"]);
    let text = String::from_utf8(out.stdout).unwrap();
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let st = &v["stage_ms_per_step"];
        for key in ["load", "springs", "gather", "update", "check", "wait"] {
            assert!(st[key].as_f64().is_some_and(|ms| ms >= 0.0), "{key} in {v}");
        }
    }
}

/// On two threads `--stages` also lists each block's stages, one row per block and thread
/// (`block_stage_ms_per_step` in JSON); on one thread, one block, no such table.
#[test]
fn stages_of_two_threads_show_each_block() {
    let out = quick_warp_cloth_32("2", &["--stages"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let table = text.split("per block:").nth(1).unwrap_or_else(|| panic!("no per-block table:\n{text}"));
    let table = table.split("\n\n").next().unwrap_or_default();
    let rows: Vec<Vec<&str>> =
        table.lines().filter(|l| l.starts_with("warp-cloth-32")).map(|l| l.split_whitespace().collect()).collect();
    assert_eq!(rows.len(), 4, "two methods, two blocks each:\n{table}");
    assert_eq!(rows.iter().map(|r| r[3]).collect::<Vec<_>>(), ["0", "1", "0", "1"], "{table}");
    let out = quick_warp_cloth_32("2", &["--stages", "--json"]);
    for line in String::from_utf8(out.stdout).unwrap().lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let blocks = v["block_stage_ms_per_step"].as_array().unwrap_or_else(|| panic!("no blocks in {v}"));
        assert_eq!(blocks.len(), 2, "{v}");
        assert!(blocks.iter().all(|b| b["wait"].as_f64().is_some_and(|ms| ms >= 0.0)), "{v}");
    }
    let one = String::from_utf8(quick_warp_cloth_32("1", &["--stages"]).stdout).unwrap();
    assert!(!one.contains("per block:"), "{one}");
}

#[test]
fn bad_flags_name_the_value() {
    let out = bench(&["--quick", "--threads", "0"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--threads = 0"));
    let out = bench(&["--quick", "--methods", "msm-warp"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("msm-warp"));
    let out = bench(&["--quick", "--rounds", "0"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("rounds"), "{}", String::from_utf8_lossy(&out.stderr));
    let out = bench(&["--scenes", "no-such-scene"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no-such-scene"));
}

/// A scene that cannot be built fails before the table starts: the error names the field and
/// its value, and nothing is timed or printed on stdout.
#[test]
fn a_bad_scene_fails_before_the_table() {
    let out = bench(&["--quick", "--scenes", "warp-cloth-32,cloth-0x5"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("cloth.width = 0"), "{stderr}");
    assert!(out.stdout.is_empty(), "{}", String::from_utf8_lossy(&out.stdout));
}

/// The table's `vs msm` column: each method's step over the reference step of the same scene
/// and thread count in the same run (1.00x for the reference itself), on medians and on minima.
#[test]
fn the_table_gives_each_method_its_ratio_to_the_reference() {
    let out = quick_warp_cloth_32("1", &[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines().skip(1);
    assert!(lines.next().unwrap().trim_end().ends_with("vs msm  min vs"), "{text}");
    let ratios = |line: &str| -> Vec<f64> {
        let fields: Vec<&str> = line.split_whitespace().collect();
        fields[fields.len() - 2..].iter().map(|f| f.trim_end_matches('x').parse::<f64>().unwrap()).collect()
    };
    let (reference, learnt) = (lines.next().unwrap(), lines.next().unwrap());
    assert!(reference.contains("msm-semi-implicit") && ratios(reference) == [1.0, 1.0], "{text}");
    assert!(learnt.contains("learnt-superposed") && ratios(learnt).iter().all(|&r| r > 0.0), "{text}");
    // `min vs` is the ratio of the two fastest samples, as the table prints them: to the
    // rounding of the printed minima (±0.00005 each) and of the ratio (±0.005).
    let min = |line: &str| line.split_whitespace().nth(7).unwrap().parse::<f64>().unwrap();
    let (lo, hi) = (min(learnt), min(reference));
    let expected = lo / hi;
    let tolerance = 0.005 + expected * (0.00005 / lo + 0.00005 / hi) + 1e-9;
    assert!((ratios(learnt)[1] - expected).abs() <= tolerance, "{text}");
}

/// `--rounds N`: every case runs N times, round after round, and its line gathers the samples
/// of all its rounds.
#[test]
fn rounds_gather_the_samples_of_every_round() {
    let out = quick_warp_cloth_32("1,2", &["--json", "--rounds", "3"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 4, "one object per case, not per round:\n{text}");
    for v in &lines {
        assert_eq!((v["rounds"].as_u64(), v["samples"].as_u64()), (Some(3), Some(6)), "{v}");
        assert_eq!(v["sample_ms_per_step"].as_array().map(Vec::len), Some(6), "{v}");
        assert_eq!(v["round_ms_per_step"].as_array().map(Vec::len), Some(3), "one median a round: {v}");
    }
    let table = quick_warp_cloth_32("1", &["--rounds", "2"]);
    assert!(table.status.success());
    let text = String::from_utf8(table.stdout).unwrap();
    assert_eq!(text.lines().count(), 4, "the machine, a header and one row per case:\n{text}");
}

/// `--bandwidth` measures the bounds first: the memory copy, the divider and the caches.
#[test]
fn bandwidth_prints_the_bounds_before_the_cases() {
    let out = quick_warp_cloth_32("1", &["--json", "--bandwidth"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let bounds: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    assert!(bounds["memory_copy_bytes_per_s"].as_f64().is_some_and(|b| b > 0.0), "{bounds}");
    assert!(bounds["sqrt_div_ns_per_spring"].as_f64().is_some_and(|ns| ns > 0.0), "{bounds}");
    let caches = bounds["cache"].as_array().unwrap_or_else(|| panic!("no cache bandwidths: {bounds}"));
    let sizes: Vec<u64> = caches.iter().map(|c| c["buffer_bytes"].as_u64().unwrap()).collect();
    assert_eq!(sizes, [16 << 10, 64 << 10, 128 << 10, 256 << 10]);
    for c in caches {
        for key in ["read_bytes_per_s", "write_bytes_per_s"] {
            assert!(c[key].as_f64().is_some_and(|b| b > 0.0 && b.is_finite()), "{key} in {c}");
        }
    }
    assert_eq!(text.lines().count(), 3, "the bounds, then one object per case:\n{text}");
    assert!(bounds["at_once"].is_null(), "one thread asked for, no bounds at once: {bounds}");
    assert!(bounds["machine"]["logical_cpus"].as_u64().is_some_and(|n| n >= 1), "{bounds}");
    let table = String::from_utf8(quick_warp_cloth_32("1", &["--bandwidth"]).stdout).unwrap();
    assert!(table.lines().nth(3).is_some_and(|l| l.starts_with("cache bandwidth (read / write")), "{table}");
    assert!(table.lines().nth(4).is_some_and(|l| l.starts_with("scene ")), "{table}");
}

/// With several threads asked for, `--bandwidth` also measures the bounds on the most of them
/// at once: what the machine gives the other threads.
#[test]
fn bandwidth_on_several_threads_also_measures_them_at_once() {
    let out = quick_warp_cloth_32("1,2", &["--json", "--bandwidth"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let bounds: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    assert_eq!(bounds["threads"], 1, "{bounds}");
    let at_once = &bounds["at_once"];
    assert_eq!(at_once["threads"], 2, "{bounds}");
    assert!(at_once["sqrt_div_ns_per_spring"].as_f64().is_some_and(|ns| ns > 0.0 && ns.is_finite()), "{bounds}");
    assert!(at_once["memory_copy_bytes_per_s"].as_f64().is_some_and(|b| b > 0.0 && b.is_finite()), "{bounds}");
    assert_eq!(at_once["cache"].as_array().map(Vec::len), Some(4), "{bounds}");
    let table = String::from_utf8(quick_warp_cloth_32("1,2", &["--bandwidth"]).stdout).unwrap();
    assert!(table.lines().nth(4).is_some_and(|l| l.starts_with("on 2 threads at once")), "{table}");
}

/// The machine the cases ran on: the table's first line, and a `machine` object in every JSON
/// object of a case (its CPU, logical CPUs, the kernels the steppers run, regcloth's version).
#[test]
fn the_machine_is_named_in_the_table_and_in_every_case() {
    let out = quick_warp_cloth_32("1", &["--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let m = &v["machine"];
        assert!(m["cpu"].as_str().is_some_and(|cpu| !cpu.is_empty()), "{v}");
        assert!(m["logical_cpus"].as_u64().is_some_and(|n| n >= 1), "{v}");
        assert!(["avx512f", "avx2", "plain"].contains(&m["kernels"].as_str().unwrap_or("")), "{v}");
        assert_eq!(m["version"], env!("CARGO_PKG_VERSION"), "{v}");
        assert_eq!(v["scene"], "warp-cloth-32", "the case's own fields come first, unchanged: {v}");
    }
    let table = String::from_utf8(quick_warp_cloth_32("1", &[]).stdout).unwrap();
    let first = table.lines().next().unwrap_or_default();
    assert!(first.starts_with("machine: ") && first.contains("logical CPUs") && first.contains("kernels"), "{table}");
    assert!(first.ends_with(&format!("regcloth {}", env!("CARGO_PKG_VERSION"))), "{table}");
}
