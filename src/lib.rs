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
//!    run by [`simulation`] with divergence detection;
//! 4. learning: [`learning`] (data sets, regressors, model files);
//! 5. experiments: [`experiments`] (stiffness measurement, comparisons, the paper's report);
//! 6. exporters: [`export`] (pictures, animations, meshes, browser viewer) and [`trajectory`].
//!
//! ```
//! use regcloth::{scene, stepper::Integrator, Simulation};
//! let spec = scene::load("paper-cloth-5").unwrap();
//! let mut sim = Simulation::new(spec.build().unwrap(), Integrator::SemiImplicitEuler.stepper(), spec.dt).unwrap();
//! sim.run(100).unwrap();
//! assert!(sim.system.energy().kinetic.is_finite());
//! ```

pub mod error;
pub mod experiments;
pub mod export;
pub mod forces;
pub mod io;
pub mod learning;
pub mod scene;
pub mod simulation;
pub mod stepper;
pub mod system;
pub mod trajectory;

pub use error::{Divergence, DivergenceReason, Error, Result};
pub use simulation::{DivergenceGuard, Simulation};
pub use stepper::Stepper;
pub use system::{Particles, Springs, System, Topology};
pub use trajectory::Trajectory;
