"""ObjectNav episodes and their files, in Habitat's ObjectNav v1 JSON(.gz) layout.

A file holds ``episodes``, ``goals_by_category`` (keyed ``"<scene file>_<category>"``, e.g.
``"house_10000.glb_chair"``) and the maps ``category_to_task_category_id`` and
``category_to_scene_annotation_category_id`` that habitat-lab's ``ObjectNavDatasetV1``
requires. A split is ``<split>.json.gz`` (the category maps, no episodes) plus one
``content/<scene>.json.gz`` per scene, as Habitat lays out Gibson and MP3D.

Frames: Habitat files are Y up with the agent facing -Z at the identity rotation;
quaternions are [x, y, z, w]. Our world is Z up with headings CCW from +x. The conversion
happens at this file boundary only (helpers in :mod:`objnav.task.episode_types`): ours
(x, y, z) <-> Habitat (X, Y, Z) = (x, z, -y), and a rotation by phi about +Y is our
heading theta = phi + pi/2.

Other datasets' files read as well (HM3D ObjectNav v2, MP3D): their goal names (``sofa``,
``plant``, ``tv_monitor``) map to ours (:data:`objnav.sim.category_map.HABITAT_GOAL_NAMES`),
episodes of a category the file declares but objnav has no goal for (MP3D's ``table``) are
skipped with one warning, and ``info`` is optional: a missing distance reads NaN and is
computed from the scene by :func:`objnav.task.habitat_episodes.check_episodes`.

Episode sampling lives in :mod:`objnav.task.sampling` (re-exported here).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from objnav.errors import UserError
from objnav.sim.categories import GOAL_CATEGORIES, goal_index, goal_semantic_id
from objnav.sim.category_map import episode_category
from objnav.task.episode_types import (  # re-exported: the public names live here too
    Episode,
    GoalObject,
    ViewPoint,
    round_float,
    episodes_by_scene,
    from_habitat_position,
    goals_key,
    heading_to_quaternion,
    quaternion_to_heading,
    to_habitat_position,
    wrap_angle,
)
from objnav.fileio import read_json, write_json

__all__ = [
    "CONTENT_DIR", "EPISODE_SUFFIX", "Episode", "EpisodeFileError", "GoalObject", "ViewPoint",
    "category_maps", "episodes_by_scene", "episodes_json", "from_habitat_position", "goals_key",
    "heading_to_quaternion", "load_episodes", "quaternion_to_heading", "sample_episodes",
    "save_episodes", "save_split", "to_habitat_position", "wrap_angle",
]

if TYPE_CHECKING:
    from objnav.sim.navgrid import NavGrid

CONTENT_DIR = "content"
EPISODE_SUFFIX = ".json.gz"


class EpisodeFileError(UserError, ValueError):
    """An episode file that is not valid; the message names the file, episode and field."""


class SkippedEpisodesWarning(UserWarning):
    """Episodes of categories that the file declares but objnav has no goal for were left out."""


# --- writing ----------------------------------------------------------------------------


def category_maps() -> dict[str, dict[str, int]]:
    """The two top-level maps habitat-lab's reader requires (task id, semantic id)."""
    return {
        "category_to_task_category_id": {c: i for i, c in enumerate(GOAL_CATEGORIES)},
        "category_to_scene_annotation_category_id": {
            c: goal_semantic_id(i) for i, c in enumerate(GOAL_CATEGORIES)
        },
    }


def _goal_json(goal: GoalObject) -> dict[str, Any]:
    return {
        "object_id": goal.object_id,
        "object_name": goal.object_name,
        "object_category": goal.object_category,
        "position": to_habitat_position(goal.position),
        "room_id": goal.room_id,
        "room_name": goal.room_name,
        "view_points": [
            {
                "agent_state": {
                    "position": to_habitat_position(v.position),
                    "rotation": heading_to_quaternion(v.heading),
                },
                "iou": round_float(v.iou),
            }
            for v in goal.view_points
        ],
    }


def _episode_json(ep: Episode) -> dict[str, Any]:
    return {
        "episode_id": ep.episode_id,
        "scene_id": ep.scene_id,
        "start_position": to_habitat_position(ep.start_position),
        "start_rotation": heading_to_quaternion(ep.start_heading),
        "info": {
            "geodesic_distance": _optional(ep.geodesic_distance),
            "euclidean_distance": _optional(ep.euclidean_distance),
            "closest_goal_object_id": ep.closest_goal_object_id,
        },
        "goals": [],
        "start_room": None,
        "shortest_paths": None,
        "object_category": ep.object_category,
    }


