//! The fast steppers against the simple ones, and against themselves on 1, 2 and 4 threads.
//!
//! Both claims are bit-identity: the fast semi-implicit Euler evaluates the reference formula
//! with the same operations in the same order, and every per-particle sum runs in adjacency
//! order whatever thread computes it.

mod common;
use common::{assert_same, bits, moving_cloth, run, run_frames, run_nudged_frames};

use regcloth::scene;
use regcloth::stepper::{SemiImplicitEuler, SimpleSemiImplicitEuler, Stepper, Strategy};

fn fast_variants() -> Vec<(&'static str, SemiImplicitEuler)> {
    vec![
        ("auto", SemiImplicitEuler::default()),
        ("stencil plain", SemiImplicitEuler::with_strategy(Strategy::Stencil).plain_kernels()),
        ("per-spring", SemiImplicitEuler::with_strategy(Strategy::PerSpring)),
        ("per-particle", SemiImplicitEuler::with_strategy(Strategy::PerParticle)),
        ("per-spring plain", SemiImplicitEuler::with_strategy(Strategy::PerSpring).plain_kernels()),
        ("per-particle plain", SemiImplicitEuler::with_strategy(Strategy::PerParticle).plain_kernels()),
    ]
}

#[test]
fn fast_equals_simple_bit_for_bit_on_cloths_and_ropes() {
    for name in ["warp-cloth-32", "paper-cloth-25", "rope-10", "cloth-37x23"] {
        let (sys, dt) = moving_cloth(name);
        let simple = run(SimpleSemiImplicitEuler::default(), sys.clone(), dt, 60, 1);
        assert_ne!(bits(&simple.particles.position), bits(&sys.particles.position), "{name}: nothing moved");
        let is_grid = name != "rope-10";
        for (label, fast) in fast_variants() {
            if label.starts_with("stencil") && !is_grid {
                continue;
            }
            let out = run(fast, sys.clone(), dt, 60, 2);
            assert_same(&out, &simple, &format!("{name}, {label}"));
        }
    }
}

#[test]
fn fast_equals_simple_with_external_forces_and_listed_pins() {
    let text = r#"
name = "forced"
dt = 0.002
gravity = [0.0, -9.81, 0.0]
[cloth]
width = 11
height = 9
spacing = 0.05
mass = 0.02
stiffness = 800.0
damping = 0.7
springs = ["structural", "shear", "bend"]
pins = { list = [0, 5, 10, 60] }
[[forces]]
particle = 98
force = [0.3, 0.1, -0.2]
[[forces]]
particle = 40
force = [-0.1, 0.0, 0.4]
"#;
    let spec = scene::SceneSpec::from_toml(text, std::path::Path::new("forced.toml")).unwrap();
    let sys = spec.build().unwrap();
    let simple = run(SimpleSemiImplicitEuler::default(), sys.clone(), spec.dt, 200, 1);
    for (label, fast) in fast_variants() {
        let out = run(fast, sys.clone(), spec.dt, 200, 2);
        assert_same(&out, &simple, label);
        for p in [0, 5, 10, 60] {
            assert_eq!(out.particles.position[p], sys.particles.position[p], "pinned particle {p} moved");
        }
    }
}

/// Heavy: a 256² cloth, large enough to split into many parallel chunks per pass.
#[test]
fn results_are_bit_identical_on_1_2_and_4_threads() {
    let (sys, dt) = moving_cloth(if cfg!(debug_assertions) { "cloth-96x80" } else { "cloth-256x256" });
    for (label, make) in [
        ("per-spring", Strategy::PerSpring),
        ("per-particle", Strategy::PerParticle),
        ("stencil", Strategy::Stencil),
        ("auto", Strategy::Auto),
    ] {
        let one = run(SemiImplicitEuler::with_strategy(make), sys.clone(), dt, 20, 1);
        for threads in [2, 4] {
            let many = run(SemiImplicitEuler::with_strategy(make), sys.clone(), dt, 20, threads);
            assert_same(&many, &one, &format!("{label}, {threads} threads vs 1"));
        }
    }
    let simple = run(SimpleSemiImplicitEuler::default(), sys.clone(), dt, 20, 1);
    let fast = run(SemiImplicitEuler::default(), sys, dt, 20, 4);
    assert_same(&fast, &simple, "fast on 4 threads vs simple");
}

