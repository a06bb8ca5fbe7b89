//! Criterion benchmarks of one step and of one frame: `cargo bench --bench step` (full), or
//! `cargo bench --bench step -- --test` (each benchmark once: what CI runs).
//!
//! Benchmark ids are `step/<scene>/<method>/<threads>t` (one `Stepper::step`) and
//! `frame/<scene>/<method>/<threads>t` (one `Stepper::steps` call of the scene's 16 substeps,
//! which keeps its threads for the frame) and `frame_guarded/warp-cloth-128/<method>/<threads>t`
//! (a frame with each state checked, as `Simulation::run` steps). Each runs in a dedicated rayon pool of that many
//! threads. `regcloth bench` covers the same cases plus the 512² and 1024² cloths,
//! with a table and JSON output.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use regcloth::experiments::bench::{all_threads, thread_pool, Method, UNREACHED_BOUNDS};
use regcloth::scene;
use regcloth::stepper::StateBounds;
use std::time::Duration;

fn step(c: &mut Criterion) {
    let mut group = c.benchmark_group("step");
    group.sample_size(20).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    let mut threads = vec![1, all_threads()];
    threads.dedup();
    for name in ["warp-cloth-32", "warp-cloth-64", "warp-cloth-128", "cloth-256x256"] {
        let spec = scene::load(name).expect("built-in scene");
        let system = spec.build().expect("valid scene");
        group.throughput(Throughput::Elements(system.springs.len() as u64));
        for method in Method::all() {
            for &t in &threads {
                if method.name() == "msm-simple" && t > 1 {
                    continue; // serial by design
                }
                let pool = thread_pool(t).expect("thread pool");
                let mut sys = system.clone();
                let mut stepper = method.stepper(&spec, &sys).expect("stepper");
                stepper.prepare(&sys, spec.dt).expect("prepare");
                let id = BenchmarkId::new(format!("{name}/{}", method.name()), format!("{t}t"));
                group.bench_function(id, |b| pool.install(|| b.iter(|| stepper.step(&mut sys, spec.dt))));
            }
        }
    }
    group.finish();
}

fn frame(c: &mut Criterion) {
    frames(c, "frame", &["warp-cloth-32", "warp-cloth-64", "warp-cloth-128"], None);
}

/// Frames as `Simulation::run` steps them: each state checked against the divergence
/// guard's bounds (set where no state reaches them, so every frame runs whole).
fn frame_guarded(c: &mut Criterion) {
    frames(c, "frame_guarded", &["warp-cloth-128"], Some(&UNREACHED_BOUNDS));
}

/// One `Stepper::steps_within` call of a frame's substeps, with `bounds` checked or not.
fn frames(c: &mut Criterion, group_name: &str, scenes: &[&str], bounds: Option<&StateBounds>) {
    let mut group = c.benchmark_group(group_name);
    group.sample_size(20).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    let mut threads = vec![1, all_threads()];
    threads.dedup();
    for &name in scenes {
        let spec = scene::load(name).expect("built-in scene");
        let system = spec.build().expect("valid scene");
        group.throughput(Throughput::Elements((system.springs.len() * spec.substeps) as u64));
        for method in Method::DEFAULT {
            for &t in &threads {
                let pool = thread_pool(t).expect("thread pool");
                let mut sys = system.clone();
                let mut stepper = method.stepper(&spec, &sys).expect("stepper");
                stepper.prepare(&sys, spec.dt).expect("prepare");
                let id = BenchmarkId::new(format!("{name}/{}", method.name()), format!("{t}t"));
                group.bench_function(id, |b| {
                    pool.install(|| b.iter(|| stepper.steps_within(&mut sys, spec.dt, spec.substeps, bounds)))
                });
            }
        }
    }
    group.finish();
}

criterion_group!(benches, step, frame, frame_guarded);
criterion_main!(benches);
