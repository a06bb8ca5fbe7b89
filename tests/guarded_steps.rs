//! `Simulation::run`, which steps through `Stepper::steps_within` (the state checked against
//! the guard's bounds on every thread, as it is stepped), against `Simulation::step` called
//! once per step (the guard's full check after every step): the same result, the same step
//! count and the same bits, for runs that pass and for runs that break each bound, with every
//! fast stepper, on 1, 2 and 3 threads.

mod common;
use common::bits;

use regcloth::experiments::bench::thread_pool;
use regcloth::learning::{LinearSpring, TrainingFrame};
use regcloth::stepper::{LearntAveraged, LearntSuperposed, SemiImplicitEuler, StateBounds, Stepper, Strategy};
use regcloth::{DivergenceGuard, DivergenceReason, Error, Simulation, System};

/// Every fast stepper for `sys`: the reference with each strategy, and both learnt assemblies
/// of the exact model of its springs.
fn steppers(sys: &System, dt: f64) -> Vec<(&'static str, Box<dyn Stepper>)> {
    let sp = &sys.springs;
    let frame = TrainingFrame { dt, mass: sys.particles.mass[0], rest_length: 0.7 };
    let model = LinearSpring::analytic(sp.stiffness[0], sp.damping[0], frame);
    vec![
        ("msm stencil", Box::new(SemiImplicitEuler::with_strategy(Strategy::Stencil))),
        ("msm per-spring", Box::new(SemiImplicitEuler::with_strategy(Strategy::PerSpring))),
        ("superposed stencil", Box::new(LearntSuperposed::with_strategy(model, Strategy::Stencil))),
        ("superposed per-particle", Box::new(LearntSuperposed::with_strategy(model, Strategy::PerParticle))),
        ("averaged stencil", Box::new(LearntAveraged::with_strategy(model, Strategy::Stencil))),
    ]
}

/// What a run ended with: its result, steps counted, and the state's bits.
type Outcome = (std::result::Result<(), String>, u64, Vec<[u64; 3]>, Vec<[u64; 3]>);

fn outcome(result: regcloth::Result<()>, sim: &Simulation) -> Outcome {
    let result = result.map_err(|e| match e {
        Error::Diverged(d) => format!("{d:?}"),
        other => panic!("not a divergence: {other}"),
    });
    (result, sim.steps(), bits(&sim.system.particles.position), bits(&sim.system.particles.velocity))
}

/// Runs `frames` frames of `substeps` both ways, with each stepper, on 1, 2 and 3 threads, and
/// returns the reasons the runs stopped (`None` for a run that passed).
fn compare(sys: &System, dt: f64, guard: DivergenceGuard, frames: usize, substeps: u64) -> Vec<Option<String>> {
    let mut reasons = Vec::new();
    for threads in [1, 2, 3] {
        let pool = thread_pool(threads).unwrap();
        for (name, _) in steppers(sys, dt) {
            let make = || {
                let stepper = steppers(sys, dt).into_iter().find(|(n, _)| *n == name).unwrap().1;
                let mut sim = Simulation::new(sys.clone(), stepper, dt).unwrap();
                sim.guard = guard;
                sim
            };
            let (framed, one_by_one) = pool.install(|| {
                let mut sim = make();
                let result = (0..frames).try_for_each(|_| sim.run(substeps));
                let framed = outcome(result, &sim);
                let mut sim = make();
                let result = (0..frames as u64 * substeps).try_for_each(|_| sim.step());
                (framed, outcome(result, &sim))
            });
            assert_eq!(framed.0, one_by_one.0, "{name}, {threads} threads: the result");
            assert_eq!(framed.1, one_by_one.1, "{name}, {threads} threads: the step count");
            assert!(framed.2 == one_by_one.2 && framed.3 == one_by_one.3, "{name}, {threads} threads: the state");
            reasons.push(framed.0.err());
        }
    }
    reasons
}

/// A 48 × 40 cloth: two blocks on two threads and three on three, so the checks run on
/// several threads.
fn cloth() -> (System, f64) {
    common::moving_cloth("cloth-48x40")
}

#[test]
fn a_run_within_the_bounds_is_the_same_run() {
    let (sys, dt) = cloth();
    let reasons = compare(&sys, dt, DivergenceGuard::default(), 4, 16);
    assert!(reasons.iter().all(Option::is_none), "{reasons:?}");
}

