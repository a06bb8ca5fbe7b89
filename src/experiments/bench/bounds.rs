//! What bounds a step: the memory, the divider and the caches, measured.

use std::time::Instant;

/// What bounds a step, measured on `threads` threads at once (see [`Bounds::measure`]).
///
/// On one thread these are the ceilings of one core; on several, every thread runs the same
/// measurement at the same time (each repeat starts together, and a repeat lasts as long as
/// its slowest thread), so that the ratio of the two is what the machine itself gives a second
/// core, stage kind by stage kind: the divider (the spring stage), the caches (the load, the
/// gather and the update of the blocks that fit in them) and the memory (the state of the
/// grids that do not).
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    /// Threads measuring at once.
    pub threads: usize,
    /// Bytes read plus written per second by all the threads together, each copying its share
    /// of [`Bounds::COPY_BYTES`] (a STREAM-like "copy").
    pub memory_copy_bytes_per_s: f64,
    /// Seconds per spring of the divider on each thread (one square root and one division).
    pub sqrt_div_seconds: f64,
    /// The caches' read and write bandwidth on each thread, per buffer size.
    pub cache: Vec<CacheBandwidth>,
}

/// One buffer of [`Bounds::cache`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CacheBandwidth {
    /// Size of each thread's buffer, bytes.
    pub buffer_bytes: usize,
    /// Bytes read per second by each thread.
    pub read_bytes_per_s: f64,
    /// Bytes written per second by each thread.
    pub write_bytes_per_s: f64,
}

impl Bounds {
    /// Size of each of the memory copy's two buffers, bytes, split between the threads.
    pub const COPY_BYTES: usize = 256 << 20;

    /// Measures the bounds on `threads` threads at once (one: the current thread), with the
    /// caches' buffers of `cache_bytes` each. Each bound is the best of many short repeats (60
    /// of the divider's, 10 of each cache's, 5 copies), so that a moment the host leaves the
    /// threads alone counts, not the moments it does not.
    #[must_use]
    pub fn measure(threads: usize, cache_bytes: &[usize]) -> Self {
        let threads = threads.max(1);
        let [copy] = slowest_of_best(threads, 5, || {
            let n = (Self::COPY_BYTES / threads / 8).max(1);
            let src: Vec<f64> = (0..n).map(|i| i as f64).collect();
            let mut dst = vec![0.0f64; n];
            move || [copy_seconds(&src, &mut dst)]
        });
        let copied = 2 * (Self::COPY_BYTES / threads / 8).max(1) * 8 * threads;
        let [sqrt_div] = divider(threads, 60);
        let cache = cache_bytes.iter().map(|&bytes| caches(threads, bytes, 10)).collect();
        Bounds { threads, memory_copy_bytes_per_s: copied as f64 / copy, sqrt_div_seconds: sqrt_div, cache }
    }

    /// How many times one thread's throughput these threads reach together, per bound:
    /// `(memory copy, divider, [(cache read, cache write)])`, against `one`'s.
    #[must_use]
    pub fn scaling_over(&self, one: &Bounds) -> (f64, f64, Vec<(f64, f64)>) {
        let t = self.threads as f64;
        let caches = self
            .cache
            .iter()
            .zip(&one.cache)
            .map(|(c, o)| (t * c.read_bytes_per_s / o.read_bytes_per_s, t * c.write_bytes_per_s / o.write_bytes_per_s))
            .collect();
        (
            self.memory_copy_bytes_per_s / one.memory_copy_bytes_per_s,
            t * one.sqrt_div_seconds / self.sqrt_div_seconds,
            caches,
        )
    }
}

