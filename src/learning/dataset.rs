//! Training data: samples `(e, v, Δe, Δv)` generated from the `spring1d` reference scene.
//!
//! [`GenerateSettings`] describes a training campaign (one data set per stiffness);
//! [`GenerateSettings::check`] validates it and [`generate`] runs it. Each trajectory starts
//! the particle at rest with an initial stretch `d` (positive extends, negative compresses) and
//! is integrated by the library's own reference path: the built-in
//! [`spring1d`](crate::scene::builtin::spring1d) scene built into a [`System`] and stepped with
//! [`SemiImplicitEuler`]. Every step gives one sample: the input `(e(t), v(t))` and the target
//! `(e(t+Δt) − e(t), v(t+Δt) − v(t))`, with `e = |x₁ − x₀| − L` and `v = (v₁ − v₀)·u` read
//! from the spring's geometry. Optional Gaussian noise of standard deviation `noise` is added
//! to both targets, drawn from ChaCha8 seeded with `seed` (the same stream for every stiffness,
//! so any one data set is reproduced from its own settings).
//!
//! The samples are stored trajectory after trajectory, in the order of `stretches`.
//!
//! # Files
//!
//! * CSV: header `e,v,de,dv`, one sample a line, floats written with Rust's shortest
//!   round-trip formatting, so reading gives back the same bits.
//! * NumPy `.npy` (v1.0, `<f8`, shape `(N, 4)`, C order): `numpy.load("data.npy")`.
//! * A JSON sidecar `FILE.json` beside the data file (e.g. `data.csv.json`), holding the
//!   [`TrainingInfo`] that produced it. [`Dataset::load`] needs it: the fit reads Δt and m
//!   from it.
//!
//! A data file and its sidecar are written together or not at all ([`Dataset::save`],
//! [`save_all`] for several data sets); the files are staged, then renamed into place.
//!
//! # Limits
//!
//! A campaign holds at most [`MAX_SAMPLES`] samples in all (steps × stretches ×
//! stiffnesses), and the sum of squares of each column of a data set must stay at most
//! [`MAX_COLUMN_SUM_SQUARES`] so that the least-squares fit cannot overflow
//! ([`check_samples`]).

use super::npy;
use crate::error::readable_f64 as num;
use crate::error::{check_non_negative, check_positive, Error, Result};
use crate::io::staging::Staging;
use crate::scene::builtin;
use crate::stepper::{SemiImplicitEuler, Stepper};
use crate::System;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The settings that produced one data set (one stiffness). Stored in the data set's JSON
/// sidecar and in the `"training"` section of a model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingInfo {
    /// Spring stiffness k, N/m.
    pub stiffness: f64,
    /// Spring damping c, N·s/m.
    pub damping: f64,
    /// Time step Δt, s.
    pub dt: f64,
    /// Particle mass m, kg.
    pub mass: f64,
    /// Spring rest length L, m.
    pub rest_length: f64,
    /// Initial stretches d of the trajectories, m.
    pub stretches: Vec<f64>,
    /// Steps (samples) per trajectory. `steps × stretches` is at most [`MAX_SAMPLES`].
    pub steps: usize,
    /// Standard deviation of the Gaussian noise on the targets (m for Δe, m/s for Δv).
    pub noise: f64,
    /// Seed of the noise generator.
    pub seed: u64,
}

/// A training campaign: one data set per stiffness. `Default` is the paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GenerateSettings {
    /// Stiffnesses k, N/m, one data set each. Default the paper's `[100, 250, 500, 750, 1000]`.
    pub stiffness: Vec<f64>,
    /// Spring damping c, N·s/m. Default [`builtin::PAPER_DAMPING`] (1), the paper scenes'.
    pub damping: f64,
    /// Time step Δt, s. Default [`builtin::PAPER_DT`] (0.01).
    pub dt: f64,
    /// Particle mass m, kg. Default 1 (the paper's).
    pub mass: f64,
    /// Spring rest length L, m. Default 1.
    pub rest_length: f64,
    /// Initial stretches d, m: one trajectory each, compression (< 0) and extension (> 0).
    /// Default `[-0.5, -0.3, -0.1, 0.1, 0.3, 0.5]`.
    pub stretches: Vec<f64>,
    /// Steps (samples) per trajectory. Default 500 (5 s at the default Δt). The campaign
    /// holds at most [`MAX_SAMPLES`] (10⁸) samples in all: `steps × stretches × stiffness`
    /// (the samples of all data sets are held in memory, 32 bytes each).
    pub steps: usize,
    /// Standard deviation of the Gaussian noise added to both targets. Default 0.
    pub noise: f64,
    /// Seed of the noise generator. Default 0.
    pub seed: u64,
}

