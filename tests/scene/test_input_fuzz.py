"""Property-based checks of every way text becomes a configuration: whatever bytes a scene or
sweep file holds and whatever a ``--set`` says, the result is a valid configuration or a
one-line ConfigError, never another exception (Hypothesis)."""

from __future__ import annotations

import string

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from surfview.errors import ConfigError
from surfview.scene.loader import load_scene, parse_override, safe_load
from surfview.scene.schema import SceneConfig
from surfview.sweeps.sweep import load_sweep

FUZZ = settings(max_examples=150, deadline=None, database=None,  # nothing written
                suppress_health_check=[HealthCheck.function_scoped_fixture])

KEYS = ["physics.h", "physics.sound_speed", "time.dt", "run.duration", "controller.sigma",
        "fluid.0.max", "walls", "scene.name", "board.size", "observe", "physics", "x.y.z",
        "time.stepping", "run.record", "domain.min"]
VALUES = st.one_of(
    st.text(alphabet=string.printable, max_size=30),
    st.sampled_from(["1e-4", "2E3", ".5", "-1.5e+2", "1_000", ".nan", ".inf", "-.inf", "[1,2]",
                     "[0.1, 0.2, 0.3]", "{a: 1}", "yes", "~", "!!python/object:os.system x",
                     "&a [*a]", "'\\x00'", "1e400", "0x10", "[]", "{}", ":", "- -"]))


def one_line(err: ConfigError) -> None:
    text = str(err)
    assert text and "\n" not in text.strip() and "Traceback" not in text


@FUZZ
@given(key=st.one_of(st.sampled_from(KEYS), st.text(max_size=20)), value=VALUES)
def test_any_set_gives_a_configuration_or_one_line_error(key, value):
    try:
        config = load_scene("dambreak", [f"{key}={value}"])
    except ConfigError as err:
        one_line(err)
    else:
        assert isinstance(config, SceneConfig)


@FUZZ
@given(data=st.binary(max_size=200))
def test_any_bytes_as_a_scene_file_give_a_configuration_or_one_line_error(tmp_path, data):
    path = tmp_path / "scene.yaml"
    path.write_bytes(data)
    try:
        load_scene(str(path))
    except ConfigError as err:
        one_line(err)


@FUZZ
@given(text=st.text(alphabet=string.printable, max_size=200))
@example(text="?")  # a mapping whose one key is None
@example(text="1: 2\nscene: surf")  # a key that is a number
def test_any_text_as_a_sweep_file_gives_a_sweep_or_one_line_error(tmp_path, text):
    path = tmp_path / "sweep.yaml"
    path.write_text(text)
    try:
        load_sweep(path)
    except ConfigError as err:
        one_line(err)


@FUZZ
@given(text=st.text(max_size=60))
def test_parse_override_splits_or_refuses(text):
    try:
        key, value = parse_override(text)
    except ConfigError as err:
        one_line(err)
    else:
        assert key and value is not None
        assert safe_load(text.partition("=")[2]) == value
