"""Scenes: listing, loading, TOML round trips, checked fields and their messages."""

import pytest

import regcloth


def test_scenes_lists_every_builtin_with_its_description():
    scenes = regcloth.scenes()
    assert list(scenes)[:2] == ["spring1d", "rope-2"]
    assert "warp-cloth-128" in scenes and "paper-cloth-5" in scenes
    assert all(isinstance(d, str) and d for d in scenes.values())


def test_load_scene_reads_the_builtin_fields():
    s = regcloth.load_scene("paper-cloth-5")
    assert s.name == "paper-cloth-5"
    assert s.dt == 0.01 and s.substeps == 10
    assert s.frame_dt == pytest.approx(0.1)
    assert s.particles == 25
    assert s.stiffness == 100.0 and s.damping == 1.0
    assert len(s.gravity) == 3


def test_toml_round_trip_keeps_every_field_and_the_overrides(tmp_path):
    s = regcloth.load_scene("warp-cloth-32")
    s.stiffness = 2500.0
    s.damping = 3.0
    s.dt = 5e-4
    s.substeps = 7
    s.gravity = (0.0, -1.0, 0.5)
    back = regcloth.Scene.from_toml(s.to_toml())
    assert back == s
    assert (back.dt, back.substeps, back.gravity) == (5e-4, 7, (0.0, -1.0, 0.5))
    assert back.stiffness == 2500.0 and back.damping == 3.0
    # A file gives the same scene, and a path object is accepted.
    path = tmp_path / "cloth.toml"
    path.write_text(s.to_toml())
    assert regcloth.load_scene(path) == s
    # The built systems step to the same bits.
    a, b = regcloth.Simulation(s), regcloth.Simulation(back)
    a.run_frames(3)
    b.run_frames(3)
    assert (a.positions == b.positions).all()


def test_copy_is_independent():
    s = regcloth.load_scene("rope-5")
    c = s.copy()
    c.dt = 0.5
    assert s.dt != 0.5


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("dt", -1.0, "invalid dt = -1: must be a positive finite number of seconds"),
        ("dt", float("nan"), "invalid dt = NaN: must be a positive finite number of seconds"),
        ("substeps", 0, "invalid substeps = 0: must be at least 1"),
        ("stiffness", -5.0, "invalid stiffness = -5: must be a non-negative finite number"),
        ("damping", float("inf"), "invalid damping = inf: must be a non-negative finite number"),
    ],
)
def test_invalid_fields_raise_value_error_naming_field_and_value(field, value, message):
    s = regcloth.load_scene("paper-cloth-5")
    before = getattr(s, field)
    with pytest.raises(ValueError) as e:
        setattr(s, field, value)
    assert str(e.value) == message
    assert getattr(s, field) == before


def test_messages_are_the_command_line_ones(cli, tmp_path):
    # The same text as `regcloth simulate --dt -1` prints after "error: ".
    s = regcloth.load_scene("paper-cloth-5")
    with pytest.raises(ValueError) as e:
        s.dt = -1.0
    printed = cli("simulate", "paper-cloth-5", "--dt", "-1", check=False).stderr
    assert str(e.value) in printed
    with pytest.raises(ValueError) as e:
        regcloth.load_scene("no-such-scene")
    assert str(e.value) in cli("simulate", "no-such-scene", check=False).stderr


def test_unknown_scene_and_missing_file():
    with pytest.raises(ValueError, match="unknown scene 'no-such-scene'"):
        regcloth.load_scene("no-such-scene")
    with pytest.raises(FileNotFoundError, match="no such file"):
        regcloth.load_scene("missing/cloth.toml")


def test_bad_toml_names_the_key():
    text = regcloth.load_scene("rope-5").to_toml().replace("nodes = 5", "nodes = 5\nnodez = 3")
    with pytest.raises(ValueError, match="nodez"):
        regcloth.Scene.from_toml(text)
    with pytest.raises(ValueError, match="<string>"):
        regcloth.Scene.from_toml("dt = ")


def test_build_errors_name_the_field_and_the_file(tmp_path):
    text = regcloth.load_scene("rope-5").to_toml().replace("nodes = 5", "nodes = 1")
    s = regcloth.Scene.from_toml(text)
    with pytest.raises(ValueError, match=r"rope.nodes = 1"):
        regcloth.Simulation(s)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"^scene .*bad.toml: invalid rope.nodes = 1"):
        regcloth.Simulation(str(path))
