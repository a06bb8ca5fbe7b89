//! Messages of refused inputs name the field, the value and the reason: unstable stiffnesses,
//! model-file fields of the wrong type, settings that cannot be measured, duplicate pins, scene
//! names with control characters; pictures of degenerate or extreme coordinates are framed.

#![cfg(feature = "cli")]

use regcloth::export::render::{render_panels, Panel, RenderSettings};
use regcloth::Topology;
use std::path::Path;
use std::process::{Command, Output};

fn regcloth(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_regcloth")).current_dir(dir).args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn generate_names_the_unstable_stiffness_of_a_list() {
    let dir = tempfile::tempdir().unwrap();
    let o = regcloth(dir.path(), &["generate", "--stiffness", "100,1e308", "--out", "g.csv"]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(e.contains("invalid stiffness = 1e308") && e.contains("unstable"), "{e}");
    assert!(!e.contains("File name too long"), "{e}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

/// A fitted model file, then `edit` applied to its JSON.
fn model_with(dir: &Path, edit: impl Fn(&mut serde_json::Value)) -> std::path::PathBuf {
    if !dir.join("m.json").exists() {
        assert!(regcloth(dir, &["generate", "--stiffness", "100", "--out", "d.csv"]).status.success());
        assert!(regcloth(dir, &["fit", "d.csv", "--out", "m.json"]).status.success());
    }
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("m.json")).unwrap()).unwrap();
    edit(&mut v);
    let path = dir.join("edited.json");
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
    path
}

#[test]
fn a_model_field_of_the_wrong_type_is_named_by_its_path() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, serde_json::Value, &str); 4] = [
        ("/metrics/de", serde_json::json!(5), "`metrics.de` = 5: must be an object"),
        ("/metrics/de/r2", serde_json::json!("x"), "`metrics.de.r2` = \"x\": must be a number"),
        ("/training/stretches", serde_json::json!([0.1, "a"]), "`training.stretches[1]` = \"a\""),
        ("/metrics/samples", serde_json::json!(-3), "metrics"),
    ];
    for (at, value, named) in cases {
        let path = model_with(dir.path(), |v| *v.pointer_mut(at).unwrap() = value.clone());
        let e = regcloth::learning::load(&path).err().unwrap().to_string();
        assert!(e.contains(named), "{at}: {e}");
        assert!(!e.contains("OutputMetrics") && !e.contains("FitMetrics") && !e.contains("TrainingInfo"), "{at}: {e}");
    }
}

#[test]
fn measure_refuses_settings_whose_run_diverges() {
    let dir = tempfile::tempdir().unwrap();
    let o = regcloth(dir.path(), &["measure", "paper-cloth-5", "--dt", "1"]);
    assert_eq!(o.status.code(), Some(3), "{}", String::from_utf8_lossy(&o.stdout));
    assert!(stderr(&o).contains("cannot measure a stiffness") && stderr(&o).contains("diverge"), "{}", stderr(&o));
    assert!(o.stdout.is_empty());
}

#[test]
fn measure_refuses_a_model_whose_stiffness_row_is_unstable() {
    let dir = tempfile::tempdir().unwrap();
    // Δv = β_e e + …: a positive β_e pushes a stretched spring further (k < 0).
    let path = model_with(dir.path(), |v| {
        let row = &mut v["coefficients"][1];
        row[1] = serde_json::json!(row[1].as_f64().unwrap().abs());
    });
    let o = regcloth(
        dir.path(),
        &["measure", "rope-5", "--model", path.to_str().unwrap(), "--assembly", "averaged", "--forces", "5"],
    );
    assert!(matches!(o.status.code(), Some(1 | 3)), "{}", String::from_utf8_lossy(&o.stdout));
    assert!(stderr(&o).contains("cannot measure a stiffness"), "{}", stderr(&o));
    assert!(o.stdout.is_empty());
}

#[test]
fn duplicate_pins_are_refused_naming_the_entry() {
    let dir = tempfile::tempdir().unwrap();
    let o = regcloth(dir.path(), &["scenes", "--dump", "paper-cloth-5"]);
    let text = String::from_utf8(o.stdout).unwrap().replace("pins = \"top-row\"", "pins = { list = [0, 0, 0] }");
    std::fs::write(dir.path().join("s.toml"), text).unwrap();
    let o = regcloth(dir.path(), &["simulate", "s.toml", "--frames", "1"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("cloth.pins.list[1] = 0: particle already listed at cloth.pins.list[0]"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn scene_names_with_control_characters_are_escaped_when_printed() {
    let dir = tempfile::tempdir().unwrap();
    let o = regcloth(dir.path(), &["scenes", "--dump", "rope-5"]);
    let text = String::from_utf8(o.stdout).unwrap().replace("name = \"rope-5\"", "name = \"a\\u0007b\\nc\\u202Ed\"");
    std::fs::write(dir.path().join("s.toml"), text).unwrap();
    let o = regcloth(dir.path(), &["simulate", "s.toml", "--frames", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(out.contains("scene            a\\u{7}b\\u{a}c\\u{202e}d\n"), "{out}");
    assert!(!out.contains('\u{7}') && !out.contains('\u{202e}'));
}

/// Pixels of the panel (below the title) that differ from their row's background.
fn drawn(state: &[glam::DVec3], topology: Topology) -> usize {
    let settings = RenderSettings { width: 400, height: 300, ..RenderSettings::default() };
    let img = render_panels(&settings, &[Panel { title: "t", state, topology: &topology, scalars: None }]).unwrap();
    let (w, h) = img.dimensions();
    (h / 4..h).map(|y| (0..w).filter(|&x| img.get_pixel(x, y) != img.get_pixel(0, y)).count()).sum()
}

#[test]
fn pictures_frame_coincident_and_extreme_coordinates() {
    let grid = Topology::Grid { width: 4, height: 4 };
    let cloth: Vec<glam::DVec3> = (0..16).map(|k| glam::DVec3::new((k % 4) as f64, -((k / 4) as f64), 0.0)).collect();
    let reference = drawn(&cloth, grid);
    assert!(reference > 500, "{reference}");
    for scale in [1e-50, 1e-200, 1e200, 1e300] {
        let scaled: Vec<_> = cloth.iter().map(|p| *p * scale).collect();
        let n = drawn(&scaled, grid);
        assert!(n.abs_diff(reference) * 20 < reference, "scale {scale}: {n} pixels drawn, {reference} at scale 1");
    }
    let point = vec![glam::DVec3::new(3.0, 2.0, 1.0); 16];
    assert!(drawn(&point, Topology::Points) > 10, "coincident particles are drawn as a dot");
}

/// A text input that is not UTF-8 (a scene file, a data set's sidecar) is refused with its path
/// and the offset of its first bad byte.
#[test]
fn files_that_are_not_utf8_name_the_offset_of_the_bad_byte() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("bad.toml");
    std::fs::write(&scene, b"name = \"x\xff\"\n").unwrap();
    let e = regcloth::scene::load(scene.to_str().unwrap()).unwrap_err().to_string();
    assert!(e.contains("bad.toml") && e.contains("not UTF-8") && e.contains("offset 9"), "{e}");
    let o = regcloth(dir.path(), &["generate", "--stiffness", "100", "--out", "d.csv"]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::write(dir.path().join("d.csv.json"), b"{\"dt\": 0.01\xc3}").unwrap();
    let o = regcloth(dir.path(), &["fit", "d.csv", "--out", "m.json"]);
    assert!(!o.status.success() && !dir.path().join("m.json").exists());
    assert!(stderr(&o).contains("d.csv.json") && stderr(&o).contains("offset 11"), "{}", stderr(&o));
}
