"""The examples run, and write what they say."""

import pathlib
import subprocess
import sys

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


def run(script, *args):
    result = subprocess.run([sys.executable, str(EXAMPLES / script), *args], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_sklearn_spring_example(tmp_path):
    out = run("sklearn_spring.py", "--out", tmp_path, "--frames", "20")
    assert "learnt stiffness 250.0" in out
    assert (tmp_path / "sklearn_spring.gif").read_bytes()[:6] == b"GIF89a"
    assert (tmp_path / "sklearn_spring.json").exists()


def test_stiffness_sweep_example(tmp_path):
    out = run("stiffness_sweep.py", "--out", tmp_path, "--frames", "30", "--stiffness", "100", "500")
    lines = (tmp_path / "stiffness_sweep.csv").read_text().splitlines()
    assert lines[0] == "k,sag_msm,sag_learnt_averaged" and len(lines) == 3
    sags = [float(line.split(",")[1]) for line in lines[1:]]
    assert sags[0] > sags[1] > 0, "a stiffer cloth sags less"
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        assert "matplotlib is not installed: skipping the plot" in out
    else:
        assert (tmp_path / "stiffness_sweep.png").read_bytes()[:4] == b"\x89PNG"
