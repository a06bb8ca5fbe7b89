//! The one list of steppers.
//!
//! Every stepper that a command can run is one [`StepperInfo`] in [`STEPPERS`]: its stable name
//! (the one tables, benchmarks and [`Stepper::name`] use), how the command line chooses it, a
//! one-line description, and how it is built. `simulate`, `compare`, `measure`, `bench`,
//! `reproduce` and `--help` all read this table, so adding a stepper is its own file plus one
//! line here.
//!
//! The command line chooses a stepper in one of two ways:
//!
//! * **an integrator**, `--integrator NAME` ([`Integrator`]): a physics-based stepper that needs
//!   nothing but the scene;
//! * **an assembly**, `--model M --assembly NAME` ([`Assembly`]): a learnt stepper, built from a
//!   learnt spring model.
//!
//! Entries of neither kind ([`Choice::Variant`]) are variants of another stepper with a fixed
//! strategy, for `bench --methods` only.
//!
//! ```
//! use regcloth::stepper::registry::{self, Choice};
//! let reference = registry::find("msm-semi-implicit").unwrap();
//! assert_eq!(reference.choice, Choice::Integrator("semi-implicit-euler"));
//! assert!(registry::find("no-such-stepper").is_err());
//! ```

use super::{
    ExplicitEuler, ImplicitEuler, ImplicitSettings, LearntAveraged, LearntImplicit, LearntSuperposed,
    SemiImplicitEuler, SemiImplicitFastEuler, SimpleSemiImplicitEuler, Stepper, Strategy,
};
use crate::error::{Error, Result};
use crate::spring_model::{LinearSpring, SpringModel};
use std::sync::Arc;

/// A learnt spring model shared by the steppers built from it.
pub type SharedModel = Arc<dyn SpringModel>;

/// How the command line chooses a stepper.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Choice {
    /// `--integrator NAME`.
    Integrator(&'static str),
    /// `--model M --assembly NAME`.
    Assembly(&'static str),
    /// Only by its stepper name, in `bench --methods`: a variant of another stepper.
    Variant,
}

/// How a stepper is built.
#[derive(Clone, Copy)]
pub enum Build {
    /// A physics-based stepper: needs nothing.
    Physics(fn() -> Box<dyn Stepper>),
    /// A physics-based stepper with a linear solve: built from its [`ImplicitSettings`]
    /// ([`StepperInfo::build_with_settings`]), the defaults when built like the others.
    Implicit(fn(ImplicitSettings) -> Box<dyn Stepper>),
    /// A learnt stepper: needs a learnt spring model. An affine model
    /// ([`SpringModel::affine`]) is built by `linear`, a stepper compiled for
    /// [`LinearSpring`] (the same bits, and no virtual call per spring in any kernel); any other
    /// model by `any`, behind its shared pointer.
    Learnt {
        /// The stepper for an affine model.
        linear: fn(LinearSpring) -> Box<dyn Stepper>,
        /// The stepper for any model.
        any: fn(SharedModel) -> Box<dyn Stepper>,
    },
    /// A learnt stepper with a linear solve: built from a learnt spring model and its
    /// [`ImplicitSettings`], an affine model as its [`LinearSpring`] as in [`Build::Learnt`].
    LearntImplicit {
        /// The stepper for an affine model.
        linear: fn(LinearSpring, ImplicitSettings) -> Box<dyn Stepper>,
        /// The stepper for any model.
        any: fn(SharedModel, ImplicitSettings) -> Box<dyn Stepper>,
    },
}

impl Build {
    /// The learnt stepper of this entry for `model`: see [`Build::Learnt`].
    fn learnt(self, name: &str, model: SharedModel) -> Result<Box<dyn Stepper>> {
        self.learnt_with(name, model, ImplicitSettings::default())
    }

    /// [`Build::learnt`] with the solver settings of an implicit entry (ignored by the others).
    fn learnt_with(self, name: &str, model: SharedModel, settings: ImplicitSettings) -> Result<Box<dyn Stepper>> {
        match self {
            Build::Learnt { linear, any } => Ok(match model.affine() {
                Some(affine) => linear(affine),
                None => any(model),
            }),
            Build::LearntImplicit { linear, any } => Ok(match model.affine() {
                Some(affine) => linear(affine, settings),
                None => any(model, settings),
            }),
            Build::Physics(_) | Build::Implicit(_) => {
                Err(Error::invalid("stepper", name, "is a physics-based stepper and takes no learnt model"))
            }
        }
    }
}

impl std::fmt::Debug for Build {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Build::Physics(_) => "Physics",
            Build::Implicit(_) => "Implicit",
            Build::Learnt { .. } => "Learnt",
            Build::LearntImplicit { .. } => "LearntImplicit",
        })
    }
}

