//! Table 3: the 5×5 cloth with 8-neighbour springs, the softening of the averaged assembly,
//! and the calibration of Section 5.
//!
//! **Why the averaged cloth is softer.** At a steady state of the averaged map the velocity
//! change of every particle vanishes: `Δt F_p/m + (1/n_p) Σ_s Δv_s = 0`, and to leading order in
//! Δt `Δv_s = −Δt f_s/m`, so `Σ_s f_s = n_p F_p`: the averaged cloth settles where the
//! reference cloth would settle under the loads **multiplied by each loaded particle's valence**
//! `n_p`. Unloaded particles (`F_p = 0`) are unaffected by their divisor. Under the paper's load
//! (every particle of the lowest row) the loaded particles have valence 3 (corners) and 5
//! (the others), so the cloth looks 3–5 times softer: the paper's "about 4". [`ValenceLoad`]
//! runs the reference with valence-scaled loads to check this prediction numerically.

use super::report::{num, opt, table, write_csv, write_json, Block};
use super::table1::{line_fit, weighted_line_fit};
use super::{
    measure, paper_value, scene_system, train, Ctx, ReproduceConfig, Section, PAPER_K, PAPER_TABLE3_MSM,
    PAPER_TABLE3_REG,
};
use crate::error::Result;
use crate::stepper::{Assembly, Integrator, SemiImplicitEuler, Stepper};
use crate::system::System;
use glam::DVec3;

/// One row of `table3.csv`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Row {
    /// Spring stiffness (training and reference), N/m.
    pub k: f64,
    /// Measured stiffness of the reference cloth, N/m.
    pub k_msm: f64,
    /// `averaged` or `superposed`.
    pub method: String,
    /// Measured stiffness of the learnt cloth, N/m.
    pub k_learnt: f64,
    /// `k_learnt / k_msm`.
    pub ratio: f64,
    /// The paper's k_MSM.
    pub paper_k_msm: Option<f64>,
    /// The paper's k_REG (averaged rows).
    pub paper_k_learnt: Option<f64>,
}

/// One calibration point or check.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CalibrationRow {
    /// Training stiffness, N/m.
    pub k_train: f64,
    /// Measured stiffness of the averaged learnt cloth, N/m.
    pub k_cloth_averaged: f64,
    /// Wanted cloth stiffness (checks only), N/m.
    pub target: Option<f64>,
}

/// Semi-implicit Euler with every particle's external force multiplied by its valence: the
/// reference under the loads the averaged assembly effectively sees.
#[derive(Debug, Default, Clone)]
pub struct ValenceLoad {
    inner: SemiImplicitEuler,
    scale: Vec<f64>,
    saved: Vec<DVec3>,
}

impl Stepper for ValenceLoad {
    fn name(&self) -> &'static str {
        "msm-valence-load"
    }

    fn prepare(&mut self, system: &System, dt: f64) -> Result<()> {
        self.inner.prepare(system, dt)?;
        self.scale = (0..system.len()).map(|p| system.adjacency.valence(p).max(1) as f64).collect();
        self.saved.resize(system.len(), DVec3::ZERO);
        Ok(())
    }

    fn step(&mut self, system: &mut System, dt: f64) {
        let f = &mut system.particles.external_force;
        self.saved.copy_from_slice(f);
        for (x, s) in f.iter_mut().zip(&self.scale) {
            *x *= *s;
        }
        self.inner.step(system, dt);
        system.particles.external_force.copy_from_slice(&self.saved);
    }
}

fn valence_grid(sys: &System) -> String {
    let crate::system::Topology::Grid { width, height } = sys.topology else {
        return String::new();
    };
    let mut s = String::new();
    for r in 0..height {
        let row: Vec<String> = (0..width)
            .map(|c| {
                let p = r * width + c;
                if sys.particles.is_pinned(p) {
                    format!("{}*", sys.adjacency.valence(p))
                } else {
                    format!("{} ", sys.adjacency.valence(p))
                }
            })
            .collect();
        s.push_str(&row.join(" "));
        s.push('\n');
    }
    s
}

/// One stiffness of the cloth, measured under each stepper (mean stiffness, N/m).
pub(crate) struct Entry {
    /// Spring stiffness, N/m.
    pub k: f64,
    /// The reference cloth.
    pub msm: f64,
    /// The averaged learnt cloth.
    pub averaged: f64,
    /// The superposed learnt cloth.
    pub superposed: f64,
    /// The reference under valence-scaled loads ([`ValenceLoad`]).
    pub valence_load: f64,
    /// The paper's k_MSM.
    pub paper_msm: Option<f64>,
    /// The paper's k_REG.
    pub paper_reg: Option<f64>,
}

