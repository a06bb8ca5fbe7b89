//! `regcloth reproduce`: every experiment of the paper in one report.
//!
//! [`run`] runs the selected [`Part`]s with a [`ReproduceConfig`] and writes into one folder:
//!
//! | file | what |
//! |---|---|
//! | `report.md`, `report.html` | the report (the HTML page is self-contained) |
//! | `table1.csv/.json` | `k,method,k_measured_mean,k_measured_std,paper_k_learnt` |
//! | `table1_search.csv` | the (Δt, c) least-squares search: `dt,c,rms_relative_residual` |
//! | `table2.csv/.json` | `nodes,k,method,k_measured_mean,k_measured_std,paper_k_learnt` |
//! | `table3.csv/.json` | `k,k_msm,method,k_learnt,ratio,paper_k_msm,paper_k_learnt` |
//! | `calibration.csv/.json` | `k_train,k_cloth_averaged` and the verification rows |
//! | `stability.csv/.json` | `method,k,dt,stable,steps_completed` |
//! | `figure3.csv/.json` | `k,method,sag,rmse_to_reference,max_distance_to_reference,diverged_at_step` |
//! | `*.png`, `*.svg` | the figures |
//!
//! Every number goes through the real pipeline: training data generated from the 1D reference
//! (`spring1d`, semi-implicit Euler), an OLS fit ([`train_linear`]), and the stiffness
//! measurement of [`stiffness`] on the learnt steppers. The library reports progress through a
//! callback `(label, done, total)`; the CLI draws it.
//!
//! Each part is two steps: `compute` runs its experiments and returns a plain struct of
//! results, and `write` turns those into its CSV/JSON tables, its pictures and its section of
//! the report; the report itself is written last from the finished sections.

pub mod config;
mod figure3;
mod implicit;
pub mod plot;
pub mod report;
mod stability;
mod table1;
mod table2;
mod table3;

pub use config::{ClothConfig, Figure3Config, ReproduceConfig, SearchConfig, StabilityConfig};

use crate::error::{Error, Result};
use crate::experiments::stiffness::{self, StiffnessSettings, StiffnessStats};
use crate::learning::{train_linear, GenerateSettings, LinearFit};
use crate::stepper::Stepper;
use crate::system::System;
use report::Block;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The paper's stiffness values of Tables 1–3, N/m.
pub const PAPER_K: [f64; 5] = [100.0, 250.0, 500.0, 750.0, 1000.0];
/// The paper's Table 1 (learnt k of a single spring), N/m.
pub const PAPER_TABLE1: [f64; 5] = [100.51, 253.18, 512.89, 779.37, 1052.91];
/// The paper's Table 2: `(nodes, learnt k per PAPER_K)`.
pub const PAPER_TABLE2: [(usize, [f64; 5]); 3] = [
    (2, [100.51, 253.18, 512.89, 779.37, 1052.91]),
    (5, [101.61, 254.51, 510.65, 768.45, 1027.90]),
    (10, [103.97, 260.16, 521.07, 782.73, 1045.17]),
];
/// The paper's Table 3 k_MSM (reference 5×5 cloth), N/m.
pub const PAPER_TABLE3_MSM: [f64; 5] = [91.546, 215.352, 420.084, 624.473, 828.755];
/// The paper's Table 3 k_REG (learnt 5×5 cloth), N/m.
pub const PAPER_TABLE3_REG: [f64; 5] = [25.262, 56.505, 105.330, 153.102, 200.499];

/// The paper's value for stiffness `k` in `table`, if `k` is one of its stiffnesses.
#[must_use]
pub fn paper_value(table: &[f64; 5], k: f64) -> Option<f64> {
    PAPER_K.iter().position(|&p| p == k).map(|i| table[i])
}