/// One stepper of the registry.
#[derive(Debug)]
pub struct StepperInfo {
    /// The stepper's stable name in tables, benchmarks and JSON. For integrators and
    /// assemblies it is [`Stepper::name`] of what [`StepperInfo::build`] gives; a variant
    /// builds another stepper's type, which reports its own name (`msm-per-spring` builds a
    /// `msm-semi-implicit`).
    pub name: &'static str,
    /// How the command line chooses it.
    pub choice: Choice,
    /// One line for `--help` and listings.
    pub description: &'static str,
    /// How it is built.
    pub build: Build,
}

impl StepperInfo {
    /// Whether this stepper needs a learnt model.
    #[must_use]
    pub fn is_learnt(&self) -> bool {
        matches!(self.build, Build::Learnt { .. } | Build::LearntImplicit { .. })
    }

    /// Builds the stepper: `model` is required by learnt steppers and refused by the others.
    pub fn build(&self, model: Option<SharedModel>) -> Result<Box<dyn Stepper>> {
        match (self.build, model) {
            (Build::Physics(make), None) => Ok(make()),
            (Build::Implicit(make), None) => Ok(make(ImplicitSettings::default())),
            (build, Some(model)) => build.learnt(self.name, model),
            (Build::Learnt { .. } | Build::LearntImplicit { .. }, None) => {
                Err(Error::invalid("stepper", self.name, "needs a learnt model"))
            }
        }
    }

    /// Whether this stepper solves a linear system, and so takes [`ImplicitSettings`].
    #[must_use]
    pub fn takes_solver_settings(&self) -> bool {
        matches!(self.build, Build::Implicit(_) | Build::LearntImplicit { .. })
    }

    /// Builds an implicit stepper with `settings` (checked by its `prepare`), with `model` as
    /// [`StepperInfo::build`] takes it; refused by the steppers that solve no linear system.
    pub fn build_with_settings(
        &self,
        model: Option<SharedModel>,
        settings: ImplicitSettings,
    ) -> Result<Box<dyn Stepper>> {
        match (self.build, model) {
            (Build::Implicit(make), None) => Ok(make(settings)),
            (build @ Build::LearntImplicit { .. }, Some(model)) => build.learnt_with(self.name, model, settings),
            (Build::Implicit(_), Some(_)) => {
                Err(Error::invalid("stepper", self.name, "is a physics-based stepper and takes no learnt model"))
            }
            (Build::LearntImplicit { .. }, None) => Err(Error::invalid("stepper", self.name, "needs a learnt model")),
            _ => Err(Error::invalid("stepper", self.name, "solves no linear system and takes no solver settings")),
        }
    }
}

impl PartialEq for StepperInfo {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
    }
}

impl Eq for StepperInfo {}

impl std::hash::Hash for StepperInfo {
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        self.name.hash(state);
    }
}

impl std::fmt::Display for StepperInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name)
    }
}

impl serde::Serialize for StepperInfo {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.name)
    }
}

