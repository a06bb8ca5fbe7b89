//! `--isa`: every instruction set the CPU has gives the same bits, a set it lacks is refused
//! with the flag named, and `bench` reports the kernels it was limited to.
#![cfg(feature = "cli")]

use regcloth::stepper::isa::{cpu_widest, FLAG_NAMES};
use std::process::Command;

fn regcloth(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_regcloth")).args(args).output().expect("run regcloth")
}

/// Every level up to the CPU's widest, by its flag name.
fn levels_here() -> Vec<&'static str> {
    FLAG_NAMES[..=cpu_widest() as usize].to_vec()
}

#[test]
fn every_instruction_set_gives_the_same_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    // Grids (the stencil) and a rope (the per-spring kernels), each with the reference and both
    // learnt assemblies.
    for scene in ["warp-cloth-32", "rope-10", "paper-cloth-25"] {
        for stepper in [
            &[][..],
            &["--model", "exact", "--assembly", "averaged"],
            &["--model", "exact", "--assembly", "superposed"],
        ] {
            let mut first: Option<Vec<u8>> = None;
            for isa in std::iter::once("auto").chain(levels_here()) {
                let out = dir.path().join(format!("{scene}-{isa}.csv"));
                let mut args = vec!["simulate", scene, "--frames", "4", "--isa", isa, "--out", out.to_str().unwrap()];
                args.extend_from_slice(stepper);
                let run = regcloth(&args);
                assert!(run.status.success(), "{args:?}: {}", String::from_utf8_lossy(&run.stderr));
                let bytes = std::fs::read(&out).unwrap();
                match &first {
                    None => first = Some(bytes),
                    Some(f) => assert!(f == &bytes, "{scene} {stepper:?}: --isa {isa} changed the trajectory"),
                }
            }
        }
    }
}

#[test]
fn a_set_the_cpu_lacks_is_refused_naming_the_flag() {
    if cpu_widest() as usize + 1 >= FLAG_NAMES.len() {
        return; // this CPU has every set
    }
    let lacking = FLAG_NAMES[cpu_widest() as usize + 1];
    let out = regcloth(&["simulate", "rope-5", "--frames", "1", "--isa", lacking]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("invalid isa = ") && err.contains(lacking) && err.contains("at most"), "{err}");
    let out = regcloth(&["simulate", "rope-5", "--isa", "sse9"]);
    assert_eq!(out.status.code(), Some(2), "an unknown name is a usage error");
}

#[test]
fn bench_reports_the_kernels_it_was_limited_to() {
    let out = regcloth(&[
        "bench",
        "--quick",
        "--isa",
        "plain",
        "--scenes",
        "warp-cloth-32",
        "--threads",
        "1",
        "--methods",
        "msm-per-spring",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let line = String::from_utf8_lossy(&out.stdout).lines().find(|l| l.starts_with('{')).unwrap().to_string();
    let v: serde_json::Value = serde_json::from_str(&line).unwrap();
    assert_eq!(v["machine"]["kernels"], "plain");
}