impl Default for GenerateSettings {
    fn default() -> Self {
        GenerateSettings {
            stiffness: vec![100.0, 250.0, 500.0, 750.0, 1000.0],
            damping: builtin::PAPER_DAMPING,
            dt: builtin::PAPER_DT,
            mass: 1.0,
            rest_length: 1.0,
            stretches: vec![-0.5, -0.3, -0.1, 0.1, 0.3, 0.5],
            steps: 500,
            noise: 0.0,
            seed: 0,
        }
    }
}

impl GenerateSettings {
    /// Settings with the paper's defaults and a single stiffness `k`.
    #[must_use]
    pub fn for_stiffness(k: f64) -> Self {
        GenerateSettings { stiffness: vec![k], ..Default::default() }
    }

    /// Checks every field; names the first bad one. Among others, the campaign must hold at
    /// most [`MAX_SAMPLES`] samples in all (`steps × stretches × stiffness`, computed without
    /// overflow).
    pub fn check(&self) -> Result<()> {
        if self.stiffness.is_empty() {
            return Err(Error::invalid("stiffness", "[]", "list at least one stiffness"));
        }
        for (n, &k) in self.stiffness.iter().enumerate() {
            check_positive(&format!("stiffness[{n}]"), k)?;
            if self.stiffness[..n].contains(&k) {
                return Err(Error::invalid(format!("stiffness[{n}]"), k, "is listed twice"));
            }
        }
        check_sample_count(self.steps, self.stretches.len(), self.stiffness.len())?;
        self.info(self.stiffness[0]).check()
    }

    /// The [`TrainingInfo`] of the data set of stiffness `k`.
    #[must_use]
    pub fn info(&self, k: f64) -> TrainingInfo {
        TrainingInfo {
            stiffness: k,
            damping: self.damping,
            dt: self.dt,
            mass: self.mass,
            rest_length: self.rest_length,
            stretches: self.stretches.clone(),
            steps: self.steps,
            noise: self.noise,
            seed: self.seed,
        }
    }
}

/// Most samples one campaign ([`generate`]) may hold in all: steps × stretches × stiffnesses.
///
/// 10⁸ samples are 3.2 GB in memory (and about 7 GB of CSV): far more than a linear fit of
/// six coefficients needs (the paper's campaign is 15 000), small enough that a mistyped
/// `--steps` is refused up front instead of exhausting the memory.
pub const MAX_SAMPLES: usize = 100_000_000;

/// Largest sum of squares of one column (`e`, `v`, `de` or `dv`) that a data set may have.
///
/// The least-squares fit forms column norms (Householder QR squares the entries and sums
/// them, and a reflection multiplies that by up to 4): with every column's sum of squares at
/// most 10³⁰⁰ these stay well inside `f64` (at most 1.8·10³⁰⁸), so the factorisation cannot
/// overflow. In one sample this allows values up to 10¹⁵⁰.
pub const MAX_COLUMN_SUM_SQUARES: f64 = 1e300;

/// Checks that `steps × stretches × stiffnesses` is at most [`MAX_SAMPLES`] (without
/// overflow); the error names `steps` and its value.
fn check_sample_count(steps: usize, stretches: usize, stiffnesses: usize) -> Result<()> {
    let total = steps.checked_mul(stretches).and_then(|n| n.checked_mul(stiffnesses));
    if total.is_some_and(|n| n <= MAX_SAMPLES) {
        return Ok(());
    }
    let plural = |n: usize, one: &str, many: &str| format!("{n} {}", if n == 1 { one } else { many });
    let mut count = format!("{} x {}", plural(steps, "step", "steps"), plural(stretches, "stretch", "stretches"));
    if stiffnesses != 1 {
        count = format!("{count} x {stiffnesses} stiffnesses");
    }
    let count = match total {
        Some(n) => format!("{count} = {n} samples"),
        None => format!("{count} is more than {} samples", usize::MAX),
    };
    Err(Error::invalid(
        "steps",
        steps,
        format!(
            "{count}; the limit is {MAX_SAMPLES} (10^8) samples in all: lower steps, or list fewer stretches or \
             stiffnesses"
        ),
    ))
}

