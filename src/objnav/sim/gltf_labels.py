"""Category and instance labels of a glTF file's mesh nodes, the way scans and tools write them.

A node's labels are the union of its mesh's ``extras`` and its own (the node wins). The
category is under ``category`` (objnav's key), ``class`` or ``label``; the instance id
under ``instance_id`` or ``object_id``. A mesh node without a category takes the labels
of its nearest ancestor that has one, so a labelled group of part meshes is one object.

Ids: a positive integer is kept (nodes sharing it must share a category); 0, which
labelled scans use for structure, and a missing id get a fresh id above every kept one,
one per labelling node (all parts of a labelled group share it). Names go through a
:class:`~objnav.sim.category_map.CategoryNameMap`; names it does not know and meshes with
no label anywhere above them become ``other`` obstacles, reported in one warning.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from objnav.sim.categories import OTHER
from objnav.sim.category_map import CategoryNameMap
from objnav.sim.glb import Glb

CATEGORY_KEYS = ("category", "class", "label")
ID_KEYS = ("instance_id", "object_id")
UNLABELLED = None
MAX_LISTED = 20


class UnknownCategoryWarning(UserWarning):
    """A scene had labels objnav does not know; they were loaded as 'other' obstacles."""


@dataclass(frozen=True)
class NodeLabels:
    """What one mesh node is: the file's name, objnav's category, the file's id, who said so."""

    raw_category: str | None  # None: no label on the node or any ancestor
    category: str
    instance_id: int | None  # None: a fresh id is assigned
    source: int  # the node whose extras gave the labels (the node itself when unlabelled)


def _extras(glb: Glb, node: dict[str, Any]) -> dict[str, Any]:
    labels: dict[str, Any] = {}
    if "mesh" in node:
        mesh = glb.item("meshes", node["mesh"], "node")
        if isinstance(mesh.get("extras"), dict):
            labels.update(mesh["extras"])
    if isinstance(node.get("extras"), dict):
        labels.update(node["extras"])
    return labels


def _first(labels: dict[str, Any], keys: Sequence[str]) -> Any:
    return next((labels[k] for k in keys if labels.get(k) is not None), None)


def node_labels(glb: Glb, names: CategoryNameMap) -> Callable[[int], NodeLabels]:
    """A lookup node index -> :class:`NodeLabels` (with inheritance from ancestors)."""
    nodes = glb.doc.get("nodes", [])
    parent: dict[int, int] = {}
    for i, n in enumerate(nodes):
        if isinstance(n, dict):
            for c in n.get("children", []):
                if isinstance(c, int):
                    parent.setdefault(c, i)
    cache: dict[int, NodeLabels] = {}

    def own(i: int) -> NodeLabels | None:
        node = glb.item("nodes", i, "nodes")
        labels = _extras(glb, node)
        raw = _first(labels, CATEGORY_KEYS)
        if raw is None:
            return None
        where = f"node {i} ('{node.get('name', '')}')"
        if not isinstance(raw, str) or not raw.strip():
            raise glb.error(f"{where}: field 'category' must be a non-empty string, got {raw!r}")
        iid = _first(labels, ID_KEYS)
        if iid is not None:
            if isinstance(iid, bool) or not isinstance(iid, (int, float)) or iid != int(iid) or int(iid) < 0:
                raise glb.error(f"{where}: field 'instance_id' must be an integer >= 0, got {iid!r}")
            iid = int(iid) or None  # 0 (structure in labelled scans): a fresh id
        return NodeLabels(raw, names.category(raw), iid, i)

    def lookup(i: int) -> NodeLabels:
        if i not in cache:
            found, j, seen = own(i), i, {i}
            while found is None and j in parent and parent[j] not in seen:
                j = parent[j]
                seen.add(j)
                found = own(j)
            cache[i] = found or NodeLabels(UNLABELLED, OTHER, None, i)
        return cache[i]

    return lookup


def assign_ids(glb: Glb, parts: Sequence[tuple[int, str, NodeLabels]]) -> dict[int, tuple[int, str]]:
    """node -> (instance id, category) for (node, name, labels) parts; see the module docstring."""
    category_of: dict[int, str] = {}
    node_of: dict[int, tuple[int, str]] = {}
    for node, name, lab in parts:
        if lab.instance_id is None:
            continue
        known = category_of.setdefault(lab.instance_id, lab.category)
        node_of.setdefault(lab.instance_id, (node, name))
        if known != lab.category:
            first = node_of[lab.instance_id]
            raise glb.error(f"instance_id {lab.instance_id} is '{known}' in node {first[0]} ('{first[1]}') "
                            f"but '{lab.category}' in node {node} ('{name}')")
    next_id = max(category_of, default=0) + 1
    fresh: dict[int, int] = {}
    out: dict[int, tuple[int, str]] = {}
    for node, _, lab in parts:
        if lab.instance_id is not None:
            out[node] = (lab.instance_id, lab.category)
            continue
        if lab.source not in fresh:
            fresh[lab.source] = next_id
            next_id += 1
        out[node] = (fresh[lab.source], lab.category)
    return out


def warn_unknown(path: Path, labels: Sequence[NodeLabels]) -> None:
    """One warning for the file's labels that became 'other' (unknown names, unlabelled meshes)."""
    unknown = sorted({lab.raw_category for lab in labels
                      if lab.raw_category is not None and lab.category == OTHER
                      and lab.raw_category.strip().lower() != OTHER})
    unlabelled = len({lab.source for lab in labels if lab.raw_category is None})
    if not unknown and not unlabelled:
        return
    parts = []
    if unknown:
        listed = ", ".join(repr(u) for u in unknown[:MAX_LISTED])
        more = f" and {len(unknown) - MAX_LISTED} more" if len(unknown) > MAX_LISTED else ""
        parts.append(f"{len(unknown)} unknown categories ({listed}{more})")
    if unlabelled:
        parts.append(f"{unlabelled} unlabelled meshes")
    warnings.warn(f"{path}: {' and '.join(parts)} loaded as '{OTHER}' obstacles "
                  "(a category map, --category-map, says what they are)", UnknownCategoryWarning, stacklevel=3)
