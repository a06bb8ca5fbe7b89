//! Outputs checked before the run, written all together or not at all, with temporary files
//! named after their target and removed when stale; runs stopped by a signal within a frame;
//! limits on a run's size that name the flag.

#![cfg(feature = "cli")]

use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn regcloth(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_regcloth")).current_dir(dir).args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn an_unwritable_output_fails_before_the_run_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("afile"), "x").unwrap();
    // A folder below a regular file cannot be created, even by root.
    for flag in ["--gif", "--png", "--glb", "--html"] {
        let start = Instant::now();
        let ok = if flag == "--png" { ["--gif", "ok.gif"] } else { ["--png", "ok.png"] };
        let o = regcloth(dir.path(), &["simulate", "paper-cloth-5", "--out", "ok.csv", ok[0], ok[1], flag, "afile/x"]);
        assert_eq!(o.status.code(), Some(1), "{flag}: {}", stderr(&o));
        assert!(stderr(&o).contains(flag), "{flag}: {}", stderr(&o));
        assert!(!stderr(&o).contains("simulate: "), "{flag}: the run started: {}", stderr(&o));
        assert!(start.elapsed() < Duration::from_secs(60));
        assert_eq!(names(dir.path()), ["afile"], "{flag}");
    }
    let o = regcloth(dir.path(), &["simulate", "paper-cloth-5", "--obj", "afile/objs"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("--obj"), "{}", stderr(&o));
    let o = regcloth(dir.path(), &["reproduce", "--out", "afile/report"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("--out") && stderr(&o).contains("not a folder"), "{}", stderr(&o));
    assert_eq!(names(dir.path()), ["afile"]);
}

#[cfg(target_os = "linux")]
#[test]
fn out_in_proc_names_the_folder_that_refuses_files() {
    let dir = tempfile::tempdir().unwrap();
    let o = regcloth(dir.path(), &["simulate", "paper-cloth-5", "--out", "/proc/version"]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(e.contains("--out: /proc/version: cannot create a file in the folder /proc"), "{e}");
    assert!(!e.contains(".tmp") && !e.contains("regcloth-probe"), "{e}");
}

#[test]
fn a_diverged_run_leaves_none_of_its_outputs() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("old.csv"), "old").unwrap();
    let args = [
        "simulate",
        "paper-cloth-5",
        "--integrator",
        "explicit-euler",
        "--max-energy-gain",
        "10",
        "--out",
        "old.csv",
        "--png",
        "p.png",
        "--obj",
        "objs",
    ];
    let o = regcloth(dir.path(), &args);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert_eq!(names(dir.path()), ["old.csv"]);
    assert_eq!(std::fs::read_to_string(dir.path().join("old.csv")).unwrap(), "old");
}

#[test]
fn every_output_of_a_successful_run_appears_and_no_temporary_stays() {
    let dir = tempfile::tempdir().unwrap();
    let o = regcloth(
        dir.path(),
        &[
            "simulate",
            "paper-cloth-5",
            "--frames",
            "20",
            "--out",
            "a.csv",
            "--png",
            "a.png",
            "--glb",
            "a.glb",
            "--obj",
            "objs",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(names(dir.path()), ["a.csv", "a.glb", "a.png", "objs"]);
    assert!(names(&dir.path().join("objs")).iter().all(|n| n.starts_with("frame_") && n.ends_with(".obj")));
}

#[cfg(target_os = "linux")]
#[test]
fn a_stale_temporary_of_a_dead_process_is_removed_by_the_next_write() {
    let dir = tempfile::tempdir().unwrap();
    // A process id that is not running: a child that has exited and been waited for.
    let mut child = Command::new("true").spawn().unwrap();
    let dead = child.id();
    child.wait().unwrap();
    let stale = dir.path().join(format!(".big.csv.regcloth-{dead}.tmp"));
    let live = dir.path().join(format!(".big.csv.regcloth-{}.tmp", std::process::id()));
    let other = dir.path().join(format!(".other.csv.regcloth-{dead}.tmp"));
    for p in [&stale, &live, &other] {
        std::fs::write(p, "partial").unwrap();
    }
    let stale_random = dir.path().join(format!(".big.csv.regcloth-{dead}-Ab12Cd.tmp"));
    let stale_backup = dir.path().join(format!(".big.csv.regcloth-{dead}.bak"));
    for p in [&stale_random, &stale_backup] {
        std::fs::write(p, "partial").unwrap();
    }
    regcloth::io::write_bytes_atomic(&dir.path().join("big.csv"), b"done").unwrap();
    assert!(!stale_random.exists() && !stale_backup.exists());
    assert!(!stale.exists(), "the dead writer's file is removed");
    assert!(live.exists(), "a running writer's file is kept");
    assert!(other.exists(), "another target's file is kept");
    assert_eq!(std::fs::read(dir.path().join("big.csv")).unwrap(), b"done");
}

#[cfg(unix)]
#[test]
fn sigterm_stops_a_frame_of_a_billion_substeps_within_seconds() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_regcloth"))
        .current_dir(dir.path())
        .args(["simulate", "rope-5", "--substeps", "1000000000", "--frames", "2", "--allow-large", "--out", "o.csv"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(700));
    // SAFETY: sends a signal to the child this test started.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let sent = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(sent.elapsed() < Duration::from_secs(10), "SIGTERM not honoured within a frame");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.code(), Some(143));
    assert!(names(dir.path()).is_empty(), "{:?}", names(dir.path()));
}

#[test]
fn limits_name_the_flag_and_allow_large_lifts_them() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[(&[&str], &str)] = &[
        (&["simulate", "paper-cloth-5", "--frames", "1000000000000"], "--frames 1000000000000"),
        (&["simulate", "paper-cloth-5", "--substeps", "4294967296", "--frames", "1"], "--substeps 4294967296"),
        (&["simulate", "paper-cloth-5", "--size", "8000x8000", "--png", "x.png"], "--size 8000x8000"),
        (&["simulate", "cloth-4096x4096", "--frames", "1"], "16777216 particles"),
        // With an export both runs are recorded, and their memory is bounded; without one the
        // comparison streams, and only the number of frames is.
        (
            &["compare", "paper-cloth-5", "--model", "exact", "--frames", "1000000000", "--gif", "c.gif"],
            "--frames 1000000000",
        ),
        (&["compare", "paper-cloth-5", "--model", "exact", "--frames", "2000000000"], "--frames 2000000000"),
        (&["simulate", "warp-cloth-128", "--frames", "900000", "--png", "x.png"], "--frames 900000"),
        (&["render", "x.csv", "--png", "x.png", "--size", "4097x16"], "--size 4097x16"),
    ];
    for (args, named) in cases {
        let start = Instant::now();
        let o = regcloth(dir.path(), args);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(named) && stderr(&o).contains("--allow-large"), "{args:?}: {}", stderr(&o));
        assert!(start.elapsed() < Duration::from_secs(30), "{args:?} is refused before the work");
    }
    assert!(names(dir.path()).is_empty());
    let o = regcloth(dir.path(), &["simulate", "rope-5", "--substeps", "200000", "--frames", "1", "--allow-large"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn size_and_fps_limits_are_the_same_in_every_command_and_in_help() {
    let dir = tempfile::tempdir().unwrap();
    for cmd in ["simulate", "compare", "render"] {
        let o = regcloth(dir.path(), &[cmd, "--help"]);
        let help = String::from_utf8_lossy(&o.stdout);
        assert!(help.contains("16-4096 (up to 8192 with --allow-large)"), "{cmd}: {help}");
        assert!(help.contains("0 < FPS <= 100"), "{cmd}: {help}");
    }
    let o = regcloth(dir.path(), &["view", "--help"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("0 < FPS <= 100"));
    std::fs::write(dir.path().join("t.csv"), "frame,particle,x,y,z\n0,0,0,0,0\n0,1,1,0,0\n").unwrap();
    for args in [
        &["view", "t.csv", "--out", "v.html", "--fps", "200"][..],
        &["render", "t.csv", "--gif", "g.gif", "--fps", "200"],
    ] {
        let o = regcloth(dir.path(), args);
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        assert!(stderr(&o).contains("--fps 200") || stderr(&o).contains("fps = 200"), "{args:?}: {}", stderr(&o));
    }
}
