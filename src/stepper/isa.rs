//! The instruction sets the kernels may use, detected once per process.
//!
//! Every kernel with a vector form checks the CPU here, not with `is_x86_feature_detected!` at
//! its own site: [`Isa`] is the widest set a stepper lets its kernels use, and [`has_avx2`],
//! [`has_avx512f`] and [`has_prefetchw`] are what the kernels may use. The first call reads
//! CPUID; the answers are cached, so a check in a row loop costs one load.
//!
//! [`limit`] caps, for the whole process, the sets the kernels may use below what the CPU has
//! (`--isa plain|avx2|avx512` on the command line), so that one machine can run and time every
//! path. Steppers read the level when they are prepared: set it before.
//!
//! Every form of every kernel gives the same bits: the choice changes only the speed.

use std::sync::atomic::{AtomicU8, Ordering::Relaxed};

/// The widest instruction set a stepper's kernels may use: all give the same bits.
///
/// The per-spring and per-particle kernels (`kernels.rs`, `learnt_kernels.rs`) have
/// a plain and an AVX2 form; the grid stencil's stages ([`super::grid_stencil`]) have a
/// baseline, an AVX2 and an AVX-512F build: where the stepper's `Isa` is not [`Isa::Plain`],
/// the AVX-512F one on a CPU with AVX-512F (and [`limit`] allowing it), else the AVX2 one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub enum Isa {
    /// Plain scalar Rust (what the compiler vectorises for the baseline target).
    #[default]
    Plain,
    /// AVX2, four `f64` lanes.
    Avx2,
    /// AVX-512F with AVX2, eight `f64` lanes.
    Avx512,
}

impl Isa {
    /// The form the steppers choose on this CPU: [`Isa::Avx2`] where it has AVX2, else
    /// [`Isa::Plain`]. The per-spring and per-particle kernels are widest at AVX2 (a spring's
    /// division takes as long per lane on 8 lanes as on 4); the stencil, given `Avx2`, runs its
    /// AVX-512F builds where the CPU has them ([`Isa::widest`]).
    #[must_use]
    pub fn detect() -> Self {
        if has_avx2() {
            Isa::Avx2
        } else {
            Isa::Plain
        }
    }

    /// The widest set this CPU has.
    #[must_use]
    pub fn widest() -> Self {
        if has_avx512f() {
            Isa::Avx512
        } else {
            Isa::detect()
        }
    }

    /// Whether this set includes AVX2.
    #[must_use]
    pub fn has_avx2(self) -> bool {
        self >= Isa::Avx2
    }

    /// Whether this set includes AVX-512F.
    #[must_use]
    pub fn has_avx512f(self) -> bool {
        self >= Isa::Avx512
    }

    /// The name printed with a benchmark's machine: `plain`, `avx2` or `avx512f`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Isa::Plain => "plain",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512f",
        }
    }
}

/// Bits of the cached answers: set once the CPU has been read.
const KNOWN: u8 = 1;
const AVX2: u8 = 1 << 1;
const AVX512F: u8 = 1 << 2;
const PREFETCHW: u8 = 1 << 3;

/// The features the kernels may use: the CPU's, less what [`limit`] took away.
static CACHE: AtomicU8 = AtomicU8::new(0);

/// The features the kernels may use, read from the CPU on the first call.
#[inline]
fn features() -> u8 {
    match CACHE.load(Relaxed) {
        0 => {
            let found = read_features();
            CACHE.store(found, Relaxed);
            found
        }
        known => known,
    }
}

/// The levels as the command line's `--isa` names them, in [`Isa`]'s order.
pub const FLAG_NAMES: [&str; 3] = ["plain", "avx2", "avx512"];

/// The widest set this CPU has, whatever [`limit`] allows.
#[must_use]
pub fn cpu_widest() -> Isa {
    level_of(read_features())
}

fn level_of(features: u8) -> Isa {
    if features & AVX512F != 0 {
        Isa::Avx512
    } else if features & AVX2 != 0 {
        Isa::Avx2
    } else {
        Isa::Plain
    }
}

