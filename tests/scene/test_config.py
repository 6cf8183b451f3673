"""The typed configuration: every bad input is one line naming the key, the value and the fix."""

import pytest
import yaml
from helpers import REPO
from helpers.reference import parameter_table

from surfview.errors import ConfigError
from surfview.scene.loader import apply_overrides, dump_yaml, load_scene, to_plain


def write(tmp_path, text, name="scene.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_bundled_scenes_load():
    for name in ("dambreak", "still-tank"):
        config = load_scene(name)
        assert config.scene.name == name
        assert config.fluid


def test_override_reaches_the_value():
    config = load_scene("dambreak", ["physics.sound_speed=30", "fluid.0.max=[0.2, 0.3, 0.2]"])
    assert config.physics.sound_speed == 30.0
    assert config.fluid[0].max == (0.2, 0.3, 0.2)


@pytest.mark.parametrize(
    "override, words",
    [
        ("physics.sound_sped=3", ["physics.sound_sped", "did you mean 'sound_speed'"]),
        ("physics.sound_speed=-3", ["physics.sound_speed = -3", "> 0"]),
        ("physics.sound_speed=fast", ["physics.sound_speed", "'fast'", "must be a number"]),
        ("physics.h=.nan", ["physics.h", "finite"]),
        ("physics.h=.inf", ["physics.h", "finite"]),
        ("time.stepping=adaptve", ["time.stepping = 'adaptve'", "fixed, adaptive", "adaptive"]),
        ("run.record=maybe", ["run.record", "true or false"]),
        ("watchdog.every=1.5", ["watchdog.every", "whole number"]),
        ("fluid.3.min=[0,0,0]", ["fluid.3", "out of range"]),
        ("physics.gravity=[0, -9.81]", ["physics.gravity", "3 numbers"]),
        ("physics", ["KEY=VALUE"]),
        ("physics.h=", ["physics.h", "empty value"]),
    ],
)
def test_bad_override_names_key_value_and_allowed(override, words):
    with pytest.raises(ConfigError) as err:
        load_scene("dambreak", [override])
    message = str(err.value)
    assert "\n" not in message
    for w in words:
        assert w in message, message


def test_unknown_key_in_file_suggests_nearest(tmp_path):
    path = write(tmp_path, "scene: {name: x}\nphysiks: {h: 0.02}\n")
    with pytest.raises(ConfigError, match="unknown key 'physiks'; did you mean 'physics'"):
        load_scene(path)


def test_invalid_yaml_names_the_line(tmp_path):
    path = write(tmp_path, "scene:\n  name: x\nphysics: {h: 0.02\n")
    with pytest.raises(ConfigError, match=r"invalid YAML at line \d+"):
        load_scene(path)


def test_empty_file_is_an_error(tmp_path):
    with pytest.raises(ConfigError, match="is empty"):
        load_scene(write(tmp_path, ""))


def test_python_tags_are_refused(tmp_path):
    """The safe loader never builds Python objects from a scene file."""
    path = write(tmp_path, "scene: !!python/object/apply:os.system ['echo owned']\n")
    with pytest.raises(ConfigError, match="tags that build Python objects are refused"):
        load_scene(path)


def test_unknown_scene_name():
    with pytest.raises(ConfigError, match="did you mean 'dambreak'"):
        load_scene("dambrake")


def test_resolved_yaml_round_trips():
    config = load_scene("still-tank", ["physics.delta=0.2"])
    text = dump_yaml(config)
    data = yaml.safe_load(text)
    present = {k: v for k, v in to_plain(config).items() if v is not None}
    assert data == present  # every key, every value; absent optional parts are not printed
    assert data["physics"]["delta"] == 0.2


def test_describe_adds_unit_range_and_meaning():
    text = dump_yaml(load_scene("dambreak"), describe=True)
    line = next(row for row in text.splitlines() if row.strip().startswith("sound_speed:"))
    assert "[m/s]" in line and "> 0" in line and "speed of sound" in line
    assert yaml.safe_load(text)["physics"]["sound_speed"] == 20.0


def test_every_parameter_is_documented():
    for row in parameter_table():
        assert row["doc"], row["key"]
        assert row["range"], row["key"]


def test_the_papers_parameters_are_the_defaults(tmp_path):
    """README: h = 0.02 m, h/dx = 1, m = rho0 h^3, c = 20 m/s, gamma = 7, dt = 0.0005 s,
    rho0 = 1000, gravity -9.81 in y. A scene that names none of them gets the paper's, and
    every bundled scene runs with the paper's gamma, rho0 and gravity."""
    minimal = load_scene(write(tmp_path, "scene: {name: bare}\n"))
    p, t = minimal.physics, minimal.time
    assert (p.h, p.rho0, p.sound_speed, p.gamma) == (0.02, 1000.0, 20.0, 7.0)
    assert tuple(p.gravity) == (0.0, -9.81, 0.0)
    assert (t.stepping, t.dt) == ("fixed", 0.0005)
    for name in ("dambreak", "still-tank", "floating-board", "surf", "surf-free", "surf-paper"):
        config = load_scene(name)
        assert config.physics.gamma == 7.0 and config.physics.rho0 == 1000.0
        assert tuple(config.physics.gravity) == (0.0, -9.81, 0.0)
        assert config.physics.h == 0.02 and config.physics.sound_speed == 20.0



@pytest.mark.parametrize("overrides, dt", [
    ([], 0.0005),                                     # the scene's own h: the paper's dt
    (["physics.h=0.04"], 0.001),                      # the live preview: the same Courant number
    (["physics.h=0.01"], 0.00025),
    (["physics={h: 0.04, sound_speed: 20}"], 0.001),  # the section as a whole
    (["physics.h=0.04", "time.dt=0.0004"], 0.0004),   # a step of the user's own is kept
    (["time={stepping: fixed, dt: 0.0003}", "physics.h=0.04"], 0.0003),
    (["physics.h=0.02"], 0.0005),                     # the scene's h named again
    (["physics.sound_speed=40"], 0.0005),             # h unchanged: nothing follows
])
def test_a_fixed_step_follows_an_overridden_h_unless_a_step_is_given(overrides, dt):
    from surfview.scene.loader import resolve_scene
    from surfview.simulation.timestep import limits

    config, scaled = resolve_scene("surf", overrides)
    assert config.time.dt == dt
    assert (scaled is not None) == (dt != 0.0005 and not any("dt" in o for o in overrides))
    if scaled is not None:
        assert (scaled.scene_dt, scaled.scene_h, scaled.dt) == (0.0005, 0.02, dt)
        assert "--set time.dt=" in scaled.describe()
        # the scaled step sits where the scene's sits under its Courant limit
        ph, scene = config.physics, load_scene("surf")
        ratio = dt / limits(ph.h, ph.sound_speed, ph.viscosity_alpha, 0.6, 2.5, 9.81).courant
        scene_ratio = scene.time.dt / limits(0.02, ph.sound_speed, ph.viscosity_alpha, 0.6,
                                             2.5, 9.81).courant
        assert ratio == pytest.approx(scene_ratio, rel=1e-9)


def test_an_adaptive_scene_keeps_its_stepping_at_any_h():
    from surfview.scene.loader import resolve_scene

    config, scaled = resolve_scene("spheric2", ["physics.h=0.036667"])
    assert config.time.stepping == "adaptive" and scaled is None


def test_the_live_preset_s_sweep_file_sets_what_the_preset_sets():
    """sweeps/live-preset.yaml measures the preset docs/resolution.md quotes: its `set` must be
    the preset's overrides, key for key."""

    import yaml

    from surfview.scene.presets import PRESETS

    sweep = yaml.safe_load((REPO / "sweeps" / "live-preset.yaml").read_text())
    assert sweep["set"] == dict(PRESETS["live"].overrides)


def test_the_panel_s_expected_line_quotes_the_study_at_the_resolution_shown():
    """On surf at a resolution the study measured (the live preset's h and sound speed, or the
    scene's h), one line with what it measured there, naming docs/resolution.md; the paper's h
    is quoted beside any other; nothing on another scene or an h the study did not run."""
    from surfview.scene.loader import load_scene
    from surfview.scene.presets import SURF_STUDY, expected_at, with_preset

    live = load_scene("surf", with_preset("live", []))
    row = next(m for m in SURF_STUDY if m.h == live.physics.h)
    line = expected_at(live)
    assert f"{row.error:.2g} m" in line and "at the paper's h = 0.02" in line
    assert f"{5 - row.lost} of Table 1's 5 targets held" in line
    assert line.endswith("(docs/resolution.md)")
    assert "paper's h" not in expected_at(load_scene("surf"))
    assert expected_at(load_scene("surf", ["physics.h=0.045"])) is None
    assert expected_at(load_scene("dambreak")) is None


def test_overrides_are_typed_values_applied_to_a_configuration_without_a_round_trip_as_text():
    """apply_overrides takes {key: value} and gives a new validated configuration, the fixed
    step following h, the old one untouched; the command line's KEY=VALUE strings give the
    same configuration as the values themselves."""
    surf = load_scene("surf")
    coarse = apply_overrides(surf, {"controller.sigma": 20.0, "physics.h": 0.04})
    assert (surf.controller.sigma, coarse.controller.sigma) == (10.0, 20.0)
    assert surf.physics.h == 0.02 and coarse.time.dt == pytest.approx(2 * surf.time.dt)
    assert apply_overrides(surf, {"physics.h": 0.04, "time.dt": 3e-4}).time.dt == 3e-4
    typed = load_scene("surf", {"physics.h": 0.04, "run.record": False, "controller.sigma": 20})
    assert to_plain(typed) == to_plain(load_scene(
        "surf", ["physics.h=0.04", "run.record=false", "controller.sigma=20"]))
    assert to_plain(typed) == to_plain(apply_overrides(coarse, {"run.record": False}))
    with pytest.raises(ConfigError, match="unknown key 'controller.sigmaa'"):
        apply_overrides(surf, {"controller.sigmaa": 1.0})
    with pytest.raises(ConfigError, match="physics.h"):
        apply_overrides(surf, {"physics.h": -0.02})
    assert surf.controller.sigma == 10.0
    # a section the scene leaves out stays out (an empty one would mean its defaults)
    assert load_scene("dambreak", {"run.duration": 0.1}).board is None
