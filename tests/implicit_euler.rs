//! Backward Euler (`msm-implicit`): the closed form of one linear spring, the spring Jacobian
//! against finite differences, a dense Newton solve of the nonlinear system, conservation,
//! statics, determinism across threads and the convergence report.

use glam::{DMat3, DVec3};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use regcloth::forces::spring_force;
use regcloth::scene::{self, Pins};
use regcloth::stepper::{spring_jacobian, ImplicitEuler, ImplicitSettings, Stepper};
use regcloth::System;

fn settings(newton_iterations: usize, cg_tolerance: f64, cg_max_iterations: usize) -> ImplicitSettings {
    ImplicitSettings { newton_iterations, cg_tolerance, cg_max_iterations }
}

fn run(system: &mut System, settings: ImplicitSettings, dt: f64, steps: usize) -> ImplicitEuler {
    let mut stepper = ImplicitEuler::new(settings);
    stepper.prepare(system, dt).unwrap();
    stepper.steps(system, dt, steps);
    stepper
}

/// One spring to a pinned anchor, along x: the step is the backward-Euler map of the linear
/// oscillator, `[e; v]ₙ₊₁ = (I − hA)⁻¹ [e; v]ₙ` with `A = [[0, 1], [−k/m, −c/m]]`.
#[test]
fn one_spring_follows_the_closed_form_backward_euler_map() {
    for (k, c, h) in [(100.0, 0.0, 0.01), (100.0, 0.5, 0.01), (2500.0, 3.0, 0.1)] {
        let mut sys = scene::load("spring1d").unwrap().build().unwrap();
        sys.set_spring_parameters(Some(k), Some(c)).unwrap();
        let (m, l) = (sys.particles.mass[1], sys.springs.rest_length[0]);
        let det = (1.0 + h * c / m) + h * h * k / m;
        let (mut e, mut v) = (sys.particles.position[1].x - l, 0.0);
        let mut stepper = ImplicitEuler::new(settings(1, 1e-14, 100));
        stepper.prepare(&sys, h).unwrap();
        for n in 0..200 {
            stepper.step(&mut sys, h);
            (e, v) = (((1.0 + h * c / m) * e + h * v) / det, (-h * k / m * e + v) / det);
            let x = sys.particles.position[1];
            assert!((x.x - l - e).abs() < 1e-12, "k {k} c {c} h {h} step {n}: e {} against {e}", x.x - l);
            assert!((sys.particles.velocity[1].x - v).abs() < 1e-12, "k {k} c {c} h {h} step {n}: v");
            assert_eq!((x.y, x.z), (0.0, 0.0));
            assert_eq!(sys.particles.position[0], DVec3::ZERO, "the anchor moved");
        }
        assert!(stepper.report().converged());
    }
}

/// Central differences of the spring force on its first particle, column by column.
fn fd_jacobian(f: impl Fn(DVec3) -> DVec3, at: DVec3, step: f64) -> DMat3 {
    let col = |axis: usize| {
        let mut d = DVec3::ZERO;
        d[axis] = step;
        (f(at + d) - f(at - d)) / (2.0 * step)
    };
    DMat3::from_cols(col(0), col(1), col(2))
}

fn close(a: DVec3, b: DVec3, scale: f64) -> bool {
    (a - b).length() <= 1e-6 * scale
}

fn vec3() -> impl Strategy<Value = DVec3> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_map(|(x, y, z)| DVec3::new(x, y, z))
}

