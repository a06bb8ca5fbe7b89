#!/usr/bin/env python3
"""NVIDIA Newton's CPU cloth solvers on regcloth's `stiff-cloth-N` scene, for side-by-side figures
with `regcloth bench --scenes stiff-cloth-N --methods msm-implicit`.

The cloth is Warp's benchmark cloth (N x N particles 0.1 m apart in the x-z plane, 0.1 kg each,
the two corners of the first row pinned, stretch + shear + bend springs in Warp's order), every
spring at stiffness K (default 1e5 N/m) and damping 10 N s/m, 60 frames/s with S substeps: the
same system as `regcloth scenes --dump stiff-cloth-128`. Solvers on the spring net:

* `semi_implicit`: `SolverSemiImplicit` (needs many substeps at this stiffness);
* `vbd`: `SolverVBD(iterations=I)`, with the particles coloured from the spring graph
  (`newton.utils.color_graph`: `ModelBuilder.color()` colours triangles and edges only).

Newton's default particle radius equals the grid spacing, so `finalize()` would make
neighbouring particles repel: the script turns particle contact off. The first frame compiles
Warp kernels and is not timed. Prints, per run, ms per frame (median over the frames), whether
the cloth stayed finite, the largest spring stretch ratio |x_i - x_j| / L and the sag (pinned
height minus lowest point, m), as a line and, with `--json`, as a JSON object. Usage:

    /tmp/warpenv/bin/pip install newton warp-lang numpy
    /tmp/warpenv/bin/python benches/newton_stiff_cloth.py --dim 128 --solver vbd --iterations 10
    /tmp/warpenv/bin/python benches/newton_stiff_cloth.py --dim 128 --solver semi_implicit --substeps 64
"""

import argparse
import json
import statistics
import time

import numpy as np
import warp as wp

wp.config.quiet = True
import newton  # noqa: E402
import newton.utils  # noqa: E402

SPACING, MASS, DAMPING, GRAVITY, FPS = 0.1, 0.1, 10.0, -9.8, 60.0


def springs(n):
    """Warp's benchmark_cloth.py spring pairs, in its order (rows: stretch, bend, shear; then columns)."""
    pairs = []
    for y in range(n):
        for x in range(n):
            i = y * n + x
            if x > 0:
                pairs.append((i, i - 1))
            if x > 1:
                pairs.append((i, i - 2))
            if y > 0 and x < n - 1:
                pairs.append((i, i - n + 1))
            if y > 0 and x > 0:
                pairs.append((i, i - n - 1))
    for x in range(n):
        for y in range(n):
            i = y * n + x
            if y > 0:
                pairs.append((i, i - n))
            if y > 1:
                pairs.append((i, i - 2 * n))
    return np.asarray(pairs, dtype=np.int32)


def build(n, k, colour):
    builder = newton.ModelBuilder(up_axis=newton.Axis.Y, gravity=(0.0, GRAVITY, 0.0))
    pins = {0, n - 1}
    for y in range(n):
        for x in range(n):
            pinned = y * n + x in pins
            builder.add_particle(
                pos=wp.vec3(x * SPACING, 0.0, y * SPACING),
                vel=wp.vec3(0.0, 0.0, 0.0),
                mass=0.0 if pinned else MASS,
                flags=0 if pinned else int(newton.ParticleFlags.ACTIVE),
            )
    pairs = springs(n)
    for i, j in pairs:
        builder.add_spring(int(i), int(j), k, DAMPING, 0.0)
    if colour:
        edges = wp.array(np.sort(pairs, axis=1), dtype=int, device="cpu")
        builder.set_coloring(newton.utils.color_graph(builder.particle_count, edges))
    return builder, pairs


def run(args):
    wp.init()
    n = args.dim
    builder, pairs = build(n, args.stiffness, colour=args.solver == "vbd")
    rest = np.linalg.norm(np.asarray(builder.particle_q)[pairs[:, 0]] - np.asarray(builder.particle_q)[pairs[:, 1]], axis=1)
    model = builder.finalize(device="cpu")
    model.particle_grid = None
    model.particle_max_radius = 0.0
    if args.solver == "vbd":
        solver = newton.solvers.SolverVBD(model, iterations=args.iterations)
    else:
        solver = newton.solvers.SolverSemiImplicit(model)
    s0, s1, control = model.state(), model.state(), model.control()
    dt = 1.0 / FPS / args.substeps
    frame_ms = []
    for frame in range(args.frames + 1):
        t = time.perf_counter()
        for _ in range(args.substeps):
            s0.clear_forces()
            solver.step(s0, s1, control, None, dt)
            s0, s1 = s1, s0
        wp.synchronize_device("cpu")
        if frame > 0:  # frame 0 compiles the kernels
            frame_ms.append(1e3 * (time.perf_counter() - t))
    q = s0.particle_q.numpy().astype(np.float64)
    finite = bool(np.all(np.isfinite(q)))
    ratio = np.linalg.norm(q[pairs[:, 0]] - q[pairs[:, 1]], axis=1) / rest if finite else np.array([np.nan])
    return {
        "solver": args.solver,
        "dim": n,
        "stiffness": args.stiffness,
        "substeps": args.substeps,
        "iterations": args.iterations if args.solver == "vbd" else None,
        "frames": args.frames,
        "ms_per_frame_median": statistics.median(frame_ms),
        "finite": finite,
        "max_spring_stretch_ratio": float(np.max(ratio)),
        "sag_m": float(q[[0, n - 1], 1].mean() - q[:, 1].min()) if finite else float("nan"),
        "newton": getattr(newton, "__version__", "?"),
        "warp": wp.config.version,
    }


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dim", type=int, default=64, help="N: N x N particles")
    p.add_argument("--solver", choices=["vbd", "semi_implicit"], default="vbd")
    p.add_argument("--stiffness", type=float, default=1e5, help="K of every spring, N/m")
    p.add_argument("--substeps", type=int, default=1, help="substeps per 1/60 s frame")
    p.add_argument("--iterations", type=int, default=10, help="VBD iterations per substep")
    p.add_argument("--frames", type=int, default=30, help="timed frames (after one untimed)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a line")
    r = run(p.parse_args())
    if p.parse_args().json:
        print(json.dumps(r))
    else:
        print(
            f"newton {r['newton']} {r['solver']} {r['dim']}x{r['dim']} k={r['stiffness']:g} substeps={r['substeps']} "
            f"iterations={r['iterations']}: {r['ms_per_frame_median']:.2f} ms/frame (median of {r['frames']}), "
            f"finite {r['finite']}, max stretch ratio {r['max_spring_stretch_ratio']:.4f}, sag {r['sag_m']:.4f} m"
        )


if __name__ == "__main__":
    main()
