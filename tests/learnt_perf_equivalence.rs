//! The fast learnt-spring steppers against their simple per-particle references, and against
//! themselves on 1, 2 and 4 threads.
//!
//! Both claims are bit-identity: the fast kernels evaluate the simple path's formulas with the
//! same operations in the same order (one evaluation per spring is exact, see
//! `src/stepper/learnt_kernels.rs`), and every per-particle sum runs in adjacency order
//! whatever thread computes it.

mod common;
use common::{assert_same, bits, run, run_frames, run_nudged_frames};

use glam::DVec3;
use regcloth::learning::{LinearSpring, SpringModel, TrainingFrame};
use regcloth::stepper::{
    LearntAveraged, LearntSuperposed, SimpleLearntAveraged, SimpleLearntSuperposed, Stepper, Strategy,
};
use regcloth::System;

/// A cloth in motion with a deterministic velocity field and an external force on some
/// particles, so that every spring is stretched and damped and every term is exercised.
fn moving(name: &str) -> (System, f64) {
    let (mut sys, dt) = common::moving_cloth(name);
    for p in (0..sys.len()).step_by(7) {
        if sys.particles.is_pinned(p) {
            continue;
        }
        let t = p as f64;
        sys.particles.external_force[p] = DVec3::new(0.01, -0.02, 0.005 * (t * 0.3).cos());
    }
    (sys, dt)
}

/// The exact model of the system's first spring, trained at rest length 0.7 (not the scene's),
/// on a mass unlike the scene's, so that the rest-length and mass scalings are exercised.
fn model(sys: &System, dt: f64) -> LinearSpring {
    let sp = &sys.springs;
    let frame = TrainingFrame { dt, mass: 0.8, rest_length: 0.7 };
    let mut m = LinearSpring::analytic(sp.stiffness[0], sp.damping[0], frame);
    m.coefficients[0][0] = 1e-5; // an intercept, as a noisy fit has
    m.coefficients[1][0] = -2e-5;
    m
}

/// A nonlinear model (not affine): the generic kernels.
#[derive(Debug, Clone, Copy)]
struct Cubic(LinearSpring);

impl SpringModel for Cubic {
    fn predict(&self, e: f64, v: f64) -> [f64; 2] {
        let [de, dv] = self.0.predict(e, v);
        [de - 0.1 * e * e * e, dv + 0.3 * e * e * v]
    }
    fn frame(&self) -> TrainingFrame {
        self.0.frame
    }
}

fn superposed_variants<M: SpringModel + Clone>(m: &M) -> Vec<(&'static str, LearntSuperposed<M>)> {
    let s = |st| LearntSuperposed::with_strategy(m.clone(), st);
    vec![
        ("auto", LearntSuperposed::new(m.clone())),
        ("stencil", s(Strategy::Stencil)),
        ("stencil plain", s(Strategy::Stencil).plain_kernels()),
        ("per-spring", s(Strategy::PerSpring)),
        ("per-particle", s(Strategy::PerParticle)),
        ("per-spring plain", s(Strategy::PerSpring).plain_kernels()),
        ("per-particle plain", s(Strategy::PerParticle).plain_kernels()),
    ]
}

fn averaged_variants<M: SpringModel + Clone>(m: &M) -> Vec<(&'static str, LearntAveraged<M>)> {
    let s = |st| LearntAveraged::with_strategy(m.clone(), st);
    vec![
        ("auto", LearntAveraged::new(m.clone())),
        ("stencil", s(Strategy::Stencil)),
        ("stencil plain", s(Strategy::Stencil).plain_kernels()),
        ("per-spring", s(Strategy::PerSpring)),
        ("per-particle", s(Strategy::PerParticle)),
        ("per-spring plain", s(Strategy::PerSpring).plain_kernels()),
        ("per-particle plain", s(Strategy::PerParticle).plain_kernels()),
    ]
}

/// The stencil variants run only on the grid scenes (the rope has no stencil).
fn grid_only(scene: &str, variant: &str) -> bool {
    scene != "rope-10" || !variant.starts_with("stencil")
}

const SCENES: [&str; 4] = ["paper-cloth-25", "warp-cloth-32", "rope-10", "cloth-37x23"];

#[test]
fn fast_superposed_equals_simple_bit_for_bit() {
    for name in SCENES {
        let (sys, dt) = moving(name);
        let m = model(&sys, dt);
        let reference = run(SimpleLearntSuperposed::new(m), sys.clone(), dt, 40, 1);
        assert_ne!(bits(&reference.particles.position), bits(&sys.particles.position), "{name}: nothing moved");
        for (what, stepper) in superposed_variants(&m).into_iter().filter(|v| grid_only(name, v.0)) {
            assert_same(&run(stepper, sys.clone(), dt, 40, 1), &reference, &format!("{name} superposed {what}"));
        }
        let cubic = Cubic(m);
        let reference = run(SimpleLearntSuperposed::new(cubic), sys.clone(), dt, 40, 1);
        for (what, stepper) in superposed_variants(&cubic).into_iter().filter(|v| grid_only(name, v.0)) {
            assert_same(&run(stepper, sys.clone(), dt, 40, 1), &reference, &format!("{name} superposed cubic {what}"));
        }
    }
}