/// A part of the report, as named by `--only`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// Table 1 and the (Δt, c) search.
    Table1,
    /// Table 2 (ropes).
    Table2,
    /// Figure 2 (computed with Table 2).
    Figure2,
    /// Table 3, the softening analysis and the calibration.
    Table3,
    /// Figure 3 (hanging cloths).
    Figure3,
    /// The stability sweep.
    Stability,
    /// Backward Euler: statics, numerical damping, sag.
    Implicit,
}

impl Part {
    /// Every part, in report order.
    pub const ALL: [Part; 7] =
        [Part::Table1, Part::Table2, Part::Figure2, Part::Table3, Part::Figure3, Part::Stability, Part::Implicit];

    /// The name used by `--only`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Part::Table1 => "table1",
            Part::Table2 => "table2",
            Part::Figure2 => "figure2",
            Part::Table3 => "table3",
            Part::Figure3 => "figure3",
            Part::Stability => "stability",
            Part::Implicit => "implicit",
        }
    }

    /// Parses a comma-separated list such as `table1,table3`.
    pub fn parse_list(list: &str) -> Result<Vec<Part>> {
        let mut parts = Vec::new();
        for item in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let p = Part::ALL.into_iter().find(|p| p.name() == item).ok_or_else(|| {
                Error::invalid(
                    "only",
                    item,
                    "expected a comma-separated list of table1, table2, figure2, table3, figure3, stability, implicit",
                )
            })?;
            if !parts.contains(&p) {
                parts.push(p);
            }
        }
        if parts.is_empty() {
            return Err(Error::invalid("only", list, "name at least one part"));
        }
        Ok(parts)
    }
}

/// The progress callback: `(label, done, total)`.
pub type ProgressFn<'a> = dyn FnMut(&str, u64, u64) + 'a;

/// What a run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Wall-clock time of the whole run, s.
    pub seconds: f64,
    /// `(section, seconds)`.
    pub sections: Vec<(String, f64)>,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// One finished section of the report.
pub(crate) struct Section {
    pub title: String,
    pub blocks: Vec<Block>,
    pub files: Vec<String>,
}

/// Shared state of a run.
pub(crate) struct Ctx<'a, 'p> {
    pub cfg: &'a ReproduceConfig,
    pub out: &'a Path,
    pub progress: &'a mut ProgressFn<'p>,
}

impl Ctx<'_, '_> {
    pub fn tick(&mut self, label: &str, done: u64, total: u64) {
        (self.progress)(label, done, total);
    }
}

/// Training settings of the configuration at `(dt, c)` for the stiffnesses `ks`.
#[must_use]
pub(crate) fn generate_settings(cfg: &ReproduceConfig, ks: &[f64], dt: f64, c: f64) -> GenerateSettings {
    GenerateSettings {
        stiffness: ks.to_vec(),
        damping: c,
        dt,
        mass: 1.0,
        rest_length: 1.0,
        stretches: cfg.train_stretches.clone(),
        steps: cfg.train_steps,
        noise: 0.0,
        seed: 0,
    }
}

/// Generates 1D training data and fits one learnt spring per stiffness.
pub(crate) fn train(cfg: &ReproduceConfig, ks: &[f64], dt: f64, c: f64) -> Result<Vec<LinearFit>> {
    train_linear(&generate_settings(cfg, ks, dt, c))
}

/// Largest |fitted − analytic| coefficient of a fit, relative to the largest analytic one.
#[must_use]
pub(crate) fn fit_deviation(fit: &LinearFit) -> f64 {
    let a = fit.analytic().coefficients;
    let f = fit.spring.coefficients;
    let mut dev = 0.0_f64;
    let mut scale = 0.0_f64;
    for r in 0..2 {
        for c in 0..3 {
            dev = dev.max((a[r][c] - f[r][c]).abs());
            scale = scale.max(a[r][c].abs());
        }
    }
    dev / scale
}

/// The built-in (or file) scene `name` with every spring set to `(k, c)`.
pub(crate) fn scene_system(name: &str, k: f64, c: f64) -> Result<System> {
    let mut sys = crate::scene::load(name)?.build()?;
    sys.set_spring_parameters(Some(k), Some(c))?;
    Ok(sys)
}

