//! Equivalence checks of the stencil's modes, for the methods' tests: every mode gives the
//! same bits.

use super::{
    detect::GridStencil,
    method::RowMethod,
    rows::{StateRow, CHUNK},
    runner::StencilRunner,
    tuning::StencilTuning,
};
use crate::stepper::isa;
use crate::stepper::isa::Isa;
use crate::stepper::StateBounds;
use crate::system::System;
use glam::DVec3;

/// Checks that blocks stepped whole give the bits of blocks stepped row by row for `method`
/// (whose per-direction data must cover six directions, and whose per-particle data, 2000
/// particles): on cloths of odd and even widths, one with the bend springs left out, on 1, 2
/// and 3 threads (uneven blocks), by `step` and by `steps_within`, whose verdict on bounds that
/// break must agree too (part-way, for the reference); several blocks both meeting at a barrier
/// and handing off.
pub(crate) fn assert_whole_blocks_match<K: RowMethod>(method: &K) {
    for mut sys in test_cloths() {
        for (p, v) in sys.particles.velocity.iter_mut().enumerate() {
            *v = DVec3::new((p as f64 * 0.37).sin(), (p as f64 * 0.11).cos(), 0.2);
        }
        sys.particles.external_force[3] = DVec3::new(0.5, -2.0, 0.25);
        let dt = 2e-3;
        // Speeds start below 1.5 m/s: gravity raises them past it part-way through the
        // reference's run; the learnt test models break it at once.
        let bounds = StateBounds { max_speed: 1.5, max_stretch_ratio: 10.0 };
        let run = |whole: bool, hand_off: bool, threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut s = sys.clone();
                let tuning = StencilTuning::default().with_whole_blocks(whole).with_hand_off(hand_off);
                let mut runner = tuned_runner::<K>(&s, tuning);
                for _ in 0..3 {
                    runner.step(Isa::detect(), method, &mut s, dt);
                }
                runner.steps(Isa::detect(), method, &mut s, dt, 4);
                let mut broken = s.clone();
                let verdict = runner.steps_within(Isa::detect(), method, &mut broken, dt, 400, Some(&bounds));
                (s, broken, verdict)
            })
        };
        let bits = bits_of;
        let (rows, rows_broken, rows_verdict) = run(false, false, 1);
        assert!(rows_verdict.is_some(), "the bound breaks");
        for (threads, hand_off) in [(1, false), (2, false), (3, false), (2, true), (3, true)] {
            let (whole, whole_broken, verdict) = run(true, hand_off, threads);
            let case = format!("{} particles, {threads} threads, hand-off {hand_off}", sys.len());
            assert_eq!(bits(&whole), bits(&rows), "{case}");
            assert_eq!(verdict, rows_verdict, "{case}");
            assert_eq!(bits(&whole_broken), bits(&rows_broken), "{case}");
        }
    }
}

/// Checks that stepping two steps at a time ([`step_pair_block`], with the compact ring) gives
/// the bits of stepping one at a time for `method` (per-direction data for six directions,
/// per-particle data for 2000 particles): on the cloths of [`assert_whole_blocks_match`], on 1,
/// 2 and 3 threads, streamed or not, for odd and even counts of `steps`, and for
/// `steps_within` with bounds that break at even and at odd steps of the run (where the
/// intermediate state, only handed on between the sweeps, must be stepped again).
pub(crate) fn assert_pairs_match<K: RowMethod>(method: &K) {
    let mut parities = [false; 2];
    for mut sys in test_cloths() {
        for (p, v) in sys.particles.velocity.iter_mut().enumerate() {
            *v = DVec3::new((p as f64 * 0.37).sin(), (p as f64 * 0.11).cos(), 0.2);
        }
        sys.particles.external_force[3] = DVec3::new(0.5, -2.0, 0.25);
        let dt = 2e-3;
        let run = |pairs: bool, stream: bool, threads: usize, lead: usize, max_speed: f64| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut s = sys.clone();
                let tuning = StencilTuning::default().with_whole_blocks(false).with_pairs(pairs).with_streaming(stream);
                let mut runner = tuned_runner::<K>(&s, tuning);
                runner.steps(Isa::detect(), method, &mut s, dt, lead);
                let mut broken = s.clone();
                let bounds = StateBounds { max_speed, max_stretch_ratio: max_speed.max(10.0) };
                let verdict = runner.steps_within(Isa::detect(), method, &mut broken, dt, 400, Some(&bounds));
                runner.steps(Isa::detect(), method, &mut s, dt, 4);
                (bits_of(&s), bits_of(&broken), verdict)
            })
        };
        for lead in [5, 6] {
            // Gravity breaks the lower speeds part-way through the reference's run; the
            // superposed test model grows tenfold a step and breaks the higher ones.
            for max_speed in [1.5, 1.6, 1.8, 2.5, 1e3, 1e4, 1e6] {
                let single = run(false, false, 1, lead, max_speed);
                if let Some(k) = single.2 {
                    parities[k % 2] |= k > 0;
                }
                for (threads, stream) in [(1, false), (2, false), (3, false), (1, true), (2, true)] {
                    let case = format!(
                        "{} particles, {threads} threads, stream {stream}, {lead} steps first, max speed {max_speed}",
                        sys.len()
                    );
                    assert_eq!(run(true, stream, threads, lead, max_speed), single, "{case}");
                }
            }
        }
    }
    assert_eq!(parities, [true, true], "the bounds break at even and odd steps past the first");
}

