//! Backward Euler in the report: its static stiffness on the scenes of Tables 1–3, its
//! numerical damping against the step, and the sag of a stiff hanging cloth at one step a
//! frame against a converged reference.
//!
//! **Statics.** At a steady state of backward Euler `v₁ = v₀ = 0` and `x₁ = x₀`, so
//! `f(x) = 0`: the static equilibrium of the springs, whatever the step. Both implicit
//! steppers (`msm-implicit`, and `learnt-implicit` with the fitted linear spring, whose force
//! is `m Δv/Δt` of its velocity row) should therefore measure the scene's stiffness exactly on
//! one spring and on a rope, and the reference cloth's (the semi-implicit Euler cloth's, which
//! is also static) on the cloth.
//!
//! **Numerical damping.** Semi-implicit Euler is symplectic: an undamped cloth keeps a
//! modified energy, so its energy oscillates but does not decay while the step is stable.
//! Backward Euler damps every mode of frequency ω by `1/√(1 + ω²Δt²)` a step: stable at any
//! step, but it loses energy, fastest at large steps. The table gives the energy lost in one
//! second of an undamped cloth, released from a stretch, against the step.
//!
//! **Sag.** A stiff cloth hanging from two corners, at one implicit step a frame, against the
//! same cloth under semi-implicit Euler at a step well inside its stability limit after the
//! same time: the damping above changes the swing, not where the cloth hangs.

use super::report::{num, table, write_csv, Block};
use super::{measure, scene_system, train, Ctx, Section};
use crate::error::Result;
use crate::stepper::{ImplicitEuler, ImplicitSettings, Integrator, LearntImplicit, Stepper};
use crate::system::System;
use crate::Simulation;
use glam::DVec3;

/// The scenes of the statics table: Tables 1, 2 and 3's.
const STATIC_SCENES: [&str; 3] = ["spring1d", "rope-5", "paper-cloth-5"];
/// The solver settings of the statics: the settling's Newton method differentiates the step
/// map by finite differences, which a solve to 1e-8 would drown.
const STATIC_SOLVE: ImplicitSettings =
    ImplicitSettings { newton_iterations: 1, cg_tolerance: 1e-14, cg_max_iterations: 10_000 };
/// Steps of the damping table, s.
const DAMPING_DTS: [f64; 5] = [1e-3, 2e-3, 5e-3, 1e-2, 2e-2];
/// The cloth of the damping table and its stiffness, N/m.
const DAMPING_CLOTH: (&str, f64) = ("cloth-12x12", 1000.0);
/// The stiff hanging cloth: scene, k (N/m), c (N·s/m), seconds simulated.
const SAG_CLOTH: (&str, f64, f64, f64) = ("cloth-16x16", 1e5, 10.0, 2.0);
/// Semi-implicit Euler substeps per 1/60 s frame of the sag's reference.
const SAG_REFERENCE_SUBSTEPS: usize = 64;

/// One row of `implicit_statics.csv`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StaticRow {
    /// Scene.
    pub scene: String,
    /// Spring stiffness, N/m.
    pub k: f64,
    /// Measured stiffness under semi-implicit Euler, N/m.
    pub k_semi_implicit: f64,
    /// Under `msm-implicit`, N/m.
    pub k_implicit: f64,
    /// Under `learnt-implicit` with the fitted spring, N/m.
    pub k_learnt_implicit: f64,
}

/// One row of `implicit_damping.csv`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DampingRow {
    /// Time step, s.
    pub dt: f64,
    /// `1 − E(1 s)/E(0)` under semi-implicit Euler; `None` where it diverged.
    pub energy_lost_semi_implicit: Option<f64>,
    /// The same under backward Euler.
    pub energy_lost_implicit: f64,
}

/// Everything the part computes.
pub(crate) struct Results {
    statics: Vec<StaticRow>,
    damping: Vec<DampingRow>,
    sag: Sag,
}

pub(crate) fn compute(ctx: &mut Ctx<'_, '_>) -> Result<Results> {
    let cfg = ctx.cfg;
    let (dt, c) = (cfg.dt, cfg.damping);
    let fits = train(cfg, &cfg.stiffness, dt, c)?;
    let mut statics = Vec::new();
    let total = (STATIC_SCENES.len() * cfg.stiffness.len()) as u64 + 2;
    for scene in STATIC_SCENES {
        for (fit, &k) in fits.iter().zip(&cfg.stiffness) {
            let sys = scene_system(scene, k, c)?;
            let semi = measure(&sys, Integrator::SEMI_IMPLICIT_EULER.stepper().as_mut(), dt, &cfg.forces)?;
            // A tight solve: the settling's Newton method differentiates the step map.
            let implicit = measure(&sys, &mut ImplicitEuler::new(STATIC_SOLVE), dt, &cfg.forces)?;
            let learnt = measure(&sys, &mut LearntImplicit::learnt(fit.spring, STATIC_SOLVE), dt, &cfg.forces)?;
            statics.push(StaticRow {
                scene: scene.into(),
                k,
                k_semi_implicit: semi.mean,
                k_implicit: implicit.mean,
                k_learnt_implicit: learnt.mean,
            });
            ctx.tick("implicit", statics.len() as u64, total);
        }
    }
    let damping = DAMPING_DTS.iter().map(|&dt| damping_row(dt)).collect::<Result<Vec<_>>>()?;
    ctx.tick("implicit", total - 1, total);
    let sag = sag()?;
    ctx.tick("implicit", total, total);
    Ok(Results { statics, damping, sag })
}