/// Every stepper, in table order: the integrators, the learnt assemblies, then the variants.
pub static STEPPERS: [StepperInfo; 10] = [
    StepperInfo {
        name: "msm-semi-implicit",
        choice: Choice::Integrator("semi-implicit-euler"),
        description: "semi-implicit (symplectic) Euler: the paper's reference mass-spring integrator",
        build: Build::Physics(|| Box::new(SemiImplicitEuler::default())),
    },
    StepperInfo {
        name: "msm-explicit",
        choice: Choice::Integrator("explicit-euler"),
        description: "explicit (forward) Euler, for comparison: unstable for an undamped spring",
        build: Build::Physics(|| Box::new(ExplicitEuler::default())),
    },
    StepperInfo {
        name: "msm-implicit",
        choice: Choice::Integrator("implicit-euler"),
        description: "backward (implicit) Euler after Baraff & Witkin: one linear solve a step, stable at large steps",
        build: Build::Implicit(|settings| Box::new(ImplicitEuler::new(settings))),
    },
    StepperInfo {
        name: "msm-semi-implicit-fast",
        choice: Choice::Integrator("semi-implicit-euler-fast"),
        description: "msm-semi-implicit with a fast spring formula (1/|d| by Newton steps, no division): a few ulps off the reference, opt-in",
        build: Build::Physics(|| Box::new(SemiImplicitFastEuler::default())),
    },
    StepperInfo {
        name: "learnt-averaged",
        choice: Choice::Assembly("averaged"),
        description: "the paper's assembly: each spring's prediction with the particle's own velocity, averaged",
        build: Build::Learnt {
            linear: |m| Box::new(LearntAveraged::new(m)),
            any: |m| Box::new(LearntAveraged::new(m)),
        },
    },
    StepperInfo {
        name: "learnt-superposed",
        choice: Choice::Assembly("superposed"),
        description: "the exact assembly: spring terms with relative velocities, summed like forces",
        build: Build::Learnt {
            linear: |m| Box::new(LearntSuperposed::new(m)),
            any: |m| Box::new(LearntSuperposed::new(m)),
        },
    },
    StepperInfo {
        name: "learnt-implicit",
        choice: Choice::Assembly("implicit"),
        description: "the learnt spring's force (m Δv/Δt of its velocity row) integrated by backward Euler: any step",
        build: Build::LearntImplicit {
            linear: |m, settings| Box::new(LearntImplicit::learnt(m, settings)),
            any: |m, settings| Box::new(LearntImplicit::learnt(m, settings)),
        },
    },
    StepperInfo {
        name: "msm-per-spring",
        choice: Choice::Variant,
        description: "msm-semi-implicit with the per-spring strategy forced",
        build: Build::Physics(|| Box::new(SemiImplicitEuler::with_strategy(Strategy::PerSpring))),
    },
    StepperInfo {
        name: "msm-per-particle",
        choice: Choice::Variant,
        description: "msm-semi-implicit with the per-particle strategy forced",
        build: Build::Physics(|| Box::new(SemiImplicitEuler::with_strategy(Strategy::PerParticle))),
    },
    StepperInfo {
        name: "msm-simple",
        choice: Choice::Variant,
        description: "the simple serial semi-implicit Euler that the fast one is checked against",
        build: Build::Physics(|| Box::new(SimpleSemiImplicitEuler::default())),
    },
];

/// The stepper named `name` (its stepper name, e.g. `msm-semi-implicit`); the error lists
/// every name.
pub fn find(name: &str) -> Result<&'static StepperInfo> {
    STEPPERS.iter().find(|s| s.name == name).ok_or_else(|| {
        let names: Vec<&str> = STEPPERS.iter().map(|s| s.name).collect();
        Error::invalid("stepper", name, format!("expected one of {}", names.join(", ")))
    })
}

/// The steppers that the command line chooses directly (not the variants), in table order:
/// the rows of `reproduce`'s stability map.
pub fn chosen() -> impl Iterator<Item = &'static StepperInfo> {
    STEPPERS.iter().filter(|s| s.choice != Choice::Variant)
}

