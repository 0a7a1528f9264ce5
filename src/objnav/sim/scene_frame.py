"""Which way is up in a scene file: from a setting, a dataset config, or the file itself.

objnav's world is Z up (:mod:`objnav.sim.scene`). A file's frame is given by its *up* and
*front* vectors in the file's own coordinates, as habitat-sim's ``scene_dataset_config``
states them; the rotation to our world sends up to +Z and front to +Y (Habitat's front is
its -Z, our +Y, :mod:`objnav.task.episode_types`), right = front x up to +X.

- ``"y"``: glTF's convention (+Y up, front -Z): file (x, y, z) -> world (x, -z, y);
- ``"z"``: Z-up scans and HM3D (up +Z, front +Y, as HM3D's dataset config declares):
  file coordinates are world coordinates. Habitat maps such a file's (x, y, z) to its
  world (x, z, -y), which is exactly how episode positions convert to ours, so HM3D
  episodes land where the file puts the floor.

Where the frame comes from, first match wins (:func:`scene_frame`): an explicit setting
(``--up-axis``), a ``*.scene_dataset_config.json`` in the scene's folder or above it (its
stage ``default_attributes`` ``up``/``front``), the glb's own ``asset.extras.up_axis``, and
otherwise glTF's +Y.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

UP_AXES = ("y", "z")
AUTO = "auto"
DATASET_CONFIG_SUFFIX = ".scene_dataset_config.json"
ASSET_EXTRAS_KEY = "up_axis"
ORTHOGONAL_TOL = 1e-6
CONFIG_SEARCH_LEVELS = 3
_AXIS_VECTORS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "y": ((0.0, 1.0, 0.0), (0.0, 0.0, -1.0)),
    "z": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
}


class FrameError(ValueError):
    """An up/front setting that does not define a frame; the message names its source."""


@dataclass(frozen=True)
class SceneFrame:
    """Rotation from a file's coordinates to objnav's world, and where it was read."""

    rotation: np.ndarray  # (3, 3), world = rotation @ file
    source: str

    def apply(self, vertices: np.ndarray) -> np.ndarray:
        return np.asarray(vertices, dtype=np.float64) @ self.rotation.T


def frame_from_vectors(up: Sequence[float], front: Sequence[float], source: str) -> SceneFrame:
    """The frame whose file-space ``up`` becomes +Z and ``front`` +Y."""
    try:
        u = np.asarray(up, dtype=np.float64).reshape(3)
        f = np.asarray(front, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise FrameError(f"{source}: 'up' and 'front' must be 3 numbers each, got {up!r} and {front!r}") from None
    if not (np.isfinite(u).all() and np.isfinite(f).all()) or np.linalg.norm(u) == 0 or np.linalg.norm(f) == 0:
        raise FrameError(f"{source}: 'up' {list(u)} and 'front' {list(f)} must be finite, non-zero vectors")
    u, f = u / np.linalg.norm(u), f / np.linalg.norm(f)
    if abs(float(u @ f)) > ORTHOGONAL_TOL:
        raise FrameError(f"{source}: 'up' {list(u)} and 'front' {list(f)} are not orthogonal")
    right = np.cross(f, u)
    rotation = np.stack([right, f, u])
    rotation[np.abs(rotation) < ORTHOGONAL_TOL] = 0.0
    return SceneFrame(rotation, source)


def axis_frame(up_axis: str, source: str = "setting") -> SceneFrame:
    """The frame of ``"y"`` (glTF) or ``"z"`` (Z-up scans, HM3D)."""
    if up_axis not in UP_AXES:
        raise FrameError(f"{source}: up_axis must be one of {UP_AXES}, got {up_axis!r}")
    up, front = _AXIS_VECTORS[up_axis]
    return frame_from_vectors(up, front, f"{source} up_axis={up_axis}")


def find_dataset_config(scene_path: Path, stop: Path | None = None) -> Path | None:
    """The nearest ``*.scene_dataset_config.json`` in the scene's folder or above.

    The search stops at ``stop`` (the scenes folder) when given, else after
    :data:`CONFIG_SEARCH_LEVELS` folders (HM3D keeps its config two levels above a scene:
    ``<hm3d>/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb``). Several in one folder (HM3D
    ships ``hm3d_basis`` and ``hm3d_annotated_basis``): the first by name; their frames agree.
    """
    folder = Path(scene_path).resolve().parent
    stop = Path(stop).resolve() if stop is not None else None
    for _ in range(CONFIG_SEARCH_LEVELS if stop is None else len(folder.parts)):
        found = sorted(folder.glob(f"*{DATASET_CONFIG_SUFFIX}"))
        if found:
            return found[0]
        if folder == stop or folder.parent == folder or (stop is not None and stop not in folder.parents):
            return None
        folder = folder.parent
    return None


def dataset_config_frame(path: Path) -> SceneFrame | None:
    """The stage frame a ``scene_dataset_config.json`` declares, or None when it declares none."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise FrameError(f"{path}: not a readable JSON scene dataset config: {err}") from None
    attrs: Any = doc.get("stages", {}).get("default_attributes", {}) if isinstance(doc, dict) else {}
    if not isinstance(attrs, dict) or ("up" not in attrs and "front" not in attrs):
        return None
    if "up" not in attrs or "front" not in attrs:
        raise FrameError(f"{path}: stages.default_attributes gives only one of 'up' and 'front' (both are needed)")
    return frame_from_vectors(attrs["up"], attrs["front"], f"{path}: stages.default_attributes")


def asset_frame(doc: dict[str, Any], source: str) -> SceneFrame | None:
    """The frame a glb states in ``asset.extras.up_axis`` ("y" or "z"), if it states one."""
    extras = doc.get("asset", {}).get("extras") if isinstance(doc.get("asset"), dict) else None
    if not isinstance(extras, dict) or ASSET_EXTRAS_KEY not in extras:
        return None
    return axis_frame(str(extras[ASSET_EXTRAS_KEY]).lower(), f"{source}: asset.extras")


def scene_frame(scene_path: Path, doc: dict[str, Any], up_axis: str | SceneFrame | None,
                scenes_dir: Path | None = None, default: str = "y") -> SceneFrame:
    """The frame of one scene file (see the module docstring for the order).

    ``default`` is the format's own convention when nothing says otherwise: glTF's "y",
    or "z" for HM3D's glbs (habitat-sim takes a glb without a config as Z up).
    """
    if isinstance(up_axis, SceneFrame):
        return up_axis
    if up_axis is not None and up_axis != AUTO:
        return axis_frame(up_axis)
    config = find_dataset_config(scene_path, scenes_dir)
    if config is not None:
        frame = dataset_config_frame(config)
        if frame is not None:
            return frame
    return asset_frame(doc, str(scene_path)) or axis_frame(default, "format default")
