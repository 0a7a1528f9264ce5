"""The one episode loop: reset the env and the agent, act until the episode ends.

Evaluation (videos), training (decision transitions) and scripts all run episodes through
:func:`run_episode`; what they need beyond the final info they get from an
:class:`EpisodeObserver` that sees every step, so the loop itself exists once. Ground
truth is handed over only to agents that declare ``needs_privileged`` (the oracle).
"""

from __future__ import annotations

from typing import Any, Protocol

from objnav.agents.adapters import ObservationAdapter, episode_info
from objnav.agents.base import Agent
from objnav.mapping.config import MappingConfig
from objnav.types import Action


class EpisodeObserver(Protocol):
    """Sees an episode as it runs (the env's raw observation dicts and infos)."""

    def start(self, env: Any, obs: dict[str, Any], info: dict[str, Any], agent: Agent) -> None:
        """After the env's reset and the agent's, before the first action."""

    def step(self, obs: dict[str, Any], reward: float, terminated: bool, truncated: bool, info: dict[str, Any],
             agent: Agent, action: Action) -> None:
        """After the env executed ``action`` (the agent chose it on the previous observation)."""


def run_episode(
    env: Any,
    agent: Agent,
    mapping: MappingConfig,
    options: dict[str, Any] | None = None,
    seed: int | None = None,
    observer: EpisodeObserver | None = None,
) -> dict[str, Any]:
    """One episode of ``agent`` in ``env`` (an :class:`objnav.task.env.ObjectNavEnv`); the final info.

    ``options`` and ``seed`` go to ``env.reset``; ``mapping`` is the agent's map geometry
    (privileged maps are drawn in its cells).
    """
    obs, info = env.reset(seed=seed, options=options)
    adapt = ObservationAdapter.from_env(env)
    agent.reset(episode_info(env, mapping, privileged=agent.needs_privileged))
    if observer is not None:
        observer.start(env, obs, info, agent)
    done = False
    while not done:
        action = Action(int(agent.act(adapt(obs))))
        obs, reward, terminated, truncated, info = env.step(int(action))
        done = terminated or truncated
        if observer is not None:
            observer.step(obs, float(reward), bool(terminated), bool(truncated), info, agent, action)
    return info
