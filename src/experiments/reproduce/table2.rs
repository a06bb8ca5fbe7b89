//! Table 2 and Figure 2: ropes of several nodes, node 0 pinned, the load on the free end.
//!
//! The rope stiffness is `k = F (n − 1) / Σ elongations` (springs in series). Figure 2 plots
//! the absolute error |k_measured(F) − k| of the averaged learnt rope against the load F, one
//! curve per rope length, one panel per k.

use super::report::{num, opt, table, write_csv, write_json, Block};
use super::{measure, paper_value, plot, scene_system, train, Ctx, ReproduceConfig, Section, PAPER_TABLE2};
use crate::error::Result;
use crate::experiments::stiffness::StiffnessStats;
use crate::stepper::{Assembly, Integrator};

/// One row of `table2.csv`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Row {
    /// Rope nodes.
    pub nodes: usize,
    /// Spring stiffness, N/m.
    pub k: f64,
    /// `msm`, `averaged` or `superposed`.
    pub method: String,
    /// Mean measured stiffness, N/m.
    pub k_measured_mean: f64,
    /// Standard deviation over the loads, N/m.
    pub k_measured_std: f64,
    /// The paper's learnt k (averaged rows).
    pub paper_k_learnt: Option<f64>,
}

/// One rope length and stiffness, measured under each stepper.
pub(crate) struct Entry {
    /// Rope nodes.
    pub nodes: usize,
    /// Spring stiffness, N/m.
    pub k: f64,
    /// The reference rope.
    pub msm: StiffnessStats,
    /// The averaged learnt rope.
    pub averaged: StiffnessStats,
    /// The superposed learnt rope.
    pub superposed: StiffnessStats,
    /// The paper's learnt k.
    pub paper: Option<f64>,
}

/// Everything Table 2 and Figure 2 compute.
pub(crate) struct Results {
    /// One entry per rope length and stiffness, rope by rope.
    pub entries: Vec<Entry>,
    /// The rows of `table2.csv`.
    pub rows: Vec<Row>,
}

/// Measures every rope under the reference and both learnt assemblies.
pub(crate) fn compute(ctx: &mut Ctx<'_, '_>) -> Result<Results> {
    let cfg = ctx.cfg;
    let (dt, c) = (cfg.dt, cfg.damping);
    let fits = train(cfg, &cfg.stiffness, dt, c)?;
    let mut rows = Vec::new();
    let mut entries = Vec::new();
    let total = (cfg.rope_nodes.len() * cfg.stiffness.len()) as u64;
    let mut done = 0;
    for &nodes in &cfg.rope_nodes {
        let paper_row = PAPER_TABLE2.iter().find(|(n, _)| *n == nodes).map(|(_, r)| r);
        for (&k, fit) in cfg.stiffness.iter().zip(&fits) {
            let sys = scene_system(&format!("rope-{nodes}"), k, c).or_else(|_| {
                let mut spec = crate::scene::builtin::rope(nodes);
                if let Some(r) = spec.rope.as_mut() {
                    r.stiffness = k;
                    r.damping = c;
                }
                spec.build()
            })?;
            let msm = measure(&sys, Integrator::SEMI_IMPLICIT_EULER.stepper().as_mut(), dt, &cfg.forces)?;
            let averaged = measure(&sys, Assembly::AVERAGED.stepper(fit.clone()).as_mut(), dt, &cfg.forces)?;
            let superposed = measure(&sys, Assembly::SUPERPOSED.stepper(fit.clone()).as_mut(), dt, &cfg.forces)?;
            let paper = paper_row.and_then(|r| paper_value(r, k));
            for (method, s, p) in
                [("msm", &msm, None), ("averaged", &averaged, paper), ("superposed", &superposed, None)]
            {
                rows.push(Row {
                    nodes,
                    k,
                    method: method.into(),
                    k_measured_mean: s.mean,
                    k_measured_std: s.std,
                    paper_k_learnt: p,
                });
            }
            entries.push(Entry { nodes, k, msm, averaged, superposed, paper });
            done += 1;
            ctx.tick("table2", done, total);
        }
    }
    Ok(Results { entries, rows })
}

/// Writes Table 2's files and Figure 2, and returns their section of the report.
pub(crate) fn write(ctx: &Ctx<'_, '_>, r: &Results) -> Result<Section> {
    let csv_rows: Vec<Vec<String>> = r
        .rows
        .iter()
        .map(|r| {
            vec![
                r.nodes.to_string(),
                format!("{}", r.k),
                r.method.clone(),
                format!("{}", r.k_measured_mean),
                format!("{}", r.k_measured_std),
                r.paper_k_learnt.map_or(String::new(), |p| format!("{p}")),
            ]
        })
        .collect();
    write_csv(
        &ctx.out.join("table2.csv"),
        &["nodes", "k", "method", "k_measured_mean", "k_measured_std", "paper_k_learnt"],
        &csv_rows,
    )?;
    write_json(&ctx.out.join("table2.json"), &r.rows)?;
    plot_figure2(ctx, &r.entries)?;
    Ok(Section {
        title: "Table 2 / Figure 2".into(),
        blocks: blocks(ctx.cfg, r),
        files: vec!["table2.csv".into(), "table2.json".into(), "figure2.png".into(), "figure2.svg".into()],
    })
}