/// Lets the kernels of this process use the sets up to `isa` from now on (`None`: all that the
/// CPU has), and returns the level now in force. Steppers read it when they are prepared.
///
/// # Errors
///
/// [`crate::Error::Invalid`] naming `isa` where the CPU lacks the set asked for.
pub fn limit(isa: Option<Isa>) -> crate::Result<Isa> {
    let cpu = read_features();
    let widest = level_of(cpu);
    let cap = isa.unwrap_or(widest);
    if cap > widest {
        let names = &FLAG_NAMES[..=widest as usize];
        return Err(crate::Error::invalid(
            "isa",
            FLAG_NAMES[cap as usize],
            format!("this CPU has {} at most (accepted here: auto, {})", FLAG_NAMES[widest as usize], names.join(", ")),
        ));
    }
    let mut allowed = cpu;
    if cap < Isa::Avx512 {
        allowed &= !AVX512F;
    }
    if cap < Isa::Avx2 {
        allowed &= !AVX2;
    }
    CACHE.store(allowed, Relaxed);
    Ok(cap)
}

#[cold]
#[inline(never)]
fn read_features() -> u8 {
    let mut found = KNOWN;
    #[cfg(target_arch = "x86_64")]
    {
        let avx2 = std::arch::is_x86_feature_detected!("avx2");
        if avx2 {
            found |= AVX2;
        }
        // The stencil's AVX-512F builds enable AVX2 too.
        if avx2 && std::arch::is_x86_feature_detected!("avx512f") {
            found |= AVX512F;
        }
        if cpuid_prefetchw() {
            found |= PREFETCHW;
        }
    }
    found
}

/// Whether the CPU has PREFETCHW (CPUID 8000_0001h, ECX bit 8), which
/// `is_x86_feature_detected!` does not name on stable Rust.
#[cfg(target_arch = "x86_64")]
fn cpuid_prefetchw() -> bool {
    // Leaf 8000_0000h gives the highest extended leaf.
    use std::arch::x86_64::__cpuid;
    __cpuid(0x8000_0000).eax >= 0x8000_0001 && __cpuid(0x8000_0001).ecx & (1 << 8) != 0
}

/// Whether the kernels may use AVX2: the CPU has it and [`limit`] allows it.
#[inline]
#[must_use]
pub fn has_avx2() -> bool {
    features() & AVX2 != 0
}

/// Whether the kernels may use AVX-512F (and AVX2, which every such CPU has): the CPU has it
/// and [`limit`] allows it.
#[inline]
#[must_use]
pub fn has_avx512f() -> bool {
    features() & AVX512F != 0
}

/// Whether the CPU has PREFETCHW (a prefetch for writing).
#[inline]
#[must_use]
pub fn has_prefetchw() -> bool {
    features() & PREFETCHW != 0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cached answers are the standard library's, and the levels nest.
    #[test]
    fn the_cached_features_are_the_cpus() {
        #[cfg(target_arch = "x86_64")]
        {
            let avx2 = std::arch::is_x86_feature_detected!("avx2");
            assert_eq!(has_avx2(), avx2);
            assert_eq!(has_avx512f(), avx2 && std::arch::is_x86_feature_detected!("avx512f"));
        }
        assert_eq!(Isa::detect().has_avx2(), has_avx2());
        assert_eq!(Isa::widest().has_avx512f(), has_avx512f());
        assert!(Isa::detect() <= Isa::Avx2 && Isa::detect() <= Isa::widest());
        assert!(!Isa::Plain.has_avx2() && Isa::Avx2.has_avx2() && !Isa::Avx2.has_avx512f());
        assert!(Isa::Avx512.has_avx2() && Isa::Avx512.has_avx512f());
    }

    /// The CPUID bit read for PREFETCHW is the one Linux reports as `3dnowprefetch`.
    #[cfg(all(target_arch = "x86_64", target_os = "linux"))]
    #[test]
    fn prefetchw_detection_agrees_with_the_kernel() {
        let Ok(cpuinfo) = std::fs::read_to_string("/proc/cpuinfo") else { return };
        let Some(flags) = cpuinfo.lines().find(|l| l.starts_with("flags")) else { return };
        let kernel = flags.split_whitespace().any(|f| f == "3dnowprefetch");
        assert_eq!(has_prefetchw(), kernel, "CPUID 8000_0001h ECX bit 8 against /proc/cpuinfo");
        assert_eq!(has_prefetchw(), kernel, "the cached answer");
    }
}