#[test]
fn fast_averaged_equals_simple_bit_for_bit() {
    for name in SCENES {
        let (sys, dt) = moving(name);
        let m = model(&sys, dt);
        let reference = run(SimpleLearntAveraged::new(m), sys.clone(), dt, 40, 1);
        assert_ne!(bits(&reference.particles.position), bits(&sys.particles.position), "{name}: nothing moved");
        for (what, stepper) in averaged_variants(&m).into_iter().filter(|v| grid_only(name, v.0)) {
            assert_same(&run(stepper, sys.clone(), dt, 40, 1), &reference, &format!("{name} averaged {what}"));
        }
        let cubic = Cubic(m);
        let reference = run(SimpleLearntAveraged::new(cubic), sys.clone(), dt, 40, 1);
        for (what, stepper) in averaged_variants(&cubic).into_iter().filter(|v| grid_only(name, v.0)) {
            assert_same(&run(stepper, sys.clone(), dt, 40, 1), &reference, &format!("{name} averaged cubic {what}"));
        }
    }
}

/// warp-cloth-64 has 4096 particles and about 24 000 springs: several particle and spring
/// chunks, so 2 and 4 threads really split the work.
#[test]
fn fast_learnt_steppers_are_bit_identical_on_1_2_and_4_threads() {
    let (sys, dt) = moving("warp-cloth-64");
    let m = model(&sys, dt);
    for (what, _) in superposed_variants(&m) {
        let one = run(superposed_variants(&m).into_iter().find(|v| v.0 == what).unwrap().1, sys.clone(), dt, 10, 1);
        for threads in [2, 4] {
            let many =
                run(superposed_variants(&m).into_iter().find(|v| v.0 == what).unwrap().1, sys.clone(), dt, 10, threads);
            assert_same(&many, &one, &format!("superposed {what}, {threads} threads"));
        }
    }
    for (what, _) in averaged_variants(&m) {
        let one = run(averaged_variants(&m).into_iter().find(|v| v.0 == what).unwrap().1, sys.clone(), dt, 10, 1);
        for threads in [2, 4] {
            let many =
                run(averaged_variants(&m).into_iter().find(|v| v.0 == what).unwrap().1, sys.clone(), dt, 10, threads);
            assert_same(&many, &one, &format!("averaged {what}, {threads} threads"));
        }
    }
    // And the simple references agree with the fast ones on the large scene too.
    let reference = run(SimpleLearntSuperposed::new(m), sys.clone(), dt, 10, 2);
    assert_same(&run(LearntSuperposed::new(m), sys.clone(), dt, 10, 4), &reference, "superposed vs simple");
    let reference = run(SimpleLearntAveraged::new(m), sys.clone(), dt, 10, 2);
    assert_same(&run(LearntAveraged::new(m), sys.clone(), dt, 10, 4), &reference, "averaged vs simple");
}

/// A step on a system of another shape than the prepared one rebuilds the layout, as the
/// reference stepper does, instead of reading out of bounds.
#[test]
fn stepping_an_unprepared_system_rebuilds_the_layout() {
    let (small, dt) = moving("rope-10");
    let (big, _) = moving("warp-cloth-32");
    let m = model(&big, dt);
    let mut fast = LearntSuperposed::new(m);
    fast.prepare(&small, dt).unwrap();
    let mut a = big.clone();
    let mut b = big.clone();
    let mut simple = SimpleLearntSuperposed::new(m);
    simple.prepare(&b, dt).unwrap();
    for _ in 0..5 {
        fast.step(&mut a, dt);
        simple.step(&mut b, dt);
    }
    assert_same(&a, &b, "superposed after re-layout");
    let mut fast = LearntAveraged::new(m);
    fast.prepare(&small, dt).unwrap();
    let mut a = big.clone();
    let mut b = big;
    let mut simple = SimpleLearntAveraged::new(m);
    simple.prepare(&b, dt).unwrap();
    for _ in 0..5 {
        fast.step(&mut a, dt);
        simple.step(&mut b, dt);
    }
    assert_same(&a, &b, "averaged after re-layout");
}

/// Frames of [`Stepper::steps`] (threads kept for a frame) against single steps on one
/// thread, for the stencil forms of both assemblies.
#[test]
fn learnt_frames_of_steps_equal_single_steps_bit_for_bit() {
    for name in ["warp-cloth-32", "warp-cloth-64"] {
        let (sys, dt) = moving(name);
        let m = model(&sys, dt);
        let sup = run(LearntSuperposed::new(m), sys.clone(), dt, 3 * 7, 1);
        let avg = run(LearntAveraged::new(m), sys.clone(), dt, 3 * 7, 1);
        for threads in [1, 2, 4] {
            let framed = run_frames(LearntSuperposed::new(m), sys.clone(), dt, 3, 7, threads);
            assert_same(&framed, &sup, &format!("{name} superposed, {threads} threads"));
            let framed = run_frames(LearntAveraged::new(m), sys.clone(), dt, 3, 7, threads);
            assert_same(&framed, &avg, &format!("{name} averaged, {threads} threads"));
        }
    }
}

/// A frame starts from the state the caller left, whatever it changed since the last frame
/// (see `tests/perf_equivalence.rs`), for both assemblies.
#[test]
fn learnt_frames_start_from_the_state_changed_since_the_last_one() {
    for name in ["warp-cloth-32", "warp-cloth-64"] {
        let (sys, dt) = moving(name);
        let m = model(&sys, dt);
        let sup = run_nudged_frames(LearntSuperposed::new(m), sys.clone(), dt, 3, 5, 1, false);
        let avg = run_nudged_frames(LearntAveraged::new(m), sys.clone(), dt, 3, 5, 1, false);
        for threads in [1, 2] {
            let framed = run_nudged_frames(LearntSuperposed::new(m), sys.clone(), dt, 3, 5, threads, true);
            assert_same(&framed, &sup, &format!("{name} superposed, {threads} threads"));
            let framed = run_nudged_frames(LearntAveraged::new(m), sys.clone(), dt, 3, 5, threads, true);
            assert_same(&framed, &avg, &format!("{name} averaged, {threads} threads"));
        }
    }
}
