//! Ordinary least squares with intercept for the 2 → 2 map `(e, v) ↦ (Δe, Δv)`.
//!
//! Both outputs share the design matrix `A = [1, e, v]` (N × 3), so one factorisation serves
//! both right-hand sides. The steps of [`OlsSettings::fit`](super::Fit::fit):
//!
//! 1. checks: at least 3 samples, all finite, and no column whose sum of squares exceeds
//!    [`MAX_COLUMN_SUM_SQUARES`](super::dataset::MAX_COLUMN_SUM_SQUARES) (such data would overflow the factorisation: they are refused
//!    before it, naming the sample, column and value); a constant column (every sample with
//!    the same `e` or `v`, e.g. a trajectory that starts at rest and never moves) is rejected;
//! 2. column scaling (default on): `e` and `v` are centred and divided by their standard
//!    deviation, so that the scaled design has orthogonal intercept and unit-variance columns
//!    and its condition number depends only on the correlation of `e` and `v`;
//! 3. rank check: if `σ_min / σ_max` of the (scaled) design is below `rcond` the data are
//!    rejected as rank-deficient ([`Error::Fit`]), not fitted;
//! 4. solve `min ‖A β − y‖₂` by Householder QR (`R β = Qᵀ y`) or by SVD (`β = V Σ⁻¹ Uᵀ y`),
//!    never by the normal equations (which square the condition number);
//! 5. unscale: `β_j = β̃_j / s_j`, `β₀ = β̃₀ − Σ_j β_j x̄_j`.
//!
//! A non-finite value out of a factorisation, the solve, the coefficients or the metrics is an
//! [`Error::Fit`], never a panic and never a model.
//!
//! Metrics per output (scikit-learn's definitions): `R² = 1 − SS_res / SS_tot` (1 for a perfect
//! fit of a constant target, 0 for an imperfect one), the RMS residual `√(SS_res / N)` and the
//! largest absolute residual. The condition number `σ_max / σ_min` is reported for the raw
//! design `[1, e, v]` and for the scaled one that is actually factorised.

use super::dataset::{check_samples, training_field, Dataset, TrainingInfo};
use super::{Fit, LinearSpring, SpringModel, TrainingFrame};
use crate::error::{Error, Result};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// The least-squares solver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Solver {
    /// Householder QR (default).
    #[default]
    Qr,
    /// Singular value decomposition.
    Svd,
}

impl Solver {
    /// The name used on the command line and in model files.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Solver::Qr => "qr",
            Solver::Svd => "svd",
        }
    }
}

impl std::str::FromStr for Solver {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "qr" => Ok(Solver::Qr),
            "svd" => Ok(Solver::Svd),
            _ => Err(Error::invalid("solver", s, "expected qr or svd")),
        }
    }
}

/// Settings of the OLS fit (the unfitted estimator). Fit it with [`Fit::fit`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OlsSettings {
    /// Least-squares solver. Default [`Solver::Qr`].
    pub solver: Solver,
    /// Centre and scale the columns `e`, `v` before factorising. Default true.
    pub scale_columns: bool,
    /// Reciprocal condition threshold: data whose design has `σ_min / σ_max < rcond` are
    /// rejected as rank-deficient. Default 1e-10.
    pub rcond: f64,
}

impl Default for OlsSettings {
    fn default() -> Self {
        OlsSettings { solver: Solver::Qr, scale_columns: true, rcond: 1e-10 }
    }
}

/// Fit quality of one output.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputMetrics {
    /// Coefficient of determination R².
    pub r2: f64,
    /// Root-mean-square residual, in the output's unit (m for Δe, m/s for Δv).
    pub rms: f64,
    /// Largest absolute residual, in the output's unit.
    pub max_abs: f64,
}

/// Metrics of a linear fit, stored in the model file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitMetrics {
    /// Number of samples fitted.
    pub samples: usize,
    /// Solver used.
    pub solver: Solver,
    /// Condition number σ_max/σ_min of the raw design matrix `[1, e, v]`.
    pub condition_number: f64,
    /// Condition number of the design matrix actually factorised (after column scaling).
    pub scaled_condition_number: f64,
    /// Metrics of the Δe output.
    pub de: OutputMetrics,
    /// Metrics of the Δv output.
    pub dv: OutputMetrics,
    /// Learnt stiffness `k = −β_{Δv,e} m / Δt`, N/m.
    pub learnt_stiffness: f64,
    /// Learnt damping `c = −β_{Δv,v} m / Δt`, N·s/m.
    pub learnt_damping: f64,
}