macro_rules! selector {
    ($(#[$doc:meta])* $ty:ident, $variant:ident, $flag:literal) => {
        $(#[$doc])*
        #[derive(Clone, Copy, PartialEq, Eq, Hash)]
        pub struct $ty(&'static StepperInfo);

        impl $ty {
            /// Every one, in registry order.
            pub fn all() -> impl Iterator<Item = $ty> {
                STEPPERS.iter().filter(|s| matches!(s.choice, Choice::$variant(_))).map($ty)
            }

            /// The name used on the command line.
            #[must_use]
            pub fn name(self) -> &'static str {
                match self.0.choice {
                    Choice::$variant(name) => name,
                    _ => unreachable!("a selector only holds entries of its own kind"),
                }
            }

            /// Its registry entry.
            #[must_use]
            pub const fn info(self) -> &'static StepperInfo {
                self.0
            }

            /// The one named `name` on the command line.
            fn named(name: &str) -> Option<$ty> {
                $ty::all().find(|s| s.name() == name)
            }
        }

        impl std::str::FromStr for $ty {
            type Err = Error;
            fn from_str(s: &str) -> Result<Self> {
                $ty::named(s).ok_or_else(|| {
                    let names: Vec<&str> = $ty::all().map($ty::name).collect();
                    Error::invalid($flag, s, format!("expected one of {}", names.join(", ")))
                })
            }
        }

        impl std::fmt::Debug for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl serde::Serialize for $ty {
            fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
                s.serialize_str(self.name())
            }
        }

        impl<'de> serde::Deserialize<'de> for $ty {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
                let name = String::deserialize(d)?;
                name.parse().map_err(serde::de::Error::custom)
            }
        }
    };
}

selector!(
    /// A physics-based integrator, as `--integrator` names it: a registry entry of kind
    /// [`Choice::Integrator`].
    Integrator,
    Integrator,
    "integrator"
);

selector!(
    /// A learnt assembly, as `--assembly` names it: a registry entry of kind
    /// [`Choice::Assembly`].
    Assembly,
    Assembly,
    "assembly"
);

impl Integrator {
    /// Semi-implicit (symplectic) Euler, the paper's reference.
    pub const SEMI_IMPLICIT_EULER: Integrator = Integrator(&STEPPERS[0]);
    /// Explicit (forward) Euler.
    pub const EXPLICIT_EULER: Integrator = Integrator(&STEPPERS[1]);
    /// Backward (implicit) Euler after Baraff & Witkin.
    pub const IMPLICIT_EULER: Integrator = Integrator(&STEPPERS[2]);
    /// Semi-implicit Euler with the fast spring formula ([`super::semi_implicit_fast`]).
    pub const SEMI_IMPLICIT_EULER_FAST: Integrator = Integrator(&STEPPERS[3]);

    /// The stepper of this integrator.
    #[must_use]
    pub fn stepper(self) -> Box<dyn Stepper> {
        match self.0.build {
            Build::Physics(make) => make(),
            Build::Implicit(make) => make(ImplicitSettings::default()),
            Build::Learnt { .. } | Build::LearntImplicit { .. } => {
                unreachable!("an integrator's entry is physics-based")
            }
        }
    }
}

impl Assembly {
    /// The paper's: predictions with the particle's own velocity, averaged over its springs.
    pub const AVERAGED: Assembly = Assembly(&STEPPERS[4]);
    /// The exact one: spring terms with relative velocities, summed like forces.
    pub const SUPERPOSED: Assembly = Assembly(&STEPPERS[5]);
    /// A learnt spring's force integrated by backward Euler.
    pub const IMPLICIT: Assembly = Assembly(&STEPPERS[6]);

