//! Per-particle scalars for colouring, and the colour map that shows them.
//!
//! * **stretch**: mean relative elongation `|x_i − x_j| / |x⁰_i − x⁰_j| − 1` of the structural
//!   edges at each particle, against a rest state (frame 0 of the run);
//! * **speed**: `|x(t) − x(t − Δ)| / Δ`, m/s, from two recorded frames;
//! * **distance**: `|a_i − b_i|`, m, between two runs at the same frame (reference vs learnt).

use super::mesh::structural_edges;
use crate::system::Topology;
use crate::Trajectory;
use glam::DVec3;

/// What the particles are coloured by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ColorBy {
    /// A plain two-sided cloth colour.
    #[default]
    None,
    /// Relative elongation of the structural edges against frame 0 (dimensionless).
    Stretch,
    /// Particle speed, m/s.
    Speed,
    /// Distance to the other run at the same frame, m (needs two runs).
    Distance,
}

impl std::str::FromStr for ColorBy {
    type Err = crate::Error;

    /// Parses `none`, `stretch`, `speed` or `distance`.
    fn from_str(s: &str) -> crate::Result<Self> {
        match s.trim() {
            "none" => Ok(ColorBy::None),
            "stretch" => Ok(ColorBy::Stretch),
            "speed" => Ok(ColorBy::Speed),
            "distance" => Ok(ColorBy::Distance),
            _ => Err(crate::Error::invalid("color-by", format!("'{s}'"), "expected none, stretch, speed or distance")),
        }
    }
}

impl ColorBy {
    /// Label for a colour bar, with units.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            ColorBy::None => "",
            ColorBy::Stretch => "stretch (rel.)",
            ColorBy::Speed => "speed (m/s)",
            ColorBy::Distance => "distance (m)",
        }
    }

    /// The scalars of frame `frame` of `run`; `other` is the run to measure distance to.
    /// `None` for [`ColorBy::None`], and for [`ColorBy::Distance`] without another run of the
    /// same shape.
    #[must_use]
    pub fn compute(self, run: &Trajectory, frame: usize, other: Option<&Trajectory>) -> Option<Vec<f64>> {
        let state = run.frame(frame);
        match self {
            ColorBy::None => None,
            ColorBy::Stretch => Some(stretch(state, run.frame(0), &run.topology)),
            ColorBy::Speed => {
                let prev = run.frame(frame.saturating_sub(1));
                let dt = if run.frame_dt > 0.0 { run.frame_dt } else { 1.0 };
                Some(speed(prev, state, if frame == 0 { 0.0 } else { dt }))
            }
            ColorBy::Distance => {
                let o = other?;
                if o.particles != run.particles || o.frames() == 0 {
                    return None;
                }
                Some(distance(state, o.frame(frame.min(o.frames() - 1))))
            }
        }
    }
}

/// Per-particle distance `|a_i − b_i|`, m.
#[must_use]
pub fn distance(a: &[DVec3], b: &[DVec3]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| (*x - *y).length()).collect()
}

/// Per-particle speed `|next − prev| / dt`, m/s; all zero when `dt ≤ 0`.
#[must_use]
pub fn speed(prev: &[DVec3], next: &[DVec3], dt: f64) -> Vec<f64> {
    if dt <= 0.0 {
        return vec![0.0; next.len()];
    }
    prev.iter().zip(next).map(|(p, n)| (*n - *p).length() / dt).collect()
}

/// Mean relative elongation of the structural edges at each particle against `rest`; zero for a
/// particle with no edges (points) or whose rest edges all have zero length.
#[must_use]
pub fn stretch(state: &[DVec3], rest: &[DVec3], topology: &Topology) -> Vec<f64> {
    let mut sum = vec![0.0; state.len()];
    let mut count = vec![0u32; state.len()];
    for [i, j] in structural_edges(topology) {
        let (i, j) = (i as usize, j as usize);
        let l0 = (rest[i] - rest[j]).length();
        if l0 > 0.0 {
            let s = (state[i] - state[j]).length() / l0 - 1.0;
            sum[i] += s;
            sum[j] += s;
            count[i] += 1;
            count[j] += 1;
        }
    }
    sum.iter().zip(&count).map(|(s, &c)| if c > 0 { s / f64::from(c) } else { 0.0 }).collect()
}

