//! Built-in scenes, scene files and their validation: every rejected input names its field
//! and its value.

use glam::DVec3;
use regcloth::scene::{self, SceneSpec};
use regcloth::stepper::Integrator;
use regcloth::system::Topology;
use regcloth::{Error, Simulation, System};
use std::path::Path;

fn parse(text: &str) -> regcloth::Result<SceneSpec> {
    SceneSpec::from_toml(text, Path::new("test.toml"))
}

fn build(text: &str) -> regcloth::Result<System> {
    parse(text)?.build()
}

/// Asserts that `r` failed with a message that contains every one of `parts`.
#[track_caller]
fn assert_err<T: std::fmt::Debug>(r: regcloth::Result<T>, parts: &[&str]) -> Error {
    let e = r.expect_err("expected an error");
    let msg = e.to_string();
    for p in parts {
        assert!(msg.contains(p), "message {msg:?} lacks {p:?}");
    }
    e
}

/// Asserts an [`Error::InvalidParameter`] with this field and value.
#[track_caller]
fn assert_invalid<T: std::fmt::Debug>(r: regcloth::Result<T>, field: &str, value: &str) {
    match r {
        Err(Error::InvalidParameter { field: f, value: v, reason }) => {
            assert_eq!((f.as_str(), v.as_str()), (field, value), "reason: {reason}");
            let msg = Error::InvalidParameter { field: f, value: v, reason }.to_string();
            assert!(msg.contains(&format!("{field} = {value}")), "{msg}");
        }
        other => panic!("expected invalid {field} = {value}, got {other:?}"),
    }
}

const CLOTH: &str = r#"
name = "c"
dt = 0.01
gravity = [0.0, -9.8, 0.0]
[cloth]
width = 4
height = 3
spacing = 0.5
mass = 0.2
stiffness = 100.0
damping = 1.0
springs = ["structural", "shear", "bend"]
pins = "top-row"
"#;

fn cloth_with(key: &str, value: &str) -> String {
    CLOTH
        .lines()
        .map(|l| if l.starts_with(&format!("{key} =")) { format!("{key} = {value}") } else { l.to_owned() })
        .collect::<Vec<_>>()
        .join("\n")
}

// ---------------------------------------------------------------------------------------------
// Built-in scenes
// ---------------------------------------------------------------------------------------------

#[test]
fn builtin_scenes_have_the_documented_structure() {
    let counts = |name: &str| {
        let s = scene::load(name).unwrap().build().unwrap();
        let pinned = (0..s.len()).filter(|&p| s.particles.is_pinned(p)).count();
        (s.len(), s.springs.len(), pinned)
    };
    assert_eq!(counts("spring1d"), (2, 1, 1));
    assert_eq!(counts("rope-2"), (2, 1, 1));
    assert_eq!(counts("rope-5"), (5, 4, 1));
    assert_eq!(counts("rope-10"), (10, 9, 1));
    // W×H with 8 neighbours: 2WH − W − H structural + 2(W−1)(H−1) shear; top row pinned.
    assert_eq!(counts("paper-cloth-5"), (25, 40 + 32, 5));
    assert_eq!(counts("paper-cloth-25"), (625, 1200 + 1152, 25));
    // Warp: + bend springs 2·dim·(dim − 2); two corners pinned.
    for dim in [32usize, 64, 128] {
        let structural = 2 * dim * (dim - 1);
        let shear = 2 * (dim - 1) * (dim - 1);
        let bend = 2 * dim * (dim - 2);
        assert_eq!(counts(&format!("warp-cloth-{dim}")), (dim * dim, structural + shear + bend, 2));
    }
    assert_eq!(counts("cloth-7x3"), (21, (2 * 21 - 7 - 3) + 2 * 6 * 2 + (3 * 5 + 7), 2));
}

