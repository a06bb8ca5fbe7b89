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

/// What a user may do to a system between two frames: here, move every particle and change
/// its velocity a little, differently for each frame `k`.
pub fn nudge(sys: &mut System, k: usize) {
    for p in 0..sys.len() {
        let t = (p + 31 * k) as f64;
        sys.particles.position[p] += 1e-3 * DVec3::new((t * 0.19).sin(), (t * 0.53).cos(), 0.5);
        sys.particles.velocity[p] *= 0.5;
    }
}

/// [`run_frames`] with [`nudge`] before every frame but the first (through [`Stepper::steps`]
/// when `framed`, single steps otherwise).
pub fn run_nudged_frames(
    mut stepper: impl Stepper,
    mut sys: System,
    dt: f64,
    frames: usize,
    substeps: usize,
    threads: usize,
    framed: bool,
) -> System {
    let pool = thread_pool(threads).unwrap();
    pool.install(|| {
        stepper.prepare(&sys, dt).unwrap();
        for k in 0..frames {
            if k > 0 {
                nudge(&mut sys, k);
            }
            if framed {
                stepper.steps(&mut sys, dt, substeps);
            } else {
                for _ in 0..substeps {
                    stepper.step(&mut sys, dt);
                }
            }
        }
    });
    sys
}