proptest! {
    /// `∂f/∂x` at zero relative velocity (where the left-out damping term vanishes) and
    /// `∂f/∂v` against central differences of `forces::spring_force`. Where the spring is
    /// compressed the clamp acts across it, so only the axial column `J u` is compared.
    #[test]
    fn spring_jacobian_matches_finite_differences(
        xi in vec3(), xj in vec3(), v in vec3(), vi in vec3(), vj in vec3(),
        l in 0.1..2.0f64, k in 1.0..1000.0f64, c in 0.0..10.0f64,
    ) {
        let len = (xi - xj).length();
        prop_assume!(len > 0.1);
        let jac = spring_jacobian(xi, xj, l, k, c);
        let scale = k + c;
        let fd_x = fd_jacobian(|x| spring_force(x, xj, v, v, l, k, c), xi, 1e-6);
        if len >= l {
            for axis in 0..3 {
                prop_assert!(close(jac.dfdx.col(axis), fd_x.col(axis), scale), "{:?} vs {:?}", jac.dfdx, fd_x);
            }
        } else {
            let u = (xi - xj) / len;
            prop_assert!(close(jac.dfdx * u, fd_x * u, scale), "{:?} vs {:?}", jac.dfdx, fd_x);
        }
        let fd_v = fd_jacobian(|w| spring_force(xi, xj, w, vj, l, k, c), vi, 1e-6);
        for axis in 0..3 {
            prop_assert!(close(jac.dfdv.col(axis), fd_v.col(axis), scale), "{:?} vs {:?}", jac.dfdv, fd_v);
        }
        // The blocks are symmetric and −∂f/∂x, −∂f/∂v are positive semi-definite.
        prop_assert!((jac.dfdx - jac.dfdx.transpose()).abs_diff_eq(DMat3::ZERO, 1e-9 * scale));
        for w in [xi, xj, v, vi, vj] {
            prop_assert!(-w.dot(jac.dfdx * w) >= -1e-9 * scale * w.length_squared());
            prop_assert!(-w.dot(jac.dfdv * w) >= -1e-9 * scale * w.length_squared());
        }
    }
}

/// In compression the exact `−∂f/∂x` is indefinite across the spring (`k (1 − L/|d|) < 0`);
/// the clamped block is `k u uᵀ`: positive semi-definite, zero across.
#[test]
fn the_clamp_keeps_a_compressed_spring_block_positive_semi_definite() {
    let (xi, xj, l, k) = (DVec3::new(0.3, 0.1, -0.2), DVec3::new(-0.1, 0.2, 0.1), 1.0, 50.0);
    let len = (xi - xj).length();
    assert!(len < l);
    let u = (xi - xj) / len;
    let across = u.any_orthonormal_vector();
    let jac = spring_jacobian(xi, xj, l, k, 2.0);
    let fd = fd_jacobian(|x| spring_force(x, xj, DVec3::ZERO, DVec3::ZERO, l, k, 0.0), xi, 1e-6);
    let exact_across = -across.dot(fd * across);
    assert!((exact_across - k * (1.0 - l / len)).abs() < 1e-5 * k && exact_across < 0.0, "{exact_across}");
    assert!((-across.dot(jac.dfdx * across)).abs() < 1e-12 * k);
    assert!((-u.dot(jac.dfdx * u) - k).abs() < 1e-12 * k);
    for w in [u, across, u.cross(across), u + across, DVec3::new(1.0, -2.0, 0.5)] {
        assert!(-w.dot(jac.dfdx * w) >= -1e-12 * k, "{w}");
    }
}

/// The free particles of `sys` and the total force (springs, gravity, external) on them.
fn free_forces(sys: &System, free: &[usize], force: &mut [DVec3]) -> Vec<DVec3> {
    sys.spring_forces_into(force);
    free.iter().map(|&p| force[p] + sys.external_force(p)).collect()
}

/// One backward-Euler step by Newton's method on the dense system `R(Δv) = M Δv − h f(x₀ +
/// h (v₀ + Δv), v₀ + Δv) = 0`, its Jacobian by central differences, solved by LU, to
/// convergence.
fn dense_backward_euler_step(sys: &mut System, h: f64) {
    let free: Vec<usize> = (0..sys.len()).filter(|&p| !sys.particles.is_pinned(p)).collect();
    let (x0, v0) = (sys.particles.position.clone(), sys.particles.velocity.clone());
    let mut force = vec![DVec3::ZERO; sys.len()];
    let n = 3 * free.len();
    let residual = |sys: &mut System, dv: &DVector<f64>, force: &mut [DVec3]| {
        for (a, &p) in free.iter().enumerate() {
            let v = v0[p] + DVec3::new(dv[3 * a], dv[3 * a + 1], dv[3 * a + 2]);
            sys.particles.velocity[p] = v;
            sys.particles.position[p] = x0[p] + h * v;
        }
        let f = free_forces(sys, &free, force);
        DVector::from_fn(n, |r, _| sys.particles.mass[free[r / 3]] * dv[r] - h * f[r / 3][r % 3])
    };
    let mut dv = DVector::zeros(n);
    for _ in 0..50 {
        let r = residual(sys, &dv, &mut force);
        let eps = 1e-7;
        let mut jac = DMatrix::zeros(n, n);
        for col in 0..n {
            let (mut plus, mut minus) = (dv.clone(), dv.clone());
            plus[col] += eps;
            minus[col] -= eps;
            let d = (residual(sys, &plus, &mut force) - residual(sys, &minus, &mut force)) / (2.0 * eps);
            jac.set_column(col, &d);
        }
        let delta = jac.lu().solve(&(-r)).unwrap();
        dv += &delta;
        if delta.norm() <= 1e-15 * dv.norm().max(1e-300) {
            break;
        }
    }
    residual(sys, &dv, &mut force);
}

