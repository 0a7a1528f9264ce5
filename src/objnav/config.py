"""One config system: nested dataclasses filled from YAML profiles, strictly.

Every stage owns the dataclass of its settings (``objnav.sim.config.SimConfig`` ...); the
run config that composes them all lives at the top (:mod:`objnav.train.config`), so this
foundation imports no stage. Here: loading a profile (``cpu`` or ``paper``) plus optional
overrides into any such dataclass, and reading the settings files of older objnav
versions (:func:`upgrade_legacy`). A key that no dataclass declares is an error that names
the file and the dotted key: a mistyped setting must never be silently ignored.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import enum
import types
import typing
from pathlib import Path
from typing import Any, Callable, TypeVar

import yaml

from objnav.errors import UserError

PROFILE_DIR = Path(__file__).parent / "configs"
PROFILES = ("cpu", "paper")
# Keys that earlier versions wrote into stored configs (checkpoints, run files), each with
# the value that means what the current defaults mean: dropped when they hold it.
RETIRED_KEYS: dict[str, Any] = {
    "task.actuation_noise": False,  # now robot.actuation (README, "A realistic robot")
    "task.odometry_noise": False,  # now robot.pose
    "agent.segmenter": "ground-truth",  # now perception.kind ("gt")
}

T = TypeVar("T")
E = TypeVar("E", bound=enum.Enum)


class ConfigError(UserError, ValueError):
    """A config file or override that does not match the declared settings."""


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
    if isinstance(annotation, type) and issubclass(annotation, enum.Enum):
        try:
            return annotation(value)
        except ValueError as err:
            raise ConfigError(f"{source}: '{where}' must be one of {choices(annotation)}, got {value!r}") from err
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


def choices(kind: type[enum.Enum]) -> str:
    """The values of an enum setting, for messages: ``"end, stop"``."""
    return ", ".join(str(m.value) for m in kind)


def choice(kind: type[E], value: Any, what: str) -> E:
    """``value`` as a member of the enum ``kind`` (a member passes through); a value that
    is none of them is a ``ValueError`` naming ``what`` and the choices."""
    try:
        return kind(value)
    except ValueError:
        raise ValueError(f"unknown {what} '{value}' (choose one of {choices(kind)})") from None


def from_dict(cls: type[T], data: dict[str, Any], source: str = "<dict>", prefix: str = "") -> T:
    """Build dataclass ``cls`` from ``data``; unknown keys raise :class:`ConfigError`."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - names)
    if unknown:
        where = f"{prefix}.{unknown[0]}" if prefix else unknown[0]
        moved = _moved_hint(prefix, unknown[0])
        close = [] if moved else difflib.get_close_matches(unknown[0], sorted(names), n=1)  # a typo's fix
        guess = f", did you mean '{close[0]}'?" if close else ""
        raise ConfigError(
            f"{source}: unknown config key '{where}'{guess} (known keys of "
            f"'{prefix or 'top level'}': {', '.join(sorted(names))}){moved}"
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
    try:
        value: Any = yaml.safe_load(raw)
    except yaml.YAMLError as err:
        raise ConfigError(f"override '{text}': the value '{raw}' is not valid YAML: {yaml_reason(err)}",
                          field=key.strip()) from None
    for part in reversed(key.strip().split(".")):
        value = {part: value}
    return value


def yaml_reason(err: yaml.YAMLError) -> str:
    """A YAML error in one line, positions as 'line L, column C' (not the parser's
    ``"<unicode string>"``): the caller names the file or the override."""
    if isinstance(err, yaml.MarkedYAMLError):
        parts = []
        if err.problem_mark is not None:
            parts.append(f"line {err.problem_mark.line + 1}, column {err.problem_mark.column + 1}: ")
        parts.append(err.problem or "invalid")
        if err.context:
            where = err.context_mark
            since = f" from line {where.line + 1}, column {where.column + 1}" if where is not None else ""
            parts.append(f" ({err.context}{since})")
        return "".join(parts)
    if isinstance(err, yaml.reader.ReaderError):
        char = f"#x{err.character:04x}" if isinstance(err.character, int) else repr(err.character)
        return f"character {err.position + 1}: {err.reason} ({char})"
    return " ".join(str(err).split())


def read_yaml(path: Path) -> dict[str, Any]:
    """Read a YAML mapping, with an error naming the file when it is not one."""
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except FileNotFoundError as err:
        raise ConfigError(f"{path}: config file not found", file=path) from err
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not a UTF-8 text file (byte {err.start} is 0x{err.object[err.start]:02x}); "
                          "a config file is YAML text", file=path) from None
    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {yaml_reason(err)}", file=path) from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping", file=path)
    return data


