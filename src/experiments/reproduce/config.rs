//! The settings of `regcloth reproduce`: everything the paper does not state.
//!
//! Every field has a default (the values below); a TOML file given with `--config` overrides
//! any subset. Unknown keys are refused, and [`ReproduceConfig::check`] names the first field
//! with an invalid value.

use crate::error::{check_non_negative, check_positive, Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// All settings of the reproduction. `Default` is the full run; [`ReproduceConfig::small`] the
/// quick one used by the tests.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReproduceConfig {
    /// Spring stiffnesses k of Tables 1–3, N/m. Default the paper's `[100, 250, 500, 750, 1000]`.
    pub stiffness: Vec<f64>,
    /// Loads F of the stiffness measurements, N. Default the paper's 5, 10, …, 50.
    pub forces: Vec<f64>,
    /// Time step Δt of Tables 1–3 and of the training data, s. Default 0.01: the rounded optimum
    /// of the (Δt, c) search of Table 1 (the search itself runs every time and is reported).
    pub dt: f64,
    /// Spring damping c of Tables 1–3 and of the training data, N·s/m (mass 1 kg). Default
    /// 0.03: the rounded optimum of the (Δt, c) search.
    pub damping: f64,
    /// Training data: initial stretches of the 1D trajectories, m. Default
    /// `[-0.5, -0.3, -0.1, 0.1, 0.3, 0.5]`.
    pub train_stretches: Vec<f64>,
    /// Training data: steps (samples) per trajectory. Default 500.
    pub train_steps: usize,
    /// The (Δt, c) least-squares search of Table 1.
    pub search: SearchConfig,
    /// Rope lengths (nodes) of Table 2. Default `[2, 5, 10]`.
    pub rope_nodes: Vec<usize>,
    /// Table 3 and its calibration.
    pub cloth: ClothConfig,
    /// Figure 3.
    pub figure3: Figure3Config,
    /// The stability sweep.
    pub stability: StabilityConfig,
}

/// The (Δt, c) least-squares search against the paper's Table 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SearchConfig {
    /// Smallest Δt of the grid, s. Default 0.005.
    pub dt_min: f64,
    /// Largest Δt of the grid, s. Default 0.015.
    pub dt_max: f64,
    /// Smallest damping of the grid, N·s/m. Default 0.
    pub c_min: f64,
    /// Largest damping of the grid, N·s/m. Default 0.5.
    pub c_max: f64,
    /// Grid points per axis. Default 11.
    pub grid: usize,
    /// Refinement rounds: each halves the box around the best point and searches a 5×5 grid.
    /// Default 6.
    pub refine: usize,
    /// Loads used in the search, N (the averaged learnt spring is linear, so one or two are
    /// enough). Default `[25]`.
    pub forces: Vec<f64>,
}

/// Table 3 (5×5 cloth) and the Section 5 calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClothConfig {
    /// The cloth scene. Default `paper-cloth-5`.
    pub scene: String,
    /// Training stiffnesses of the calibration sweep, N/m: must span the training k the
    /// averaged cloth needs to reach the wanted stiffnesses (several times k). Default
    /// `[250, 500, 750, 1000, 1500, 2000, 3000, 4000, 5000]`.
    pub calibration_stiffness: Vec<f64>,
}

/// Figure 3: hanging cloths under gravity after a fixed time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Figure3Config {
    /// Stiffnesses of the 5×5 panels, N/m. Default the paper's `[100, 250, 500, 750]`.
    pub stiffness: Vec<f64>,
    /// Spring damping of the hanging runs and their training data, N·s/m. Default 1 (the
    /// paper scenes'), so that the cloth comes to rest.
    pub damping: f64,
    /// Steps of each run (Δt of the tables). Default 3000 (30 s).
    pub steps: u64,
    /// The large mesh of the difference picture. Default `paper-cloth-25`.
    pub large_scene: String,
    /// Stiffness of the large mesh, N/m. Default 250.
    pub large_stiffness: f64,
    /// Frames of the large mesh's animation (reference | averaged, as a GIF and in the
    /// embedded 3D viewer), sampled evenly over `steps`. Default 60; 0 leaves them out.
    pub animation_frames: usize,
}