/// A fitted linear learnt spring: the coefficients, the training settings and the metrics.
/// This is what a model file holds; it is a [`SpringModel`] and converts into a
/// [`LinearSpring`].
#[derive(Debug, Clone, PartialEq)]
pub struct LinearFit {
    /// The fitted spring (coefficients and training frame).
    pub spring: LinearSpring,
    /// The settings of the training data.
    pub training: TrainingInfo,
    /// Fit metrics.
    pub metrics: FitMetrics,
}

impl LinearFit {
    /// The analytic (semi-implicit Euler) spring of the training settings, for comparison.
    #[must_use]
    pub fn analytic(&self) -> LinearSpring {
        LinearSpring::analytic(self.training.stiffness, self.training.damping, self.spring.frame)
    }

    /// The first coefficient or metric that is not finite, as `field = value: must be a
    /// finite number`; `None` if all are finite. A fit and a model file refuse such a model.
    pub(super) fn non_finite_field(&self) -> Option<String> {
        for (r, row) in self.spring.coefficients.iter().enumerate() {
            for (c, x) in row.iter().enumerate() {
                if !x.is_finite() {
                    return Some(format!("coefficients[{r}][{c}] = {x}: must be a finite number"));
                }
            }
        }
        let m = &self.metrics;
        let named = [
            ("metrics.condition_number", m.condition_number),
            ("metrics.scaled_condition_number", m.scaled_condition_number),
            ("metrics.de.r2", m.de.r2),
            ("metrics.de.rms", m.de.rms),
            ("metrics.de.max_abs", m.de.max_abs),
            ("metrics.dv.r2", m.dv.r2),
            ("metrics.dv.rms", m.dv.rms),
            ("metrics.dv.max_abs", m.dv.max_abs),
            ("metrics.learnt_stiffness", m.learnt_stiffness),
            ("metrics.learnt_damping", m.learnt_damping),
        ];
        named
            .into_iter()
            .find(|(_, x)| !x.is_finite())
            .map(|(name, x)| format!("{name} = {x}: must be a finite number"))
    }
}

impl SpringModel for LinearFit {
    #[inline]
    fn predict(&self, e: f64, v: f64) -> [f64; 2] {
        self.spring.predict(e, v)
    }

    fn frame(&self) -> TrainingFrame {
        self.spring.frame
    }

    #[inline]
    fn affine(&self) -> Option<LinearSpring> {
        Some(self.spring)
    }

    fn predict_batch(&self, e: &[f64], v: &[f64], de: &mut [f64], dv: &mut [f64]) {
        self.spring.predict_batch(e, v, de, dv);
    }
}

impl From<LinearFit> for LinearSpring {
    fn from(f: LinearFit) -> Self {
        f.spring
    }
}

impl OlsSettings {
    /// Checks the settings.
    pub fn check(&self) -> Result<()> {
        if !(self.rcond.is_finite() && self.rcond > 0.0 && self.rcond < 1.0) {
            return Err(Error::invalid("rcond", self.rcond, "must be in (0, 1)"));
        }
        Ok(())
    }
}

impl Fit for OlsSettings {
    type Model = LinearFit;

    fn fit(&self, data: &Dataset) -> Result<LinearFit> {
        self.check()?;
        data.info.check().map_err(training_field)?;
        data.check()?;
        let sol = solve(&data.samples, self)?;
        let frame = data.info.frame();
        let spring = LinearSpring { coefficients: sol.coefficients, frame };
        let [de, dv] = output_metrics(&spring, &data.samples);
        let metrics = FitMetrics {
            samples: data.samples.len(),
            solver: self.solver,
            condition_number: sol.condition_number,
            scaled_condition_number: sol.scaled_condition_number,
            de,
            dv,
            learnt_stiffness: spring.stiffness(),
            learnt_damping: spring.damping(),
        };
        let fit = LinearFit { spring, training: data.info.clone(), metrics };
        if let Some(msg) = fit.non_finite_field() {
            return Err(Error::Fit(format!("{msg} (the data are too large or too small for a fit in f64)")));
        }
        Ok(fit)
    }
}

