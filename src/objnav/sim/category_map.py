"""How a dataset's own category names become objnav's (:mod:`objnav.sim.categories`).

A category map file maps dataset names to objnav categories, either as YAML (a mapping
``name: category``) or as CSV (two columns ``name,category``; a first row
``name,category`` is a header). Names are matched case-insensitively with runs of spaces,
underscores and hyphens read as one space, so ``TV_Monitor`` finds ``tv monitor``. A name
the map does not list is looked up among objnav's own categories; anything else is
``other`` (an obstacle that is never a goal), and the loader warns once listing them.

Shipped maps (package data, named by their stem): ``hm3d`` for HM3D-Semantics' raw
object names and ``mp3d`` for Matterport3D's mpcat40 names. Both send the Habitat
ObjectNav challenge goals to ours: HM3D v2's chair, bed, plant, toilet, tv_monitor and
sofa, and the same six among MP3D's 21 (chair, sofa, plant, bed, toilet, tv_monitor);
MP3D's other 15 and the common furniture names go to objnav's distractor classes or to
``other``.
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Mapping

import yaml

from objnav.sim.categories import CATEGORIES, OTHER, VOID

SHIPPED_DIR = "category_maps"
SHIPPED_SUFFIX = ".yaml"
CSV_HEADER = ("name", "category")
_SEPARATORS = re.compile(r"[\s_\-]+")
# Habitat's ObjectNav task names (HM3D v2 and MP3D episode files) that differ from ours.
# Episode files name their goal categories this way whatever the scene dataset.
HABITAT_GOAL_NAMES: dict[str, str] = {
    "sofa": "couch",
    "plant": "potted plant",
    "tv_monitor": "tv",
}


class CategoryMapError(ValueError):
    """A category map file that cannot be used; the message names the file and the entry."""


def normalize_name(name: str) -> str:
    """The lookup key of a label: lower case, separators folded to single spaces."""
    return _SEPARATORS.sub(" ", str(name).strip().lower()).strip()


_OURS = {normalize_name(c): c for c in CATEGORIES if c != VOID}


@dataclass(frozen=True)
class CategoryNameMap:
    """Dataset name -> objnav category; ``source`` says where the map came from."""

    names: Mapping[str, str] = field(default_factory=dict)
    source: str = "objnav"

    def resolve(self, name: str) -> str | None:
        """The objnav category of a dataset label, or None when neither the map nor ours knows it."""
        key = normalize_name(name)
        if key in self.names:
            return self.names[key]
        return _OURS.get(key)

    def category(self, name: str) -> str:
        """The objnav category of a dataset label, ``other`` for an unknown one."""
        return self.resolve(name) or OTHER


IDENTITY = CategoryNameMap()


def shipped_maps() -> list[str]:
    """Names of the maps shipped with objnav (``hm3d``, ``mp3d``)."""
    folder = resources.files("objnav.sim").joinpath(SHIPPED_DIR)
    return sorted(p.name[: -len(SHIPPED_SUFFIX)] for p in folder.iterdir() if p.name.endswith(SHIPPED_SUFFIX))


def load_category_map(spec: str | Path | None) -> CategoryNameMap:
    """A map from a shipped name (``hm3d``, ``mp3d``), a .yaml/.yml/.csv file, or None (objnav's names)."""
    if spec is None or str(spec) == "":
        return IDENTITY
    text_spec = str(spec)
    if text_spec in shipped_maps():
        res = resources.files("objnav.sim").joinpath(SHIPPED_DIR, text_spec + SHIPPED_SUFFIX)
        return _parse_yaml(res.read_text(encoding="utf-8"), f"shipped map '{text_spec}'")
    path = Path(spec)
    if not path.is_file():
        raise CategoryMapError(f"{path}: category map not found (shipped maps: {', '.join(shipped_maps())})")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise CategoryMapError(f"{path}: cannot read the category map: {err}") from None
    if path.suffix.lower() == ".csv":
        return _parse_csv(text, str(path))
    if path.suffix.lower() in (".yaml", ".yml"):
        return _parse_yaml(text, str(path))
    raise CategoryMapError(f"{path}: a category map must be .yaml, .yml or .csv")


def _entry(names: dict[str, str], name: object, category: object, where: str) -> None:
    if not isinstance(name, str) or not name.strip():
        raise CategoryMapError(f"{where}: dataset name must be a non-empty string, got {name!r}")
    if not isinstance(category, str) or normalize_name(category) not in _OURS:
        raise CategoryMapError(f"{where}: '{name}' maps to {category!r}, not an objnav category "
                               f"(known: {', '.join(c for c in CATEGORIES if c != VOID)})")
    key = normalize_name(name)
    ours = _OURS[normalize_name(category)]
    if names.get(key, ours) != ours:
        raise CategoryMapError(f"{where}: '{name}' is mapped twice ('{names[key]}' and '{ours}')")
    names[key] = ours


def _parse_yaml(text: str, source: str) -> CategoryNameMap:
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise CategoryMapError(f"{source}: not valid YAML: {str(err).splitlines()[0]}") from None
    if not isinstance(doc, dict) or not doc:
        raise CategoryMapError(f"{source}: top level must be a non-empty mapping 'dataset name: objnav category'")
    names: dict[str, str] = {}
    for name, category in doc.items():
        _entry(names, name, category, f"{source}: entry '{name}'")
    return CategoryNameMap(names, source)


def _parse_csv(text: str, source: str) -> CategoryNameMap:
    rows = [r for r in csv.reader(io.StringIO(text)) if r and any(c.strip() for c in r)]
    if rows and tuple(c.strip().lower() for c in rows[0]) == CSV_HEADER:
        rows = rows[1:]
    if not rows:
        raise CategoryMapError(f"{source}: no rows 'name,category'")
    names: dict[str, str] = {}
    for i, row in enumerate(rows, start=1):
        if len(row) != 2:
            raise CategoryMapError(f"{source}: row {i}: expected 2 columns 'name,category', got {len(row)}")
        _entry(names, row[0].strip(), row[1].strip(), f"{source}: row {i}")
    return CategoryNameMap(names, source)


def episode_category(name: str) -> str | None:
    """The objnav goal category of a Habitat episode file's ``object_category`` (None if not ours)."""
    from objnav.sim.categories import GOAL_CATEGORIES

    ours = HABITAT_GOAL_NAMES.get(name, name)
    return ours if ours in GOAL_CATEGORIES else None
