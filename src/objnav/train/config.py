"""The run config (:class:`Config`: every stage's section) and the training section ``train``.

The run config composes the sections of all stages, so it lives here at the top of the
pipeline (training is the one stage that reads every section); lower stages never import
it, each takes the sections it needs (an agent factory: :class:`objnav.agents.config.
AgentSections`; an evaluation: :class:`objnav.eval.rollout.EvalSections`). Kept free of
torch so loading a profile imports no network. Both learners read the same map input, the same reward and the same frame budget from
here; their own hyperparameters live in the ``drq`` and ``semexp`` sections.

Reward (SPEC section 3, SemExp's): for the decision that chose a long-term goal,

    r = reward_distance_coef * sum over its steps of the env's per-step decrease of the
        geodesic distance to the success region (metres)
      + reward_explored_coef * newly explored square metres of the map's explored channel
      + reward_success_bonus on the episode's last decision when the episode succeeds.

SemExp: 0.1, 0.02 and no success bonus (0). DrQ applies ``drq.reward_scale`` and
``drq.reward_clip`` to this reward inside its update; the replay stores it unscaled.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from pathlib import Path

from objnav.agents.config import AgentConfig
from objnav.agents.drq_config import DrqConfig
from objnav.agents.semexp_config import SemExpConfig
from objnav.config import load_profile
from objnav.devices import check_device_name
from objnav.embodiment import Embodiment
from objnav.mapping.config import MappingConfig
from objnav.perception.config import PerceptionConfig
from objnav.planning.config import PlannerConfig
from objnav.sim.config import SimConfig
from objnav.task.config import DatasetSplit, TaskConfig
from objnav.task.robot_config import RobotConfig

PAPER_FRAMES = 1_000_000  # the paper's budget per run
DEFAULT_WORKERS = 2
ALL_HOUSES = "all"
SEMEXP_DISTANCE_COEF = 0.1  # SemExp's reward_coeff
SEMEXP_EXPLORED_COEF = 0.02  # SemExp's intrinsic_rew_coeff (per square metre)
DEFAULT_EVAL_EVERY_FRAMES = 100_000
DEFAULT_EVAL_EPISODES_PER_SCENE = 10
DEFAULT_CHECKPOINT_EVERY_FRAMES = 50_000
TRAIN_STATS_WINDOW = 20  # training success/SPL in metrics.csv: mean over the last N episodes
LEARNER_THREADS = 1


class PoolMode(enum.StrEnum):
    """Where a training run's env streams run (``train.pool``)."""

    AUTO = "auto"  # in processes when there are several streams, else inline
    INLINE = "inline"  # all in this process, one after the other
    PROCESS = "process"  # each in its own spawned process


