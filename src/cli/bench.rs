//! `regcloth bench`: time the steppers on the benchmark scenes.
//!
//! Prints the machine (`bench::Machine`), then a table, or with `--json` one JSON object per
//! case (one line each, with the machine in its `machine` field). See
//! `regcloth::experiments::bench` for what is timed and how.

use super::progress::Progress;
use clap::builder::TypedValueParser;
use regcloth::experiments::bench::{self, Method, Timing};
use regcloth::stepper::StageTimes;

/// Arguments of `regcloth bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenes, comma-separated (built-in names or scene files). Default: warp-cloth-32,
    /// warp-cloth-64, warp-cloth-128, cloth-256x256, cloth-512x512, cloth-1024x1024
    /// (with --quick: warp-cloth-32, warp-cloth-64).
    #[arg(long, value_delimiter = ',')]
    scenes: Vec<String>,
    /// Methods, comma-separated: any stepper below. Default: msm-semi-implicit,
    /// learnt-averaged, learnt-superposed.
    #[arg(long, value_delimiter = ',', value_parser = methods())]
    methods: Vec<Method>,
    /// Thread counts, comma-separated; `all` is every available core. Default: 1,all.
    #[arg(long, value_delimiter = ',')]
    threads: Vec<String>,
    /// Samples per case; the reported time is their median (default 15, 3 with --quick).
    #[arg(long)]
    samples: Option<usize>,
    /// Rounds over all the cases (default 1). With N > 1 every case runs once per round, round
    /// after round, and its result gathers the samples of all its rounds (`rounds` and
    /// `round_ms_per_step` in --json), and `speedup` and `vs msm` are the median over the
    /// rounds of each round's ratio: a host whose load changes from minute to minute then
    /// disturbs one round of a case, not all its samples. The table comes at the end, with a
    /// progress bar meanwhile.
    #[arg(long)]
    rounds: Option<usize>,
    /// Shortest sample, ms (default 50, 5 with --quick).
    #[arg(long)]
    min_sample_ms: Option<f64>,
    /// Few samples on the small scenes only (what CI runs).
    #[arg(long)]
    quick: bool,
    /// One JSON object per case instead of a table, each with the machine it ran on (CPU,
    /// logical CPUs, kernels, version)
    #[arg(long)]
    json: bool,
    /// Also measure the bounds of a step: the memory bandwidth (a large copy), the divider (a
    /// square root and a division per spring) and the caches' read and write bandwidth (buffers
    /// of 16 to 256 KiB, the sizes of the spring rings), and print them; on one thread, and on
    /// the most threads asked for at once (`at_once` in --json), with what those threads give
    /// together over one.
    #[arg(long)]
    bandwidth: bool,
    /// Check every step's state as `simulate` does (non-finite values, speed, stretch), with
    /// bounds no state reaches, so the times include the check
    #[arg(long)]
    guarded: bool,
    /// Also time each stage of a stencil step (load, springs, gather, update, check, and the
    /// threads' wait for each other between steps) in one more sample, and print where the
    /// step's time goes, block by block where several threads step it, and where each learnt
    /// step's extra time over the reference goes (`stage_ms_per_step` and
    /// `block_stage_ms_per_step` in --json)
    #[arg(long)]
    stages: bool,
    #[command(flatten)]
    isa: crate::cli::isa_arg::IsaArg,
}

/// Buffers of `--bandwidth`'s cache measurement, KiB: inside the L1 cache, and the sizes of the
/// stencil's spring rings at 128 wide (62 KiB for the reference, 124 for the superposed and 249
/// for the averaged assembly), which sit in the L2.
const CACHE_BUFFERS_KIB: [usize; 4] = [16, 64, 128, 256];

fn parse_threads(list: &[String]) -> anyhow::Result<Vec<usize>> {
    let all = bench::all_threads();
    let mut out = Vec::new();
    let defaults = ["1".to_owned(), "all".to_owned()];
    for t in if list.is_empty() { &defaults[..] } else { list } {
        let n = if t == "all" {
            all
        } else {
            match t.parse::<usize>() {
                Ok(n) if n >= 1 => n,
                _ => anyhow::bail!("invalid --threads = {t}: expected a positive integer or `all`"),
            }
        };
        if !out.contains(&n) {
            out.push(n);
        }
    }
    Ok(out)
}

