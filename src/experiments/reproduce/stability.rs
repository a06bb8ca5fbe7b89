//! Stability at high stiffness: a sweep of k × Δt on a hanging cloth for the reference
//! integrators and both learnt assemblies, classified by the [`DivergenceGuard`].
//!
//! Theory drawn on the map: semi-implicit Euler on `ẍ = −K x` (unit masses) is stable iff
//! `Δt √λ_max ≤ 2`, with `λ_max` the largest eigenvalue of the cloth's stiffness matrix at rest
//! ([`stiffness_matrix_max_eigenvalue`], per unit k; `k_eff = λ_max k`, the stiffness a particle
//! sees through all its springs). For the learnt steppers the prediction is the spectral radius
//! of their own one-step map, linearised at rest by finite differences
//! ([`linear_spectral_radius`]), and for one spring the 2×2 maps ([`spring_map`]).
//!
//! [`DivergenceGuard`]: crate::DivergenceGuard

use super::report::{num, table, write_csv, write_json, Block};
use super::{plot, scene_system, train, Ctx, ReproduceConfig, Section, StabilityConfig};
use crate::error::{Error, Result};
use crate::learning::{LinearSpring, TrainingFrame};
use crate::stepper::registry::{self, SharedModel};
use crate::stepper::{Stepper, StepperInfo};
use crate::system::System;
use crate::Simulation;
use glam::DVec3;
use nalgebra::{DMatrix, Matrix2};
use std::sync::Arc;

/// One row of `stability.csv`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Row {
    /// Stepper name.
    pub method: String,
    /// Spring stiffness, N/m.
    pub k: f64,
    /// Time step, s.
    pub dt: f64,
    /// True when the run completed all steps within the guard.
    pub stable: bool,
    /// Steps completed before divergence (all steps when stable).
    pub steps_completed: u64,
    /// Spectral radius of the stepper's one-step map linearised at rest.
    pub spectral_radius: f64,
}

/// Largest eigenvalue of the stiffness matrix of `sys` at rest per unit spring stiffness (free
/// particles, unit masses), and the largest Gershgorin row sum (a valence-based bound).
#[must_use]
pub fn stiffness_matrix_max_eigenvalue(sys: &System) -> (f64, f64) {
    let free: Vec<usize> = (0..sys.len()).filter(|&p| !sys.particles.is_pinned(p)).collect();
    let mut index = vec![usize::MAX; sys.len()];
    for (n, &p) in free.iter().enumerate() {
        index[p] = n;
    }
    let n = 3 * free.len();
    let mut k = DMatrix::<f64>::zeros(n, n);
    let x = &sys.particles.position;
    for s in 0..sys.springs.len() {
        let (i, j) = (sys.springs.i[s] as usize, sys.springs.j[s] as usize);
        let u = (x[i] - x[j]).normalize();
        let uu = [u.x, u.y, u.z];
        for a in 0..3 {
            for b in 0..3 {
                let v = uu[a] * uu[b] / sys.particles.mass[i].max(f64::MIN_POSITIVE);
                if index[i] != usize::MAX {
                    k[(3 * index[i] + a, 3 * index[i] + b)] += v;
                }
                if index[j] != usize::MAX {
                    k[(3 * index[j] + a, 3 * index[j] + b)] += v;
                }
                if index[i] != usize::MAX && index[j] != usize::MAX {
                    k[(3 * index[i] + a, 3 * index[j] + b)] -= v;
                    k[(3 * index[j] + a, 3 * index[i] + b)] -= v;
                }
            }
        }
    }
    let gersh = (0..n).map(|r| (0..n).map(|c| k[(r, c)].abs()).sum::<f64>()).fold(0.0, f64::max);
    let lmax = k.symmetric_eigen().eigenvalues.iter().copied().fold(0.0, f64::max);
    (lmax, gersh)
}