def load_profile(
    cls: type[T],
    profile: str = "cpu",
    config_file: Path | None = None,
    overrides: list[str] | None = None,
) -> T:
    """Load a built-in profile into ``cls``, then an optional user YAML file, then ``key=value`` overrides."""
    if profile not in PROFILES:
        raise ConfigError(f"unknown profile '{profile}' (choose one of {', '.join(PROFILES)})")
    profile_path = PROFILE_DIR / f"{profile}.yaml"
    data = {"profile": profile, **read_yaml(profile_path)}
    cfg = from_dict(cls, data, source=str(profile_path))
    # Validate after each layer so an error names the layer that brought the bad key.
    layers = [(str(config_file), read_yaml(Path(config_file)))] if config_file else []
    layers += [(f"override '{text}'", parse_override(text)) for text in overrides or []]
    for source, layer in layers:
        data = merge(data, layer)
        cfg = from_dict(cls, data, source=source)
    return cfg


def _plain(items: list[tuple[str, Any]]) -> dict[str, Any]:
    return {k: v.value if isinstance(v, enum.Enum) else v for k, v in items}


def upgrade_stored(data: dict[str, Any], cls: type[Any], source: str = "<stored config>") -> dict[str, Any]:
    """A stored config as this version writes it for the config class ``cls`` (the run config):
    older layouts read (:func:`upgrade_legacy`), new keys at their defaults."""
    return to_dict(from_dict(cls, upgrade_legacy(data, source), source=source))


def to_dict(cfg: Any) -> dict[str, Any]:
    """Plain-dict view of a config (for YAML dumps, checkpoints, results): enums as their values."""
    return dataclasses.asdict(cfg, dict_factory=_plain)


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


def with_changes(cfg: T, section: str, changes: dict[str, Any], source: str) -> T:
    """``cfg`` with ``changes`` made to one section (e.g. from ``--frames``), validated like
    a YAML layer: a bad value is a :class:`ConfigError` naming ``source`` and the key."""
    if not changes:
        return cfg
    return from_dict(type(cfg), merge(to_dict(cfg), {section: changes}), source=source)


