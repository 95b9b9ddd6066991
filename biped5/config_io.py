"""A run's settings in files: TOML in and out, and the config a log was made with.

A TOML file maps one-to-one onto the config dataclasses: top-level keys are
``WalkConfig`` fields, the tables ``[nmpc]``, ``[sqp]``, ``[plant]`` (and nested ones
such as ``[plant.baumgarte]``) their sections; ``[terrain]`` (``spec`` or ``points``) is
the plant's ground, and may also be written ``[plant.terrain]``. ``config_to_toml`` writes every field, so
``load_config`` of its text rebuilds an equal config (floats round-trip exactly).
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .nmpc import NmpcConfig
from .plant import PlantConfig
from .scenario import WalkConfig
from .sqp import SqpSettings

SECTIONS = {"nmpc": NmpcConfig, "sqp": SqpSettings, "plant": PlantConfig}


def _build(cls, values: dict, where: str, table: str = ""):
    """``cls(**values)`` with nested tables built into their dataclasses, lists into the
    tuples a field defaults to, and unknown keys refused with the closest known one.
    ``table`` ("nmpc", "plant.baumgarte", "" at the top) names the TOML table in messages."""
    source, where = where, (f"[{table}] of {where}" if table else where)
    if not isinstance(values, dict):
        raise ConfigError(f"{where} must be a table of {cls.__name__} keys, got {values!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in values:
        if key not in fields:
            close = difflib.get_close_matches(key, fields, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise ConfigError(f"unknown key '{key}' in {where}{hint}; allowed: {sorted(fields)}")
    values = dict(values)
    for key, value in values.items():
        default = fields[key].default
        if isinstance(value, dict) and dataclasses.is_dataclass(default):
            values[key] = _build(type(default), value, source, f"{table}.{key}" if table else key)
        elif isinstance(value, list) and isinstance(default, tuple):
            values[key] = tuple(value)
    try:
        return cls(**values)
    except (TypeError, ConfigError) as error:
        raise ConfigError(f"{where}: {error}") from None


def config_from_dict(data: dict, where: str = "config") -> WalkConfig:
    """The WalkConfig of nested plain dicts (a TOML document, or ``log.meta["config"]``)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where} must be a table of WalkConfig keys, got {data!r}")
    data = dict(data)
    if "terrain" in data:  # the ground's own table: the plant's terrain
        plant = dict(data.get("plant") or {})
        if "terrain" in plant:
            raise ConfigError(f"{where}: give the terrain once, in [terrain] or in [plant.terrain]")
        data["plant"] = {**plant, "terrain": data.pop("terrain")}
    sections = {name: _build(cls, data.pop(name, {}), where, name) for name, cls in SECTIONS.items()}
    return _build(WalkConfig, {**data, **sections}, where)


def load_config(path: str | Path, **overrides) -> WalkConfig:
    """Read a TOML config (module docstring). A relative ``urdf`` path is taken relative
    to the TOML file's folder, not to the working directory. ``overrides`` replace
    top-level keys. Pipes work (``--config <(biped5 config ...)``)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib
    path = Path(path)
    if not path.exists() or path.is_dir():
        raise ConfigError(f"config file not found: {path}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise ConfigError(f"{path}: malformed TOML ({error})") from None
    except OSError as error:
        raise ConfigError(f"config file {path} cannot be read ({error.strerror})") from None
    urdf = data.get("urdf")
    if isinstance(urdf, str) and not Path(urdf).is_absolute():
        data["urdf"] = str((path.parent / urdf).resolve())
    return config_from_dict({**data, **overrides}, str(path))


def config_from_log(path: str | Path) -> WalkConfig:
    """The WalkConfig a saved log (NPZ) was made with. A key the log does not record (added
    since) takes today's default; the log's ``versions`` name the code that made it
    (``versions.source_digest``), on which it reruns bit for bit."""
    from .log import WalkLog

    meta = WalkLog.read_meta(path)
    if "config" not in meta:
        raise ConfigError(f"{path} records no config (a log from before biped5 stored it?)")
    return config_from_dict(dict(meta["config"]), f"the config of {path}")


def _toml_value(value: Any, default: Any, where: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v, None, where) for v in value) + "]"
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string uses JSON's escapes
    if isinstance(value, int) and not isinstance(default, float):
        return str(int(value))
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{where} = {value!r} cannot be written to TOML") from None
    if math.isnan(number):
        return "nan"
    if math.isinf(number):
        return "inf" if number > 0 else "-inf"
    return repr(number)  # the shortest text that reads back as the same double


def _toml_table(obj, prefix: str) -> list[str]:
    """``key = value`` lines of a dataclass, then its nested dataclasses as sub-tables."""
    lines, tables = [], []
    for field in dataclasses.fields(obj):
        value, where = getattr(obj, field.name), f"{prefix}{field.name}"
        if dataclasses.is_dataclass(value):
            tables.append((f"{prefix}{field.name}", value))
        elif value is None:
            if field.default is not None:
                raise ConfigError(f"{where} = None has no TOML form (its default is {field.default!r})")
            lines.append(f"# {field.name}: not set (None)")
        else:
            lines.append(f"{field.name} = {_toml_value(value, field.default, where)}")
    for name, table in tables:
        lines += ["", f"[{name}]", *_toml_table(table, f"{name}.")]
    return lines


def config_to_toml(config: WalkConfig) -> str:
    """Every field of the config as TOML text that ``load_config`` reads back equal."""
    if not isinstance(config, WalkConfig):
        raise ConfigError(f"config must be a WalkConfig, got {config!r}")
    return "\n".join(["# biped5 walk config (every field; `biped5 walk --config FILE`)", *_toml_table(config, "")]) + "\n"
