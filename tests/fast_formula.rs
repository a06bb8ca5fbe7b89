//! The opt-in fast spring formula (`msm-semi-implicit-fast`): its error against the exact
//! formula in ulps over many random springs, its trajectory against the reference's on a cloth,
//! and its bits on 1, 2 and 4 threads and on every strategy.

mod common;
use common::{assert_same, moving_cloth, run, run_frames};

use glam::DVec3;
use regcloth::forces::spring_force;
use regcloth::stepper::semi_implicit_fast::{fast_inv_sqrt, fast_lengths, fast_spring_force, in_fast_range};
use regcloth::stepper::{SemiImplicitEuler, SemiImplicitFastEuler, Strategy};

/// SplitMix64: a fixed, portable stream of random numbers.
struct Random(u64);

impl Random {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [-1, 1).
    fn signed(&mut self) -> f64 {
        2.0 * self.unit() - 1.0
    }
    /// Log-uniform in [10^lo, 10^hi).
    fn log(&mut self, lo: f64, hi: f64) -> f64 {
        10f64.powf(lo + (hi - lo) * self.unit())
    }
    fn direction(&mut self) -> DVec3 {
        loop {
            let d = DVec3::new(self.signed(), self.signed(), self.signed());
            if d.length_squared() > 1e-3 && d.length_squared() <= 1.0 {
                return d.normalize();
            }
        }
    }
}

/// One unit in the last place of `x`.
fn ulp(x: f64) -> f64 {
    let x = x.abs();
    f64::from_bits(x.to_bits() + 1) - x
}

/// `1/|d|` and `|d|` within 3 ulps of the reference's `1/√s` and `√s` (themselves rounded) wherever the fast range holds,
/// and the exact bits elsewhere; from `s = 1e-300` to `1e300`.
#[test]
fn the_lengths_are_within_three_ulps_of_the_exact_ones() {
    let mut rng = Random(7);
    let mut worst: (f64, f64) = (0.0, 0.0);
    for k in 0..1_000_000 {
        let s = if k % 1000 == 0 {
            [0.0, f64::MIN_POSITIVE / 4.0, f64::INFINITY, 1e-300, 1e300][k / 1000 % 5]
        } else {
            rng.log(-300.0, 300.0)
        };
        let (len, inv) = fast_lengths(s);
        let (exact_len, exact_inv) = (s.sqrt(), 1.0 / s.sqrt());
        if !in_fast_range(s) {
            assert_eq!((len.to_bits(), inv.to_bits()), (exact_len.to_bits(), exact_inv.to_bits()), "s = {s:e}");
            continue;
        }
        assert_eq!(inv.to_bits(), fast_inv_sqrt(s).to_bits());
        let e_inv = (inv - exact_inv).abs() / ulp(exact_inv);
        let e_len = (len - exact_len).abs() / ulp(exact_len);
        worst = (worst.0.max(e_inv), worst.1.max(e_len));
    }
    println!("worst error: 1/|d| {} ulp, |d| {} ulp", worst.0, worst.1);
    assert!(worst.0 <= 3.0 && worst.1 <= 3.0, "{worst:?}");
}

