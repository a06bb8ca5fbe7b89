"""Costs of the Python layer, measured (timings are printed, never asserted).

1. Stepping: `sim.run_frames(60)` on warp-cloth-128 (60 frames x 16 substeps), against the same
   60 frames run by the library's own frame loop in one call (`Simulation._rust_run_frames`,
   timed inside Rust, no interpreter involved). Each sample is a fresh simulation (the cloth
   is stepped from its initial state), the two in alternating order, median of --repeat
   samples of each.
2. The Python loop's own cost per frame (releasing and taking back the GIL, the signal check),
   from a scene whose frame is one step of one spring: the difference between the two runs of
   many such frames, divided by their count.
3. Reading the state: `sim.positions` (an (N, 3) float64 copy) of a 1024 x 1024 cloth.

    python python/benches/bench_python.py [--repeat 7] [--threads N]
"""

import argparse
import statistics
import time

import regcloth


def stepping(repeat, threads):
    scene = regcloth.load_scene("warp-cloth-128")
    python_s, rust_s = [], []
    for k in range(repeat):
        # Alternate which goes first, so that neither always runs on a warmer machine.
        for through_python in ((True, False) if k % 2 == 0 else (False, True)):
            sim = regcloth.Simulation(scene, threads=threads)
            if through_python:
                start = time.perf_counter()
                sim.run_frames(60)
                python_s.append(time.perf_counter() - start)
            else:
                rust_s.append(sim._rust_run_frames(60))
    py, rs = statistics.median(python_s), statistics.median(rust_s)
    print(f"warp-cloth-128, 60 frames x 16 substeps ({threads or 'all'} threads), median of {repeat}:")
    print(f"  sim.run_frames(60) from Python   {py * 1e3:9.2f} ms")
    print(f"  library frame loop (Rust)        {rs * 1e3:9.2f} ms")
    print(f"  overhead                         {100 * (py / rs - 1):+9.2f} %  (target <= 5 %)")


def per_frame_cost(repeat, frames=200_000):
    scene = regcloth.load_scene("spring1d")
    scene.substeps = 1
    python_s, rust_s = [], []
    for _ in range(repeat):
        sim = regcloth.Simulation(scene)
        start = time.perf_counter()
        sim.run_frames(frames)
        python_s.append(time.perf_counter() - start)
        rust_s.append(regcloth.Simulation(scene)._rust_run_frames(frames))
    extra = (statistics.median(python_s) - statistics.median(rust_s)) / frames
    print(f"cost of the Python frame loop: {extra * 1e6:.3f} us per frame (spring1d, {frames} frames of 1 step)")


def positions(repeat):
    sim = regcloth.Simulation(regcloth.load_scene("cloth-1024x1024"))
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        x = sim.positions
        samples.append(time.perf_counter() - start)
        del x
    print(f"sim.positions of cloth-1024x1024 ({len(sim)} particles, {len(sim) * 24 / 2**20:.0f} MiB), "
          f"median of {repeat}: {statistics.median(samples) * 1e3:.2f} ms (min {min(samples) * 1e3:.2f} ms; "
          f"target <= 5 ms)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    stepping(args.repeat, args.threads)
    per_frame_cost(args.repeat)
    positions(max(args.repeat, 10))


if __name__ == "__main__":
    main()