/// The undamped cloth of the damping table, weightless, released from a 5 % stretch.
fn stretched_cloth() -> Result<System> {
    let mut sys = scene_system(DAMPING_CLOTH.0, DAMPING_CLOTH.1, 0.0)?;
    sys.gravity = DVec3::ZERO;
    let centre = sys.particles.position.iter().copied().sum::<DVec3>() / sys.len() as f64;
    for x in &mut sys.particles.position {
        *x = centre + 1.05 * (*x - centre);
    }
    Ok(sys)
}

/// The energy lost in one second at step `dt`.
fn damping_row(dt: f64) -> Result<DampingRow> {
    let steps = (1.0 / dt).round() as usize;
    let lost = |stepper: Box<dyn Stepper>| -> Result<Option<f64>> {
        let sys = stretched_cloth()?;
        let e0 = sys.energy().total();
        let mut sim = Simulation::new(sys, stepper, dt)?;
        Ok(match sim.run(steps as u64) {
            Ok(()) => Some(1.0 - sim.system.energy().total() / e0),
            Err(crate::Error::Diverged(_)) => None,
            Err(e) => return Err(e),
        })
    };
    let semi = lost(Integrator::SEMI_IMPLICIT_EULER.stepper())?;
    let implicit = lost(Integrator::IMPLICIT_EULER.stepper())?.unwrap_or(f64::NAN);
    Ok(DampingRow { dt, energy_lost_semi_implicit: semi, energy_lost_implicit: implicit })
}

/// The stiff cloth's shape after [`SAG_CLOTH`]'s time.
#[derive(Debug, Clone, Copy)]
struct Sag {
    /// `(lowest point, largest stretch, kinetic energy)` at one implicit step a frame, default
    /// solver.
    implicit: (f64, f64, f64),
    /// The same with Newton iterated to convergence.
    converged: (f64, f64, f64),
    /// The same under semi-implicit Euler at [`SAG_REFERENCE_SUBSTEPS`] a frame.
    reference: (f64, f64, f64),
    /// The reference's lowest point over its last second, lowest and highest, m.
    reference_swing: (f64, f64),
    /// Mean CG iterations a solve of the default implicit run.
    cg_iterations: f64,
}

/// `(lowest point, largest stretch, kinetic energy)`.
fn shape(s: &System) -> (f64, f64, f64) {
    let lowest = s.particles.position.iter().map(|x| x.y).fold(f64::INFINITY, f64::min);
    (lowest, s.max_stretch().0, s.energy().kinetic)
}

fn sag() -> Result<Sag> {
    let (scene, k, c, seconds) = SAG_CLOTH;
    let frames = (seconds * 60.0).round() as usize;
    let sys = scene_system(scene, k, c)?;
    let implicit = |settings: ImplicitSettings| -> Result<((f64, f64, f64), f64)> {
        let mut stepper = ImplicitEuler::new(settings);
        let mut s = sys.clone();
        stepper.prepare(&s, 1.0 / 60.0)?;
        stepper.steps(&mut s, 1.0 / 60.0, frames);
        Ok((shape(&s), stepper.report().mean_iterations()))
    };
    let (default, cg_iterations) = implicit(ImplicitSettings::default())?;
    let (converged, _) =
        implicit(ImplicitSettings { newton_iterations: 20, cg_tolerance: 1e-11, cg_max_iterations: 10_000 })?;
    let dt = 1.0 / (60.0 * SAG_REFERENCE_SUBSTEPS as f64);
    let mut sim = Simulation::new(sys, Integrator::SEMI_IMPLICIT_EULER.stepper(), dt)?;
    let mut swing = (f64::INFINITY, f64::NEG_INFINITY);
    for frame in 0..frames {
        sim.run(SAG_REFERENCE_SUBSTEPS as u64)?;
        if frame + 60 >= frames {
            let (low, ..) = shape(&sim.system);
            swing = (swing.0.min(low), swing.1.max(low));
        }
    }
    Ok(Sag { implicit: default, converged, reference: shape(&sim.system), reference_swing: swing, cg_iterations })
}