/// With Newton to convergence and a tight CG tolerance, the stepper is the backward-Euler
/// step of a stiff cloth, whose Jacobian it only approximates (the clamp, no damping position
/// derivative).
#[test]
fn newton_iterations_converge_to_the_dense_backward_euler_step() {
    let spec = scene::load("paper-cloth-5").unwrap();
    let mut sys = spec.build().unwrap();
    sys.set_spring_parameters(Some(1e5), None).unwrap();
    let mut dense = sys.clone();
    let y0 = sys.particles.position[24].y;
    let stepper = run(&mut sys, settings(30, 1e-13, 10_000), spec.dt, 100);
    for _ in 0..100 {
        dense_backward_euler_step(&mut dense, spec.dt);
    }
    let mut worst = 0.0_f64;
    for (a, b) in sys.particles.position.iter().zip(&dense.particles.position) {
        worst = worst.max((*a - *b).length());
    }
    eprintln!("largest position difference from the dense solve: {worst:e}");
    assert!(worst < 1e-9, "largest position difference {worst:e}");
    assert!(sys.particles.position[24].y < y0 - 1e-5, "the cloth falls: {}", sys.particles.position[24].y - y0);
    assert!(stepper.report().converged(), "{:?}", stepper.report());
}

/// No pins, no gravity: the spring forces cancel in pairs and so do the solve's terms, so the
/// momentum is kept to the solve's tolerance (here round-off).
#[test]
fn a_free_cloth_conserves_linear_momentum() {
    let mut spec = scene::load("paper-cloth-5").unwrap();
    spec.gravity = [0.0; 3];
    spec.cloth.as_mut().unwrap().pins = Pins::None;
    let mut sys = spec.build().unwrap();
    for (p, (x, v)) in sys.particles.position.iter_mut().zip(&mut sys.particles.velocity).enumerate() {
        let t = p as f64;
        *x += 0.2 * DVec3::new((1.3 * t).sin(), (0.7 * t).cos(), (2.1 * t).sin());
        *v = DVec3::new(0.5 + (0.9 * t).cos(), (1.7 * t).sin(), -0.3 + (0.4 * t).cos());
    }
    let p0 = sys.momentum();
    let scale: f64 = (0..sys.len()).map(|p| sys.particles.mass[p] * sys.particles.velocity[p].length()).sum();
    let stepper = run(&mut sys, settings(1, 1e-15, 10_000), spec.dt, 100);
    let drift = (sys.momentum() - p0).length();
    assert!(drift <= 1e-12 * scale, "momentum drift {drift:e} of {scale}");
    assert!(sys.particles.position.iter().all(|x| x.is_finite()));
    let _ = stepper;
}

/// A rope pulled at its free end by F settles to the static elongation (n − 1) F / k.
#[test]
fn a_loaded_rope_settles_to_its_static_elongation() {
    let spec = scene::load("rope-10").unwrap();
    let mut sys = spec.build().unwrap();
    let (n, k, f) = (sys.len(), sys.springs.stiffness[0], 2.0);
    let start = sys.particles.position[0].distance(sys.particles.position[n - 1]);
    sys.particles.external_force[n - 1] = DVec3::new(0.0, -f, 0.0);
    run(&mut sys, settings(1, 1e-13, 1000), 0.5, 300);
    let elongation = sys.particles.position[0].distance(sys.particles.position[n - 1]) - start;
    let expected = (n - 1) as f64 * f / k;
    assert!((elongation - expected).abs() < 1e-9, "{elongation} against {expected}");
}

/// The same bits on 1, 2 and 4 threads, with one and with several Newton iterations.
#[test]
fn the_same_bits_on_any_thread_count() {
    let mut sys = scene::load("warp-cloth-64").unwrap().build().unwrap();
    sys.set_spring_parameters(Some(1e5), None).unwrap();
    for newton in [1, 2] {
        let runs: Vec<System> = [1, 2, 4]
            .into_iter()
            .map(|threads| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let mut s = sys.clone();
                pool.install(|| run(&mut s, settings(newton, 1e-8, 1000), 1.0 / 60.0, 3));
                s
            })
            .collect();
        assert_ne!(runs[0].particles.position, sys.particles.position);
        for other in &runs[1..] {
            assert_eq!(runs[0].particles, other.particles, "{newton} Newton iterations");
        }
    }
}

