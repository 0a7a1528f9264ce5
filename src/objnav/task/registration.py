"""Gymnasium registration of ``objnav/ObjectNav-v0`` (cheap: nothing is built or loaded)."""

from __future__ import annotations

import gymnasium

ENV_ID = "objnav/ObjectNav-v0"
ENTRY_POINT = "objnav.task.env:ObjectNavEnv"
VECTOR_ENTRY_POINT = "objnav.task.vector:vector_entry_point"


def register_envs() -> None:
    """Register the env id once; ``gymnasium.make(ENV_ID, episodes=..., scenes_dir=...)``.

    No ``max_episode_steps`` here: the env truncates itself at ``task_cfg.max_episode_steps``.
    ``gymnasium.make_vec(ENV_ID, num_envs=n, ...)`` splits the houses over the sub-envs
    (:func:`objnav.task.vector.vector_entry_point`).
    """
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT,
                           disable_env_checker=False)