/// Measures the stiffness of `sys` under `stepper` at the loads `forces`.
pub(crate) fn measure(sys: &System, stepper: &mut dyn Stepper, dt: f64, forces: &[f64]) -> Result<StiffnessStats> {
    let settings = StiffnessSettings { forces: forces.to_vec(), ..StiffnessSettings::default() };
    stiffness::measure(sys, stepper, dt, &settings)
}

/// The analytic fixed point of the averaged single spring: `k / (1 − cΔt/2 − kΔt²/2)` (m = 1).
#[must_use]
pub fn averaged_fixed_point_stiffness(k: f64, c: f64, dt: f64) -> f64 {
    k / (1.0 - c * dt / 2.0 - k * dt * dt / 2.0)
}

/// Runs `parts` with `cfg` and writes the report and its files into `out`.
///
/// The files are written all together or not at all: every part writes into a staging folder
/// inside `out` (`.regcloth-reproduce-XXXX`), whose files are staged into `out` and committed
/// together once the report is written ([`crate::io::Staging`]); a run that fails leaves `out`
/// as it was (and removes it if it created it and it is empty).
pub fn run(cfg: &ReproduceConfig, parts: &[Part], out: &Path, progress: &mut ProgressFn<'_>) -> Result<Summary> {
    cfg.check()?;
    let created = !out.exists();
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let result = run_staged(cfg, parts, out, progress);
    if result.is_err() && created {
        // Only if still empty: never what another program put there meanwhile.
        let _ = std::fs::remove_dir(out);
    }
    result
}

/// [`run`] into a staging folder inside `out`, then every file moved into `out`.
fn run_staged(cfg: &ReproduceConfig, parts: &[Part], out: &Path, progress: &mut ProgressFn<'_>) -> Result<Summary> {
    let stage =
        tempfile::Builder::new().prefix(".regcloth-reproduce-").tempdir_in(out).map_err(|e| Error::io(out, e))?;
    let start = Instant::now();
    let mut ctx = Ctx { cfg, out: stage.path(), progress };
    let sections = run_parts(&mut ctx, parts)?;
    let seconds = start.elapsed().as_secs_f64();
    let mut summary = write_report(cfg, parts, stage.path(), seconds, &sections)?;
    // Into `out` all together, with the rollback of [`crate::io::Staging`] should a rename fail.
    let mut written: Vec<PathBuf> = std::fs::read_dir(stage.path())
        .map_err(|e| Error::io(stage.path(), e))?
        .map(|entry| entry.map(|e| e.path()).map_err(|e| Error::io(stage.path(), e)))
        .collect::<Result<_>>()?;
    written.sort();
    let mut staging = crate::io::Staging::empty();
    for from in &written {
        let to = out.join(from.file_name().expect("a folder entry has a name"));
        staging.stage_file(&to, |w| std::io::copy(&mut std::fs::File::open(from)?, w).map(|_| ()))?;
    }
    staging.commit()?;
    for f in &mut summary.files {
        *f = out.join(f.file_name().expect("a written file has a name"));
    }
    Ok(summary)
}

/// Runs the selected parts in report order, each computing its results and then writing its
/// files: the finished sections with their wall-clock times, s.
fn run_parts(ctx: &mut Ctx<'_, '_>, parts: &[Part]) -> Result<Vec<(Section, f64)>> {
    fn timed(f: impl FnOnce() -> Result<Section>) -> Result<(Section, f64)> {
        let t = Instant::now();
        let s = f()?;
        Ok((s, t.elapsed().as_secs_f64()))
    }
    let want = |p: Part| parts.contains(&p);
    let mut sections = Vec::new();
    if want(Part::Table1) {
        sections.push(timed(|| table1::compute(ctx).and_then(|r| table1::write(ctx, &r)))?);
    }
    if want(Part::Table2) || want(Part::Figure2) {
        sections.push(timed(|| table2::compute(ctx).and_then(|r| table2::write(ctx, &r)))?);
    }
    if want(Part::Table3) {
        sections.push(timed(|| table3::compute(ctx).and_then(|r| table3::write(ctx, &r)))?);
    }
    if want(Part::Figure3) {
        sections.push(timed(|| figure3::compute(ctx).and_then(|r| figure3::write(ctx, &r)))?);
    }
    if want(Part::Stability) {
        sections.push(timed(|| stability::compute(ctx).and_then(|r| stability::write(ctx, &r)))?);
    }
    if want(Part::Implicit) {
        sections.push(timed(|| implicit::compute(ctx).and_then(|r| implicit::write(ctx, &r)))?);
    }
    Ok(sections)
}