#[test]
fn warp_cloth_matches_benchmark_cloth_py() {
    let spec = scene::load("warp-cloth-32").unwrap();
    assert_eq!(spec.substeps, 16);
    assert!((spec.dt - 1.0 / 60.0 / 16.0).abs() < 1e-18);
    assert!((spec.frame_dt() - 1.0 / 60.0).abs() < 1e-15);
    let s = spec.build().unwrap();
    assert_eq!(s.gravity, DVec3::new(0.0, -9.8, 0.0));
    // Particle y·dim + x at (0.1 x, 0, 0.1 y); corners of the first row (z = 0) pinned.
    for (p, x) in s.particles.position.iter().enumerate() {
        let (col, row) = ((p % 32) as f64, (p / 32) as f64);
        assert!((*x - DVec3::new(0.1 * col, 0.0, 0.1 * row)).length() < 1e-15, "particle {p} at {x}");
        assert_eq!(s.particles.mass[p], 0.1);
        assert_eq!(s.particles.is_pinned(p), p == 0 || p == 31, "particle {p}");
    }
    for sp in 0..s.springs.len() {
        assert_eq!((s.springs.stiffness[sp], s.springs.damping[sp]), (1000.0, 10.0));
    }
    assert_eq!(s.topology, Topology::Grid { width: 32, height: 32 });
}

/// `regcloth simulate NAME` with no flags runs every built-in scene's default frames within the
/// divergence guard (the Warp cloths, hung from two corners, stretch past it after 1 s).
#[test]
fn every_built_in_scene_runs_its_default_frames_within_the_guard() {
    use regcloth::stepper::Integrator;
    for name in scene::builtin::NAMES {
        let spec = scene::load(name).unwrap();
        // The stiff cloths are for implicit steppers (the semi-implicit step diverges on them).
        let integrator =
            if name.starts_with("stiff-cloth") { Integrator::IMPLICIT_EULER } else { Integrator::SEMI_IMPLICIT_EULER };
        if integrator == Integrator::IMPLICIT_EULER {
            let mut explicit =
                regcloth::Simulation::new(spec.build().unwrap(), Integrator::SEMI_IMPLICIT_EULER.stepper(), spec.dt)
                    .unwrap();
            let run = explicit.run((spec.frames * spec.substeps) as u64);
            assert!(matches!(run, Err(regcloth::Error::Diverged(_))), "{name}: semi-implicit Euler should diverge");
        }
        let mut sim = regcloth::Simulation::new(spec.build().unwrap(), integrator.stepper(), spec.dt).unwrap();
        // The contact scenes with their colliders, self-collision and air, as `simulate` runs them.
        if let Some(stage) = spec.contact_stage().unwrap() {
            sim.set_contact(stage).unwrap();
        }
        let steps = (spec.frames * spec.substeps) as u64;
        if let Err(e) = sim.run(steps) {
            panic!("{name}, {} frames: {e}", spec.frames);
        }
    }
}

#[test]
fn generated_springs_start_at_rest_and_join_the_right_neighbours() {
    for name in scene::builtin::NAMES {
        let s = scene::load(name).unwrap().build().unwrap();
        for sp in 0..s.springs.len() {
            let (i, j) = (s.springs.i[sp] as usize, s.springs.j[sp] as usize);
            let d = s.particles.position[i].distance(s.particles.position[j]);
            let l = s.springs.rest_length[sp];
            if name == "spring1d" {
                assert!((d - l - 0.5).abs() < 1e-15, "spring1d starts stretched by d = 0.5");
            } else {
                assert!((d - l).abs() < 1e-12 * l, "{name} spring {sp}: length {d} vs rest {l}");
            }
        }
        if let Topology::Grid { width, .. } = s.topology {
            // No spring longer than the bend distance: no wrap-around across rows.
            let spacing = s.springs.rest_length.iter().copied().fold(f64::INFINITY, f64::min);
            for sp in 0..s.springs.len() {
                let (i, j) = (s.springs.i[sp] as usize, s.springs.j[sp] as usize);
                let (ci, cj) = (i % width, j % width);
                assert!(ci.abs_diff(cj) <= 2, "{name} spring {sp} wraps: {i}-{j}");
                assert!(s.springs.rest_length[sp] <= 2.0 * spacing + 1e-12);
            }
        }
    }
}