/// The cloths the stencil's equivalence checks run on: odd and even widths, narrow and wide
/// blocks, and one without its bend springs (the other sign patterns of the gather).
pub(super) fn test_cloths() -> Vec<System> {
    use crate::system::Springs;
    let full = |name: &str| crate::scene::load(name).unwrap().build().unwrap();
    let unbent = {
        let sys = full("cloth-21x30");
        let (sp, mut kept) = (&sys.springs, Springs::default());
        for s in 0..sp.len() {
            let (i, j) = (sp.i[s] as usize, sp.j[s] as usize);
            if (i / 21).abs_diff(j / 21) < 2 && (i % 21).abs_diff(j % 21) < 2 {
                kept.push(i, j, sp.rest_length[s], sp.stiffness[s], sp.damping[s]);
            }
        }
        System::new(sys.particles.clone(), kept, sys.gravity, sys.topology).unwrap()
    };
    vec![full("cloth-37x23"), full("warp-cloth-32"), full("cloth-64x24"), unbent]
}

/// The bits of a system's positions and velocities.
pub(super) fn bits_of(s: &System) -> Vec<[u64; 3]> {
    let (x, v) = (&s.particles.position, &s.particles.velocity);
    x.iter().chain(v).map(|p| p.to_array().map(f64::to_bits)).collect()
}

/// Checks that `method`'s AVX-512F spring rows give the bits of its generic ones, and the same
/// longest spring, on rows of 1 to 40 springs with random states, some holding a NaN or an
/// infinity (nothing to check on a CPU without AVX-512F).
#[cfg(target_arch = "x86_64")]
pub(crate) fn assert_avx512_spring_rows_match<K: RowMethod>(method: &K, directions: usize) {
    if !isa::has_avx512f() {
        return;
    }
    let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
    let mut random = move || {
        seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (seed >> 11) as f64 / (1_u64 << 53) as f64 * 2.0 - 1.0
    };
    let same = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
    for n in 1..=40 {
        for special in [None, Some(f64::NAN), Some(f64::INFINITY)] {
            let w = n + 4;
            let mut row = |dy: f64| StateRow {
                x: [
                    (0..w).map(|c| c as f64 + 0.1 * random()).collect(),
                    (0..w).map(|_| dy + 0.1 * random()).collect(),
                    (0..w).map(|_| 0.3 * random()).collect(),
                ],
                v: std::array::from_fn(|_| (0..w).map(|_| random()).collect()),
            };
            let (mut a, b) = (row(0.0), row(-1.0));
            if let Some(value) = special {
                a.x[1][n / 2 + 1] = value;
            }
            for direction in 0..directions {
                let rows = K::TERM_ROWS;
                let (mut generic, mut wide) = (vec![vec![0.0; n]; rows], vec![vec![0.0; n]; rows]);
                let (mut longest_generic, mut longest_wide) = (-1.0, -1.0);
                let mut out: Vec<&mut [f64]> = generic.iter_mut().map(|r| &mut r[..]).collect();
                method.spring_row(direction, &a, &b, 1..1 + n, 2, &mut out, Some(&mut longest_generic));
                let mut out: Vec<&mut [f64]> = wide.iter_mut().map(|r| &mut r[..]).collect();
                // SAFETY: the CPU has AVX-512F (checked above).
                let done = unsafe {
                    method.spring_row_avx512(direction, &a, &b, 1..1 + n, 2, &mut out, Some(&mut longest_wide))
                };
                assert_eq!(done, n >= CHUNK, "a row of {n} springs");
                if done {
                    for (k, (g, v)) in generic.iter().zip(&wide).enumerate() {
                        for c in 0..n {
                            assert!(
                                same(g[c], v[c]),
                                "n {n}, {special:?}, direction {direction}, row {k}, column {c}: {} against {}",
                                g[c],
                                v[c]
                            );
                        }
                    }
                    assert!(same(longest_generic, longest_wide), "longest: {longest_generic} against {longest_wide}");
                }
            }
        }
    }
}

/// The runner of `system` (a grid) with `tuning`.
pub(crate) fn tuned_runner<K: RowMethod>(system: &System, tuning: StencilTuning) -> StencilRunner {
    StencilRunner::with_tuning::<K>(system, GridStencil::detect(system).expect("a grid"), tuning)
}

/// Tunings that force one mode whatever the grid's size (tests: every mode gives the same
/// bits).
impl StencilTuning {
    /// Every block stepped whole, or every block row by row.
    pub(crate) fn with_whole_blocks(self, on: bool) -> Self {
        let (max_bytes, short_row) = if on { (usize::MAX, usize::MAX) } else { (0, self.whole_block_short_row) };
        StencilTuning { whole_block_max_bytes: max_bytes, whole_block_short_row: short_row, ..self }
    }

    /// Blocks stepped whole hand off in [`StencilRunner::steps_within`] whatever their size, or
    /// never.
    pub(crate) fn with_hand_off(self, on: bool) -> Self {
        StencilTuning { hand_off_max_block_particles: if on { usize::MAX } else { 0 }, ..self }
    }

    /// Steps two steps at a time in [`StencilRunner::steps`], or one.
    pub(crate) fn with_pairs(self, on: bool) -> Self {
        StencilTuning { pair_min_bytes: if on { 0 } else { usize::MAX }, ..self }
    }

    /// The next state streamed to memory, or stored.
    pub(crate) fn with_streaming(self, on: bool) -> Self {
        StencilTuning { stream_min_bytes: if on { 0 } else { usize::MAX }, ..self }
    }
}
