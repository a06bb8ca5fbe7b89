"""Train a learnt spring in scikit-learn, then simulate a cloth with it.

1. `regcloth.generate` integrates the 1D training spring (semi-implicit Euler) and returns its
   samples: X = [e, v] (elongation, velocity) and Y = [de, dv] (their change over one step).
2. scikit-learn's LinearRegression fits Y on X (numpy's least squares stands in where
   scikit-learn is not installed).
3. `regcloth.Model.linear(coef_, intercept_)` turns the fit into a model the simulator runs:
   the paper's averaged assembly on a 5x5 cloth, compared with the mass-spring reference.

    python python/examples/sklearn_spring.py --out out/examples
"""

import argparse
import pathlib

import numpy as np

import regcloth


def fit_linear(X, Y):
    """(coef_, intercept_) of a least-squares fit with intercept, as scikit-learn gives them."""
    try:
        from sklearn.linear_model import LinearRegression
    except ImportError:
        print("scikit-learn is not installed: fitting with numpy.linalg.lstsq instead")
        A = np.column_stack([np.ones(len(X)), X])
        beta, *_ = np.linalg.lstsq(A, Y, rcond=None)
        return beta[1:].T, beta[0]
    reg = LinearRegression().fit(X, Y)
    print(f"scikit-learn LinearRegression: R^2 = {reg.score(X, Y):.9f}")
    return reg.coef_, reg.intercept_


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/examples", help="output folder")
    parser.add_argument("--stiffness", type=float, default=250.0, help="training stiffness, N/m")
    parser.add_argument("--frames", type=int, default=100, help="frames to simulate")
    args = parser.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    data = regcloth.generate(stiffness=args.stiffness, noise=1e-5, seed=1)
    coef, intercept = fit_linear(data["X"], data["Y"])
    model = regcloth.Model.linear(coef, intercept=intercept, training=data["training"])
    print(f"learnt stiffness {model.learnt_stiffness:.3f} N/m, damping {model.learnt_damping:.4f} N*s/m")
    model.save(out / "sklearn_spring.json")

    scene = regcloth.load_scene("paper-cloth-5")
    scene.stiffness = args.stiffness
    reference = regcloth.Simulation(scene)
    learnt = regcloth.Simulation(scene, model=model, assembly="averaged")
    ref_frames = reference.record(args.frames)
    learnt_frames = learnt.record(args.frames)
    sag = lambda frames: -frames[-1, :, 1].min()  # noqa: E731 (lowest point below the pins)
    gap = np.linalg.norm(ref_frames - learnt_frames, axis=2).max()
    print(f"sag after {args.frames} frames: reference {sag(ref_frames):.4f} m, learnt {sag(learnt_frames):.4f} m")
    print(f"largest distance between the runs: {gap:.4f} m")
    regcloth.write_gif(out / "sklearn_spring.gif", learnt_frames, topology=learnt.topology,
                       frame_dt=learnt.frame_dt, size=(400, 300))
    print(f"wrote {out / 'sklearn_spring.json'} and {out / 'sklearn_spring.gif'}")


if __name__ == "__main__":
    main()