def _optional(value: float) -> float | None:
    """A distance for the file; null when it was not known (NaN)."""
    return round_float(value) if math.isfinite(value) else None


def episodes_json(episodes: Sequence[Episode]) -> dict[str, Any]:
    """The Habitat document for ``episodes`` (in their order; goal keys sorted)."""
    goals: dict[str, list[dict[str, Any]]] = {}
    for ep in episodes:
        if ep.goals_key not in goals:
            if not ep.goals:
                raise ValueError(f"episode '{ep.episode_id}' has no goals to write")
            goals[ep.goals_key] = [_goal_json(g) for g in ep.goals]
    return {
        "episodes": [_episode_json(ep) for ep in episodes],
        "goals_by_category": {k: goals[k] for k in sorted(goals)},
        **category_maps(),
    }


def save_episodes(path: Path | str, episodes: Sequence[Episode]) -> None:
    """Write one episode file (gzipped when the name ends in .gz), atomically, deterministically."""
    write_json(path, episodes_json(episodes))


def save_split(episodes_dir: Path | str, split: str, episodes: Sequence[Episode]) -> list[Path]:
    """Write a split the way Habitat does: ``<split>.json.gz`` + ``content/<scene>.json.gz``."""
    episodes_dir = Path(episodes_dir)
    by_scene: dict[str, list[Episode]] = {}
    for ep in episodes:
        by_scene.setdefault(ep.scene_id, []).append(ep)
    written = []
    for scene_id in sorted(by_scene):
        path = episodes_dir / CONTENT_DIR / f"{PurePosixPath(scene_id).stem}{EPISODE_SUFFIX}"
        save_episodes(path, by_scene[scene_id])
        written.append(path)
    main = episodes_dir / f"{split}{EPISODE_SUFFIX}"
    write_json(main, {"episodes": [], "goals_by_category": {}, **category_maps()})
    return [main, *written]


# --- reading ----------------------------------------------------------------------------


def load_episodes(
    path: Path | str, navgrids: Mapping[str, "NavGrid"] | None = None,
    sources: dict[tuple[str, str], Path] | None = None,
) -> list[Episode]:
    """Read and validate an episode file; a split file with a ``content/`` folder reads it all.

    ``navgrids`` maps scene_id -> NavGrid; a start off the navigable area of a listed scene is
    an error. Every error names the file, the episode and the field. ``sources``, when
    given, is filled with (scene_id, episode_id) -> the file that holds the episode.
    """
    path = split_file_in(Path(path))
    doc = _read_doc(path)
    files = [(path, doc)]
    content = path.parent / CONTENT_DIR
    if not doc["episodes"] and content.is_dir():
        files += [(sub, _read_doc(sub)) for sub in sorted(content.glob(f"*{EPISODE_SUFFIX}"))]
    episodes: list[Episode] = []
    for file, file_doc in files:
        parsed = _parse_doc(file, file_doc, navgrids)
        episodes.extend(parsed)
        if sources is not None:
            sources.update(((ep.scene_id, ep.episode_id), file) for ep in parsed)
    seen: set[tuple[str, str]] = set()
    for ep in episodes:
        if (ep.scene_id, ep.episode_id) in seen:
            raise EpisodeFileError(f"{path}: episode '{ep.episode_id}' of '{ep.scene_id}' appears twice")
        seen.add((ep.scene_id, ep.episode_id))
    return episodes


def split_file_in(path: Path) -> Path:
    """``path`` itself, or for a folder its one episode file (``val/`` -> ``val/val.json.gz``)."""
    if not path.is_dir():
        return path
    found = sorted(p for p in path.iterdir() if p.is_file() and p.name.endswith((EPISODE_SUFFIX, ".json")))
    if len(found) != 1:
        raise EpisodeFileError(f"{path}: a folder given as episodes must hold exactly one .json(.gz) split file "
                               f"beside content/, found {len(found)}")
    return found[0]


