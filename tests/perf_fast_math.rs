//! The opt-in fast spring-force formula (`Precision::Fast`, `u = d · (1/|d|)`) of the
//! semi-implicit Euler stepper.
//!
//! It is no longer bit-identical to the exact reference, so these tests check that it stays
//! within round-off of it over a long run, that it really is a different formula, and that it
//! keeps every bit-identity the exact stepper has: any number of threads, either strategy,
//! plain or vector kernels.

mod common;
use common::{assert_same, bits, moving_cloth, run};

use glam::DVec3;
use regcloth::stepper::{Precision, SemiImplicitEuler, Stepper, Strategy};

/// Diagonal of the bounding box of the positions, m.
fn size(x: &[DVec3]) -> f64 {
    let lo = x.iter().fold(DVec3::splat(f64::INFINITY), |a, &b| a.min(b));
    let hi = x.iter().fold(DVec3::splat(f64::NEG_INFINITY), |a, &b| a.max(b));
    (hi - lo).length()
}

fn fast(strategy: Strategy) -> SemiImplicitEuler {
    SemiImplicitEuler::with_strategy(strategy).with_precision(Precision::Fast)
}

#[test]
fn exact_is_the_default_and_fast_has_its_own_name() {
    assert_eq!(SemiImplicitEuler::default().precision(), Precision::Exact);
    assert_eq!(SemiImplicitEuler::with_strategy(Strategy::PerSpring).precision(), Precision::Exact);
    assert_eq!(SemiImplicitEuler::fast().precision(), Precision::Fast);
    assert_eq!(SemiImplicitEuler::default().name(), "msm-semi-implicit");
    assert_eq!(SemiImplicitEuler::fast().name(), "msm-semi-implicit-fast");
}

#[test]
fn fast_agrees_with_exact_to_round_off_over_200_steps() {
    for name in ["warp-cloth-32", "paper-cloth-5"] {
        let (sys, dt) = moving_cloth(name);
        let exact = run(SemiImplicitEuler::default(), sys.clone(), dt, 200, 1);
        let quick = run(SemiImplicitEuler::fast(), sys.clone(), dt, 200, 1);
        let scale = size(&sys.particles.position);
        assert!(scale > 0.0, "{name}: empty cloth");
        let dx = exact.particles.position.iter().zip(&quick.particles.position).map(|(a, b)| (*a - *b).length());
        let max = dx.fold(0.0, f64::max);
        eprintln!("{name}: max |Δx| after 200 steps = {max:e} m, cloth size {scale} m");
        assert!(max.is_finite() && max < 1e-12 * scale, "{name}: max |Δx| = {max:e} m, cloth size {scale} m");
        let moved =
            exact.particles.position.iter().zip(&sys.particles.position).any(|(a, b)| (*a - *b).length() > 1e-6);
        assert!(moved, "{name}: nothing moved");
        // And the fast formula is really another formula: it rounds differently somewhere.
        assert_ne!(bits(&exact.particles.position), bits(&quick.particles.position), "{name}: fast == exact bits");
    }
}

#[test]
fn fast_is_the_same_for_both_strategies_and_both_kernel_forms() {
    for name in ["warp-cloth-32", "paper-cloth-5", "rope-10"] {
        let (sys, dt) = moving_cloth(name);
        let reference = run(fast(Strategy::PerSpring).plain_kernels(), sys.clone(), dt, 60, 1);
        for (label, stepper) in [
            ("per-spring", fast(Strategy::PerSpring)),
            ("per-particle", fast(Strategy::PerParticle)),
            ("per-particle plain", fast(Strategy::PerParticle).plain_kernels()),
            ("auto", SemiImplicitEuler::fast()),
        ] {
            let out = run(stepper, sys.clone(), dt, 60, 2);
            assert_same(&out, &reference, &format!("{name}, {label} vs per-spring plain"));
        }
    }
}

/// Heavy: a 256² cloth (96×80 in debug builds), large enough for many parallel chunks.
#[test]
fn fast_is_bit_identical_on_1_2_and_4_threads() {
    let (sys, dt) = moving_cloth(if cfg!(debug_assertions) { "cloth-96x80" } else { "cloth-256x256" });
    for (label, strategy) in
        [("per-spring", Strategy::PerSpring), ("per-particle", Strategy::PerParticle), ("auto", Strategy::Auto)]
    {
        let one = run(fast(strategy), sys.clone(), dt, 20, 1);
        for threads in [2, 4] {
            let many = run(fast(strategy), sys.clone(), dt, 20, threads);
            assert_same(&many, &one, &format!("fast {label}, {threads} threads vs 1"));
        }
    }
}