impl TrainingInfo {
    /// Checks every field; names the first bad one. `steps × stretches` must be at most
    /// [`MAX_SAMPLES`].
    pub fn check(&self) -> Result<()> {
        check_positive("stiffness", self.stiffness)?;
        check_non_negative("damping", self.damping)?;
        check_positive("dt", self.dt)?;
        check_positive("mass", self.mass)?;
        check_positive("rest_length", self.rest_length)?;
        if self.stretches.is_empty() {
            return Err(Error::invalid("stretches", "[]", "list at least one initial stretch"));
        }
        for (n, &d) in self.stretches.iter().enumerate() {
            if !(d.is_finite() && d > -self.rest_length) {
                return Err(Error::invalid(
                    format!("stretches[{n}]"),
                    num(d),
                    format!("must be finite and greater than -rest_length = {}", -self.rest_length),
                ));
            }
        }
        if self.steps == 0 {
            return Err(Error::invalid("steps", 0, "must be at least 1"));
        }
        check_sample_count(self.steps, self.stretches.len(), 1)?;
        check_non_negative("noise", self.noise)?;
        Ok(())
    }

    /// The training frame of a model fitted to this data.
    #[must_use]
    pub fn frame(&self) -> super::TrainingFrame {
        super::TrainingFrame { dt: self.dt, mass: self.mass, rest_length: self.rest_length }
    }
}

/// A training set: its settings and its samples `[e, v, Δe, Δv]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// The settings that produced the samples.
    pub info: TrainingInfo,
    /// Samples `[e, v, Δe, Δv]`: elongation m, velocity m/s, and their changes over one step.
    pub samples: Vec<[f64; 4]>,
}

/// Column names, in file order.
pub const COLUMNS: [&str; 4] = ["e", "v", "de", "dv"];

/// The CSV header line.
pub const CSV_HEADER: &str = "e,v,de,dv";

/// Generates one data set per stiffness of `settings` (after checking them).
pub fn generate(settings: &GenerateSettings) -> Result<Vec<Dataset>> {
    settings.check()?;
    settings.stiffness.iter().map(|&k| generate_one(&settings.info(k))).collect()
}

