//! A learnt spring inside backward Euler (`learnt-implicit`): the force a model implies
//! (`f = m Δv/Δt`) and its derivatives, the exact linear fit against `msm-implicit` at the
//! training step and at other steps, a model without an affine form (central differences),
//! determinism across threads, and the command line.

use regcloth::scene;
use regcloth::spring_model::{AxialForce, LinearSpring, SpringModel, TrainingFrame};
use regcloth::stepper::registry::{self, Assembly};
use regcloth::stepper::{ImplicitEuler, ImplicitSettings, LearntImplicit, Stepper};
use regcloth::System;
use std::sync::Arc;

const TIGHT: ImplicitSettings = ImplicitSettings { newton_iterations: 1, cg_tolerance: 1e-12, cg_max_iterations: 4000 };

/// A model that hides its affine form, so the stepper takes the defaults of the interface.
struct Opaque<M>(M);

impl<M: SpringModel> SpringModel for Opaque<M> {
    fn predict(&self, e: f64, v: f64) -> [f64; 2] {
        self.0.predict(e, v)
    }
    fn frame(&self) -> TrainingFrame {
        self.0.frame()
    }
}

/// A stiffening spring: the exact map plus a cubic term in the velocity row.
struct Cubic(LinearSpring, f64);

impl SpringModel for Cubic {
    fn predict(&self, e: f64, v: f64) -> [f64; 2] {
        let [de, dv] = self.0.predict(e, v);
        [de, dv - self.1 * e * e * e]
    }
    fn frame(&self) -> TrainingFrame {
        self.0.frame
    }
}

fn frame(dt: f64) -> TrainingFrame {
    TrainingFrame { dt, mass: 1.0, rest_length: 1.0 }
}

fn stiff_cloth(k: f64) -> System {
    let mut sys = scene::load("cloth-13x9").unwrap().build().unwrap();
    sys.set_spring_parameters(Some(k), Some(2.0)).unwrap();
    sys
}

fn run(mut stepper: impl Stepper, sys: &System, dt: f64, steps: usize) -> System {
    let mut s = sys.clone();
    stepper.prepare(&s, dt).unwrap();
    stepper.steps(&mut s, dt, steps);
    s
}

fn max_difference(a: &System, b: &System) -> f64 {
    a.particles.position.iter().zip(&b.particles.position).map(|(x, y)| (*x - *y).length()).fold(0.0, f64::max)
}

#[test]
fn the_linear_force_is_the_velocity_row_over_the_step() {
    let (k, c) = (300.0, 1.5);
    for dt in [1e-3, 0.01, 0.1] {
        let m = LinearSpring::analytic(k, c, TrainingFrame { dt, mass: 2.0, rest_length: 0.5 });
        let AxialForce { force, d_de, d_dv } = m.axial_force(0.2, -0.7);
        assert!((force - (-k * 0.2 + c * 0.7)).abs() < 1e-11, "{dt}: {force}");
        assert!((d_de + k).abs() < 1e-10 && (d_dv + c).abs() < 1e-12, "{dt}: {d_de} {d_dv}");
    }
}

/// The default `axial_force` differentiates `predict` by central differences: exact to
/// round-off for an affine map, and within 1e-7 of the analytic derivative of a cubic one.
#[test]
fn central_differences_recover_the_derivatives() {
    let exact = LinearSpring::analytic(1e4, 3.0, frame(0.01));
    for (e, v) in [(0.0, 0.0), (0.3, -2.0), (-0.05, 40.0), (1e-9, 1e-9)] {
        let (a, b) = (Opaque(exact).axial_force(e, v), exact.axial_force(e, v));
        assert!((a.force - b.force).abs() <= 1e-12 * b.force.abs().max(1.0), "{e} {v}");
        assert!((a.d_de - b.d_de).abs() <= 1e-7 * b.d_de.abs(), "{e} {v}: {} {}", a.d_de, b.d_de);
        assert!((a.d_dv - b.d_dv).abs() <= 1e-7 * b.d_dv.abs(), "{e} {v}: {} {}", a.d_dv, b.d_dv);
    }
    let cubic = Cubic(exact, 50.0);
    for e in [-0.3, 0.0, 0.1, 0.4] {
        let a = cubic.axial_force(e, 0.5);
        // f = (m/Δt)(Δv), so ∂f/∂e = (m/Δt)(γ_e − 3 b e²).
        let want = (exact.coefficients[1][1] - 3.0 * 50.0 * e * e) / 0.01;
        assert!((a.d_de - want).abs() <= 1e-7 * want.abs(), "{e}: {} against {want}", a.d_de);
    }
}

/// With the exact linear fit of the cloth's springs, `learnt-implicit` is `msm-implicit` to
/// round-off: at the training step, and at steps 10 times larger and smaller (the force does
/// not depend on the training step), through the affine kernels and through the defaults.
#[test]
fn an_exact_fit_equals_implicit_euler_at_any_step() {
    let sys = stiff_cloth(1e5);
    for dt in [1e-3, 0.01, 0.1] {
        let reference = run(ImplicitEuler::new(TIGHT), &sys, dt, 30);
        let moved = max_difference(&reference, &sys);
        assert!(moved > 1e-3, "{dt}: the cloth did not move");
        let model = LinearSpring::analytic(1e5, 2.0, frame(0.01));
        let learnt = run(LearntImplicit::learnt(model, TIGHT), &sys, dt, 30);
        assert!(
            max_difference(&learnt, &reference) < 1e-9 * moved.max(1.0),
            "{dt}: {}",
            max_difference(&learnt, &reference)
        );
        let opaque = run(LearntImplicit::learnt(Opaque(model), TIGHT), &sys, dt, 30);
        assert!(
            max_difference(&opaque, &reference) < 1e-6 * moved.max(1.0),
            "{dt}: {}",
            max_difference(&opaque, &reference)
        );
    }
}

