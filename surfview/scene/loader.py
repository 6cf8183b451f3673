"""Read a scene from YAML (safe loader only), apply dotted overrides, validate against the schema.

Every failure raises :class:`ConfigError` with one line naming the key, the value and what is
allowed, so the CLI can print it without a traceback.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import json
import math
import re
import typing
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from ..errors import ConfigError
from . import schema
from .schema import (
    SceneConfig,
    describe_range,
    field_types,
    in_range,
    is_section,
    list_item_type,
    section_type,
)

SCENES_PACKAGE = "surfview.scene.scenes"


def bundled_scenes() -> dict[str, Path]:
    """Names of the scenes shipped with the package, mapped to their files."""
    root = resources.files(SCENES_PACKAGE)
    return {
        Path(entry.name).stem: Path(str(entry))
        for entry in sorted(root.iterdir(), key=lambda e: e.name)
        if entry.name.endswith(".yaml")
    }


def resolve_scene_path(scene: str) -> Path:
    """A bundled scene name or a path to a YAML file."""
    scenes = bundled_scenes()
    if scene in scenes:
        return scenes[scene]
    path = Path(scene)
    if path.is_file():
        return path
    hint = difflib.get_close_matches(scene, scenes, n=1)
    did_you_mean = f"; did you mean '{hint[0]}'?" if hint else ""
    raise ConfigError(
        f"scene '{scene}' is neither a bundled scene ({', '.join(scenes)}) nor a file{did_you_mean}"
    )


class SceneYamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader (plain mappings, lists, numbers and strings; no tag builds a Python
    object) with numbers read as people write them, and duplicate keys refused.

    PyYAML follows YAML 1.1, where a float needs a dot: ``1e-4`` and ``2E3`` are strings there.
    This loader reads floats as YAML 1.2's core schema does (``1e-4``, ``2E3``, ``-1.5e+2``,
    ``.5``, ``1.``, ``.inf``, ``.nan``) and keeps YAML 1.1's ``_`` digit separators (``1_000``);
    everything else resolves as in PyYAML. A key given twice in one mapping is an error, not the
    silent "last one wins" of PyYAML."""


# A float has a dot or an exponent; a plain integer stays an int.
_FLOAT = re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*\.[0-9_]*|\.[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)?
                        |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
                        |[-+]?\.(?:inf|Inf|INF)
                        |\.(?:nan|NaN|NAN))$""", re.X)
SceneYamlLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag != "tag:yaml.org,2002:float"]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
# (no plain integer matches it, and no float the int resolver's pattern, so their order is free)
SceneYamlLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


def _construct_mapping_once(loader: SceneYamlLoader, node: yaml.MappingNode, deep: bool = False):
    seen: dict = {}
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue
        key = loader.construct_object(key_node, deep=True)
        try:
            first = seen.setdefault(key, key_node)
        except TypeError:  # an unhashable key: the safe constructor refuses it itself
            continue
        if first is not key_node:
            raise yaml.constructor.ConstructorError(
                "while reading a mapping", node.start_mark,
                f"key {key!r} is given twice (first at line {first.start_mark.line + 1}); "
                f"give each key once", key_node.start_mark)
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


def _construct_yaml_map_once(loader: SceneYamlLoader, node):
    data: dict = {}
    yield data
    data.update(_construct_mapping_once(loader, node))


SceneYamlLoader.add_constructor("tag:yaml.org,2002:map", _construct_yaml_map_once)


def safe_load(text: str):
    """Parse YAML text with :class:`SceneYamlLoader` (scene files, sweep files, ``--set``)."""
    return yaml.load(text, Loader=SceneYamlLoader)  # noqa: S506 -- a SafeLoader subclass


def yaml_error_message(err: yaml.YAMLError, what: str) -> str:
    """One line naming the file, the place and the problem of a YAML error."""
    where = ""
    mark = getattr(err, "problem_mark", None)
    if mark is not None:
        where = f" at line {mark.line + 1}, column {mark.column + 1}"
    problem = getattr(err, "problem", None) or str(err).splitlines()[0]
    if isinstance(err, yaml.constructor.ConstructorError) and "tag" in problem:
        return (f"{what}{where}: {problem}; tags that build Python objects are refused (files "
                f"are read with YAML's safe loader: plain mappings, lists, numbers and strings)")
    return f"{what}: invalid YAML{where}: {problem}"


def read_text(path: Path, what: str) -> str:
    """A YAML file's text; ConfigError (one line) if it cannot be read or is not UTF-8 text."""
    try:
        return path.read_text(encoding="utf-8")
    except IsADirectoryError:
        raise ConfigError(f"{what} {path} is a folder, not a file") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{what} {path} is not UTF-8 text (byte 0x{err.object[err.start]:02x} "
                          f"at offset {err.start}): a scene or sweep file is YAML text") from None
    except OSError as err:
        raise ConfigError(f"cannot read {what} {path}: {err.strerror}") from None