/// Generates the data set described by `info` (after checking it).
///
/// Fails if a trajectory leaves the domain where the 1D spring is linear (the particle reaches
/// the anchor, e ≤ −L), becomes non-finite, or gives samples too large for the fit (see
/// [`check_samples`]). The error blames the stiffness (`stiffness`) where the semi-implicit
/// Euler step is unstable for this `k Δt² / m` (its step map grows), and the initial stretch
/// (`stretches[i]`, with its value) otherwise: a stretch so large that the arithmetic
/// overflows, or one whose oscillation swings the particle past the anchor.
pub fn generate_one(info: &TrainingInfo) -> Result<Dataset> {
    info.check()?;
    let dt = info.dt;
    // at most MAX_SAMPLES (checked above), so the product does not overflow
    let count = info.stretches.len() * info.steps;
    let mut samples = Vec::new();
    samples.try_reserve_exact(count).map_err(|_| {
        Error::invalid(
            "steps",
            info.steps,
            format!(
                "cannot allocate memory for {count} samples ({} bytes); lower steps or list fewer stretches",
                count * std::mem::size_of::<[f64; 4]>()
            ),
        )
    })?;
    let unstable = step_map_grows(info);
    let mut stepper = SemiImplicitEuler::default();
    for (n, &d) in info.stretches.iter().enumerate() {
        let mut spec = builtin::spring1d();
        spec.dt = dt;
        let s = spec.spring1d.as_mut().expect("the spring1d scene has a [spring1d] section");
        s.mass = info.mass;
        s.stiffness = info.stiffness;
        s.damping = info.damping;
        s.rest_length = info.rest_length;
        s.stretch = d;
        let mut system = spec.build()?;
        stepper.prepare(&system, dt)?;
        let (mut e, mut v, _) = spring_state(&system);
        for step in 0..info.steps {
            stepper.step(&mut system, dt);
            let (e1, v1, on_side) = spring_state(&system);
            let finite = e1.is_finite() && v1.is_finite();
            if !(finite && on_side) {
                let step = step + 1;
                let k_dt2_m = info.stiffness * dt * dt / info.mass;
                return Err(if unstable {
                    Error::invalid(
                        "stiffness",
                        num(info.stiffness),
                        format!(
                            "the trajectory of stretches[{n}] = {} passed the anchor (left the linear domain) at \
                             step {step} (e = {e1:e}, v = {v1:e}): semi-implicit Euler is unstable for \
                             k dt²/m = {k_dt2_m:e}; lower dt or k",
                            num(d)
                        ),
                    )
                } else if !finite {
                    Error::invalid(
                        format!("stretches[{n}]"),
                        num(d),
                        format!(
                            "the trajectory became non-finite at step {step} (e = {e1:e}, v = {v1:e}): the stretch \
                             is too large for floating-point arithmetic with k = {} N/m; use a smaller stretch",
                            num(info.stiffness)
                        ),
                    )
                } else {
                    Error::invalid(
                        format!("stretches[{n}]"),
                        num(d),
                        format!(
                            "the trajectory passed the anchor (left the linear domain) at step {step} \
                             (e = {e1:e}, v = {v1:e}): the oscillation from this stretch swings the particle past \
                             the anchor (without damping, a stretch d swings to about -d, and e must stay above \
                             -rest_length = {}); use a smaller stretch or more damping",
                            -info.rest_length
                        ),
                    )
                });
            }
            samples.push([e, v, e1 - e, v1 - v]);
            (e, v) = (e1, v1);
        }
    }
    if info.noise > 0.0 {
        let normal = Normal::new(0.0, info.noise).map_err(|e| Error::invalid("noise", info.noise, e.to_string()))?;
        let mut rng = ChaCha8Rng::seed_from_u64(info.seed);
        for s in &mut samples {
            s[2] += normal.sample(&mut rng);
            s[3] += normal.sample(&mut rng);
        }
    }
    if let Err(bad) = column_sums(&samples) {
        let n = bad.row / info.steps;
        return Err(Error::invalid(
            format!("stretches[{n}]"),
            num(info.stretches[n]),
            format!("its trajectory gives samples too large to fit: {}", bad.describe(samples.len())),
        ));
    }
    Ok(Dataset { info: info.clone(), samples })
}

/// Whether the semi-implicit Euler step map of `info`'s spring grows (spectral radius above
/// 1): the unstable case, where no stretch is small enough.
///
/// On `(e, v)` one step is `M = [[1 − a, Δt(1 − b)], [−a/Δt, 1 − b]]` with `a = kΔt²/m` and
/// `b = cΔt/m`: trace `2 − a − b`, determinant `1 − b`.
fn step_map_grows(info: &TrainingInfo) -> bool {
    let a = info.stiffness * info.dt * info.dt / info.mass;
    let b = info.damping * info.dt / info.mass;
    let (half_trace, det) = ((2.0 - a - b) / 2.0, 1.0 - b);
    let disc = half_trace * half_trace - det;
    let radius = if disc < 0.0 { det.abs().sqrt() } else { half_trace.abs() + disc.sqrt() };
    radius.is_nan() || radius > 1.0 + 1e-12
}

/// Elongation `|x₁ − x₀| − L` and elongation rate `(v₁ − v₀)·u` of the system's spring 0,
/// and whether the particle is still on its starting side (+x) of the anchor, where `e` is
/// linear in its position.
fn spring_state(system: &System) -> (f64, f64, bool) {
    let (i, j) = (system.springs.i[0] as usize, system.springs.j[0] as usize);
    let ps = &system.particles;
    let d = ps.position[i] - ps.position[j];
    let len = d.length();
    let u = d / len;
    (len - system.springs.rest_length[0], (ps.velocity[i] - ps.velocity[j]).dot(u), d.x > 0.0)
}

/// The data file format, chosen by the file extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataFormat {
    /// `.csv`
    Csv,
    /// `.npy`
    Npy,
}

