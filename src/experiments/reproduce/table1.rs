//! Table 1: one learnt spring, and the (Δt, c) search that reproduces the paper's numbers.
//!
//! The averaged assembly moves the particle twice along its velocity each step (the external
//! semi-implicit step, then the learnt Δe, which contains Δt v). For one spring with the exact
//! map of (k, c) the fixed point under a load F is `e* = F/k (1 − cΔt/2 − kΔt²/2)`, so the
//! measured stiffness is `k / (1 − cΔt/2 − kΔt²/2)` ([`averaged_fixed_point_stiffness`]).
//! `1 − k/k_learnt = cΔt/2 + (Δt²/2) k` is linear in k: a line through the paper's Table 1
//! gives Δt and c directly; the least-squares search below does the same with the real
//! pipeline (training + measurement) at every grid point.

use super::report::{num, opt, table, write_csv, write_json, Block};
use super::{
    averaged_fixed_point_stiffness, fit_deviation, measure, paper_value, plot, scene_system, train, Ctx, Section,
};
use super::{ReproduceConfig, PAPER_K, PAPER_TABLE1};
use crate::error::Result;
use crate::experiments::stiffness::StiffnessStats;
use crate::stepper::{Assembly, Integrator};

/// One row of `table1.csv`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Row {
    /// Spring stiffness, N/m.
    pub k: f64,
    /// `msm`, `averaged` or `superposed`.
    pub method: String,
    /// Mean measured stiffness over the loads, N/m.
    pub k_measured_mean: f64,
    /// Population standard deviation over the loads, N/m.
    pub k_measured_std: f64,
    /// The paper's learnt k (averaged rows only).
    pub paper_k_learnt: Option<f64>,
}

/// Relative RMS residual of the averaged learnt spring against the paper's Table 1 at (Δt, c).
fn residual(ctx: &Ctx<'_, '_>, dt: f64, c: f64) -> Result<f64> {
    let fits = train(ctx.cfg, &PAPER_K, dt, c)?;
    let mut s = 0.0;
    for (fit, (&k, &paper)) in fits.into_iter().zip(PAPER_K.iter().zip(&PAPER_TABLE1)) {
        let sys = scene_system("spring1d", k, c)?;
        let stats = measure(&sys, Assembly::AVERAGED.stepper(fit).as_mut(), dt, &ctx.cfg.search.forces)?;
        s += (stats.mean / paper - 1.0).powi(2);
    }
    Ok((s / PAPER_K.len() as f64).sqrt())
}

/// Ordinary least squares line `y = a + b x`: `(a, b, r²)`.
#[must_use]
pub fn line_fit(x: &[f64], y: &[f64]) -> (f64, f64, f64) {
    weighted_line_fit(x, y, &vec![1.0; x.len()])
}