/// A calibration check: the cloth trained at the calibrated stiffness for one wanted stiffness.
pub(crate) struct Check {
    /// Spring stiffness of the table row, N/m.
    pub k: f64,
    /// The wanted cloth stiffness (the reference cloth's), N/m.
    pub target: f64,
    /// The calibrated training stiffness, N/m.
    pub k_train: f64,
    /// The averaged cloth's measured stiffness, N/m.
    pub averaged: f64,
}

/// The calibration of Section 5.
pub(crate) struct Calibration {
    /// The rows of `calibration.csv`: the calibration points, then the checks.
    pub rows: Vec<CalibrationRow>,
    /// The map `k_train = b0 + b1 K_wanted`: `(b0, b1, r²)`.
    pub line: (f64, f64, f64),
    /// One check per stiffness of the table.
    pub checks: Vec<Check>,
}

/// Everything Table 3 and the calibration compute.
pub(crate) struct Results {
    /// One entry per configured stiffness.
    pub entries: Vec<Entry>,
    /// The rows of `table3.csv`.
    pub rows: Vec<Row>,
    /// The calibration.
    pub calibration: Calibration,
    /// Lines through the paper's Table 3, `(a, b, r²)`: k_MSM on k_REG, k_REG on k_MSM, k_REG on k.
    pub paper_lines: [(f64, f64, f64); 3],
    /// The cloth at the first stiffness, for its valences.
    pub probe: System,
}

/// Measures the cloths and calibrates the averaged assembly.
pub(crate) fn compute(ctx: &mut Ctx<'_, '_>) -> Result<Results> {
    let cfg = ctx.cfg;
    let total = (2 * cfg.stiffness.len() + cfg.cloth.calibration_stiffness.len()) as u64;
    let mut done = 0;
    let entries = measure_cloths(ctx, total, &mut done)?;
    let mut rows = Vec::new();
    for e in &entries {
        for (method, s, p) in [("averaged", e.averaged, e.paper_reg), ("superposed", e.superposed, None)] {
            rows.push(Row {
                k: e.k,
                k_msm: e.msm,
                method: method.into(),
                k_learnt: s,
                ratio: s / e.msm,
                paper_k_msm: e.paper_msm,
                paper_k_learnt: p,
            });
        }
    }
    let k_msm: Vec<f64> = entries.iter().map(|e| e.msm).collect();
    let calibration = calibrate(ctx, &k_msm, total, &mut done)?;
    let paper_lines = [
        line_fit(&PAPER_TABLE3_REG, &PAPER_TABLE3_MSM), // k_MSM = a + b k_REG
        line_fit(&PAPER_TABLE3_MSM, &PAPER_TABLE3_REG), // k_REG = a + b k_MSM
        line_fit(&PAPER_K, &PAPER_TABLE3_REG),          // k_REG = a + b k
    ];
    let probe = scene_system(&cfg.cloth.scene, cfg.stiffness[0], cfg.damping)?;
    Ok(Results { entries, rows, calibration, paper_lines, probe })
}

/// The cloth at every stiffness under the reference, both assemblies and the valence loads.
fn measure_cloths(ctx: &mut Ctx<'_, '_>, total: u64, done: &mut u64) -> Result<Vec<Entry>> {
    let cfg = ctx.cfg;
    let (dt, c) = (cfg.dt, cfg.damping);
    let fits = train(cfg, &cfg.stiffness, dt, c)?;
    let mut entries = Vec::new();
    for (&k, fit) in cfg.stiffness.iter().zip(&fits) {
        let sys = scene_system(&cfg.cloth.scene, k, c)?;
        let msm = measure(&sys, Integrator::SEMI_IMPLICIT_EULER.stepper().as_mut(), dt, &cfg.forces)?;
        let avg = measure(&sys, Assembly::AVERAGED.stepper(fit.clone()).as_mut(), dt, &cfg.forces)?;
        let sup = measure(&sys, Assembly::SUPERPOSED.stepper(fit.clone()).as_mut(), dt, &cfg.forces)?;
        let val = measure(&sys, &mut ValenceLoad::default(), dt, &cfg.forces)?;
        entries.push(Entry {
            k,
            msm: msm.mean,
            averaged: avg.mean,
            superposed: sup.mean,
            valence_load: val.mean,
            paper_msm: paper_value(&PAPER_TABLE3_MSM, k),
            paper_reg: paper_value(&PAPER_TABLE3_REG, k),
        });
        *done += 2;
        ctx.tick("table3", *done, total);
    }
    Ok(entries)
}

