//! Every build of the grid stencil's stages (baseline, AVX2, AVX-512F) gives the simple
//! per-spring steppers' bits: the reference, both learnt assemblies and the fast formula, on
//! grids of odd widths, widths that are not multiples of 4 or 8, the fewest rows, pinned particles and
//! every built-in cloth that takes the stencil, stepped one by one and in frames on two threads.
//!
//! The instruction sets are capped for the whole process with `isa::limit`, so every case runs
//! in the one test below, level after level. A level this CPU lacks is skipped, with a note.

mod common;
use common::{assert_same, moving_cloth, run, run_frames};

use regcloth::learning::{LinearSpring, TrainingFrame};
use regcloth::stepper::isa::{self, cpu_widest, Isa};
use regcloth::stepper::{
    grid_stencil::GridStencil, LearntAveraged, LearntSuperposed, SemiImplicitEuler, SemiImplicitFastEuler,
    SimpleLearntAveraged, SimpleLearntSuperposed, SimpleSemiImplicitEuler, Strategy,
};
use regcloth::System;

/// The grids: odd and even widths (37, 13, 5, 9 and 50 are not multiples of 4 or 8), the
/// fewest rows and columns the stencil takes (five),
/// pinned corners (the paper and warp cloths), and the built-in cloths that take the stencil.
fn grids() -> Vec<String> {
    let mut names: Vec<String> =
        ["cloth-37x23", "cloth-13x7", "cloth-9x5", "cloth-50x5", "cloth-5x30", "cloth-5x5", "cloth-70x6"]
            .map(String::from)
            .to_vec();
    for name in regcloth::scene::builtin::NAMES {
        let sys = regcloth::scene::load(name).unwrap().build().unwrap();
        // The stiff cloths diverge under semi-implicit Euler at their step: left to the
        // implicit stepper's tests. The 128-wide one is covered by its 64-wide twin.
        if GridStencil::detect(&sys).is_ok() && !name.starts_with("stiff") && name != "warp-cloth-128" {
            names.push(name.to_string());
        }
    }
    names
}

fn model(sys: &System, dt: f64) -> LinearSpring {
    let sp = &sys.springs;
    let frame = TrainingFrame { dt, mass: 0.8, rest_length: 0.7 };
    let mut m = LinearSpring::analytic(sp.stiffness[0], sp.damping[0], frame);
    m.coefficients[0][0] = 1e-5;
    m
}

/// Every stepper's stencil form on `name` against its simple form: single steps on one
/// thread, frames of steps on two.
fn check_grid(name: &str, level: Isa) {
    let (sys, dt) = moving_cloth(name);
    assert!(GridStencil::detect(&sys).is_ok(), "{name} takes the stencil");
    let m = model(&sys, dt);
    let what = |stepper: &str| format!("{name} {stepper} at {}", level.name());
    let steps = 12;
    let simple = run(SimpleSemiImplicitEuler::default(), sys.clone(), dt, steps, 1);
    let stencil = || SemiImplicitEuler::with_strategy(Strategy::Stencil);
    assert_same(&run(stencil(), sys.clone(), dt, steps, 1), &simple, &what("reference"));
    assert_same(&run_frames(stencil(), sys.clone(), dt, 3, 4, 2), &simple, &what("reference, frames"));

    let simple = run(SimpleLearntAveraged::new(m), sys.clone(), dt, steps, 1);
    let stencil = || LearntAveraged::with_strategy(m, Strategy::Stencil);
    assert_same(&run(stencil(), sys.clone(), dt, steps, 1), &simple, &what("averaged"));
    assert_same(&run_frames(stencil(), sys.clone(), dt, 3, 4, 2), &simple, &what("averaged, frames"));

    let simple = run(SimpleLearntSuperposed::new(m), sys.clone(), dt, steps, 1);
    let stencil = || LearntSuperposed::with_strategy(m, Strategy::Stencil);
    assert_same(&run(stencil(), sys.clone(), dt, steps, 1), &simple, &what("superposed"));
    assert_same(&run_frames(stencil(), sys.clone(), dt, 3, 4, 2), &simple, &what("superposed, frames"));

    // The fast formula's one-spring-at-a-time form is its per-spring strategy.
    let simple =
        run(SemiImplicitFastEuler::with_strategy(Strategy::PerSpring).plain_kernels(), sys.clone(), dt, steps, 1);
    let stencil = || SemiImplicitFastEuler::with_strategy(Strategy::Stencil);
    assert_same(&run(stencil(), sys.clone(), dt, steps, 1), &simple, &what("fast"));
    assert_same(&run_frames(stencil(), sys.clone(), dt, 3, 4, 2), &simple, &what("fast, frames"));
}

#[test]
fn every_instruction_set_gives_the_simple_steppers_bits_on_every_grid() {
    let grids = grids();
    assert!(grids.len() >= 9, "{grids:?}");
    for level in [Isa::Plain, Isa::Avx2, Isa::Avx512] {
        if level > cpu_widest() {
            println!("note: this CPU lacks {}: its stencil build is not run here", level.name());
            continue;
        }
        assert_eq!(isa::limit(Some(level)).unwrap(), level);
        assert_eq!(isa::has_avx2(), level >= Isa::Avx2);
        assert_eq!(isa::has_avx512f(), level >= Isa::Avx512);
        for name in &grids {
            check_grid(name, level);
        }
    }
    isa::limit(None).unwrap();
}
