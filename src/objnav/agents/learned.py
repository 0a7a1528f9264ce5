"""Learned long-term-goal policies for the modular agent, and their registry factories.

:class:`DrqGoalPolicy` and :class:`SemExpGoalPolicy` wrap the DrQ actor and SemExp's
actor-critic as :class:`LongTermGoalPolicy`: at each decision they read the policy input
(:func:`objnav.mapping.policy_input`), choose a goal cell of the local window and, while
training, keep a :class:`DecisionRecord` (the compact map the learner stores, the raw
action, SemExp's value and log-prob) that :mod:`objnav.train.rollout` turns into
transitions. Evaluation uses the policy's mode (DrQ: tanh(mu); SemExp: the mean).

``make_agent("drq", cfg, seed, checkpoint="runs/NAME/last.pt")`` (and "semexp") rebuild
the networks from the config stored in the checkpoint, so the evaluation config only
decides the environment and the modular agent around them; the policy-input layout
(``mapping.goal_channel``) follows the checkpoint, and a map geometry that would change
the channel count or window size is refused with the checkpoint's path in the message.
"""

from __future__ import annotations

import dataclasses
import functools
from abc import abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from objnav.agents.base import Agent, GoalDecision, LongTermGoalPolicy, PolicyContext, goal_mask_from_cell
from objnav.agents.config import AgentConfig, AgentSections
from objnav.agents.drq import DrqAgent
from objnav.agents.drq import action_to_cell as drq_action_to_cell
from objnav.agents.drq_config import DrqConfig
from objnav.agents.semexp import SemExpPolicy, orientation_bin
from objnav.agents.semexp import action_to_cell as semexp_action_to_cell
from objnav.agents.semexp_config import SemExpConfig
from objnav.checkpoints import KINDS, CheckpointError, check_checkpoint_path, read_policy
from objnav.config import from_dict, upgrade_legacy
from objnav.mapping.config import GoalChannel, MappingConfig
from objnav.mapping.policy_maps import policy_channels
from objnav.weights_fit import load_error_line, mismatch_error

UINT8_MAX = 255
TRAIN_HINT = "train one with `objnav train --agent {kind} --profile cpu --out runs/{kind}`"
# Map geometry that must match between training and evaluation (channel count, window).
LAYOUT_FIELDS = ("local_cells", "global_cells", "num_categories", "cell_m")
CACHED_CHECKPOINTS = 2  # checkpoints a process keeps loaded (keyed by path, mtime, size)


# ---------------------------------------------------------------- compact maps
def encode_map(maps: torch.Tensor) -> np.ndarray:
    """(1, C, S, S) float map in [0, 1] -> (C, S, S) uint8, round(255 x): exact for binary."""
    return torch.round(maps[0].clamp(0.0, 1.0) * UINT8_MAX).to(torch.uint8).cpu().numpy()


def decode_map(stored: np.ndarray) -> torch.Tensor:
    """Inverse of :func:`encode_map` (without the batch axis): float32 (C, S, S)."""
    return torch.from_numpy(np.asarray(stored)).float() / UINT8_MAX


@dataclass
class DecisionRecord:
    """What the learner needs of one decision (``value``/``log_prob``: SemExp only)."""

    obs: np.ndarray  # (C, S, S) uint8, the learner's input size
    action: np.ndarray  # (2,) float32, the raw policy output
    orientation: int = 0
    value: float = 0.0
    log_prob: float = 0.0
    random: bool = False


class PolicySections(Protocol):
    """The sections a learned policy's networks and input are built from."""

    mapping: MappingConfig
    drq: DrqConfig
    semexp: SemExpConfig


@dataclass
class TrainedSections:
    """:class:`PolicySections` read from the run config a checkpoint stores (a plain dict)."""

    mapping: MappingConfig
    drq: DrqConfig
    semexp: SemExpConfig

    @classmethod
    def from_stored(cls, config: dict[str, Any], source: str) -> "TrainedSections":
        if not isinstance(config, dict):
            raise CheckpointError(f"{source}: field 'config' is a {type(config).__name__}, not a mapping",
                                  file=source, field="config")
        config = upgrade_legacy(config, source)  # a config an earlier objnav stored
        sections = {}
        for name, section_cls in (("mapping", MappingConfig), ("drq", DrqConfig), ("semexp", SemExpConfig)):
            section = config.get(name, {})
            if not isinstance(section, dict):
                raise CheckpointError(f"{source}: field 'config.{name}' is a {type(section).__name__}, not a mapping",
                                      file=source, field=f"config.{name}")
            sections[name] = from_dict(section_cls, section, source=source, prefix=name)
        return cls(**sections)


