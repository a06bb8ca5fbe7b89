//! Tests of the stencil's detection, modes, threads and scratch.

use super::{
    checks::{bits_of, tuned_runner},
    detect::GridStencil,
    hand_off::border_first,
    method::RowMethod,
    rows::{Columns, StateRow},
    runner::{blocks, runner_for, StencilRunner},
    scratch::{ring_slot_table, SLOT_PERIOD},
    timing::StageTimes,
    tuning::StencilTuning,
    MAX_ROW_OFFSET,
};
use crate::stepper::isa::Isa;
use crate::stepper::StateBounds;
use crate::system::System;
use crate::system::Topology;
use glam::DVec3;

use crate::scene;
use crate::system::Springs;

fn cloth(name: &str) -> System {
    scene::load(name).unwrap().build().unwrap()
}

/// The system with its springs replaced by `springs`.
fn with_springs(sys: &System, springs: Springs) -> System {
    System::new(sys.particles.clone(), springs, sys.gravity, sys.topology).unwrap()
}

fn spring_list(sys: &System, order: impl Iterator<Item = usize>) -> Springs {
    let sp = &sys.springs;
    let mut out = Springs::default();
    for s in order {
        out.push(sp.i[s] as usize, sp.j[s] as usize, sp.rest_length[s], sp.stiffness[s], sp.damping[s]);
    }
    out
}

/// Timing the stages changes no bit of the steps, and times every stage.
#[test]
fn timed_stages_give_the_same_bits() {
    use crate::stepper::{SemiImplicitEuler, Stepper};
    let mut sys = cloth("cloth-40x30");
    for (p, v) in sys.particles.velocity.iter_mut().enumerate() {
        *v = DVec3::new((p as f64 * 0.37).sin(), 0.1, (p as f64 * 0.11).cos());
    }
    let run = |timed: bool| {
        let mut s = sys.clone();
        let mut stepper = SemiImplicitEuler::default();
        stepper.prepare(&s, 1e-3).unwrap();
        assert!(stepper.time_stages(timed));
        let bounds = StateBounds { max_speed: 1e3, max_stretch_ratio: 10.0 };
        assert_eq!(stepper.steps_within(&mut s, 1e-3, 9, Some(&bounds)), None);
        stepper.steps(&mut s, 1e-3, 4);
        (s, stepper.stage_times().unwrap())
    };
    let ((plain, untimed), (timed, times)) = (run(false), run(true));
    assert_eq!(untimed, StageTimes::default());
    assert!([times.load, times.springs, times.gather, times.update, times.check].iter().all(|&t| t > 0.0), "{times:?}");
    let bits = |s: &System| s.particles.position.iter().map(|x| x.to_array().map(f64::to_bits)).collect::<Vec<_>>();
    assert_eq!(bits(&plain), bits(&timed));
}

/// Stepping allocates nothing: on 1 and 2 threads, row by row, whole, and in pairs of steps
/// (streamed), for single steps and frames (`steps`, with and without bounds). On one thread
/// nothing is allocated at all; on two, rayon's `broadcast` allocates once a frame, never
/// once a step: a frame of 64 steps makes fewer than 16 allocations.
#[test]
fn steps_allocate_nothing() {
    use crate::alloc_count::{during, watch, watched_pool};
    use crate::stepper::semi_implicit_euler::SpringForceRows;
    let _counting = watch();
    let sys = cloth("cloth-37x23");
    let bounds = StateBounds { max_speed: 1e9, max_stretch_ratio: 1e9 };
    for threads in [1, 2] {
        // One pool for all modes: a pool's threads, as they end, allocate too.
        let pool = watched_pool(threads);
        for mode in ["rows", "whole", "pairs"] {
            pool.install(|| {
                let mut s = sys.clone();
                let tuning = StencilTuning::default()
                    .with_whole_blocks(mode == "whole")
                    .with_pairs(mode == "pairs")
                    .with_streaming(mode == "pairs");
                let mut runner = tuned_runner::<SpringForceRows>(&s, tuning);
                let method = SpringForceRows { classes: runner.stencil().classes() };
                let isa = Isa::detect();
                runner.steps(isa, &method, &mut s, 1e-3, 4);
                let frame = during(|| runner.steps(isa, &method, &mut s, 1e-3, 64));
                let guarded = during(|| {
                    let _ = runner.steps_within(isa, &method, &mut s, 1e-3, 64, Some(&bounds));
                });
                let single = during(|| runner.step(isa, &method, &mut s, 1e-3));
                let case = format!("{threads} threads, {mode}: {frame}, {guarded} and {single} allocations");
                let most = if threads == 1 { 0 } else { 15 };
                assert!(frame <= most && guarded <= most, "{case}");
                assert!(threads > 1 || single == 0, "{case}");
            });
        }
    }
}

