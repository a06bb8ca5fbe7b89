//! Trust tests of the reference mass-spring simulator: closed forms, equilibria, conservation
//! laws, invariance under rigid motions, and the divergence guard.
//!
//! The longest runs (1e5 steps of a 5×5 cloth, ropes settling to 1e-13 m/s) take about a
//! second in a debug build and a fraction of that under the README's `cargo test --release`.

use glam::{DMat3, DQuat, DVec3};
use regcloth::error::DivergenceReason;
use regcloth::scene::{self, SceneSpec};
use regcloth::stepper::{ExplicitEuler, Integrator, SemiImplicitEuler, Stepper};
use regcloth::{DivergenceGuard, Error, Simulation, System};

/// SplitMix64, for deterministic pseudo-random test inputs.
struct Mix(u64);
impl Mix {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
    fn vec(&mut self) -> DVec3 {
        DVec3::new(self.next(), self.next(), self.next())
    }
}

fn spring1d(k: f64, c: f64, stretch: f64, dt: f64) -> SceneSpec {
    let mut s = scene::builtin::spring1d();
    let p = s.spring1d.as_mut().unwrap();
    p.stiffness = k;
    p.damping = c;
    p.stretch = stretch;
    s.dt = dt;
    s
}

// ---------------------------------------------------------------------------------------------
// spring1d against the closed form of the discrete recurrence
// ---------------------------------------------------------------------------------------------

/// Closed form of a scalar sequence `y_n` that obeys the two-term linear recurrence of a 2×2
/// map with trace `tr` and determinant `det`: `y_{n+1} = tr·y_n − det·y_{n−1}`, from `y_0`
/// and `y_1`. `disc4 = 4·det − tr²` is passed in, computed analytically by the caller to
/// avoid cancellation.
///
/// * `disc4 > 0` (complex eigenvalues `r e^{±iθ}`): `y_n = r^n (C1 cos nθ + C2 sin nθ)`,
///   `r = √det`, `θ = atan2(√disc4, tr)`.
/// * `disc4 < 0` (real eigenvalues `λ±`): `y_n = a λ+^n + b λ−^n`.
fn closed_form(tr: f64, det: f64, disc4: f64, y0: f64, y1: f64, n: u32) -> f64 {
    let nf = f64::from(n);
    if disc4 > 0.0 {
        let r = det.sqrt();
        let theta = disc4.sqrt().atan2(tr);
        let c1 = y0;
        let c2 = (y1 / r - y0 * theta.cos()) / theta.sin();
        // r^n = exp(n/2 · ln det), with ln det from ln_1p for dets close to 1.
        let rn = (0.5 * nf * (det - 1.0).ln_1p()).exp();
        rn * (c1 * (nf * theta).cos() + c2 * (nf * theta).sin())
    } else {
        let s = (-disc4).sqrt();
        let (l1, l2) = (0.5 * (tr + s), 0.5 * (tr - s));
        let a = (y1 - l2 * y0) / (l1 - l2);
        let b = y0 - a;
        a * l1.powi(n as i32) + b * l2.powi(n as i32)
    }
}