def effective_mapping(cfg: PolicySections, kind: str) -> MappingConfig:
    """The mapping a learned policy of ``kind`` is trained and evaluated with.

    ``drq.goal_map_channel`` / ``semexp.goal_map_channel`` (SPEC section 3's "target's own
    channel first") is the policy input's ``goal_channel = "first"`` unless the mapping
    already asks for one.
    """
    mapping = cfg.mapping
    wants = {"drq": cfg.drq.goal_map_channel, "semexp": cfg.semexp.goal_map_channel}.get(kind, False)
    if wants and mapping.goal_channel == GoalChannel.NONE:
        return dataclasses.replace(mapping, goal_channel=GoalChannel.FIRST)
    return mapping


class TrainablePolicy(LongTermGoalPolicy):
    """Shared parts: the acting mode per episode and the records of its decisions."""

    # How the policy acts in evaluation: greedily (DrQ, as DrQ-v2 evaluates: the actor's
    # mean) or sampling its own distribution, seeded per episode.
    eval_samples = False

    def __init__(self, local_cells: int) -> None:
        self.local_cells = local_cells
        self.sample = False
        self.random_left = 0
        self.recording = False
        self.records: list[DecisionRecord] = []

    def reset(self) -> None:
        self.records = []

    def begin_episode(self, seed: int, sample: bool, random_decisions: int = 0, record: bool = True) -> None:
        """Training mode for the coming episode: sample or act greedily, the first
        ``random_decisions`` decisions uniformly random; seeds this policy's generator."""
        self.sample, self.random_left, self.recording = sample, int(random_decisions), record
        self.records = []
        self._seed(seed)

    @abstractmethod
    def _seed(self, seed: int) -> None:
        """Seed the generator this policy samples (and draws random goals) from."""

    def _decision(self, cell: tuple[int, int], record: DecisionRecord) -> GoalDecision:
        if self.recording:
            self.records.append(record)
        size = self.local_cells
        return GoalDecision(goal_mask=goal_mask_from_cell(cell, (size, size)), action=record.action.copy())

    @abstractmethod
    def final_record(self, maps: torch.Tensor, heading: float, goal: int) -> DecisionRecord:
        """The record of the episode's last state s' (no action is taken there)."""

    @abstractmethod
    def load_policy_state(self, state: dict[str, Any]) -> None:
        """Load acting weights (:func:`objnav.checkpoints.policy_state_of`'s layout)."""

    @abstractmethod
    def policy_state(self) -> dict[str, Any]:
        """The acting weights, in the layout :meth:`load_policy_state` loads."""


class DrqGoalPolicy(TrainablePolicy):
    """The DrQ actor as a long-term-goal policy: a point of [-1, 1]^2 -> a local cell."""

    name = "drq"

    def __init__(self, agent: DrqAgent, local_cells: int) -> None:
        super().__init__(local_cells)
        self.agent = agent

    def _seed(self, seed: int) -> None:
        self.agent.generator.manual_seed(int(seed))

    def decide(self, ctx: PolicyContext) -> GoalDecision:
        goal = torch.tensor([ctx.goal], dtype=torch.long)
        random = self.random_left > 0
        if random:
            self.random_left -= 1
            action = self.agent.random_action(1)
        else:
            action = self.agent.act(ctx.policy_input, goal, sample=self.sample)
        row, col = drq_action_to_cell(action, self.local_cells)
        obs = encode_map(self.agent.preprocess(ctx.policy_input)) if self.recording else np.zeros(0, np.uint8)
        record = DecisionRecord(obs=obs, action=action[0].cpu().numpy().astype(np.float32), random=random)
        return self._decision((int(row[0]), int(col[0])), record)

    def final_record(self, maps: torch.Tensor, heading: float, goal: int) -> DecisionRecord:
        return DecisionRecord(obs=encode_map(self.agent.preprocess(maps)), action=np.zeros(2, np.float32))

    def load_policy_state(self, state: dict[str, Any]) -> None:
        self.agent.encoder.load_state_dict(state["encoder"])
        self.agent.actor.load_state_dict(state["actor"])

    def policy_state(self) -> dict[str, Any]:
        return {"encoder": self.agent.encoder.state_dict(), "actor": self.agent.actor.state_dict()}


