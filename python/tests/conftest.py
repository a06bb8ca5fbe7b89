"""Shared helpers: the command-line binary that the bit-identity tests compare with."""

import os
import pathlib
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def cli():
    """Runs the `regcloth` binary (REGCLOTH_BIN, else target/release/regcloth of the repository).

    Without it the tests that compare with it are skipped, or fail when REGCLOTH_REQUIRE_CLI is
    set (as in CI, which builds it first).
    """
    exe = pathlib.Path(os.environ.get("REGCLOTH_BIN", ROOT / "target" / "release" / "regcloth"))
    if not exe.is_file():
        message = f"the regcloth binary is not built ({exe}); run `cargo build --release` first"
        if os.environ.get("REGCLOTH_REQUIRE_CLI"):
            pytest.fail(message)
        pytest.skip(message)

    def run(*args, check=True):
        result = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True)
        if check and result.returncode != 0:
            raise AssertionError(f"regcloth {' '.join(map(str, args))} failed:\n{result.stderr}")
        return result

    return run


def read_trajectory_csv(path):
    """The (F, N, 3) positions of a `frame,particle,x,y,z` CSV, parsed with Python's float
    (correctly rounded, so the shortest round-trip text gives back the same bits)."""
    lines = pathlib.Path(path).read_text().splitlines()
    assert lines[0] == "frame,particle,x,y,z"
    rows = [line.split(",") for line in lines[1:] if line]
    frames = int(rows[-1][0]) + 1
    particles = len(rows) // frames
    out = np.empty((frames, particles, 3))
    for f, p, x, y, z in rows:
        out[int(f), int(p)] = (float(x), float(y), float(z))
    return out
