//! The learnt-spring steppers: exactness of the superposed assembly, the paper's
//! averaged assembly's stiffness excess and softening, invariances, and Δt checks.

use glam::{DMat3, DVec3};
use regcloth::experiments::stiffness::{self, Settle, StiffnessSettings};
use regcloth::learning::{LinearSpring, TrainingFrame};
use regcloth::scene::{self, builtin};
use regcloth::stepper::{Assembly, ImplicitSettings, Integrator, LearntAveraged, LearntSuperposed, Stepper};
use regcloth::{Error, Simulation, System};

fn exact_model(k: f64, c: f64, dt: f64) -> LinearSpring {
    LinearSpring::analytic(k, c, TrainingFrame { dt, mass: 1.0, rest_length: 1.0 })
}

fn paper_system(name: &str, k: f64, c: f64) -> (System, f64) {
    let spec = scene::load(name).unwrap();
    let mut sys = spec.build().unwrap();
    sys.set_spring_parameters(Some(k), Some(c)).unwrap();
    (sys, spec.dt)
}

#[test]
fn superposed_exact_model_reproduces_reference_on_paper_cloth_25() {
    let (k, c) = (250.0, 1.0);
    let (sys, dt) = paper_system("paper-cloth-25", k, c);
    let mut reference = Simulation::new(sys.clone(), Integrator::SEMI_IMPLICIT_EULER.stepper(), dt).unwrap();
    let mut learnt = Simulation::new(sys, Assembly::SUPERPOSED.stepper(exact_model(k, c, dt)), dt).unwrap();
    let mut worst = 0.0_f64;
    for _ in 0..1000 {
        reference.step().unwrap();
        learnt.step().unwrap();
        for (a, b) in reference.system.particles.position.iter().zip(&learnt.system.particles.position) {
            worst = worst.max(a.distance(*b));
        }
    }
    assert!(worst < 1e-9, "max position deviation {worst:e}");
    let v_dev = reference
        .system
        .particles
        .velocity
        .iter()
        .zip(&learnt.system.particles.velocity)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    assert!(v_dev < 1e-9, "max velocity deviation {v_dev:e}");
}

#[test]
fn averaged_spring1d_is_stiffer_than_k_as_the_fixed_point_predicts() {
    let settings = StiffnessSettings::default();
    let (dt, c) = (builtin::PAPER_DT, 0.5);
    let mut previous_excess = 0.0;
    for k in [100.0, 250.0, 500.0, 750.0, 1000.0] {
        let (sys, _) = paper_system("spring1d", k, c);
        let mut stepper = LearntAveraged::new(exact_model(k, c, dt));
        let stats = stiffness::measure(&sys, &mut stepper, dt, &settings).unwrap();
        let predicted = k / (1.0 - c * dt / 2.0 - k * dt * dt / 2.0);
        assert!((stats.mean - predicted).abs() < 1e-7 * predicted, "k={k}: {} vs fixed point {predicted}", stats.mean);
        assert!(stats.std < 1e-6 * k, "k={k}: σ = {}", stats.std);
        let excess = stats.mean / k - 1.0;
        assert!(excess > previous_excess, "excess must grow with k: {excess} after {previous_excess}");
        previous_excess = excess;
    }
}

#[test]
fn newton_and_running_settle_to_the_same_stiffness() {
    let (k, c, dt) = (500.0, 2.0, builtin::PAPER_DT);
    let (sys, _) = paper_system("rope-5", k, c);
    let newton = StiffnessSettings { forces: vec![20.0], ..Default::default() };
    let run = StiffnessSettings { settle: Settle::Run, ..newton.clone() };
    // The implicit assembly's step is a linear solve to a relative 1e-8 by default, which the
    // Newton settling's finite differences would drown: it is measured with a tight solve.
    let tight = ImplicitSettings { newton_iterations: 1, cg_tolerance: 1e-14, cg_max_iterations: 10_000 };
    for assembly in Assembly::all() {
        let stepper = || match assembly.info().takes_solver_settings() {
            true => {
                assembly.info().build_with_settings(Some(std::sync::Arc::new(exact_model(k, c, dt))), tight).unwrap()
            }
            false => assembly.stepper(exact_model(k, c, dt)),
        };
        let a = stiffness::measure(&sys, stepper().as_mut(), dt, &newton).unwrap();
        let b = stiffness::measure(&sys, stepper().as_mut(), dt, &run).unwrap();
        assert!((a.mean - b.mean).abs() < 1e-8 * a.mean, "{assembly:?}: newton {} vs run {}", a.mean, b.mean);
    }
}

#[test]
fn reference_and_superposed_ropes_measure_k() {
    let settings = StiffnessSettings::default();
    let (c, dt) = (1.0, builtin::PAPER_DT);
    for rope in ["rope-2", "rope-5", "rope-10"] {
        for k in [100.0, 1000.0] {
            let (sys, _) = paper_system(rope, k, c);
            let msm =
                stiffness::measure(&sys, Integrator::SEMI_IMPLICIT_EULER.stepper().as_mut(), dt, &settings).unwrap();
            let sup =
                stiffness::measure(&sys, &mut LearntSuperposed::new(exact_model(k, c, dt)), dt, &settings).unwrap();
            assert!((msm.mean - k).abs() < 1e-6 * k, "{rope} k={k}: msm {}", msm.mean);
            assert!((sup.mean - k).abs() < 1e-6 * k, "{rope} k={k}: superposed {}", sup.mean);
        }
    }
}

