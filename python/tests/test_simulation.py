"""Simulations: the CLI's bits, the state arrays, the topology, errors, signals and the GIL."""

import math
import os
import signal
import threading
import time

import numpy as np
import pytest

import regcloth
from conftest import read_trajectory_csv


def cli_trajectory(cli, tmp_path, scene, frames, *flags):
    out = tmp_path / "cli.csv"
    cli("simulate", scene, "--frames", frames, "--out", out, *flags)
    return read_trajectory_csv(out)


@pytest.mark.parametrize(
    "scene, frames, kwargs, flags",
    [
        ("paper-cloth-5", 30, {}, []),
        ("rope-10", 20, {"stepper": "explicit-euler"}, ["--integrator", "explicit-euler"]),
        ("rope-5", 20, {"stepper": "implicit-euler"}, ["--integrator", "implicit-euler"]),
        ("stiff-cloth-64", 4, {"stepper": "implicit-euler", "cg_tolerance": 1e-6},
         ["--integrator", "implicit-euler", "--cg-tolerance", "1e-6"]),
        ("warp-cloth-32", 6, {"threads": 2}, ["--threads", "2"]),
        ("paper-cloth-5", 20, {"model": "exact", "assembly": "averaged"}, ["--model", "exact", "--assembly", "averaged"]),
        ("paper-cloth-25", 5, {"model": "exact"}, ["--model", "exact"]),
    ],
)
def test_positions_equal_the_cli_trajectory_bit_for_bit(cli, tmp_path, scene, frames, kwargs, flags):
    expected = cli_trajectory(cli, tmp_path, scene, frames, *flags)
    sim = regcloth.Simulation(regcloth.load_scene(scene), **kwargs)
    got = sim.record(frames)
    assert got.shape == expected.shape == (frames + 1, len(sim), 3)
    assert got.dtype == np.float64
    assert np.array_equal(got, expected)
    assert sim.steps == frames * sim.substeps


def test_scene_overrides_equal_the_cli_flags(cli, tmp_path):
    flags = ["--stiffness", "2500", "--damping", "0.5", "--dt", "0.005", "--substeps", "3"]
    expected = cli_trajectory(cli, tmp_path, "paper-cloth-5", 25, *flags)
    s = regcloth.load_scene("paper-cloth-5")
    s.stiffness, s.damping, s.dt, s.substeps = 2500.0, 0.5, 0.005, 3
    assert np.array_equal(regcloth.Simulation(s).record(25), expected)


def test_a_model_file_runs_as_in_the_cli(cli, tmp_path):
    data, model_file = tmp_path / "data.csv", tmp_path / "model.json"
    cli("generate", "--stiffness", "250", "--out", data)
    cli("fit", data, "--out", model_file)
    expected = cli_trajectory(cli, tmp_path, "paper-cloth-5", 15, "--model", model_file, "--assembly", "averaged")
    scene = regcloth.load_scene("paper-cloth-5")
    from_file = regcloth.Simulation(scene, model=regcloth.Model.load(model_file), assembly="averaged")
    assert np.array_equal(from_file.record(15), expected)
    by_path = regcloth.Simulation(scene, model=model_file, stepper="learnt-averaged")
    assert np.array_equal(by_path.record(15), expected)
    # The same data and fit from Python give the same model, to the bit.
    d = regcloth.generate(stiffness=250.0)
    fitted = regcloth.fit(d["X"], d["Y"], training=d["training"])
    assert np.array_equal(fitted.coefficients, regcloth.Model.load(model_file).coefficients)


def test_thread_count_does_not_change_the_bits():
    scene = regcloth.load_scene("warp-cloth-32")
    runs = [regcloth.Simulation(scene, threads=t).record(5) for t in (1, 2, 3)]
    assert np.array_equal(runs[0], runs[1]) and np.array_equal(runs[0], runs[2])


def test_steps_and_frames_are_the_same_steps():
    scene = regcloth.load_scene("paper-cloth-5")
    a, b = regcloth.Simulation(scene), regcloth.Simulation(scene)
    a.run_frames(7)
    b.step(3)
    b.step(67)
    assert a.steps == b.steps == 70
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.velocities, b.velocities)
    assert a.time == pytest.approx(0.7)


def test_long_step_calls_run_in_chunks_with_the_same_bits():
    scene = regcloth.load_scene("spring1d")
    a, b = regcloth.Simulation(scene), regcloth.Simulation(scene)
    a.step(5000)
    for _ in range(5):
        b.step(1000)
    assert np.array_equal(a.positions, b.positions)