impl DataFormat {
    /// The format of `path` from its extension (`.csv` or `.npy`, any case).
    pub fn from_path(path: &Path) -> Result<Self> {
        match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
            Some("csv") => Ok(DataFormat::Csv),
            Some("npy") => Ok(DataFormat::Npy),
            _ => Err(Error::invalid(
                "data file",
                path.display(),
                "the extension must be .csv or .npy (it chooses the format)",
            )),
        }
    }
}

/// Path of the JSON settings sidecar of a data file: the file name with `.json` appended.
#[must_use]
pub fn sidecar_path(data: &Path) -> PathBuf {
    let mut s = data.as_os_str().to_owned();
    s.push(".json");
    PathBuf::from(s)
}

/// The JSON sidecar of a data file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Sidecar {
    format: String,
    version: u32,
    columns: Vec<String>,
    samples: usize,
    training: TrainingInfo,
}

const SIDECAR_FORMAT: &str = "regcloth-dataset";

/// A column whose sum of squares is above [`MAX_COLUMN_SUM_SQUARES`], and its largest value.
struct OutOfRange {
    /// Row of the column's largest absolute value.
    row: usize,
    /// Column index into [`COLUMNS`].
    column: usize,
    value: f64,
    sum_squares: f64,
}

impl OutOfRange {
    /// `"sample 3 (counting from 0), column v: v = 1e308 is out of range: ..."`.
    fn describe(&self, samples: usize) -> String {
        let (r, name) = (self.row, COLUMNS[self.column]);
        format!(
            "sample {r} (counting from 0), column {name}: {name} = {} is out of range: the sum of squares of column \
             {name} over the {samples} samples is {}, above the limit {MAX_COLUMN_SUM_SQUARES:e}, and would overflow \
             the least-squares fit; rescale the data (other units)",
            num(self.value),
            num(self.sum_squares)
        )
    }
}

/// Checks that every column's sum of squares is at most [`MAX_COLUMN_SUM_SQUARES`] (the
/// samples being finite).
fn column_sums(samples: &[[f64; 4]]) -> std::result::Result<(), OutOfRange> {
    let mut sums = [0.0_f64; 4];
    for s in samples {
        for (sum, x) in sums.iter_mut().zip(s) {
            *sum += x * x;
        }
    }
    for (column, &sum_squares) in sums.iter().enumerate() {
        if sum_squares.is_nan() || sum_squares > MAX_COLUMN_SUM_SQUARES {
            let (row, value) = samples
                .iter()
                .map(|s| s[column])
                .enumerate()
                .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
                .expect("a sum above the limit has samples");
            return Err(OutOfRange { row, column, value, sum_squares });
        }
    }
    Ok(())
}

/// Checks samples for the fit: at least one, all finite, and every column's sum of squares at
/// most [`MAX_COLUMN_SUM_SQUARES`] (so that neither the design `[1, e, v]` nor the targets
/// can overflow the factorisation). The message names the sample (counting from 0), the
/// column and the value.
pub fn check_samples(samples: &[[f64; 4]]) -> std::result::Result<(), String> {
    if samples.is_empty() {
        return Err("no samples".into());
    }
    for (r, s) in samples.iter().enumerate() {
        for (c, x) in s.iter().enumerate() {
            if !x.is_finite() {
                return Err(format!("sample {r} (counting from 0), column {}: {x} is not finite", COLUMNS[c]));
            }
        }
    }
    column_sums(samples).map_err(|bad| bad.describe(samples.len()))
}

/// `err` in the context of the file `origin`, once: `origin: message` (e.g.
/// `data.csv.json: invalid training.dt = -1: ...`, not `...: invalid dataset: ...`).
fn in_file(origin: &Path, err: Error) -> Error {
    let origin = origin.display();
    match err {
        Error::InvalidParameter { field, value, reason } => {
            Error::Dataset(format!("{origin}: invalid {field} = {value}: {reason}"))
        }
        Error::Dataset(m) => Error::Dataset(format!("{origin}: {m}")),
        e => e,
    }
}

/// Renames the field of an [`Error::InvalidParameter`] from a [`TrainingInfo`] check to
/// `training.FIELD`, its path in a sidecar or model file.
pub(crate) fn training_field(err: Error) -> Error {
    match err {
        Error::InvalidParameter { field, value, reason } => {
            Error::InvalidParameter { field: format!("training.{field}"), value, reason }
        }
        e => e,
    }
}

