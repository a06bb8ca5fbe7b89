//! The `regcloth` binary: `scenes`, `simulate`, exit codes and error messages.
//!
//! Exit codes: 0 success, 1 error, 2 invalid command line, 3 diverged. No error prints a
//! panic or a backtrace.
#![cfg(feature = "cli")]

use regcloth::system::Topology;
use regcloth::{scene, Trajectory};
use std::path::Path;
use std::process::{Command, Output};

fn regcloth(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_regcloth"))
        .args(args)
        .current_dir(dir)
        .env("RUST_BACKTRACE", "1")
        .output()
        .expect("run regcloth")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs a failing command and checks its exit code, that stderr holds every part, and that
/// nothing panicked.
#[track_caller]
fn fails(args: &[&str], dir: &Path, code: i32, parts: &[&str]) -> String {
    let o = regcloth(args, dir);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(code), "{args:?}: stderr {err}");
    for p in parts {
        assert!(err.contains(p), "{args:?}: stderr {err:?} lacks {p:?}");
    }
    for bad in ["panicked", "backtrace", "RUST_BACKTRACE"] {
        assert!(!err.contains(bad), "{args:?}: stderr shows a panic: {err}");
    }
    err
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn scenes_lists_every_builtin() {
    let dir = tempfile::tempdir().unwrap();
    let o = regcloth(&["scenes"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    for name in scene::builtin::NAMES {
        let line = out.lines().find(|l| l.starts_with(name)).unwrap_or_else(|| panic!("{name} missing:\n{out}"));
        let sys = scene::load(name).unwrap().build().unwrap();
        let cols: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(cols[1], sys.len().to_string(), "{line}");
        assert_eq!(cols[2], sys.springs.len().to_string(), "{line}");
    }
    assert!(out.contains("cloth-WxH"));
}

#[test]
fn scenes_dump_gives_a_file_that_simulate_accepts() {
    let dir = tempfile::tempdir().unwrap();
    let o = regcloth(&["scenes", "--dump", "rope-5"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert_eq!(scene::SceneSpec::from_toml(&text, Path::new("dump")).unwrap(), scene::builtin::rope(5));
    std::fs::write(dir.path().join("my.toml"), &text).unwrap();
    let o = regcloth(&["simulate", "my.toml", "--frames", "3"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("rope-5"));
    fails(&["scenes", "--dump", "cloth-1x4"], dir.path(), 1, &["cloth.width = 1"]);
}

#[test]
fn simulate_prints_the_summary() {
    let dir = tempfile::tempdir().unwrap();
    let o = regcloth(&["simulate", "paper-cloth-5", "--frames", "4"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    for key in [
        "steps            40 (4 frames x 10 substeps",
        "kinetic energy",
        "potential energy",
        "max stretch",
        "wall time",
    ] {
        assert!(out.contains(key), "summary lacks {key:?}:\n{out}");
    }
    // --duration rounds up to whole frames; --dt and --integrator change the run.
    let o = regcloth(
        &[
            "simulate",
            "spring1d",
            "--duration",
            "0.25",
            "--dt",
            "0.001",
            "--substeps",
            "100",
            "--integrator",
            "explicit-euler",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("steps            300 (3 frames x 100 substeps, dt = 0.001 s)"), "{out}");
    assert!(out.contains("msm-explicit"), "{out}");
}

#[test]
fn simulate_out_writes_the_trajectory_csv() {
    let dir = tempfile::tempdir().unwrap();
    let o = regcloth(&["simulate", "paper-cloth-5", "--frames", "6", "--out", "sub/run.csv"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let path = dir.path().join("sub/run.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.starts_with("frame,particle,x,y,z\n0,0,"));
    assert_eq!(text.lines().count(), 1 + 7 * 25);
    let traj = Trajectory::load_csv(&path, Topology::Grid { width: 5, height: 5 }).unwrap();
    assert_eq!((traj.frames(), traj.particles), (7, 25));
    let start = scene::load("paper-cloth-5").unwrap().build().unwrap();
    assert_eq!(traj.frame(0), &start.particles.position[..]);
    // Each CSV frame is one scene frame (10 substeps): compare with the library.
    let spec = scene::load("paper-cloth-5").unwrap();
    let mut sim = regcloth::Simulation::new(
        spec.build().unwrap(),
        regcloth::stepper::Integrator::SEMI_IMPLICIT_EULER.stepper(),
        spec.dt,
    )
    .unwrap();
    let lib = sim.record(6, spec.substeps, |_| {}).unwrap();
    assert_eq!(traj.positions, lib.positions, "the CSV round-trips every bit");
    assert_eq!(files_in(&dir.path().join("sub")), vec!["run.csv"], "no temporary file left");
}

#[test]
fn diverging_run_leaves_no_output_file() {
    let dir = tempfile::tempdir().unwrap();
    let err = fails(
        &["simulate", "paper-cloth-5", "--stiffness", "1e7", "--frames", "50", "--out", "run.csv"],
        dir.path(),
        3,
        &["diverged at step", "particle"],
    );
    assert!(err.contains("paper-cloth-5"), "{err}");
    assert!(files_in(dir.path()).is_empty(), "left {:?}", files_in(dir.path()));
    // An existing file is left untouched.
    std::fs::write(dir.path().join("run.csv"), "old").unwrap();
    fails(&["simulate", "paper-cloth-5", "--stiffness", "1e7", "--out", "run.csv"], dir.path(), 3, &["diverged"]);
    assert_eq!(std::fs::read_to_string(dir.path().join("run.csv")).unwrap(), "old");
    assert_eq!(files_in(dir.path()), vec!["run.csv"]);
}

#[test]
fn guard_flags_change_the_verdict() {
    let dir = tempfile::tempdir().unwrap();
    // Explicit Euler on the undamped spring gains energy; an energy bound stops it.
    fails(
        &["simulate", "spring1d", "--integrator", "explicit-euler", "--max-energy-gain", "1"],
        dir.path(),
        3,
        &["total energy rose", "particle 1"],
    );
    fails(&["simulate", "spring1d", "--max-speed", "0.1"], dir.path(), 3, &["particle 1 moves at"]);
    fails(&["simulate", "spring1d", "--max-stretch", "-2"], dir.path(), 1, &["invalid --max-stretch = -2"]);
    let o = regcloth(
        &[
            "simulate",
            "paper-cloth-5",
            "--stiffness",
            "1e7",
            "--frames",
            "2",
            "--max-stretch",
            "inf",
            "--max-speed",
            "inf",
        ],
        dir.path(),
    );
    // With every bound off the run goes on until a value is non-finite, or completes.
    assert!(matches!(o.status.code(), Some(0) | Some(3)), "{}", stderr(&o));
}

#[test]
fn bad_values_on_the_command_line_name_the_field_and_value() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fails(&["simulate", "spring1d", "--stiffness", "-1"], d, 1, &["stiffness = -1"]);
    fails(&["simulate", "spring1d", "--damping", "-0.5"], d, 1, &["damping = -0.5"]);
    fails(&["simulate", "spring1d", "--dt", "0"], d, 1, &["dt = 0"]);
    fails(&["simulate", "spring1d", "--dt", "-1e-3"], d, 1, &["dt = -0.001"]);
    fails(&["simulate", "spring1d", "--substeps", "0"], d, 1, &["substeps = 0"]);
    fails(&["simulate", "spring1d", "--duration", "-2"], d, 1, &["duration = -2"]);
    fails(&["simulate", "spring1d", "--frames", "-3"], d, 2, &["'-3'", "--frames"]);
    fails(&["simulate", "spring1d", "--stiffness", "stiff"], d, 2, &["'stiff'", "--stiffness"]);
    fails(&["simulate", "spring1d", "--integrator", "rk4"], d, 2, &["rk4", "semi-implicit-euler"]);
    fails(&["simulate", "spring1d", "--frames", "2", "--duration", "1"], d, 2, &["--duration"]);
    fails(&["simulate", "spring1d", "--bogus"], d, 2, &["--bogus"]);
}

#[test]
fn bad_scene_files_name_the_field_and_value() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = scene::builtin::paper_cloth(5).to_toml();
    let write = |name: &str, text: &str| std::fs::write(d.join(name), text).unwrap();
    write("unknown.toml", &base.replace("mass = 1.0", "mass = 1.0\nweight = 2.0"));
    fails(&["simulate", "unknown.toml"], d, 1, &["unknown.toml", "unknown field `weight`"]);
    write("malformed.toml", &base.replace("[cloth]", "[cloth"));
    fails(&["simulate", "malformed.toml"], d, 1, &["malformed.toml", "line"]);
    write("mass.toml", &base.replace("mass = 1.0", "mass = -1.0"));
    fails(&["simulate", "mass.toml"], d, 1, &["cloth.mass = -1"]);
    write("stiff.toml", &base.replace("stiffness = 100.0", "stiffness = -100.0"));
    fails(&["simulate", "stiff.toml"], d, 1, &["cloth.stiffness = -100"]);
    write("dt.toml", &base.replace("dt = 0.01", "dt = 0.0"));
    fails(&["simulate", "dt.toml"], d, 1, &["dt = 0"]);
    write("width.toml", &base.replace("width = 5", "width = 1"));
    fails(&["simulate", "width.toml"], d, 1, &["cloth.width = 1"]);
    write("height.toml", &base.replace("height = 5", "height = 0"));
    fails(&["scenes", "--dump", "height.toml"], d, 1, &["cloth.height = 0"]);
    write("index.toml", &format!("{base}\n[[forces]]\nparticle = 25\nforce = [0.0, 1.0, 0.0]\n"));
    fails(&["simulate", "index.toml"], d, 1, &["forces[0].particle = 25", "25 particles"]);
    write("pin.toml", &format!("{base}\n[[pins]]\nparticle = 99\n"));
    fails(&["simulate", "pin.toml"], d, 1, &["pins[0].particle = 99"]);
    fails(&["simulate", "missing.toml"], d, 1, &["missing.toml", "no such file"]);
    fails(&["simulate", "dir/missing.toml"], d, 1, &["dir/missing.toml"]);
    fails(&["simulate", "no-such-scene"], d, 1, &["unknown scene 'no-such-scene'"]);
    assert_eq!(files_in(d).iter().filter(|f| f.ends_with(".csv") || f.ends_with(".tmp")).count(), 0);
}

#[test]
fn pinned_position_from_a_scene_file_is_honoured() {
    let dir = tempfile::tempdir().unwrap();
    let base = scene::builtin::paper_cloth(5).to_toml().replace("pins = \"top-row\"", "pins = \"none\"");
    let text = format!("{base}\n[[pins]]\nparticle = 0\nposition = [1.0, 0.5, 0.0]\n\n[[pins]]\nparticle = 4\nposition = [3.0, 0.5, 0.0]\n");
    std::fs::write(dir.path().join("sag.toml"), text).unwrap();
    let o = regcloth(&["simulate", "sag.toml", "--frames", "5", "--out", "sag.csv"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let t = Trajectory::load_csv(&dir.path().join("sag.csv"), Topology::Points).unwrap();
    for f in 0..t.frames() {
        assert_eq!(t.frame(f)[0], glam::DVec3::new(1.0, 0.5, 0.0));
        assert_eq!(t.frame(f)[4], glam::DVec3::new(3.0, 0.5, 0.0));
    }
}

/// `--threads N` runs on N threads: the same trajectory, bit for bit, whatever N, and the
/// divergence found at the same step; 0 is refused by the parser, naming the flag.
#[test]
fn threads_flag_gives_the_same_bits_on_any_count() {
    let dir = tempfile::tempdir().unwrap();
    for threads in ["1", "2", "3"] {
        let out = format!("run-{threads}.csv");
        let o =
            regcloth(&["simulate", "cloth-48x40", "--frames", "5", "--threads", threads, "--out", &out], dir.path());
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(stdout(&o).contains(&format!("threads          {threads}\n")), "{}", stdout(&o));
    }
    let read = |t: &str| std::fs::read(dir.path().join(format!("run-{t}.csv"))).unwrap();
    assert_eq!(read("1"), read("2"));
    assert_eq!(read("1"), read("3"));
    let diverged: Vec<String> = ["1", "2"]
        .iter()
        .map(|t| {
            let args = ["simulate", "cloth-48x40", "--stiffness", "1e7", "--frames", "50", "--threads", t];
            let err = fails(&args, dir.path(), 3, &["diverged at step"]);
            err.lines().next().unwrap_or_default().to_owned()
        })
        .collect();
    assert_eq!(diverged[0], diverged[1]);
    fails(&["simulate", "cloth-48x40", "--threads", "0"], dir.path(), 2, &["--threads", "'0'"]);
}

/// A standard output that cannot be written (here `/dev/full`, a full disk) is an error that
/// names it, exit code 1, not a panic.
#[cfg(target_os = "linux")]
#[test]
fn a_full_stdout_is_an_error_not_a_panic() {
    let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") else { return };
    for args in [
        &["scenes"][..],
        &["scenes", "--dump", "paper-cloth-5"],
        &["simulate", "spring1d", "--frames", "2"],
        &["reproduce", "--dump-config"],
    ] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_regcloth"))
            .args(args)
            .env_remove("RUST_BACKTRACE")
            .stdout(full.try_clone().unwrap())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains("error: writing to standard output"), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

/// A bad export flag or output path fails before the run: nothing is written, not even the
/// outputs that were fine.
#[test]
fn bad_outputs_fail_before_the_run_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("a-dir")).unwrap();
    let cases: [(&[&str], &str); 5] = [
        (&["--out", "o.csv", "--gif", "g.gif", "--fps", "0"], "invalid fps = 0"),
        (&["--out", "o.csv", "--png", "p.png", "--png-frame", "500"], "invalid --png-frame 500: the run has 11 frames"),
        (&["--out", "a-dir"], "--out: a-dir: a directory, not a regular file"),
        (&["--out", "o.csv", "--glb", "a-dir"], "--glb: a-dir: a directory"),
        (&["--out", "o.csv", "--gif", "g.gif", "--color-by", "distance"], "--color-by distance: needs two runs"),
    ];
    for (flags, expected) in cases {
        let mut args = vec!["simulate", "paper-cloth-5", "--frames", "10"];
        args.extend_from_slice(flags);
        let out = regcloth(&args, dir.path());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{flags:?}: {err}");
        assert!(err.contains(expected), "{flags:?}: {err}");
        assert!(!err.contains("simulate: "), "{flags:?}: the run started: {err}");
        let mut left: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(left, ["a-dir"], "{flags:?}");
    }
}

/// SIGTERM (what `timeout` and `kill` send) during `simulate --out` stops between frames:
/// exit code 143, and neither the output nor its temporary file is left.
#[cfg(unix)]
#[test]
fn a_terminated_simulate_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_regcloth"))
        .args(["simulate", "paper-cloth-5", "--frames", "100000000", "--out", "run.csv"])
        .current_dir(dir.path())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the run is writing its temporary file.
    let writing = || files_in(dir.path()).iter().any(|f| f.ends_with(".tmp"));
    let start = std::time::Instant::now();
    while !writing() && start.elapsed() < std::time::Duration::from_secs(20) {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(writing(), "the run never started writing");
    std::thread::sleep(std::time::Duration::from_millis(200));
    // SAFETY: sends a signal to our own child process.
    assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) }, 0);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(143), "{err}");
    assert!(err.contains("interrupted by signal 15"), "{err}");
    assert!(files_in(dir.path()).is_empty(), "left {:?}", files_in(dir.path()));
}