#[test]
fn auto_strategy_takes_the_stencil_on_grids_and_switches_by_size_elsewhere() {
    let grid = scene::load("warp-cloth-64").unwrap().build().unwrap();
    let mut s = SemiImplicitEuler::default();
    s.prepare(&grid, 1e-3).unwrap();
    assert_eq!(s.chosen_strategy(), Some(Strategy::Stencil));
    // The same cloth with its topology forgotten has no stencil.
    let mut points = grid.clone();
    points.topology = regcloth::system::Topology::Points;
    s.prepare(&points, 1e-3).unwrap();
    assert_eq!(s.chosen_strategy(), Some(Strategy::PerSpring));
    let mut large = scene::load("cloth-300x300").unwrap().build().unwrap();
    large.topology = regcloth::system::Topology::Points;
    s.prepare(&large, 1e-3).unwrap();
    assert_eq!(s.chosen_strategy(), Some(Strategy::PerParticle));
}

#[test]
fn the_stencil_refuses_a_system_it_cannot_run_and_names_why() {
    let (mut sys, dt) = moving_cloth("cloth-12x9");
    // One spring with another stiffness breaks the uniform offset.
    sys.springs.stiffness[5] *= 2.0;
    let err = SemiImplicitEuler::with_strategy(Strategy::Stencil).prepare(&sys, dt).unwrap_err().to_string();
    assert!(err.contains("strategy") && err.contains("differ in their parameters"), "{err}");
    // ... and Auto then falls back to a general method, which still equals the simple path.
    let simple = run(SimpleSemiImplicitEuler::default(), sys.clone(), dt, 30, 1);
    let auto = run(SemiImplicitEuler::default(), sys, dt, 30, 2);
    assert_same(&auto, &simple, "auto without a stencil");
}

#[test]
fn the_stencil_handles_any_subset_of_spring_sets() {
    // 70 x 40: two row blocks on 3 threads (blocks take at least 2048 particles), so the halo
    // rows are exercised.
    for springs in [r#"["structural"]"#, r#"["shear"]"#, r#"["bend", "structural"]"#, r#"["shear", "bend"]"#] {
        let text = format!(
            "name = \"subset\"\ndt = 0.002\n[cloth]\nwidth = 70\nheight = 40\nspacing = 0.05\nmass = 0.02\n\
             stiffness = 500.0\ndamping = 0.4\nsprings = {springs}\npins = \"top-corners\"\n"
        );
        let spec = scene::SceneSpec::from_toml(&text, std::path::Path::new("subset.toml")).unwrap();
        let (mut sys, dt) = (spec.build().unwrap(), spec.dt);
        for p in 0..sys.len() {
            let t = p as f64;
            sys.particles.velocity[p] = 0.2 * glam::DVec3::new((t * 0.3).sin(), (t * 0.7).cos(), t.sin());
        }
        let simple = run(SimpleSemiImplicitEuler::default(), sys.clone(), dt, 40, 1);
        for threads in [1, 3] {
            let stencil = run(SemiImplicitEuler::with_strategy(Strategy::Stencil), sys.clone(), dt, 40, threads);
            assert_same(&stencil, &simple, &format!("{springs}, {threads} threads"));
        }
    }
}

#[test]
fn a_stepper_prepared_for_one_system_adapts_to_another() {
    let (a, dt) = moving_cloth("warp-cloth-32");
    let (b, _) = moving_cloth("cloth-20x30");
    let mut fast = SemiImplicitEuler::default();
    fast.prepare(&a, dt).unwrap();
    let mut fb = b.clone();
    fast.step(&mut fb, dt); // not prepared for `b`: rebuilds its layout
    let mut sb = b.clone();
    let mut simple = SimpleSemiImplicitEuler::default();
    simple.prepare(&b, dt).unwrap();
    simple.step(&mut sb, dt);
    assert_same(&fb, &sb, "re-prepared on the fly");
}

/// The stencil takes its summation order from the adjacency, so a cloth whose spring list runs
/// backwards (every particle sums its springs in the reverse order) still gives the simple
/// path's bits.
#[test]
fn the_stencil_follows_the_adjacency_order_of_a_reversed_spring_list() {
    let (sys, dt) = moving_cloth("cloth-40x60");
    let sp = &sys.springs;
    let mut rev = regcloth::system::Springs::default();
    for s in (0..sp.len()).rev() {
        rev.push(sp.i[s] as usize, sp.j[s] as usize, sp.rest_length[s], sp.stiffness[s], sp.damping[s]);
    }
    let mut reversed = regcloth::System::new(sys.particles.clone(), rev, sys.gravity, sys.topology).unwrap();
    reversed.particles.velocity = sys.particles.velocity.clone();
    let simple = run(SimpleSemiImplicitEuler::default(), reversed.clone(), dt, 30, 1);
    let stencil = run(SemiImplicitEuler::with_strategy(Strategy::Stencil), reversed.clone(), dt, 30, 2);
    assert_same(&stencil, &simple, "reversed spring list");
    // The forward and reversed cloths differ by round-off only: the order changes the sums.
    let forward = run(SimpleSemiImplicitEuler::default(), sys, dt, 30, 1);
    assert_ne!(bits(&forward.particles.position), bits(&simple.particles.position));
}