def read_yaml(path: Path) -> dict:
    """Parse a scene file with the safe loader; tags that build Python objects are refused."""
    text = read_text(path, "scene file")
    try:
        data = safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(yaml_error_message(err, f"scene file {path}")) from None
    if data is None:
        raise ConfigError(f"scene file {path} is empty: it needs at least a 'scene' section")
    if not isinstance(data, dict):
        raise ConfigError(
            f"scene file {path}: the top level must be a mapping of sections, got "
            f"{type(data).__name__}"
        )
    return data


# Overrides: dotted keys and their values, {"physics.h": 0.03, "controller.sigma": 20}, applied
# in order (a later key wins). The command line's --set KEY=VALUE strings become such a mapping
# once, at its edge (parse_overrides); a sequence of such strings is taken as well, for scripts.
Overrides = typing.Mapping[str, Any] | typing.Sequence[str]


def load_scene(scene: str, overrides: Overrides = ()) -> SceneConfig:
    """Load a bundled scene or YAML file, apply the overrides, and validate it; a fixed step
    follows an overridden h (:func:`resolve_scene`)."""
    return resolve_scene(scene, overrides)[0]


def parse_overrides(items: typing.Iterable[str]) -> dict[str, Any]:
    """``KEY=VALUE`` strings (``--set``) as one mapping, each value read as YAML; a key given
    twice keeps its last value."""
    out: dict[str, Any] = {}
    for item in items:
        key, value = parse_override(item)
        out.pop(key, None)  # (the last one given is applied last, as on the command line)
        out[key] = value
    return out


def as_overrides(overrides: Overrides) -> dict[str, Any]:
    """Overrides as a mapping: a mapping as it is, a sequence of ``KEY=VALUE`` strings parsed."""
    if isinstance(overrides, typing.Mapping):
        return dict(overrides)
    if isinstance(overrides, str):
        raise TypeError(f"overrides: a mapping or a list of KEY=VALUE strings, not {overrides!r}")
    return parse_overrides(overrides)


@dataclasses.dataclass(frozen=True)
class ScaledStep:
    """A fixed step that followed h: the scene file's ``time.dt`` at its own ``physics.h``, and
    the run's step at the run's h."""

    scene_dt: float
    scene_h: float
    dt: float
    h: float

    def describe(self) -> str:
        return (f"time.dt = {self.dt:g} s: the scene's {self.scene_dt:g} s at its h = "
                f"{self.scene_h:g} m, scaled to physics.h = {self.h:g} m (the same Courant "
                f"number); --set time.dt=S sets a step of your own")


def resolve_scene(scene: str, overrides: Overrides = ()
                  ) -> tuple[SceneConfig, ScaledStep | None]:
    """:func:`load_scene`, and how the fixed step was chosen when it followed h
    (:func:`resolve_overrides`)."""
    data = read_yaml(resolve_scene_path(scene))
    _check_file_paths(data, scene)
    mapping = as_overrides(overrides)
    try:
        own = build(SceneConfig, copy.deepcopy(data), "")
    except ConfigError:
        own = None  # the file alone is not a scene (an override completes it)
    if own is not None:
        _check_scene_name(own)
        return resolve_overrides(own, mapping)
    for key, value in mapping.items():
        set_dotted(data, key, value)
    config = build(SceneConfig, data, "")
    _check_scene_name(config)
    return config, None


