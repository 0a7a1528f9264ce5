"""The JSON sidecar next to a scene's .glb: layout, metadata and the instance table.

The glb is the truth for geometry and labels; the sidecar adds what a mesh cannot say
(rooms, doors, which room an object stands in, generator metadata). Reading checks every
field (errors name the file and the field) and that the sidecar agrees with the glb: the
same instances with the same categories, the same objects with the same bounds.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from objnav.sim.categories import STRUCTURE_CATEGORIES
from objnav.sim.glb import SceneFileError
from objnav.sim.scene import Door, Room, Scene, SceneObject, objects_from_faces

SIDECAR_FORMAT = "objnav.scene"
SIDECAR_VERSION = 1
BOUNDS_TOLERANCE_M = 1e-4


def _jsonable(value: Any) -> Any:
    """Numpy scalars and arrays in metadata become plain JSON values (arrays -> lists)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON-serialisable")


def sidecar_dict(scene: Scene, glb_name: str, table: dict[int, tuple[str, str]]) -> dict[str, Any]:
    """The sidecar of ``scene``; ``table`` maps instance id -> (category, node name)."""
    return {
        "format": SIDECAR_FORMAT,
        "version": SIDECAR_VERSION,
        "glb": glb_name,
        "name": scene.name,
        "floor_height": float(scene.floor_height),
        "rooms": [{"room_id": int(r.room_id), "room_type": r.room_type,
                   "polygon": [[float(x), float(y)] for x, y in r.polygon]} for r in scene.rooms],
        "doors": [{"center": [float(d.center[0]), float(d.center[1])], "width": float(d.width), "axis": d.axis,
                   "rooms": [int(d.rooms[0]), int(d.rooms[1])]} for d in scene.doors],
        "objects": [{"instance_id": int(o.instance_id), "category": o.category,
                     "bounds_min": [float(v) for v in o.bounds_min], "bounds_max": [float(v) for v in o.bounds_max],
                     "room_id": None if o.room_id is None else int(o.room_id)} for o in scene.objects],
        "instances": {str(iid): {"category": cat, "node": node} for iid, (cat, node) in table.items()},
        "metadata": json.loads(json.dumps(scene.metadata, default=_jsonable, allow_nan=False)),
    }


@dataclass
class Layout:
    name: str
    floor_height: float
    rooms: list[Room]
    doors: list[Door]
    objects: list[SceneObject]
    metadata: dict[str, Any]