/// Cloth stiffness of the averaged assembly against training k, the fitted map, and the
/// cloths trained at the calibrated k for the wanted stiffnesses `k_msm`.
fn calibrate(ctx: &mut Ctx<'_, '_>, k_msm: &[f64], total: u64, done: &mut u64) -> Result<Calibration> {
    let cfg = ctx.cfg;
    let (dt, c) = (cfg.dt, cfg.damping);
    let (scene, cal_ks) = (cfg.cloth.scene.as_str(), &cfg.cloth.calibration_stiffness);
    let cal_fits = train(cfg, cal_ks, dt, c)?;
    let mut rows = Vec::new();
    for (&kt, fit) in cal_ks.iter().zip(cal_fits) {
        let sys = scene_system(scene, kt, c)?;
        let avg = measure(&sys, Assembly::AVERAGED.stepper(fit).as_mut(), dt, &cfg.forces)?;
        rows.push(CalibrationRow { k_train: kt, k_cloth_averaged: avg.mean, target: None });
        *done += 1;
        ctx.tick("table3", *done, total);
    }
    let xs: Vec<f64> = rows.iter().map(|r| r.k_cloth_averaged).collect();
    let ys: Vec<f64> = rows.iter().map(|r| r.k_train).collect();
    let weights: Vec<f64> = ys.iter().map(|y| 1.0 / (y * y)).collect();
    let (b0, b1, r2) = weighted_line_fit(&xs, &ys, &weights);
    // Checks: train at the calibrated k for each wanted stiffness k_msm(k).
    let wanted_train: Vec<f64> = k_msm.iter().map(|&t| b0 + b1 * t).collect();
    let check_fits = train(cfg, &wanted_train, dt, c)?;
    let mut checks = Vec::new();
    for ((&k, &target), (&kt, fit)) in cfg.stiffness.iter().zip(k_msm).zip(wanted_train.iter().zip(check_fits)) {
        let sys = scene_system(scene, kt, c)?;
        let avg = measure(&sys, Assembly::AVERAGED.stepper(fit).as_mut(), dt, &cfg.forces)?;
        rows.push(CalibrationRow { k_train: kt, k_cloth_averaged: avg.mean, target: Some(target) });
        checks.push(Check { k, target, k_train: kt, averaged: avg.mean });
        *done += 1;
        ctx.tick("table3", (*done).min(total), total);
    }
    Ok(Calibration { rows, line: (b0, b1, r2), checks })
}

/// Writes Table 3's and the calibration's files and returns their section of the report.
pub(crate) fn write(ctx: &Ctx<'_, '_>, r: &Results) -> Result<Section> {
    let csv_rows: Vec<Vec<String>> = r
        .rows
        .iter()
        .map(|r| {
            vec![
                format!("{}", r.k),
                format!("{}", r.k_msm),
                r.method.clone(),
                format!("{}", r.k_learnt),
                format!("{}", r.ratio),
                r.paper_k_msm.map_or(String::new(), |p| format!("{p}")),
                r.paper_k_learnt.map_or(String::new(), |p| format!("{p}")),
            ]
        })
        .collect();
    write_csv(
        &ctx.out.join("table3.csv"),
        &["k", "k_msm", "method", "k_learnt", "ratio", "paper_k_msm", "paper_k_learnt"],
        &csv_rows,
    )?;
    write_json(&ctx.out.join("table3.json"), &r.rows)?;
    let cal_rows = &r.calibration.rows;
    write_csv(
        &ctx.out.join("calibration.csv"),
        &["k_train", "k_cloth_averaged", "target"],
        &cal_rows
            .iter()
            .map(|r| {
                vec![
                    format!("{}", r.k_train),
                    format!("{}", r.k_cloth_averaged),
                    r.target.map_or(String::new(), |t| format!("{t}")),
                ]
            })
            .collect::<Vec<_>>(),
    )?;
    write_json(&ctx.out.join("calibration.json"), cal_rows)?;
    let mut blocks = table_blocks(ctx.cfg, r);
    blocks.extend(calibration_blocks(ctx.cfg, r));
    Ok(Section {
        title: "Table 3 / calibration".into(),
        blocks,
        files: vec!["table3.csv".into(), "table3.json".into(), "calibration.csv".into(), "calibration.json".into()],
    })
}

