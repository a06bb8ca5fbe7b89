//! The learning pipeline: data from the spring1d reference, OLS, files, errors, CLI.
#![cfg(feature = "cli")]

use regcloth::learning::dataset::{read_samples, sidecar_path, write_csv};
use regcloth::learning::{
    check_dt, generate, generate_one, npy, train_linear, Dataset, Fit, GenerateSettings, LinearFit, LinearSpring,
    OlsSettings, Solver, SpringModel,
};
use regcloth::Error;
use std::path::Path;
use std::process::Command;

fn small(k: f64) -> GenerateSettings {
    GenerateSettings { stretches: vec![-0.4, -0.15, 0.2, 0.45], steps: 200, ..GenerateSettings::for_stiffness(k) }
}

fn fit_one(s: &GenerateSettings) -> LinearFit {
    OlsSettings::default().fit(&generate(s).unwrap()[0]).unwrap()
}

/// |a − b| relative to |b|, or to `scale` where b is zero.
fn rel_err(a: f64, b: f64, scale: f64) -> f64 {
    (a - b).abs() / if b != 0.0 { b.abs() } else { scale }
}

#[test]
fn clean_data_gives_the_analytic_coefficients() {
    let mut worst = 0.0_f64;
    for k in [100.0, 250.0, 500.0, 750.0, 1000.0] {
        for dt in [0.01, 0.005, 0.002] {
            for c in [0.0, 0.5, 5.0] {
                let s = GenerateSettings { damping: c, dt, ..small(k) };
                let fit = fit_one(&s);
                let analytic = LinearSpring::analytic(k, c, fit.spring.frame);
                for (row, arow) in fit.spring.coefficients.iter().zip(analytic.coefficients) {
                    let scale = arow.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
                    for (x, a) in row.iter().zip(arow) {
                        let r = rel_err(*x, a, scale);
                        worst = worst.max(r);
                        assert!(r < 1e-9, "k={k} dt={dt} c={c}: {x} vs analytic {a} (rel {r:e})");
                    }
                }
                assert!(rel_err(fit.metrics.learnt_stiffness, k, 1.0) < 1e-9, "k={k} dt={dt} c={c}");
                assert!(rel_err(fit.metrics.learnt_damping, c, 1.0) < 1e-9, "k={k} dt={dt} c={c}");
                assert!(fit.metrics.de.r2 > 1.0 - 1e-12 && fit.metrics.dv.r2 > 1.0 - 1e-12);
                assert!(fit.metrics.condition_number.is_finite() && fit.metrics.condition_number >= 1.0);
            }
        }
    }
    eprintln!("worst relative coefficient error on clean data: {worst:e}");
}

/// Root-mean-square over seeds of the error of β_{Δv,e} and β_{Δe,v}, with `n` stretches.
fn noisy_error(n: usize, seeds: std::ops::Range<u64>) -> [f64; 2] {
    let stretches: Vec<f64> = (0..n).map(|i| -0.5 + (i as f64 + 0.5) / n as f64).collect();
    let count = seeds.end - seeds.start;
    let mut sq = [0.0; 2];
    for seed in seeds {
        let s = GenerateSettings { stretches: stretches.clone(), steps: 100, noise: 1e-3, seed, ..small(250.0) };
        let fit = fit_one(&s);
        let a = fit.analytic().coefficients;
        let c = fit.spring.coefficients;
        sq[0] += (c[1][1] - a[1][1]).powi(2);
        sq[1] += (c[0][2] - a[0][2]).powi(2);
    }
    sq.map(|x| (x / count as f64).sqrt())
}

#[test]
fn noisy_error_shrinks_as_one_over_sqrt_n() {
    let few = noisy_error(4, 0..96);
    let many = noisy_error(64, 1000..1096);
    for (name, (f, m)) in ["dv/e", "de/v"].iter().zip(few.iter().zip(many)) {
        let ratio = f / m;
        eprintln!("{name}: rms error {f:.3e} (N = 400) vs {m:.3e} (N = 6400): ratio {ratio:.2} (1/sqrt(N) predicts 4)");
        assert!(*f > 0.0 && m > 0.0);
        assert!((2.9..=5.5).contains(&ratio), "{name}: ratio {ratio}, expected about 4");
    }
}