/// Figure 2: one panel per k, one curve per rope length.
fn plot_figure2(ctx: &Ctx<'_, '_>, entries: &[Entry]) -> Result<()> {
    let ks = &ctx.cfg.stiffness;
    let charts: Vec<plot::LineChart> = ks
        .iter()
        .enumerate()
        .map(|(ik, &k)| plot::LineChart {
            title: format!("k = {k}"),
            x_label: "force F (N)".into(),
            y_label: "|k_learnt − k| (N/m)".into(),
            // The entries are rope by rope, so every `ks.len()`-th one has this k.
            series: entries
                .iter()
                .skip(ik)
                .step_by(ks.len())
                .enumerate()
                .map(|(i, e)| plot::Series {
                    name: format!("{} nodes", e.nodes),
                    points: e
                        .averaged
                        .forces
                        .iter()
                        .zip(&e.averaged.stiffness)
                        .map(|(&f, &km)| (f, (km - k).abs()))
                        .collect(),
                    color: i,
                    markers: true,
                })
                .collect(),
            log_x: false,
            log_y: false,
        })
        .collect();
    let cols = charts.len().min(3);
    let rows_n = charts.len().div_ceil(cols.max(1)) as u32;
    plot::save(&plot::Panels { charts, cols }, ctx.out, "figure2", (420 * cols as u32, 320 * rows_n))
}

/// One line of the report's table.
fn md_row(e: &Entry) -> Vec<String> {
    let (k, avg, sup) = (e.k, &e.averaged, &e.superposed);
    vec![
        e.nodes.to_string(),
        num(k, 4),
        num(e.msm.mean, 8),
        num(avg.mean, 7),
        format!("{:.1e}", avg.std),
        opt(e.paper, 7),
        e.paper.map_or("–".into(), |p| format!("{:+.2} %", 100.0 * (avg.mean / p - 1.0))),
        num(sup.mean, 9),
        format!("{:.1e}", (sup.mean / k - 1.0).abs()),
    ]
}

/// The section's text: the table, the excess per rope length, Figure 2.
fn blocks(cfg: &ReproduceConfig, r: &Results) -> Vec<Block> {
    let (dt, c) = (cfg.dt, cfg.damping);
    let rows = &r.rows;
    // The averaged excess per rope length.
    let mean_ratio = |nodes: usize| -> f64 {
        let v: Vec<f64> = rows
            .iter()
            .filter(|r| r.nodes == nodes && r.method == "averaged")
            .map(|r| r.k_measured_mean / r.k)
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let ratios = cfg.rope_nodes.iter().map(|&n| format!("{n} nodes: {:.4}", mean_ratio(n))).collect::<Vec<_>>();
    vec![
        Block::Heading("Table 2 and Figure 2: ropes".into()),
        Block::Para(format!(
            "Ropes of {} nodes (node 0 pinned, unit masses and rest lengths), the load on the free end along the \
             rope, k = F (n − 1)/Σ elongations. Same learnt springs as Table 1 (Δt = {dt} s, c = {c} N·s/m).",
            cfg.rope_nodes.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(", ")
        )),
        table(
            &["nodes", "k", "msm k", "averaged k", "σ", "paper k_REG", "ours vs paper", "superposed k", "|sup/k − 1|"],
            r.entries.iter().map(md_row).collect(),
        ),
        Block::Para(format!(
            "Mean averaged k/k per rope length: {}. The rope of 2 nodes is the single spring of Table 1 (the \
             paper's first row of Table 2 repeats its Table 1). In a longer rope the interior nodes have two springs, \
             so the averaging halves their spring terms; with a load on the end node only, which has one spring, the \
             steady state is that of a reference rope with the same load (each interior node is balanced by the mean \
             of two equal and opposite tensions, whatever the divisor), so the rope keeps nearly the single-spring \
             value and only the Δt-dependent drift terms change; in our runs the excess shrinks as the rope grows. \
             The paper's excess instead grows with the rope length at k = 100 (0.5, 1.6, 4.0 %) and is not monotone \
             at k = 1000 (5.3, 2.8, 4.5 %); with the paper's masses, rest lengths and measurement procedure unknown \
             we cannot tell why. The superposed rope measures k to rounding for every length.",
            ratios.join(", ")
        )),
        Block::Image {
            stem: "figure2".into(),
            caption: "Figure 2: absolute error of the averaged learnt rope's k against the load, one curve per rope length, one panel per k. The learnt spring is linear, so the error does not depend on the load (flat lines); the paper's Figure 2 shows slopes, which a linear model cannot produce under an exact steady state (it likely reflects unsettled runs).".into(),
        },
    ]
}
