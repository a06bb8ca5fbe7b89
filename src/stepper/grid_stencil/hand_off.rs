//! What the threads of [`StencilRunner::steps_within`] share: the state buffers and block
//! scratch, a spinning barrier, and each block's progress where the blocks hand off.
//!
//! [`StencilRunner::steps_within`]: super::StencilRunner::steps_within

use super::{
    rows::State,
    scratch::{BlockScratch, PairScratch},
    MAX_ROW_OFFSET,
};
use glam::DVec3;
use std::ops::Range;
use std::sync::atomic::AtomicUsize;
use std::sync::atomic::Ordering::Relaxed;

/// The two state buffers and the block scratch, shared by the threads of
/// [`StencilRunner::steps`](super::StencilRunner::steps).
///
/// In step `k` every thread reads state `k`'s buffer (shared) and writes its own block's rows of
/// the other (disjoint), and uses its own block's scratch; a barrier separates the steps.
pub(super) struct SharedBuffers {
    pub(super) position: [*mut DVec3; 2],
    pub(super) velocity: [*mut DVec3; 2],
    pub(super) len: usize,
    pub(super) blocks: *mut BlockScratch,
    pub(super) count: usize,
    /// The blocks' lead sweeps (none, or `count`).
    pub(super) pairs: *mut PairScratch,
    pub(super) pair_count: usize,
}

// SAFETY: see the type's docs; access is ordered by the barrier.
unsafe impl Sync for SharedBuffers {}

impl SharedBuffers {
    pub(super) fn new(
        buffers: &mut [(Vec<DVec3>, Vec<DVec3>); 2],
        blocks: &mut [BlockScratch],
        pairs: &mut [PairScratch],
    ) -> Self {
        let len = buffers[0].0.len();
        assert!(buffers.iter().all(|(x, v)| x.len() == len && v.len() == len), "state buffers of one length");
        let [(x0, v0), (x1, v1)] = buffers;
        SharedBuffers {
            position: [x0.as_mut_ptr(), x1.as_mut_ptr()],
            velocity: [v0.as_mut_ptr(), v1.as_mut_ptr()],
            len,
            blocks: blocks.as_mut_ptr(),
            count: blocks.len(),
            pairs: pairs.as_mut_ptr(),
            pair_count: pairs.len(),
        }
    }

    /// The lead sweep's scratch of block `b`.
    ///
    /// # Safety
    /// One thread per block.
    #[allow(clippy::mut_from_ref)]
    pub(super) unsafe fn pair(&self, b: usize) -> &mut PairScratch {
        assert!(b < self.pair_count, "pair {b} of {}", self.pair_count);
        // SAFETY: in bounds; the caller's contract makes it exclusive.
        unsafe { &mut *self.pairs.add(b) }
    }

    /// The scratch of block `b`.
    ///
    /// # Safety
    /// One thread per block.
    #[allow(clippy::mut_from_ref)]
    pub(super) unsafe fn scratch(&self, b: usize) -> &mut BlockScratch {
        assert!(b < self.count, "block {b} of {}", self.count);
        // SAFETY: in bounds; the caller's contract makes it exclusive.
        unsafe { &mut *self.blocks.add(b) }
    }

    /// Rows `rows` (of `w` particles) of state buffer `i`, to read: a window of the state whose
    /// first row is `rows.start`.
    ///
    /// # Safety
    /// No thread writes those rows of buffer `i` while they are used.
    pub(super) unsafe fn rows(&self, i: usize, rows: Range<usize>, w: usize) -> State<'_> {
        let (start, end) = ((rows.start * w).min(self.len), (rows.end * w).min(self.len));
        // SAFETY: the buffers live as long as `self` is used; the caller rules out writers.
        unsafe {
            State {
                position: std::slice::from_raw_parts(self.position[i].add(start), end - start),
                velocity: std::slice::from_raw_parts(self.velocity[i].add(start), end - start),
            }
        }
    }

    /// Rows `rows` (of `w` particles) of state buffer `i`, to write.
    ///
    /// # Safety
    /// No other thread reads or writes those rows of buffer `i` while they are used.
    #[allow(clippy::mut_from_ref)]
    pub(super) unsafe fn rows_mut(&self, i: usize, rows: Range<usize>, w: usize) -> (&mut [DVec3], &mut [DVec3]) {
        let (start, end) = ((rows.start * w).min(self.len), (rows.end * w).min(self.len));
        // SAFETY: the buffers live as long as `self` is used; the caller rules out other users.
        unsafe {
            (
                std::slice::from_raw_parts_mut(self.position[i].add(start), end - start),
                std::slice::from_raw_parts_mut(self.velocity[i].add(start), end - start),
            )
        }
    }

    /// A step of block `b` (blocks of `block_len` particles) from buffer `read`: the state it
    /// reads and its rows of the other buffer.
    ///
    /// # Safety
    /// Every thread in the same step at once, each with its own `b`, and no thread in another.
    #[allow(clippy::mut_from_ref)]
    pub(super) unsafe fn step(
        &self,
        read: usize,
        b: usize,
        block_len: usize,
    ) -> (State<'_>, &mut [DVec3], &mut [DVec3]) {
        let write = 1 - read;
        let start = (b * block_len).min(self.len);
        let end = ((b + 1) * block_len).min(self.len);
        // SAFETY: the buffers live as long as `self` is used (`steps`); the read buffer is only
        // read in this step, and the rows written are this block's alone.
        unsafe {
            let state = State {
                position: std::slice::from_raw_parts(self.position[read], self.len),
                velocity: std::slice::from_raw_parts(self.velocity[read], self.len),
            };
            let x = std::slice::from_raw_parts_mut(self.position[write].add(start), end - start);
            let v = std::slice::from_raw_parts_mut(self.velocity[write].add(start), end - start);
            (state, x, v)
        }
    }
}