def _read_doc(path: Path) -> dict[str, Any]:
    try:
        doc = read_json(path)
    except FileNotFoundError:
        raise EpisodeFileError(f"{path}: episode file not found") from None
    except (OSError, ValueError, EOFError) as err:
        raise EpisodeFileError(f"{path}: not a readable JSON episode file: {err}") from err
    if not isinstance(doc, dict):
        raise EpisodeFileError(f"{path}: top level must be an object")
    for key in ("episodes", "category_to_task_category_id", "category_to_scene_annotation_category_id"):
        if key not in doc:
            raise EpisodeFileError(f"{path}: missing top-level key '{key}' (not a Habitat ObjectNav file)")
    if not isinstance(doc["episodes"], list):
        raise EpisodeFileError(f"{path}: 'episodes' must be a list")
    return doc


def _parse_doc(path: Path, doc: dict[str, Any], navgrids: Mapping[str, "NavGrid"] | None) -> list[Episode]:
    task_ids = doc["category_to_task_category_id"]
    if not isinstance(task_ids, dict):
        raise EpisodeFileError(f"{path}: 'category_to_task_category_id' must be an object")
    ours = set(task_ids) <= set(GOAL_CATEGORIES)  # another dataset's ids are its own business
    for cat, tid in task_ids.items():
        if ours and tid != goal_index(cat):
            raise EpisodeFileError(
                f"{path}: category_to_task_category_id['{cat}'] = {tid}, expected {goal_index(cat)}"
            )
    if not doc["episodes"]:
        return []
    raw_goals = doc.get("goals_by_category")
    if not isinstance(raw_goals, dict):
        raise EpisodeFileError(f"{path}: missing top-level key 'goals_by_category' (an object)")
    goal_cache: dict[str, tuple[GoalObject, ...]] = {}
    out = []
    skipped: dict[str, int] = {}
    for i, raw in enumerate(doc["episodes"]):
        parsed = _parse_episode(path, i, raw, task_ids)
        if isinstance(parsed, str):
            skipped[parsed] = skipped.get(parsed, 0) + 1
            continue
        ep, file_category = parsed
        key = goals_key(ep.scene_id, file_category)
        if key not in goal_cache:
            goal_cache[key] = _parse_goals(path, ep, key, file_category, raw_goals)
        ep = Episode(**{**_fields(ep), "goals": goal_cache[key]})
        grid = None if navgrids is None else navgrids.get(ep.scene_id)
        if grid is not None and not grid.is_navigable(np.asarray(ep.start_position[:2])):
            raise EpisodeFileError(
                f"{path}: episode '{ep.episode_id}': field 'start_position' "
                f"{list(ep.start_position)} is off the navigable area of '{ep.scene_id}'"
            )
        out.append(ep)
    if skipped:
        listed = ", ".join(f"{n} {c}" for c, n in sorted(skipped.items()))
        warnings.warn(f"{path}: {sum(skipped.values())} episodes skipped, their categories are not objnav goals "
                      f"({listed}; goals: {', '.join(GOAL_CATEGORIES)})", SkippedEpisodesWarning, stacklevel=3)
    return out


def _fields(ep: Episode) -> dict[str, Any]:
    return {f: getattr(ep, f) for f in Episode.__dataclass_fields__}


def _parse_episode(path: Path, i: int, raw: Any, task_ids: dict[str, Any]) -> tuple[Episode, str] | str:
    """The episode and its file's category name, or just that name when objnav has no such goal."""
    if not isinstance(raw, dict):
        raise EpisodeFileError(f"{path}: episode #{i}: must be an object")
    eid = raw.get("episode_id", f"#{i}")
    where = f"{path}: episode '{eid}'"
    for key in ("episode_id", "scene_id", "start_position", "start_rotation", "object_category"):
        if key not in raw:
            raise EpisodeFileError(f"{where}: missing key '{key}'")
    if not isinstance(eid, (str, int)) or isinstance(eid, bool):
        raise EpisodeFileError(f"{where}: field 'episode_id' must be a string")
    scene_id = _string(raw["scene_id"], where, "scene_id")
    file_cat = _string(raw["object_category"], where, "object_category")
    if file_cat not in task_ids:
        raise EpisodeFileError(f"{where}: field 'object_category': '{file_cat}' missing from "
                               "category_to_task_category_id")
    cat = episode_category(file_cat)
    if cat is None:
        if set(task_ids) <= set(GOAL_CATEGORIES):
            raise EpisodeFileError(f"{where}: field 'object_category': unknown category '{file_cat}' "
                                   f"(goals: {', '.join(GOAL_CATEGORIES)})")
        return file_cat
    pos = from_habitat_position(_vector(raw["start_position"], 3, where, "start_position"))
    rot = _vector(raw["start_rotation"], 4, where, "start_rotation")
    try:
        heading = quaternion_to_heading(rot)
    except ValueError as err:
        raise EpisodeFileError(f"{where}: field 'start_rotation': {err}") from None
    info = raw.get("info") or {}
    if not isinstance(info, dict):
        raise EpisodeFileError(f"{where}: field 'info' must be an object")
    dists = {}
    for key in ("geodesic_distance", "euclidean_distance"):
        if info.get(key) is None:  # optional in Habitat's format: computed from the scene
            dists[key] = math.nan
            continue
        dists[key] = _number(info[key], where, f"info.{key}")
        if dists[key] < 0:
            raise EpisodeFileError(f"{where}: field 'info.{key}' must be >= 0, got {dists[key]}")
    closest = info.get("closest_goal_object_id")
    if closest is not None and (isinstance(closest, bool) or not isinstance(closest, int)):
        raise EpisodeFileError(f"{where}: field 'info.closest_goal_object_id' must be an integer or null")
    return Episode(str(eid), scene_id, pos, heading, cat, dists["geodesic_distance"],
                   dists["euclidean_distance"], closest), file_cat