/// The force within 8 ulps of the exact formula's, on the scale of its terms
/// (`k|d| + kL + c|v_i − v_j|`, against which the cancellations in `|d| − L` and in the
/// closing speed are measured),
/// over a million springs: lengths from 1e-150 to 1e150 m, a tenth with the rest length equal
/// to the length, stiff and soft, damped and not.
#[test]
fn the_force_is_within_eight_ulps_of_the_exact_one_on_its_terms_scale() {
    let mut rng = Random(11);
    let mut worst = 0.0f64;
    for k in 0..1_000_000 {
        let length = if k % 2 == 0 { rng.log(-150.0, 150.0) } else { rng.log(-3.0, 1.0) };
        let xj = length * DVec3::new(rng.signed(), rng.signed(), rng.signed());
        let xi = xj + length * rng.direction();
        let d = xi - xj;
        let rest = if k % 10 == 0 { d.length() } else { length * rng.log(-0.5, 0.5) };
        let (stiffness, damping) = (rng.log(-1.0, 6.0), if k % 3 == 0 { 0.0 } else { rng.log(-3.0, 2.0) });
        let speed = rng.log(-3.0, 2.0);
        let (vi, vj) = (speed * rng.direction(), speed * rng.direction());
        let exact = spring_force(xi, xj, vi, vj, rest, stiffness, damping);
        let fast = fast_spring_force(xi, xj, vi, vj, rest, stiffness, damping);
        let scale = stiffness * d.length() + stiffness * rest + damping * (vi - vj).length();
        assert!(exact.is_finite() && fast.is_finite(), "{xi} {xj}: {exact} {fast}");
        let error = (fast - exact).abs().max_element() / ulp(scale);
        worst = worst.max(error);
        // Swapping the ends negates it exactly.
        assert_eq!(fast_spring_force(xj, xi, vj, vi, rest, stiffness, damping), -fast);
    }
    println!("worst force error: {worst} ulp of the terms' scale");
    assert!(worst <= 8.0, "{worst}");
}

/// Over 400 steps of a moving cloth the fast stepper stays within 1e-9 of the cloth's size
/// of the reference's trajectory (the few-ulp differences per spring grow, but slowly).
#[test]
fn the_fast_stepper_tracks_the_reference_on_a_cloth() {
    for name in ["warp-cloth-32", "paper-cloth-25"] {
        let (sys, dt) = moving_cloth(name);
        let reference = run(SemiImplicitEuler::default(), sys.clone(), dt, 400, 2);
        let fast = run(SemiImplicitFastEuler::default(), sys.clone(), dt, 400, 2);
        let size = sys.particles.position.iter().map(|x| (*x - sys.particles.position[0]).length()).fold(0.0, f64::max);
        let moved = reference.particles.position.iter().zip(&sys.particles.position).map(|(a, b)| (*a - *b).length());
        let moved = moved.fold(0.0, f64::max);
        let apart = reference.particles.position.iter().zip(&fast.particles.position).map(|(a, b)| (*a - *b).length());
        let apart = apart.fold(0.0, f64::max);
        println!("{name}: moved {moved:e} m, fast against reference {apart:e} m, size {size} m");
        assert!(moved > 1e-3 * size, "{name}: the cloth moves");
        assert!(apart > 0.0, "{name}: the fast formula is not the reference's bits");
        assert!(apart <= 1e-9 * size, "{name}: {apart:e} m apart");
    }
}

/// The same bits on 1, 2 and 4 threads, in single steps and in frames, and on every strategy.
#[test]
fn the_fast_stepper_gives_the_same_bits_on_every_thread_count_and_strategy() {
    for name in ["warp-cloth-64", "cloth-37x23"] {
        let (sys, dt) = moving_cloth(name);
        let one = run(SemiImplicitFastEuler::default(), sys.clone(), dt, 24, 1);
        for threads in [1, 2, 4] {
            let framed = run_frames(SemiImplicitFastEuler::default(), sys.clone(), dt, 3, 8, threads);
            assert_same(&framed, &one, &format!("{name}: frames on {threads} threads"));
            let stepped = run(SemiImplicitFastEuler::default(), sys.clone(), dt, 24, threads);
            assert_same(&stepped, &one, &format!("{name}: steps on {threads} threads"));
        }
        for strategy in [Strategy::PerSpring, Strategy::PerParticle] {
            for plain in [false, true] {
                let mut stepper = SemiImplicitFastEuler::with_strategy(strategy);
                if plain {
                    stepper = stepper.plain_kernels();
                }
                assert_same(&run(stepper, sys.clone(), dt, 24, 2), &one, &format!("{name}: {strategy:?}"));
            }
        }
    }
}