#[test]
fn every_builtin_dumps_to_toml_and_reads_back_equal() {
    let mut names: Vec<String> = scene::builtin::NAMES.iter().map(|s| s.to_string()).collect();
    names.push("cloth-9x4".into());
    for name in names {
        let spec = scene::load(&name).unwrap();
        let text = spec.to_toml();
        let back = SceneSpec::from_toml(&text, Path::new("dump.toml")).unwrap();
        assert_eq!(back, spec, "{name}");
        assert_eq!(back.build().unwrap(), spec.build().unwrap(), "{name}");
    }
}

#[test]
fn scene_file_with_pins_list_forces_and_pins_round_trips() {
    let text = format!(
        "{}\n[[forces]]\nparticle = 11\nforce = [0.0, 0.0, 2.0]\n\n[[pins]]\nparticle = 8\nposition = [0.1, -1.0, 0.0]\n",
        cloth_with("pins", "{ list = [0, 3] }")
    );
    let spec = parse(&text).unwrap();
    let back = SceneSpec::from_toml(&spec.to_toml(), Path::new("x")).unwrap();
    assert_eq!(back, spec);
    let s = spec.build().unwrap();
    let pinned: Vec<usize> = (0..s.len()).filter(|&p| s.particles.is_pinned(p)).collect();
    assert_eq!(pinned, vec![0, 3, 8]);
    assert_eq!(s.particles.external_force[11], DVec3::new(0.0, 0.0, 2.0));
    assert_eq!(s.particles.position[8], DVec3::new(0.1, -1.0, 0.0));
}

// ---------------------------------------------------------------------------------------------
// Pins that prescribe positions
// ---------------------------------------------------------------------------------------------

#[test]
fn pin_prescribes_position_and_holds_it() {
    // The paper cloth's two top corners pinned closer together: the cloth sags between them.
    let mut spec = scene::builtin::paper_cloth(5);
    spec.cloth.as_mut().unwrap().pins = scene::Pins::None;
    spec.pins.push(scene::PinSpec { particle: 0, position: Some([0.5, 0.0, 0.0]) });
    spec.pins.push(scene::PinSpec { particle: 4, position: Some([3.5, 0.0, 0.0]) });
    spec.pins.push(scene::PinSpec { particle: 2, position: None });
    let sys = spec.build().unwrap();
    assert_eq!(sys.particles.position[0], DVec3::new(0.5, 0.0, 0.0));
    assert_eq!(sys.particles.position[2], DVec3::new(2.0, 0.0, 0.0), "no position: stays where generated");
    assert_eq!(sys.particles.mass[0], 1.0, "a pinned particle keeps its mass");
    let mut sim = Simulation::new(sys, Integrator::SEMI_IMPLICIT_EULER.stepper(), spec.dt).unwrap();
    sim.run(500).unwrap();
    let x = &sim.system.particles.position;
    assert_eq!(x[0], DVec3::new(0.5, 0.0, 0.0));
    assert_eq!(x[4], DVec3::new(3.5, 0.0, 0.0));
    assert_eq!(x[2], DVec3::new(2.0, 0.0, 0.0));
    assert!(x[1].y < -0.01 && x[3].y < -0.01, "free top-row particles sag: {} {}", x[1], x[3]);
}

#[test]
fn pin_errors_name_field_and_value() {
    let base = scene::builtin::rope(3);
    let mut s = base.clone();
    s.pins.push(scene::PinSpec { particle: 3, position: None });
    assert_invalid(s.build(), "pins[0].particle", "3");
    let mut s = base.clone();
    s.pins.push(scene::PinSpec { particle: 2, position: None });
    s.pins.push(scene::PinSpec { particle: 2, position: Some([1.0, 0.0, 0.0]) });
    assert_invalid(s.build(), "pins[1].particle", "2");
    let mut s = base.clone();
    s.pins.push(scene::PinSpec { particle: 1, position: Some([f64::NAN, 0.0, 0.0]) });
    assert_invalid(s.build(), "pins[0].position", "[NaN, 0.0, 0.0]");
    // Pinning node 1 onto node 0 makes spring 0 degenerate.
    let mut s = base.clone();
    s.pins.push(scene::PinSpec { particle: 1, position: Some([0.0, 0.0, 0.0]) });
    assert_err(s.build(), &["springs[0]", "(1, 0)", "coincide"]);
    // An unknown key in a pin.
    let text = cloth_with("pins", "\"none\"") + "\n[[pins]]\nparticle = 1\npos = [0.0, 0.0, 0.0]\n";
    assert_err(parse(&text), &["unknown field `pos`", "position"]);
}