/// Runs `regcloth bench`.
pub fn run(args: Args) -> anyhow::Result<()> {
    args.isa.apply()?;
    let mut timing = if args.quick { Timing::quick() } else { Timing::default() };
    if let Some(s) = args.samples {
        timing.samples = s;
    }
    if let Some(ms) = args.min_sample_ms {
        timing.min_sample_ms = ms;
    }
    if let Some(n) = args.rounds {
        timing.rounds = n;
    }
    timing.guarded = args.guarded;
    timing.stages = args.stages;
    timing.check()?;
    let scenes: Vec<String> = if !args.scenes.is_empty() {
        args.scenes.clone()
    } else if args.quick {
        bench::QUICK_SCENES.iter().map(|s| (*s).to_owned()).collect()
    } else {
        bench::DEFAULT_SCENES.iter().map(|s| (*s).to_owned()).collect()
    };
    for s in &scenes {
        // Fail on a bad name or field before the table starts.
        regcloth::scene::load(s)
            .and_then(|spec| spec.build())
            .map_err(|e| anyhow::Error::from(e).context(format!("--scenes {s}")))?;
    }
    let methods = if args.methods.is_empty() { Method::DEFAULT.to_vec() } else { args.methods.clone() };
    let threads = parse_threads(&args.threads)?;
    let machine = bench::Machine::detect();
    if !args.json {
        out!("machine: {machine}");
    }
    if args.bandwidth {
        print_bounds(&threads, &machine, args.json)?;
    }
    if !args.json {
        if args.guarded {
            out!("guarded: every step's state is checked as `simulate` checks it (non-finite values, speed, stretch)");
        }
        out!(
            "{:<17} {:<22} {:<12} {:>3} {:>9} {:>9} {:>11} {:>10} {:>11} {:>13} {:>7} {:>7} {:>7}",
            "scene",
            "method",
            "strategy",
            "thr",
            "particles",
            "springs",
            "ms/step",
            "min",
            "ms/frame",
            "springs/s",
            "speedup",
            "vs msm",
            "min vs"
        );
    }
    let cases = bench::cases(&scenes, &methods, &threads);
    let mut table = Table { machine, one_thread: Vec::new(), reference: Vec::new(), staged: Vec::new() };
    if timing.rounds == 1 {
        // One round: each case as soon as it is timed.
        for case in &cases {
            table.emit(bench::run_case(case, &timing)?, args.json)?;
        }
    } else {
        let mut progress = Progress::new("bench", (cases.len() * timing.rounds) as u64);
        let results = bench::run_cases(&cases, &timing, |k| progress.set(k as u64))?;
        progress.finish();
        for r in results {
            table.emit(r, args.json)?;
        }
    }
    let staged = table.staged;
    if !staged.is_empty() {
        print_stages(&staged)?;
        print_block_stages(&staged)?;
        print_stage_excess(&staged)?;
    }
    Ok(())
}

