//! # regcloth
//!
//! Data-driven cloth simulation after *"An analysis of a regression model to simulate cloth"*:
//! a linear regressor fitted to one 1D spring integrated with semi-implicit Euler replaces the
//! force computation and integration of a mass-spring model (MSM).
//!
//! The modules follow the pipeline:
//!
//! 1. data: [`system`] (particles, springs, adjacency) and [`forces`];
//! 2. scenes: [`scene`] (built-in scenes and TOML scene files);
//! 3. steppers: [`stepper`] (integrators and learnt models behind one [`Stepper`] trait),
//!    run by [`simulation`] with divergence detection; the learnt steppers take any
//!    [`spring_model::SpringModel`], the model interface that [`stepper`] and [`learning`]
//!    both build on;
//! 4. learning: [`learning`] (data sets, regressors, model files);
//! 5. experiments: [`experiments`] (stiffness measurement, comparisons, the paper's report);
//! 6. exporters: [`export`] (pictures, animations, meshes, browser viewer) and [`trajectory`].
//!
//! ```
//! use regcloth::{scene, stepper::Integrator, Simulation};
//! let spec = scene::load("paper-cloth-5").unwrap();
//! let mut sim = Simulation::new(spec.build().unwrap(), Integrator::SEMI_IMPLICIT_EULER.stepper(), spec.dt).unwrap();
//! sim.run(100).unwrap();
//! assert!(sim.system.energy().kinetic.is_finite());
//! ```

pub mod contact;
pub mod error;
pub mod experiments;
pub mod export;
pub mod forces;
pub mod io;
pub mod learning;
pub mod scene;
pub mod simulation;
pub mod spring_model;
pub mod stepper;
pub mod system;
pub mod trajectory;

pub use error::{Divergence, DivergenceReason, Error, Result};
pub use simulation::{DivergenceGuard, Simulation};
pub use stepper::Stepper;
pub use system::{Particles, Springs, System, Topology};
pub use trajectory::Trajectory;

/// Counting of heap allocations for the library's tests: a global allocator that counts the
/// allocations made on the threads that asked to be watched ([`alloc_count::watch`]), so that a
/// test can check that stepping allocates nothing while other tests run beside it.
#[cfg(test)]
pub(crate) mod alloc_count {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;
    use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};

    struct Counting;

    thread_local! {
        static WATCHED: Cell<bool> = const { Cell::new(false) };
    }

    static COUNT: AtomicUsize = AtomicUsize::new(0);

    fn note() {
        if WATCHED.try_with(Cell::get).unwrap_or(false) {
            COUNT.fetch_add(1, Relaxed);
        }
    }

    // SAFETY: every call is forwarded to the system allocator unchanged.
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            note();
            // SAFETY: the caller's contract, passed on.
            unsafe { System.alloc(layout) }
        }
        unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
            note();
            // SAFETY: as above.
            unsafe { System.alloc_zeroed(layout) }
        }
        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            note();
            // SAFETY: as above.
            unsafe { System.realloc(ptr, layout, new_size) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            // SAFETY: as above.
            unsafe { System.dealloc(ptr, layout) }
        }
    }

    #[global_allocator]
    static ALLOCATOR: Counting = Counting;

    /// Counts this thread's allocations from now on, and returns a guard that keeps other
    /// watching tests waiting until it is dropped (the count is shared).
    pub fn watch() -> std::sync::MutexGuard<'static, ()> {
        static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
        let guard = ONE_AT_A_TIME.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        WATCHED.with(|w| w.set(true));
        guard
    }

    /// A rayon pool of `threads` threads whose allocations are counted.
    pub fn watched_pool(threads: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .start_handler(|_| WATCHED.with(|w| w.set(true)))
            .build()
            .unwrap()
    }

    /// The allocations made on watched threads while `f` runs (other watched threads' too).
    pub fn during(f: impl FnOnce()) -> usize {
        let before = COUNT.load(Relaxed);
        f();
        COUNT.load(Relaxed) - before
    }
}