// ---------------------------------------------------------------------------------------------
// Rejected input: each names the field and the value
// ---------------------------------------------------------------------------------------------

#[test]
fn negative_mass_is_rejected() {
    assert_invalid(build(&cloth_with("mass", "-0.2")), "cloth.mass", "-0.2");
    assert_invalid(build(&cloth_with("mass", "0.0")), "cloth.mass", "0");
    let mut r = scene::builtin::rope(5);
    r.rope.as_mut().unwrap().mass = -1.0;
    assert_invalid(r.build(), "rope.mass", "-1");
    let mut s = scene::builtin::spring1d();
    s.spring1d.as_mut().unwrap().mass = -2.5;
    assert_invalid(s.build(), "spring1d.mass", "-2.5");
    let text = "name = \"p\"\ndt = 0.1\n[[particles]]\nposition = [0.0, 0.0, 0.0]\nmass = 1.0\n\
                [[particles]]\nposition = [1.0, 0.0, 0.0]\nmass = -3.0\n";
    assert_invalid(build(text), "particles[1].mass", "-3");
}

#[test]
fn negative_stiffness_and_damping_are_rejected() {
    assert_invalid(build(&cloth_with("stiffness", "-100.0")), "cloth.stiffness", "-100");
    assert_invalid(build(&cloth_with("damping", "-1.5")), "cloth.damping", "-1.5");
    let mut r = scene::builtin::rope(5);
    r.rope.as_mut().unwrap().stiffness = -7.0;
    assert_invalid(r.build(), "rope.stiffness", "-7");
    let mut s = scene::builtin::spring1d();
    s.spring1d.as_mut().unwrap().stiffness = f64::NAN;
    assert_invalid(s.build(), "spring1d.stiffness", "NaN");
    let text = "name = \"p\"\ndt = 0.1\n[[particles]]\nposition = [0.0, 0.0, 0.0]\nmass = 1.0\n\
                [[particles]]\nposition = [1.0, 0.0, 0.0]\nmass = 1.0\n\
                [[springs]]\ni = 0\nj = 1\nstiffness = -4.0\n";
    assert_invalid(build(text), "springs[0].stiffness", "-4");
    // The CLI's --stiffness / --damping overrides.
    let mut sys = scene::builtin::rope(3).build().unwrap();
    assert_invalid(sys.set_spring_parameters(Some(-1.0), None), "stiffness", "-1");
    assert_invalid(sys.set_spring_parameters(None, Some(-0.5)), "damping", "-0.5");
    assert_eq!(sys.springs.stiffness[0], 100.0, "a rejected override changes nothing");
}

#[test]
fn non_positive_dt_is_rejected() {
    assert_invalid(build(&cloth_with("dt", "0.0")), "dt", "0");
    assert_invalid(build(&cloth_with("dt", "-0.01")), "dt", "-0.01");
    assert_invalid(build(&cloth_with("dt", "nan")), "dt", "NaN");
    assert_invalid(build(&cloth_with("dt", "inf")), "dt", "inf");
    let mut s = scene::builtin::rope(3);
    s.substeps = 0;
    assert_invalid(s.build(), "substeps", "0");
}