/// Runs spring1d with `integrator` and compares (e_n, v_n) with the closed form for
/// `steps` steps. Returns the largest errors (in e, in v).
fn spring1d_vs_closed_form(integrator: Integrator, k: f64, c: f64, d: f64, dt: f64, steps: u32) -> (f64, f64) {
    let spec = spring1d(k, c, d, dt);
    let system = spec.build().unwrap();
    let (m, l) = (1.0, 1.0);
    let mut sim = Simulation::new(system, integrator.stepper(), dt).unwrap();
    // a = h²k/m, b = hc/m. The one-step map [e; v] ↦ A [e; v]:
    //   semi-implicit: A = [[1 − a, h(1 − b)], [−a/h, 1 − b]], tr = 2 − a − b, det = 1 − b,
    //                  4det − tr² = 4a − (a + b)²;
    //   explicit:      A = [[1, h], [−a/h, 1 − b]],           tr = 2 − b,     det = 1 + a − b,
    //                  4det − tr² = 4a − b².
    let (a, b) = (dt * dt * k / m, dt * c / m);
    let (tr, det, disc4, a00, a01, a10, a11) = if integrator == Integrator::SEMI_IMPLICIT_EULER {
        (2.0 - a - b, 1.0 - b, 4.0 * a - (a + b).powi(2), 1.0 - a, dt * (1.0 - b), -a / dt, 1.0 - b)
    } else if integrator == Integrator::EXPLICIT_EULER {
        (2.0 - b, 1.0 + a - b, 4.0 * a - b * b, 1.0, dt, -a / dt, 1.0 - b)
    } else {
        panic!("no closed form for {integrator}")
    };
    let (e0, v0) = (d, 0.0);
    let (e1, v1) = (a00 * e0 + a01 * v0, a10 * e0 + a11 * v0);
    let (mut err_e, mut err_v) = (0.0_f64, 0.0_f64);
    for n in 1..=steps {
        sim.step().unwrap();
        let x = sim.system.particles.position[1];
        let v = sim.system.particles.velocity[1];
        assert_eq!((x.y, x.z, v.y, v.z), (0.0, 0.0, 0.0, 0.0), "spring1d leaves its axis");
        let e_sim = x.x - l;
        err_e = err_e.max((e_sim - closed_form(tr, det, disc4, e0, e1, n)).abs());
        err_v = err_v.max((v.x - closed_form(tr, det, disc4, v0, v1, n)).abs());
    }
    eprintln!("{} k {k} c {c} d {d} dt {dt}: max error e {err_e:e}, v {err_v:e}", integrator.name());
    (err_e, err_v)
}

#[test]
fn spring1d_semi_implicit_matches_closed_form_undamped() {
    // The built-in scene: k = 100, m = 1, d = 0.5, dt = 0.01; 1000 steps ≈ 16 periods.
    let (ee, ev) = spring1d_vs_closed_form(Integrator::SEMI_IMPLICIT_EULER, 100.0, 0.0, 0.5, 0.01, 1000);
    assert!(ee < 1e-12 && ev < 1e-12, "errors e {ee:e}, v {ev:e}");
}

#[test]
fn spring1d_semi_implicit_matches_closed_form_damped_and_compressed() {
    for (k, c, d, dt) in [(250.0, 0.5, -0.3, 0.01), (1000.0, 2.0, 0.2, 0.005), (750.0, 5.0, 0.7, 0.02)] {
        let (ee, ev) = spring1d_vs_closed_form(Integrator::SEMI_IMPLICIT_EULER, k, c, d, dt, 1000);
        assert!(ee < 1e-12 && ev < 1e-12, "k {k} c {c} d {d} dt {dt}: errors e {ee:e}, v {ev:e}");
    }
}

#[test]
fn spring1d_semi_implicit_matches_closed_form_overdamped() {
    // (a + b)² > 4a: real eigenvalues.
    let (ee, ev) = spring1d_vs_closed_form(Integrator::SEMI_IMPLICIT_EULER, 100.0, 30.0, 0.5, 0.01, 1000);
    assert!(ee < 1e-12 && ev < 1e-12, "errors e {ee:e}, v {ev:e}");
}

#[test]
fn spring1d_explicit_euler_matches_its_closed_form_and_grows() {
    // Explicit Euler's amplitude grows as (1 + a)^{n/2}, 4.4x over 300 steps: start at d = 0.2
    // so that the particle never crosses the anchor (the map is linear only while x > 0), and
    // compare relative to the growth.
    let (ee, ev) = spring1d_vs_closed_form(Integrator::EXPLICIT_EULER, 100.0, 0.0, 0.2, 0.01, 300);
    let growth = (1.0_f64 + 0.01).powf(150.0);
    assert!(ee < 1e-12 * growth && ev < 1e-11 * growth, "errors e {ee:e}, v {ev:e}");
    let spec = spring1d(100.0, 0.0, 0.2, 0.01);
    let mut sim = Simulation::new(spec.build().unwrap(), Integrator::EXPLICIT_EULER.stepper(), 0.01).unwrap();
    let e0 = sim.system.energy().total();
    sim.run(300).unwrap();
    assert!(sim.system.energy().total() > 4.0 * e0, "explicit Euler gains energy on an undamped spring");
}

