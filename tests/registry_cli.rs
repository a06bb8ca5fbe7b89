//! The stepper registry from the command line: every integrator and assembly it lists is
//! accepted by the flags that choose it, runs a small cloth, and is listed in `--help`.
#![cfg(feature = "cli")]

use regcloth::stepper::{Assembly, Integrator, STEPPERS};
use std::process::Command;

fn regcloth(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_regcloth")).args(args).output().expect("run regcloth")
}

/// The steppers that `compare … --json` ran, reference then candidate.
fn compared_steppers(extra: &[&str]) -> String {
    let mut args = vec!["compare", "paper-cloth-5", "--frames", "2", "--json", "--model", "exact"];
    args.extend_from_slice(extra);
    let out = regcloth(&args);
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    format!("{} {}", v["reference"].as_str().unwrap(), v["candidate"].as_str().unwrap())
}

#[test]
fn every_integrator_and_assembly_runs_under_its_own_name() {
    for integrator in Integrator::all() {
        for assembly in Assembly::all() {
            let ran = compared_steppers(&["--reference", integrator.name(), "--assembly", assembly.name()]);
            assert_eq!(ran, format!("{} {}", integrator.info().name, assembly.info().name));
        }
    }
    for integrator in Integrator::all() {
        let out = regcloth(&["simulate", "paper-cloth-5", "--frames", "2", "--integrator", integrator.name()]);
        assert!(out.status.success(), "{}: {}", integrator.name(), String::from_utf8_lossy(&out.stderr));
    }
}

#[test]
fn help_lists_every_choice_with_its_description() {
    let out = regcloth(&["simulate", "--help"]);
    let help = String::from_utf8_lossy(&out.stdout);
    for info in STEPPERS.iter().filter(|s| !matches!(s.choice, regcloth::stepper::registry::Choice::Variant)) {
        assert!(help.contains(info.description), "simulate --help lacks {}:\n{help}", info.name);
    }
}

#[test]
fn bench_accepts_every_registry_name_and_no_other() {
    let out = regcloth(&["bench", "--methods", "no-such-stepper", "--quick"]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    let err = String::from_utf8_lossy(&out.stderr);
    for info in &STEPPERS {
        assert!(err.contains(info.name), "the error lacks {}: {err}", info.name);
    }
}
