"""A stiffness sweep: how far a hanging cloth sags, mass-spring reference against learnt springs.

For each stiffness k, a spring is fitted to the 1D reference (`regcloth.generate` + `fit`) and
run on the 5x5 paper cloth with the paper's averaged assembly; the sag (the lowest point below
the pins after the cloth settles) is compared with the mass-spring cloth of the same k. The
plot is written to PNG with matplotlib when it is installed, and skipped with a message
otherwise; the numbers are printed and written to CSV in any case.

    python python/examples/stiffness_sweep.py --out out/examples
"""

import argparse
import pathlib

import regcloth


def sag(sim, frames):
    sim.run_frames(frames)
    return -sim.positions[:, 1].min()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/examples", help="output folder")
    parser.add_argument("--frames", type=int, default=300, help="frames to settle (a frame is 0.1 s)")
    parser.add_argument("--stiffness", type=float, nargs="+", default=[100.0, 250.0, 500.0, 750.0, 1000.0])
    args = parser.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    rows = []
    for k in args.stiffness:
        scene = regcloth.load_scene("paper-cloth-5")
        scene.stiffness = k
        data = regcloth.generate(stiffness=k)
        model = regcloth.fit(data["X"], data["Y"], training=data["training"])
        msm = float(sag(regcloth.Simulation(scene), args.frames))
        learnt = float(sag(regcloth.Simulation(scene, model=model, assembly="averaged"), args.frames))
        rows.append((k, msm, learnt))
        print(f"k = {k:7.1f} N/m   sag: mass-spring {msm:.4f} m, learnt (averaged) {learnt:.4f} m")

    csv = out / "stiffness_sweep.csv"
    csv.write_text("k,sag_msm,sag_learnt_averaged\n" + "".join(f"{k!r},{a!r},{b!r}\n" for k, a, b in rows))
    print(f"wrote {csv}")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: skipping the plot (pip install matplotlib)")
        return
    ks = [r[0] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(ks, [r[1] for r in rows], "o-", label="mass-spring (semi-implicit Euler)")
    ax.plot(ks, [r[2] for r in rows], "s--", label="learnt spring, averaged assembly")
    ax.set_xlabel("spring stiffness k (N/m)")
    ax.set_ylabel("sag of the 5x5 cloth (m)")
    ax.set_title("Stiffness sweep")
    ax.legend()
    fig.tight_layout()
    png = out / "stiffness_sweep.png"
    fig.savefig(png, dpi=120)
    print(f"wrote {png}")


if __name__ == "__main__":
    main()