/// Writes `report.md` and `report.html` from the finished sections; returns the run's summary.
fn write_report(
    cfg: &ReproduceConfig,
    parts: &[Part],
    out: &Path,
    seconds: f64,
    sections: &[(Section, f64)],
) -> Result<Summary> {
    let mut blocks = intro(cfg, parts, seconds, sections);
    let mut files = Vec::new();
    for (s, _) in sections {
        blocks.extend(s.blocks.iter().cloned());
        files.extend(s.files.iter().map(|f| out.join(f)));
    }
    blocks.push(Block::Heading("Settings".into()));
    blocks.push(Block::Para(
        "Every value the paper does not state, as used in this run (`regcloth reproduce --dump-config` prints \
         the defaults; `--config FILE` overrides any of them). Units: N/m for stiffness, N·s/m for damping, s for \
         time steps, N for loads; masses are 1 kg and rest lengths 1 m (the built-in paper scenes)."
            .into(),
    ));
    blocks.push(Block::Code(cfg.to_toml()));
    let title = "regcloth: reproduction of “An analysis of a regression model to simulate cloth”";
    let md_path = out.join("report.md");
    crate::io::write_bytes_atomic(&md_path, report::markdown(title, &blocks).as_bytes())?;
    let html_path = out.join("report.html");
    crate::io::write_bytes_atomic(&html_path, report::html(title, &blocks, out)?.as_bytes())?;
    files.push(md_path);
    files.push(html_path);
    Ok(Summary { seconds, sections: sections.iter().map(|(s, t)| (s.title.clone(), *t)).collect(), files })
}

fn intro(cfg: &ReproduceConfig, parts: &[Part], seconds: f64, sections: &[(Section, f64)]) -> Vec<Block> {
    let threads = match rayon::current_num_threads() {
        1 => "1 thread".to_owned(),
        n => format!("{n} threads"),
    };
    let mut b = vec![Block::Para(format!(
        "Generated by `regcloth reproduce` (regcloth {}). Parts: {}. Total run time **{seconds:.1} s** \
         (wall clock, this machine, {threads}).",
        env!("CARGO_PKG_VERSION"),
        parts.iter().map(|p| p.name()).collect::<Vec<_>>().join(", "),
    ))];
    b.push(report::table(
        &["section", "time (s)"],
        sections.iter().map(|(s, t)| vec![s.title.clone(), format!("{t:.2}")]).collect(),
    ));
    b.push(Block::Para(format!(
        "Pipeline of every learnt number: 1D training data from the `spring1d` reference (semi-implicit Euler, \
         m = 1, L = 1, Δt = {} s, c = {} N·s/m, {} trajectories of {} steps), an OLS fit with intercept, then the \
         learnt spring assembled either the paper's way (**averaged**: predictions averaged over the springs of a \
         particle, after an external semi-implicit step) or ours (**superposed**: spring terms summed like forces, \
         free flight applied once). Stiffness is measured by loading the structure and solving for the stepper's \
         own steady state (Newton on the one-step map, then a verification run of 200 steps).",
        cfg.dt,
        cfg.damping,
        cfg.train_stretches.len(),
        cfg.train_steps
    )));
    b
}