#[test]
fn a_run_that_breaks_the_stretch_bound_stops_at_the_same_step() {
    let (sys, dt) = cloth();
    let guard = DivergenceGuard { max_stretch_ratio: 1.002, ..DivergenceGuard::default() };
    let reasons = compare(&sys, dt, guard, 8, 16);
    assert!(reasons.iter().all(|r| r.as_ref().is_some_and(|r| r.contains("Stretch"))), "{reasons:?}");
}

#[test]
fn a_run_that_breaks_the_speed_bound_stops_at_the_same_step() {
    let (sys, dt) = cloth();
    let guard = DivergenceGuard { max_speed: 0.45, max_stretch_ratio: f64::INFINITY, ..DivergenceGuard::default() };
    let reasons = compare(&sys, dt, guard, 8, 16);
    assert!(reasons.iter().all(|r| r.as_ref().is_some_and(|r| r.contains("Speed"))), "{reasons:?}");
}

/// With both bounds off, the guard still stops a run whose state overflows: a non-finite
/// value, or a speed whose square is infinite.
#[test]
fn a_run_that_blows_up_stops_at_the_first_overflow() {
    let (mut sys, dt) = cloth();
    sys.set_spring_parameters(Some(1e9), None).unwrap();
    let off = DivergenceGuard { max_speed: f64::INFINITY, max_stretch_ratio: f64::INFINITY, max_energy_gain: None };
    let reasons = compare(&sys, dt, off, 40, 16);
    let overflow = |r: &String| r.contains("NonFinite") || r.contains("speed: inf");
    assert!(reasons.iter().all(|r| r.as_ref().is_some_and(overflow)), "{reasons:?}");
}

/// A break in the last step of a call, and one in its first, are both found: the stretch
/// bound is set between the longest spring after step `k` and the one after step `k + 1`.
#[test]
fn a_break_at_either_end_of_a_frame_is_found() {
    let (sys, dt) = cloth();
    let mut probe = Simulation::new(sys.clone(), Box::new(SemiImplicitEuler::default()), dt).unwrap();
    probe.guard = DivergenceGuard { max_stretch_ratio: f64::INFINITY, ..DivergenceGuard::default() };
    let longest = |s: &System| {
        (0..s.springs.len())
            .map(|k| {
                let (i, j) = (s.springs.i[k] as usize, s.springs.j[k] as usize);
                s.particles.position[i].distance(s.particles.position[j]) / s.springs.rest_length[k]
            })
            .fold(0.0, f64::max)
    };
    let mut ratios = vec![longest(&sys)];
    for _ in 0..48 {
        probe.step().unwrap();
        ratios.push(longest(&probe.system));
    }
    // The first step whose state is longer than every state before it, at or after `from`.
    let record_after =
        |from: usize| (from..ratios.len()).find(|&k| ratios[k] > ratios[..k].iter().copied().fold(0.0, f64::max));
    for (from, substeps) in [(16, 16), (17, 16), (31, 16), (5, 7)] {
        let k = record_after(from).unwrap_or_else(|| panic!("no state after step {from} is the longest so far"));
        let earlier = ratios[..k].iter().copied().fold(0.0, f64::max);
        let guard = DivergenceGuard { max_stretch_ratio: 0.5 * (earlier + ratios[k]), ..DivergenceGuard::default() };
        let reasons = compare(&sys, dt, guard, 48usize.div_ceil(substeps as usize), substeps);
        assert!(reasons.iter().all(|r| r.as_ref().is_some_and(|r| r.contains("Stretch"))), "k = {k}: {reasons:?}");
    }
}

/// The bounds and the guard decide alike, with the non-finite check on when both bounds are
/// off.
#[test]
fn the_bounds_and_the_guard_agree() {
    let (sys, _) = cloth();
    let guard = DivergenceGuard::default();
    let bounds = guard.state_bounds();
    assert_eq!(bounds, StateBounds { max_speed: 1e4, max_stretch_ratio: 10.0 });
    assert!(bounds.holds(&sys) && guard.check(&sys, 0).is_none());
    let mut s = sys.clone();
    s.particles.velocity[17].y = f64::NAN;
    let off = DivergenceGuard { max_speed: f64::INFINITY, max_stretch_ratio: f64::INFINITY, max_energy_gain: None };
    assert!(!off.state_bounds().holds(&s));
    assert_eq!(off.check(&s, 3).map(|d| d.reason), Some(DivergenceReason::NonFinite));
}