#[test]
fn averaged_cloth_is_several_times_softer_and_superposed_matches_reference() {
    let settings = StiffnessSettings::default();
    let (k, c, dt) = (250.0, 1.0, builtin::PAPER_DT);
    let (sys, _) = paper_system("paper-cloth-5", k, c);
    let msm = stiffness::measure(&sys, Integrator::SEMI_IMPLICIT_EULER.stepper().as_mut(), dt, &settings).unwrap();
    let avg = stiffness::measure(&sys, &mut LearntAveraged::new(exact_model(k, c, dt)), dt, &settings).unwrap();
    let sup = stiffness::measure(&sys, &mut LearntSuperposed::new(exact_model(k, c, dt)), dt, &settings).unwrap();
    assert!((sup.mean - msm.mean).abs() < 1e-3 * msm.mean, "superposed {} vs msm {}", sup.mean, msm.mean);
    let ratio = avg.mean / msm.mean;
    assert!(ratio < 0.5, "averaged / msm = {ratio}: expected several times softer");
}

fn rigid(sys: &System, rot: DMat3, shift: DVec3) -> System {
    let mut out = sys.clone();
    for p in 0..sys.len() {
        out.particles.position[p] = rot * sys.particles.position[p] + shift;
        out.particles.velocity[p] = rot * sys.particles.velocity[p];
        out.particles.external_force[p] = rot * sys.particles.external_force[p];
    }
    out.gravity = rot * sys.gravity;
    out
}

#[test]
fn both_assemblies_are_invariant_under_rigid_motions() {
    let (k, c) = (300.0, 1.0);
    let (sys, dt) = paper_system("paper-cloth-5", k, c);
    let rot = DMat3::from_axis_angle(DVec3::new(1.0, 2.0, -0.5).normalize(), 0.7);
    let shift = DVec3::new(3.0, -1.0, 12.0);
    for assembly in Assembly::all() {
        let mut a = Simulation::new(sys.clone(), assembly.stepper(exact_model(k, c, dt)), dt).unwrap();
        let mut b = Simulation::new(rigid(&sys, rot, shift), assembly.stepper(exact_model(k, c, dt)), dt).unwrap();
        a.run(300).unwrap();
        b.run(300).unwrap();
        let expect = rigid(&a.system, rot, shift);
        for p in 0..sys.len() {
            let d = expect.particles.position[p].distance(b.system.particles.position[p]);
            assert!(d < 1e-10, "{assembly:?} particle {p}: {d:e}");
        }
    }
}

#[test]
fn superposed_conserves_momentum_without_pins_or_external_forces() {
    let (k, c) = (400.0, 2.0);
    let (mut sys, dt) = paper_system("paper-cloth-5", k, c);
    sys.gravity = DVec3::ZERO;
    for p in 0..sys.len() {
        let m = sys.particles.mass[p];
        sys.particles.inv_mass[p] = 1.0 / m;
        // A deformed, spinning start so that every spring works.
        let x = sys.particles.position[p];
        sys.particles.position[p] = x + 0.05 * DVec3::new((3.0 * x.y).sin(), (2.0 * x.x).cos(), x.x * 0.1);
        sys.particles.velocity[p] = DVec3::new(-x.y, x.x, 0.3);
    }
    let p0 = sys.momentum();
    let mut sim = Simulation::new(sys, Assembly::SUPERPOSED.stepper(exact_model(k, c, dt)), dt).unwrap();
    sim.run(2000).unwrap();
    let drift = (sim.system.momentum() - p0).length();
    assert!(drift < 1e-10 * (1.0 + p0.length()), "momentum drift {drift:e}");
}

#[test]
fn model_with_another_dt_is_refused() {
    let (sys, dt) = paper_system("rope-5", 100.0, 1.0);
    // The implicit assembly integrates the learnt force, which holds at any step.
    let implicit = Simulation::new(sys.clone(), Assembly::IMPLICIT.stepper(exact_model(100.0, 1.0, 2.0 * dt)), dt);
    assert!(implicit.is_ok());
    for assembly in Assembly::all().filter(|a| *a != Assembly::IMPLICIT) {
        let err = Simulation::new(sys.clone(), assembly.stepper(exact_model(100.0, 1.0, 2.0 * dt)), dt).err().unwrap();
        match err {
            Error::Model(msg) => assert!(msg.contains("0.02") && msg.contains("0.01"), "{msg}"),
            other => panic!("unexpected error {other}"),
        }
    }
}

#[test]
fn unsettled_measurement_is_a_clear_result() {
    let (sys, dt) = paper_system("rope-5", 100.0, 0.0);
    let settings = StiffnessSettings { settle: Settle::Run, max_steps: 100, forces: vec![10.0], ..Default::default() };
    let err = stiffness::measure(&sys, Integrator::SEMI_IMPLICIT_EULER.stepper().as_mut(), dt, &settings).unwrap_err();
    assert!(matches!(err, Error::NotSettled { steps: 100, .. }), "{err}");
    assert!(err.to_string().contains("did not settle"));
}

#[test]
fn stepper_names_are_stable() {
    let m = exact_model(1.0, 0.0, 0.01);
    assert_eq!(LearntAveraged::new(m).name(), "learnt-averaged");
    assert_eq!(LearntSuperposed::new(m).name(), "learnt-superposed");
}