def _parse_goals(path: Path, ep: Episode, key: str, file_cat: str,
                 raw_goals: dict[str, Any]) -> tuple[GoalObject, ...]:
    where = f"{path}: goals_by_category['{key}']"
    if key not in raw_goals:
        raise EpisodeFileError(f"{path}: episode '{ep.episode_id}': no goals_by_category entry '{key}'")
    items = raw_goals[key]
    if not isinstance(items, list) or not items:
        raise EpisodeFileError(f"{where}: must be a non-empty list")
    goals = []
    for j, g in enumerate(items):
        gw = f"{where}[{j}]"
        if not isinstance(g, dict):
            raise EpisodeFileError(f"{gw}: must be an object")
        for k in ("object_id", "object_category", "position"):
            if k not in g:
                raise EpisodeFileError(f"{gw}: missing key '{k}'")
        oid = g["object_id"]
        if isinstance(oid, bool) or not isinstance(oid, int):
            raise EpisodeFileError(f"{gw}: field 'object_id' must be an integer")
        if g["object_category"] != file_cat:
            raise EpisodeFileError(
                f"{gw}: field 'object_category' is '{g['object_category']}', key says '{file_cat}'"
            )
        views = []
        for v_i, v in enumerate(g.get("view_points") or []):
            vw = f"{gw}.view_points[{v_i}]"
            state = v.get("agent_state") if isinstance(v, dict) else None
            if not isinstance(state, dict) or "position" not in state or "rotation" not in state:
                raise EpisodeFileError(f"{vw}: needs agent_state with position and rotation")
            try:
                heading = quaternion_to_heading(_vector(state["rotation"], 4, vw, "agent_state.rotation"))
            except ValueError as err:
                raise EpisodeFileError(f"{vw}: field 'agent_state.rotation': {err}") from None
            pos = from_habitat_position(_vector(state["position"], 3, vw, "agent_state.position"))
            views.append(ViewPoint(pos, heading, _number(v.get("iou", 0.0), vw, "iou")))
        goals.append(
            GoalObject(
                object_id=oid,
                object_name=str(g.get("object_name", f"{ep.object_category}_{oid}")),
                object_category=ep.object_category,
                position=from_habitat_position(_vector(g["position"], 3, gw, "position")),
                view_points=tuple(views),
                room_id=None if g.get("room_id") is None else str(g["room_id"]),
                room_name=None if g.get("room_name") is None else str(g["room_name"]),
            )
        )
    return tuple(goals)


def _string(value: Any, where: str, name: str) -> str:
    if not isinstance(value, str) or not value:
        raise EpisodeFileError(f"{where}: field '{name}' must be a non-empty string, got {value!r}")
    return value


def _number(value: Any, where: str, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise EpisodeFileError(f"{where}: field '{name}' must be a finite number, got {value!r}")
    return float(value)


def _vector(value: Any, n: int, where: str, name: str) -> list[float]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise EpisodeFileError(f"{where}: field '{name}' must be a list of {n} numbers, got {value!r}")
    return [_number(v, where, name) for v in value]


def __getattr__(name: str) -> Any:
    """Lazy re-export of :func:`objnav.task.sampling.sample_episodes` (it needs the simulator)."""
    if name == "sample_episodes":
        from objnav.task.sampling import sample_episodes

        return sample_episodes
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