/// One line of the report's table.
fn md_row(e: &Entry) -> Vec<String> {
    let (pm, pr) = (e.paper_msm, e.paper_reg);
    vec![
        num(e.k, 4),
        num(e.msm, 7),
        opt(pm, 6),
        num(e.averaged, 6),
        format!("{:.4}", e.averaged / e.msm),
        opt(pr, 6),
        match (pm, pr) {
            (Some(a), Some(b)) => format!("{:.4}", b / a),
            _ => "–".into(),
        },
        num(e.superposed, 8),
        format!("{:.1e}", (e.superposed / e.msm - 1.0).abs()),
    ]
}

/// One line of the valence check's table.
fn valence_row(e: &Entry) -> Vec<String> {
    vec![
        num(e.k, 4),
        format!("{:.4}", e.averaged / e.msm),
        format!("{:.4}", e.valence_load / e.msm),
        format!("{:+.2} %", 100.0 * (e.averaged / e.valence_load - 1.0)),
        format!("{:.3}", e.msm / e.averaged),
    ]
}

/// The table, why our reference is stiffer than the paper's, and where the softening comes from.
fn table_blocks(cfg: &ReproduceConfig, r: &Results) -> Vec<Block> {
    let (dt, c) = (cfg.dt, cfg.damping);
    let scene = cfg.cloth.scene.as_str();
    let sup_worst = r.entries.iter().map(|e| (e.superposed / e.msm - 1.0).abs()).fold(0.0_f64, f64::max);
    let worst_valence = r.entries.iter().map(|e| (e.averaged / e.valence_load - 1.0).abs()).fold(0.0_f64, f64::max);
    let mean_ratio = r.entries.iter().map(|e| e.averaged / e.msm).sum::<f64>() / r.entries.len() as f64;
    vec![
        Block::Heading("Table 3: the 5×5 cloth".into()),
        Block::Para(format!(
            "Scene `{scene}`: 5×5 unit masses, structural + shear springs (8 neighbours), top row pinned, no gravity; \
             the load F is applied to every particle of the lowest row, from the top row towards the bottom, and k = \
             F (H − 1)/δ with δ the displacement of the centre particle of the lowest row. Same learnt springs as \
             Table 1 (Δt = {dt} s, c = {c} N·s/m)."
        )),
        table(
            &["k", "k_MSM (ours)", "k_MSM (paper)", "averaged k_REG", "ratio", "paper k_REG", "paper ratio", "superposed k", "|sup/k_MSM − 1|"],
            r.entries.iter().map(md_row).collect(),
        ),
        Block::Para(format!(
            "The averaged cloth is {:.2} times softer than the reference on average (paper: about 4, its ratios are \
             0.24–0.28). The superposed cloth matches the reference to {sup_worst:.1e} relative (worst row), without \
             any calibration.",
            1.0 / mean_ratio
        )),
        Block::Sub("Our reference cloth is stiffer than the paper's".into()),
        Block::Para(
            "Our k_MSM is above k while the paper's is below (0.83–0.92 k). With shear springs, a top-pinned cloth \
             loaded along its whole lowest row is several columns in parallel braced by diagonals: the displacement \
             of the bottom row is smaller than that of a single column of the same springs, so F (H − 1)/δ exceeds k \
             (and it grows a little with k at a fixed Δt, because the steady state of semi-implicit Euler is the exact \
             static one: no Δt effect in the msm column). The paper does not say how it measured (where exactly the \
             load is applied, whether per particle or in total, whether its run had settled, its masses and rest \
             lengths), so we cannot tell which of these explains its lower values; a total load F shared by the five \
             bottom particles would give five times larger values than ours, a run stopped before settling would give \
             lower ones."
                .into(),
        ),
        Block::Sub("Where the softening comes from".into()),
        Block::Para(
            "Averaging divides every particle's spring terms by its valence n (the number of its springs). At a steady \
             state the velocity change vanishes, so to leading order in Δt the mean of the spring forces on a particle \
             equals its external force: Σ_s f_s = n·F. The averaged cloth therefore settles where the reference cloth \
             would settle under each load multiplied by the valence of its particle. Particles without a load are not \
             affected by their divisor (n·0 = 0), so only the loaded lowest row matters. The valences of the 5×5 grid \
             (* = pinned):"
                .into(),
        ),
        Block::Code(valence_grid(&r.probe)),
        Block::Para(
            "The lowest row has valence 3 at the corners and 5 elsewhere: the loads the averaged cloth effectively \
             carries are 3–5 times larger, hence the factor of about 4. To check this, we run the reference \
             semi-implicit Euler with every load multiplied by its particle's valence (`msm-valence-load`) and compare \
             its stiffness with the averaged cloth's:"
                .into(),
        ),
        table(&["k", "averaged / msm", "msm with valence-scaled loads / msm", "averaged vs valence prediction", "softening factor msm/averaged"], r.entries.iter().map(valence_row).collect()),
        Block::Para(format!(
            "The valence prediction explains the softening to within {:.2} %; the rest is the Δt-dependent \
             double-drift excess of Table 1, which makes the learnt spring itself slightly stiffer. The paper's \
             Section 6 attributes the softening to the averaging as well, but the softening is caused by the \
             particles that carry the load (the bottom row), not by the interior particles with 8 springs.",
            100.0 * worst_valence
        )),
    ]
}