/// Measures and prints what bounds a step ([`bench::Bounds`]): on one thread, and on the
/// largest thread count of `threads` at once where that is more than one.
fn print_bounds(threads: &[usize], machine: &bench::Machine, json: bool) -> anyhow::Result<()> {
    let cache_bytes = CACHE_BUFFERS_KIB.map(|kib| kib << 10);
    let one = bench::Bounds::measure(1, &cache_bytes);
    let most = threads.iter().copied().max().unwrap_or(1);
    let many = (most > 1).then(|| bench::Bounds::measure(most, &cache_bytes));
    if json {
        let object = |b: &bench::Bounds| {
            let cache: Vec<_> = b
                .cache
                .iter()
                .map(|c| {
                    serde_json::json!({
                        "buffer_bytes": c.buffer_bytes,
                        "read_bytes_per_s": c.read_bytes_per_s,
                        "write_bytes_per_s": c.write_bytes_per_s,
                    })
                })
                .collect();
            serde_json::json!({
                "threads": b.threads,
                "memory_copy_bytes_per_s": b.memory_copy_bytes_per_s,
                "buffer_bytes": bench::Bounds::COPY_BYTES,
                "sqrt_div_ns_per_spring": b.sqrt_div_seconds * 1e9,
                "cache": cache,
            })
        };
        let mut bounds = object(&one);
        bounds["at_once"] = many.as_ref().map_or(serde_json::Value::Null, object);
        bounds["machine"] = serde_json::json!(machine);
        out!("{bounds}");
        return Ok(());
    }
    let cells = |b: &bench::Bounds| -> Vec<String> {
        b.cache
            .iter()
            .map(|c| {
                format!(
                    "{} KiB {:.0} / {:.0}",
                    c.buffer_bytes >> 10,
                    c.read_bytes_per_s * 1e-9,
                    c.write_bytes_per_s * 1e-9
                )
            })
            .collect()
    };
    out!(
        "memory bandwidth (copy of 256 MiB, read + write, one thread): {:.1} GB/s",
        one.memory_copy_bytes_per_s * 1e-9
    );
    out!(
        "divider bound (one square root and one division per spring, one thread): {:.2} ns/spring",
        one.sqrt_div_seconds * 1e9
    );
    out!("cache bandwidth (read / write, GB/s, one thread): {}", cells(&one).join(", "));
    if let Some(many) = many {
        let (memory, divider, caches) = many.scaling_over(&one);
        let n = many.threads;
        out!(
            "on {n} threads at once (each its own buffers; in brackets, the {n} threads' throughput over one thread's): \
             memory {:.1} GB/s in all ({memory:.2}x), divider {:.2} ns/spring a thread ({divider:.2}x), \
             cache read / write GB/s a thread: {}",
            many.memory_copy_bytes_per_s * 1e-9,
            many.sqrt_div_seconds * 1e9,
            cells(&many)
                .iter()
                .zip(caches)
                .map(|(cell, (read, write))| format!("{cell} ({read:.2}x / {write:.2}x)"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(())
}

/// The rows printed so far, for the columns that refer to other rows: `speedup` over the
/// same case on one thread and `vs msm` over the reference step of the same scene and threads
/// (both [`bench::paired_ratio`]: over several rounds, the median of each round's ratio), and
/// `min vs` the ratio of the fastest samples, which a loaded host disturbs less.
struct Table {
    /// Where the cases run (in every JSON object).
    machine: bench::Machine,
    /// The one-thread results so far.
    one_thread: Vec<bench::CaseResult>,
    /// The reference's results so far.
    reference: Vec<bench::CaseResult>,
    staged: Vec<bench::CaseResult>,
}

impl Table {
    /// Prints one case: its JSON object, or its table row.
    fn emit(&mut self, r: bench::CaseResult, json: bool) -> anyhow::Result<()> {
        if json {
            /// A case's JSON object: its fields, then the machine's.
            #[derive(serde::Serialize)]
            struct Line<'a> {
                #[serde(flatten)]
                case: &'a bench::CaseResult,
                machine: &'a bench::Machine,
            }
            out!("{}", serde_json::to_string(&Line { case: &r, machine: &self.machine })?);
            return Ok(());
        }
        if r.threads == 1 {
            self.one_thread.push(r.clone());
        }
        let speedup = self
            .one_thread
            .iter()
            .find(|one| one.scene == r.scene && one.method == r.method)
            .map_or(String::new(), |one| format!("{:.2}x", bench::paired_ratio(one, &r)));
        if r.method == Method::REFERENCE {
            self.reference.push(r.clone());
        }
        let reference = self.reference.iter().find(|m| m.scene == r.scene && m.threads == r.threads);
        let (vs_reference, min_vs_reference) = reference.map_or(("-".to_owned(), "-".to_owned()), |m| {
            (format!("{:.2}x", bench::paired_ratio(&r, m)), format!("{:.2}x", r.min_ms_per_step / m.min_ms_per_step))
        });
        out!(
            "{:<17} {:<22} {:<12} {:>3} {:>9} {:>9} {:>11.4} {:>10.4} {:>11.3} {:>13.3e} {:>7} {:>7} {:>7}{}",
            r.scene,
            r.method.name(),
            r.strategy.unwrap_or("-"),
            r.threads,
            r.particles,
            r.springs,
            r.ms_per_step,
            r.min_ms_per_step,
            r.ms_per_frame,
            r.spring_updates_per_s,
            speedup,
            vs_reference,
            min_vs_reference,
            match (r.finite, r.cg_iterations) {
                (false, _) => "  (diverged: timing meaningless)".to_owned(),
                (true, Some(it)) => format!("  {it:.1} CG iterations a solve"),
                (true, None) => String::new(),
            }
        );
        if r.stage_ms_per_step.is_some() {
            self.staged.push(r);
        }
        Ok(())
    }
}

/// A line of a stage table: `case` (scene, method, threads, already laid out), then each of
/// `cells` right-aligned in `width` columns.
fn stage_line(case: &str, cells: impl IntoIterator<Item = String>, width: usize) -> String {
    cells.into_iter().fold(case.to_string(), |line, cell| format!("{line} {cell:>width$}"))
}

/// A case's scene, method and threads, laid out for a stage table.
fn case_columns(r: &bench::CaseResult) -> String {
    format!("{:<17} {:<22} {:>3}", r.scene, r.method.name(), r.threads)
}

/// The heading of a stage table: `first` (the case's columns and any of the table's own), then
/// the stages' names and `last`.
fn stage_heading(first: &str, last: Option<&str>, width: usize) -> String {
    let names = StageTimes::NAMES.iter().chain(last.as_slice()).map(|n| n.to_string());
    stage_line(&format!("{:<17} {:<22} {:>3}{first}", "scene", "method", "thr"), names, width)
}

/// Where each step's time goes: the CPU time per step of each stage, summed over the
/// threads, and its share; `wait` is the threads' time waiting for each other between steps
/// (at the barrier, or for a neighbouring block's border rows).
fn print_stages(results: &[bench::CaseResult]) -> anyhow::Result<()> {
    out!();
    out!("stages: CPU ms per step over all threads (share of the stages' sum; wait: for the other threads between steps)");
    out!("{}", stage_heading("", None, 15));
    for r in results {
        let Some(st) = r.stage_ms_per_step else { continue };
        let total = st.total().max(f64::MIN_POSITIVE);
        let cells = st.values().map(|ms| format!("{ms:.4} ({:>4.1}%)", 100.0 * ms / total));
        out!("{}", stage_line(&case_columns(r), cells, 15));
    }
    Ok(())
}

/// The stages of each block, one per thread, where more than one block steps the grid: how
/// evenly the threads share a step, and what each waits for the others.
fn print_block_stages(results: &[bench::CaseResult]) -> anyhow::Result<()> {
    let split: Vec<_> = results.iter().filter(|r| r.block_stage_ms_per_step.len() > 1).collect();
    if split.is_empty() {
        return Ok(());
    }
    out!();
    out!("per block: CPU ms per step of the thread that steps each block");
    out!("{}", stage_heading(&format!(" {:>5}", "block"), Some("total"), 8));
    for r in split {
        for (b, st) in r.block_stage_ms_per_step.iter().enumerate() {
            let cells = st.values().into_iter().chain([st.total()]).map(|ms| format!("{ms:.4}"));
            out!("{}", stage_line(&format!("{} {b:>5}", case_columns(r)), cells, 8));
        }
    }
    Ok(())
}

/// Where each learnt step's extra time goes: each stage over the reference's same stage (same
/// scene and threads), as a fraction of the reference's step.
fn print_stage_excess(results: &[bench::CaseResult]) -> anyhow::Result<()> {
    let reference = |r: &bench::CaseResult| {
        results
            .iter()
            .find(|m| m.method == Method::REFERENCE && m.scene == r.scene && m.threads == r.threads)
            .and_then(|m| m.stage_ms_per_step)
    };
    let rows: Vec<_> = results
        .iter()
        .filter(|r| r.method != Method::REFERENCE)
        .filter_map(|r| Some((r, r.stage_ms_per_step?.excess_over(&reference(r)?))))
        .collect();
    if rows.is_empty() {
        return Ok(());
    }
    out!();
    out!("over the reference: each stage minus msm-semi-implicit's, as a fraction of its step");
    out!("{}", stage_heading("", Some("total"), 8));
    for (r, x) in rows {
        let cells = x.values().into_iter().chain([x.total()]).map(|f| format!("{f:+.3}"));
        out!("{}", stage_line(&case_columns(r), cells, 8));
    }
    Ok(())
}

/// The accepted values of `--methods`: every stepper of the registry, with its description.
fn methods() -> impl TypedValueParser<Value = Method> {
    crate::cli::stepper_args::choices(Method::all().map(|m| (m.name(), m.0.description)))
        .map(|name| name.parse::<Method>().expect("clap accepted one of the registry's names"))
}
