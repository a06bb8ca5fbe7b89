#!/usr/bin/env python3
"""NVIDIA Warp's (and Taichi's) cloth benchmark on the CPU, for comparison with `regcloth bench`.

Replicates `warp/examples/benchmarks/benchmark_cloth.py` in its `warp_cpu` mode: the same
grid, springs and parameters (dim x dim particles 0.1 m apart in the x-z plane, the two
corners of the first row pinned, mass 0.1 kg, stretch/shear/bend stiffness 1000, damping 10,
60 frames/s of 16 substeps), stepped by Warp's own kernels from
`warp/examples/benchmarks/benchmark_cloth_warp.py` (imported from the installed warp-lang).
The original also imports `pxr` (USD) for optional rendering; this script does not need it.
`--backends taichi_cpu` runs the Taichi integrator of the same suite
(`benchmark_cloth_taichi.py`, needs `pip install taichi`; Taichi uses all cores, Warp's CPU
backend one).

Warp's script reports the mean over 60 frames, and its first frame includes the kernel
compilation. This script runs one warm-up frame first, then reports the median, mean and
minimum ms per frame over `--frames` frames. Usage:

    python3 -m venv /tmp/warpenv && /tmp/warpenv/bin/pip install warp-lang numpy
    /tmp/warpenv/bin/python benches/warp_cloth.py [--dims 32 64 128] [--frames 60] [--json]
        [--backends warp_cpu taichi_cpu]
"""

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np
import warp as wp

sys.path.insert(0, os.path.join(os.path.dirname(wp.__file__), "examples", "benchmarks"))
import benchmark_cloth_warp  # noqa: E402  (Warp's own kernels and integrator)


class Cloth:
    """The grid and springs of Warp's benchmark_cloth.py `Cloth` (without the triangles)."""

    def __init__(self, lower, dx, dy, radius, stretch_stiffness, bend_stiffness, shear_stiffness, mass, fix_corners=True):
        self.positions, self.velocities, self.inv_masses = [], [], []
        self.spring_indices, self.spring_lengths, self.spring_stiffness, self.spring_damping = [], [], [], []

        def create_spring(i, j, stiffness, damp=10.0):
            length = np.linalg.norm(np.array(self.positions[i]) - np.array(self.positions[j]))
            self.spring_indices += [i, j]
            self.spring_lengths.append(length)
            self.spring_stiffness.append(stiffness)
            self.spring_damping.append(damp)

        for y in range(dy):
            for x in range(dx):
                self.positions.append(np.array(lower) + radius * np.array((float(x), 0.0, float(y))))
                self.velocities.append(np.zeros(3))
                fixed = fix_corners and y == 0 and (x == 0 or x == dx - 1)
                self.inv_masses.append(0.0 if fixed else 1.0 / mass)

        for y in range(dy):  # horizontal, bend and shear springs
            for x in range(dx):
                index0 = y * dx + x
                if x > 0:
                    create_spring(index0, y * dx + x - 1, stretch_stiffness)
                if x > 1 and bend_stiffness > 0.0:
                    create_spring(index0, y * dx + x - 2, bend_stiffness)
                if y > 0 and x < dx - 1 and shear_stiffness > 0.0:
                    create_spring(index0, (y - 1) * dx + x + 1, shear_stiffness)
                if y > 0 and x > 0 and shear_stiffness > 0.0:
                    create_spring(index0, (y - 1) * dx + x - 1, shear_stiffness)
        for x in range(dx):  # vertical and bend springs
            for y in range(dy):
                index0 = y * dx + x
                if y > 0:
                    create_spring(index0, (y - 1) * dx + x, stretch_stiffness)
                if y > 1 and bend_stiffness > 0.0:
                    create_spring(index0, (y - 2) * dx + x, bend_stiffness)

        self.positions = np.array(self.positions, dtype=np.float32)
        self.velocities = np.array(self.velocities, dtype=np.float32)
        self.inv_masses = np.array(self.inv_masses, dtype=np.float32)
        self.spring_lengths = np.array(self.spring_lengths, dtype=np.float32)
        self.spring_indices = np.array(self.spring_indices, dtype=np.int32)
        self.spring_stiffness = np.array(self.spring_stiffness, dtype=np.float32)
        self.spring_damping = np.array(self.spring_damping, dtype=np.float32)
        self.num_particles = len(self.positions)
        self.num_springs = len(self.spring_lengths)


def make_integrator(backend, cloth):
    if backend == "warp_cpu":
        return benchmark_cloth_warp.WpIntegrator(cloth, "cpu"), 1
    if backend == "taichi_cpu":
        import benchmark_cloth_taichi  # noqa: PLC0415

        return benchmark_cloth_taichi.TiIntegrator(cloth, "cpu"), os.cpu_count()
    raise SystemExit(f"unknown backend {backend!r}: expected warp_cpu or taichi_cpu")


def run(backend, dim, frames):
    sim_fps, sim_substeps = 60.0, 16
    cloth = Cloth((0.0, 0.0, 0.0), dim, dim, 0.1, 1000.0, 1000.0, 1000.0, 0.1, fix_corners=True)
    integrator, threads = make_integrator(backend, cloth)
    integrator.simulate(1.0 / sim_fps, sim_substeps)  # warm-up: compiles and loads the kernels
    times = []
    for _ in range(frames):
        t0 = time.perf_counter()
        integrator.simulate(1.0 / sim_fps, sim_substeps)
        times.append((time.perf_counter() - t0) * 1e3)
    return {
        "scene": f"warp-cloth-{dim}",
        "method": backend,
        "threads": threads,
        "particles": cloth.num_particles,
        "springs": cloth.num_springs,
        "ms_per_frame": statistics.median(times),
        "ms_per_frame_mean": statistics.fmean(times),
        "ms_per_frame_min": min(times),
        "ms_per_step": statistics.median(times) / sim_substeps,
        "spring_updates_per_s": cloth.num_springs * sim_substeps / (statistics.median(times) * 1e-3),
        "samples": frames,
        "warp_version": wp.config.version,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dims", type=int, nargs="+", default=[32, 64, 128])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--backends", nargs="+", default=["warp_cpu"], help="warp_cpu and/or taichi_cpu")
    ap.add_argument("--json", action="store_true", help="one JSON object per scene")
    args = ap.parse_args()
    wp.config.quiet = True
    wp.init()
    for backend, dim in [(b, d) for b in args.backends for d in args.dims]:
        r = run(backend, dim, args.frames)
        if args.json:
            print(json.dumps(r))
        else:
            print(
                f"{r['scene']:16} {backend:10}  median {r['ms_per_frame']:8.3f} ms/frame  "
                f"mean {r['ms_per_frame_mean']:8.3f}  min {r['ms_per_frame_min']:8.3f}  "
                f"({r['springs']} springs, {r['spring_updates_per_s']:.3e} spring updates/s)"
            )


if __name__ == "__main__":
    main()