# ---------------------------------------------------------------- value checks
@dataclasses.dataclass(frozen=True)
class Bounds:
    """The range a numeric setting must lie in (None: unbounded on that side); ``validate``
    methods check their fields with :func:`check_bounds` so each rule is written once."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False  # lo itself is outside
    hi_open: bool = False

    def holds(self, value: float) -> bool:
        above = self.lo is None or (value > self.lo if self.lo_open else value >= self.lo)
        below = self.hi is None or (value < self.hi if self.hi_open else value <= self.hi)
        return above and below

    def describe(self) -> str:
        if self.hi is None:
            return f"{'>' if self.lo_open else '>='} {self.lo:g}"
        if self.lo is None:
            return f"{'<' if self.hi_open else '<='} {self.hi:g}"
        return f"in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"


AT_LEAST_ONE = Bounds(1)
POSITIVE = Bounds(0, lo_open=True)
NON_NEGATIVE = Bounds(0)
UNIT_INTERVAL = Bounds(0, 1)


def check_bounds(obj: Any, section: str, bounds: dict[str, Bounds]) -> None:
    """``ValueError`` naming ``section.field``, its range and its value for the first field of
    ``obj`` outside its :class:`Bounds`."""
    for name, rule in bounds.items():
        value = getattr(obj, name)
        if not rule.holds(value):
            raise ValueError(f"{section}.{name} must be {rule.describe()}, got {value}")


# ---------------------------------------------------------------- older settings files
EMBODIMENT = "embodiment"
# Where the body's settings lived before the embodiment section: section -> moved keys.
LEGACY_MOVED = {
    "sim": ("agent_radius_m", "agent_height_m", "camera_height_m", "obstacle_min_height_m"),
    "task": ("forward_step_m", "turn_angle_deg", "success_distance_m"),
    "agent": ("decision_interval",),
}
# Copies that older versions kept in step by checks: (section, key) -> the embodiment key.
LEGACY_COPIES = {
    ("planner", "agent_radius_m"): "agent_radius_m",
    ("planner", "success_distance_m"): "success_distance_m",
    ("mapping", "obstacle_min_height_m"): "obstacle_min_height_m",
    ("mapping", "obstacle_max_height_m"): "agent_height_m",
    ("drq", "decision_interval_steps"): "decision_interval",
}
# planner.collision_width_m was the body's diameter spelled out; now None means that.
DIAMETER_PER_RADIUS = 2.0


def _moved_hint(section: str, key: str) -> str:
    """Where a key of an older layout lives now ('' when it never moved)."""
    own = key if key in LEGACY_MOVED.get(section, ()) else LEGACY_COPIES.get((section, key))
    return f"; the body's settings moved to '{EMBODIMENT}.{own}'" if own else ""


def _drop_retired(data: dict[str, Any], source: str) -> None:
    """Drop :data:`RETIRED_KEYS` holding their retired value; another value is an error."""
    for dotted, value in RETIRED_KEYS.items():
        *parents, leaf = dotted.split(".")
        node: Any = data
        for part in parents:
            node = node.get(part) if isinstance(node, dict) else None
        if isinstance(node, dict) and leaf in node:
            if node[leaf] != value:
                raise ConfigError(f"{source}: '{dotted}: {node[leaf]!r}' is no longer supported "
                                  f"(only {value!r}; see RETIRED_KEYS in objnav.config)")
            del node[leaf]


def upgrade_legacy(data: dict[str, Any], source: str = "<dict>") -> dict[str, Any]:
    """Settings written by an older objnav, in today's layout (a copy; keys it does not know stay).

    Retired keys (:data:`RETIRED_KEYS`) are dropped. Checkpoints, policy files and
    ``run.json`` written before the ``embodiment`` section store the body in the ``sim``,
    ``task`` and ``agent`` sections plus copies elsewhere; it moves to ``embodiment``, and
    the copies must agree with what they copy (a run whose copies differed cannot be
    expressed now: an error naming it).
    """
    if not isinstance(data, dict):
        return data
    out = copy.deepcopy(data)
    _drop_retired(out, source)
    if EMBODIMENT in out or not any(
            isinstance(out.get(sec), dict) and key in out[sec] for sec, keys in LEGACY_MOVED.items() for key in keys):
        return out
    body: dict[str, Any] = {}
    for section, keys in LEGACY_MOVED.items():
        for key in keys:
            if key in out.get(section, {}):
                body[key] = out[section].pop(key)
    for (section, key), own in LEGACY_COPIES.items():
        if key in out.get(section, {}):
            value = out[section].pop(key)
            if own in body and value != body[own]:
                raise ConfigError(f"{source}: '{section}.{key}' ({value}) differs from the body's {own} "
                                  f"({body[own]}); such a run cannot be read by this objnav")
    planner = out.get("planner", {})
    radius = body.get("agent_radius_m")
    if radius is not None and planner.get("collision_width_m") == DIAMETER_PER_RADIUS * radius:
        planner["collision_width_m"] = None
    out[EMBODIMENT] = body
    return out