/// Writes the part's files and returns its section of the report.
pub(crate) fn write(ctx: &Ctx<'_, '_>, r: &Results) -> Result<Section> {
    let statics: Vec<Vec<String>> = r
        .statics
        .iter()
        .map(|s| {
            [s.k, s.k_semi_implicit, s.k_implicit, s.k_learnt_implicit].iter().fold(
                vec![s.scene.clone()],
                |mut row, v| {
                    row.push(format!("{v}"));
                    row
                },
            )
        })
        .collect();
    let header = ["scene", "k", "k_semi_implicit", "k_implicit", "k_learnt_implicit"];
    write_csv(&ctx.out.join("implicit_statics.csv"), &header, &statics)?;
    let damping: Vec<Vec<String>> = r
        .damping
        .iter()
        .map(|d| {
            vec![
                format!("{}", d.dt),
                d.energy_lost_semi_implicit.map_or("diverged".into(), |v| format!("{v}")),
                format!("{}", d.energy_lost_implicit),
            ]
        })
        .collect();
    let header = ["dt", "energy_lost_semi_implicit", "energy_lost_implicit"];
    write_csv(&ctx.out.join("implicit_damping.csv"), &header, &damping)?;
    Ok(Section {
        title: "Implicit Euler".into(),
        blocks: blocks(r),
        files: vec!["implicit_statics.csv".into(), "implicit_damping.csv".into()],
    })
}

fn blocks(r: &Results) -> Vec<Block> {
    let worst = |pick: fn(&StaticRow) -> f64| {
        let cloth = r.statics.iter().filter(|s| s.scene == "paper-cloth-5");
        cloth.map(|s| (pick(s) / s.k_semi_implicit - 1.0).abs()).fold(0.0, f64::max)
    };
    let exact_rows: Vec<&StaticRow> = r.statics.iter().filter(|s| s.scene != "paper-cloth-5").collect();
    let worst_exact = exact_rows
        .iter()
        .map(|s| (s.k_implicit / s.k - 1.0).abs().max((s.k_learnt_implicit / s.k - 1.0).abs()))
        .fold(0.0, f64::max);
    let g = &r.sag;
    let pct = |x: f64| num(100.0 * x, 3);
    vec![
        Block::Para(
            "Backward Euler after Baraff & Witkin (`--integrator implicit-euler`), and the learnt spring's force \
             inside it (`--assembly implicit`). Its steady state is the static equilibrium at any step, so it \
             measures stiffness without the averaged assembly's bias."
                .into(),
        ),
        Block::Sub("Static stiffness (the scenes of Tables 1–3)".into()),
        table(
            &["scene", "k", "semi-implicit", "implicit", "learnt-implicit"],
            r.statics
                .iter()
                .map(|s| {
                    vec![
                        s.scene.clone(),
                        num(s.k, 6),
                        num(s.k_semi_implicit, 6),
                        num(s.k_implicit, 6),
                        num(s.k_learnt_implicit, 6),
                    ]
                })
                .collect(),
        ),
        Block::Para(format!(
            "On one spring and the rope both implicit steppers measure k to a relative {}; on the cloth they \
             agree with the semi-implicit cloth to {} (msm-implicit) and {} (learnt-implicit).",
            num(worst_exact, 2),
            num(worst(|s| s.k_implicit), 2),
            num(worst(|s| s.k_learnt_implicit), 2)
        )),
        Block::Sub("Numerical damping".into()),
        table(
            &["Δt (s)", "energy lost in 1 s, semi-implicit", "energy lost in 1 s, implicit"],
            r.damping
                .iter()
                .map(|d| {
                    vec![
                        num(d.dt, 3),
                        d.energy_lost_semi_implicit.map_or("diverged".into(), |v| num(v, 3)),
                        num(d.energy_lost_implicit, 3),
                    ]
                })
                .collect(),
        ),
        Block::Para(format!(
            "An undamped {}, k = {} N/m, weightless, released from a 5 % stretch. Semi-implicit Euler keeps its \
             energy (to its oscillation) while it is stable; backward Euler loses it, more at larger steps: \
             its stability is bought with damping that a user sees as stiffer, slower cloth.",
            DAMPING_CLOTH.0, DAMPING_CLOTH.1
        )),
        Block::Sub("Sag of a stiff cloth at one step a frame".into()),
        Block::Para(format!(
            "{} with k = {} N/m, c = {} N·s/m, hanging from two corners, after {} s. At one implicit step a \
             frame (Δt = 1/60 s, {} CG iterations a solve) the lowest point is at y = {} m, the largest \
             stretch is {} % and the kinetic energy {} J; with Newton iterated to convergence, y = {} m, {} % \
             and {} J. Under semi-implicit Euler at {} substeps a frame (converged in Δt), y = {} m, {} % and \
             {} J, and over the last second its lowest point swings between y = {} and {} m. The cloth \
             still swings at this time in all three: the implicit runs differ from the reference by their \
             damped swing's phase and amplitude, and from each other by the linearisation of Baraff and \
             Witkin's one Newton iteration.",
            SAG_CLOTH.0,
            SAG_CLOTH.1,
            SAG_CLOTH.2,
            SAG_CLOTH.3,
            num(g.cg_iterations, 3),
            num(g.implicit.0, 4),
            pct(g.implicit.1),
            num(g.implicit.2, 3),
            num(g.converged.0, 4),
            pct(g.converged.1),
            num(g.converged.2, 3),
            SAG_REFERENCE_SUBSTEPS,
            num(g.reference.0, 4),
            pct(g.reference.1),
            num(g.reference.2, 3),
            num(g.reference_swing.0, 4),
            num(g.reference_swing.1, 4),
        )),
    ]
}
