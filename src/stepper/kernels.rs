//! Fast kernels of the mass-spring steppers, and the layouts they read.
//!
//! Every kernel here evaluates the reference formula [`forces::spring_force`] with the same
//! operations in the same order as the simple paths ([`System::spring_forces_into`] and
//! [`super::SimpleSemiImplicitEuler`]), so the fast steppers are **bit-identical** to them,
//! and bit-identical whatever the number of threads: every per-particle sum runs over the
//! particle's springs in the fixed adjacency order, and no sum is shared between threads.
//!
//! Two ways to get the spring forces of a step, both exact:
//!
//! * **per spring** ([`spring_pass`] then [`gather_signed`]): each spring's force on its `i` is
//!   computed once into a per-spring buffer, then each particle sums `±F[s]` over its springs
//!   in adjacency order. Half the arithmetic (a spring costs one square root and three
//!   divisions, which bound the step), but 48 more bytes of memory traffic per spring: the
//!   fastest while the buffer stays in cache.
//! * **per particle** ([`gather_twice`]): each particle evaluates its springs itself, from its
//!   own side. Each spring is computed twice, but nothing goes through memory except the
//!   particles and an 8-byte neighbour entry per spring end: the fastest once the scene no
//!   longer fits in cache.
//!
//! Why the per-particle evaluation is exact: for a spring `(i, j)` seen from `j`, the
//! reference adds `−1 · f(x_i, x_j, v_i, v_j)`. Evaluating `f(x_j, x_i, v_j, v_i)` instead
//! negates `d` and the relative velocity exactly, leaves `|d|`, `1/|d|` and the closing speed
//! unchanged (their products are of two negated factors) and negates `u = d · (1/|d|)`, so it
//! gives the same bits.
//!
//! Parallelism: [`for_each_chunk2`] splits an array into fixed chunks and runs them on the
//! current rayon pool (a bench installs a pool of N threads). Scenes smaller than one chunk,
//! and pools of one thread, run as a plain loop.

use crate::error::{Error, Result};
use crate::forces;
use crate::system::{Springs, System};
use glam::DVec3;
use rayon::prelude::*;
use std::collections::HashMap;

/// Particles per parallel task.
pub const PARTICLE_CHUNK: usize = 2048;
/// Springs per parallel task of the per-spring pass.
pub const SPRING_CHUNK: usize = 8192;

/// The parameters shared by a class of springs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SpringClass {
    /// Rest length L, m.
    pub rest_length: f64,
    /// Stiffness k, N/m.
    pub stiffness: f64,
    /// Damping c, N·s/m.
    pub damping: f64,
}

/// The distinct `(L, k, c)` triples of a spring set, and the class of every spring.
///
/// A cloth has three classes (structural, shear, bend rest lengths), so the kernels read a
/// 4-byte class index per spring from memory instead of 24 bytes of parameters.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SpringClasses {
    /// The distinct parameter triples, in order of first appearance.
    pub classes: Vec<SpringClass>,
    /// Class index of every spring.
    pub of_spring: Vec<u32>,
}

impl SpringClasses {
    /// Groups the springs by their exact parameter bits.
    #[must_use]
    pub fn build(springs: &Springs) -> Self {
        let mut index: HashMap<[u64; 3], u32> = HashMap::new();
        let mut out = SpringClasses { classes: Vec::new(), of_spring: Vec::with_capacity(springs.len()) };
        for s in 0..springs.len() {
            let class = SpringClass {
                rest_length: springs.rest_length[s],
                stiffness: springs.stiffness[s],
                damping: springs.damping[s],
            };
            let key = [class.rest_length.to_bits(), class.stiffness.to_bits(), class.damping.to_bits()];
            let next = out.classes.len() as u32;
            let c = *index.entry(key).or_insert_with(|| {
                out.classes.push(class);
                next
            });
            out.of_spring.push(c);
        }
        out
    }
}

/// One spring end seen from a particle: the other particle and the spring's class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(C)]
pub struct Neighbour {
    /// The other particle of the spring.
    pub other: u32,
    /// Index into [`SpringClasses::classes`].
    pub class: u32,
}

/// Everything the fast kernels read besides the particle state, built once per `prepare`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepLayout {
    /// The spring classes.
    pub classes: SpringClasses,
    /// Per particle `p`, `neighbours[offsets[p]..offsets[p + 1]]` in adjacency order.
    pub neighbours: Vec<Neighbour>,
    /// Spring index of every adjacency entry, with the sign in the top bit (set: `p` is the
    /// spring's `j`, the force is `−F[s]`).
    pub signed_spring: Vec<u32>,
    /// The form of the kernels to run.
    pub isa: Isa,
}