/// Spectral radius of `stepper`'s one-step map of `sys` linearised at its current state (no
/// gravity, no loads), by forward differences.
pub fn linear_spectral_radius(sys: &System, stepper: &mut dyn Stepper, dt: f64) -> Result<f64> {
    let mut base = sys.clone();
    base.gravity = DVec3::ZERO;
    base.particles.external_force.fill(DVec3::ZERO);
    base.particles.velocity.fill(DVec3::ZERO);
    stepper.prepare(&base, dt)?;
    let free: Vec<usize> = (0..base.len()).filter(|&p| !base.particles.is_pinned(p)).collect();
    let n = 6 * free.len();
    let gather = |s: &System| -> Vec<f64> {
        let mut v = Vec::with_capacity(n);
        for &p in &free {
            v.extend_from_slice(&s.particles.position[p].to_array());
            v.extend_from_slice(&s.particles.velocity[p].to_array());
        }
        v
    };
    let mut work = base.clone();
    stepper.step(&mut work, dt);
    let phi0 = gather(&work);
    let h = 1e-7;
    let mut jac = DMatrix::<f64>::zeros(n, n);
    for col in 0..n {
        let mut w = base.clone();
        let (k, comp) = (col / 6, col % 6);
        let p = free[k];
        if comp < 3 {
            w.particles.position[p][comp] += h;
        } else {
            w.particles.velocity[p][comp - 3] += h;
        }
        stepper.step(&mut w, dt);
        let phi = gather(&w);
        for row in 0..n {
            jac[(row, col)] = (phi[row] - phi0[row]) / h;
        }
    }
    if !jac.iter().all(|v| v.is_finite()) {
        return Err(Error::invalid("stability", "spectral radius", "the linearised map is not finite"));
    }
    // A bounded Schur iteration: nalgebra's default iterates without limit.
    let schur = nalgebra::linalg::Schur::try_new(jac, 1e-13, 20_000)
        .ok_or_else(|| Error::invalid("stability", "spectral radius", "the Schur iteration did not converge"))?;
    Ok(schur.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max))
}

/// The one-step maps of a single spring (m = 1) on `(e, v)`: semi-implicit Euler, and the
/// averaged learnt spring (external drift + exact learnt map), for `a = kΔt²`, `b = cΔt`.
#[must_use]
pub fn spring_map(averaged: bool, a: f64, b: f64, dt: f64) -> Matrix2<f64> {
    let k = a / (dt * dt);
    // Learnt map rows: Δe = −a e + dt(1−b) v, Δv = −kΔt e − b v.
    let sie = Matrix2::new(1.0 - a, dt * (1.0 - b), -k * dt, 1.0 - b);
    if averaged {
        // e1 = e + dt v, then (e1, v) ↦ (e1 + Δe, v + Δv).
        let drift = Matrix2::new(1.0, dt, 0.0, 1.0);
        let learnt_on = Matrix2::new(1.0 - a, dt * (1.0 - b), -k * dt, 1.0 - b);
        learnt_on * drift
    } else {
        sie
    }
}

/// Spectral radius of a 2×2 matrix.
#[must_use]
pub fn radius2(m: &Matrix2<f64>) -> f64 {
    let tr = m.trace();
    let det = m.determinant();
    let disc = tr * tr / 4.0 - det;
    if disc >= 0.0 {
        (tr / 2.0 + disc.sqrt()).abs().max((tr / 2.0 - disc.sqrt()).abs())
    } else {
        det.abs().sqrt()
    }
}

/// Largest `Δt √k` for which the single-spring map is stable (c = 0), by bisection.
#[must_use]
pub fn spring_bound(averaged: bool) -> f64 {
    let dt = 0.01;
    let (mut lo, mut hi) = (1e-6, 10.0_f64);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if radius2(&spring_map(averaged, mid * mid, 0.0, dt)) <= 1.0 + 1e-9 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// `v` rounded to `sig` significant digits.
#[must_use]
pub fn round_sig(v: f64, sig: i32) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let p = 10f64.powi(sig - 1 - v.abs().log10().floor() as i32);
    (v * p).round() / p
}

/// The steppers of the sweep: every stepper the command line chooses
/// ([`registry::chosen`]), by its name in `stability.csv`.
fn methods() -> impl Iterator<Item = &'static StepperInfo> {
    registry::chosen()
}

/// Everything the stability sweep computes.
pub(crate) struct Results {
    /// The stiffnesses of the sweep (log-spaced, 6 significant digits), N/m.
    pub ks: Vec<f64>,
    /// The rows of `stability.csv`, Δt by Δt, k by k, stepper by stepper.
    pub rows: Vec<Row>,
    /// Cells that used the exact coefficients instead of a fitted model.
    pub analytic_used: usize,
    /// Largest relative deviation of a used fit from the exact map.
    pub worst_fit: f64,
    /// λmax of the cloth's stiffness matrix per unit k.
    pub mu: f64,
    /// The Gershgorin bound of the same matrix.
    pub gersh: f64,
    /// The largest valence of the cloth.
    pub max_valence: usize,
}