#[test]
fn qr_and_svd_agree() {
    for noise in [0.0, 1e-3] {
        let ds = &generate(&GenerateSettings { noise, seed: 7, ..small(500.0) }).unwrap()[0];
        let fits: Vec<LinearFit> = [(Solver::Qr, true), (Solver::Svd, true), (Solver::Qr, false), (Solver::Svd, false)]
            .iter()
            .map(|&(solver, scale_columns)| {
                OlsSettings { solver, scale_columns, ..Default::default() }.fit(ds).unwrap()
            })
            .collect();
        for f in &fits[1..] {
            for (r, (a, b)) in fits[0].spring.coefficients.iter().zip(f.spring.coefficients).enumerate() {
                let scale = a.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
                for (x, y) in a.iter().zip(b) {
                    assert!(
                        (x - y).abs() <= 1e-11 * scale,
                        "noise {noise} row {r}: {x} vs {y} ({:?})",
                        f.metrics.solver
                    );
                }
            }
        }
        assert_eq!(fits[0].metrics.condition_number, fits[2].metrics.condition_number);
        assert!(fits[0].metrics.scaled_condition_number < fits[0].metrics.condition_number);
    }
}

fn bits(rows: &[[f64; 4]]) -> Vec<[u64; 4]> {
    rows.iter().map(|r| r.map(f64::to_bits)).collect()
}

fn awkward_rows() -> Vec<[f64; 4]> {
    vec![
        [0.1, -0.0, 1.0 / 3.0, 5e-324],
        [f64::MAX, f64::MIN_POSITIVE, -1e-300, 123_456_789.123_456_79],
        [std::f64::consts::PI, -2.5e17, 1e21, 0.30000000000000004],
    ]
}

#[test]
fn csv_and_npy_round_trip_bit_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let ds = generate(&GenerateSettings { noise: 1e-4, seed: 3, ..small(750.0) }).unwrap().remove(0);
    for name in ["d.csv", "d.npy"] {
        let path = dir.path().join(name);
        ds.save(&path).unwrap();
        assert!(sidecar_path(&path).exists());
        let back = Dataset::load(&path).unwrap();
        assert_eq!(back.info, ds.info);
        assert_eq!(bits(&back.samples), bits(&ds.samples), "{name}");
    }
    let rows = awkward_rows();
    let csv = dir.path().join("awkward.csv");
    write_csv(&csv, &rows).unwrap();
    assert_eq!(bits(&read_samples(&csv).unwrap()), bits(&rows));
    let np = dir.path().join("awkward.npy");
    npy::write(&np, &rows).unwrap();
    assert_eq!(std::fs::read(&np).unwrap(), npy::to_bytes(&rows));
    assert_eq!(bits(&read_samples(&np).unwrap()), bits(&rows));
    // numpy layout: 64-byte aligned v1.0 header, then little-endian C-order data
    let bytes = std::fs::read(&np).unwrap();
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
    let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    assert_eq!((10 + hlen) % 64, 0);
    assert_eq!(bytes.len(), 10 + hlen + rows.len() * 32);
    assert_eq!(&bytes[10 + hlen + 8..10 + hlen + 16], &(-0.0_f64).to_le_bytes());
}

#[test]
fn model_file_round_trips_bit_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let fit = fit_one(&GenerateSettings { noise: 1e-3, seed: 11, ..small(100.0) });
    let path = dir.path().join("m.json");
    fit.save(&path).unwrap();
    let back = LinearFit::load(&path).unwrap();
    assert_eq!(back, fit);
    for (a, b) in back.spring.coefficients.iter().flatten().zip(fit.spring.coefficients.iter().flatten()) {
        assert_eq!(a.to_bits(), b.to_bits());
    }
    assert_eq!(back.to_json().unwrap(), std::fs::read_to_string(&path).unwrap());
    assert_eq!(back.predict(0.1, -0.3), fit.predict(0.1, -0.3));
    let spring: LinearSpring = back.into();
    assert_eq!(spring.frame().dt, 0.01);
}

/// The first JSON block of a Markdown file.
fn first_json_block(markdown: &str) -> &str {
    let start = markdown.find("```json\n").expect("a JSON block") + "```json\n".len();
    &markdown[start..start + markdown[start..].find("```").expect("the block's end")]
}

