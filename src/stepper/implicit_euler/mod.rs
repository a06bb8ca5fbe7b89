//! Backward (implicit) Euler after Baraff & Witkin, *Large steps in cloth simulation* (1998).
//!
//! # The method
//!
//! Backward Euler takes the forces at the end of the step:
//!
//! ```text
//! v₁ = v₀ + h M⁻¹ f(x₁, v₁),     x₁ = x₀ + h v₁.
//! ```
//!
//! With `Δx = x₁ − x₀`, `Δv = v₁ − v₀` and the force linearised about the start of the step,
//! `f(x₁, v₁) ≈ f₀ + K Δx + D Δv` (`K = ∂f/∂x`, `D = ∂f/∂v`), substituting `Δx = h (v₀ + Δv)`
//! gives Baraff and Witkin's linear system
//!
//! ```text
//! (M − h D − h² K) Δv = h (f₀ + h K v₀),     then v ← v + Δv,  x ← x + h v.
//! ```
//!
//! This is one Newton iteration on the nonlinear system in `(Δx, Δv)` from `(0, 0)`: the
//! default, [`ImplicitSettings::newton_iterations`] = 1. With more iterations, each one
//! evaluates the residual `r = M Δv − h f(x₀ + h (v₀ + Δv), v₀ + Δv)` at the current iterate
//! (the position equation `Δx = h (v₀ + Δv)` then holds exactly), solves
//! `(M − h D − h² K) δ = −r` with the Jacobians at that iterate, and takes `Δv + α δ`, halving
//! `α` from 1 until `|r|` decreases (a backtracking line search, at most
//! [`LINE_SEARCH_HALVINGS`] halvings; if none decreases it, the iteration stops). The
//! iterations stop early once `|r| ≤ cg_tolerance · |h (f₀ + h K v₀)|`.
//!
//! # The spring Jacobian
//!
//! For one spring (`d = x_i − x_j`, `u = d/|d|`, the force of [`crate::forces`]):
//!
//! ```text
//! ∂f_i/∂x_i = −k [ u uᵀ + g (I − u uᵀ) ],   g = max(0, 1 − L/|d|)
//! ∂f_i/∂v_i = −c u uᵀ
//! ```
//!
//! and `∂f_i/∂x_j = −∂f_i/∂x_i`, `∂f_j/∂· = −∂f_i/∂·` ([`spring_jacobian`]). The geometric
//! factor `g = 1 − L/|d|` is negative in compression, where the exact block is indefinite;
//! clamping it at 0 (as Baraff and Witkin and most cloth codes do) keeps each spring's block of
//! `−h D − h² K` positive semi-definite, so the system matrix is symmetric positive definite
//! and conjugate gradients apply. The position derivative of the damping force,
//! `−c [(v_i − v_j)·u] (I − u uᵀ)/|d|` and its non-symmetric part, is left out, as Baraff and
//! Witkin do: it is small (relative velocity over length) and would make the matrix
//! non-symmetric. With these two approximations Newton's method converges linearly rather than
//! quadratically, to the same root.
//!
//! Per spring, the block `B = −h D − h² K = α u uᵀ + β I` with `α = h c + h² k (1 − g)` and
//! `β = h² k g`, so the matrix is applied without storing it:
//! `(A p)_i = m_i p_i + Σ_s B_s (p_i − p_j)` over the springs `s` of `i`, in adjacency order.
//!
//! # Pins, preconditioner, solver
//!
//! Pinned particles (inverse mass 0) are eliminated: their rows and columns are filtered to
//! zero (every vector of the solve is zero there), so `Δv = 0` and they never move. The system
//! is solved by preconditioned conjugate gradients, matrix-free, with the 3×3 block-Jacobi
//! preconditioner `P_i = m_i I + Σ_s B_s` (inverted once per Newton iteration), to a relative
//! residual of [`ImplicitSettings::cg_tolerance`] or at most
//! [`ImplicitSettings::cg_max_iterations`] iterations; the first solve of a step starts from
//! the previous step's `Δv` (a warm start), a Newton correction from zero.
//!
//! # The convergence report
//!
//! A solve that stops at its iteration cap is not an error, but it is recorded: the stepper
//! keeps a [`SolveReport`] of its solves since `prepare` (their count and iterations, the
//! worst relative residual, how many missed the tolerance), read with
//! [`ImplicitEuler::report`] or, on a `dyn Stepper`, through
//! [`Profiled::solve_report`](super::Profiled::solve_report).
//!
//! # Determinism
//!
//! Every per-particle sum runs over the particle's springs in adjacency order; every dot
//! product is summed over fixed chunks of [`DOT_CHUNK`] particles and then serially over the
//! chunks. The chunks are run on the current rayon pool, so a step gives the same bits on any
//! number of threads. `step` allocates nothing after `prepare`.

