"""One place that loads a scene file of any supported format, with the dataset's settings.

Everything that opens a scene (the env's house cache, evaluation, ``scenes show``,
``episodes make``) goes through :func:`load_any_scene` with a :class:`SceneSettings`:

- an HM3D-Semantics scene (a glb with ``<name>.semantic.glb`` and ``<name>.semantic.txt``
  beside it) is read by :mod:`objnav.sim.hm3d`, with the ``hm3d`` category map by default;
- any other ``.glb`` by :func:`objnav.sim.gltf_io.load_scene` (labels in node or mesh
  extras, objnav's sidecar when present).

The frame comes from ``up_axis`` when set, else from the dataset (see
:mod:`objnav.sim.scene_frame`). :func:`find_scenes` lists a folder's scenes, one entry per
scene (an HM3D scene's render and semantic glbs are one scene).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from objnav.sim.category_map import CategoryNameMap, load_category_map
from objnav.sim.hm3d import BASIS_GLB, SEMANTIC_GLB, hm3d_files, load_hm3d_scene, scene_stem
from objnav.sim.scene import Scene
from objnav.sim.scene_frame import AUTO

GLB_SUFFIX = ".glb"


@dataclass(frozen=True)
class SceneSettings:
    """How a dataset's files are read: its up axis and its category names (picklable)."""

    up_axis: str = AUTO  # "auto", "y" or "z"
    category_map: str = ""  # "" (the format's default), a shipped map's name, or a file

    def names(self, default: str = "") -> CategoryNameMap:
        return _cached_map(self.category_map or default)

    def as_dict(self) -> dict[str, str]:
        return {"up_axis": self.up_axis, "category_map": self.category_map}


@lru_cache(maxsize=8)
def _cached_map(spec: str) -> CategoryNameMap:
    return load_category_map(spec or None)


DEFAULT_SETTINGS = SceneSettings()


def load_any_scene(path: Path, settings: SceneSettings = DEFAULT_SETTINGS, scenes_dir: Path | None = None) -> Scene:
    """Read ``path`` with the reader its format needs (see the module docstring)."""
    from objnav.sim.gltf_io import load_scene

    path = Path(path)
    up = None if settings.up_axis == AUTO else settings.up_axis
    if hm3d_files(path) is not None:
        return load_hm3d_scene(path, up, settings.names("hm3d"), scenes_dir)
    return load_scene(path, up, settings.names(), scenes_dir)


def find_scenes(scenes_dir: Path) -> list[str]:
    """Scene ids (POSIX paths relative to ``scenes_dir``, sorted) of every scene under it."""
    root = Path(scenes_dir)
    chosen: dict[tuple[Path, str], Path] = {}
    for path in sorted(root.rglob(f"*{GLB_SUFFIX}")):
        if not path.is_file():
            continue
        if hm3d_files(path) is None:
            chosen[(path.parent, path.name)] = path
            continue
        key = (path.parent, scene_stem(path))
        # One entry per HM3D scene, named like Habitat's episodes name it (the render glb).
        old = chosen.get(key)
        if old is None or _rank(path) < _rank(old):
            chosen[key] = path
    return sorted(p.relative_to(root).as_posix() for p in chosen.values())


def _rank(path: Path) -> int:
    """Which of an HM3D scene's glbs names it: the Basis render mesh, the plain one, the semantic one."""
    return 0 if path.name.endswith(BASIS_GLB) else 2 if path.name.endswith(SEMANTIC_GLB) else 1