#[test]
fn the_documented_model_file_is_what_generate_and_fit_write() {
    // docs/model-format.md shows the file of `generate --stiffness 100` then `fit`,
    // which are the default settings at k = 100 and the default OLS fit.
    let fit = OlsSettings::default().fit(&generate(&GenerateSettings::for_stiffness(100.0)).unwrap()[0]).unwrap();
    let doc = "docs/model-format.md";
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(doc)).unwrap();
    let documented = LinearFit::from_json(first_json_block(&text), doc).unwrap();
    assert_eq!(documented, fit, "{doc}'s model file is not what `fit` writes");
}

#[test]
fn train_linear_learns_the_paper_stiffnesses() {
    let settings = GenerateSettings::default();
    let fits = train_linear(&settings).unwrap();
    assert_eq!(fits.len(), 5);
    for (fit, k) in fits.iter().zip(&settings.stiffness) {
        assert_eq!(fit.training.stiffness, *k);
        assert!(rel_err(fit.spring.stiffness(), *k, 1.0) < 1e-9);
        assert!(rel_err(fit.spring.damping(), settings.damping, 1.0) < 1e-9);
        assert_eq!(fit.metrics.samples, settings.stretches.len() * settings.steps);
    }
}

#[test]
fn generation_is_deterministic_and_noise_uses_the_seed() {
    let s = GenerateSettings { noise: 1e-3, seed: 5, ..small(100.0) };
    let a = generate(&s).unwrap();
    assert_eq!(bits(&a[0].samples), bits(&generate(&s).unwrap()[0].samples));
    let b = generate(&GenerateSettings { seed: 6, ..s.clone() }).unwrap();
    assert_ne!(bits(&a[0].samples), bits(&b[0].samples));
    let clean = generate(&GenerateSettings { noise: 0.0, ..s }).unwrap();
    // noise only on the targets
    for (n, c) in a[0].samples.iter().zip(&clean[0].samples) {
        assert_eq!((n[0], n[1]), (c[0], c[1]));
    }
}

// ---- bad inputs ------------------------------------------------------------------------------

fn model_err(text: &str) -> String {
    match LinearFit::from_json(text, "m.json") {
        Err(Error::Model(m)) => m,
        other => panic!("expected a model error, got {other:?}"),
    }
}

fn good_model_value() -> serde_json::Value {
    serde_json::from_str(&fit_one(&small(100.0)).to_json().unwrap()).unwrap()
}

#[test]
fn bad_model_files_are_rejected_with_named_problems() {
    let good = good_model_value();
    let with = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = good.clone();
        f(&mut v);
        v.to_string()
    };
    let e = model_err(&with(&|v| v["format"] = "other-model".into()));
    assert!(e.contains("unknown format") && e.contains("other-model"), "{e}");
    let e = model_err(&with(&|v| v["version"] = 2.into()));
    assert!(e.contains("unsupported version 2"), "{e}");
    let e = model_err(&with(&|v| {
        v.as_object_mut().unwrap().remove("version");
    }));
    assert!(e.contains("missing field `version`"), "{e}");
    let e = model_err(&with(&|v| {
        v["training"].as_object_mut().unwrap().remove("dt");
    }));
    assert!(e.contains("missing field `training.dt`"), "{e}");
    let e = model_err(&with(&|v| {
        v.as_object_mut().unwrap().remove("coefficients");
    }));
    assert!(e.contains("missing field `coefficients`"), "{e}");
    let e = model_err(&with(&|v| {
        v["metrics"]["dv"].as_object_mut().unwrap().remove("rms");
    }));
    assert!(e.contains("rms"), "{e}");
    let e = model_err(&with(&|v| v["coefficients"][1][2] = serde_json::Value::Null));
    assert!(e.contains("coefficients[1][2]") && e.contains("finite"), "{e}");
    let e = model_err(&with(&|v| v["coefficients"][0] = serde_json::json!([1.0, 2.0])));
    assert!(e.contains("coefficients[0]"), "{e}");
    let e = model_err(&with(&|v| v["model"] = "forest".into()));
    assert!(e.contains("unknown model"), "{e}");
    let e = model_err(&with(&|v| v["extra"] = 1.into()));
    assert!(e.contains("extra"), "{e}");
    let e = model_err(&with(&|v| v["training"]["dt"] = (-0.01).into()));
    assert!(e.contains("dt") && e.contains("-0.01"), "{e}");
    // Python's json.dump writes NaN for a NaN coefficient
    let nan = with(&|v| v["coefficients"][1][1] = 12345.678.into()).replace("12345.678", "NaN");
    let e = model_err(&nan);
    assert!(e.contains("NaN"), "{e}");
    let e = model_err("{ not json");
    assert!(e.contains("not valid JSON"), "{e}");
}