use super::diagnostics::{Profiled, StepDiagnostics};
use super::Stepper;
use crate::error::{Error, Result};
use crate::system::System;
use glam::{DMat3, DVec3};

mod cg;
mod law;

use cg::{chunked, norm, solve};
use law::spring_pass;
pub use law::{Hooke, LearntForce, SpringLaw, SpringTerm};

/// Particles per chunk of every reduction (fixed, so that sums do not depend on threads).
pub const DOT_CHUNK: usize = 512;
/// Most halvings of the Newton step in the line search.
pub const LINE_SEARCH_HALVINGS: usize = 8;

/// The settings of [`ImplicitEuler`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImplicitSettings {
    /// Newton iterations per step on the nonlinear backward-Euler system, at least 1.
    /// Default 1: Baraff and Witkin's linearly implicit step.
    pub newton_iterations: usize,
    /// Relative residual `|b − A Δv| / |b|` at which a conjugate-gradient solve stops,
    /// dimensionless, in (0, 1); also the relative Newton residual at which the iterations
    /// stop. Default 1e-8.
    pub cg_tolerance: f64,
    /// Most conjugate-gradient iterations per solve, at least 1. Default 1000.
    pub cg_max_iterations: usize,
}

impl Default for ImplicitSettings {
    fn default() -> Self {
        ImplicitSettings { newton_iterations: 1, cg_tolerance: 1e-8, cg_max_iterations: 1000 }
    }
}

impl ImplicitSettings {
    /// Checks every field; the error names the bad one.
    pub fn check(&self) -> Result<()> {
        if self.newton_iterations == 0 {
            return Err(Error::invalid("newton_iterations", 0, "must be at least 1"));
        }
        let t = self.cg_tolerance;
        if !(t > 0.0 && t < 1.0) {
            return Err(Error::invalid("cg_tolerance", t, "must be a number in (0, 1)"));
        }
        if self.cg_max_iterations == 0 {
            return Err(Error::invalid("cg_max_iterations", 0, "must be at least 1"));
        }
        Ok(())
    }
}

/// How the linear solves went since `prepare`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct SolveReport {
    /// Conjugate-gradient solves (one per Newton iteration).
    pub solves: usize,
    /// Their iterations, summed.
    pub iterations: usize,
    /// The most iterations of one solve.
    pub max_iterations: usize,
    /// The largest relative residual `|b − A Δv| / |b|` a solve ended with.
    pub worst_relative_residual: f64,
    /// Solves that stopped at the iteration cap above the tolerance.
    pub unconverged: usize,
}

impl SolveReport {
    /// Whether every solve reached its tolerance.
    #[must_use]
    pub fn converged(&self) -> bool {
        self.unconverged == 0
    }

    /// Mean iterations per solve.
    #[must_use]
    pub fn mean_iterations(&self) -> f64 {
        self.iterations as f64 / self.solves.max(1) as f64
    }

    fn record(&mut self, (iterations, relative, converged): Solved) {
        self.solves += 1;
        self.iterations += iterations;
        self.max_iterations = self.max_iterations.max(iterations);
        if relative > self.worst_relative_residual || relative.is_nan() {
            self.worst_relative_residual = relative;
        }
        self.unconverged += usize::from(!converged);
    }
}

/// One spring's Jacobians on its first particle: `∂f_i/∂x_i` (clamped, see the module docs)
/// and `∂f_i/∂v_i`. The other blocks are `±` these.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpringJacobian {
    /// `∂f_i/∂x_i = −k [u uᵀ + max(0, 1 − L/|d|) (I − u uᵀ)]`, N/m.
    pub dfdx: DMat3,
    /// `∂f_i/∂v_i = −c u uᵀ`, N·s/m.
    pub dfdv: DMat3,
}

