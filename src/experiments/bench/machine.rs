//! The machine a benchmark runs on.

/// The machine a benchmark runs on, so that results from several machines can be told apart.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Machine {
    /// The CPU's model name (`model name` in Linux's `/proc/cpuinfo`), or `unknown`.
    pub cpu: String,
    /// Logical CPUs this process may run on ([`std::thread::available_parallelism`]).
    pub logical_cpus: usize,
    /// The widest kernels the steppers run here: `avx512f`, `avx2` or `plain`.
    pub kernels: &'static str,
    /// regcloth's version.
    pub version: &'static str,
}

impl Machine {
    /// This machine.
    #[must_use]
    pub fn detect() -> Self {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|text| Self::model_name(&text))
            .unwrap_or_else(|| "unknown".to_owned());
        let logical_cpus = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
        Machine { cpu, logical_cpus, kernels: Self::kernels(), version: env!("CARGO_PKG_VERSION") }
    }

    /// The first `model name` of a `/proc/cpuinfo` text, its spaces collapsed.
    #[must_use]
    pub fn model_name(cpuinfo: &str) -> Option<String> {
        let line = cpuinfo.lines().find(|l| l.starts_with("model name"))?;
        let (_, name) = line.split_once(':')?;
        let name = name.split_whitespace().collect::<Vec<_>>().join(" ");
        (!name.is_empty()).then_some(name)
    }

    /// The widest kernels the steppers pick on this CPU (as `Isa::detect` and the stencil's
    /// AVX-512F stages do).
    fn kernels() -> &'static str {
        crate::stepper::Isa::widest().name()
    }
}

impl std::fmt::Display for Machine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}, {} logical CPUs, {} kernels, regcloth {}",
            self.cpu, self.logical_cpus, self.kernels, self.version
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cpu_model_is_the_first_model_name_of_cpuinfo() {
        let cpuinfo = "processor\t: 0\nvendor_id\t: GenuineIntel\nmodel name\t: Intel(R)  Xeon(R)   Gold 6338 CPU\n\
                       processor\t: 1\nmodel name\t: Other\n";
        assert_eq!(Machine::model_name(cpuinfo).as_deref(), Some("Intel(R) Xeon(R) Gold 6338 CPU"));
        assert_eq!(Machine::model_name("processor\t: 0\nmodel name\t:   \n"), None);
        assert_eq!(Machine::model_name("Hardware\t: BCM2835\n"), None);
        let here = Machine::detect();
        assert!(here.logical_cpus >= 1 && !here.cpu.is_empty(), "{here}");
    }
}