/// Both ring layouts keep apart the spring rows the gather of a row reads (rows `r − dr`
/// to `r` of each direction), in slots inside the ring, across the slots' period.
#[test]
fn ring_slots_keep_every_live_spring_row_apart() {
    let stencil = GridStencil::detect(&cloth("warp-cloth-32")).unwrap();
    for (compact, slots) in [(false, 18), (true, 11)] {
        let table = ring_slot_table(&stencil, compact);
        for r in MAX_ROW_OFFSET..40 {
            let mut live: Vec<usize> = (stencil.directions.iter().enumerate())
                .flat_map(|(d, dir)| (r - dir.dr..=r).map(move |q| (d, q)))
                .map(|(d, q)| table[d][q % SLOT_PERIOD])
                .collect();
            let count = live.len();
            live.sort_unstable();
            live.dedup();
            assert_eq!(live.len(), count, "row {r}, compact {compact}: a slot holds two live rows");
            assert!(live.iter().all(|&slot| slot < slots), "row {r}, compact {compact}: {live:?}");
        }
    }
}

#[test]
fn a_full_cloth_has_six_offsets_and_twelve_entries() {
    let st = GridStencil::detect(&cloth("cloth-12x9")).unwrap();
    assert_eq!((st.width, st.height), (12, 9));
    let mut offsets: Vec<_> = st.directions.iter().map(|d| (d.dr, d.dc)).collect();
    offsets.sort();
    assert_eq!(offsets, [(0, 1), (0, 2), (1, -1), (1, 0), (1, 1), (2, 0)]);
    assert_eq!(st.order.len(), 12);
}

#[test]
fn every_reason_to_refuse_a_stencil_is_named() {
    let sys = cloth("cloth-12x9");
    let n = sys.springs.len();
    let mut points = sys.clone();
    points.topology = Topology::Points;
    let missing = with_springs(&sys, spring_list(&sys, 1..n));
    let repeated = with_springs(&sys, spring_list(&sys, (0..n).chain([7])));
    // A spring that reaches three columns.
    let mut far = spring_list(&sys, 0..n);
    far.push(0, 3, 0.3, 1.0, 0.0);
    let far = with_springs(&sys, far);
    // Interleave the spring list so that particles list their springs in different orders.
    let shuffled = with_springs(&sys, spring_list(&sys, (0..n).map(|s| (s * 7919) % n)));
    for (what, system, reason) in [
        ("points", points, "not a grid"),
        ("missing", missing, "not one at each"),
        ("repeated", repeated, "repeats a spring"),
        ("far", far, "spans the offset (0, 3)"),
        ("shuffled", shuffled, "in another order"),
    ] {
        let err = GridStencil::detect(&system).unwrap_err();
        assert!(err.contains(reason), "{what}: {err}");
    }
}

#[test]
fn a_reversed_spring_list_still_has_a_stencil_in_the_reversed_order() {
    let sys = cloth("cloth-12x9");
    let forward = GridStencil::detect(&sys).unwrap();
    let reversed = GridStencil::detect(&with_springs(&sys, spring_list(&sys, (0..sys.springs.len()).rev())))
        .expect("one common order, reversed");
    let key = |st: &GridStencil| {
        st.order
            .iter()
            .map(|e| (st.directions[e.direction].dr, st.directions[e.direction].dc, e.end))
            .collect::<Vec<_>>()
    };
    let mut back = key(&reversed);
    back.reverse();
    assert_eq!(key(&forward), back);
}

/// A method whose update panics on one particle of the second block.
struct PanicsOnRow(usize);

impl RowMethod for PanicsOnRow {
    const CHANNELS: usize = 1;
    const END_CHANNEL: usize = 0;
    const SUMS: usize = 1;
    fn spring_row(
        &self,
        _: usize,
        _: &StateRow,
        _: &StateRow,
        _: std::ops::Range<usize>,
        _: usize,
        out: &mut [&mut [f64]],
        _: Option<&mut f64>,
    ) {
        for row in out.iter_mut() {
            row.fill(0.0);
        }
    }
    #[allow(clippy::too_many_arguments)]
    fn update_row(
        &self,
        _: &System,
        _: f64,
        first: usize,
        _: Columns<'_>,
        _: &[Vec<f64>],
        x: &mut [DVec3],
        v: &mut [DVec3],
    ) {
        assert!(!(first..first + x.len()).contains(&self.0), "a bug at particle {}", self.0);
        x.fill(DVec3::ONE);
        v.fill(DVec3::ZERO);
    }
}