/// Top bit of [`StepLayout::signed_spring`].
pub const SIGN_BIT: u32 = 1 << 31;

impl StepLayout {
    /// Builds the layout of `system`. Fails if the system has 2³¹ springs or more.
    pub fn build(system: &System) -> Result<Self> {
        let sp = &system.springs;
        if sp.len() >= SIGN_BIT as usize {
            return Err(Error::invalid("springs", sp.len(), "at most 2^31 - 1 springs are supported"));
        }
        let classes = SpringClasses::build(sp);
        let adj = &system.adjacency;
        let mut neighbours = Vec::with_capacity(adj.spring.len());
        let mut signed_spring = Vec::with_capacity(adj.spring.len());
        for slot in 0..adj.spring.len() {
            let s = adj.spring[slot];
            neighbours.push(Neighbour { other: adj.other[slot], class: classes.of_spring[s as usize] });
            signed_spring.push(if adj.sign[slot] < 0.0 { s | SIGN_BIT } else { s });
        }
        Ok(StepLayout { classes, neighbours, signed_spring, isa: Isa::detect() })
    }
}

/// Semi-implicit Euler update of one free particle from its summed spring force, bit for bit
/// the reference's: `v ← v + (Δt w)((f + m g) + f_ext)`, then `x ← x + Δt v`.
///
/// Returns the new `(x, v)`.
#[must_use]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn kick_drift(
    x: DVec3,
    v: DVec3,
    spring_force: DVec3,
    mass: f64,
    inv_mass: f64,
    external_force: DVec3,
    gravity: DVec3,
    dt: f64,
) -> (DVec3, DVec3) {
    let f = spring_force + mass * gravity + external_force;
    let v1 = v + dt * inv_mass * f;
    (x + dt * v1, v1)
}

/// [`forces::spring_force`] with the parameters of a spring class.
#[must_use]
#[inline(always)]
fn spring_force_of(xi: DVec3, xj: DVec3, vi: DVec3, vj: DVec3, c: SpringClass) -> DVec3 {
    forces::spring_force(xi, xj, vi, vj, c.rest_length, c.stiffness, c.damping)
}

/// Which form of the kernels runs (see [`super::isa`]): all give the same bits.
pub use super::isa::Isa;

/// Lanes of the vector kernels: four f64 fill one AVX2 register. A spring costs one square
/// root and one division, and this machine's divider takes the same time per element for
/// 2, 4 or 8 lanes, so wider vectors would not help these gathers.
pub const LANES: usize = 4;

/// Per-spring forces on each spring's `i`, in structure-of-arrays form (N, per axis).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SpringForces {
    /// x components.
    pub x: Vec<f64>,
    /// y components.
    pub y: Vec<f64>,
    /// z components.
    pub z: Vec<f64>,
}

impl SpringForces {
    /// Resizes to `n` springs (zeros).
    pub fn resize(&mut self, n: usize) {
        for a in [&mut self.x, &mut self.y, &mut self.z] {
            a.clear();
            a.resize(n, 0.0);
        }
    }

    /// Number of springs.
    #[must_use]
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Force of spring `s` on its `i`.
    #[must_use]
    #[inline(always)]
    pub fn get(&self, s: usize) -> DVec3 {
        DVec3::new(self.x[s], self.y[s], self.z[s])
    }
}

/// Sum of the spring forces on a particle at `(xp, vp)`, each spring evaluated from its side,
/// over its neighbours in adjacency order (the per-particle method), one
/// [`forces::spring_force`] per neighbour.
#[must_use]
#[inline(always)]
pub fn gather_twice_plain(
    xp: DVec3,
    vp: DVec3,
    neighbours: &[Neighbour],
    x: &[DVec3],
    v: &[DVec3],
    classes: &[SpringClass],
) -> DVec3 {
    let mut sum = DVec3::ZERO;
    for nb in neighbours {
        let q = nb.other as usize;
        sum += spring_force_of(xp, x[q], vp, v[q], classes[nb.class as usize]);
    }
    sum
}

