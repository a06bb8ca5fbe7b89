//! Properties that hold for any valid scene, checked on random cloths (proptest): translation
//! and rotation invariance of a step, momentum conservation of a free cloth, the same bits on
//! any thread count, and save → load round trips of scene files and trajectories (model files'
//! round trips are in `tests/learning.rs`).

use glam::{DMat3, DVec3};
use proptest::prelude::*;
use regcloth::scene::SceneSpec;
use regcloth::stepper::Integrator;
use regcloth::{Simulation, System, Topology, Trajectory};

/// A random small cloth scene: its size, spring sets, parameters and pins, within the bounds of
/// a stable semi-implicit step (k Δt² / m ≤ 0.25).
fn cloth_scene() -> impl Strategy<Value = SceneSpec> {
    cloth_scene_sized(2..7)
}

/// [`cloth_scene`] with a width and height in `sides`.
fn cloth_scene_sized(sides: std::ops::Range<usize>) -> impl Strategy<Value = SceneSpec> {
    (sides.clone(), sides, 1.0f64..500.0, 0.0f64..3.0, 0.2f64..2.0, 0usize..3, 0usize..4, 0.0f64..15.0).prop_map(
        |(w, h, k, c, mass, sets, pins, g)| {
            let springs = ["[\"structural\"]", "[\"structural\", \"shear\"]", "[\"structural\", \"shear\", \"bend\"]"];
            let pins = ["\"none\"", "\"top-row\"", "\"top-corners\"", "{ list = [0] }"][pins];
            let dt = (0.25 * mass / k).sqrt().min(0.01);
            let text = format!(
                "name = \"random\"\ndt = {dt}\nsubsteps = 1\nframes = 1\ngravity = [0.0, {}, 0.0]\n\n[cloth]\nwidth = {w}\n\
                 height = {h}\nspacing = 1.0\nmass = {mass}\nstiffness = {k}\ndamping = {c}\nsprings = {}\npins = {pins}\n",
                -g, springs[sets]
            );
            SceneSpec::from_toml(&text, std::path::Path::new("random.toml")).unwrap()
        },
    )
}

/// The scene's system with every free particle displaced by a pseudo-random offset (so that
/// the springs are stretched and the state moves), from `seed`.
fn displaced(spec: &SceneSpec, seed: u64) -> System {
    let mut sys = spec.build().unwrap();
    let mut s = seed | 1;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for p in 0..sys.len() {
        let d = 0.2 * DVec3::new(next(), next(), next());
        if !sys.particles.is_pinned(p) {
            sys.particles.position[p] += d;
        }
    }
    sys
}

fn run(sys: System, dt: f64, steps: u64) -> System {
    let mut sim = Simulation::new(sys, Integrator::SEMI_IMPLICIT_EULER.stepper(), dt).unwrap();
    sim.run(steps).unwrap();
    sim.system
}

fn scale_of(sys: &System) -> f64 {
    sys.particles.position.iter().map(|p| p.length()).fold(1.0, f64::max)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn a_translated_cloth_moves_the_same(spec in cloth_scene(), seed in any::<u64>(), t in prop::array::uniform3(-50.0f64..50.0)) {
        let t = DVec3::from_array(t);
        let a = displaced(&spec, seed);
        let mut b = a.clone();
        b.particles.position.iter_mut().for_each(|p| *p += t);
        let (a, b) = (run(a, spec.dt, 50), run(b, spec.dt, 50));
        let tol = 1e-9 * (scale_of(&a) + t.length());
        for (pa, pb) in a.particles.position.iter().zip(&b.particles.position) {
            prop_assert!((*pa + t - *pb).length() < tol, "{pa} + {t} vs {pb}");
        }
    }

    #[test]
    fn a_rotated_cloth_without_gravity_moves_rotated(mut spec in cloth_scene(), seed in any::<u64>(), axis in prop::array::uniform3(-1.0f64..1.0), angle in 0.0f64..6.3) {
        spec.gravity = [0.0; 3];
        let axis = DVec3::from_array(axis);
        prop_assume!(axis.length() > 0.1);
        let r = DMat3::from_axis_angle(axis.normalize(), angle);
        let a = displaced(&spec, seed);
        let mut b = a.clone();
        b.particles.position.iter_mut().for_each(|p| *p = r * *p);
        let (a, b) = (run(a, spec.dt, 50), run(b, spec.dt, 50));
        let tol = 1e-9 * scale_of(&a);
        for (pa, pb) in a.particles.position.iter().zip(&b.particles.position) {
            prop_assert!((r * *pa - *pb).length() < tol, "R {pa} vs {pb}");
        }
    }

    #[test]
    fn a_free_cloth_keeps_its_momentum(mut spec in cloth_scene(), seed in any::<u64>()) {
        spec.gravity = [0.0; 3];
        if let Some(c) = spec.cloth.as_mut() {
            c.pins = regcloth::scene::Pins::None;
        }
        let sys = displaced(&spec, seed);
        let p0 = sys.momentum();
        let speed = (0.25f64).sqrt() / spec.dt; // the largest speed a stable step gives, m/s
        let mass: f64 = sys.particles.mass.iter().sum();
        let after = run(sys, spec.dt, 200);
        prop_assert!((after.momentum() - p0).length() < 1e-11 * mass * speed, "{} vs {}", after.momentum(), p0);
    }

    #[test]
    fn the_same_bits_on_one_and_two_threads(spec in cloth_scene_sized(2..80), seed in any::<u64>()) {
        let sys = displaced(&spec, seed);
        let on = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| run(sys.clone(), spec.dt, 40))
        };
        let (one, two) = (on(1), on(2));
        prop_assert_eq!(&one.particles.position, &two.particles.position);
        prop_assert_eq!(&one.particles.velocity, &two.particles.velocity);
    }

    #[test]
    fn a_scene_file_reads_back_equal(spec in cloth_scene()) {
        let back = SceneSpec::from_toml(&spec.to_toml(), std::path::Path::new("back.toml")).unwrap();
        prop_assert_eq!(&back, &spec);
        prop_assert_eq!(back.build().unwrap().particles.position, spec.build().unwrap().particles.position);
    }

    #[test]
    fn a_trajectory_csv_reads_back_bit_exactly(frames in 1usize..5, particles in 1usize..6, seed in any::<u64>()) {
        let mut t = Trajectory::new(Topology::Points, 0.0);
        let mut s = seed | 1;
        for _ in 0..frames {
            let frame: Vec<DVec3> = (0..particles)
                .map(|_| {
                    let mut v = [0.0; 3];
                    for x in &mut v {
                        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                        *x = f64::from_bits((s >> 2) & 0x7fef_ffff_ffff_ffff) * if s & 1 == 0 { 1.0 } else { -1.0 };
                    }
                    DVec3::from_array(v)
                })
                .collect();
            t.push(&frame);
        }
        let mut text = Vec::new();
        t.write_csv(&mut text).unwrap();
        let back = Trajectory::parse_csv(&String::from_utf8(text).unwrap(), Topology::Points).unwrap();
        prop_assert_eq!(back.positions, t.positions);
    }
}
