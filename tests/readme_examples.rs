//! Every command example of README.md, taken from the README itself: each line of its ```sh
//! blocks runs with the release binary as `regcloth`, in order, in one temporary folder (so
//! that later examples read what earlier ones wrote). An example meant to fail says so in its
//! comment, `# exits N: why`, and must exit with exactly `N`; every other one must succeed.
//! The files an example names (`--out`, `--png`, `--gif`, `--glb`, `--html`, `--obj`, `> FILE`)
//! must exist after it. Examples too long for a test run, or not of regcloth, are listed in
//! [`SKIPPED`] with the reason, printed when skipped.

#![cfg(feature = "cli")]

use std::path::Path;
use std::process::Command;

/// Examples not run here: the start of the line, and why.
const SKIPPED: &[(&str, &str)] = &[
    ("cargo test", "the test suite itself"),
    ("cargo run --release -- reproduce", "the whole report takes minutes; `reproduce --only` runs below"),
    ("cargo run --release -- bench", "a benchmark of minutes; `bench --quick` runs below"),
    ("regcloth bench --scenes warp-cloth-128", "a benchmark of minutes; `bench --quick` runs below"),
    ("python3 ", "needs NVIDIA Warp, not regcloth"),
];

/// One example: the command line and the exit code it documents.
struct Example {
    line: String,
    expected: i32,
}

fn examples(readme: &str) -> Vec<Example> {
    let mut out = Vec::new();
    let mut in_sh = false;
    for raw in readme.lines() {
        let line = raw.trim();
        if line.starts_with("```") {
            in_sh = !in_sh && (line == "```sh" || line == "```console");
            continue;
        }
        if !in_sh || line.is_empty() || line.starts_with('#') {
            continue;
        }
        let line = line.strip_prefix("$ ").unwrap_or(line);
        let expected = line
            .split_once("# exits ")
            .and_then(|(_, rest)| rest.split(|c: char| !c.is_ascii_digit()).next()?.parse().ok())
            .unwrap_or(0);
        out.push(Example { line: line.to_string(), expected });
    }
    out
}

/// The files and folders an example names as outputs.
fn outputs(line: &str) -> Vec<String> {
    let command = line.split(" # ").next().unwrap_or(line);
    let words: Vec<&str> = command.split_whitespace().collect();
    let mut out = Vec::new();
    for w in words.windows(2) {
        if ["--out", "--png", "--gif", "--glb", "--html", "--obj", ">"].contains(&w[0]) {
            out.push(w[1].to_string());
        }
    }
    out
}

#[test]
fn every_readme_example_runs_as_documented() {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let examples = examples(&readme);
    assert!(examples.len() >= 20, "found only {} examples", examples.len());
    let dir = tempfile::tempdir().unwrap();
    let bin = dir.path().join("bin");
    std::fs::create_dir(&bin).unwrap();
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_regcloth"), bin.join("regcloth")).unwrap();
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default());
    let work = dir.path().join("work");
    std::fs::create_dir(&work).unwrap();
    let mut ran = 0;
    for ex in &examples {
        if let Some((_, why)) = SKIPPED.iter().find(|(start, _)| ex.line.starts_with(start)) {
            eprintln!("skipped: {} ({why})", ex.line);
            continue;
        }
        assert!(ex.line.starts_with("regcloth ") || ex.line.starts_with("cargo run --release -- "), "{}", ex.line);
        let line = ex.line.replace("cargo run --release -- ", "regcloth ");
        let o = Command::new("sh").arg("-c").arg(&line).current_dir(&work).env("PATH", &path).output().unwrap();
        let code = o.status.code().unwrap_or(-1);
        assert_eq!(code, ex.expected, "{}\nstderr: {}", ex.line, String::from_utf8_lossy(&o.stderr));
        if ex.expected == 0 {
            for f in outputs(&line) {
                assert!(work.join(&f).exists(), "{}: {f} was not written", ex.line);
            }
        } else {
            for f in outputs(&line) {
                assert!(!work.join(&f).exists(), "{}: a failed run left {f}", ex.line);
            }
        }
        ran += 1;
    }
    assert!(ran >= 15, "ran only {ran} examples");
}

#[test]
fn the_extraction_reads_exit_codes_and_outputs() {
    let text =
        "```sh\nregcloth simulate x --out a.csv   # exits 3: diverges\nregcloth y > b.toml\n```\n```toml\nz\n```\n";
    let ex = examples(text);
    assert_eq!(ex.len(), 2);
    assert_eq!(ex[0].expected, 3);
    assert_eq!(ex[1].expected, 0);
    assert_eq!(outputs(&ex[0].line), ["a.csv"]);
    assert_eq!(outputs(&ex[1].line), ["b.toml"]);
}