/// Runs every stepper on every (k, Δt) cell of the sweep.
pub(crate) fn compute(ctx: &mut Ctx<'_, '_>) -> Result<Results> {
    let cfg = ctx.cfg;
    let st = &cfg.stability;
    let ks: Vec<f64> = cfg.stability_stiffness().into_iter().map(|k| round_sig(k, 6)).collect();
    let total = (ks.len() * st.dts.len()) as u64;
    let mut done = 0;
    let mut rows = Vec::new();
    let mut analytic_used = 0usize;
    let mut worst_fit = 0.0_f64;
    for &dt in &st.dts {
        for &k in &ks {
            let sys = scene_system(&st.scene, k, st.damping)?;
            let model = cell_model(cfg, k, dt, &mut analytic_used, &mut worst_fit);
            run_cell(st, &sys, k, dt, model, &mut rows)?;
            done += 1;
            ctx.tick("stability", done, total);
        }
    }
    let probe = scene_system(&st.scene, 1.0, 0.0)?;
    let (mu, gersh) = stiffness_matrix_max_eigenvalue(&probe);
    let max_valence = (0..probe.len()).map(|p| probe.adjacency.valence(p)).max().unwrap_or(0);
    Ok(Results { ks, rows, analytic_used, worst_fit, mu, gersh, max_valence })
}

/// The learnt spring of the cell (k, Δt), counting the cells that need the exact
/// coefficients and the worst deviation of a fit that is used.
fn cell_model(cfg: &ReproduceConfig, k: f64, dt: f64, analytic_used: &mut usize, worst_fit: &mut f64) -> LinearSpring {
    let st = &cfg.stability;
    // The fitted model where the 1D training data are usable (the fit then equals the
    // exact map); the exact coefficients where the 1D reference itself diverges.
    let fitted = train(cfg, &[k], dt, st.damping).ok().and_then(|mut f| {
        let dev = super::fit_deviation(&f[0]);
        (dev.is_finite() && dev < 1e-6).then(|| {
            *worst_fit = worst_fit.max(dev);
            f.remove(0)
        })
    });
    match fitted {
        Some(f) => f.into(),
        None => {
            *analytic_used += 1;
            LinearSpring::analytic(k, st.damping, TrainingFrame { dt, mass: 1.0, rest_length: 1.0 })
        }
    }
}

/// Runs every stepper on the cell (k, Δt) and appends its rows.
fn run_cell(
    st: &StabilityConfig,
    sys: &System,
    k: f64,
    dt: f64,
    model: LinearSpring,
    rows: &mut Vec<Row>,
) -> Result<()> {
    let model: SharedModel = Arc::new(model);
    for method in methods() {
        let mk = || method.build(method.is_learnt().then(|| model.clone()));
        let mut sim = Simulation::new(sys.clone(), mk()?, dt)?;
        let (stable, steps) = match sim.run(st.steps) {
            Ok(()) => (true, st.steps),
            Err(Error::Diverged(d)) => (false, d.step),
            Err(e) => return Err(e),
        };
        let rho = linear_spectral_radius(sys, mk()?.as_mut(), dt).unwrap_or(f64::NAN);
        rows.push(Row { method: method.name.into(), k, dt, stable, steps_completed: steps, spectral_radius: rho });
    }
    Ok(())
}

/// The semi-implicit Euler bound on k at `dt`: `4/(λmax Δt²)`.
fn bound_k(mu: f64, dt: f64) -> f64 {
    4.0 / (mu * dt * dt)
}

/// Writes the sweep's files and map and returns its section of the report.
pub(crate) fn write(ctx: &Ctx<'_, '_>, r: &Results) -> Result<Section> {
    let rows = &r.rows;
    write_csv(
        &ctx.out.join("stability.csv"),
        &["method", "k", "dt", "stable", "steps_completed"],
        &rows
            .iter()
            .map(|r| {
                vec![
                    r.method.clone(),
                    format!("{}", r.k),
                    format!("{}", r.dt),
                    r.stable.to_string(),
                    r.steps_completed.to_string(),
                ]
            })
            .collect::<Vec<_>>(),
    )?;
    write_json(&ctx.out.join("stability.json"), rows)?;
    plot_map(ctx, r)?;
    Ok(Section {
        title: "Stability".into(),
        blocks: blocks(&ctx.cfg.stability, r),
        files: vec!["stability.csv".into(), "stability.json".into(), "stability.png".into(), "stability.svg".into()],
    })
}