/// Writes several data sets, each with its sidecar, all or nothing: `path` of each data file
/// (CSV or NPY by extension). Every target is checked before anything is written, every file
/// is staged in a temporary file beside its target, and only then are they all renamed into
/// place; if any step fails, no target is created or changed (see the private `io::staging` module
/// for why this order is the robust one).
pub fn save_all(sets: &[(&Dataset, &Path)]) -> Result<()> {
    let mut targets = Vec::with_capacity(2 * sets.len());
    for (_, path) in sets {
        DataFormat::from_path(path)?;
        targets.push(path.to_path_buf());
        targets.push(sidecar_path(path));
    }
    let mut staging = Staging::new(targets)?;
    for (ds, path) in sets {
        ds.stage(path, &mut staging)?;
    }
    staging.commit()
}

/// Checks, without writing anything, that `save_all` could create or replace the files of
/// data sets at `paths` (each a regular file or absent, none twice, a `.csv` or `.npy`
/// extension): a command checks its outputs this way before a long computation.
pub fn check_targets(paths: &[&Path]) -> Result<()> {
    let mut targets = Vec::with_capacity(2 * paths.len());
    for path in paths {
        DataFormat::from_path(path)?;
        targets.push(path.to_path_buf());
        targets.push(sidecar_path(path));
    }
    Staging::new(targets).map(drop)
}

impl Dataset {
    /// Checks the samples: at least one, all finite, none too large for the fit
    /// ([`check_samples`]).
    pub fn check(&self) -> Result<()> {
        check_samples(&self.samples).map_err(Error::Dataset)
    }

    /// Number of samples.
    #[must_use]
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// True when there are no samples.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Writes the samples to `path` (CSV or NPY by extension) and the settings to its sidecar,
    /// both or neither ([`save_all`] of one data set).
    pub fn save(&self, path: &Path) -> Result<()> {
        save_all(&[(self, path)])
    }

    /// Stages the data file `path` and then its sidecar, the next two targets of `staging`.
    fn stage(&self, path: &Path, staging: &mut Staging) -> Result<()> {
        match DataFormat::from_path(path)? {
            DataFormat::Csv => staging.stage(|w| write_csv_to(w, &self.samples))?,
            DataFormat::Npy => staging.stage(|w| npy::write_to(w, &self.samples))?,
        }
        let sidecar = Sidecar {
            format: SIDECAR_FORMAT.into(),
            version: 1,
            columns: COLUMNS.iter().map(|s| s.to_string()).collect(),
            samples: self.samples.len(),
            training: self.info.clone(),
        };
        let json = serde_json::to_string_pretty(&sidecar).expect("a sidecar always serialises");
        staging.stage(|w| w.write_all(format!("{json}\n").as_bytes()))
    }

    /// Reads a data file (CSV or NPY by extension) and its JSON sidecar, and checks them.
    pub fn load(path: &Path) -> Result<Self> {
        let samples = read_samples(path)?;
        let side = sidecar_path(path);
        if !side.exists() {
            return Err(Error::Dataset(format!(
                "{}: no settings sidecar {} (written by `regcloth generate`; it gives dt, mass, ...)",
                path.display(),
                side.display()
            )));
        }
        let text = crate::io::read_to_string(&side)?;
        let sc: Sidecar =
            serde_json::from_str(&text).map_err(|e| Error::Dataset(format!("{}: {e}", side.display())))?;
        if sc.format != SIDECAR_FORMAT {
            return Err(Error::Dataset(format!(
                "{}: unknown format {:?} (expected {SIDECAR_FORMAT:?})",
                side.display(),
                sc.format
            )));
        }
        if sc.version != 1 {
            return Err(Error::Dataset(format!("{}: unsupported version {} (expected 1)", side.display(), sc.version)));
        }
        if sc.columns != COLUMNS {
            return Err(Error::Dataset(format!("{}: columns {:?}, expected {COLUMNS:?}", side.display(), sc.columns)));
        }
        if sc.samples != samples.len() {
            return Err(Error::Dataset(format!(
                "{}: has {} samples but its sidecar says {}",
                path.display(),
                samples.len(),
                sc.samples
            )));
        }
        sc.training.check().map_err(|e| in_file(&side, training_field(e)))?;
        let ds = Dataset { info: sc.training, samples };
        ds.check().map_err(|e| in_file(path, e))?;
        Ok(ds)
    }
}