#[test]
fn non_finite_models_are_not_written() {
    let mut fit = fit_one(&small(100.0));
    fit.spring.coefficients[0][1] = f64::INFINITY;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.json");
    let e = fit.save(&path).unwrap_err().to_string();
    assert!(e.contains("coefficients[0][1]"), "{e}");
    assert!(!path.exists());
}

#[test]
fn dt_mismatch_is_refused() {
    let fit = LinearFit::from_json(&good_model_value().to_string(), "m.json").unwrap();
    check_dt(fit.frame().dt, 0.01).unwrap();
    let e = check_dt(fit.frame().dt, 0.02).unwrap_err().to_string();
    assert!(e.contains("dt = 0.01") && e.contains("dt = 0.02"), "{e}");
    assert!(check_dt(fit.frame().dt, 0.01 + 1e-9).is_err());
}

#[test]
fn rank_deficient_data_is_rejected() {
    // a trajectory that starts at rest never moves
    let ds = &generate(&GenerateSettings { stretches: vec![0.0], ..small(100.0) }).unwrap()[0];
    let e = OlsSettings::default().fit(ds).unwrap_err();
    assert!(matches!(e, Error::Fit(_)), "{e:?}");
    assert!(e.to_string().contains("rank-deficient"), "{e}");
    for solver in [Solver::Qr, Solver::Svd] {
        let st = OlsSettings { solver, scale_columns: false, ..Default::default() };
        assert!(matches!(st.fit(ds), Err(Error::Fit(_))));
    }
    // too few samples
    let ds = generate_one(&GenerateSettings { stretches: vec![0.3], steps: 2, ..small(100.0) }.info(100.0)).unwrap();
    assert!(OlsSettings::default().fit(&ds).unwrap_err().to_string().contains("at least 3"));
    // bad settings
    let e = OlsSettings { rcond: 0.0, ..Default::default() }.fit(&ds).unwrap_err().to_string();
    assert!(e.contains("rcond"), "{e}");
}

#[test]
fn bad_generate_settings_name_the_field() {
    let cases: Vec<(GenerateSettings, &str)> = vec![
        (GenerateSettings { stiffness: vec![], ..Default::default() }, "stiffness"),
        (GenerateSettings { stiffness: vec![100.0, -5.0], ..Default::default() }, "stiffness[1]"),
        (GenerateSettings { stiffness: vec![100.0, 100.0], ..Default::default() }, "twice"),
        (GenerateSettings { dt: 0.0, ..Default::default() }, "dt"),
        (GenerateSettings { damping: f64::NAN, ..Default::default() }, "damping"),
        (GenerateSettings { mass: -1.0, ..Default::default() }, "mass"),
        (GenerateSettings { rest_length: 0.0, ..Default::default() }, "rest_length"),
        (GenerateSettings { stretches: vec![0.1, -1.5], ..Default::default() }, "stretches[1]"),
        (GenerateSettings { stretches: vec![], ..Default::default() }, "stretches"),
        (GenerateSettings { steps: 0, ..Default::default() }, "steps"),
        (GenerateSettings { noise: -1.0, ..Default::default() }, "noise"),
        (GenerateSettings { stiffness: vec![1e6], ..Default::default() }, "unstable"),
    ];
    for (s, field) in cases {
        let e = generate(&s).unwrap_err().to_string();
        assert!(e.contains(field), "{field}: {e}");
    }
}

fn dataset_err(dir: &Path, name: &str, content: &[u8]) -> String {
    let path = dir.join(name);
    std::fs::write(&path, content).unwrap();
    match read_samples(&path) {
        Err(Error::Dataset(m)) => m,
        other => panic!("{name}: expected a dataset error, got {other:?}"),
    }
}

