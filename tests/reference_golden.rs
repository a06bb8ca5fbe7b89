//! Golden runs: fixed scenes whose recorded trajectories are stored in `tests/golden/` and
//! compared to 1e-12 m.
//!
//! The stored files are trajectory CSVs (`frame,particle,x,y,z`, see
//! [`regcloth::Trajectory`]). After an intended change of the reference results, regenerate
//! them with
//!
//! ```text
//! REGCLOTH_BLESS=1 cargo test --release --test reference_golden
//! ```
//!
//! and review the diff of `tests/golden/` before committing it.

use regcloth::scene;
use regcloth::stepper::Integrator;
use regcloth::system::Topology;
use regcloth::{Simulation, Trajectory};
use std::path::PathBuf;

/// Tolerance on every coordinate, m.
const TOLERANCE: f64 = 1e-12;

fn golden_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden").join(name)
}

fn blessing() -> bool {
    std::env::var_os("REGCLOTH_BLESS").is_some_and(|v| v == "1")
}

/// Runs `scene` for `frames` frames of `steps_per_frame` steps and compares the recorded
/// trajectory with `tests/golden/{file}`.
fn check_golden(scene_name: &str, integrator: Integrator, frames: usize, steps_per_frame: usize, file: &str) {
    let spec = scene::load(scene_name).unwrap();
    let system = spec.build().unwrap();
    let topology = system.topology;
    let mut sim = Simulation::new(system, integrator.stepper(), spec.dt).unwrap();
    let run = sim.record(frames, steps_per_frame, |_| {}).unwrap();
    let path = golden_path(file);
    if blessing() {
        run.save_csv(&path).unwrap();
        eprintln!("blessed {}", path.display());
        return;
    }
    let stored = Trajectory::load_csv(&path, topology).unwrap_or_else(|e| {
        panic!("{e}\n(regenerate with REGCLOTH_BLESS=1 cargo test --release --test reference_golden)")
    });
    assert_eq!(stored.frames(), run.frames(), "{file}: frame count");
    assert_eq!(stored.particles, run.particles, "{file}: particle count");
    let mut worst = (0.0_f64, 0usize, 0usize);
    for f in 0..run.frames() {
        for (p, (a, b)) in run.frame(f).iter().zip(stored.frame(f)).enumerate() {
            let d = (*a - *b).abs().max_element();
            if d > worst.0 {
                worst = (d, f, p);
            }
        }
    }
    assert!(
        worst.0 <= TOLERANCE,
        "{file}: frame {} particle {} differs by {:e} m (tolerance {TOLERANCE:e}); if intended, \
         regenerate with REGCLOTH_BLESS=1 cargo test --release --test reference_golden",
        worst.1,
        worst.2,
        worst.0
    );
    // The stored run moves: a golden file of a cloth at rest would prove nothing.
    let moved = run.frame(0).iter().zip(run.last()).map(|(a, b)| a.distance(*b)).fold(0.0, f64::max);
    assert!(moved > 0.1, "{file}: the run barely moves ({moved} m)");
}

#[test]
fn golden_paper_cloth_5_semi_implicit_200_steps() {
    // Frames every 20 steps: frame 10 is the state after 200 steps.
    check_golden("paper-cloth-5", Integrator::SEMI_IMPLICIT_EULER, 10, 20, "paper-cloth-5-semi-implicit-200.csv");
}

#[test]
fn golden_warp_style_cloth_16_semi_implicit_one_second() {
    // Warp's parameters on a 16x16 grid with bend springs: 60 frames of 16 substeps, stored
    // every 10 frames.
    check_golden("cloth-16x16", Integrator::SEMI_IMPLICIT_EULER, 6, 160, "cloth-16x16-semi-implicit-960.csv");
}

#[test]
fn golden_paper_cloth_5_explicit_100_steps() {
    check_golden("paper-cloth-5", Integrator::EXPLICIT_EULER, 5, 20, "paper-cloth-5-explicit-100.csv");
}

#[test]
fn golden_file_topology_is_not_needed_to_read_it() {
    if blessing() {
        return;
    }
    let t = Trajectory::load_csv(&golden_path("paper-cloth-5-semi-implicit-200.csv"), Topology::Points).unwrap();
    assert_eq!((t.frames(), t.particles), (11, 25));
}
