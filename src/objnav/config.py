"""One config system: nested dataclasses filled from YAML profiles, strictly.

Every stage owns the dataclass of its settings (``objnav.sim.config.SimConfig`` ...);
this module composes them into :class:`Config` and loads a profile (``cpu`` or
``paper``) plus optional overrides. A key that no dataclass declares is an error that
names the file and the dotted key: a mistyped setting must never be silently ignored.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, TypeVar

import yaml

from objnav.errors import UserError
from objnav.agents.config import AgentConfig
from objnav.agents.drq_config import DrqConfig
from objnav.agents.semexp_config import SemExpConfig
from objnav.mapping.config import MappingConfig
from objnav.planning.config import PlannerConfig
from objnav.sim.config import SimConfig
from objnav.task.config import TaskConfig
from objnav.train.config import TrainConfig

PROFILE_DIR = Path(__file__).parent / "configs"
PROFILES = ("cpu", "paper")

T = TypeVar("T")


class ConfigError(UserError, ValueError):
    """A config file or override that does not match the declared settings."""


@dataclass
class Config:
    """All settings of a run; each section belongs to one pipeline stage."""

    profile: str = "cpu"
    seed: int = 0
    sim: SimConfig = field(default_factory=SimConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    semexp: SemExpConfig = field(default_factory=SemExpConfig)
    drq: DrqConfig = field(default_factory=DrqConfig)
    train: TrainConfig = field(default_factory=TrainConfig)


def _convert(value: Any, annotation: Any, where: str, source: str) -> Any:
    """Convert a YAML value to the declared type, or raise naming the key."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if dataclasses.is_dataclass(annotation):
        if not isinstance(value, dict):
            raise ConfigError(f"{source}: '{where}' must be a mapping, got {value!r}")
        return from_dict(annotation, value, source=source, prefix=where)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        # The first member the value converts to wins (``str | int | tuple[str, ...]``).
        inner = [a for a in args if a is not type(None)]
        errors = []
        for member in inner:
            try:
                return _convert(value, member, where, source)
            except ConfigError as err:
                errors.append(str(err))
        if len(errors) == 1:
            raise ConfigError(errors[0])
        names = " or ".join(getattr(a, "__name__", str(a)) for a in inner)
        raise ConfigError(f"{source}: '{where}' must be {names}, got {value!r}")
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{source}: '{where}' must be a list, got {value!r}")
        item = args[0] if args else Any
        seq = [_convert(v, item, f"{where}[{i}]", source) for i, v in enumerate(value)]
        return tuple(seq) if origin is tuple else seq
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{source}: '{where}' must be a number, got {value!r}")
        return float(value)
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{source}: '{where}' must be an integer, got {value!r}")
        return value
    if annotation is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: '{where}' must be true or false, got {value!r}")
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(f"{source}: '{where}' must be a string, got {value!r}")
        return value
    return value


def from_dict(cls: type[T], data: dict[str, Any], source: str = "<dict>", prefix: str = "") -> T:
    """Build dataclass ``cls`` from ``data``; unknown keys raise :class:`ConfigError`."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - names)
    if unknown:
        where = f"{prefix}.{unknown[0]}" if prefix else unknown[0]
        raise ConfigError(
            f"{source}: unknown config key '{where}' (known keys of "
            f"'{prefix or 'top level'}': {', '.join(sorted(names))})"
        )
    kwargs = {
        key: _convert(value, hints[key], f"{prefix}.{key}" if prefix else key, source)
        for key, value in data.items()
    }
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if callable(validate):
        try:
            validate()
        except ValueError as err:
            raise ConfigError(f"{source}: {prefix or 'config'}: {err}") from err
    return obj


def merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Deep-merge two plain dicts, ``override`` winning."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def parse_override(text: str) -> dict[str, Any]:
    """Turn ``"sim.width=320"`` into ``{"sim": {"width": 320}}`` (value parsed as YAML)."""
    if "=" not in text:
        raise ConfigError(f"override '{text}' must look like section.key=value")
    key, raw = text.split("=", 1)
    value: Any = yaml.safe_load(raw)
    for part in reversed(key.strip().split(".")):
        value = {part: value}
    return value


def read_yaml(path: Path) -> dict[str, Any]:
    """Read a YAML mapping, with an error naming the file when it is not one."""
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except FileNotFoundError as err:
        raise ConfigError(f"{path}: config file not found") from err
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from err
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    return data


def load_config(
    profile: str = "cpu",
    config_file: Path | None = None,
    overrides: list[str] | None = None,
) -> Config:
    """Load a built-in profile, then an optional user YAML file, then ``key=value`` overrides."""
    if profile not in PROFILES:
        raise ConfigError(f"unknown profile '{profile}' (choose one of {', '.join(PROFILES)})")
    profile_path = PROFILE_DIR / f"{profile}.yaml"
    data = {"profile": profile, **read_yaml(profile_path)}
    cfg = from_dict(Config, data, source=str(profile_path))
    # Validate after each layer so an error names the layer that brought the bad key.
    layers = [(str(config_file), read_yaml(Path(config_file)))] if config_file else []
    layers += [(f"override '{text}'", parse_override(text)) for text in overrides or []]
    for source, layer in layers:
        data = merge(data, layer)
        cfg = from_dict(Config, data, source=source)
    return cfg


def to_dict(cfg: Any) -> dict[str, Any]:
    """Plain-dict view of a config (for YAML dumps, checkpoints, results)."""
    return dataclasses.asdict(cfg)


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested settings as ``{"section.key": value}`` (tuples as lists, as JSON/YAML give them back)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = list(v) if isinstance(v, tuple) else v
    return out


def differences(old: dict[str, Any], new: dict[str, Any], ignore: Callable[[str], bool] = lambda key: False,
                order: Callable[[str], Any] = lambda key: key) -> list[str]:
    """'key: was X, now Y' for every flattened setting that differs and ``ignore`` keeps."""
    a, b = flatten(old), flatten(new)
    return [f"{k}: was {a.get(k)!r}, now {b.get(k)!r}" for k in sorted(set(a) | set(b), key=order)
            if a.get(k) != b.get(k) and not ignore(k)]


def with_changes(cfg: Config, section: str, changes: dict[str, Any], source: str) -> Config:
    """``cfg`` with ``changes`` made to one section (e.g. from ``--frames``), validated like
    a YAML layer: a bad value is a :class:`ConfigError` naming ``source`` and the key."""
    if not changes:
        return cfg
    data = merge(to_dict(cfg), {section: changes})
    return from_dict(Config, data, source=source)
