"""Agents by name: ``make_agent("frontier", cfg, seed)``.

Built in: "random" (the paper's Random), and the modular agent with the "random-goal",
"frontier" and "oracle" long-term-goal policies. Learned agents plug in without this
module importing them: add ``"name": "package.module:function"`` to
:data:`LAZY_FACTORIES` (imported only when that name is asked for), or call
:meth:`AgentRegistry.register` on a registry of your own. A factory has the signature
``factory(cfg: AgentSections, seed: int, **kw) -> Agent`` (``cfg``: any object with the
sections of :class:`~objnav.agents.config.AgentSections`, e.g. the run config); learned
agents take their checkpoint
as ``checkpoint=PATH`` (e.g. ``make_agent("drq", cfg, 0, checkpoint="runs/drq/last.pt")``).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from objnav.agents.base import Agent, LongTermGoalPolicy
from objnav.agents.baselines import FrontierPolicy, OraclePolicy, RandomAgent, RandomGoalPolicy
from objnav.agents.config import AgentConfig, AgentSections
from objnav.agents.modular import ModularAgent, make_segmenter
from objnav.mapping.config import MappingConfig

AgentFactory = Callable[..., Agent]

# Learned agents, imported on demand (torch networks, checkpoints): name -> "module:function".
LAZY_FACTORIES: dict[str, str] = {
    "drq": "objnav.agents.learned:drq_agent",
    "semexp": "objnav.agents.learned:semexp_agent",
}


def agent_config(cfg: AgentSections) -> AgentConfig:
    """The ``agent`` section of ``cfg``, validated."""
    cfg.agent.validate()
    return cfg.agent


def modular_agent(cfg: AgentSections, policy: LongTermGoalPolicy, agent_cfg: AgentConfig | None = None,
                  mapping: MappingConfig | None = None) -> ModularAgent:
    """A :class:`ModularAgent` with ``policy``, built from the sections (``mapping`` replaces
    ``cfg.mapping``: a learned policy's input layout comes from its checkpoint)."""
    acfg = agent_cfg or agent_config(cfg)
    return ModularAgent(
        policy,
        mapping_cfg=mapping or cfg.mapping,
        planner_cfg=cfg.planner,
        agent_cfg=acfg,
        segmenter=make_segmenter(acfg.segmenter),
        body=cfg.embodiment,
    )


def _random(cfg: AgentSections, seed: int, **kw: Any) -> Agent:
    _no_extra("random", kw)
    return RandomAgent(seed)


def _random_goal(cfg: AgentSections, seed: int, agent_cfg: AgentConfig | None = None, **kw: Any) -> Agent:
    _no_extra("random-goal", kw)
    return modular_agent(cfg, RandomGoalPolicy(seed), agent_cfg)


def _frontier(cfg: AgentSections, seed: int, agent_cfg: AgentConfig | None = None, **kw: Any) -> Agent:
    _no_extra("frontier", kw)
    acfg = agent_cfg or agent_config(cfg)
    policy = FrontierPolicy(
        seed, metric=acfg.frontier_metric, min_distance_m=acfg.frontier_min_distance_m,
        min_cells=acfg.frontier_min_cells, visited_radius_m=acfg.frontier_visited_radius_m,
        cell_m=cfg.mapping.cell_m, agent_radius_m=cfg.embodiment.agent_radius_m,
    )
    return modular_agent(cfg, policy, acfg)


def _oracle(cfg: AgentSections, seed: int, agent_cfg: AgentConfig | None = None, **kw: Any) -> Agent:
    _no_extra("oracle", kw)
    return modular_agent(cfg, OraclePolicy(cfg.planner.goal_reached_m, cfg.mapping.cell_m), agent_cfg)


def _no_extra(name: str, kw: dict[str, Any]) -> None:
    if kw:
        raise TypeError(f"agent '{name}' takes no argument(s) {sorted(kw)} (only agent_cfg)")


BUILTIN_FACTORIES: dict[str, AgentFactory] = {
    "random": _random,
    "random-goal": _random_goal,
    "frontier": _frontier,
    "oracle": _oracle,
}


class AgentRegistry:
    """Name -> factory; built-ins, then :data:`LAZY_FACTORIES`, then what was registered."""

    def __init__(self) -> None:
        self._factories: dict[str, AgentFactory] = dict(BUILTIN_FACTORIES)
        self._lazy: dict[str, str] = dict(LAZY_FACTORIES)

    def register(self, name: str, factory: AgentFactory | str) -> None:
        """Add an agent: a factory, or a "module:function" string imported on first use."""
        if name in self.names():
            raise ValueError(f"agent '{name}' is already registered")
        if isinstance(factory, str):
            if ":" not in factory:
                raise ValueError(f"lazy factory for '{name}' must look like 'package.module:function', got '{factory}'")
            self._lazy[name] = factory
        else:
            self._factories[name] = factory

    def names(self) -> list[str]:
        return sorted({*self._factories, *self._lazy})

    def factory(self, name: str) -> AgentFactory:
        if name in self._factories:
            return self._factories[name]
        if name in self._lazy:
            module_name, _, attr = self._lazy[name].partition(":")
            try:
                factory = getattr(importlib.import_module(module_name), attr)
            except (ImportError, AttributeError) as err:
                raise ValueError(f"agent '{name}': cannot load its factory '{self._lazy[name]}': {err}") from err
            self._factories[name] = factory
            return factory
        raise ValueError(f"unknown agent '{name}' (known agents: {', '.join(self.names())})")

    def make(self, name: str, cfg: AgentSections, seed: int, **kw: Any) -> Agent:
        return self.factory(name)(cfg, seed, **kw)


def make_agent(name: str, cfg: AgentSections, seed: int, registry: AgentRegistry | None = None, **kw: Any) -> Agent:
    """Build agent ``name`` from ``cfg`` with ``seed`` (see the module docstring for ``kw``)."""
    return (registry or AgentRegistry()).make(name, cfg, seed, **kw)


def known_agents(registry: AgentRegistry | None = None) -> list[str]:
    return (registry or AgentRegistry()).names()
