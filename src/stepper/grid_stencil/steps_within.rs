//! The steps of a frame on every thread at once ([`StencilRunner::steps_within`]): each block
//! on its own thread for all the steps, meeting at a barrier or handing off border rows.

use super::{
    detect::GridStencil,
    hand_off::{border_first, BlockProgress, SharedBuffers, SpinBarrier},
    method::RowMethod,
    rows::State,
    runner::StencilRunner,
    scratch::BlockScratch,
    stages::Wide,
    sweep::{claim_border_rows, step_block, step_pair_block},
    timing::{wait_timed, StageClock, CHECK},
    whole::{rows_read, whole_block_rows, whole_block_springs},
    MAX_ROW_OFFSET,
};
use crate::stepper::isa::Isa;
use crate::stepper::StateBounds;
use crate::system::System;
use std::ops::Range;
use std::sync::atomic::AtomicUsize;
use std::sync::atomic::Ordering::Relaxed;

impl StencilRunner {
    /// `n` steps of `method`, the same bits as `n` calls of [`StencilRunner::step`], each
    /// new state checked against `bounds` when given: [`Stepper::steps_within`]'s contract
    /// (`Some(k)`: step `k` broke the bounds, and the system holds its state).
    ///
    /// With more than one block, block `b` runs on thread `b` of the rayon pool for all `n`
    /// steps (one `rayon::broadcast`): step `k` reads one state buffer and writes the other,
    /// and the threads meet at a spinning barrier before the next step reads what this one
    /// wrote. A rayon job per block and step would wake a sleeping worker at every step, which
    /// on a virtual machine costs as much as a small grid's step; threads that spin between
    /// steps are ready at once.
    ///
    /// Small blocks stepped whole
    /// ([`StencilTuning::hand_off_max_block_particles`](super::StencilTuning::hand_off_max_block_particles)) meet
    /// at no barrier: each
    /// step writes the block's border rows first (the [`MAX_ROW_OFFSET`] rows a neighbour reads),
    /// hands them off, and then writes its other rows, while a neighbour may already start its
    /// next step; a block waits only for its neighbours to hand off the state it reads (which
    /// also means they have read the buffer it writes). A step's jitter on one core is then
    /// absorbed instead of making the other wait at every step. With bounds, every block also
    /// waits for all of them to have judged state `k − 1` before step `k` writes over it.
    ///
    /// The check needs no barrier of its own. In step `k` each thread checks its rows of the
    /// state the step reads (state `k`, which step `k − 1` wrote), as it loads them. The step
    /// writes the other buffer, so state `k` is still intact at the barrier that ends step `k`,
    /// where every thread sees whether any of them found a break, and all stop together. The
    /// state of the last step is checked after it, in a pass of its own.
    ///
    /// On a grid that streams its state ([`StencilTuning::pair_min_bytes`](super::StencilTuning::pair_min_bytes)),
    /// the steps run in pairs, one
    /// barrier a pair (`step_pair_block`; a last odd step alone): each pair reads state `k`'s
    /// buffer and writes state `k + 2` into the other. The lead sweep checks state `k` as above,
    /// the trail sweep state `k + 1` as it loads it; where state `k + 1` broke the bounds, every
    /// thread steps step `k` again, alone, into the other buffer, the one the caller gets.
    ///
    /// [`Stepper::steps_within`]: crate::stepper::Stepper::steps_within
    #[must_use]
    #[allow(clippy::too_many_arguments)]
    pub fn steps_within<K: RowMethod>(
        &mut self,
        isa: Isa,
        method: &K,
        system: &mut System,
        dt: f64,
        n: usize,
        bounds: Option<&StateBounds>,
    ) -> Option<usize> {
        let count = self.blocks.len();
        if n == 0 {
            return None;
        }
        if count > rayon::current_num_threads() {
            // Prepared for a larger pool than this one: step by step.
            return self.steps_one_by_one(isa, method, system, dt, n, bounds);
        }
        self.keep_whole_states(true);
        // The two state buffers, out of the system while the threads run: they read its
        // masses, pins and forces, never its positions and velocities.
        let mut buffers = [
            (std::mem::take(&mut system.particles.position), std::mem::take(&mut system.particles.velocity)),
            (std::mem::take(&mut self.next_position), std::mem::take(&mut self.next_velocity)),
        ];
        // The first step whose state broke the bounds (`usize::MAX`: none yet).
        let broken = AtomicUsize::new(usize::MAX);
        let pairs = !self.pairs.is_empty();
        let hand_off = self.hands_off();
        for p in &mut self.progress {
            *p = BlockProgress::default();
        }
        // A panic (a bug: the barrier passes it to every thread) still puts the buffers back.
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let frame = Frame {
                isa,
                wide: Wide::detect(isa),
                stencil: &self.stencil,
                method,
                system: &*system,
                dt,
                n,
                bounds,
                rows: self.block_rows,
                count,
                pairs,
                shared: SharedBuffers::new(&mut buffers, &mut self.blocks, &mut self.pairs),
                barrier: SpinBarrier::new(count),
                progress: &self.progress[..],
                broken: &broken,
            };
            frame.run(hand_off);
        }));
        let broken = match broken.into_inner() {
            usize::MAX => None,
            k => Some(k),
        };
        // The state of the last step kept: the one that broke the bounds, or step `n − 1`'s.
        let last = broken.unwrap_or(n - 1);
        let [(x0, v0), (x1, v1)] = buffers;
        let ((x, v), (next_x, next_v)) =
            if buffer_of(last + 1, pairs) == 0 { ((x0, v0), (x1, v1)) } else { ((x1, v1), (x0, v0)) };
        (system.particles.position, system.particles.velocity) = (x, v);
        (self.next_position, self.next_velocity) = (next_x, next_v);
        if let Err(panic) = outcome {
            std::panic::resume_unwind(panic);
        }
        broken
    }

    /// [`StencilRunner::steps_within`] as `n` calls of [`StencilRunner::step`], each state
    /// checked after it: for a pool smaller than the one the runner was prepared for.
    #[allow(clippy::too_many_arguments)]
    fn steps_one_by_one<K: RowMethod>(
        &mut self,
        isa: Isa,
        method: &K,
        system: &mut System,
        dt: f64,
        n: usize,
        bounds: Option<&StateBounds>,
    ) -> Option<usize> {
        let wide = Wide::detect(isa);
        for k in 0..n {
            self.step(isa, method, system, dt);
            let all_rows = 0..self.stencil.height;
            if bounds.is_some_and(|b| !wide.rows_within(&self.stencil, b, State::of(system), 0, all_rows)) {
                return Some(k);
            }
        }
        None
    }
}