def _given(data: Any) -> Any:
    """A configuration's plain form as a scene file would give it: a key whose value is None
    left out (a section present but empty means the section with its defaults)."""
    if isinstance(data, dict):
        return {k: _given(v) for k, v in data.items() if v is not None}
    if isinstance(data, list):
        return [_given(v) for v in data]
    return data


def apply_overrides(config: SceneConfig, overrides: Overrides) -> SceneConfig:
    """A new configuration: ``config`` with the overrides applied and validated (ConfigError
    naming the key and the value), the fixed step following an overridden h; ``config`` itself
    is left as it was."""
    return resolve_overrides(config, overrides)[0]


def config_from_plain(plain: dict) -> SceneConfig:
    """A configuration from its plain form (:func:`to_plain`, as summary.json and a
    checkpoint keep it), validated as a scene file is."""
    config = build(SceneConfig, _given(copy.deepcopy(plain)), "")
    _check_scene_name(config)
    return config


def resolve_overrides(config: SceneConfig, overrides: Overrides
                      ) -> tuple[SceneConfig, ScaledStep | None]:
    """:func:`apply_overrides`, and how the fixed step was chosen when it followed h.

    A scene's fixed ``time.dt`` is chosen for its ``physics.h``: the acoustic limit
    C h / (c + u_max) is proportional to h, so a run whose h is overridden without a ``time.dt``
    of its own (the viewer's live preview, ``--set physics.h=...``, a sweep over h) takes
    dt x h / h_scene, the same Courant number as the scene's own. At the scene's h the step is
    the file's, so the paper's dt stays at the paper's h.
    """
    mapping = as_overrides(overrides)
    data = _given(to_plain(config))
    for key, value in mapping.items():
        set_dotted(data, key, value)
    new = build(SceneConfig, data, "")
    _check_scene_name(new)
    keys = set(mapping)
    may_follow = bool(keys & {"physics", "physics.h"}) and not keys & {"time", "time.dt"}
    if (may_follow and new.time.stepping == schema.Stepping.FIXED
            and new.physics.h != config.physics.h):
        dt = float(f"{config.time.dt * new.physics.h / config.physics.h:.12g}")
        new.time.dt = dt
        return new, ScaledStep(config.time.dt, config.physics.h, dt, new.physics.h)
    return new, None


# Keys of a scene file that name a place to write. A scene file may come from anyone, so it may
# only name a folder below the working directory; a command-line flag (--recordings, --out) is
# the user's own choice and may name any place.
OUTPUT_PATH_KEYS = (("run", "recordings"),)


def check_file_path(key: str, value: Any, origin: str) -> None:
    """Refuse an output folder named by a file (scene or sweep) that leaves the working
    directory; ``origin`` names the file for the message."""
    if tuple(key.split(".")) not in OUTPUT_PATH_KEYS:
        return
    if not isinstance(value, str):
        return
    path = Path(value)
    if path.is_absolute() or ".." in path.parts:
        raise ConfigError(f"{key} = {value!r} in {origin}: a file may only name a folder inside "
                          f"the working directory (relative, without '..'); give --recordings "
                          f"DIR on the command line to write elsewhere")


def _check_file_paths(data: dict, scene: str) -> None:
    for section, name in OUTPUT_PATH_KEYS:
        part = data.get(section)
        if isinstance(part, dict):
            check_file_path(f"{section}.{name}", part.get(name), f"scene file {scene}")


def _check_scene_name(config: SceneConfig) -> None:
    """The name goes into output file and folder names: a plain word, never a path."""
    name = config.scene.name
    if not name or any(c in name for c in "/\\") or name in (".", "..") or name.startswith("."):
        raise ConfigError(f"scene.name = {name!r}: used in output file names, so it must be a "
                          f"plain name (letters, digits, '-', '_'; no '/' and no leading '.')")