/// A panic in one thread of `steps` reaches the caller (the other thread leaves the
/// barrier instead of spinning forever), and the system keeps its state buffers.
#[test]
fn a_panic_inside_steps_reaches_the_caller_and_the_state_stays() {
    let mut sys = cloth("warp-cloth-32");
    let n = sys.len();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let outcome = pool.install(|| {
        let mut runner = runner_for::<PanicsOnRow>(&sys, crate::stepper::Strategy::Stencil).unwrap().unwrap();
        assert!(runner.blocks.len() == 2, "two blocks on two threads");
        // A particle of the second block's fourth row.
        let particle = (runner.block_rows + 3) * 32 + 5;
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            runner.steps(Isa::detect(), &PanicsOnRow(particle), &mut sys, 1e-3, 5);
        }))
    });
    assert!(outcome.is_err(), "the panic reaches the caller");
    assert_eq!((sys.particles.position.len(), sys.particles.velocity.len()), (n, n));
}

/// A block's border rows: the first and last two where a neighbour reads them, apart from
/// its other rows, for blocks at the top, in the middle, at the bottom, and short.
#[test]
fn border_rows_come_first_where_a_neighbour_reads_them() {
    assert_eq!(border_first(0..16, 0, 2), [0..0, 14..16, 0..14]);
    assert_eq!(border_first(16..32, 1, 2), [16..18, 32..32, 18..32]);
    assert_eq!(border_first(8..16, 1, 3), [8..10, 14..16, 10..14]);
    // A last block of one row: all border.
    assert_eq!(border_first(16..17, 2, 3), [16..17, 17..17, 17..17]);
    // One block alone has no neighbour.
    assert_eq!(border_first(0..9, 0, 1), [0..0, 9..9, 0..9]);
    for (own, b, count) in [(0..16, 0, 2), (8..16, 1, 3), (16..17, 2, 3), (24..27, 3, 4)] {
        let [top, bottom, rest] = border_first(own.clone(), b, count);
        let mut rows: Vec<usize> = top.chain(rest).chain(bottom).collect();
        rows.sort_unstable();
        assert_eq!(rows, own.collect::<Vec<_>>(), "every row once");
    }
}

/// Where blocks hand off, a break that one block alone finds (a particle pushed past the
/// speed bound, in the first, the middle or the last of three blocks) stops every block after
/// the same step, the neighbours' neighbours too, with the state of a single thread.
#[test]
fn a_break_one_block_finds_stops_every_block_after_the_same_step() {
    use crate::stepper::semi_implicit_euler::SpringForceRows;
    let bounds = StateBounds { max_speed: 3.0, max_stretch_ratio: 10.0 };
    for particle in [64 * 3 + 5, 64 * 12 + 40, 64 * 21 + 60] {
        let mut sys = cloth("cloth-64x24");
        sys.particles.external_force[particle] = DVec3::new(0.0, 0.0, 40.0);
        let run = |threads: usize, whole_hand_off: bool| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut s = sys.clone();
                let tuning = StencilTuning::default().with_whole_blocks(whole_hand_off).with_hand_off(whole_hand_off);
                let mut runner = tuned_runner::<SpringForceRows>(&s, tuning);
                assert_eq!(runner.hands_off(), whole_hand_off && threads > 1);
                let method = SpringForceRows { classes: runner.stencil().classes() };
                let verdict = runner.steps_within(Isa::detect(), &method, &mut s, 2e-3, 200, Some(&bounds));
                (bits_of(&s), verdict, runner.blocks.len())
            })
        };
        let (alone, alone_verdict, _) = run(1, false);
        assert!(alone_verdict.is_some_and(|k| k > 2), "particle {particle}: the bound breaks part-way");
        let (handed, verdict, blocks) = run(3, true);
        assert_eq!(blocks, 3, "three blocks");
        assert_eq!(verdict, alone_verdict, "particle {particle}");
        assert!(handed == alone, "particle {particle}: the state kept");
    }
}