/// What the threads of one call of [`StencilRunner::steps_within`] share: the call's
/// arguments, the state buffers and block scratch ([`SharedBuffers`]), the barrier, the
/// blocks' progress (where they hand off) and the first step that broke the bounds.
struct Frame<'a, K> {
    isa: Isa,
    wide: Wide,
    stencil: &'a GridStencil,
    method: &'a K,
    system: &'a System,
    dt: f64,
    /// Steps to run.
    n: usize,
    bounds: Option<&'a StateBounds>,
    /// Rows per block.
    rows: usize,
    /// Blocks, one a thread.
    count: usize,
    /// Whether the steps run in pairs ([`step_pair_block`]).
    pairs: bool,
    shared: SharedBuffers,
    barrier: SpinBarrier,
    progress: &'a [BlockProgress],
    /// The first step whose state broke the bounds (`usize::MAX`: none yet).
    broken: &'a AtomicUsize,
}

impl<K: RowMethod> Frame<'_, K> {
    /// Every block's steps: block `b` on thread `b` of the pool (one `rayon::broadcast`), or
    /// the one block on this thread.
    fn run(&self, hand_off: bool) {
        if self.count == 1 {
            self.run_block(0);
        } else {
            rayon::broadcast(|ctx| match ctx.index() {
                b if b >= self.count => {}
                b if hand_off => self.run_block_handing_off(b),
                b => self.run_block(b),
            });
        }
    }

    /// Block `b`'s rows.
    fn own_rows(&self, b: usize) -> Range<usize> {
        b * self.rows..((b + 1) * self.rows).min(self.stencil.height)
    }

    /// The verdict `within` on state `k`.
    fn judge(&self, k: usize, within: bool) {
        if !within && k > 0 {
            // State `k` is step `k − 1`'s; the state before the first step is the
            // caller's, and not judged.
            self.broken.fetch_min(k - 1, Relaxed);
        }
    }

    /// Block `b`'s verdict on the last state, `n`, in a pass of its own.
    fn last_within(&self, b: usize, scratch: &mut BlockScratch) -> bool {
        let Some(bounds) = self.bounds else { return true };
        let stencil = self.stencil;
        let mut clock = StageClock::start(scratch.timing);
        let own = self.own_rows(b);
        // The block's rows and the rows below that its springs reach.
        let seen = own.start..(own.end + MAX_ROW_OFFSET).min(stencil.height);
        // SAFETY: every thread has written its rows of state `n` (the barrier of the last
        // step, or the neighbours' hand-off of the rows below), and no thread writes them
        // again.
        let state = unsafe { self.shared.rows(buffer_of(self.n, self.pairs), seen.clone(), stencil.width) };
        let within = self.wide.rows_within(stencil, bounds, state, seen.start, own);
        clock.lap(CHECK);
        clock.add_to(&mut scratch.stage_ns);
        within
    }

    /// Block `b`'s steps, the blocks meeting at the barrier after each step (or pair of steps).
    fn run_block(&self, b: usize) {
        let (stencil, method, sys, dt, rows) = (self.stencil, self.method, self.system, self.dt, self.rows);
        let (isa, n, count, bounds) = (self.isa, self.n, self.count, self.bounds);
        // A thread that panics releases the others instead of leaving them spinning.
        let _guard = self.barrier.poison_on_unwind();
        // SAFETY: thread `b` alone takes block `b`.
        let scratch = unsafe { self.shared.scratch(b) };
        let mut k = 0;
        while k < n {
            if self.pairs && k + 1 < n {
                if self.step_pair(b, k, scratch) {
                    return;
                }
                k += 2;
            } else {
                let read = buffer_of(k, self.pairs);
                // SAFETY: in step `k` every thread reads state `k`'s buffer and writes only its
                // own rows of the other; the barrier ends the step for all of them.
                let (state, x, v) = unsafe { self.shared.step(read, b, rows * stencil.width) };
                let fused = step_block(isa, stencil, method, sys, state, dt, b * rows, x, v, scratch, bounds);
                self.judge(k, fused);
                wait_timed(scratch, count > 1, || self.barrier.wait());
                // Every thread judged state `k` before this barrier, so all threads
                // agree; a break in a later state (a thread ahead) waits for the next
                // barrier.
                if self.broken.load(Relaxed) < k {
                    return;
                }
                k += 1;
            }
        }
        self.judge(n, self.last_within(b, scratch));
    }

    /// Steps `k` and `k + 1` of block `b` at once ([`step_pair_block`]), then the barrier;
    /// where state `k + 1` broke the bounds, step `k` again, alone. Returns whether the
    /// steps stop here (a state up to `k + 1` broke the bounds).
    fn step_pair(&self, b: usize, k: usize, scratch: &mut BlockScratch) -> bool {
        let (stencil, method, sys, dt, rows) = (self.stencil, self.method, self.system, self.dt, self.rows);
        let (isa, bounds) = (self.isa, self.bounds);
        let read = buffer_of(k, true);
        // SAFETY: in steps `k` and `k + 1` every thread reads state `k`'s buffer and writes only
        // its own rows of the other; the barrier ends the steps for all of them.
        let (state, x, v) = unsafe { self.shared.step(read, b, rows * stencil.width) };
        // SAFETY: thread `b` alone takes block `b`.
        let pair = unsafe { self.shared.pair(b) };
        let (fused, fused_next) =
            step_pair_block(isa, stencil, method, sys, state, dt, b * rows, x, v, scratch, pair, bounds);
        self.judge(k, fused);
        if !fused_next {
            self.broken.fetch_min(k, Relaxed);
        }
        wait_timed(scratch, self.count > 1, || self.barrier.wait());
        let first_broken = self.broken.load(Relaxed);
        if first_broken == k {
            // State `k + 1` broke the bounds, and was only handed on between the
            // sweeps: step `k` again, alone, into its buffer.
            // SAFETY: as above; every thread does this and nothing else.
            let (state, x, v) = unsafe { self.shared.step(read, b, rows * stencil.width) };
            let _ = step_block(isa, stencil, method, sys, state, dt, b * rows, x, v, scratch, None);
        }
        first_broken <= k
    }

    /// Block `b`'s steps where every block is stepped whole: each step hands its border
    /// rows to the neighbours as soon as they are written, before the block's other rows,
    /// and a block waits for its neighbours only, not at a barrier. A block one step
    /// ahead overwrites the buffer its neighbours read, in the rows they no longer need.
    fn run_block_handing_off(&self, b: usize) {
        use std::sync::atomic::Ordering::Acquire;
        let (n, count, progress, barrier) = (self.n, self.count, self.progress, &self.barrier);
        let _guard = barrier.poison_on_unwind();
        // SAFETY: thread `b` alone takes block `b`.
        let scratch = unsafe { self.shared.scratch(b) };
        let own = self.own_rows(b);
        let parts = border_first(own.clone(), b, count);
        let reads = rows_read(self.stencil, own.clone());
        let neighbours = [b.checked_sub(1), (b + 1 < count).then_some(b + 1)];
        // The neighbours hold their border rows of state `s`: they wrote them, and
        // loaded state `s − 1`, whose rows of this block the next step overwrites.
        let hold = |s: usize| neighbours.iter().flatten().all(|&n| progress[n].handed_off.load(Acquire) >= s);
        for k in 0..n {
            wait_timed(scratch, true, || barrier.spin_until(|| hold(k)));
            if self.bounds.is_some() && k > 0 {
                // Every block has judged state `k − 1`: all stop together after the
                // step whose state broke the bounds, before a step writes over it.
                wait_timed(scratch, true, || {
                    barrier.spin_until(|| progress.iter().all(|p| p.judged.load(Acquire) >= k));
                });
                if self.broken.load(Relaxed) < k - 1 {
                    return;
                }
            }
            self.hand_off_step(b, k, scratch, &own, &parts, &reads);
        }
        wait_timed(scratch, true, || barrier.spin_until(|| hold(n)));
        self.judge(n, self.last_within(b, scratch));
    }

    /// Step `k` of block `b` (its rows `own`, updated as `[top, bottom, rest]`, reading rows
    /// `reads`) where the blocks hand off: the check, load and springs, then the border rows'
    /// update, handed off, then the other rows'.
    fn hand_off_step(
        &self,
        b: usize,
        k: usize,
        scratch: &mut BlockScratch,
        own: &Range<usize>,
        [top, bottom, rest]: &[Range<usize>; 3],
        reads: &Range<usize>,
    ) {
        use std::sync::atomic::Ordering::Release;
        let (stencil, method, sys, dt) = (self.stencil, self.method, self.system, self.dt);
        let (isa, bounds, shared) = (self.isa, self.bounds, &self.shared);
        let w = stencil.width;
        let (read, write) = (k % 2, 1 - k % 2);
        let within = {
            // SAFETY: the rows read are this block's and the neighbours' border rows
            // of state `k`, which they handed off (waited for above) and which no
            // thread writes before this block hands off its own (the neighbours wait
            // for that); nor does a thread read this block's rows of the other buffer
            // before then (the neighbours loaded state `k − 1`).
            let state = unsafe { shared.rows(read, reads.clone(), w) };
            let (x, v) = unsafe { shared.rows_mut(write, own.clone(), w) };
            claim_border_rows(stencil, own.start, x, v);
            whole_block_springs(isa, stencil, method, sys, state, reads.start, dt, own.clone(), scratch, bounds)
        };
        self.judge(k, within);
        if bounds.is_some() {
            self.progress[b].judged.store(k + 1, Release);
        }
        for border in [top, bottom] {
            // SAFETY: as above.
            let (x, v) = unsafe { shared.rows_mut(write, border.clone(), w) };
            whole_block_rows(isa, stencil, method, sys, dt, own.start, border.clone(), x, v, scratch);
        }
        self.progress[b].handed_off.store(k + 1, Release);
        // SAFETY: no other block reads these rows.
        let (x, v) = unsafe { shared.rows_mut(write, rest.clone(), w) };
        whole_block_rows(isa, stencil, method, sys, dt, own.start, rest.clone(), x, v, scratch);
    }
}

/// The state buffer that holds state `s` (the state after `s` steps) in
/// [`StencilRunner::steps_within`]: the buffers alternate every step, or with `pairs`, every two
/// steps (states `2p` in buffer `p % 2`; state `2p + 1`, when it is kept, in the other).
pub(super) fn buffer_of(s: usize, pairs: bool) -> usize {
    if pairs {
        s.div_ceil(2) % 2
    } else {
        s % 2
    }
}