#[test]
fn bad_csv_files_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    assert!(dataset_err(d, "a.csv", b"").contains("empty"));
    assert!(dataset_err(d, "b.csv", b"x,y,z,w\n1,2,3,4\n").contains("header"));
    let e = dataset_err(d, "c.csv", b"e,v,de,dv\n1,2,3,4\n1,2,3\n");
    assert!(e.contains("line 3") && e.contains("3 fields"), "{e}");
    let e = dataset_err(d, "d.csv", b"e,v,de,dv\n1,2,abc,4\n");
    assert!(e.contains("line 2") && e.contains("column de") && e.contains("abc"), "{e}");
    // header only: parses to no samples, and loading refuses it
    let ds = generate(&small(100.0)).unwrap().remove(0);
    let path = d.join("h.csv");
    ds.save(&path).unwrap();
    std::fs::write(&path, "e,v,de,dv\n").unwrap();
    let e = Dataset::load(&path).unwrap_err().to_string();
    assert!(e.contains("0 samples") || e.contains("no samples"), "{e}");
    // NaN sample
    write_csv(&path, &[[1.0, f64::NAN, 0.0, 0.0]]).unwrap();
    std::fs::write(
        sidecar_path(&path),
        std::fs::read_to_string(sidecar_path(&path)).unwrap().replace("\"samples\": 800", "\"samples\": 1"),
    )
    .unwrap();
    let e = Dataset::load(&path).unwrap_err().to_string();
    assert!(e.contains("not finite") && e.contains("column v"), "{e}");
    // missing sidecar
    let lone = d.join("lone.csv");
    write_csv(&lone, &[[1.0, 2.0, 3.0, 4.0]]).unwrap();
    let e = Dataset::load(&lone).unwrap_err().to_string();
    assert!(e.contains("sidecar") && e.contains("lone.csv.json"), "{e}");
    // unknown extension
    let e = read_samples(&d.join("x.txt")).unwrap_err().to_string();
    assert!(e.contains(".csv or .npy"), "{e}");
}

fn npy_with_header(dict: &str, data: &[u8]) -> Vec<u8> {
    let mut h = b"\x93NUMPY\x01\x00".to_vec();
    let body = format!("{dict:<117}\n");
    h.extend_from_slice(&(body.len() as u16).to_le_bytes());
    h.extend_from_slice(body.as_bytes());
    h.extend_from_slice(data);
    h
}

#[test]
fn bad_npy_files_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = [0u8; 64];
    assert!(dataset_err(d, "a.npy", b"PK\x03\x04 not numpy").contains("magic"));
    let e =
        dataset_err(d, "b.npy", &npy_with_header("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 4), }", &data));
    assert!(e.contains("<f4"), "{e}");
    let e =
        dataset_err(d, "c.npy", &npy_with_header("{'descr': '>f8', 'fortran_order': False, 'shape': (2, 4), }", &data));
    assert!(e.contains(">f8"), "{e}");
    let e =
        dataset_err(d, "d.npy", &npy_with_header("{'descr': '<f8', 'fortran_order': True, 'shape': (2, 4), }", &data));
    assert!(e.contains("fortran_order"), "{e}");
    let e =
        dataset_err(d, "e.npy", &npy_with_header("{'descr': '<f8', 'fortran_order': False, 'shape': (4, 2), }", &data));
    assert!(e.contains("shape (4, 2)"), "{e}");
    let e =
        dataset_err(d, "f.npy", &npy_with_header("{'descr': '<f8', 'fortran_order': False, 'shape': (8,), }", &data));
    assert!(e.contains("shape (8,)"), "{e}");
    let e =
        dataset_err(d, "g.npy", &npy_with_header("{'descr': '<f8', 'fortran_order': False, 'shape': (3, 4), }", &data));
    assert!(e.contains("96 data bytes") && e.contains("64"), "{e}");
    let e = dataset_err(d, "h.npy", &npy_with_header("{'descr': '<f8', 'fortran_order': False}", &data));
    assert!(e.contains("shape"), "{e}");
    let mut v9 = npy::to_bytes(&[[1.0; 4]]);
    v9[6] = 9;
    assert!(dataset_err(d, "i.npy", &v9).contains("version 9"));
    assert!(dataset_err(d, "j.npy", &npy::to_bytes(&[[1.0; 4]])[..20]).contains("truncated"));
}

// ---- the command line ------------------------------------------------------------------------