/// Smallest and largest finite value; `(0, 1)` when there is none, and a range widened to a
/// non-zero width when all values are equal.
#[must_use]
pub fn range(values: &[f64]) -> (f64, f64) {
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    if lo > hi {
        return (0.0, 1.0);
    }
    if hi - lo <= f64::EPSILON * hi.abs().max(1e-300) {
        let pad = if hi.abs() > 0.0 { hi.abs() * 0.5 } else { 1.0 };
        return if lo >= 0.0 && lo - pad < 0.0 { (0.0, hi + pad) } else { (lo - pad, hi + pad) };
    }
    (lo, hi)
}

/// Viridis control points (matplotlib's, sampled at t = 0, 1/8, …, 1).
const VIRIDIS: [[f64; 3]; 9] = [
    [68.0, 1.0, 84.0],
    [71.0, 44.0, 122.0],
    [59.0, 81.0, 139.0],
    [44.0, 113.0, 142.0],
    [33.0, 144.0, 141.0],
    [39.0, 173.0, 129.0],
    [92.0, 200.0, 99.0],
    [170.0, 220.0, 50.0],
    [253.0, 231.0, 37.0],
];

/// The viridis colour of `t ∈ [0, 1]` (clamped; NaN gives the low end), linear in RGB between
/// nine control points. Components 0–255.
#[must_use]
pub fn viridis(t: f64) -> [f64; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    [a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f, a[2] + (b[2] - a[2]) * f]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_ends_and_clamps() {
        assert_eq!(viridis(0.0), [68.0, 1.0, 84.0]);
        assert_eq!(viridis(1.0), [253.0, 231.0, 37.0]);
        assert_eq!(viridis(-3.0), viridis(0.0));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        let m = viridis(0.5);
        assert_eq!(m, [33.0, 144.0, 141.0]);
        // Luminance grows monotonically, as in the real map.
        let lum = |c: [f64; 3]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
        for k in 0..100 {
            assert!(lum(viridis(k as f64 / 100.0)) < lum(viridis((k + 1) as f64 / 100.0)));
        }
    }

    #[test]
    fn stretch_of_a_uniformly_scaled_grid() {
        let topo = Topology::Grid { width: 3, height: 3 };
        let rest: Vec<DVec3> = (0..9).map(|i| DVec3::new((i % 3) as f64, -((i / 3) as f64), 0.0)).collect();
        let scaled: Vec<DVec3> = rest.iter().map(|p| *p * 1.25).collect();
        for s in stretch(&scaled, &rest, &topo) {
            assert!((s - 0.25).abs() < 1e-12);
        }
        assert!(stretch(&rest, &rest, &topo).iter().all(|s| *s == 0.0));
    }

    #[test]
    fn speed_and_distance() {
        let a = [DVec3::ZERO, DVec3::X];
        let b = [DVec3::new(0.0, 3.0, 4.0), DVec3::X];
        assert_eq!(distance(&a, &b), vec![5.0, 0.0]);
        assert_eq!(speed(&a, &b, 0.5), vec![10.0, 0.0]);
        assert_eq!(speed(&a, &b, 0.0), vec![0.0, 0.0]);
    }

    #[test]
    fn ranges() {
        assert_eq!(range(&[3.0, -1.0, f64::NAN]), (-1.0, 3.0));
        assert_eq!(range(&[]), (0.0, 1.0));
        assert_eq!(range(&[0.0, 0.0]), (0.0, 1.0));
        let (lo, hi) = range(&[2.0, 2.0]);
        assert!(lo <= 2.0 && hi > 2.0);
    }
}