/// Small blocks stepped whole hand off on several threads (`warp-cloth-32` on two); larger
/// blocks, one block, and blocks stepped row by row meet at the barrier.
#[test]
fn small_whole_blocks_on_several_threads_hand_off() {
    use crate::stepper::semi_implicit_euler::SpringForceRows;
    let runner_on = |name: &str, threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| runner_for::<SpringForceRows>(&cloth(name), crate::stepper::Strategy::Stencil))
            .unwrap()
            .unwrap()
    };
    assert!(runner_on("warp-cloth-32", 2).hands_off());
    assert!(!runner_on("warp-cloth-32", 1).hands_off());
    assert!(!runner_on("warp-cloth-64", 2).hands_off(), "blocks of 2048 particles");
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let rows = pool.install(|| {
        tuned_runner::<SpringForceRows>(&cloth("warp-cloth-32"), StencilTuning::default().with_whole_blocks(false))
    });
    assert!(!rows.hands_off());
}

/// Which blocks are stepped whole: short rows that fit, wider rows whose ring would leave
/// the L1 cache, and any block whose scratch fits [`StencilTuning::whole_block_kept_max_bytes`]; never a
/// grid too large for the L2 cache.
#[test]
fn small_blocks_with_short_rows_a_large_ring_or_a_kept_state_are_stepped_whole() {
    use crate::stepper::semi_implicit_euler::SpringForceRows;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    #[derive(Clone, Copy)]
    enum Method {
        Reference,
        FourChannels,
    }
    let whole = |name: &str, method: Method| {
        let sys = cloth(name);
        pool.install(|| {
            let stencil = GridStencil::detect(&sys).unwrap();
            match method {
                Method::Reference => StencilRunner::new::<SpringForceRows>(&sys, stencil).whole_blocks(),
                // Four unscaled channels: twelve rows a spring, the largest ring.
                Method::FourChannels => StencilRunner::new::<FourChannels>(&sys, stencil).whole_blocks(),
            }
        })
    };
    assert!(whole("warp-cloth-32", Method::Reference), "32 wide");
    assert!(whole("cloth-48x48", Method::Reference), "48 wide, a 22 KB ring, kept: 0.5 MB");
    assert!(whole("warp-cloth-64", Method::Reference), "64 wide, a 35 KB ring, kept: 0.95 MB");
    assert!(!whole("cloth-80x80", Method::Reference), "80 wide, a 43 KB ring, kept but 1.5 MB");
    assert!(whole("cloth-64x12", Method::FourChannels), "64 wide, a 138 KB ring, 12 rows");
    assert!(!whole("warp-cloth-64", Method::FourChannels), "64 × 64 with four channels: 2.9 MB");
    assert!(!whole("warp-cloth-128", Method::Reference), "128 × 128: 1.9 MB");
}

/// A method with the averaged assembly's channel counts, for sizing its scratch.
struct FourChannels;

impl RowMethod for FourChannels {
    const CHANNELS: usize = 4;
    const END_CHANNEL: usize = 2;
    const SUMS: usize = 2;
    fn spring_row(
        &self,
        _: usize,
        _: &StateRow,
        _: &StateRow,
        _: std::ops::Range<usize>,
        _: usize,
        _: &mut [&mut [f64]],
        _: Option<&mut f64>,
    ) {
        unreachable!("only sized")
    }
    #[allow(clippy::too_many_arguments)]
    fn update_row(
        &self,
        _: &System,
        _: f64,
        _: usize,
        _: Columns<'_>,
        _: &[Vec<f64>],
        _: &mut [DVec3],
        _: &mut [DVec3],
    ) {
        unreachable!("only sized")
    }
}

#[test]
fn blocks_cover_the_grid_and_respect_the_minimum_size() {
    for (w, h, threads) in [(128, 128, 2), (32, 32, 2), (1024, 1024, 2), (70, 40, 3), (5, 3, 8)] {
        let (rows, count) = blocks(w, h, threads);
        assert!(rows * count >= h && rows * (count - 1) < h, "{w}x{h}: {rows} x {count}");
        let min_block_particles = StencilTuning::default().min_block_particles;
        assert!(count == 1 || rows * w >= min_block_particles, "{w}x{h}: blocks of {rows} rows");
    }
    assert_eq!(blocks(32, 32, 2), (16, 2), "a 32² cloth is two blocks of 512 particles");
    assert_eq!(blocks(16, 16, 2).1, 1, "a 16² cloth is one block");
    assert_eq!(blocks(128, 128, 2), (64, 2));
}