/// [`gather_twice_plain`] in the form `isa` selects (both forms give the same bits).
#[must_use]
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn gather_twice(
    isa: Isa,
    xp: DVec3,
    vp: DVec3,
    neighbours: &[Neighbour],
    x: &[DVec3],
    v: &[DVec3],
    classes: &[SpringClass],
) -> DVec3 {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a set with AVX2 is only chosen when the CPU has it (`Isa::detect`, `Isa::widest`).
        Isa::Avx2 | Isa::Avx512 => unsafe { avx2::gather_twice(xp, vp, neighbours, x, v, classes) },
        _ => gather_twice_plain(xp, vp, neighbours, x, v, classes),
    }
}

/// Sum of `±F[s]` over a particle's signed spring entries, in adjacency order (the gather of
/// the per-spring method): the reference's `Σ sign · f`.
#[must_use]
#[inline(always)]
pub fn gather_signed(signed_spring: &[u32], f: &SpringForces) -> DVec3 {
    let mut sum = DVec3::ZERO;
    for &e in signed_spring {
        let sign = if e & SIGN_BIT != 0 { -1.0 } else { 1.0 };
        sum += sign * f.get((e & !SIGN_BIT) as usize);
    }
    sum
}

/// Forces of springs `first..first + fx.len()` on their particle `i`, into `(fx, fy, fz)`: one
/// [`forces::spring_force`] per spring (the plain form of
/// [`spring_pass`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn spring_pass_plain(
    first: usize,
    fx: &mut [f64],
    fy: &mut [f64],
    fz: &mut [f64],
    springs: &Springs,
    classes: &SpringClasses,
    x: &[DVec3],
    v: &[DVec3],
) {
    let n = fx.len();
    let (ii, jj) = (&springs.i[first..first + n], &springs.j[first..first + n]);
    let cc = &classes.of_spring[first..first + n];
    for k in 0..n {
        let (i, j) = (ii[k] as usize, jj[k] as usize);
        let f = spring_force_of(x[i], x[j], v[i], v[j], classes.classes[cc[k] as usize]);
        (fx[k], fy[k], fz[k]) = (f.x, f.y, f.z);
    }
}

/// [`spring_pass_plain`] in the form `isa` selects (both forms give the same bits).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn spring_pass(
    isa: Isa,
    first: usize,
    fx: &mut [f64],
    fy: &mut [f64],
    fz: &mut [f64],
    springs: &Springs,
    classes: &SpringClasses,
    x: &[DVec3],
    v: &[DVec3],
) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a set with AVX2 is only chosen when the CPU has it (`Isa::detect`, `Isa::widest`).
        Isa::Avx2 | Isa::Avx512 => unsafe { avx2::spring_pass(first, fx, fy, fz, springs, classes, x, v) },
        _ => spring_pass_plain(first, fx, fy, fz, springs, classes, x, v),
    }
}

/// The AVX2 kernels: [`forces::spring_force`] on four springs at once, with the scalar
/// formula's operations in its order (IEEE square root, division, multiplication and
/// addition are exact per lane, and nothing is fused), so every lane gives the scalar bits.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::needless_range_loop)] // lane loops read clearer with the lane index
mod avx2 {
    use super::{spring_force_of, Neighbour, SpringClass, SpringClasses, LANES};
    use crate::system::Springs;
    use glam::DVec3;
    use std::arch::x86_64::*;

