//! Helpers shared by the bit-identity tests of the fast steppers.
#![allow(dead_code)] // each test file uses a subset

use glam::DVec3;
use regcloth::experiments::bench::thread_pool;
use regcloth::stepper::Stepper;
use regcloth::{scene, System};

/// The bits of every coordinate, for exact comparison.
pub fn bits(v: &[DVec3]) -> Vec<[u64; 3]> {
    v.iter().map(|x| x.to_array().map(f64::to_bits)).collect()
}

/// The scene with a deterministic velocity field, so that every spring is stretched and damped
/// from the first step.
pub fn moving_cloth(name: &str) -> (System, f64) {
    let spec = scene::load(name).unwrap();
    let mut sys = spec.build().unwrap();
    for p in 0..sys.len() {
        if !sys.particles.is_pinned(p) {
            let t = p as f64;
            sys.particles.velocity[p] = 0.3 * DVec3::new((t * 0.37).sin(), (t * 0.11).cos(), (t * 0.73).sin());
        }
    }
    (sys, spec.dt)
}

/// `steps` steps of `stepper` in a dedicated pool of `threads` threads.
pub fn run(mut stepper: impl Stepper, mut sys: System, dt: f64, steps: usize, threads: usize) -> System {
    let pool = thread_pool(threads).unwrap();
    pool.install(|| {
        stepper.prepare(&sys, dt).unwrap();
        for _ in 0..steps {
            stepper.step(&mut sys, dt);
        }
    });
    sys
}

/// Asserts that two states are finite and equal bit for bit.
pub fn assert_same(a: &System, b: &System, what: &str) {
    assert!(a.particles.position.iter().all(|x| x.is_finite()), "{what}: not finite");
    assert_eq!(bits(&a.particles.position), bits(&b.particles.position), "{what}: positions differ");
    assert_eq!(bits(&a.particles.velocity), bits(&b.particles.velocity), "{what}: velocities differ");
}

/// `frames` frames of `substeps` steps each through [`Stepper::steps`], in a dedicated pool of
/// `threads` threads.
pub fn run_frames(
    mut stepper: impl Stepper,
    mut sys: System,
    dt: f64,
    frames: usize,
    substeps: usize,
    threads: usize,
) -> System {
    let pool = thread_pool(threads).unwrap();
    pool.install(|| {
        stepper.prepare(&sys, dt).unwrap();
        for _ in 0..frames {
            stepper.steps(&mut sys, dt, substeps);
        }
    });
    sys
}
