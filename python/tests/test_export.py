"""Exporters from a recorded trajectory, the report, and the guard against panics."""

import numpy as np
import pytest

import regcloth


@pytest.fixture(scope="module")
def run():
    sim = regcloth.Simulation(regcloth.load_scene("paper-cloth-5"))
    return sim, sim.record(12)


def test_every_exporter_writes_its_format(tmp_path, run):
    sim, frames = run
    opts = {"topology": sim.topology, "frame_dt": sim.frame_dt}
    regcloth.write_gif(tmp_path / "a.gif", frames, size=(320, 240), color_by="speed", **opts)
    assert (tmp_path / "a.gif").read_bytes()[:6] == b"GIF89a"
    regcloth.write_glb(tmp_path / "a.glb", frames, **opts)
    assert (tmp_path / "a.glb").read_bytes()[:4] == b"glTF"
    paths = regcloth.write_obj(tmp_path / "obj", frames, **opts)
    assert len(paths) >= 2 and all(p.exists() for p in map(__import__("pathlib").Path, paths))
    text = (tmp_path / "obj" / "frame_0000.obj").read_text()
    assert text.count("\nv ") == 25 and "\nf " in text
    regcloth.write_html(tmp_path / "a.html", frames, title="cloth <5>", **opts)
    html = (tmp_path / "a.html").read_text()
    assert "<html" in html.lower() and "cloth &lt;5&gt;" in html
    regcloth.write_png(tmp_path / "a.png", frames, frame=3, size=(320, 240), color_by="stretch", **opts)
    assert (tmp_path / "a.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_topology_is_inferred_when_left_out(tmp_path, run):
    _, frames = run
    regcloth.write_glb(tmp_path / "b.glb", frames)
    assert (tmp_path / "b.glb").stat().st_size > 0


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda p, f: regcloth.write_gif(p / "x.gif", f[0]), "invalid frames = an array of shape (25, 3): must be a 3-dimensional array"),
        (lambda p, f: regcloth.write_gif(p / "x.gif", f[:, :, :2]), "must have shape (F, N, 3)"),
        (lambda p, f: regcloth.write_gif(p / "x.gif", f, topology="grid:4x4"), "invalid topology = 'grid:4x4'"),
        (lambda p, f: regcloth.write_gif(p / "x.gif", f, fps=0.0), "invalid fps = 0"),
        (lambda p, f: regcloth.write_gif(p / "x.gif", f, color_by="colour"), "invalid color-by = 'colour'"),
        (lambda p, f: regcloth.write_glb(p / "x.glb", f, max_frames=0), "invalid max_frames = 0"),
        (lambda p, f: regcloth.write_html(p / "x.html", f, frame_dt=-1.0), "invalid frame_dt = -1"),
        (lambda p, f: regcloth.write_png(p / "x.png", f, frame=99), "invalid frame = 99: the trajectory has 13 frames"),
        (lambda p, f: regcloth.write_png(p / "x.png", f, size=(1, 1)), "invalid render.width = 1"),
        (lambda p, f: regcloth.write_obj(p / "x.gif", f), "not a directory"),
    ],
)
def test_export_errors_name_the_argument(tmp_path, run, call, message):
    (tmp_path / "x.gif").write_bytes(b"")
    _, frames = run
    with pytest.raises(ValueError) as e:
        call(tmp_path, frames)
    assert message in str(e.value)


def test_non_finite_frames_are_refused(tmp_path, run):
    _, frames = run
    bad = frames.copy()
    bad[2, 4, 0] = np.inf
    with pytest.raises(ValueError, match=r"invalid frames\[2, 4\] = \[inf"):
        regcloth.write_glb(tmp_path / "x.glb", bad)


def test_writing_below_a_file_is_an_os_error(tmp_path, run):
    _, frames = run
    (tmp_path / "file").write_text("")
    with pytest.raises(OSError, match="file"):
        regcloth.write_glb(tmp_path / "file" / "x.glb", frames)


def test_reproduce_checks_its_parts(tmp_path):
    with pytest.raises(ValueError, match="tabel1"):
        regcloth.reproduce(tmp_path, only="tabel1")
    with pytest.raises(FileNotFoundError):
        regcloth.reproduce(tmp_path, only=["table1"], config=tmp_path / "missing.toml")


def test_reproduce_writes_a_report(tmp_path):
    config = tmp_path / "small.toml"
    config.write_text("stiffness = [100.0]\ntrain_steps = 200\n")
    summary = regcloth.reproduce(tmp_path / "out", only=["table1"], config=config)
    assert (tmp_path / "out" / "report.md").exists()
    assert (tmp_path / "out" / "table1.csv").exists()
    assert summary["seconds"] > 0 and summary["files"]
    assert list(summary["sections"]) == ["Table 1"]


def test_a_rust_panic_becomes_a_runtime_error():
    from regcloth import _regcloth

    with pytest.raises(RuntimeError, match="internal error in regcloth: a panic raised on purpose"):
        _regcloth._panic_for_tests()