/// The Jacobians of [`crate::forces::spring_force`] on its first particle, without the
/// damping force's position derivative and with the geometric factor clamped at 0.
#[must_use]
pub fn spring_jacobian(xi: DVec3, xj: DVec3, rest_length: f64, stiffness: f64, damping: f64) -> SpringJacobian {
    let d = xi - xj;
    let len = d.length();
    let u = d * (1.0 / len);
    let uu = DMat3::from_cols(u * u.x, u * u.y, u * u.z);
    let g = (1.0 - rest_length / len).max(0.0);
    SpringJacobian { dfdx: -stiffness * (uu + g * (DMat3::IDENTITY - uu)), dfdv: -damping * uu }
}

/// Per-particle scratch of a step.
#[derive(Debug, Clone, Default)]
struct Scratch {
    x0: Vec<DVec3>,
    v0: Vec<DVec3>,
    /// The current `Δv`.
    dv: Vec<DVec3>,
    /// The last step's `Δv` (the warm start).
    warm: Vec<DVec3>,
    /// The right-hand side.
    b: Vec<DVec3>,
    /// The Newton residual.
    res: Vec<DVec3>,
    /// The solution of a solve.
    sol: Vec<DVec3>,
    r: Vec<DVec3>,
    z: Vec<DVec3>,
    p: Vec<DVec3>,
    q: Vec<DVec3>,
    /// Inverse preconditioner blocks (zero for pinned particles).
    inv_block: Vec<DMat3>,
    /// One partial sum per chunk, twice.
    partials: Vec<[f64; 2]>,
    springs: Vec<SpringTerm>,
}

/// Backward Euler with a matrix-free PCG solve (see the module docs), over the springs of a
/// [`SpringLaw`]: the scene's linear springs by default ([`Hooke`]), a learnt spring's force
/// with [`LearntForce`] (see [`LearntImplicit`](super::LearntImplicit)).
#[derive(Debug, Clone, Default)]
pub struct ImplicitEuler<L = Hooke> {
    law: L,
    settings: ImplicitSettings,
    scratch: Scratch,
    report: SolveReport,
}

impl ImplicitEuler {
    /// A stepper over the scene's springs with these settings (checked by `prepare`).
    #[must_use]
    pub fn new(settings: ImplicitSettings) -> Self {
        ImplicitEuler::with_law(Hooke, settings)
    }
}

impl<L: SpringLaw> ImplicitEuler<L> {
    /// A stepper over the springs of `law` with these settings (checked by `prepare`).
    #[must_use]
    pub fn with_law(law: L, settings: ImplicitSettings) -> Self {
        ImplicitEuler { law, settings, scratch: Scratch::default(), report: SolveReport::default() }
    }

    /// Its spring law.
    #[must_use]
    pub fn law(&self) -> &L {
        &self.law
    }

    /// Its settings.
    #[must_use]
    pub fn settings(&self) -> ImplicitSettings {
        self.settings
    }

    /// The solves since the last `prepare`.
    #[must_use]
    pub fn report(&self) -> SolveReport {
        self.report
    }
}