    /// `−(k (|d| − L) + c dv·u) u` with `u = d · (1/|d|)`, per lane.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn force4(
        dx: __m256d,
        dy: __m256d,
        dz: __m256d,
        dvx: __m256d,
        dvy: __m256d,
        dvz: __m256d,
        rest: __m256d,
        k: __m256d,
        c: __m256d,
    ) -> [__m256d; 3] {
        let len = _mm256_sqrt_pd(_mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
            _mm256_mul_pd(dz, dz),
        ));
        let inv = _mm256_div_pd(_mm256_set1_pd(1.0), len);
        let (ux, uy, uz) = (_mm256_mul_pd(dx, inv), _mm256_mul_pd(dy, inv), _mm256_mul_pd(dz, inv));
        let elongation = _mm256_sub_pd(len, rest);
        let closing =
            _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(dvx, ux), _mm256_mul_pd(dvy, uy)), _mm256_mul_pd(dvz, uz));
        let s = _mm256_add_pd(_mm256_mul_pd(k, elongation), _mm256_mul_pd(c, closing));
        let s = _mm256_xor_pd(s, _mm256_set1_pd(-0.0)); // exact negation
        [_mm256_mul_pd(s, ux), _mm256_mul_pd(s, uy), _mm256_mul_pd(s, uz)]
    }

    #[inline(always)]
    unsafe fn lanes(a: [f64; LANES]) -> __m256d {
        _mm256_setr_pd(a[0], a[1], a[2], a[3])
    }

    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn spring_pass(
        first: usize,
        fx: &mut [f64],
        fy: &mut [f64],
        fz: &mut [f64],
        springs: &Springs,
        classes: &SpringClasses,
        x: &[DVec3],
        v: &[DVec3],
    ) {
        let n = fx.len().min(fy.len()).min(fz.len());
        let (ii, jj) = (&springs.i[first..first + n], &springs.j[first..first + n]);
        let cc = &classes.of_spring[first..first + n];
        let table = &classes.classes;
        let full = n - n % LANES;
        for k in (0..full).step_by(LANES) {
            let mut d = [[0.0; LANES]; 3];
            let mut dv = [[0.0; LANES]; 3];
            let mut par = [[0.0; LANES]; 3];
            for l in 0..LANES {
                let (i, j) = (ii[k + l] as usize, jj[k + l] as usize);
                let (xi, xj, vi, vj) = (x[i], x[j], v[i], v[j]);
                (d[0][l], d[1][l], d[2][l]) = (xi.x - xj.x, xi.y - xj.y, xi.z - xj.z);
                (dv[0][l], dv[1][l], dv[2][l]) = (vi.x - vj.x, vi.y - vj.y, vi.z - vj.z);
                let c = table[cc[k + l] as usize];
                (par[0][l], par[1][l], par[2][l]) = (c.rest_length, c.stiffness, c.damping);
            }
            let f = force4(
                lanes(d[0]),
                lanes(d[1]),
                lanes(d[2]),
                lanes(dv[0]),
                lanes(dv[1]),
                lanes(dv[2]),
                lanes(par[0]),
                lanes(par[1]),
                lanes(par[2]),
            );
            _mm256_storeu_pd(fx.as_mut_ptr().add(k), f[0]);
            _mm256_storeu_pd(fy.as_mut_ptr().add(k), f[1]);
            _mm256_storeu_pd(fz.as_mut_ptr().add(k), f[2]);
        }
        super::spring_pass_plain(
            first + full,
            &mut fx[full..n],
            &mut fy[full..n],
            &mut fz[full..n],
            springs,
            classes,
            x,
            v,
        );
    }

    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn gather_twice(
        xp: DVec3,
        vp: DVec3,
        neighbours: &[Neighbour],
        x: &[DVec3],
        v: &[DVec3],
        classes: &[SpringClass],
    ) -> DVec3 {
        let (xpx, xpy, xpz) = (_mm256_set1_pd(xp.x), _mm256_set1_pd(xp.y), _mm256_set1_pd(xp.z));
        let (vpx, vpy, vpz) = (_mm256_set1_pd(vp.x), _mm256_set1_pd(vp.y), _mm256_set1_pd(vp.z));
        let mut sum = DVec3::ZERO;
        let mut groups = neighbours.chunks_exact(LANES);
        for g in &mut groups {
            let mut q = [[0.0; LANES]; 3];
            let mut w = [[0.0; LANES]; 3];
            let mut par = [[0.0; LANES]; 3];
            for l in 0..LANES {
                let (xq, vq) = (x[g[l].other as usize], v[g[l].other as usize]);
                (q[0][l], q[1][l], q[2][l]) = (xq.x, xq.y, xq.z);
                (w[0][l], w[1][l], w[2][l]) = (vq.x, vq.y, vq.z);
                let c = classes[g[l].class as usize];
                (par[0][l], par[1][l], par[2][l]) = (c.rest_length, c.stiffness, c.damping);
            }
            let f = force4(
                _mm256_sub_pd(xpx, lanes(q[0])),
                _mm256_sub_pd(xpy, lanes(q[1])),
                _mm256_sub_pd(xpz, lanes(q[2])),
                _mm256_sub_pd(vpx, lanes(w[0])),
                _mm256_sub_pd(vpy, lanes(w[1])),
                _mm256_sub_pd(vpz, lanes(w[2])),
                lanes(par[0]),
                lanes(par[1]),
                lanes(par[2]),
            );
            let mut out = [[0.0; LANES]; 3];
            for a in 0..3 {
                _mm256_storeu_pd(out[a].as_mut_ptr(), f[a]);
            }
            // The sum stays sequential, in adjacency order, as in the reference.
            for l in 0..LANES {
                sum += DVec3::new(out[0][l], out[1][l], out[2][l]);
            }
        }
        for nb in groups.remainder() {
            let q = nb.other as usize;
            sum += spring_force_of(xp, x[q], vp, v[q], classes[nb.class as usize]);
        }
        sum
    }
}