def parse_override(item: str) -> tuple[str, Any]:
    """Split ``physics.sound_speed=30`` into its key and its YAML-parsed value."""
    key, sep, text = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"override '{item}' must look like KEY=VALUE, e.g. run.duration=0.5")
    try:
        value = safe_load(text) if text.strip() else None
    except yaml.YAMLError:
        raise ConfigError(f"override {key}: cannot read value '{text}' as YAML") from None
    if value is None:
        raise ConfigError(f"override {key}: empty value; write {key}=VALUE")
    return key, value


def _yaml_value(value: Any) -> str:
    """A value as YAML text for an override: JSON, except non-finite floats, which JSON writes
    as NaN/Infinity (strings to YAML) and YAML as .nan/.inf."""
    if isinstance(value, float) and not math.isfinite(value):
        return ".nan" if math.isnan(value) else (".inf" if value > 0 else "-.inf")
    return json.dumps(value)


def as_override(key: str, value: Any) -> str:
    """``key=value`` as ``--set`` takes it (the inverse of :func:`parse_override`)."""
    return f"{key}={_yaml_value(value)}"


def _unknown_key(key: str, name: str, allowed: list[str]) -> ConfigError:
    hint = difflib.get_close_matches(name, allowed, n=1)
    did_you_mean = f" did you mean '{hint[0]}'?" if hint else ""
    return ConfigError(f"unknown key '{key}';{did_you_mean} allowed here: {', '.join(allowed)}")


def set_dotted(data: dict, key: str, value: Any) -> None:
    """Set ``a.b.0.c`` in the raw scene mapping, checking each step against the schema."""
    parts = key.split(".")
    node: Any = data
    tp: Any = SceneConfig
    for depth, name in enumerate(parts):
        here = ".".join(parts[: depth + 1])
        last = depth == len(parts) - 1
        item_tp = list_item_type(tp)
        if item_tp is not None and is_section(item_tp):
            if not name.isdigit():
                raise ConfigError(f"'{here}': '{name}' must be a list index (0, 1, ...)")
            index = int(name)
            if not isinstance(node, list) or index >= len(node):
                size = len(node) if isinstance(node, list) else 0
                raise ConfigError(f"'{here}': index {index} is out of range; the list has "
                                  f"{size} item(s)")
            if last:
                node[index] = value
                return
            node, tp = node[index], item_tp
            continue
        if not is_section(tp):
            raise ConfigError(f"'{here}': '{'.'.join(parts[:depth])}' is a value, not a section")
        hints = field_types(section_type(tp))
        if name not in hints:
            raise _unknown_key(here, name, list(hints))
        if last:
            node[name] = value
            return
        child = node.get(name)
        if child is None:
            child = [] if list_item_type(hints[name]) is not None else {}
            node[name] = child
        node, tp = child, section_type(hints[name])


def build(cls: type, data: Any, prefix: str) -> Any:
    """Turn a raw mapping into the section ``cls``, validating every key and value."""
    where = prefix.rstrip(".") or "the scene"
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"'{where}' must be a mapping of keys, got {_show(data)}")
    hints = field_types(cls)
    for name in data:
        if name not in hints:
            raise _unknown_key(f"{prefix}{name}", str(name), list(hints))
    fields = schema.fields_of(cls)
    values = {}
    for name, tp in hints.items():
        key = f"{prefix}{name}"
        if name not in data:
            continue
        values[name] = _convert(key, data[name], tp, fields[name].metadata)
    return cls(**values)


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _convert(key: str, value: Any, tp: Any, meta: dict) -> Any:
    if is_section(tp):
        # a named optional section with no keys ("surfer:") takes every default
        return build(section_type(tp), value, key + ".")
    item_tp = list_item_type(tp)
    if item_tp is not None:
        if not isinstance(value, list):
            raise ConfigError(f"{key} = {_show(value)}: must be a list")
        if is_section(item_tp):
            return [build(item_tp, v, f"{key}.{i}.") for i, v in enumerate(value)]
        return [_convert(f"{key}.{i}", v, item_tp, meta) for i, v in enumerate(value)]
    if typing.get_origin(tp) is tuple:
        n = len(typing.get_args(tp))
        if not isinstance(value, (list, tuple)) or len(value) != n:
            shape = "[x, y, z]" if n == 3 else "[low, high]" if n == 2 else ""
            raise ConfigError(f"{key} = {_show(value)}: must be a list of {n} numbers {shape}")
        return tuple(_number(f"{key}.{i}", v, meta) for i, v in enumerate(value))
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} = {_show(value)}: must be true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key} = {_show(value)}: must be a string ({describe_range(meta)})")
        choices = meta.get("choices")
        if choices and value not in choices:
            hint = difflib.get_close_matches(value, choices, n=1)
            did_you_mean = f"; did you mean '{hint[0]}'?" if hint else ""
            raise ConfigError(f"{key} = '{value}': must be one of "
                              f"{', '.join(choices)}{did_you_mean}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key} = {_show(value)}: must be a whole number "
                              f"({describe_range(meta)})")
        _check_range(key, value, meta)
        return value
    if tp is float:
        return _number(key, value, meta)
    raise TypeError(f"schema type {tp!r} of {key} is not supported")  # a bug in schema.py