class SemExpGoalPolicy(TrainablePolicy):
    """SemExp's actor-critic as a long-term-goal policy: sigmoid(u) -> a local cell."""

    name = "semexp"
    # SemExp's main.py calls g_policy.act(..., deterministic=False) in evaluation too. Its
    # Gaussian's mean is a poor goal early in training: at 30k-60k frames of the cpu run,
    # greedy SemExp stood still in 12 of 20 val episodes (goal on its own cell).
    eval_samples = True

    def __init__(self, policy: SemExpPolicy, local_cells: int) -> None:
        super().__init__(local_cells)
        self.policy = policy
        self.generator = torch.Generator()

    def _seed(self, seed: int) -> None:
        self.generator.manual_seed(int(seed))

    def _inputs(self, maps: torch.Tensor, heading: float, goal: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        orient = orientation_bin(torch.tensor([heading]), self.policy.orientation_bins)
        return self.policy.downscale(maps.float()), orient, torch.tensor([goal], dtype=torch.long)

    @torch.no_grad()
    def decide(self, ctx: PolicyContext) -> GoalDecision:
        obs, orient, goal = self._inputs(ctx.policy_input, ctx.heading, ctx.goal)
        value, action, log_prob = self.policy.act(obs, orient, goal, deterministic=not self.sample,
                                                  generator=self.generator)
        cell = semexp_action_to_cell(action, self.local_cells)[0]
        record = DecisionRecord(obs=encode_map(obs) if self.recording else np.zeros(0, np.uint8),
                                action=action[0].numpy().astype(np.float32), orientation=int(orient[0]),
                                value=float(value[0]), log_prob=float(log_prob[0]))
        return self._decision((int(cell[0]), int(cell[1])), record)

    @torch.no_grad()
    def final_record(self, maps: torch.Tensor, heading: float, goal: int) -> DecisionRecord:
        obs, orient, goal_t = self._inputs(maps, heading, goal)
        value = self.policy.get_value(obs, orient, goal_t)
        return DecisionRecord(obs=encode_map(obs), action=np.zeros(2, np.float32), orientation=int(orient[0]),
                              value=float(value[0]))

    def load_policy_state(self, state: dict[str, Any]) -> None:
        self.policy.load_state_dict(state["policy"])

    def policy_state(self) -> dict[str, Any]:
        return {"policy": self.policy.state_dict()}


def build_policy(kind: str, cfg: PolicySections, in_channels: int, seed: int = 0) -> TrainablePolicy:
    """A freshly initialised policy of ``kind`` for ``cfg`` (load weights afterwards)."""
    local = cfg.mapping.local_cells
    if kind == "drq":
        return DrqGoalPolicy(DrqAgent(cfg.drq, in_channels, seed=seed), local)
    if kind == "semexp":
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            net = SemExpPolicy(in_channels, cfg.semexp)
        return SemExpGoalPolicy(net, local)
    raise ValueError(f"unknown learned agent kind '{kind}' (known: {', '.join(KINDS)})")


# ---------------------------------------------------------------- agents for evaluation
@dataclass
class LearnedAgentFactory:
    """``factory(cfg, seed) -> Agent`` for given weights; picklable for eval workers.

    ``train_config`` is the config the policy was trained with (it defines the networks
    and the policy-input layout); ``cfg`` of the call defines everything else. The
    network is built once per process and reused by every agent this factory makes.
    """

    kind: str
    train_config: dict[str, Any]
    in_channels: int
    policy_state: dict[str, Any]
    source: str = "<weights in memory>"
    _policy: TrainablePolicy | None = field(default=None, init=False, repr=False, compare=False)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_policy"] = None  # rebuilt in the receiving process
        return state

    def training_config(self) -> TrainedSections:
        return TrainedSections.from_stored(self.train_config, self.source)

    def mapping_for(self, cfg: AgentSections) -> MappingConfig:
        """``cfg.mapping`` with the checkpoint's policy-input layout; refuses other geometry."""
        trained = effective_mapping(self.training_config(), self.kind)
        for name in LAYOUT_FIELDS:
            if getattr(cfg.mapping, name) != getattr(trained, name):
                raise ValueError(f"{self.source}: trained with mapping.{name}={getattr(trained, name)}, "
                                 f"the evaluation config has {getattr(cfg.mapping, name)}")
        mapping = dataclasses.replace(cfg.mapping, goal_channel=trained.goal_channel)
        if policy_channels(mapping) != self.in_channels:
            raise ValueError(f"{self.source}: the policy takes {self.in_channels} input channels, "
                             f"this mapping config gives {policy_channels(mapping)}")
        return mapping

    def policy(self) -> TrainablePolicy:
        if self._policy is None:
            policy = build_policy(self.kind, self.training_config(), self.in_channels)
            unfit = mismatch_error(self.source, policy.policy_state(), self.policy_state, "policy_state")
            if unfit is not None:
                raise unfit
            try:
                policy.load_policy_state(self.policy_state)
            except (KeyError, IndexError, TypeError, AttributeError, RuntimeError, ValueError) as err:
                raise CheckpointError(f"{self.source}: the weights do not fit the stored config "
                                      f"({load_error_line(err)})", file=self.source, field="policy_state") from err
            self._policy = policy
        return self._policy

    def __call__(self, cfg: AgentSections, seed: int, agent_cfg: AgentConfig | None = None) -> Agent:
        from objnav.agents.registry import modular_agent

        mapping = self.mapping_for(cfg)
        policy = self.policy()
        policy.begin_episode(seed, sample=policy.eval_samples, record=False)
        return modular_agent(cfg, policy, agent_cfg, mapping=mapping)


def factory_from_checkpoint(kind: str, checkpoint: str | Path | None) -> LearnedAgentFactory:
    """The factory of a training checkpoint of ``kind``; errors name the file.

    The evaluation harness asks for a new agent every episode; the file is read (and the
    network built) once per process and version of the file, then reused.
    """
    if checkpoint is None:
        raise ValueError(f"agent '{kind}' needs a checkpoint (`--checkpoint PATH` on the command line, "
                         f"checkpoint=PATH in Python; {TRAIN_HINT.format(kind=kind)})")
    path = Path(checkpoint)
    if not path.exists():
        raise FileNotFoundError(f"checkpoint not found: {path} ({TRAIN_HINT.format(kind=kind)})")
    check_checkpoint_path(path)  # a folder, say
    stat = path.stat()
    return _cached_factory(kind, str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=CACHED_CHECKPOINTS)
def _cached_factory(kind: str, path: str, mtime_ns: int, size: int) -> LearnedAgentFactory:
    policy = read_policy(Path(path))
    if policy.kind != kind:
        raise CheckpointError(f"{path}: a '{policy.kind}' checkpoint, not '{kind}'")
    return LearnedAgentFactory(kind, policy.config, policy.in_channels, policy.policy_state, path)


def drq_agent(cfg: AgentSections, seed: int, checkpoint: str | Path | None = None,
              agent_cfg: AgentConfig | None = None) -> Agent:
    """Registry factory "drq": the modular agent with a trained DrQ policy (greedy)."""
    return factory_from_checkpoint("drq", checkpoint)(cfg, seed, agent_cfg)


def semexp_agent(cfg: AgentSections, seed: int, checkpoint: str | Path | None = None,
                 agent_cfg: AgentConfig | None = None) -> Agent:
    """Registry factory "semexp": the modular agent with a PPO-trained SemExp policy (sampling its Gaussian, as SemExp evaluates)."""
    return factory_from_checkpoint("semexp", checkpoint)(cfg, seed, agent_cfg)