/// Runs `repeats` timed passes on each of `threads` threads at once (each thread's kernel made
/// by `make`, on its own buffers; a barrier starts every repeat together) and returns, per
/// timed quantity, the best over the repeats of the slowest thread's seconds. One thread runs
/// on the caller's.
fn slowest_of_best<const N: usize, K: FnMut() -> [f64; N]>(
    threads: usize,
    repeats: usize,
    make: impl Fn() -> K + Sync,
) -> [f64; N] {
    let repeats = repeats.max(1);
    let per_thread: Vec<Vec<[f64; N]>> = if threads <= 1 {
        let mut kernel = make();
        vec![(0..repeats).map(|_| kernel()).collect()]
    } else {
        let barrier = std::sync::Barrier::new(threads);
        std::thread::scope(|s| {
            let handles: Vec<_> = (0..threads)
                .map(|_| {
                    s.spawn(|| {
                        let mut kernel = make();
                        (0..repeats)
                            .map(|_| {
                                barrier.wait();
                                kernel()
                            })
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().expect("a bound's thread panicked")).collect()
        })
    };
    std::array::from_fn(|q| {
        (0..repeats).map(|r| per_thread.iter().map(|t| t[r][q]).fold(0.0, f64::max)).fold(f64::INFINITY, f64::min)
    })
}

/// Seconds to copy `src` into `dst` once.
fn copy_seconds(src: &[f64], dst: &mut [f64]) -> f64 {
    let t = Instant::now();
    dst.copy_from_slice(src);
    std::hint::black_box(&mut *dst);
    t.elapsed().as_secs_f64()
}

/// Bandwidth of the caches on `threads` threads at once, each on a buffer of its own of
/// `bytes`: bytes per second read (a sum over the buffer) and written (the buffer filled), best
/// of `repeats` passes of about 64 MiB each, with the widest vectors the stencil's stages use
/// (AVX-512F where the CPU has it). A buffer the size of a stencil's spring ring (tens to
/// hundreds of KiB) measures what its spring stage's stores and its gather's loads can reach.
fn caches(threads: usize, bytes: usize, repeats: usize) -> CacheBandwidth {
    let n = (bytes / 8).next_multiple_of(CACHE_LANES).max(CACHE_LANES);
    let passes = ((64 << 20) / (n * 8)).max(1);
    let [read, write] = slowest_of_best(threads, repeats, || {
        let mut buf: Vec<f64> = (0..n).map(|i| i as f64).collect();
        move || {
            let (read, write) = cache_passes_dispatch(&mut buf, passes);
            [read, write]
        }
    });
    let moved = (passes * n * 8) as f64;
    CacheBandwidth { buffer_bytes: n * 8, read_bytes_per_s: moved / read, write_bytes_per_s: moved / write }
}

/// The divider bound of a spring on `threads` threads at once: seconds per `1/√x` evaluated
/// as one square root and one division (what [`crate::forces::spring_force`] does per spring,
/// and what the divider serialises), best of `repeats` passes over 8192 values. Every other
/// operation of a spring can overlap with these; they cannot overlap with each other.
fn divider(threads: usize, repeats: usize) -> [f64; 1] {
    slowest_of_best(threads, repeats, || {
        let x: Vec<f64> = (0..SQRT_DIV_VALUES).map(|i| 1.0 + i as f64 * 1e-3).collect();
        let mut out = vec![0.0f64; SQRT_DIV_VALUES];
        move || [sqrt_div_pass(&x, &mut out)]
    })
}
/// Independent partial sums of [`caches`]'s read pass, so that the loads, not the
/// additions' latency, bound it.
const CACHE_LANES: usize = 32;

/// [`cache_passes`] in the AVX-512F build where the CPU has it, as the stencil's stages run.
fn cache_passes_dispatch(buf: &mut [f64], passes: usize) -> (f64, f64) {
    #[cfg(target_arch = "x86_64")]
    if crate::stepper::isa::has_avx512f() {
        #[target_feature(enable = "avx2,avx512f")]
        unsafe fn wide(buf: &mut [f64], passes: usize) -> (f64, f64) {
            cache_passes(buf, passes)
        }
        // SAFETY: the CPU has AVX-512F (checked above) and AVX2 (which AVX-512F implies here).
        return unsafe { wide(buf, passes) };
    }
    cache_passes(buf, passes)
}

/// Seconds to read `buf` `passes` times, and to write it as often.
#[inline(always)]
fn cache_passes(buf: &mut [f64], passes: usize) -> (f64, f64) {
    let t = Instant::now();
    let mut acc = [0.0f64; CACHE_LANES];
    for _ in 0..passes {
        for chunk in std::hint::black_box(&*buf).chunks_exact(CACHE_LANES) {
            for (a, x) in acc.iter_mut().zip(chunk) {
                *a += x;
            }
        }
    }
    std::hint::black_box(acc);
    let read = t.elapsed().as_secs_f64();
    let t = Instant::now();
    for pass in 0..passes {
        buf.fill(std::hint::black_box(pass as f64));
        std::hint::black_box(&mut *buf);
    }
    (read, t.elapsed().as_secs_f64())
}

/// Values of each pass of the divider bound.
const SQRT_DIV_VALUES: usize = 8192;

/// Seconds per value of 64 passes of `1/√x` over `x` into `out`.
fn sqrt_div_pass(x: &[f64], out: &mut [f64]) -> f64 {
    let t = Instant::now();
    for _ in 0..64 {
        for (o, &v) in out.iter_mut().zip(std::hint::black_box(x)) {
            *o = 1.0 / v.sqrt();
        }
        std::hint::black_box(&mut *out);
    }
    t.elapsed().as_secs_f64() / (64 * x.len()) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_on_several_threads_take_each_repeats_slowest_thread_and_the_best_repeat() {
        let started = std::sync::atomic::AtomicUsize::new(0);
        // Thread 0 takes 1, 2, 3, 4 s over its repeats, thread 1 takes 4, 3, 2, 1: the slowest of
        // each repeat is 4, 3, 3, 4, and the best of those 3.
        let [best] = slowest_of_best(2, 4, || {
            let thread = started.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let mut repeat = 0;
            move || {
                repeat += 1;
                [if thread == 0 { repeat as f64 } else { 5.0 - repeat as f64 }]
            }
        });
        assert_eq!(best, 3.0);
        let [one] = slowest_of_best(1, 3, || {
            let mut t = 3.0;
            move || {
                t -= 1.0;
                [t]
            }
        });
        assert_eq!(one, 0.0);
    }

    #[test]
    fn bounds_scale_by_the_threads_throughput_over_one_threads() {
        let one = Bounds::measure(1, &[16 << 10]);
        let two = Bounds::measure(2, &[16 << 10]);
        for b in [&one, &two] {
            assert!(b.memory_copy_bytes_per_s > 0.0 && b.memory_copy_bytes_per_s.is_finite(), "{b:?}");
            assert!(b.sqrt_div_seconds > 0.0 && b.sqrt_div_seconds.is_finite(), "{b:?}");
            assert_eq!(b.cache.len(), 1);
            assert_eq!(b.cache[0].buffer_bytes, 16 << 10);
        }
        assert_eq!(two.threads, 2);
        // Against itself, two threads give twice a thread's throughput by definition, and the
        // copy, which is already a total, once.
        let (memory, divider, caches) = two.scaling_over(&two);
        assert_eq!((memory, divider, caches), (1.0, 2.0, vec![(2.0, 2.0)]));
        let (_, divider, _) = two.scaling_over(&one);
        assert!((divider - 2.0 * one.sqrt_div_seconds / two.sqrt_div_seconds).abs() < 1e-12);
    }

    #[test]
    fn cache_bandwidth_is_positive_and_finite() {
        let CacheBandwidth { read_bytes_per_s: read, write_bytes_per_s: write, .. } = caches(1, 32 << 10, 1);
        assert!(read.is_finite() && read > 0.0 && write.is_finite() && write > 0.0, "{read} {write}");
    }
}