/// The stability map, one panel per stepper, with the semi-implicit bound.
fn plot_map(ctx: &Ctx<'_, '_>, r: &Results) -> Result<()> {
    let (st, ks, rows, mu) = (&ctx.cfg.stability, &r.ks, &r.rows, r.mu);
    let (dmin, dmax) = st.dts.iter().fold((f64::INFINITY, 0.0_f64), |(a, b), &d| (a.min(d), b.max(d)));
    let (lx0, lx1) = (ks[0].log10() - 0.3, ks[ks.len() - 1].log10() + 0.3);
    let (ly0, ly1) = (dmin.log10() - 0.2, dmax.log10() + 0.2);
    let curve: Vec<(f64, f64)> = (0..=60)
        .map(|i| {
            let ld = ly0 + (ly1 - ly0) * i as f64 / 60.0;
            (bound_k(mu, 10f64.powf(ld)).log10(), ld)
        })
        .collect();
    let charts: Vec<plot::ClassMap> = methods()
        .map(|m| m.name)
        .map(|m| plot::ClassMap {
            title: m.into(),
            x_label: "k (N/m)".into(),
            y_label: "Δt (s)".into(),
            points: rows.iter().filter(|r| r.method == m).map(|r| (r.k.log10(), r.dt.log10(), r.stable)).collect(),
            curves: vec![plot::Series {
                name: "semi-implicit bound Δt·√(λmax k) = 2".into(),
                points: curve.clone(),
                color: 0,
                markers: false,
            }],
            x_range: (lx0, lx1),
            y_range: (ly0, ly1),
            log_x: true,
            log_y: true,
        })
        .collect();
    plot::save(&plot::Panels { charts, cols: 2 }, ctx.out, "stability", (1000, 800))
}

/// The header of [`best_rows`]: Δt, the bound, then one column per stepper.
fn best_header() -> Vec<String> {
    let mut header: Vec<String> = vec!["Δt".into(), "bound 4/(λmax Δt²)".into()];
    for (i, m) in methods().enumerate() {
        header.push(if i == 0 { format!("largest stable k: {}", m.name) } else { m.name.into() });
    }
    header
}

/// Largest stable k per stepper and Δt.
fn best_rows(st: &StabilityConfig, r: &Results) -> Vec<Vec<String>> {
    let mut best_rows = Vec::new();
    for &dt in &st.dts {
        let mut row = vec![num(dt, 3), num(bound_k(r.mu, dt), 4)];
        for m in methods().map(|m| m.name) {
            let best =
                r.rows.iter().filter(|r| r.method == m && r.dt == dt && r.stable).map(|r| r.k).fold(0.0, f64::max);
            row.push(if best > 0.0 { num(best, 4) } else { "none".into() });
        }
        best_rows.push(row);
    }
    best_rows
}

/// Agreement of the runs with the linearised spectral radius: the count of runs it predicts,
/// and the first exceptions.
fn linear_check(rows: &[Row]) -> (usize, Vec<String>) {
    let agree = rows
        .iter()
        .filter(|r| r.spectral_radius.is_finite())
        .filter(|r| (r.spectral_radius <= 1.0 + 1e-6) == r.stable)
        .count();
    let mut disagree: Vec<String> = rows
        .iter()
        .filter(|r| r.spectral_radius.is_finite() && (r.spectral_radius <= 1.0 + 1e-6) != r.stable)
        .map(|r| {
            format!(
                "{} k = {} Δt = {} (ρ = {:.6}, {})",
                r.method,
                num(r.k, 3),
                r.dt,
                r.spectral_radius,
                if r.stable { "stable" } else { "diverged" }
            )
        })
        .collect();
    disagree.truncate(8);
    (agree, disagree)
}