/// A barrier for a few threads that each own a core: waiters spin, then run other rayon jobs
/// or yield to the OS (in case the threads outnumber the cores, or two barriers share a pool).
/// A thread that unwinds poisons it, and every waiter panics.
pub(super) struct SpinBarrier {
    pub(super) threads: usize,
    pub(super) arrived: std::sync::atomic::AtomicUsize,
    pub(super) generation: std::sync::atomic::AtomicUsize,
    pub(super) poisoned: std::sync::atomic::AtomicBool,
}

impl SpinBarrier {
    pub(super) fn new(threads: usize) -> Self {
        use std::sync::atomic::{AtomicBool, AtomicUsize};
        SpinBarrier {
            threads,
            arrived: AtomicUsize::new(0),
            generation: AtomicUsize::new(0),
            poisoned: AtomicBool::new(false),
        }
    }

    /// Waits until every thread has called `wait` as many times as this one.
    pub(super) fn wait(&self) {
        use std::sync::atomic::Ordering::{AcqRel, Acquire, Relaxed, Release};
        let generation = self.generation.load(Acquire);
        if self.arrived.fetch_add(1, AcqRel) + 1 == self.threads {
            self.arrived.store(0, Relaxed);
            self.generation.fetch_add(1, Release);
            return;
        }
        self.spin_until(|| self.generation.load(Acquire) != generation);
    }

    /// Spins until `done`, as [`SpinBarrier::wait`] does; panics where another thread of the
    /// barrier panicked.
    pub(super) fn spin_until(&self, done: impl Fn() -> bool) {
        let mut spins = 0u32;
        while !done() {
            assert!(!self.poisoned.load(Relaxed), "another thread of the step panicked");
            spins = spins.saturating_add(1);
            if spins < 1 << 12 {
                std::hint::spin_loop();
            } else if rayon::yield_now() != Some(rayon::Yield::Executed) {
                // Nothing of rayon's to run here (a job run here lets a pool whose threads all
                // wait in other barriers make progress): let the OS run another thread.
                std::thread::yield_now();
            }
        }
    }

    /// A guard that poisons the barrier if its thread unwinds.
    pub(super) fn poison_on_unwind(&self) -> impl Drop + '_ {
        struct Guard<'a>(&'a SpinBarrier);
        impl Drop for Guard<'_> {
            fn drop(&mut self) {
                if std::thread::panicking() {
                    self.0.poisoned.store(true, std::sync::atomic::Ordering::Relaxed);
                }
            }
        }
        Guard(self)
    }
}

/// How far the thread of one block is in [`StencilRunner::steps_within`](super::StencilRunner::steps_within)'s
/// steps where the
/// blocks hand their border rows to their neighbours instead of meeting at a barrier: counts
/// of states, on a line pair of its own, so that two blocks' counters never share a cache line.
#[derive(Debug, Default)]
#[repr(align(128))]
pub(super) struct BlockProgress {
    /// `s`: the block has written its border rows of every state up to `s` (the rows its
    /// neighbours read), and so has loaded state `s − 1`, whose buffer they write next.
    pub(super) handed_off: AtomicUsize,
    /// `s`: the block has judged every state before `s` against the bounds.
    pub(super) judged: AtomicUsize,
}

impl Clone for BlockProgress {
    /// A block that has done nothing yet.
    fn clone(&self) -> Self {
        BlockProgress::default()
    }
}

/// Block `b`'s rows `own` (of `count` blocks) as
/// [`StencilRunner::steps_within`](super::StencilRunner::steps_within) updates them
/// where the blocks hand off: `[top, bottom, rest]`, the first and last [`MAX_ROW_OFFSET`] rows
/// where a neighbour reads them (empty where there is no block on that side), then the others.
pub(super) fn border_first(own: Range<usize>, b: usize, count: usize) -> [Range<usize>; 3] {
    let top_end = if b > 0 { (own.start + MAX_ROW_OFFSET).min(own.end) } else { own.start };
    let bottom_start = if b + 1 < count { own.end.saturating_sub(MAX_ROW_OFFSET).max(top_end) } else { own.end };
    [own.start..top_end, bottom_start..own.end, top_end..bottom_start]
}
