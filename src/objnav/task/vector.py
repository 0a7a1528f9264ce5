"""Several houses at once: a gymnasium vector env of :class:`ObjectNavEnv` s.

Houses are assigned to sub-envs so each sub-env renders few houses (one Embree scene per
house per process, built inside the worker): with at least as many houses as sub-envs,
house i goes to sub-env i mod n (sorted by scene_id); with fewer, each house is shared by
several sub-envs, which split its episodes in turn. ``asynchronous`` picks
``AsyncVectorEnv`` (one process per sub-env, one torch/BLAS thread each) or
``SyncVectorEnv`` (all in this process, for debugging and tiny tests).
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path
from typing import Sequence

import gymnasium

from objnav.embodiment import Embodiment
from objnav.sim.config import SimConfig
from objnav.task.config import TaskConfig
from objnav.task.episodes import Episode, episodes_by_scene, load_episodes
from objnav.task.robot_config import RobotConfig


def assign_houses(episodes: Sequence[Episode], num_envs: int) -> list[list[Episode]]:
    """Episode lists of the sub-envs, grouped by house (see the module docstring)."""
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    by_scene = episodes_by_scene(episodes)
    scenes = sorted(by_scene)
    if not scenes:
        raise ValueError("make_vector_env needs at least one episode")
    out: list[list[Episode]] = [[] for _ in range(num_envs)]
    if len(scenes) >= num_envs:
        for i, sid in enumerate(scenes):
            out[i % num_envs].extend(by_scene[sid])
        return out
    for sid_i, sid in enumerate(scenes):
        sharers = [j for j in range(num_envs) if j % len(scenes) == sid_i]
        for k, ep in enumerate(by_scene[sid]):
            out[sharers[k % len(sharers)]].append(ep)
    empty = [j for j, eps in enumerate(out) if not eps]
    if empty:
        raise ValueError(f"too few episodes ({len(episodes)}) for {num_envs} sub-envs")
    return out


def _make_sub_env(episodes: list[Episode], scenes_dir: Path, sim_cfg: SimConfig | None,
                  task_cfg: TaskConfig | None, body: Embodiment | None, robot_cfg: RobotConfig | None,
                  shuffle: bool) -> gymnasium.Env:
    torch = sys.modules.get("torch")
    if torch is not None:  # two cores: oversubscribed threads slow everyone down
        torch.set_num_threads(1)
    from objnav.task.env import ObjectNavEnv

    return ObjectNavEnv(episodes, scenes_dir, sim_cfg=sim_cfg, task_cfg=task_cfg, body=body, robot_cfg=robot_cfg,
                        shuffle=shuffle)


def make_vector_env(
    source: str | Path | Sequence[Episode],
    num_envs: int,
    *,
    root: str | Path | None = None,
    scenes_dir: str | Path | None = None,
    sim_cfg: SimConfig | None = None,
    task_cfg: TaskConfig | None = None,
    body: Embodiment | None = None,
    robot_cfg: RobotConfig | None = None,
    asynchronous: bool = True,
    shuffle: bool = False,
    progress: bool = True,
) -> gymnasium.vector.VectorEnv:
    """Vector env over a split name of the default dataset, an episode file, or a list."""
    from objnav.task.dataset import DEFAULT_ROOT, SPLITS, ensure_dataset, load_split

    if isinstance(source, str) and source in SPLITS:
        root = Path(root) if root is not None else DEFAULT_ROOT
        ensure_dataset(root, source, progress=progress)  # built with the default body
        episodes = load_split(root, source)
        scenes_dir = Path(scenes_dir) if scenes_dir else root / "scenes"
    elif isinstance(source, (str, Path)):
        path = Path(source)
        episodes = load_episodes(path)
        if scenes_dir is None:
            raise ValueError(f"{path}: pass scenes_dir (the folder the episodes' scene_id are relative to)")
    else:
        episodes = list(source)
        if scenes_dir is None:
            raise ValueError("pass scenes_dir with an episode list")
    fns = [
        functools.partial(_make_sub_env, eps, Path(scenes_dir), sim_cfg, task_cfg, body, robot_cfg, shuffle)
        for eps in assign_houses(episodes, num_envs)
    ]
    if asynchronous:
        return gymnasium.vector.AsyncVectorEnv(fns)
    return gymnasium.vector.SyncVectorEnv(fns)