/// The stability sweep on a hanging cloth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StabilityConfig {
    /// The hanging cloth. Default `paper-cloth-5` (with its gravity −9.8 m/s²).
    pub scene: String,
    /// Smallest stiffness, N/m. Default 1e2.
    pub k_min: f64,
    /// Largest stiffness, N/m. Default 1e6.
    pub k_max: f64,
    /// Log-spaced stiffness values from `k_min` to `k_max`. Default 9.
    pub k_count: usize,
    /// Time steps, s. Default `[0.001, 0.005, 0.01, 0.02]`.
    pub dts: Vec<f64>,
    /// Steps of each run. Default 2000.
    pub steps: u64,
    /// Spring damping, N·s/m. Default 1.
    pub damping: f64,
}

impl Default for ReproduceConfig {
    fn default() -> Self {
        ReproduceConfig {
            stiffness: vec![100.0, 250.0, 500.0, 750.0, 1000.0],
            forces: (1..=10).map(|i| 5.0 * i as f64).collect(),
            dt: 0.01,
            damping: 0.03,
            train_stretches: vec![-0.5, -0.3, -0.1, 0.1, 0.3, 0.5],
            train_steps: 500,
            search: SearchConfig::default(),
            rope_nodes: vec![2, 5, 10],
            cloth: ClothConfig::default(),
            figure3: Figure3Config::default(),
            stability: StabilityConfig::default(),
        }
    }
}

impl Default for SearchConfig {
    fn default() -> Self {
        SearchConfig { dt_min: 0.005, dt_max: 0.015, c_min: 0.0, c_max: 0.5, grid: 11, refine: 6, forces: vec![25.0] }
    }
}

impl Default for ClothConfig {
    fn default() -> Self {
        ClothConfig {
            scene: "paper-cloth-5".into(),
            calibration_stiffness: vec![250.0, 500.0, 750.0, 1000.0, 1500.0, 2000.0, 3000.0, 4000.0, 5000.0],
        }
    }
}

impl Default for Figure3Config {
    fn default() -> Self {
        Figure3Config {
            stiffness: vec![100.0, 250.0, 500.0, 750.0],
            damping: 1.0,
            steps: 3000,
            large_scene: "paper-cloth-25".into(),
            large_stiffness: 250.0,
            animation_frames: 60,
        }
    }
}

impl Default for StabilityConfig {
    fn default() -> Self {
        StabilityConfig {
            scene: "paper-cloth-5".into(),
            k_min: 1e2,
            k_max: 1e6,
            k_count: 9,
            dts: vec![0.001, 0.005, 0.01, 0.02],
            steps: 2000,
            damping: 1.0,
        }
    }
}

fn positive_list(field: &str, list: &[f64]) -> Result<()> {
    if list.is_empty() {
        return Err(Error::invalid(field, "[]", "list at least one value"));
    }
    for (n, &v) in list.iter().enumerate() {
        check_positive(&format!("{field}[{n}]"), v)?;
        if list[..n].contains(&v) {
            return Err(Error::invalid(format!("{field}[{n}]"), v, "is listed twice"));
        }
    }
    Ok(())
}

impl ReproduceConfig {
    /// A small configuration for tests and CI: fewer forces, a coarse search and stability
    /// grid, short runs.
    #[must_use]
    pub fn small() -> Self {
        ReproduceConfig {
            stiffness: vec![100.0, 500.0, 1000.0],
            forces: vec![10.0, 40.0],
            search: SearchConfig { grid: 5, refine: 2, ..SearchConfig::default() },
            rope_nodes: vec![2, 5],
            cloth: ClothConfig {
                calibration_stiffness: vec![250.0, 1000.0, 2000.0, 3000.0, 4000.0, 5000.0],
                ..ClothConfig::default()
            },
            figure3: Figure3Config {
                stiffness: vec![100.0, 500.0],
                steps: 300,
                large_scene: "paper-cloth-5".into(),
                ..Figure3Config::default()
            },
            stability: StabilityConfig { k_count: 3, dts: vec![0.005, 0.02], steps: 300, ..StabilityConfig::default() },
            ..ReproduceConfig::default()
        }
    }

