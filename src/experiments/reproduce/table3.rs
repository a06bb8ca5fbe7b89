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
use super::{measure, paper_value, scene_system, train, Ctx, Section, PAPER_K, PAPER_TABLE3_MSM, PAPER_TABLE3_REG};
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

pub(crate) fn run(ctx: &mut Ctx<'_, '_>) -> Result<Section> {
    let cfg = ctx.cfg;
    let (dt, c) = (cfg.dt, cfg.damping);
    let scene = cfg.cloth.scene.as_str();
    let fits = train(cfg, &cfg.stiffness, dt, c)?;
    let cal_ks = &cfg.cloth.calibration_stiffness;
    let total = (2 * cfg.stiffness.len() + cal_ks.len()) as u64;
    let mut done = 0;
    let mut rows = Vec::new();
    let mut md_rows = Vec::new();
    let mut valence_rows = Vec::new();
    let mut k_msm_of = Vec::new();
    let mut avg_ratio = Vec::new();
    let mut sup_worst = 0.0_f64;
    let mut worst_valence = 0.0_f64;
    for (&k, fit) in cfg.stiffness.iter().zip(&fits) {
        let sys = scene_system(scene, k, c)?;
        let msm = measure(&sys, Integrator::SEMI_IMPLICIT_EULER.stepper().as_mut(), dt, &cfg.forces)?;
        let avg = measure(&sys, Assembly::AVERAGED.stepper(fit.clone()).as_mut(), dt, &cfg.forces)?;
        let sup = measure(&sys, Assembly::SUPERPOSED.stepper(fit.clone()).as_mut(), dt, &cfg.forces)?;
        let val = measure(&sys, &mut ValenceLoad::default(), dt, &cfg.forces)?;
        let (pm, pr) = (paper_value(&PAPER_TABLE3_MSM, k), paper_value(&PAPER_TABLE3_REG, k));
        for (method, s, p) in [("averaged", &avg, pr), ("superposed", &sup, None)] {
            rows.push(Row {
                k,
                k_msm: msm.mean,
                method: method.into(),
                k_learnt: s.mean,
                ratio: s.mean / msm.mean,
                paper_k_msm: pm,
                paper_k_learnt: p,
            });
        }
        sup_worst = sup_worst.max((sup.mean / msm.mean - 1.0).abs());
        k_msm_of.push(msm.mean);
        avg_ratio.push(avg.mean / msm.mean);
        md_rows.push(vec![
            num(k, 4),
            num(msm.mean, 7),
            opt(pm, 6),
            num(avg.mean, 6),
            format!("{:.4}", avg.mean / msm.mean),
            opt(pr, 6),
            match (pm, pr) {
                (Some(a), Some(b)) => format!("{:.4}", b / a),
                _ => "–".into(),
            },
            num(sup.mean, 8),
            format!("{:.1e}", (sup.mean / msm.mean - 1.0).abs()),
        ]);
        worst_valence = worst_valence.max((avg.mean / val.mean - 1.0).abs());
        valence_rows.push(vec![
            num(k, 4),
            format!("{:.4}", avg.mean / msm.mean),
            format!("{:.4}", val.mean / msm.mean),
            format!("{:+.2} %", 100.0 * (avg.mean / val.mean - 1.0)),
            format!("{:.3}", msm.mean / avg.mean),
        ]);
        done += 2;
        ctx.tick("table3", done, total);
    }
    let csv_rows: Vec<Vec<String>> = rows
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
    write_json(&ctx.out.join("table3.json"), &rows)?;

    // Calibration: cloth stiffness of the averaged assembly against training k.
    let cal_fits = train(cfg, cal_ks, dt, c)?;
    let mut cal_rows = Vec::new();
    for (&kt, fit) in cal_ks.iter().zip(cal_fits) {
        let sys = scene_system(scene, kt, c)?;
        let avg = measure(&sys, Assembly::AVERAGED.stepper(fit).as_mut(), dt, &cfg.forces)?;
        cal_rows.push(CalibrationRow { k_train: kt, k_cloth_averaged: avg.mean, target: None });
        done += 1;
        ctx.tick("table3", done, total);
    }
    let xs: Vec<f64> = cal_rows.iter().map(|r| r.k_cloth_averaged).collect();
    let ys: Vec<f64> = cal_rows.iter().map(|r| r.k_train).collect();
    let weights: Vec<f64> = ys.iter().map(|y| 1.0 / (y * y)).collect();
    let (b0, b1, r2) = weighted_line_fit(&xs, &ys, &weights);
    // Checks: train at the calibrated k for each wanted stiffness k_msm(k).
    let wanted_train: Vec<f64> = k_msm_of.iter().map(|&t| b0 + b1 * t).collect();
    let check_fits = train(cfg, &wanted_train, dt, c)?;
    let mut check_md = Vec::new();
    let mut worst_cal = 0.0_f64;
    for ((&k, &target), (&kt, fit)) in cfg.stiffness.iter().zip(&k_msm_of).zip(wanted_train.iter().zip(check_fits)) {
        let sys = scene_system(scene, kt, c)?;
        let avg = measure(&sys, Assembly::AVERAGED.stepper(fit).as_mut(), dt, &cfg.forces)?;
        let err = avg.mean / target - 1.0;
        worst_cal = worst_cal.max(err.abs());
        cal_rows.push(CalibrationRow { k_train: kt, k_cloth_averaged: avg.mean, target: Some(target) });
        check_md.push(vec![num(k, 4), num(target, 7), num(kt, 7), num(avg.mean, 7), format!("{:+.3} %", 100.0 * err)]);
        done += 1;
        ctx.tick("table3", done.min(total), total);
    }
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
    write_json(&ctx.out.join("calibration.json"), &cal_rows)?;

    // The paper's own calibration equation against its own table.
    let (a_rm, b_rm, r2_rm) = line_fit(&PAPER_TABLE3_REG, &PAPER_TABLE3_MSM); // k_MSM = a + b k_REG
    let (a_mr, b_mr, r2_mr) = line_fit(&PAPER_TABLE3_MSM, &PAPER_TABLE3_REG); // k_REG = a + b k_MSM
    let (a_kr, b_kr, r2_kr) = line_fit(&PAPER_K, &PAPER_TABLE3_REG); // k_REG = a + b k
    let paper_eq: Vec<Vec<String>> = PAPER_K
        .iter()
        .zip(PAPER_TABLE3_MSM.iter().zip(&PAPER_TABLE3_REG))
        .map(|(&k, (&m, &r))| vec![num(k, 4), num(m, 6), num(r, 6), num(0.273 * r + 4.75, 5), num(0.273 * m + 4.75, 5)])
        .collect();

    let probe_sys = scene_system(scene, cfg.stiffness[0], c)?;
    let mean_ratio = avg_ratio.iter().sum::<f64>() / avg_ratio.len() as f64;
    let blocks = vec![
        Block::Heading("Table 3: the 5×5 cloth".into()),
        Block::Para(format!(
            "Scene `{scene}`: 5×5 unit masses, structural + shear springs (8 neighbours), top row pinned, no gravity; \
             the load F is applied to every particle of the lowest row, from the top row towards the bottom, and k = \
             F (H − 1)/δ with δ the displacement of the centre particle of the lowest row. Same learnt springs as \
             Table 1 (Δt = {dt} s, c = {c} N·s/m)."
        )),
        table(
            &["k", "k_MSM (ours)", "k_MSM (paper)", "averaged k_REG", "ratio", "paper k_REG", "paper ratio", "superposed k", "|sup/k_MSM − 1|"],
            md_rows,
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
        Block::Code(valence_grid(&probe_sys)),
        Block::Para(
            "The lowest row has valence 3 at the corners and 5 elsewhere: the loads the averaged cloth effectively \
             carries are 3–5 times larger, hence the factor of about 4. To check this, we run the reference \
             semi-implicit Euler with every load multiplied by its particle's valence (`msm-valence-load`) and compare \
             its stiffness with the averaged cloth's:"
                .into(),
        ),
        table(&["k", "averaged / msm", "msm with valence-scaled loads / msm", "averaged vs valence prediction", "softening factor msm/averaged"], valence_rows),
        Block::Para(format!(
            "The valence prediction explains the softening to within {:.2} %; the rest is the Δt-dependent \
             double-drift excess of Table 1, which makes the learnt spring itself slightly stiffer. The paper's \
             Section 6 attributes the softening to the averaging as well, but the softening is caused by the \
             particles that carry the load (the bottom row), not by the interior particles with 8 springs.",
            100.0 * worst_valence
        )),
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
    ];
    Ok(Section {
        title: "Table 3 / calibration".into(),
        blocks,
        files: vec!["table3.csv".into(), "table3.json".into(), "calibration.csv".into(), "calibration.json".into()],
    })
}