impl<L: SpringLaw> Stepper for ImplicitEuler<L> {
    fn name(&self) -> &'static str {
        L::NAME
    }

    fn prepare(&mut self, system: &System, dt: f64) -> Result<()> {
        super::check_dt(dt)?;
        self.settings.check()?;
        let n = system.len();
        let s = &mut self.scratch;
        for v in [&mut s.x0, &mut s.v0, &mut s.dv, &mut s.warm, &mut s.b, &mut s.res, &mut s.sol]
            .into_iter()
            .chain([&mut s.r, &mut s.z, &mut s.p, &mut s.q])
        {
            v.clear();
            v.resize(n, DVec3::ZERO);
        }
        s.inv_block.clear();
        s.inv_block.resize(n, DMat3::ZERO);
        s.partials.clear();
        s.partials.resize(n.div_ceil(DOT_CHUNK).max(1), [0.0; 2]);
        s.springs.clear();
        s.springs.resize(system.springs.len(), SpringTerm::default());
        self.report = SolveReport::default();
        Ok(())
    }

    fn step(&mut self, system: &mut System, h: f64) {
        let settings = self.settings;
        let s = &mut self.scratch;
        let ps = &system.particles;
        for p in 0..system.len() {
            s.x0[p] = ps.position[p];
            s.v0[p] = if ps.inv_mass[p] == 0.0 { DVec3::ZERO } else { ps.velocity[p] };
        }
        // Newton iteration 0, at the start of the step: Baraff and Witkin's system.
        spring_pass(&self.law, system, h, &mut s.springs);
        linearised_rhs(system, h, &s.springs, &s.v0, &mut s.b);
        let b0 = norm(&s.b, &mut s.partials);
        s.sol.copy_from_slice(&s.warm);
        self.report.record(solve(system, settings, s));
        s.dv.copy_from_slice(&s.sol);
        set_state(system, h, &s.x0, &s.v0, &s.dv);
        if settings.newton_iterations > 1 {
            newton(&self.law, system, h, (settings, b0), s, &mut self.report);
        }
        s.warm.copy_from_slice(&s.dv);
    }

    fn as_profiled(&mut self) -> Option<&mut dyn Profiled> {
        Some(self)
    }
}

impl<L: SpringLaw> Profiled for ImplicitEuler<L> {
    fn time_stages(&mut self, _on: bool) -> bool {
        false
    }

    fn diagnostics(&self) -> StepDiagnostics {
        StepDiagnostics::default()
    }

    fn solve_report(&self) -> Option<SolveReport> {
        Some(self.report)
    }
}

/// One solve's outcome: iterations, relative residual, converged.
type Solved = (usize, f64, bool);

/// Newton iterations 1.. (the state holds iterate 0's), with the line search.
///
/// `b0` is the norm of the first right-hand side, the scale of the stopping test.
fn newton<L: SpringLaw>(
    law: &L,
    system: &mut System,
    h: f64,
    (settings, b0): (ImplicitSettings, f64),
    s: &mut Scratch,
    report: &mut SolveReport,
) {
    spring_pass(law, system, h, &mut s.springs);
    let mut r_norm = residual(system, h, &s.springs, &s.dv, &mut s.res, &mut s.partials);
    for _ in 1..settings.newton_iterations {
        if r_norm <= settings.cg_tolerance * b0 || r_norm == 0.0 {
            break;
        }
        for (b, r) in s.b.iter_mut().zip(&s.res) {
            *b = -*r;
        }
        s.sol.fill(DVec3::ZERO);
        report.record(solve(system, settings, s));
        let mut alpha = 1.0;
        let mut accepted = false;
        for _ in 0..=LINE_SEARCH_HALVINGS {
            for p in 0..s.dv.len() {
                s.z[p] = s.dv[p] + alpha * s.sol[p];
            }
            set_state(system, h, &s.x0, &s.v0, &s.z);
            spring_pass(law, system, h, &mut s.springs);
            let trial = residual(system, h, &s.springs, &s.z, &mut s.res, &mut s.partials);
            if trial < r_norm {
                r_norm = trial;
                s.dv.copy_from_slice(&s.z);
                accepted = true;
                break;
            }
            alpha *= 0.5;
        }
        if !accepted {
            set_state(system, h, &s.x0, &s.v0, &s.dv);
            break;
        }
    }
}

/// `v = v₀ + Δv`, `x = x₀ + h v` for the free particles.
fn set_state(system: &mut System, h: f64, x0: &[DVec3], v0: &[DVec3], dv: &[DVec3]) {
    let ps = &mut system.particles;
    for p in 0..dv.len() {
        if ps.inv_mass[p] != 0.0 {
            let v = v0[p] + dv[p];
            ps.velocity[p] = v;
            ps.position[p] = x0[p] + h * v;
        }
    }
}

/// The spring force on particle `p`, gathered in adjacency order, plus gravity and its
/// external force.
#[inline]
fn force_on(system: &System, springs: &[SpringTerm], p: usize) -> DVec3 {
    let adj = &system.adjacency;
    let mut f = DVec3::ZERO;
    for slot in adj.range(p) {
        f += adj.sign[slot] * springs[adj.spring[slot] as usize].force;
    }
    f + system.external_force(p)
}