    /// Parses a TOML configuration; `origin` names the file in errors.
    pub fn from_toml(text: &str, origin: &Path) -> Result<Self> {
        let cfg: ReproduceConfig = toml::from_str(text)
            .map_err(|e| Error::Parse { path: origin.to_owned(), message: e.to_string().trim_end().to_owned() })?;
        cfg.check()?;
        Ok(cfg)
    }

    /// Reads and checks a TOML configuration file.
    pub fn load(path: &Path) -> Result<Self> {
        Self::from_toml(&crate::io::read_to_string(path)?, path)
    }

    /// The TOML form (what `--dump-config` prints).
    #[must_use]
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("the configuration always serialises")
    }

    /// Checks every field; the error names the first invalid one.
    pub fn check(&self) -> Result<()> {
        positive_list("stiffness", &self.stiffness)?;
        positive_list("forces", &self.forces)?;
        check_positive("dt", self.dt)?;
        check_non_negative("damping", self.damping)?;
        self.check_training()?;
        self.check_search()?;
        self.check_parts()?;
        self.check_scenes()
    }

    /// The training data: stretches and steps.
    fn check_training(&self) -> Result<()> {
        if self.train_stretches.is_empty() {
            return Err(Error::invalid("train_stretches", "[]", "list at least one initial stretch"));
        }
        for (n, &d) in self.train_stretches.iter().enumerate() {
            if !(d.is_finite() && d > -1.0 && d != 0.0) {
                return Err(Error::invalid(format!("train_stretches[{n}]"), d, "must be finite, non-zero and > -1"));
            }
        }
        let max = crate::learning::dataset::MAX_SAMPLES;
        if self.train_steps.checked_mul(self.train_stretches.len().max(1)).is_none_or(|n| n > max) {
            return Err(Error::invalid(
                "train_steps",
                self.train_steps,
                format!("with {} train_stretches, above {max} samples a data set", self.train_stretches.len()),
            ));
        }
        if self.train_steps < 2 {
            return Err(Error::invalid("train_steps", self.train_steps, "must be at least 2"));
        }
        Ok(())
    }

    /// The (Δt, c) search of Table 1.
    fn check_search(&self) -> Result<()> {
        let s = &self.search;
        check_positive("search.dt_min", s.dt_min)?;
        check_positive("search.dt_max", s.dt_max)?;
        if s.dt_max <= s.dt_min {
            return Err(Error::invalid("search.dt_max", s.dt_max, format!("must exceed search.dt_min = {}", s.dt_min)));
        }
        check_non_negative("search.c_min", s.c_min)?;
        check_non_negative("search.c_max", s.c_max)?;
        if s.c_max <= s.c_min {
            return Err(Error::invalid("search.c_max", s.c_max, format!("must exceed search.c_min = {}", s.c_min)));
        }
        if s.grid < 2 {
            return Err(Error::invalid("search.grid", s.grid, "must be at least 2"));
        }
        positive_list("search.forces", &s.forces)?;
        Ok(())
    }

    /// The ropes, the calibration, Figure 3 and the stability sweep.
    fn check_parts(&self) -> Result<()> {
        if let Some((i, &n)) = self.rope_nodes.iter().enumerate().find(|(_, &n)| n > crate::scene::MAX_PARTICLES) {
            return Err(Error::invalid(
                format!("rope_nodes[{i}]"),
                n,
                format!("at most {} nodes", crate::scene::MAX_PARTICLES),
            ));
        }
        if self.rope_nodes.is_empty() {
            return Err(Error::invalid("rope_nodes", "[]", "list at least one rope length"));
        }
        for (n, &r) in self.rope_nodes.iter().enumerate() {
            if r < 2 {
                return Err(Error::invalid(format!("rope_nodes[{n}]"), r, "a rope needs at least 2 nodes"));
            }
        }
        positive_list("cloth.calibration_stiffness", &self.cloth.calibration_stiffness)?;
        if self.cloth.calibration_stiffness.len() < 2 {
            return Err(Error::invalid(
                "cloth.calibration_stiffness",
                self.cloth.calibration_stiffness.len(),
                "a linear calibration needs at least 2 values",
            ));
        }
        let f = &self.figure3;
        positive_list("figure3.stiffness", &f.stiffness)?;
        check_non_negative("figure3.damping", f.damping)?;
        if f.steps == 0 {
            return Err(Error::invalid("figure3.steps", 0, "must be at least 1"));
        }
        check_positive("figure3.large_stiffness", f.large_stiffness)?;
        let st = &self.stability;
        check_positive("stability.k_min", st.k_min)?;
        check_positive("stability.k_max", st.k_max)?;
        if st.k_max < st.k_min {
            return Err(Error::invalid(
                "stability.k_max",
                st.k_max,
                format!("must be ≥ stability.k_min = {}", st.k_min),
            ));
        }
        if st.k_count == 0 {
            return Err(Error::invalid("stability.k_count", 0, "must be at least 1"));
        }
        positive_list("stability.dts", &st.dts)?;
        if st.steps == 0 {
            return Err(Error::invalid("stability.steps", 0, "must be at least 1"));
        }
        check_non_negative("stability.damping", st.damping)?;
        Ok(())
    }

    /// The scenes: cloth scenes that fit in memory, checked before any part writes its files.
    fn check_scenes(&self) -> Result<()> {
        for (field, name) in [
            ("cloth.scene", &self.cloth.scene),
            ("figure3.large_scene", &self.figure3.large_scene),
            ("stability.scene", &self.stability.scene),
        ] {
            let spec = crate::scene::load(name)
                .map_err(|e| Error::invalid(field, name, format!("not a usable scene: {e}")))?;
            let Some(cloth) = &spec.cloth else {
                return Err(Error::invalid(field, name, "must be a cloth scene"));
            };
            // Checked here, before any part writes its files, not when the part builds it.
            let max = crate::scene::MAX_PARTICLES;
            if cloth.width.checked_mul(cloth.height).is_none_or(|n| n > max) {
                return Err(Error::invalid(field, name, format!("at most {max} particles (4096 x 4096)")));
            }
        }
        Ok(())
    }

    /// The log-spaced stiffness values of the stability sweep.
    #[must_use]
    pub fn stability_stiffness(&self) -> Vec<f64> {
        let st = &self.stability;
        if st.k_count == 1 {
            return vec![st.k_min];
        }
        let (a, b) = (st.k_min.ln(), st.k_max.ln());
        (0..st.k_count).map(|i| (a + (b - a) * i as f64 / (st.k_count - 1) as f64).exp()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_round_trip_and_check() {
        let d = ReproduceConfig::default();
        d.check().unwrap();
        ReproduceConfig::small().check().unwrap();
        let back = ReproduceConfig::from_toml(&d.to_toml(), Path::new("x.toml")).unwrap();
        assert_eq!(back, d);
    }

    #[test]
    fn errors_name_the_field() {
        let e = ReproduceConfig::from_toml("dt = -1.0", Path::new("c.toml")).unwrap_err().to_string();
        assert!(e.contains("dt") && e.contains("-1"), "{e}");
        let e = ReproduceConfig::from_toml("[stability]\nsteps = 0", Path::new("c.toml")).unwrap_err().to_string();
        assert!(e.contains("stability.steps"), "{e}");
        let e = ReproduceConfig::from_toml("bogus = 1", Path::new("c.toml")).unwrap_err().to_string();
        assert!(e.contains("bogus"), "{e}");
        let e = ReproduceConfig::from_toml("forces = [5.0, 5.0]", Path::new("c.toml")).unwrap_err().to_string();
        assert!(e.contains("forces[1]"), "{e}");
    }
}