/// The calibration and the paper's calibration equation.
fn calibration_blocks(cfg: &ReproduceConfig, r: &Results) -> Vec<Block> {
    let cal_ks = &cfg.cloth.calibration_stiffness;
    let (b0, b1, r2) = r.calibration.line;
    let [(a_rm, b_rm, r2_rm), (a_mr, b_mr, r2_mr), (a_kr, b_kr, r2_kr)] = r.paper_lines;
    let errors: Vec<f64> = r.calibration.checks.iter().map(|ch| ch.averaged / ch.target - 1.0).collect();
    let worst_cal = errors.iter().fold(0.0_f64, |w, e| w.max(e.abs()));
    let check_md: Vec<Vec<String>> = r
        .calibration
        .checks
        .iter()
        .zip(&errors)
        .map(|(ch, err)| {
            vec![
                num(ch.k, 4),
                num(ch.target, 7),
                num(ch.k_train, 7),
                num(ch.averaged, 7),
                format!("{:+.3} %", 100.0 * err),
            ]
        })
        .collect();
    let paper_eq: Vec<Vec<String>> = PAPER_K
        .iter()
        .zip(PAPER_TABLE3_MSM.iter().zip(&PAPER_TABLE3_REG))
        .map(|(&k, (&m, &r))| vec![num(k, 4), num(m, 6), num(r, 6), num(0.273 * r + 4.75, 5), num(0.273 * m + 4.75, 5)])
        .collect();
    vec![
        Block::Sub("Calibration (Section 5)".into()),
        Block::Para(format!(
            "We train springs at k_train ∈ {{{}}}, measure the averaged cloth's stiffness K, and fit the linear map \
             from wanted cloth stiffness to training stiffness by least squares on relative residuals: **k_train = {b1:.5} · K_wanted {} {:.4}** (R² = \
             {r2:.7}). Then, for each wanted stiffness (our reference cloth's k_MSM), we train a spring at the \
             calibrated k_train from 1D data and measure the averaged cloth again:",
            cal_ks.iter().map(|k| num(*k, 5)).collect::<Vec<_>>().join(", "),
            if b0 < 0.0 { "−" } else { "+" },
            b0.abs()
        )),
        table(&["k", "wanted K (= k_MSM)", "calibrated k_train", "averaged cloth K", "error"], check_md),
        Block::Para(format!(
            "Worst calibration error: **{:.3} %**. The calibration works because the averaged cloth's stiffness is \
             nearly linear in the training k; the small curvature comes from the geometric nonlinearity at the \
             larger strains of the soft springs and from the kΔt² term of the double drift.",
            100.0 * worst_cal
        )),
        Block::Para(format!(
            "**The paper's equation does not fit its own table.** It gives k_MSM = 0.273 k_REG + 4.75. A least-squares \
             line through its Table 3 gives k_MSM = {b_rm:.4} k_REG {} {:.3} (R² = {r2_rm:.6}); the reverse regression \
             k_REG = {b_mr:.4} k_MSM {} {:.3} (R² = {r2_mr:.6}); and against the physical spring k, k_REG = {b_kr:.4} k \
             {} {:.3} (R² = {r2_kr:.6}). None has slope 0.273 and intercept 4.75; evaluating the paper's equation on its \
             own values:",
            if a_rm < 0.0 { "−" } else { "+" },
            a_rm.abs(),
            if a_mr < 0.0 { "−" } else { "+" },
            a_mr.abs(),
            if a_kr < 0.0 { "−" } else { "+" },
            a_kr.abs()
        )),
        table(&["k", "paper k_MSM", "paper k_REG", "0.273·k_REG + 4.75", "0.273·k_MSM + 4.75"], paper_eq),
        Block::Para(
            "Read as k_REG = 0.273 k_MSM + 4.75 it comes closest (within about 15 %), so the paper may have swapped \
             the names, fitted other data, or mistyped the coefficients; as printed it would make a calibrated cloth \
             softer, not stiffer."
                .into(),
        ),
    ]
}