/// The result of [`solve`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solution {
    /// Rows `[Δe, Δv]`, columns `[intercept, e, v]`.
    pub coefficients: [[f64; 3]; 2],
    /// Condition number of the raw design `[1, e, v]`.
    pub condition_number: f64,
    /// Condition number of the factorised (scaled) design.
    pub scaled_condition_number: f64,
}

/// Mean and population standard deviation.
fn mean_std(x: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let n = x.clone().count() as f64;
    let mean = x.clone().sum::<f64>() / n;
    let var = x.map(|a| (a - mean) * (a - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Iteration limit of the SVDs (a 3-column SVD converges in a few dozen).
const SVD_MAX_ITERATIONS: usize = 10_000;

/// An error unless every entry of `m` (the result of step `what`) is finite.
fn check_finite_matrix(m: &DMatrix<f64>, what: &str) -> Result<()> {
    match m.iter().find(|x| !x.is_finite()) {
        None => Ok(()),
        Some(x) => Err(Error::Fit(format!(
            "{what} has a non-finite entry ({x}): the data are out of the range a least-squares fit in f64 can take"
        ))),
    }
}

/// The SVD of `m` (finite, checked), or an error: never nalgebra's panic on a NaN.
fn svd(m: DMatrix<f64>, vectors: bool, what: &str) -> Result<nalgebra::SVD<f64, nalgebra::Dyn, nalgebra::Dyn>> {
    check_finite_matrix(&m, what)?;
    let svd = m
        .try_svd(vectors, vectors, 5.0 * f64::EPSILON, SVD_MAX_ITERATIONS)
        .ok_or_else(|| Error::Fit(format!("the SVD of {what} did not converge in {SVD_MAX_ITERATIONS} iterations")))?;
    if let Some(s) = svd.singular_values.iter().find(|s| !s.is_finite()) {
        return Err(Error::Fit(format!("the SVD of {what} gave a non-finite singular value ({s})")));
    }
    Ok(svd)
}

/// Singular values of the `R` factor of `a`'s QR (= those of `a`), largest first.
fn singular_values(r: &DMatrix<f64>, what: &str) -> Result<Vec<f64>> {
    let mut s: Vec<f64> = svd(r.clone(), false, what)?.singular_values.iter().copied().collect();
    s.sort_by(|a, b| b.total_cmp(a));
    Ok(s)
}

/// Least squares `[Δe, Δv] ≈ [1, e, v] β` over `samples` (`[e, v, Δe, Δv]` rows).
pub fn solve(samples: &[[f64; 4]], settings: &OlsSettings) -> Result<Solution> {
    settings.check()?;
    let n = samples.len();
    if n < 3 {
        return Err(Error::Fit(format!("{n} samples: at least 3 are needed for 3 coefficients per output")));
    }
    check_samples(samples).map_err(Error::Dataset)?;
    let mut center = [0.0; 2];
    let mut scale = [1.0; 2];
    for (j, name) in [(0, "e"), (1, "v")] {
        let (mean, std) = mean_std(samples.iter().map(|s| s[j]));
        if std.is_nan() || std <= 1e-12 * mean.abs() {
            return Err(Error::Fit(format!(
                "rank-deficient data: column {name} is constant ({name} = {mean:e} in all {n} samples), so its \
                 coefficient is undetermined; a trajectory that starts at rest never moves: use a non-zero stretch"
            )));
        }
        if settings.scale_columns {
            (center[j], scale[j]) = (mean, std);
        }
    }
    let raw = DMatrix::from_fn(n, 3, |i, j| if j == 0 { 1.0 } else { samples[i][j - 1] });
    let raw_sv = singular_values(&raw.qr().r(), "the R factor of the raw design [1, e, v]")?;
    let condition_number = raw_sv[0] / raw_sv[2];
    let a =
        DMatrix::from_fn(n, 3, |i, j| if j == 0 { 1.0 } else { (samples[i][j - 1] - center[j - 1]) / scale[j - 1] });
    check_finite_matrix(&a, "the scaled design [1, e, v]")?;
    let b = DMatrix::from_fn(n, 2, |i, j| samples[i][j + 2]);
    let qr = a.clone().qr();
    let r = qr.r();
    let sv = singular_values(&r, "the R factor of the design [1, e, v]")?;
    let scaled_condition_number = sv[0] / sv[2];
    if sv[2].is_nan() || sv[2] < settings.rcond * sv[0] {
        return Err(Error::Fit(format!(
            "rank-deficient data: the design matrix [1, e, v] has σ_min/σ_max = {:.3e} < rcond = {:e}: e and v are \
             (nearly) collinear, so their coefficients are undetermined; use trajectories that cover varied \
             elongations and velocities",
            sv[2] / sv[0],
            settings.rcond
        )));
    }
    if !condition_number.is_finite() {
        return Err(Error::Fit(format!(
            "the raw design [1, e, v] is singular in f64 (σ_max = {:e}, σ_min = {:e}): its columns differ too much \
             in scale for a fit (rescale the data, other units)",
            raw_sv[0], raw_sv[2]
        )));
    }
    let x = match settings.solver {
        Solver::Qr => {
            let mut qtb = b;
            qr.q_tr_mul(&mut qtb);
            let top = qtb.rows(0, 3).into_owned();
            r.solve_upper_triangular(&top).ok_or_else(|| Error::Fit("singular R factor".into()))?
        }
        Solver::Svd => {
            let svd = svd(a, true, "the design [1, e, v]")?;
            let eps = settings.rcond * svd.singular_values.max();
            svd.solve(&b, eps).map_err(|e| Error::Fit(format!("SVD solve: {e}")))?
        }
    };
    let mut coefficients = [[0.0; 3]; 2];
    for (out, row) in coefficients.iter_mut().enumerate() {
        let be = x[(1, out)] / scale[0];
        let bv = x[(2, out)] / scale[1];
        *row = [x[(0, out)] - be * center[0] - bv * center[1], be, bv];
    }
    for (out, row) in coefficients.iter().enumerate() {
        if row.iter().any(|c| !c.is_finite()) {
            return Err(Error::Fit(format!("non-finite coefficients {row:?} for output {}", ["de", "dv"][out])));
        }
    }
    Ok(Solution { coefficients, condition_number, scaled_condition_number })
}

/// R², RMS and largest residual of `model` on `samples`, for `[Δe, Δv]`: the `score` of any
/// [`SpringModel`] on a data set.
#[must_use]
pub fn output_metrics(model: &dyn SpringModel, samples: &[[f64; 4]]) -> [OutputMetrics; 2] {
    let n = samples.len().max(1) as f64;
    let mut out = [OutputMetrics { r2: 0.0, rms: 0.0, max_abs: 0.0 }; 2];
    for (k, m) in out.iter_mut().enumerate() {
        let mean = samples.iter().map(|s| s[2 + k]).sum::<f64>() / n;
        let (mut ss_res, mut ss_tot, mut max_abs) = (0.0, 0.0, 0.0_f64);
        for s in samples {
            let r = s[2 + k] - model.predict(s[0], s[1])[k];
            ss_res += r * r;
            ss_tot += (s[2 + k] - mean) * (s[2 + k] - mean);
            max_abs = max_abs.max(r.abs());
        }
        let r2 = if ss_tot > 0.0 {
            1.0 - ss_res / ss_tot
        } else if ss_res == 0.0 {
            1.0
        } else {
            0.0
        };
        *m = OutputMetrics { r2, rms: (ss_res / n).sqrt(), max_abs };
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_known_plane_exactly() {
        let beta = [[0.25, -2.0, 0.5], [-1.0, 3.0, 7.0]];
        let samples: Vec<[f64; 4]> = (0..20)
            .map(|i| {
                let (e, v) = ((i as f64 * 0.37).sin(), (i as f64 * 0.91).cos() * 3.0);
                let y = |r: [f64; 3]| r[0] + r[1] * e + r[2] * v;
                [e, v, y(beta[0]), y(beta[1])]
            })
            .collect();
        for solver in [Solver::Qr, Solver::Svd] {
            for scale_columns in [true, false] {
                let s = solve(&samples, &OlsSettings { solver, scale_columns, ..Default::default() }).unwrap();
                for (r, b) in s.coefficients.iter().zip(beta) {
                    for (x, y) in r.iter().zip(b) {
                        assert!((x - y).abs() < 1e-12, "{solver:?} {scale_columns}: {x} vs {y}");
                    }
                }
            }
        }
    }

    #[test]
    fn collinear_columns_are_rejected() {
        let samples: Vec<[f64; 4]> = (0..10).map(|i| [i as f64, 2.0 * i as f64, 1.0, 1.0]).collect();
        let err = solve(&samples, &OlsSettings::default()).unwrap_err();
        assert!(matches!(err, Error::Fit(_)) && err.to_string().contains("collinear"), "{err}");
    }
}