#[test]
fn particle_index_out_of_range_is_rejected() {
    let forced = format!("{CLOTH}\n[[forces]]\nparticle = 12\nforce = [1.0, 0.0, 0.0]\n");
    let e = build(&forced);
    assert_invalid(e, "forces[0].particle", "12");
    assert_err(build(&forced), &["there are 12 particles"]);
    assert_invalid(build(&cloth_with("pins", "{ list = [0, 99] }")), "cloth.pins.list[1]", "99");
    let text = "name = \"p\"\ndt = 0.1\n[[particles]]\nposition = [0.0, 0.0, 0.0]\nmass = 1.0\n\
                [[particles]]\nposition = [1.0, 0.0, 0.0]\nmass = 1.0\n\
                [[springs]]\ni = 0\nj = 1\nstiffness = 4.0\n[[springs]]\ni = 1\nj = 2\nstiffness = 4.0\n";
    assert_invalid(build(text), "springs[1].j", "2");
}

#[test]
fn cloth_below_two_by_two_is_rejected() {
    assert_invalid(build(&cloth_with("width", "1")), "cloth.width", "1");
    assert_invalid(build(&cloth_with("height", "0")), "cloth.height", "0");
    assert_invalid(scene::load("cloth-1x8").unwrap().build(), "cloth.width", "1");
    assert_invalid(scene::load("cloth-8x1").unwrap().build(), "cloth.height", "1");
    let mut r = scene::builtin::rope(1);
    assert_invalid(r.build(), "rope.nodes", "1");
    r.rope.as_mut().unwrap().nodes = 0;
    assert_invalid(r.build(), "rope.nodes", "0");
    // Too many particles for u32 spring indices: an error, not an allocation failure.
    assert_err(
        build(&cloth_with("width", "100000000").replace("height = 3", "height = 100000")),
        &["cloth.width x cloth.height", "100000000 x 100000"],
    );
    // A negative size is a type error naming the value.
    assert_err(build(&cloth_with("width", "-3")), &["-3", "width"]);
}

#[test]
fn unknown_keys_are_rejected_everywhere() {
    assert_err(parse(&format!("stifness = 3.0\n{CLOTH}")), &["unknown field `stifness`", "test.toml"]);
    assert_err(parse(&CLOTH.replace("mass = 0.2", "mass = 0.2\ncolour = \"red\"")), &["unknown field `colour`"]);
    assert_err(parse(&cloth_with("springs", "[\"structural\", \"diagonal\"]")), &["unknown variant `diagonal`"]);
    assert_err(parse(&cloth_with("pins", "\"bottom-row\"")), &["unknown variant `bottom-row`"]);
    let text = "name = \"p\"\ndt = 0.1\n[[particles]]\nposition = [0.0, 0.0, 0.0]\nmass = 1.0\nfixed = true\n";
    assert_err(parse(text), &["unknown field `fixed`"]);
    assert_err(
        parse(&format!("{CLOTH}\n[[forces]]\nparticle = 1\nforce = [1.0, 0.0, 0.0]\ntorque = 1\n")),
        &["unknown field `torque`"],
    );
}

#[test]
fn malformed_toml_is_rejected_with_its_location() {
    let e = assert_err(parse("name = \"x\"\ndt = 0.01\n[cloth\nwidth = 3\n"), &["test.toml", "line 3"]);
    assert!(matches!(e, Error::Parse { .. }));
    assert_err(parse("name = \"x\"\ndt = = 0.01\n"), &["test.toml", "line 2"]);
    assert_err(parse(&cloth_with("mass", "\"heavy\"")), &["\"heavy\"", "mass"]);
    assert_err(parse("name = \"x\"\n"), &["missing field `dt`"]);
}

#[test]
fn missing_file_and_unknown_name_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.toml");
    let e = assert_err(scene::load(missing.to_str().unwrap()), &["nope.toml"]);
    assert!(matches!(e, Error::Io { .. }), "{e:?}");
    assert_err(scene::load("no-such.toml"), &["no-such.toml", "no such file"]);
    assert_err(scene::load("paper-cloth-7"), &["unknown scene 'paper-cloth-7'", "regcloth scenes"]);
    // A directory is not a scene file.
    assert_err(scene::load(dir.path().to_str().unwrap()), &[dir.path().to_str().unwrap()]);
}