/// Weighted least squares line `y = a + b x` (minimises `Σ w (y − a − b x)²`): `(a, b, r²)`,
/// with the (unweighted) coefficient of determination `1 − SS_res/SS_tot`.
#[must_use]
pub fn weighted_line_fit(x: &[f64], y: &[f64], w: &[f64]) -> (f64, f64, f64) {
    let sw: f64 = w.iter().sum();
    let mx = x.iter().zip(w).map(|(a, w)| a * w).sum::<f64>() / sw;
    let my = y.iter().zip(w).map(|(a, w)| a * w).sum::<f64>() / sw;
    let sxy: f64 = x.iter().zip(y).zip(w).map(|((a, b), w)| w * (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().zip(w).map(|(a, w)| w * (a - mx) * (a - mx)).sum();
    let b = sxy / sxx;
    let a = my - b * mx;
    let n = y.len() as f64;
    let ybar = y.iter().sum::<f64>() / n;
    let ss_tot: f64 = y.iter().map(|v| (v - ybar) * (v - ybar)).sum();
    let ss_res: f64 = x.iter().zip(y).map(|(xi, yi)| (yi - a - b * xi).powi(2)).sum();
    let r2 = if ss_tot > 0.0 { 1.0 - ss_res / ss_tot } else { 1.0 };
    (a, b, r2)
}

/// The (Δt, c) least-squares search against the paper's Table 1.
pub(crate) struct Search {
    /// Δt of the coarse grid's columns, s.
    pub dts: Vec<f64>,
    /// c of the coarse grid's rows, N·s/m.
    pub cs: Vec<f64>,
    /// log10 of the residual on the coarse grid, indexed `[c][Δt]`.
    pub grid: Vec<Vec<f64>>,
    /// Every point evaluated, coarse grid first: `(Δt, c, residual)`.
    pub points: Vec<(f64, f64, f64)>,
    /// The best point found: `(residual, Δt, c)`.
    pub best: (f64, f64, f64),
}

/// The straight line `1 − k/k_learnt = a + b k` through the paper's Table 1.
pub(crate) struct PaperLine {
    /// Intercept `cΔt/2`.
    pub a: f64,
    /// Slope `Δt²/2`.
    pub b: f64,
    /// Coefficient of determination.
    pub r2: f64,
    /// Δt of the slope, s.
    pub dt: f64,
    /// c of the intercept, N·s/m.
    pub c: f64,
}

/// One stiffness of the table at the configured (Δt, c).
pub(crate) struct Entry {
    /// Spring stiffness, N/m.
    pub k: f64,
    /// Stiffness of the fitted spring (its Δv row), N/m.
    pub fitted_k: f64,
    /// Largest relative deviation of the fit from the exact map.
    pub fit_dev: f64,
    /// The reference semi-implicit spring.
    pub msm: StiffnessStats,
    /// The averaged learnt spring.
    pub averaged: StiffnessStats,
    /// The superposed learnt spring.
    pub superposed: StiffnessStats,
    /// The paper's learnt k at this stiffness.
    pub paper: Option<f64>,
}

/// Everything Table 1 computes.
pub(crate) struct Results {
    /// The (Δt, c) search.
    pub search: Search,
    /// The line through the paper's table.
    pub line: PaperLine,
    /// One entry per configured stiffness.
    pub entries: Vec<Entry>,
    /// The rows of `table1.csv`.
    pub rows: Vec<Row>,
}

/// Runs the search and measures the table.
pub(crate) fn compute(ctx: &mut Ctx<'_, '_>) -> Result<Results> {
    let search = search(ctx)?;
    let line = paper_line();
    let entries = measure_table(ctx)?;
    let mut rows = Vec::new();
    for e in &entries {
        for (method, s, p) in
            [("msm", &e.msm, None), ("averaged", &e.averaged, e.paper), ("superposed", &e.superposed, None)]
        {
            rows.push(Row {
                k: e.k,
                method: method.into(),
                k_measured_mean: s.mean,
                k_measured_std: s.std,
                paper_k_learnt: p,
            });
        }
    }
    Ok(Results { search, line, entries, rows })
}

/// The coarse grid over the search box, then 5×5 grids around the best point, halving the
/// box each round.
fn search(ctx: &mut Ctx<'_, '_>) -> Result<Search> {
    let sc = &ctx.cfg.search;
    let label = "table1 search";
    let n = sc.grid;
    let total = (n * n + sc.refine * 25) as u64;
    let mut done = 0;
    let dts: Vec<f64> = (0..n).map(|i| sc.dt_min + (sc.dt_max - sc.dt_min) * i as f64 / (n - 1) as f64).collect();
    let cs: Vec<f64> = (0..n).map(|i| sc.c_min + (sc.c_max - sc.c_min) * i as f64 / (n - 1) as f64).collect();
    let mut grid = vec![vec![0.0; n]; n];
    let mut points = Vec::new();
    let mut best = (f64::INFINITY, 0.0, 0.0);
    for (ic, &c) in cs.iter().enumerate() {
        for (id, &dt) in dts.iter().enumerate() {
            let r = residual(ctx, dt, c)?;
            grid[ic][id] = r.log10();
            points.push((dt, c, r));
            if r < best.0 {
                best = (r, dt, c);
            }
            done += 1;
            ctx.tick(label, done, total);
        }
    }
    let (mut hd, mut hc) = ((sc.dt_max - sc.dt_min) / (n - 1) as f64, (sc.c_max - sc.c_min) / (n - 1) as f64);
    for _ in 0..sc.refine {
        let (_, bd, bc) = best;
        for i in 0..5 {
            for j in 0..5 {
                let dt = bd + hd * (i as f64 - 2.0) / 2.0;
                let c = (bc + hc * (j as f64 - 2.0) / 2.0).max(0.0);
                if dt > 0.0 {
                    let r = residual(ctx, dt, c)?;
                    points.push((dt, c, r));
                    if r < best.0 {
                        best = (r, dt, c);
                    }
                }
                done += 1;
                ctx.tick(label, done, total);
            }
        }
        hd /= 2.0;
        hc /= 2.0;
    }
    Ok(Search { dts, cs, grid, points, best })
}

/// The analytic line through the paper's table.
fn paper_line() -> PaperLine {
    let y: Vec<f64> = PAPER_K.iter().zip(&PAPER_TABLE1).map(|(k, p)| 1.0 - k / p).collect();
    let (a, b, r2) = line_fit(&PAPER_K, &y);
    let dt = (2.0 * b).sqrt();
    PaperLine { a, b, r2, dt, c: 2.0 * a / dt }
}

/// The table at the configured (rounded) defaults.
fn measure_table(ctx: &mut Ctx<'_, '_>) -> Result<Vec<Entry>> {
    let cfg = ctx.cfg;
    let (dt, c) = (cfg.dt, cfg.damping);
    let fits = train(cfg, &cfg.stiffness, dt, c)?;
    let mut entries = Vec::new();
    let total = cfg.stiffness.len() as u64;
    for (i, (fit, &k)) in fits.into_iter().zip(&cfg.stiffness).enumerate() {
        let sys = scene_system("spring1d", k, c)?;
        let msm = measure(&sys, Integrator::SEMI_IMPLICIT_EULER.stepper().as_mut(), dt, &cfg.forces)?;
        let fit_dev = fit_deviation(&fit);
        let fitted_k = fit.spring.stiffness();
        let averaged = measure(&sys, Assembly::AVERAGED.stepper(fit.clone()).as_mut(), dt, &cfg.forces)?;
        let superposed = measure(&sys, Assembly::SUPERPOSED.stepper(fit).as_mut(), dt, &cfg.forces)?;
        let paper = paper_value(&PAPER_TABLE1, k);
        entries.push(Entry { k, fitted_k, fit_dev, msm, averaged, superposed, paper });
        ctx.tick("table1", i as u64 + 1, total);
    }
    Ok(entries)
}

/// Writes Table 1's files and returns its section of the report.
pub(crate) fn write(ctx: &Ctx<'_, '_>, r: &Results) -> Result<Section> {
    write_search(ctx, &r.search)?;
    let csv_rows: Vec<Vec<String>> = r
        .rows
        .iter()
        .map(|r| {
            vec![
                format!("{}", r.k),
                r.method.clone(),
                format!("{}", r.k_measured_mean),
                format!("{}", r.k_measured_std),
                r.paper_k_learnt.map_or(String::new(), |p| format!("{p}")),
            ]
        })
        .collect();
    write_csv(
        &ctx.out.join("table1.csv"),
        &["k", "method", "k_measured_mean", "k_measured_std", "paper_k_learnt"],
        &csv_rows,
    )?;
    write_json(&ctx.out.join("table1.json"), &r.rows)?;
    plot_excess(ctx, &r.rows)?;
    let mut blocks = table_blocks(ctx.cfg, &r.entries);
    blocks.extend(search_blocks(ctx.cfg, r));
    Ok(Section {
        title: "Table 1".into(),
        blocks,
        files: vec![
            "table1.csv".into(),
            "table1.json".into(),
            "table1_search.csv".into(),
            "table1.png".into(),
            "table1.svg".into(),
            "table1_search.png".into(),
            "table1_search.svg".into(),
        ],
    })
}

/// `table1_search.csv` and the heat map of the coarse grid.
fn write_search(ctx: &Ctx<'_, '_>, s: &Search) -> Result<()> {
    let rows: Vec<Vec<String>> =
        s.points.iter().map(|(dt, c, r)| vec![format!("{dt}"), format!("{c}"), format!("{r:e}")]).collect();
    write_csv(&ctx.out.join("table1_search.csv"), &["dt", "c", "rms_relative_residual"], &rows)?;
    let (_, best_dt, best_c) = s.best;
    plot::save(
        &plot::HeatMap {
            title: "Table 1 search: log10 RMS relative residual vs paper".into(),
            x_label: "Δt (s)".into(),
            y_label: "c (N·s/m)".into(),
            xs: s.dts.clone(),
            ys: s.cs.clone(),
            values: s.grid.clone(),
            mark: Some((best_dt, best_c)),
            value_label: "log10 resid.".into(),
        },
        ctx.out,
        "table1_search",
        (720, 520),
    )
}

/// Excess chart: paper, ours, formula.
fn plot_excess(ctx: &Ctx<'_, '_>, rows: &[Row]) -> Result<()> {
    let (dt, c) = (ctx.cfg.dt, ctx.cfg.damping);
    let excess = |method: &str| -> Vec<(f64, f64)> {
        rows.iter().filter(|r| r.method == method).map(|r| (r.k, 100.0 * (r.k_measured_mean / r.k - 1.0))).collect()
    };
    let ks_fine: Vec<f64> = (0..=40).map(|i| 50.0 + 1000.0 * i as f64 / 40.0).collect();
    plot::save(
        &plot::LineChart {
            title: "Table 1: excess of the learnt stiffness, (k_learnt/k − 1)".into(),
            x_label: "k (N/m)".into(),
            y_label: "excess (%)".into(),
            series: vec![
                plot::Series {
                    name: "paper (Table 1)".into(),
                    points: PAPER_K.iter().zip(&PAPER_TABLE1).map(|(k, p)| (*k, 100.0 * (p / k - 1.0))).collect(),
                    color: 3,
                    markers: true,
                },
                plot::Series { name: "ours, averaged".into(), points: excess("averaged"), color: 0, markers: true },
                plot::Series {
                    name: format!("formula, Δt = {dt}, c = {c}"),
                    points: ks_fine
                        .iter()
                        .map(|&k| (k, 100.0 * (averaged_fixed_point_stiffness(k, c, dt) / k - 1.0)))
                        .collect(),
                    color: 7,
                    markers: false,
                },
                plot::Series { name: "ours, superposed".into(), points: excess("superposed"), color: 2, markers: true },
            ],
            log_x: false,
            log_y: false,
        },
        ctx.out,
        "table1",
        (720, 460),
    )
}

/// One line of the report's table.
fn md_row(cfg: &ReproduceConfig, e: &Entry) -> Vec<String> {
    let (k, avg, sup) = (e.k, &e.averaged, &e.superposed);
    vec![
        num(k, 4),
        num(e.fitted_k, 8),
        format!("{:.1e}", e.fit_dev),
        num(e.msm.mean, 8),
        num(avg.mean, 7),
        format!("{:.1e}", avg.std),
        num(averaged_fixed_point_stiffness(k, cfg.damping, cfg.dt), 7),
        opt(e.paper, 7),
        e.paper.map_or("–".into(), |p| format!("{:+.2} %", 100.0 * (avg.mean / p - 1.0))),
        num(sup.mean, 9),
        format!("{:.1e}", (sup.mean / k - 1.0).abs()),
    ]
}

/// The table at the defaults and where its excess comes from.
fn table_blocks(cfg: &ReproduceConfig, entries: &[Entry]) -> Vec<Block> {
    let (dt, c) = (cfg.dt, cfg.damping);
    vec![
        Block::Heading("Table 1: a single learnt spring".into()),
        Block::Para(format!(
            "The `spring1d` scene (m = 1, one spring to a fixed anchor), loads F = {} N, Δt = {dt} s, c = {c} N·s/m. \
             **msm** is the reference semi-implicit Euler spring; **averaged** the paper's assembly of the learnt \
             spring (for one spring the average is over one term); **superposed** ours. The fitted k (from the Δv \
             row of the fit) and the largest coefficient deviation of the fit from the exact semi-implicit map are \
             shown beside: the regression recovers the reference map to rounding, so every difference below comes \
             from the assembly, not from the learning.",
            cfg.forces.iter().map(|f| num(*f, 3)).collect::<Vec<_>>().join(", ")
        )),
        table(
            &[
                "k",
                "fitted k",
                "fit dev.",
                "msm k",
                "averaged k",
                "σ",
                "formula k/(1−cΔt/2−kΔt²/2)",
                "paper k_REG",
                "ours vs paper",
                "superposed k",
                "|sup/k − 1|",
            ],
            entries.iter().map(|e| md_row(cfg, e)).collect(),
        ),
        Block::Image { stem: "table1".into(), caption: "Excess of the learnt stiffness over k: paper, ours (averaged), the fixed-point formula, and the superposed assembly (zero).".into() },
        Block::Sub("Where the excess comes from".into()),
        Block::Para(
            "Each averaged step first applies the external force with a semi-implicit step, which moves the particle \
             by Δt v, and then adds the learnt Δe, which was learnt from whole semi-implicit steps and so contains \
             Δt v again. Solving for the fixed point of this map under a constant load F gives \
             e* = F/k · (1 − cΔt/2 − kΔt²/2), i.e. k_learnt = k/(1 − cΔt/2 − kΔt²/2): stiffer than k, with an \
             excess growing with k, which is the paper's Table 1. (The fixed point even has a non-zero velocity, \
             v = kΔt e/(2 − cΔt) after the external step: the two drifts cancel against the learnt Δv.) The \
             column `formula` is this expression; the measured averaged k agrees with it to the measurement \
             tolerance."
                .into(),
        ),
    ]
}

/// Which (Δt, c) the paper used: the line, the search, and the paper's own error claim.
fn search_blocks(cfg: &ReproduceConfig, r: &Results) -> Vec<Block> {
    let sc = &cfg.search;
    let n = sc.grid;
    let (best_r, best_dt, best_c) = r.search.best;
    let PaperLine { a, b, r2, dt: line_dt, c: line_c } = r.line;
    let paper_err_1000 = 100.0 * (PAPER_TABLE1[4] / 1000.0 - 1.0);
    vec![
        Block::Sub("Which Δt and damping did the paper use?".into()),
        Block::Para(format!(
            "The paper states neither. Since 1 − k/k_learnt = cΔt/2 + (Δt²/2)·k, a straight line through the \
             paper's five values gives slope Δt²/2 = {b:.4e} (Δt = {line_dt:.5} s) and intercept cΔt/2 = {a:.3e} \
             (c = {line_c:.4} N·s/m), R² = {r2:.6}. The least-squares search with the real pipeline (at every grid \
             point: train 5 springs at (Δt, c) from 1D data, measure the averaged spring at F = {} N, compare with \
             the paper's 5 values; a {n}×{n} grid over Δt ∈ [{}, {}], c ∈ [{}, {}], then {} refinements of 5×5) \
             finds the optimum **Δt = {best_dt:.5} s, c = {best_c:.4} N·s/m** with an RMS relative residual of \
             **{:.2e}** (i.e. the paper's table is reproduced to {:.3} % RMS). The paper very likely used Δt = 0.01 s \
             and (almost) no damping; the defaults of this report are the rounded values Δt = {} s and c = {} N·s/m.",
            sc.forces.iter().map(|f| num(*f, 3)).collect::<Vec<_>>().join(", "),
            sc.dt_min,
            sc.dt_max,
            sc.c_min,
            sc.c_max,
            sc.refine,
            best_r,
            100.0 * best_r,
            cfg.dt,
            cfg.damping
        )),
        table(
            &["k", "paper k_REG", "formula at search optimum", "formula at defaults", "formula at line fit"],
            PAPER_K
                .iter()
                .zip(&PAPER_TABLE1)
                .map(|(&k, &p)| {
                    vec![
                        num(k, 4),
                        num(p, 7),
                        num(averaged_fixed_point_stiffness(k, best_c, best_dt), 7),
                        num(averaged_fixed_point_stiffness(k, cfg.damping, cfg.dt), 7),
                        num(averaged_fixed_point_stiffness(k, line_c, line_dt), 7),
                    ]
                })
                .collect(),
        ),
        Block::Image { stem: "table1_search".into(), caption: "The (Δt, c) search: log10 of the RMS relative residual against the paper's Table 1 on the coarse grid; the cross marks the refined optimum (all points in table1_search.csv).".into() },
        Block::Para(format!(
            "**A contradiction in the paper:** its text says the relative error of the learnt model is \"less than \
             0.06 % in the worst case\", but its own Table 1 shows k_REG = 1052.91 for k = 1000, a relative error \
             of {paper_err_1000:.1} % (0.51 % at k = 100). The σ column is consistent with the paper's σ < 1e-4: the \
             learnt spring is linear, so every load gives the same k."
        )),
        Block::Para(
            "The superposed assembly applies the free flight once and sums the spring terms; for one spring it is the \
             reference semi-implicit step to rounding, and its measured k equals k (last column)."
                .into(),
        ),
    ]
}