class _Reader:
    """Typed field access that reports the sidecar's path and the field's JSON path."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def error(self, what: str) -> SceneFileError:
        return SceneFileError(f"{self.path}: {what}")

    def get(self, d: Any, key: str, kind: type | tuple[type, ...], where: str, optional: bool = False) -> Any:
        if not isinstance(d, dict):
            raise self.error(f"'{where}' must be a JSON object")
        if key not in d:
            if optional:
                return None
            raise self.error(f"field '{where}.{key}' is missing")
        value = d[key]
        bad_bool = isinstance(value, bool) and bool not in (kind if isinstance(kind, tuple) else (kind,))
        if (optional and value is None) or (isinstance(value, kind) and not bad_bool):
            return value
        names = "/".join(k.__name__ for k in (kind if isinstance(kind, tuple) else (kind,)))
        raise self.error(f"field '{where}.{key}' must be {names}, got {value!r}")

    def point(self, value: Any, n: int, where: str) -> tuple[float, ...]:
        ok = isinstance(value, list) and len(value) == n
        if not ok or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise self.error(f"field '{where}' must be a list of {n} numbers, got {value!r}")
        return tuple(float(v) for v in value)

    def items(self, d: Any, key: str) -> list[Any]:
        value = self.get(d, key, list, "sidecar")
        return value


def read_sidecar(
    path: Path,
    glb_path: Path,
    vertices: np.ndarray,
    faces: np.ndarray,
    face_instance: np.ndarray,
    instance_category: dict[int, str],
) -> Layout:
    """Parse and check ``path`` against the glb's labelled triangles."""
    r = _Reader(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise r.error(f"sidecar is not valid JSON: {e}") from None
    if not isinstance(doc, dict):
        raise r.error("sidecar must be a JSON object")
    if r.get(doc, "format", str, "sidecar") != SIDECAR_FORMAT:
        raise r.error(f"field 'sidecar.format' must be '{SIDECAR_FORMAT}', got {doc['format']!r}")
    if r.get(doc, "version", int, "sidecar") != SIDECAR_VERSION:
        raise r.error(f"sidecar version {doc['version']} is not supported (this reader knows {SIDECAR_VERSION})")
    name = r.get(doc, "name", str, "sidecar")
    floor_height = float(r.get(doc, "floor_height", (int, float), "sidecar"))
    metadata = r.get(doc, "metadata", dict, "sidecar")

    rooms = []
    for i, room in enumerate(r.items(doc, "rooms")):
        w = f"rooms[{i}]"
        poly = r.get(room, "polygon", list, w)
        rooms.append(Room(room_id=r.get(room, "room_id", int, w), room_type=r.get(room, "room_type", str, w),
                          polygon=[r.point(p, 2, f"{w}.polygon[{k}]") for k, p in enumerate(poly)]))
    doors = []
    for i, door in enumerate(r.items(doc, "doors")):
        w = f"doors[{i}]"
        axis = r.get(door, "axis", str, w)
        if axis not in ("x", "y"):
            raise r.error(f"field '{w}.axis' must be 'x' or 'y', got {axis!r}")
        joined = r.get(door, "rooms", list, w)
        if len(joined) != 2 or not all(isinstance(v, int) and not isinstance(v, bool) for v in joined):
            raise r.error(f"field '{w}.rooms' must be two room ids, got {joined!r}")
        doors.append(Door(center=r.point(door.get("center"), 2, f"{w}.center"),
                          width=float(r.get(door, "width", (int, float), w)), axis=axis, rooms=(joined[0], joined[1])))

    table = r.get(doc, "instances", dict, "sidecar")
    for key, entry in table.items():
        if not key.isdigit():
            raise r.error(f"field 'sidecar.instances' has a key {key!r} that is not an instance id")
        category = r.get(entry, "category", str, f"instances.{key}")
        iid = int(key)
        if iid not in instance_category:
            node = entry.get("node", "?") if isinstance(entry, dict) else "?"
            raise r.error(f"disagrees with {glb_path.name}: instance {iid} ('{node}') is missing from the glb")
        if instance_category[iid] != category:
            raise r.error(
                f"disagrees with {glb_path.name}: instance {iid} is '{instance_category[iid]}' in the glb "
                f"but '{category}' in the sidecar"
            )
    for iid in instance_category:
        if str(iid) not in table:
            raise r.error(f"disagrees with {glb_path.name}: glb instance {iid} ('{instance_category[iid]}') is not listed")

    listed: dict[int, SceneObject] = {}
    for i, obj in enumerate(r.items(doc, "objects")):
        w = f"objects[{i}]"
        iid = r.get(obj, "instance_id", int, w)
        listed[iid] = SceneObject(
            instance_id=iid, category=r.get(obj, "category", str, w),
            bounds_min=r.point(obj.get("bounds_min"), 3, f"{w}.bounds_min"),
            bounds_max=r.point(obj.get("bounds_max"), 3, f"{w}.bounds_max"),
            room_id=r.get(obj, "room_id", int, w, optional=True),
        )
    objects = objects_from_faces(vertices, faces, face_instance, instance_category,
                                 {iid: o.room_id for iid, o in listed.items()})
    derived = {o.instance_id: o for o in objects}
    for iid, obj in listed.items():
        if iid not in derived:
            what = "a structural part" if instance_category.get(iid) in STRUCTURE_CATEGORIES else "missing from the glb"
            raise r.error(f"disagrees with {glb_path.name}: object instance {iid} ('{obj.category}') is {what}")
        mine = derived[iid]
        if mine.category != obj.category:
            raise r.error(f"disagrees with {glb_path.name}: object {iid} is '{mine.category}' in the glb, '{obj.category}' here")
        err = np.abs(np.r_[mine.bounds_min, mine.bounds_max] - np.r_[obj.bounds_min, obj.bounds_max]).max()
        if err > BOUNDS_TOLERANCE_M:
            raise r.error(f"disagrees with {glb_path.name}: object {iid} bounds differ from its triangles by {err:.4g} m")
    for iid, obj in derived.items():
        if iid not in listed:
            raise r.error(f"disagrees with {glb_path.name}: glb object instance {iid} ('{obj.category}') is not in 'objects'")
    return Layout(name=name, floor_height=floor_height, rooms=rooms, doors=doors, objects=objects, metadata=metadata)