/// A stepper cloned in the middle of a run goes on exactly as the original: its scratch is
/// rebuilt, never copied with padding that another buffer address would misplace.
#[test]
fn a_stepper_cloned_mid_run_goes_on_bit_for_bit() {
    let (mut sys, dt) = moving_cloth("cloth-37x23");
    let mut stepper = SemiImplicitEuler::default();
    stepper.prepare(&sys, dt).unwrap();
    for _ in 0..20 {
        stepper.step(&mut sys, dt);
    }
    let mut copies: Vec<SemiImplicitEuler> = (0..4).map(|_| stepper.clone()).collect();
    let twin = sys.clone();
    for _ in 0..20 {
        stepper.step(&mut sys, dt);
    }
    // Several clones, so that at least one buffer lands at another offset from a cache line.
    for (k, copy) in copies.iter_mut().enumerate() {
        let mut state = twin.clone();
        for _ in 0..20 {
            copy.step(&mut state, dt);
        }
        assert_same(&state, &sys, &format!("clone {k}"));
    }
}

/// `Stepper::steps` keeps its threads for a frame (a spinning barrier between steps) and must
/// give the bits of single steps on one thread: with an even and an odd number of substeps
/// (the state buffers end swapped or not), on grids of one, two and more blocks.
#[test]
fn frames_of_steps_equal_single_steps_bit_for_bit_on_any_thread_count() {
    for name in ["warp-cloth-32", "cloth-37x23", "warp-cloth-64", "rope-10"] {
        let (sys, dt) = moving_cloth(name);
        for (frames, substeps) in [(3, 16), (5, 7), (4, 1)] {
            let single = run(SemiImplicitEuler::default(), sys.clone(), dt, frames * substeps, 1);
            for threads in [1, 2, 3, 4] {
                let framed = run_frames(SemiImplicitEuler::default(), sys.clone(), dt, frames, substeps, threads);
                assert_same(&framed, &single, &format!("{name}, {frames} x {substeps}, {threads} threads"));
            }
        }
    }
}

/// A frame starts from the state the caller left, whatever it changed since the last frame:
/// blocks stepped whole that keep their state between the steps of a frame must not carry it
/// over to the next.
#[test]
fn a_frame_starts_from_the_state_changed_since_the_last_one() {
    for name in ["warp-cloth-32", "warp-cloth-64"] {
        let (sys, dt) = moving_cloth(name);
        let single = run_nudged_frames(SemiImplicitEuler::default(), sys.clone(), dt, 3, 5, 1, false);
        for threads in [1, 2] {
            let framed = run_nudged_frames(SemiImplicitEuler::default(), sys.clone(), dt, 3, 5, threads, true);
            assert_same(&framed, &single, &format!("{name}, {threads} threads"));
        }
    }
}

/// Two simulations stepping frames at once in one pool: each one's threads wait for the
/// other's (at its barrier on 64², for the neighbouring block's border rows on 32²), which must
/// run the other's work instead of deadlocking.
#[test]
fn two_simulations_stepping_frames_at_once_in_one_pool_both_finish() {
    for name in ["warp-cloth-64", "warp-cloth-32"] {
        let (sys, dt) = moving_cloth(name);
        let expected = run(SemiImplicitEuler::default(), sys.clone(), dt, 64, 1);
        let (done, finished) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let pool = regcloth::experiments::bench::thread_pool(2).unwrap();
            let frames = |mut system: regcloth::System| {
                let mut stepper = SemiImplicitEuler::default();
                stepper.prepare(&system, dt).unwrap();
                for _ in 0..4 {
                    stepper.steps(&mut system, dt, 16);
                }
                system
            };
            let (a, b) = pool.install(|| rayon::join(|| frames(sys.clone()), || frames(sys.clone())));
            done.send((a, b)).unwrap();
        });
        let (a, b) = finished.recv_timeout(std::time::Duration::from_secs(120)).expect("both simulations finish");
        assert_same(&a, &expected, &format!("{name}: first simulation"));
        assert_same(&b, &expected, &format!("{name}: second simulation"));
    }
}