def test_state_arrays_are_copies_and_can_be_set_back():
    scene = regcloth.load_scene("paper-cloth-5")
    a = regcloth.Simulation(scene)
    a.run_frames(4)
    x, v = a.positions, a.velocities
    assert x.shape == v.shape == (25, 3) and x.dtype == v.dtype == np.float64
    x[:] = 0.0
    assert not np.array_equal(a.positions, x), "positions is a copy"
    # A fresh simulation given that state steps to the same bits.
    b = regcloth.Simulation(scene)
    b.positions = a.positions
    b.velocities = a.velocities.tolist()  # any array-like
    a.run_frames(3)
    b.run_frames(3)
    assert np.array_equal(a.positions, b.positions)


def test_invalid_state_raises_value_error_naming_the_field():
    sim = regcloth.Simulation(regcloth.load_scene("paper-cloth-5"))
    with pytest.raises(ValueError, match=r"invalid positions = an array of shape \(24, 3\): must have shape \(25, 3\)"):
        sim.positions = np.zeros((24, 3))
    bad = sim.positions
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match=r"invalid positions\[7, 1\] = NaN: must be a finite number"):
        sim.positions = bad
    v = np.zeros((25, 3))
    pinned = int(np.flatnonzero(sim.pinned)[0])
    v[pinned] = (1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match=rf"invalid velocities\[{pinned}\] = \[1, 0, 0\]: particle is pinned"):
        sim.velocities = v


def test_topology_arrays():
    sim = regcloth.Simulation(regcloth.load_scene("paper-cloth-5"))
    springs = sim.springs
    assert springs.dtype == np.int64 and springs.shape == (72, 2)
    assert springs.min() >= 0 and springs.max() < 25 and (springs[:, 0] != springs[:, 1]).all()
    rest = np.linalg.norm(sim.positions[springs[:, 0]] - sim.positions[springs[:, 1]], axis=1)
    assert np.allclose(sim.rest_lengths, rest)
    assert sim.triangles.shape == (2 * 4 * 4, 3)
    assert sim.topology == "grid:5x5"
    assert sim.masses.shape == (25,) and sim.pinned.sum() == 5  # the top row
    assert regcloth.Simulation(regcloth.load_scene("rope-5")).triangles.shape == (0, 3)


def test_energy_matches_its_definition():
    sim = regcloth.Simulation(regcloth.load_scene("paper-cloth-5"))
    sim.run_frames(3)
    e = sim.energy()
    x, v, m, free = sim.positions, sim.velocities, sim.masses, ~sim.pinned
    kinetic = 0.5 * np.sum(m[free] * np.sum(v[free] ** 2, axis=1))
    s = sim.springs
    stretch = np.linalg.norm(x[s[:, 0]] - x[s[:, 1]], axis=1) - sim.rest_lengths
    elastic = 0.5 * 100.0 * np.sum(stretch**2)
    g = np.array(regcloth.load_scene("paper-cloth-5").gravity)
    external = -np.sum(m[free] * (x[free] @ g))
    assert e["kinetic"] == pytest.approx(kinetic, rel=1e-12)
    assert e["elastic"] == pytest.approx(elastic, rel=1e-12)
    assert e["external"] == pytest.approx(external, rel=1e-12)
    assert e["total"] == pytest.approx(e["kinetic"] + e["potential"], rel=1e-15)


def test_divergence_raises_with_step_particle_and_reason(cli):
    sim = regcloth.Simulation(regcloth.load_scene("stiff-cloth-64"))
    with pytest.raises(regcloth.DivergenceError) as e:
        sim.run_frames(10)
    err = e.value
    assert isinstance(err, RuntimeError)
    assert err.reason == "stretch" and isinstance(err.spring, int)
    assert err.value > err.limit == 10.0
    assert str(err).startswith(f"simulation diverged at step {err.step}: spring {err.spring} at particle {err.particle}")
    assert sim.steps == err.step - 1, "the failing step is not counted"
    printed = cli("simulate", "stiff-cloth-64", "--frames", "10", check=False)
    assert printed.returncode == 3 and str(err) in printed.stderr


def test_divergence_reasons_speed_and_energy():
    with pytest.raises(regcloth.DivergenceError) as e:
        regcloth.Simulation(regcloth.load_scene("paper-cloth-5"), max_speed=1e-3).step(5)
    assert e.value.reason == "speed" and e.value.step == 1 and e.value.limit == 1e-3
    assert e.value.value > 1e-3
    with pytest.raises(regcloth.DivergenceError) as e:
        regcloth.Simulation(regcloth.load_scene("spring1d"), stepper="explicit-euler", max_energy_gain=1e-9).record(100)
    assert e.value.reason == "energy" and e.value.particle == 1 and e.value.spring is None