@dataclass
class TrainConfig:
    """One training run: budget, episodes, reward, evaluation, checkpoints.

    ``workers``: env streams, each with its own share of the training houses and its own
    episode sequence; with ``pool`` "process" (or "auto" and workers > 1) the streams run
    in spawned processes (``processes``, by default one per stream), with "inline" all run
    in this process one after the other (same results, bit for bit). ``houses``: "all"
    houses of ``train_split``, a number of them drawn with ``houses_seed`` (the paper: 10,
    Table II repeats with five seeds), or an explicit list of house names (``house_100003``).
    ``eval_every_frames`` 0 disables the periodic evaluation; its numbers only draw the
    learning curve, the run's result is its last checkpoint (``last.pt``), never one picked
    on val. ``save_replay``: also save the DrQ replay buffer (``replay_<frames>.pt`` beside
    ``last.pt``) so ``--resume`` continues exactly; without it a resumed run starts from an
    empty buffer.
    """

    total_frames: int = PAPER_FRAMES
    workers: int = DEFAULT_WORKERS
    # Worker processes the streams share (0: one per stream). Fewer processes than streams
    # keep the cores busy while episodes of uneven length make streams wait for each other
    # (the schedule's lag bound): a free process takes the next stream's unit. Results
    # depend on ``workers`` (the streams), never on ``processes``.
    processes: int = 0
    pool: PoolMode = PoolMode.AUTO
    train_split: DatasetSplit = DatasetSplit.TRAIN
    houses: str | int | tuple[str, ...] = ALL_HOUSES
    houses_seed: int = 0
    reward_distance_coef: float = SEMEXP_DISTANCE_COEF
    reward_explored_coef: float = SEMEXP_EXPLORED_COEF
    reward_success_bonus: float = 0.0
    eval_split: DatasetSplit = DatasetSplit.VAL
    eval_every_frames: int = DEFAULT_EVAL_EVERY_FRAMES
    eval_episodes_per_scene: int = DEFAULT_EVAL_EPISODES_PER_SCENE
    eval_workers: int = 0  # 0: as many as training's processes
    checkpoint_every_frames: int = DEFAULT_CHECKPOINT_EVERY_FRAMES
    save_replay: bool = True
    stats_window: int = TRAIN_STATS_WINDOW
    # torch threads of the learner (DrQ updates, PPO epochs) in the main process. One: on a
    # shared 2-core VM two OpenMP threads made a small DrQ update 8-15x slower (spinning
    # against the env workers and other jobs), see BENCHMARKS.md "Training speed".
    learner_threads: int = LEARNER_THREADS
    # Each stream's share of a round runs whole episodes until it has at least this many
    # frames (and the learner's decisions: one episode for DrQ, semexp.num_steps for PPO).
    # Above one episode it evens out the streams (a round waits for the slowest) at the
    # cost of a staler actor; 0: no frame minimum.
    round_frames: int = 0
    # torch device of the learner (networks, updates): "cpu", or "cuda" for the paper
    # profile on a GPU. The env workers always act on the CPU with a copy of the weights.
    device: str = "cpu"

    def validate(self) -> None:
        for name in ("total_frames", "workers", "eval_episodes_per_scene", "stats_window", "learner_threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"train.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("eval_every_frames", "checkpoint_every_frames", "eval_workers", "round_frames", "processes"):
            if getattr(self, name) < 0:
                raise ValueError(f"train.{name} must be >= 0, got {getattr(self, name)}")
        if self.processes > self.workers:
            raise ValueError(f"train.processes ({self.processes}) must be <= train.workers ({self.workers}), "
                             "the number of streams: a process beyond one per stream would stay idle")
        if isinstance(self.houses, str) and self.houses != ALL_HOUSES:
            raise ValueError(f"train.houses must be '{ALL_HOUSES}', a number or a list of names, got '{self.houses}'")
        if isinstance(self.houses, int) and self.houses < 1:
            raise ValueError(f"train.houses must be >= 1, got {self.houses}")
        if isinstance(self.houses, tuple) and (not self.houses or len(set(self.houses)) != len(self.houses)):
            raise ValueError("train.houses: a list of house names must be non-empty and without repeats")
        check_device_name("train.device", self.device)
        if self.reward_distance_coef < 0 or self.reward_explored_coef < 0:
            raise ValueError("train.reward_distance_coef and train.reward_explored_coef must be >= 0")

    def use_processes(self) -> bool:
        """Whether the streams run in spawned worker processes."""
        return self.pool == PoolMode.PROCESS or (self.pool == PoolMode.AUTO and self.workers > 1)

    def process_count(self) -> int:
        """Worker processes (or Ray actors) the streams run on."""
        return self.processes or self.workers

    def eval_worker_count(self) -> int:
        """Processes of a periodic evaluation: ``eval_workers``, else as many as training's."""
        return self.eval_workers or self.process_count()


@dataclass
class ExperimentConfig:
    """The paper's tables (:mod:`objnav.experiments`): frame budgets fixed before any run.

    Table I's runs train ``train.total_frames``; every run of Tables II and III trains
    ``ablation_frames`` (None: ``train.total_frames`` too, and Table I's DrQ run doubles as
    Table II's split 1 and Table III's random shift). Not a training setting: a run's
    checkpoint may hold another value (``objnav.train.api.RESUMABLE_FIELDS``).
    """

    ablation_frames: int | None = None

    def validate(self) -> None:
        if self.ablation_frames is not None and self.ablation_frames < 1:
            raise ValueError(f"experiment.ablation_frames must be >= 1 or null, got {self.ablation_frames}")


@dataclass
class Config:
    """All settings of a run; each section belongs to one pipeline stage (``embodiment``: all)."""

    profile: str = "cpu"
    seed: int = 0
    embodiment: Embodiment = field(default_factory=Embodiment)
    sim: SimConfig = field(default_factory=SimConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    semexp: SemExpConfig = field(default_factory=SemExpConfig)
    drq: DrqConfig = field(default_factory=DrqConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)


def load_config(profile: str = "cpu", config_file: Path | None = None, overrides: list[str] | None = None) -> Config:
    """The run config of a built-in profile, an optional YAML file and ``key=value`` overrides."""
    return load_profile(Config, profile, config_file, overrides)