/// The section's text.
fn blocks(st: &StabilityConfig, r: &Results) -> Vec<Block> {
    let Results { ks, rows, analytic_used, worst_fit, mu, gersh, max_valence } = r;
    let best_rows = best_rows(st, r);
    let (agree, disagree) = linear_check(rows);
    let (b_sie, b_avg) = (spring_bound(false), spring_bound(true));
    vec![
        Block::Heading("Stability at high stiffness".into()),
        Block::Para(format!(
            "`{}` hanging under gravity, c = {} N·s/m, {} log-spaced k from {} to {} N/m × Δt ∈ {{{}}} s, {} steps per \
             run, four steppers. A run is **diverged** when the divergence guard trips (non-finite state, a spring \
             stretched beyond 10× its rest length, or a speed above 1e4 m/s). The learnt springs are trained per \
             (k, Δt) from 1D data. Where the 1D reference itself diverges (Δt√k near or above 2) the training \
             data are useless (the fit deviates from the exact map by more than 1e-6 relative, or overflows): there \
             no learnt spring can be trained at all, and we use the exact semi-implicit coefficients instead, to ask \
             whether the assembly would be stable if it could ({analytic_used} of {} cells; in the other cells the \
             fitted coefficients deviate from the exact ones by at most {worst_fit:.1e} relative).",
            st.scene,
            st.damping,
            ks.len(),
            num(st.k_min, 3),
            num(st.k_max, 3),
            st.dts.iter().map(|d| num(*d, 3)).collect::<Vec<_>>().join(", "),
            st.steps,
            ks.len() * st.dts.len()
        )),
        Block::Image { stem: "stability".into(), caption: "Stability map: green = stable, red = diverged; blue line = the semi-implicit Euler bound Δt·√(k_eff/m) = 2 with k_eff = λmax·k from the cloth's stiffness matrix.".into() },
        Block::Para(format!(
            "k_eff: the largest eigenvalue of the linearised stiffness matrix of the cloth at rest (free particles, \
             unit masses) is λmax = {mu:.4}·k (a valence-based Gershgorin bound gives {gersh:.4}·k; the largest \
             valence is {max_valence}). So semi-implicit Euler needs k ≤ 4/(λmax Δt²)."
        )),
        table(&best_header().iter().map(String::as_str).collect::<Vec<_>>(), best_rows),
        Block::Para(format!(
            "Linear check: for every run we also computed the spectral radius ρ of the stepper's one-step map, \
             linearised at rest by finite differences; ρ ≤ 1 predicts the outcome in {agree} of {} runs{}.",
            rows.len(),
            if disagree.is_empty() { String::new() } else { format!(" (exceptions: {})", disagree.join("; ")) }
        )),
        Block::Sub("Where the learnt model's extra stability comes from".into()),
        Block::Para(format!(
            "It is the averaging's softening, not the learning. For one spring (c = 0) the semi-implicit map is stable \
             up to Δt√k = {b_sie:.4} and the averaged learnt map only up to Δt√k = {b_avg:.4} (= √2: the double drift \
             makes a single learnt spring *less* stable than its reference). But a particle with n springs in the \
             averaged assembly sees the mean of their terms, i.e. a stiffness k instead of the reference's n·k \
             (k_eff), so its bound is Δt√k ≤ √2 against Δt√(n·k) ≤ 2 for the reference: the averaged cloth tolerates \
             a k about n/2 times larger (about 4× for the interior valence 8). The same division by n makes the \
             cloth n times too soft (Table 3, Figure 3), so the extra stability is bought with the wrong material: \
             the averaged cloth at k behaves like a reference cloth at about k/n, which semi-implicit Euler also \
             integrates stably. The superposed assembly reproduces semi-implicit Euler and has exactly its bound. \
             Explicit Euler is unstable for an undamped oscillator at any Δt; with this small damping it diverges \
             except at the smallest k·Δt² (c = 1 N·s/m here)."
        )),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learning::SpringModel;

    #[test]
    fn single_spring_bounds() {
        assert!((spring_bound(false) - 2.0).abs() < 1e-6);
        assert!((spring_bound(true) - 2f64.sqrt()).abs() < 1e-6);
    }

    #[test]
    fn model_analytic_is_a_spring_model() {
        let m = LinearSpring::analytic(10.0, 0.0, TrainingFrame { dt: 0.01, mass: 1.0, rest_length: 1.0 });
        assert_eq!(m.frame().dt, 0.01);
    }
}