/// `b = h (f + h K v₀)` on the free particles, 0 on the pinned ones.
fn linearised_rhs(system: &System, h: f64, springs: &[SpringTerm], v0: &[DVec3], b: &mut [DVec3]) {
    let ps = &system.particles;
    let adj = &system.adjacency;
    let body = |first: usize, chunk: &mut [DVec3]| {
        for (k, out) in chunk.iter_mut().enumerate() {
            let p = first + k;
            if ps.inv_mass[p] == 0.0 {
                *out = DVec3::ZERO;
                continue;
            }
            let mut kv = DVec3::ZERO;
            for slot in adj.range(p) {
                let t = &springs[adj.spring[slot] as usize];
                let w = v0[p] - v0[adj.other[slot] as usize];
                kv -= t.k_axial * t.u.dot(w) * t.u + t.k_cross * w;
            }
            *out = h * (force_on(system, springs, p) + h * kv);
        }
    };
    crate::stepper::kernels::for_each_chunk(b, DOT_CHUNK, body);
}

/// The Newton residual `r = M Δv − h f` (0 on pinned particles) and its norm.
fn residual(
    system: &System,
    h: f64,
    springs: &[SpringTerm],
    dv: &[DVec3],
    res: &mut [DVec3],
    partials: &mut [[f64; 2]],
) -> f64 {
    let ps = &system.particles;
    let sum = chunked(res, partials, |first, chunk, part| {
        let mut sq = 0.0;
        for (k, out) in chunk.iter_mut().enumerate() {
            let p = first + k;
            *out =
                if ps.inv_mass[p] == 0.0 { DVec3::ZERO } else { ps.mass[p] * dv[p] - h * force_on(system, springs, p) };
            sq += out.length_squared();
        }
        *part = [sq, 0.0];
    });
    sum[0].sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::alloc_count::{during, watch, watched_pool};

    /// After `prepare`, a step allocates nothing, with one and several Newton iterations, on
    /// one thread and on two.
    #[test]
    fn steps_allocate_nothing() {
        let _counting = watch();
        let sys = crate::scene::load("cloth-37x23").unwrap().build().unwrap();
        // The count covers every watched thread: the pools' threads get a moment to start (they
        // allocate as they do), and a pool another watching test just dropped to wind down
        // (its threads allocate as they exit). These pools are never dropped, for the same
        // reason.
        static POOLS: std::sync::OnceLock<[(usize, rayon::ThreadPool); 2]> = std::sync::OnceLock::new();
        let pools = POOLS.get_or_init(|| [(1, watched_pool(1)), (2, watched_pool(2))]);
        std::thread::sleep(std::time::Duration::from_millis(200));
        for (threads, pool) in pools {
            for newton_iterations in [1, 3] {
                let settings = ImplicitSettings { newton_iterations, ..ImplicitSettings::default() };
                let mut stepper = ImplicitEuler::new(settings);
                let mut s = sys.clone();
                stepper.prepare(&s, 1e-3).unwrap();
                pool.install(|| {
                    stepper.steps(&mut s, 1e-3, 2);
                    assert_eq!(during(|| stepper.step(&mut s, 1e-3)), 0, "{threads} threads, {newton_iterations}");
                    assert_eq!(during(|| stepper.steps(&mut s, 1e-3, 3)), 0, "{threads} threads, {newton_iterations}");
                });
            }
        }
    }

    #[test]
    fn check_names_the_bad_field() {
        let bad = [
            (ImplicitSettings { newton_iterations: 0, ..ImplicitSettings::default() }, "newton_iterations"),
            (ImplicitSettings { cg_tolerance: 0.0, ..ImplicitSettings::default() }, "cg_tolerance"),
            (ImplicitSettings { cg_tolerance: f64::NAN, ..ImplicitSettings::default() }, "cg_tolerance"),
            (ImplicitSettings { cg_max_iterations: 0, ..ImplicitSettings::default() }, "cg_max_iterations"),
        ];
        for (settings, field) in bad {
            let e = settings.check().unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        }
        assert!(ImplicitSettings::default().check().is_ok());
    }
}