#[test]
fn scene_file_on_disk_is_accepted_where_a_name_is() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rope.toml");
    std::fs::write(&path, scene::builtin::rope(5).to_toml()).unwrap();
    let from_file = scene::load(path.to_str().unwrap()).unwrap();
    assert_eq!(from_file, scene::builtin::rope(5));
    // A broken file names itself.
    std::fs::write(&path, "name = 3\n").unwrap();
    assert_err(scene::load(path.to_str().unwrap()), &[path.to_str().unwrap()]);
}

#[test]
fn structure_errors_are_rejected() {
    // Two generators.
    let two = format!("{CLOTH}\n[rope]\nnodes = 3\nspacing = 1.0\nmass = 1.0\nstiffness = 1.0\ndamping = 0.0\n");
    assert_err(build(&two), &["scene = c", "exactly one"]);
    // None.
    assert_err(build("name = \"empty\"\ndt = 0.1\n"), &["scene = empty"]);
    // Coincident particles on one spring.
    let text = "name = \"p\"\ndt = 0.1\n[[particles]]\nposition = [1.0, 2.0, 0.0]\nmass = 1.0\n\
                [[particles]]\nposition = [1.0, 2.0, 0.0]\nmass = 1.0\n\
                [[springs]]\ni = 0\nj = 1\nstiffness = 4.0\n";
    assert_err(build(text), &["springs[0]", "(0, 1)", "coincide"]);
    let with_rest = text.replace("stiffness = 4.0", "stiffness = 4.0\nrest_length = 1.0");
    assert_err(build(&with_rest), &["springs[0]", "(0, 1)", "coincide"]);
    // Nearly coincident: a pin moved onto a bend neighbour, off by round-off only.
    let mut near = scene::builtin::warp_style_cloth("n", "", 10, 3);
    near.pins.push(scene::PinSpec { particle: 9, position: Some([0.7, 0.0, 0.0]) });
    assert_ne!(0.7, 7.0 * 0.1, "the generated particle 7 sits at 0.7000000000000001");
    assert_err(near.build(), &["(7, 9)", "coincide"]);
    // A self-spring.
    let selfs = text.replace("j = 1", "j = 0");
    assert_err(build(&selfs), &["springs[0].j = 0", "two different"]);
    // spring1d compressed through its anchor.
    let mut s = scene::builtin::spring1d();
    s.spring1d.as_mut().unwrap().stretch = -1.0;
    assert_invalid(s.build(), "spring1d.stretch", "-1");
    // An empty spring set.
    assert_invalid(build(&cloth_with("springs", "[]")), "cloth.springs", "[]");
    // Non-finite external force.
    assert_invalid(
        build(&format!("{CLOTH}\n[[forces]]\nparticle = 1\nforce = [nan, 0.0, 0.0]\n")),
        "forces[0].force",
        "[NaN, 0.0, 0.0]",
    );
}

/// The first ```toml block of a Markdown or doc-comment text.
fn first_toml_block(text: &str) -> String {
    let start = text.find("```toml\n").expect("a toml block") + "```toml\n".len();
    let len = text[start..].find("```").unwrap();
    text[start..start + len].to_owned()
}

#[test]
fn documented_scene_examples_build() {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let module = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/src/scene/mod.rs")).unwrap();
    let module: String = module
        .lines()
        .filter_map(|l| l.strip_prefix("//! ").or(l.strip_prefix("//!")))
        .map(|l| format!("{l}\n"))
        .collect();
    for (origin, text) in [("README.md", first_toml_block(&readme)), ("scene/mod.rs", first_toml_block(&module))] {
        let spec = SceneSpec::from_toml(&text, Path::new(origin)).unwrap_or_else(|e| panic!("{e}"));
        let s = spec.build().unwrap_or_else(|e| panic!("{origin}: {e}"));
        assert_eq!(s.len(), 80, "{origin}");
        assert!(s.particles.is_pinned(0) && s.particles.is_pinned(9), "{origin}");
        assert_eq!(s.particles.position[9], DVec3::new(0.7, 0.1, 0.0), "{origin}");
        assert_eq!(s.particles.external_force[75], DVec3::new(0.0, 0.0, 2.0), "{origin}");
    }
}
