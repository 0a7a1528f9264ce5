"""Typed reads of stored fields: every stage's files (a segmenter's weights record, a
report's ``metrics.json``, an evaluation's ``summary.json``) read through one checker.

A field of the wrong kind is one error line naming the file and the field's full path
(``record.history[3]``, ``categories.chair.iou``, ``per_house["val/h.glb"].spl``), never a
``KeyError`` deep in a report; the error is the reading stage's own :class:`UserError`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping, TypeVar

from objnav.errors import UserError

SHOWN_CHARS = 60  # a wrong value's text longer than this is cut (a container: shown by its type)
SHOWN_ITEMS, SHOWN_DEPTH = 8, 3  # a container beyond these is shown by its type without making its text
T = TypeVar("T")
MISSING: Any = object()  # the default of a required field


def is_number(value: Any) -> bool:
    """An int or float (NaN included), not a bool."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def is_integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _small(value: Any, depth: int = 0) -> bool:
    """A value whose text is cheap to make: a scalar, or a few of them in nested containers
    (never a tensor, whose text could be megabytes)."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return True
    if isinstance(value, (dict, list, tuple)) and len(value) <= SHOWN_ITEMS and depth < SHOWN_DEPTH:
        items = [*value.keys(), *value.values()] if isinstance(value, dict) else value
        return all(_small(v, depth + 1) for v in items)
    return False


def shown(value: Any) -> str:
    """A wrong value, short, for a message: a tensor or array by its shape, a large container
    by its type, long text cut."""
    if hasattr(value, "shape") and hasattr(value, "dtype"):
        return f"a tensor of shape {tuple(value.shape)}"
    if not _small(value):
        return f"a {type(value).__name__}"
    text = repr(value)
    if len(text) <= SHOWN_CHARS:
        return text
    return f"a {type(value).__name__}" if isinstance(value, (dict, list, tuple)) else text[:SHOWN_CHARS] + "..."


class FieldCheck:
    """Reads fields of one stored mapping; ``error`` (a :class:`UserError` class) names what is wrong."""

    def __init__(self, file: Path | str, error: type[UserError], prefix: str = "") -> None:
        self.file, self.error, self.prefix = file, error, prefix

    def name(self, key: str) -> str:
        """The full path of field ``key`` ("record.history", "categories.chair.iou")."""
        return f"{self.prefix}.{key}" if self.prefix and not key.startswith("[") else f"{self.prefix}{key}"

    def at(self, key: str) -> "FieldCheck":
        """The check of the mapping held in field ``key``."""
        return FieldCheck(self.file, self.error, self.name(key))

    def fail(self, field: str, what: str, value: Any) -> UserError:
        """The error for ``field`` (a full path) that should be ``what`` but holds ``value``."""
        return self.error(f"{self.file}: field '{field}' must be {what}, got {shown(value)}", file=self.file,
                          field=field)

    def wrong(self, what: str, value: Any) -> UserError:
        """The error for this check's own field (its prefix), which should be ``what``."""
        return self.fail(self.prefix, what, value)

    def lacking(self, key: str) -> UserError:
        """The error for a required field ``key`` that is absent."""
        field = self.name(key)
        return self.error(f"{self.file}: field '{field}' missing", file=self.file, field=field)

    def mapping(self, value: Any, what: str = "a mapping") -> Mapping[str, Any]:
        """``value`` (this check's own field) if it is a mapping."""
        if not isinstance(value, Mapping):
            raise self.wrong(what, value)
        return value

    def get(self, data: Mapping[str, Any], key: str, ok: Callable[[Any], bool], what: str,
            default: Any = MISSING) -> Any:
        """Field ``key`` of ``data`` if ``ok`` says it fits; ``default`` when absent (required without one)."""
        if key not in data:
            if default is MISSING:
                raise self.fail(self.name(key), what, None)
            return default
        value = data[key]
        if not ok(value):
            raise self.fail(self.name(key), what, value)
        return value

    def number(self, data: Mapping[str, Any], key: str, default: Any = MISSING) -> float:
        """An int or float field, kept as stored (an int written back stays an int)."""
        return self.get(data, key, is_number, "a number", default)

    def integer(self, data: Mapping[str, Any], key: str, default: Any = MISSING) -> int:
        return self.get(data, key, is_integer, "an integer", default)

    def text(self, data: Mapping[str, Any], key: str, default: Any = MISSING) -> str:
        return self.get(data, key, lambda v: isinstance(v, str), "a string", default)

    def flag(self, data: Mapping[str, Any], key: str, default: Any = MISSING) -> bool:
        return self.get(data, key, lambda v: isinstance(v, bool), "true or false", default)

    def optional(self, data: Mapping[str, Any], key: str, read: Callable[[Mapping[str, Any], str], T]) -> T | None:
        """Field ``key`` read by ``read`` (one of the methods above), None when absent or null."""
        return None if data.get(key) is None else read(data, key)