/// Runs `body(first, a, b, c)` over matching chunks of `chunk` elements of three arrays.
#[inline]
pub fn for_each_chunk3<A: Send, B: Send, C: Send>(
    a: &mut [A],
    b: &mut [B],
    c: &mut [C],
    chunk: usize,
    body: impl Fn(usize, &mut [A], &mut [B], &mut [C]) + Sync,
) {
    if a.len() <= chunk || rayon::current_num_threads() == 1 {
        body(0, a, b, c);
    } else {
        a.par_chunks_mut(chunk)
            .zip(b.par_chunks_mut(chunk))
            .zip(c.par_chunks_mut(chunk))
            .enumerate()
            .for_each(|(k, ((a, b), c))| body(k * chunk, a, b, c));
    }
}

/// Runs `body(first_index, a_chunk, b_chunk)` over matching chunks of `chunk` elements of `a`
/// and `b`, on the current rayon pool, or as a plain loop when there is one chunk or one
/// thread. Each element belongs to exactly one chunk, so results do not depend on scheduling.
#[inline]
pub fn for_each_chunk2<A: Send, B: Send>(
    a: &mut [A],
    b: &mut [B],
    chunk: usize,
    body: impl Fn(usize, &mut [A], &mut [B]) + Sync,
) {
    debug_assert_eq!(a.len(), b.len());
    if a.len() <= chunk || rayon::current_num_threads() == 1 {
        body(0, a, b);
    } else {
        a.par_chunks_mut(chunk).zip(b.par_chunks_mut(chunk)).enumerate().for_each(|(c, (a, b))| body(c * chunk, a, b));
    }
}

/// [`for_each_chunk2`] over one array.
#[inline]
pub fn for_each_chunk<A: Send>(a: &mut [A], chunk: usize, body: impl Fn(usize, &mut [A]) + Sync) {
    if a.len() <= chunk || rayon::current_num_threads() == 1 {
        body(0, a);
    } else {
        a.par_chunks_mut(chunk).enumerate().for_each(|(c, a)| body(c * chunk, a));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene;

    #[test]
    fn cloth_has_three_spring_classes() {
        let sys = scene::load("warp-cloth-32").unwrap().build().unwrap();
        let c = SpringClasses::build(&sys.springs);
        assert_eq!(c.classes.len(), 3);
        for s in 0..sys.springs.len() {
            let k = c.classes[c.of_spring[s] as usize];
            assert_eq!(k.rest_length, sys.springs.rest_length[s]);
            assert_eq!(k.stiffness, sys.springs.stiffness[s]);
            assert_eq!(k.damping, sys.springs.damping[s]);
        }
    }

    #[test]
    fn every_kernel_equals_the_reference_forces_bit_for_bit() {
        let mut sys = scene::load("cloth-9x7").unwrap().build().unwrap();
        // A non-trivial state: perturb positions and velocities deterministically.
        for p in 0..sys.len() {
            let t = p as f64;
            sys.particles.position[p] += 0.01 * DVec3::new((t * 0.7).sin(), (t * 1.3).cos(), (t * 0.4).sin());
            sys.particles.velocity[p] = DVec3::new((t * 0.9).cos(), (t * 0.2).sin(), (t * 1.7).cos());
        }
        let layout = StepLayout::build(&sys).unwrap();
        let mut reference = vec![DVec3::ZERO; sys.len()];
        sys.spring_forces_into(&mut reference);
        let (x, v) = (&sys.particles.position, &sys.particles.velocity);
        let bits = |f: DVec3| f.to_array().map(f64::to_bits);
        let mut isas = vec![Isa::Plain];
        if Isa::detect() != Isa::Plain {
            isas.push(Isa::detect());
        }
        for isa in isas {
            let mut f = SpringForces::default();
            f.resize(sys.springs.len());
            spring_pass(isa, 0, &mut f.x, &mut f.y, &mut f.z, &sys.springs, &layout.classes, x, v);
            for p in 0..sys.len() {
                let r = sys.adjacency.range(p);
                let a = gather_twice(isa, x[p], v[p], &layout.neighbours[r.clone()], x, v, &layout.classes.classes);
                let b = gather_signed(&layout.signed_spring[r], &f);
                assert_eq!(bits(a), bits(reference[p]), "{isa:?} per particle, particle {p}");
                assert_eq!(bits(b), bits(reference[p]), "{isa:?} per spring, particle {p}");
            }
        }
    }
}
