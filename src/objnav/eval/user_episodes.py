"""Evaluation on a user's scenes folder and Habitat episode file, never writing into either.

:func:`prepare` reads the episodes (one file, or a split file with ``content/``), checks
each against its scene (:func:`objnav.task.habitat_episodes.check_episodes`: scene found,
goal category reachable, start navigable, missing ``info`` filled in) and writes the
checked plan to the run's own output folder (:data:`CHECKED_EPISODES`), which spawned
workers read. Scenes are only read: navigable grids are rebuilt in memory, so the user's
folders stay byte-identical.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from objnav.eval.plan import EvalError
from objnav.sim.scene_source import SceneSettings
from objnav.task.episodes import Episode, load_episodes, save_episodes
from objnav.task.habitat_episodes import SUCCESS_REGIONS, check_episodes, region_kind, scene_houses

CHECKED_EPISODES = "episodes.checked.json.gz"


@dataclass(frozen=True)
class UserEpisodes:
    """Where a worker finds a user run's scenes and checked episodes (a small picklable value)."""

    scenes_dir: Path
    episodes_file: Path  # the checked plan under the run's output folder
    settings: SceneSettings
    success_region: str


def identity(episodes: Path | str | Sequence[Episode], scenes_dir: Path, settings: SceneSettings,
             success_region: str) -> dict[str, Any]:
    """What a user run's ``run.json`` records about its inputs (a resumed run must match)."""
    source = str(Path(episodes).resolve()) if isinstance(episodes, (str, Path)) else "list"
    return {"scenes_dir": str(scenes_dir.resolve()), "episodes": source, "success_region": success_region,
            **settings.as_dict()}


def split_name(episodes: Path | str | Sequence[Episode]) -> str:
    """The name summaries give the episodes: the file's stem (``val`` for ``val/val.json.gz``)."""
    if not isinstance(episodes, (str, Path)):
        return "episode list"
    name = Path(episodes).resolve().name
    for suffix in (".json.gz", ".json"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return name


def check_inputs(episodes: Any, scenes: Path | str | None, success_region: str) -> Path:
    if scenes is None:
        raise EvalError("episodes given without a scenes folder (--scenes: the folder their scene_id are relative to)")
    scenes_dir = Path(scenes)
    if not scenes_dir.is_dir():
        raise EvalError(f"{scenes_dir}: scenes folder not found")
    if success_region not in SUCCESS_REGIONS:
        raise EvalError(f"success_region must be one of {', '.join(SUCCESS_REGIONS)}, got '{success_region}'")
    return scenes_dir


def prepare(episodes: Path | str | Sequence[Episode], scenes_dir: Path, settings: SceneSettings,
            success_region: str, cfg: Any, out: Path) -> tuple[list[Episode], UserEpisodes]:
    """The checked episodes and the worker's view of them (written under ``out``).

    ``cfg`` has the ``sim`` and ``embodiment`` sections (an evaluation's or a run's config).
    """
    sources: dict[tuple[str, str], Path] = {}
    loaded = load_episodes(episodes, sources=sources) if isinstance(episodes, (str, Path)) else list(episodes)
    source = sources if isinstance(episodes, (str, Path)) else "episode list"
    if not loaded:
        raise EvalError(f"{episodes if isinstance(episodes, (str, Path)) else 'episode list'}: no episodes")
    houses = scene_houses(scenes_dir, settings, cfg.sim, cfg.embodiment)
    checked = check_episodes(loaded, source, houses, success_region)
    path = out / CHECKED_EPISODES
    save_episodes(path, checked)
    return checked, UserEpisodes(scenes_dir, path, settings, success_region)


def region_counts(plan: Sequence[Episode], success_region: str) -> dict[str, int]:
    """How many planned episodes score success at view points and how many at instances."""
    counts = Counter(region_kind(ep, success_region) for ep in plan)
    return {k: counts[k] for k in sorted(counts)}