/// The training frame's rest length scales the elongation in and the force out: a model
/// trained on a spring of another rest length drives the cloth the same.
#[test]
fn the_training_rest_length_cancels_for_a_linear_spring() {
    let sys = stiff_cloth(1e4);
    let a = LinearSpring::analytic(1e4, 2.0, TrainingFrame { dt: 0.01, mass: 1.0, rest_length: 1.0 });
    let b = LinearSpring::analytic(1e4, 2.0, TrainingFrame { dt: 0.01, mass: 1.0, rest_length: 0.37 });
    let (ra, rb) =
        (run(LearntImplicit::learnt(a, TIGHT), &sys, 0.02, 20), run(LearntImplicit::learnt(b, TIGHT), &sys, 0.02, 20));
    assert!(max_difference(&ra, &rb) < 1e-10, "{}", max_difference(&ra, &rb));
}

/// A stiffening learnt spring stretches less than the linear one under gravity, and Newton's
/// iterations converge on it (the report).
#[test]
fn a_nonlinear_learnt_spring_runs_and_converges() {
    let sys = stiff_cloth(2e3);
    let linear = LinearSpring::analytic(2e3, 2.0, frame(0.01));
    let settings = ImplicitSettings { newton_iterations: 8, cg_tolerance: 1e-10, cg_max_iterations: 4000 };
    // The largest strain of any spring over the run.
    let most_strain = |mut stepper: Box<dyn Stepper>| {
        let (mut s, dt) = (sys.clone(), 1.0 / 60.0);
        stepper.prepare(&s, dt).unwrap();
        let mut most = 0.0_f64;
        for _ in 0..60 {
            stepper.step(&mut s, dt);
            assert!(s.particles.position.iter().all(|x| x.is_finite()));
            most = most.max(s.max_stretch().0);
        }
        let report = stepper.as_profiled().unwrap().solve_report().unwrap();
        assert!(report.converged(), "{report:?}");
        most
    };
    let soft = most_strain(Box::new(LearntImplicit::learnt(linear, settings)));
    let stiff = most_strain(Box::new(LearntImplicit::learnt(Cubic(linear, 4e4), settings)));
    assert!(soft > 0.01 && stiff < 0.9 * soft, "largest strain: stiffening {stiff}, linear {soft}");
}

#[test]
fn the_same_bits_on_any_thread_count() {
    let sys = stiff_cloth(1e5);
    let model: Arc<dyn SpringModel> = Arc::new(Cubic(LinearSpring::analytic(1e5, 2.0, frame(0.01)), 1e5));
    let settings = ImplicitSettings { newton_iterations: 2, ..ImplicitSettings::default() };
    let runs: Vec<System> = [1, 2, 4]
        .into_iter()
        .map(|threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| run(LearntImplicit::learnt(model.clone(), settings), &sys, 1.0 / 60.0, 4))
        })
        .collect();
    for other in &runs[1..] {
        assert_eq!(runs[0].particles, other.particles);
    }
}

#[test]
fn the_registry_builds_it_from_a_model_and_solver_settings() {
    let info = Assembly::IMPLICIT.info();
    assert_eq!(info.name, "learnt-implicit");
    assert!(info.is_learnt() && info.takes_solver_settings());
    let model: Arc<dyn SpringModel> = Arc::new(LinearSpring::analytic(1e3, 1.0, frame(0.01)));
    assert_eq!(Assembly::IMPLICIT.stepper_shared(model.clone()).name(), "learnt-implicit");
    assert!(info.build_with_settings(Some(model.clone()), TIGHT).is_ok());
    let refused = info.build_with_settings(None, TIGHT).err().expect("a learnt stepper without a model");
    assert!(refused.to_string().contains("needs a learnt model"), "{refused}");
    let implicit = registry::find("msm-implicit").unwrap();
    assert!(implicit.build_with_settings(Some(model), TIGHT).is_err());
}

#[cfg(feature = "cli")]
fn simulate(args: &[&str]) -> (Option<i32>, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_regcloth")).arg("simulate").args(args).output().unwrap();
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// The stiff cloth diverges with the superposed learnt spring at its one step a frame and runs
/// with `--assembly implicit`, which takes the solver flags.
#[cfg(feature = "cli")]
#[test]
fn simulate_runs_the_stiff_cloth_with_the_implicit_assembly() {
    let (code, err) = simulate(&["stiff-cloth-64", "--model", "exact", "--assembly", "superposed", "--frames", "10"]);
    assert_eq!(code, Some(3), "{err}");
    let (code, err) = simulate(&["stiff-cloth-64", "--model", "exact", "--assembly", "implicit", "--frames", "10"]);
    assert_eq!(code, Some(0), "{err}");
    let args =
        ["stiff-cloth-64", "--model", "exact", "--assembly", "implicit", "--frames", "2", "--cg-max-iterations", "3"];
    let (code, err) = simulate(&args);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("warning:") && err.contains("worst relative residual"), "{err}");
    let (code, err) = simulate(&["paper-cloth-5", "--model", "exact", "--frames", "2", "--cg-tolerance", "1e-3"]);
    assert_ne!(code, Some(0));
    assert!(err.contains("--cg-tolerance") && err.contains("learnt-superposed"), "{err}");
}