fn regcloth(dir: &Path, args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_regcloth")).current_dir(dir).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn cli_generate_then_fit() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (rc, out, err) = regcloth(
        d,
        &["generate", "--stiffness", "100,250", "--stretch", "-0.3,0.4", "--steps", "100", "--out", "data.npy"],
    );
    assert_eq!(rc, 0, "{err}");
    assert!(out.contains("data_k100.npy") && out.contains("data_k250.npy"), "{out}");
    assert!(d.join("data_k250.npy.json").exists());
    let (rc, out, err) = regcloth(d, &["fit", "data_k250.npy", "--out", "model.json", "--solver", "svd"]);
    assert_eq!(rc, 0, "{err}");
    for want in ["analytic", "R²", "RMS", "condition number", "learnt k", "learnt c", "250.000000000"] {
        assert!(out.contains(want), "missing {want:?} in\n{out}");
    }
    let fit = LinearFit::load(&d.join("model.json")).unwrap();
    assert!(rel_err(fit.spring.stiffness(), 250.0, 1.0) < 1e-9);
    assert_eq!(fit.metrics.solver, Solver::Svd);
    // one stiffness: the file itself
    let (rc, _, err) = regcloth(d, &["generate", "--stiffness", "500", "--steps", "20", "--out", "one.csv"]);
    assert_eq!(rc, 0, "{err}");
    assert!(d.join("one.csv").exists() && d.join("one.csv.json").exists());
}

#[test]
fn cli_errors_are_clean() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases: &[(&[&str], &str)] = &[
        (&["generate", "--stiffness", "-5", "--out", "x.csv"], "stiffness"),
        (&["generate", "--dt", "0", "--out", "x.csv"], "dt"),
        (&["generate", "--stretch", "-2", "--out", "x.csv"], "stretches[0]"),
        (&["generate", "--noise", "-1", "--out", "x.csv"], "noise"),
        (&["generate", "--out", "x.txt"], ".csv or .npy"),
        (&["fit", "missing.csv"], "missing.csv"),
        (&["fit", "x.csv", "--rcond", "2"], "rcond"),
    ];
    for (args, want) in cases {
        let (rc, _, err) = regcloth(d, args);
        assert_eq!(rc, 1, "{args:?}: {err}");
        assert!(err.starts_with("error: ") && err.contains(want), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let (rc, _, err) = regcloth(d, &["generate", "--stretch", "0", "--stiffness", "100", "--out", "rest.csv"]);
    assert_eq!(rc, 0, "{err}");
    let (rc, _, err) = regcloth(d, &["fit", "rest.csv", "--out", "m.json"]);
    assert_eq!(rc, 1);
    assert!(err.contains("rank-deficient") && err.contains("column e is constant"), "{err}");
    assert!(!d.join("m.json").exists());
}

// ---- property tests: exact round trips of arbitrary finite floats ------------------------------

mod prop {
    use super::*;
    use proptest::prelude::*;

    fn finite() -> impl Strategy<Value = f64> {
        proptest::num::f64::NORMAL | proptest::num::f64::SUBNORMAL | proptest::num::f64::ZERO
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn csv_npy_round_trip(rows in proptest::collection::vec(proptest::array::uniform4(finite()), 1..20)) {
            let text = {
                let dir = tempfile::tempdir().unwrap();
                let csv = dir.path().join("p.csv");
                write_csv(&csv, &rows).unwrap();
                prop_assert_eq!(bits(&read_samples(&csv).unwrap()), bits(&rows));
                std::fs::read_to_string(&csv).unwrap()
            };
            prop_assert!(text.starts_with("e,v,de,dv\n"));
            prop_assert_eq!(bits(&npy::parse(&npy::to_bytes(&rows)).unwrap()), bits(&rows));
        }

        #[test]
        fn model_json_round_trip(c in proptest::array::uniform3(finite()), d in proptest::array::uniform3(finite())) {
            let mut fit = fit_one(&small(100.0));
            fit.spring.coefficients = [c, d];
            let back = LinearFit::from_json(&fit.to_json().unwrap(), "p").unwrap();
            for (a, b) in back.spring.coefficients.iter().flatten().zip(fit.spring.coefficients.iter().flatten()) {
                prop_assert_eq!(a.to_bits(), b.to_bits());
            }
        }
    }
}