#[test]
fn closed_form_helper_is_right_on_a_hand_computed_case() {
    // Semi-implicit, a = 0.25 (h = 0.5, k = 1, m = 1), b = 0: A = [[0.75, 0.5], [-0.5, 1]].
    // From (1, 0): (0.75, -0.5), then (0.3125, -0.875), then (-0.203125, -1.03125).
    let (tr, det, disc4) = (1.75, 1.0, 4.0 * 0.25 - 0.0625);
    let e = [1.0, 0.75, 0.3125, -0.203125];
    for (n, want) in e.iter().enumerate() {
        let got = closed_form(tr, det, disc4, 1.0, 0.75, n as u32);
        assert!((got - want).abs() < 1e-15, "n {n}: {got} vs {want}");
    }
}

// ---------------------------------------------------------------------------------------------
// Static equilibrium of a rope pulled at its free end
// ---------------------------------------------------------------------------------------------

#[test]
fn rope_pulled_at_free_end_settles_to_n_minus_1_f_over_k() {
    for (nodes, k, f) in [(2usize, 100.0, 5.0), (5, 250.0, 20.0), (10, 100.0, 5.0), (10, 1000.0, 50.0)] {
        let mut spec = scene::builtin::rope(nodes);
        let rope = spec.rope.as_mut().unwrap();
        rope.stiffness = k;
        rope.damping = 10.0;
        spec.forces.push(scene::ForceSpec { particle: nodes - 1, force: [0.0, -f, 0.0] });
        let system = spec.build().unwrap();
        let mut sim = Simulation::new(system, Integrator::SEMI_IMPLICIT_EULER.stepper(), spec.dt).unwrap();
        let mut settled = false;
        for _ in 0..400 {
            sim.run(500).unwrap();
            let vmax = sim.system.particles.velocity.iter().map(|v| v.length()).fold(0.0, f64::max);
            if vmax < 1e-13 {
                settled = true;
                break;
            }
        }
        assert!(settled, "rope-{nodes} k {k} did not settle in {} steps", sim.steps());
        let x = &sim.system.particles.position;
        let total = x[0].distance(x[nodes - 1]) - (nodes - 1) as f64 * 1.0;
        let want = (nodes - 1) as f64 * f / k;
        assert!(((total - want) / want).abs() < 1e-9, "rope-{nodes} k {k}: elongation {total} vs {want}");
        for s in 1..nodes {
            let e = x[s].distance(x[s - 1]) - 1.0;
            assert!(((e - f / k) / (f / k)).abs() < 1e-9, "spring {s}: {e} vs {}", f / k);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Conservation laws
// ---------------------------------------------------------------------------------------------

/// paper-cloth-5 with no pins and no gravity, randomly displaced and with random velocities.
fn free_cloth(damping: f64, seed: u64) -> System {
    let mut spec = scene::builtin::paper_cloth(5);
    spec.gravity = [0.0; 3];
    let cloth = spec.cloth.as_mut().unwrap();
    cloth.pins = scene::Pins::None;
    cloth.damping = damping;
    let mut sys = spec.build().unwrap();
    let mut rng = Mix(seed);
    for p in 0..sys.len() {
        sys.particles.position[p] += 0.1 * rng.vec();
        sys.particles.velocity[p] = rng.vec();
    }
    sys
}

fn angular_momentum(sys: &System) -> DVec3 {
    let ps = &sys.particles;
    (0..ps.len()).map(|p| ps.mass[p] * ps.position[p].cross(ps.velocity[p])).sum()
}

#[test]
fn free_cloth_conserves_momentum_to_round_off() {
    for damping in [0.0, 1.0] {
        let sys = free_cloth(damping, 7);
        let (p0, l0) = (sys.momentum(), angular_momentum(&sys));
        let scale: f64 = sys.particles.velocity.iter().map(|v| v.length()).sum();
        let mut sim = Simulation::new(sys, Integrator::SEMI_IMPLICIT_EULER.stepper(), 0.01).unwrap();
        let mut worst = (0.0_f64, 0.0_f64);
        for _ in 0..100 {
            sim.run(100).unwrap();
            worst.0 = worst.0.max((sim.system.momentum() - p0).length());
            worst.1 = worst.1.max((angular_momentum(&sim.system) - l0).length());
        }
        assert!(worst.0 < 1e-12 * scale, "damping {damping}: momentum drift {:e} (scale {scale})", worst.0);
        // Symplectic Euler also keeps angular momentum for central forces:
        // L' = Σ m x_n × v_{n+1} = L + Δt Σ x_n × f_n = L.
        assert!(worst.1 < 1e-10 * scale, "damping {damping}: angular momentum drift {:e}", worst.1);
    }
}

#[test]
fn undamped_energy_stays_bounded_over_1e5_steps() {
    // The hanging paper cloth, undamped: pins and gravity, 1e5 steps of 0.01 s.
    let mut spec = scene::builtin::paper_cloth(5);
    spec.cloth.as_mut().unwrap().damping = 0.0;
    let mut sim = Simulation::new(spec.build().unwrap(), Integrator::SEMI_IMPLICIT_EULER.stepper(), spec.dt).unwrap();
    let e0 = sim.system.energy().total();
    let (mut max_dev, mut max_kinetic) = (0.0_f64, 0.0_f64);
    let (mut first, mut last) = (0.0, 0.0);
    let steps = 100_000;
    for n in 0..steps {
        sim.step().unwrap();
        let e = sim.system.energy();
        let dev = e.total() - e0;
        max_dev = max_dev.max(dev.abs());
        max_kinetic = max_kinetic.max(e.kinetic);
        if n < 10_000 {
            first += dev / 1e4;
        } else if n >= steps - 10_000 {
            last += dev / 1e4;
        }
    }
    // The energy exchanged is of order max_kinetic; the symplectic error only oscillates.
    assert!(max_kinetic > 10.0, "the cloth should swing: max kinetic {max_kinetic}");
    assert!(max_dev < 0.1 * max_kinetic, "energy deviation {max_dev:e} vs kinetic {max_kinetic:e}");
    assert!((last - first).abs() < 0.02 * max_kinetic, "energy drifts: mean {first:e} then {last:e}");

    // The same check fails for explicit Euler, which pumps energy in.
    let mut stepper = ExplicitEuler::default();
    let mut sys = spec.build().unwrap();
    stepper.prepare(&sys, spec.dt).unwrap();
    for _ in 0..2000 {
        stepper.step(&mut sys, spec.dt);
    }
    let gain = sys.energy().total() - e0;
    assert!(gain.is_nan() || gain.abs() >= 0.1 * max_kinetic, "explicit Euler should gain energy: {gain:e}");
}

// ---------------------------------------------------------------------------------------------
// Rigid motions
// ---------------------------------------------------------------------------------------------

fn transformed(sys: &System, rot: DMat3, shift: DVec3) -> System {
    let mut t = sys.clone();
    let ps = &mut t.particles;
    for p in 0..ps.len() {
        ps.position[p] = rot * ps.position[p] + shift;
        ps.velocity[p] = rot * ps.velocity[p];
        ps.external_force[p] = rot * ps.external_force[p];
    }
    t.gravity = rot * t.gravity;
    t
}

#[test]
fn translated_and_rotated_cloth_gives_transformed_trajectory() {
    // paper-cloth-5 under gravity with pins, plus velocities and a side force, so every axis moves.
    let spec = scene::builtin::paper_cloth(5);
    let mut base = spec.build().unwrap();
    let mut rng = Mix(11);
    for p in 0..base.len() {
        if !base.particles.is_pinned(p) {
            base.particles.velocity[p] = rng.vec();
        }
    }
    base.particles.external_force[24] = DVec3::new(0.0, 0.0, 3.0);
    let cases = [
        (DMat3::IDENTITY, DVec3::new(12.5, -3.25, 100.0)),
        (DMat3::from_quat(DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7)), DVec3::ZERO),
        (
            DMat3::from_quat(DQuat::from_axis_angle(DVec3::new(-0.3, 0.1, 1.0).normalize(), 2.9)),
            DVec3::new(-4.0, 7.0, 1.5),
        ),
    ];
    // Explicit Euler amplifies round-off (it is at best marginally stable here): fewer steps.
    for (integrator, frames) in [(Integrator::SEMI_IMPLICIT_EULER, 100), (Integrator::EXPLICIT_EULER, 20)] {
        for (rot, shift) in cases {
            let mut a = Simulation::new(base.clone(), integrator.stepper(), spec.dt).unwrap();
            let mut b = Simulation::new(transformed(&base, rot, shift), integrator.stepper(), spec.dt).unwrap();
            let mut worst = 0.0_f64;
            for _ in 0..frames {
                a.run(10).unwrap();
                b.run(10).unwrap();
                for p in 0..base.len() {
                    let want = rot * a.system.particles.position[p] + shift;
                    worst = worst.max((b.system.particles.position[p] - want).abs().max_element());
                    let want_v = rot * a.system.particles.velocity[p];
                    worst = worst.max((b.system.particles.velocity[p] - want_v).abs().max_element());
                }
            }
            eprintln!("{}: rotation + shift {shift}: deviation {worst:e}", integrator.name());
            assert!(worst < 1e-10, "{}: deviation {worst:e} for shift {shift}", integrator.name());
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Stepper basics
// ---------------------------------------------------------------------------------------------

#[test]
fn semi_implicit_step_is_kick_then_drift() {
    // One free particle under gravity and a constant force: v1 = v0 + dt (g + f/m), x1 = x0 + dt v1.
    let text = "name = \"p\"\ndt = 0.1\ngravity = [0.0, -10.0, 0.0]\n\
                [[particles]]\nposition = [1.0, 2.0, 3.0]\nvelocity = [0.5, 0.0, 0.0]\nmass = 2.0\n\
                [[forces]]\nparticle = 0\nforce = [4.0, 0.0, 0.0]\n";
    let spec = SceneSpec::from_toml(text, "t.toml".as_ref()).unwrap();
    let mut sys = spec.build().unwrap();
    let mut st = SemiImplicitEuler::default();
    st.prepare(&sys, 0.1).unwrap();
    st.step(&mut sys, 0.1);
    let v = DVec3::new(0.5 + 0.1 * 2.0, -1.0, 0.0);
    assert_eq!(sys.particles.velocity[0], v);
    assert_eq!(sys.particles.position[0], DVec3::new(1.0, 2.0, 3.0) + 0.1 * v);
    let mut sys = spec.build().unwrap();
    let mut ex = ExplicitEuler::default();
    ex.prepare(&sys, 0.1).unwrap();
    ex.step(&mut sys, 0.1);
    assert_eq!(sys.particles.position[0], DVec3::new(1.05, 2.0, 3.0));
    assert_eq!(sys.particles.velocity[0], v);
}

#[test]
fn pinned_particles_never_move() {
    let spec = scene::builtin::paper_cloth(5);
    let sys = spec.build().unwrap();
    let start = sys.particles.position.clone();
    for integrator in Integrator::all() {
        let mut sim = Simulation::new(sys.clone(), integrator.stepper(), spec.dt).unwrap();
        sim.run(200).unwrap();
        for (p, x0) in start.iter().enumerate().take(5) {
            assert_eq!(sim.system.particles.position[p], *x0);
            assert_eq!(sim.system.particles.velocity[p], DVec3::ZERO);
        }
        assert!(sim.system.particles.position[24].y < start[24].y - 0.1, "the cloth falls");
    }
}

#[test]
fn prepare_rejects_bad_dt() {
    let sys = scene::builtin::spring1d().build().unwrap();
    for dt in [0.0, -0.01, f64::NAN, f64::INFINITY] {
        for integrator in Integrator::all() {
            match Simulation::new(sys.clone(), integrator.stepper(), dt) {
                Err(Error::InvalidParameter { field, value, .. }) => {
                    assert_eq!(field, "dt");
                    assert_eq!(value, dt.to_string());
                }
                other => panic!("dt {dt}: expected an invalid dt, got {:?}", other.map(|_| ())),
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Divergence guard
// ---------------------------------------------------------------------------------------------

fn diverged(r: regcloth::Result<()>) -> regcloth::Divergence {
    match r {
        Err(Error::Diverged(d)) => d,
        other => panic!("expected a divergence, got {other:?}"),
    }
}

#[test]
fn stiff_semi_implicit_cloth_diverges_with_step_and_particle() {
    let spec = scene::builtin::paper_cloth(5);
    let mut sys = spec.build().unwrap();
    sys.set_spring_parameters(Some(1e7), None).unwrap();
    let mut sim = Simulation::new(sys, Integrator::SEMI_IMPLICIT_EULER.stepper(), spec.dt).unwrap();
    let d = diverged(sim.run(10_000));
    assert_eq!(sim.steps(), d.step, "the diverged step is not counted");
    assert!(d.step < 100, "diverges fast, at {}", d.step);
    assert!(d.particle >= 5 && d.particle < 25, "a free particle: {}", d.particle);
    let msg = Error::Diverged(d.clone()).to_string();
    assert!(
        msg.contains(&format!("step {}", d.step + 1)) && msg.contains(&format!("particle {}", d.particle)),
        "{msg}"
    );
}

#[test]
fn guard_reports_each_reason() {
    let spec = scene::builtin::rope(3);
    let sys = spec.build().unwrap();
    let guard = DivergenceGuard::default();
    assert_eq!(guard.check(&sys, 0), None);

    let mut s = sys.clone();
    s.particles.velocity[2].x = f64::NAN;
    let d = guard.check(&s, 41).unwrap();
    assert_eq!((d.step, d.particle, d.reason), (41, 2, DivergenceReason::NonFinite));

    let mut s = sys.clone();
    s.particles.position[1].y = f64::INFINITY;
    assert_eq!(guard.check(&s, 0).unwrap().reason, DivergenceReason::NonFinite);

    let mut s = sys.clone();
    s.particles.velocity[1] = DVec3::new(0.0, 2e4, 0.0);
    let d = guard.check(&s, 3).unwrap();
    assert_eq!(d.particle, 1);
    assert_eq!(d.reason, DivergenceReason::Speed { speed: 2e4, limit: 1e4 });

    // Spring 1 joins node 2 (its i) and node 1; stretched to 12 rest lengths.
    let mut s = sys.clone();
    s.particles.position[2] = s.particles.position[1] + DVec3::new(0.0, -12.0, 0.0);
    let d = guard.check(&s, 9).unwrap();
    assert_eq!(d.particle, 2);
    match d.reason {
        DivergenceReason::Stretch { spring, ratio, limit } => {
            assert_eq!((spring, limit), (1, 10.0));
            assert!((ratio - 12.0).abs() < 1e-12);
        }
        r => panic!("expected a stretch, got {r:?}"),
    }
    // Just under the bound passes.
    s.particles.position[2] = s.particles.position[1] + DVec3::new(0.0, -9.99, 0.0);
    assert_eq!(guard.check(&s, 9), None);

    // Infinity turns bounds off; bad bounds are rejected by name.
    let off = DivergenceGuard { max_stretch_ratio: f64::INFINITY, max_speed: f64::INFINITY, max_energy_gain: None };
    let mut s = sys.clone();
    s.particles.position[2].y = -1e6;
    s.particles.velocity[2].y = -1e6;
    assert_eq!(off.check(&s, 0), None);
    s.particles.velocity[2].y = f64::NAN;
    assert_eq!(off.check(&s, 0).unwrap().reason, DivergenceReason::NonFinite);
    s.particles.velocity[2].y = f64::NEG_INFINITY;
    assert_eq!(off.check(&s, 0).unwrap().reason, DivergenceReason::NonFinite);
    let bad = DivergenceGuard { max_speed: -1.0, ..DivergenceGuard::default() };
    assert!(bad.validate().unwrap_err().to_string().contains("guard.max_speed = -1"));
    assert!(DivergenceGuard::default().validate().is_ok());
}

#[test]
fn energy_bound_stops_explicit_euler_but_not_semi_implicit() {
    let spec = scene::builtin::paper_cloth(5);
    let guard = DivergenceGuard { max_energy_gain: Some(50.0), ..DivergenceGuard::default() };
    let mut sie = Simulation::new(spec.build().unwrap(), Integrator::SEMI_IMPLICIT_EULER.stepper(), spec.dt).unwrap();
    sie.guard = guard;
    sie.run(3000).unwrap();
    let mut ee = Simulation::new(spec.build().unwrap(), Integrator::EXPLICIT_EULER.stepper(), spec.dt).unwrap();
    ee.guard = guard;
    let d = diverged(ee.run(100_000));
    match d.reason {
        DivergenceReason::Energy { gain, limit } => assert!(gain > limit && limit == 50.0),
        r => panic!("expected the energy bound first, got {r:?}"),
    }
    let ps = &ee.system.particles;
    let ke = |p: usize| ps.mass[p] * ps.velocity[p].length_squared();
    assert!((0..ps.len()).all(|p| ke(p) <= ke(d.particle)), "names the most energetic particle");
    assert!(Error::Diverged(d).to_string().contains("total energy rose by"));
}

#[test]
fn particles_that_come_to_coincide_are_reported_not_silent() {
    // Two free particles flying into each other on one spring: NaN direction at contact.
    let text = "name = \"c\"\ndt = 0.5\n\
                [[particles]]\nposition = [-1.0, 0.0, 0.0]\nvelocity = [1.0, 0.0, 0.0]\nmass = 1.0\n\
                [[particles]]\nposition = [1.0, 0.0, 0.0]\nvelocity = [-1.0, 0.0, 0.0]\nmass = 1.0\n\
                [[springs]]\ni = 0\nj = 1\nstiffness = 0.0\n";
    let spec = SceneSpec::from_toml(text, "c.toml".as_ref()).unwrap();
    let mut sim = Simulation::new(spec.build().unwrap(), Integrator::SEMI_IMPLICIT_EULER.stepper(), spec.dt).unwrap();
    let d = diverged(sim.run(10));
    assert_eq!(d.reason, DivergenceReason::NonFinite);
    assert_eq!(d.step, 2, "they meet after step 2; step 3 computes the NaN force");
}

/// An infinite stretch bound skips the stretch pass (the CLI's `--max-stretch inf`), and still
/// catches non-finite positions in the particle pass.
#[test]
fn an_infinite_stretch_bound_never_fails_but_non_finite_still_does() {
    let spec = scene::builtin::rope(3);
    let mut sys = spec.build().unwrap();
    sys.particles.position[2].y -= 1e6;
    let finite = DivergenceGuard::default();
    assert!(matches!(finite.check(&sys, 0).unwrap().reason, DivergenceReason::Stretch { .. }));
    let off = DivergenceGuard { max_stretch_ratio: f64::INFINITY, ..DivergenceGuard::default() };
    assert_eq!(off.check(&sys, 0), None);
    sys.particles.position[1].x = f64::NAN;
    assert_eq!(off.check(&sys, 3).unwrap().reason, DivergenceReason::NonFinite);
}