/// A solve capped at too few iterations is reported, through the stepper and through the
/// `Profiled` side channel of a `dyn Stepper`.
#[test]
fn a_capped_solve_is_reported_as_not_converged() {
    let mut sys = scene::load("paper-cloth-5").unwrap().build().unwrap();
    sys.set_spring_parameters(Some(1e5), None).unwrap();
    let mut stepper: Box<dyn Stepper> = Box::new(ImplicitEuler::new(settings(1, 1e-10, 2)));
    stepper.prepare(&sys, 0.01).unwrap();
    stepper.steps(&mut sys, 0.01, 3);
    let report = stepper.as_profiled().unwrap().solve_report().unwrap();
    assert!(!report.converged(), "{report:?}");
    assert_eq!((report.solves, report.unconverged, report.max_iterations, report.iterations), (3, 3, 2, 6));
    assert!(report.worst_relative_residual > 1e-10, "{report:?}");

    let mut fine = regcloth::stepper::registry::find("msm-implicit").unwrap().build(None).unwrap();
    fine.prepare(&sys, 0.01).unwrap();
    fine.steps(&mut sys, 0.01, 3);
    let report = fine.as_profiled().unwrap().solve_report().unwrap();
    assert!(report.converged() && report.solves == 3, "{report:?}");
    assert!(report.worst_relative_residual <= ImplicitSettings::default().cg_tolerance);
    // `prepare` starts a new report.
    fine.prepare(&sys, 0.01).unwrap();
    assert_eq!(fine.as_profiled().unwrap().solve_report().unwrap().solves, 0);
}

/// Figures of the stiff cloth (64², k = 1e5, Δt = 1/60 s, 60 steps) on 2 threads: CG
/// iterations and milliseconds per step. `cargo test --release --test implicit_euler --
/// --ignored --nocapture stiff_cloth_figures`.
#[test]
#[ignore = "a measurement, not a check"]
fn stiff_cloth_figures() {
    let spec = scene::load("stiff-cloth-64").unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    for newton in [1, 3] {
        let mut sys = spec.build().unwrap();
        let t = std::time::Instant::now();
        let stepper = pool.install(|| run(&mut sys, settings(newton, 1e-8, 1000), spec.dt, 60));
        let ms = t.elapsed().as_secs_f64() * 1e3 / 60.0;
        let r = stepper.report();
        eprintln!(
            "stiff-cloth-64, {newton} Newton: {ms:.2} ms/step, {:.1} CG iterations/solve (max {}), {} solves, \
             worst residual {:.2e}, unconverged {}",
            r.mean_iterations(),
            r.max_iterations,
            r.solves,
            r.worst_relative_residual,
            r.unconverged
        );
    }
}

#[cfg(feature = "cli")]
fn simulate(args: &[&str]) -> (Option<i32>, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_regcloth")).arg("simulate").args(args).output().unwrap();
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// `simulate` warns about unconverged solves, fails on them with `--strict`, and refuses the
/// solver flags for a stepper without a solve.
#[cfg(feature = "cli")]
#[test]
fn simulate_warns_about_unconverged_solves_and_strict_fails() {
    let capped = ["stiff-cloth-64", "--integrator", "implicit-euler", "--frames", "2", "--cg-max-iterations", "3"];
    let (code, err) = simulate(&capped);
    assert_eq!(code, Some(0), "{err}");
    assert!(
        err.contains("warning:") && err.contains("worst relative residual") && err.contains("3 iterations"),
        "{err}"
    );
    let (code, err) = simulate(&[&capped[..], &["--strict"]].concat());
    assert_ne!(code, Some(0), "{err}");
    assert!(err.contains("--strict") && err.contains("worst relative residual"), "{err}");
    let (code, err) = simulate(&["stiff-cloth-64", "--integrator", "implicit-euler", "--frames", "2", "--strict"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(!err.contains("warning"), "{err}");
    let (code, err) = simulate(&["spring1d", "--frames", "2", "--newton-iterations", "2"]);
    assert_ne!(code, Some(0));
    assert!(err.contains("--newton-iterations") && err.contains("msm-semi-implicit"), "{err}");
    let (code, err) = simulate(&["spring1d", "--integrator", "implicit-euler", "--cg-tolerance", "0"]);
    assert_ne!(code, Some(0));
    assert!(err.contains("--cg-tolerance"), "{err}");
}