def _number(key: str, value: Any, meta: dict) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{key} = {_show(value)}: must be a number ({describe_range(meta)})")
    value = float(value)
    _check_range(key, value, meta)
    return value


def _check_range(key: str, value: float, meta: dict) -> None:
    if not math.isfinite(value):
        raise ConfigError(f"{key} = {value}: must be a finite number ({describe_range(meta)})")
    if not in_range(value, meta):
        unit = f" {meta['unit']}" if meta.get("unit") else ""
        raise ConfigError(f"{key} = {value:g}: must be {describe_range(meta)}{unit}")


# --------------------------------------------------------------------------------------------
# Printing the resolved configuration
# --------------------------------------------------------------------------------------------


def to_plain(config: Any) -> Any:
    """A configuration as plain dicts, lists and scalars, ready for YAML or JSON."""
    if dataclasses.is_dataclass(config):
        return {f.name: to_plain(getattr(config, f.name)) for f in dataclasses.fields(config)}
    if isinstance(config, (list, tuple)):
        return [to_plain(v) for v in config]
    return config


def dump_yaml(config: SceneConfig, describe: bool = False) -> str:
    """The fully resolved configuration as YAML; with ``describe``, each key carries a comment
    giving its unit, admissible range and meaning."""
    lines: list[str] = []
    _dump_section(config, 0, describe, lines)
    return "\n".join(lines) + "\n"


def _scalar(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_scalar(v) for v in value) + "]"
    text = yaml.safe_dump(value, default_flow_style=True, width=10_000).strip()
    return text.removesuffix("\n...").removesuffix("...").strip()


def _comment(meta: dict, value: Any) -> str:
    unit = f"[{meta['unit']}] " if meta.get("unit") else ""
    if isinstance(value, bool):
        admits = "true or false"
    elif isinstance(value, str) and not meta.get("choices"):
        admits = "text"
    else:
        admits = describe_range(meta)
    return f"  # {unit}{admits}; {meta.get('doc', '')}"


def _dump_section(obj: Any, indent: int, describe: bool, lines: list[str]) -> None:
    pad = "  " * indent
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if value is None:
            continue  # an optional part this scene does not have
        note = f"  # {f.metadata.get('doc', '')}" if describe and f.metadata.get("doc") else ""
        if dataclasses.is_dataclass(value):
            lines.append(f"{pad}{f.name}:{note}")
            _dump_section(value, indent + 1, describe, lines)
        elif isinstance(value, list) and value and dataclasses.is_dataclass(value[0]):
            lines.append(f"{pad}{f.name}:{note}")
            for item in value:
                sub: list[str] = []
                _dump_section(item, indent + 2, describe, sub)
                first = sub[0].lstrip()
                lines.append(f"{pad}  - {first}")
                lines.extend(sub[1:])
        else:
            comment = _comment(f.metadata, value) if describe else ""
            lines.append(f"{pad}{f.name}: {_scalar(value)}{comment}")