/// Reads the samples of a CSV or NPY file (by extension), without the sidecar.
pub fn read_samples(path: &Path) -> Result<Vec<[f64; 4]>> {
    match DataFormat::from_path(path)? {
        DataFormat::Csv => {
            parse_csv(&crate::io::read_to_string(path)?).map_err(|e| Error::Dataset(format!("{}: {e}", path.display())))
        }
        DataFormat::Npy => {
            let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
            npy::parse(&bytes).map_err(|e| Error::Dataset(format!("{}: {e}", path.display())))
        }
    }
}

/// Writes samples as CSV (header `e,v,de,dv`), atomically.
pub fn write_csv(path: &Path, samples: &[[f64; 4]]) -> Result<()> {
    crate::io::write_atomic(path, |w| write_csv_to(w, samples))
}

/// Writes samples as CSV text to `w`.
fn write_csv_to(w: &mut dyn std::io::Write, samples: &[[f64; 4]]) -> std::io::Result<()> {
    writeln!(w, "{CSV_HEADER}")?;
    for [e, v, de, dv] in samples {
        writeln!(w, "{e:?},{v:?},{de:?},{dv:?}")?;
    }
    Ok(())
}

/// Parses CSV text with the header `e,v,de,dv`. Errors name the line and column.
pub fn parse_csv(text: &str) -> std::result::Result<Vec<[f64; 4]>, String> {
    let mut lines = text.lines().enumerate();
    let header = loop {
        match lines.next() {
            None => return Err("empty file: expected the header `e,v,de,dv`".into()),
            Some((_, l)) if l.trim().is_empty() => continue,
            Some((n, l)) => break (n, l),
        }
    };
    let names: Vec<&str> = header.1.trim().trim_start_matches('\u{feff}').split(',').map(str::trim).collect();
    if names != COLUMNS {
        return Err(format!("line {}: header is {:?}, expected `{CSV_HEADER}`", header.0 + 1, header.1.trim()));
    }
    let mut out = Vec::new();
    for (n, line) in lines {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != 4 {
            return Err(format!("line {}: {} fields, expected 4 ({CSV_HEADER})", n + 1, fields.len()));
        }
        let mut row = [0.0; 4];
        for (c, f) in fields.iter().enumerate() {
            let f = f.trim();
            row[c] = f.parse().map_err(|_| format!("line {}, column {}: {f:?} is not a number", n + 1, COLUMNS[c]))?;
        }
        out.push(row);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_parser_reports_line_and_column() {
        let err = parse_csv("e,v,de,dv\n1,2,3,4\n1,2,x,4\n").unwrap_err();
        assert!(err.contains("line 3") && err.contains("column de"), "{err}");
        let err = parse_csv("e,v,de\n").unwrap_err();
        assert!(err.contains("header"), "{err}");
        assert!(parse_csv("").unwrap_err().contains("empty"));
        assert_eq!(parse_csv("e,v,de,dv\r\n1,2,3,4\r\n").unwrap(), vec![[1.0, 2.0, 3.0, 4.0]]);
    }

    #[test]
    fn samples_follow_semi_implicit_euler() {
        let mut info = GenerateSettings::for_stiffness(300.0).info(300.0);
        info.stretches = vec![0.2];
        info.steps = 50;
        let ds = generate_one(&info).unwrap();
        assert_eq!(ds.len(), 50);
        assert_eq!(ds.samples[0][0], 0.2_f64 + 1.0 - 1.0);
        assert_eq!(ds.samples[0][1], 0.0);
        for w in ds.samples.windows(2) {
            let [e, v, de, dv] = w[0];
            // consecutive samples chain: the next input is this input plus its target
            assert!((w[1][0] - (e + de)).abs() < 1e-15);
            assert!((w[1][1] - (v + dv)).abs() < 1e-15);
            let v1 = v + info.dt * (-info.stiffness * e - info.damping * v) / info.mass;
            assert!((dv - (v1 - v)).abs() < 1e-12);
            assert!((de - info.dt * v1).abs() < 1e-12);
        }
    }
}