    /// The stepper of this assembly for `model`.
    ///
    /// An affine model runs as its [`LinearSpring`] (the same bits; see [`Build::Learnt`]).
    #[must_use]
    pub fn stepper<M: SpringModel + 'static>(self, model: M) -> Box<dyn Stepper> {
        self.stepper_shared(Arc::new(model))
    }

    /// The stepper of this assembly for a shared model (one loaded model, several steppers).
    #[must_use]
    pub fn stepper_shared(self, model: SharedModel) -> Box<dyn Stepper> {
        self.0.build.learnt(self.0.name, model).expect("an assembly's entry is learnt")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spring_model::TrainingFrame;

    #[test]
    fn names_are_unique_and_kebab_case() {
        for (i, a) in STEPPERS.iter().enumerate() {
            assert!(a.name.chars().all(|c| c.is_ascii_lowercase() || c == '-'), "{}", a.name);
            assert!(STEPPERS[i + 1..].iter().all(|b| b.name != a.name), "{} twice", a.name);
        }
    }

    #[test]
    fn the_named_constants_are_the_entries_they_say() {
        assert_eq!(Integrator::SEMI_IMPLICIT_EULER.name(), "semi-implicit-euler");
        assert_eq!(Integrator::EXPLICIT_EULER.name(), "explicit-euler");
        assert_eq!(Integrator::IMPLICIT_EULER.name(), "implicit-euler");
        assert_eq!(Integrator::SEMI_IMPLICIT_EULER_FAST.name(), "semi-implicit-euler-fast");
        assert_eq!(Assembly::AVERAGED.name(), "averaged");
        assert_eq!(Assembly::SUPERPOSED.name(), "superposed");
        assert_eq!(Assembly::IMPLICIT.name(), "implicit");
    }

    /// Every entry builds, prepares and steps a small cloth (a learnt one with the exact map
    /// of the cloth's springs, so that it follows the reference); the integrators and
    /// assemblies report their own name; a model is required exactly where it is used.
    #[test]
    fn every_entry_builds_prepares_and_steps_a_small_cloth() {
        let spec = crate::scene::load("paper-cloth-5").unwrap();
        let system = spec.build().unwrap();
        let (k, c) = (system.springs.stiffness[0], system.springs.damping[0]);
        let frame =
            TrainingFrame { dt: spec.dt, mass: system.particles.mass[0], rest_length: system.springs.rest_length[0] };
        let model: SharedModel = Arc::new(LinearSpring::analytic(k, c, frame));
        let mut reference = system.clone();
        let mut msm = Integrator::SEMI_IMPLICIT_EULER.stepper();
        msm.prepare(&reference, spec.dt).unwrap();
        msm.steps(&mut reference, spec.dt, 20);
        for info in &STEPPERS {
            let mut stepper = info.build(info.is_learnt().then(|| model.clone())).unwrap();
            if info.choice != Choice::Variant {
                assert_eq!(stepper.name(), info.name);
            }
            let mut s = system.clone();
            stepper.prepare(&s, spec.dt).unwrap();
            stepper.steps(&mut s, spec.dt, 20);
            let moved = s.particles.position.iter().zip(&system.particles.position).any(|(a, b)| a != b);
            assert!(moved, "{}: nothing moved", info.name);
            if !["msm-explicit", "msm-implicit", "learnt-averaged", "learnt-implicit"].contains(&info.name) {
                // Every other stepper is the reference step, to round-off.
                for (a, b) in s.particles.position.iter().zip(&reference.particles.position) {
                    assert!((*a - *b).length() < 1e-9, "{}: {a} against the reference {b}", info.name);
                }
            }
            assert!(s.particles.position.iter().all(|x| x.is_finite()), "{}", info.name);
            assert!(info.build(if info.is_learnt() { None } else { Some(model.clone()) }).is_err());
        }
    }

    #[test]
    fn names_round_trip_through_their_parsers() {
        for info in &STEPPERS {
            assert_eq!(find(info.name).unwrap(), info);
            match info.choice {
                Choice::Integrator(name) => assert_eq!(name.parse::<Integrator>().unwrap().info(), info),
                Choice::Assembly(name) => assert_eq!(name.parse::<Assembly>().unwrap().info(), info),
                Choice::Variant => {}
            }
        }
        assert_eq!(Integrator::all().count() + Assembly::all().count(), chosen().count());
    }

    #[test]
    fn unknown_names_are_refused_with_the_flag_and_every_accepted_name() {
        let err = "semi".parse::<Integrator>().unwrap_err().to_string();
        assert!(err.contains("integrator") && err.contains("semi-implicit-euler, explicit-euler"), "{err}");
        let err = "sum".parse::<Assembly>().unwrap_err().to_string();
        assert!(err.contains("assembly") && err.contains("averaged, superposed"), "{err}");
        let err = find("msm").unwrap_err().to_string();
        assert!(err.contains("msm-simple"), "{err}");
        assert!("learnt-averaged".parse::<Integrator>().is_err());
    }
}