def test_inf_disables_a_bound():
    sim = regcloth.Simulation(regcloth.load_scene("stiff-cloth-64"), max_stretch=math.inf, max_speed=math.inf)
    sim.run_frames(1)
    assert sim.steps == 1


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"stepper": "rk4"}, "invalid stepper = rk4: expected one of semi-implicit-euler, explicit-euler, implicit-euler"),
        ({"assembly": "averaged"}, "invalid assembly = averaged: needs a learnt model"),
        ({"model": "exact", "assembly": "mean"}, "invalid assembly = mean: expected one of averaged, superposed"),
        ({"stepper": "learnt-averaged"}, "invalid stepper = learnt-averaged: needs a learnt model"),
        ({"model": "exact", "stepper": "semi-implicit-euler"}, "invalid stepper = msm-semi-implicit: is a physics-based stepper and takes no learnt model"),
        ({"cg_tolerance": 1e-3}, "apply to an implicit stepper"),
        ({"stepper": "implicit-euler", "cg_tolerance": 2.0}, "invalid cg_tolerance = 2: must be a number in (0, 1)"),
        ({"stepper": "implicit-euler", "newton_iterations": 0}, "invalid newton_iterations = 0: must be at least 1"),
        ({"max_stretch": -1.0}, "invalid max_stretch = -1: must be a positive number"),
        ({"max_speed": 0.0}, "invalid max_speed = 0: must be a positive number"),
        ({"threads": 0}, "invalid threads = 0: must be at least 1"),
        ({"model": "no/such/model.json"}, "no/such/model.json"),
    ],
)
def test_invalid_simulation_arguments(kwargs, message):
    with pytest.raises((ValueError, OSError)) as e:
        regcloth.Simulation(regcloth.load_scene("paper-cloth-5"), **kwargs)
    assert message in str(e.value)


def test_a_learnt_model_refuses_another_time_step():
    d = regcloth.generate(stiffness=100.0)
    model = regcloth.fit(d["X"], d["Y"], training=d["training"])
    scene = regcloth.load_scene("paper-cloth-5")
    scene.dt = 0.005
    with pytest.raises(ValueError, match="dt"):
        regcloth.Simulation(scene, model=model)


def test_exact_model_needs_uniform_springs():
    scene = regcloth.Scene.from_toml(
        'name = "two"\ndt = 0.01\n[[particles]]\nposition = [0.0, 0.0, 0.0]\nmass = 1.0\npinned = true\n'
        "[[particles]]\nposition = [1.0, 0.0, 0.0]\nmass = 1.0\n[[particles]]\nposition = [2.0, 0.0, 0.0]\nmass = 1.0\n"
        "[[springs]]\ni = 0\nj = 1\nstiffness = 10.0\n[[springs]]\ni = 1\nj = 2\nstiffness = 20.0\n"
    )
    assert scene.stiffness is None
    with pytest.raises(ValueError, match="share one stiffness"):
        regcloth.Simulation(scene, model="exact")
    scene.stiffness = 15.0
    regcloth.Simulation(scene, model="exact").run_frames(2)


def test_a_scene_argument_may_be_a_name():
    assert len(regcloth.Simulation("rope-5")) == 5
    with pytest.raises(TypeError):
        regcloth.Simulation(42)


def test_ctrl_c_stops_a_long_run_with_keyboard_interrupt():
    sim = regcloth.Simulation(regcloth.load_scene("paper-cloth-5"))
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    start = time.perf_counter()
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.run_frames(10**12)
    finally:
        timer.cancel()
    assert time.perf_counter() - start < 60
    assert sim.steps > 0 and sim.steps % sim.substeps == 0, "stopped between whole frames"


def test_long_calls_release_the_gil():
    sim = regcloth.Simulation(regcloth.load_scene("warp-cloth-64"))
    done = threading.Event()
    worker = threading.Thread(target=lambda: (sim.run_frames(30), done.set()))
    ticks, last, longest = 0, time.perf_counter(), 0.0
    started = time.perf_counter()
    worker.start()
    while not done.is_set() and worker.is_alive():
        now = time.perf_counter()
        longest, last = max(longest, now - last), now
        ticks += 1
    worker.join()
    total = time.perf_counter() - started
    assert ticks > 100
    # Holding the GIL for the whole call would stall this loop for about all of it.
    assert longest < 0.5 * total, (longest, total)


def test_repr_and_properties():
    sim = regcloth.Simulation(regcloth.load_scene("rope-5"), stepper="implicit-euler")
    assert sim.stepper == "msm-implicit" and "rope-5" in repr(sim)
    sim.run_frames(2)
    report = sim.solve_report()
    assert report["solves"] > 0 and report["unconverged"] == 0
    assert regcloth.Simulation(regcloth.load_scene("rope-5")).solve_report() is None
