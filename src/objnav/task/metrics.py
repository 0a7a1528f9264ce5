"""ObjectNav metrics (SPEC section 1): Success, SPL, SoftSPL, DTS, path length, collisions.

Definitions, for one episode:

- **Success** S: under the ``"end"`` protocol (the paper's, as in SemExp's code) the episode
  ended -- by STOP or by the step limit -- with the agent inside the *success region*, the
  navigable points within the success distance (1.0 m) of any target instance
  (:mod:`objnav.task.goals`). Under ``"stop"`` (Habitat's) the agent must also have called STOP.
- **SPL** = S * l / max(p, l). ``l`` is the geodesic distance from the start to the success
  region -- *not* SemExp's ``l + 1 m`` -- and ``p`` the sum of the Euclidean displacements the
  agent actually travelled (a blocked move adds what it really moved, possibly 0; turns add 0).
- **SoftSPL** (Habitat's ``SoftSPL``) = max(0, 1 - d_T / d_0) * l / max(p, l), with d_T the
  final and d_0 = l the start geodesic distance to the success region. Habitat measures d to
  the goal view points; we measure it to the success region, consistently with SPL.
- **DTS** (distance to success) = geodesic distance from the final position to the success
  region, 0 inside it. The paper writes it with an L2 norm; SemExp's code, which produced its
  numbers, uses the geodesic distance, and so do we.
- **Outcome** (:func:`episode_outcome`, the failure split of issue 10): a failed episode is
  a *false-positive stop* (STOP called more than :data:`NEAR_TARGET_DTS_M` from the success
  region: the agent stopped at something that is not the target), *target seen but not
  reached* (STOP called short of it, or the step limit after the target was in view), or a
  *timeout while exploring* (the step limit, the target never in view). An episode that used
  every step ended by the limit, whatever its last action was: the modular agents STOP on
  their last step (a formality under the ``"end"`` protocol, not a choice of where to stop),
  and that STOP is not counted as a stop at a wrong place. "In view" is
  ground truth: some frame showed at least :data:`SEEN_MIN_PIXELS` pixels of the target
  category within :data:`SEEN_RANGE_M` (the segmenter quality floor's object view and range).

Aggregates report the mean and a 95% confidence interval. The default is a percentile
bootstrap (10000 resamples, fixed seed): unlike the normal approximation it never leaves
the metric's possible range (a success rate above 1, a negative DTS) on small or skewed
samples such as a 5-episode demo; at 1000 episodes the two agree. ``method="normal"``
gives mean +- 1.96 s / sqrt(n). With n < 2 the interval is NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import Iterable, Mapping, Sequence

import numpy as np

from objnav.config import choice
from objnav.task.config import SuccessProtocol
from objnav.types import Action

CONFIDENCE = 0.95  # every interval objnav reports is a two-sided 95% one
CI_QUANTILES = (0.025, 0.975)  # its bounds, (1 - CONFIDENCE) / 2 and (1 + CONFIDENCE) / 2, written exactly
Z_95 = 1.959963984540054  # the standard normal's quantile at CI_QUANTILES[1]
BOOTSTRAP_RESAMPLES = 10000
BOOTSTRAP_SEED = 0
CI_METHODS = ("normal", "bootstrap")
# Keys of the per-episode metric dict that aggregate() summarises by default.
METRIC_KEYS = ("success", "spl", "softspl", "dts", "path_length", "collisions")
# The target is "in view" once a frame shows this many of its category's pixels this near.
SEEN_MIN_PIXELS = 20
SEEN_RANGE_M = 3.0
# A failed STOP within this DTS stopped at the target but short of its success region.
NEAR_TARGET_DTS_M = 1.0


class Outcome(str, Enum):
    """How an episode ended (see the module docstring)."""

    SUCCESS = "success"
    FALSE_POSITIVE_STOP = "false_positive_stop"
    SEEN_NOT_REACHED = "seen_not_reached"
    TIMEOUT_EXPLORING = "timeout_exploring"


def episode_outcome(success: bool, called_stop: bool, dts_m: float, target_seen: bool,
                    used_every_step: bool = False) -> Outcome:
    """The failure split: why an episode failed, from its end state and whether the target was in view.

    ``used_every_step``: the episode reached the step limit; a STOP on its last step is then the
    limit's, not a stop the agent chose (module docstring)."""
    if success:
        return Outcome.SUCCESS
    if called_stop and not used_every_step:
        return Outcome.FALSE_POSITIVE_STOP if dts_m > NEAR_TARGET_DTS_M else Outcome.SEEN_NOT_REACHED
    return Outcome.SEEN_NOT_REACHED if target_seen else Outcome.TIMEOUT_EXPLORING


def target_in_view(semantic: np.ndarray, depth: np.ndarray, semantic_id: int) -> bool:
    """Whether a frame shows at least :data:`SEEN_MIN_PIXELS` pixels of ``semantic_id`` within :data:`SEEN_RANGE_M`."""
    return int(np.count_nonzero((semantic == semantic_id) & (depth <= SEEN_RANGE_M))) >= SEEN_MIN_PIXELS


def is_success(distance_to_region_m: float, called_stop: bool,
               protocol: SuccessProtocol = SuccessProtocol.END) -> bool:
    """Whether an episode that ends now counts as a success under ``protocol``."""
    protocol = choice(SuccessProtocol, protocol, "success protocol")
    inside = bool(distance_to_region_m <= 0.0)
    return inside and (called_stop or protocol is SuccessProtocol.END)


def path_efficiency(shortest_m: float, path_m: float) -> float:
    """l / max(p, l); 1 when both are 0 (a start inside the region that never moved)."""
    _check_distance("shortest path length", shortest_m)
    _check_distance("path length", path_m)
    denom = max(path_m, shortest_m)
    return 1.0 if denom == 0.0 else shortest_m / denom


def spl(success: bool, shortest_m: float, path_m: float) -> float:
    """Success weighted by path length: S * l / max(p, l)."""
    return float(success) * path_efficiency(shortest_m, path_m)


def soft_spl(final_distance_m: float, start_distance_m: float, path_m: float) -> float:
    """Habitat's SoftSPL: max(0, 1 - d_T / d_0) * l / max(p, l), with d_0 = l."""
    _check_distance("final distance", final_distance_m)
    if start_distance_m == 0.0:
        progress = 1.0 if final_distance_m == 0.0 else 0.0
    else:
        progress = max(0.0, 1.0 - final_distance_m / start_distance_m)
    return progress * path_efficiency(start_distance_m, path_m)


def dts(final_distance_m: float) -> float:
    """Distance to success: the geodesic distance to the success region (0 inside)."""
    _check_distance("final distance", final_distance_m)
    return float(max(0.0, final_distance_m))


def _check_distance(name: str, value: float) -> None:
    if not (value >= 0.0):  # also rejects NaN
        raise ValueError(f"{name} must be >= 0, got {value}")


@dataclass
class EpisodeMetrics:
    """Per-step tracker of one episode's metrics.

    Call :meth:`step` after every action with what really happened. Before the episode is
    over, :attr:`success` and the derived metrics say what they would be if it ended now.
    """

    start_distance_m: float
    protocol: SuccessProtocol = SuccessProtocol.END
    max_steps: int | None = None  # the episode's step limit, for the failure split (None: no limit)
    path_length_m: float = 0.0
    collisions: int = 0
    steps: int = 0
    distance_to_goal_m: float = math.nan
    called_stop: bool = False
    done: bool = False
    target_seen: bool = False  # set by the env from ground truth (target_in_view)

    def __post_init__(self) -> None:
        self.protocol = choice(SuccessProtocol, self.protocol, "success protocol")
        if not (math.isfinite(self.start_distance_m) and self.start_distance_m >= 0.0):
            raise ValueError(f"start distance must be finite and >= 0, got {self.start_distance_m}")
        if math.isnan(self.distance_to_goal_m):
            self.distance_to_goal_m = self.start_distance_m

    def step(self, action: int, displacement_m: float, collided: bool, distance_to_goal_m: float) -> None:
        """Record one action: how far the agent really moved, whether it was blocked, where it is."""
        if self.done:
            raise RuntimeError("episode already ended; start a new EpisodeMetrics")
        _check_distance("displacement", displacement_m)
        _check_distance("distance to goal", distance_to_goal_m)
        self.steps += 1
        self.path_length_m += float(displacement_m)
        self.collisions += int(bool(collided))
        self.distance_to_goal_m = float(distance_to_goal_m)
        if int(action) == Action.STOP:
            self.called_stop = True
            self.done = True

    def end(self) -> None:
        """Mark the episode over without STOP (the step limit)."""
        self.done = True

    @property
    def used_every_step(self) -> bool:
        """Whether the episode reached its step limit (its end is the limit's, whatever the last action)."""
        return self.max_steps is not None and self.steps >= self.max_steps

    @property
    def success(self) -> bool:
        return is_success(self.distance_to_goal_m, self.called_stop, self.protocol)

    @property
    def spl(self) -> float:
        return spl(self.success, self.start_distance_m, self.path_length_m)

    @property
    def softspl(self) -> float:
        return soft_spl(self.distance_to_goal_m, self.start_distance_m, self.path_length_m)

    @property
    def dts(self) -> float:
        return dts(self.distance_to_goal_m)

    def as_dict(self) -> dict[str, float | int | bool]:
        """The metric values under the names used in ``info`` and result files."""
        return {
            "distance_to_goal": self.distance_to_goal_m,
            "success": float(self.success),
            "spl": self.spl,
            "softspl": self.softspl,
            "dts": self.dts,
            "path_length": self.path_length_m,
            "collisions": self.collisions,
            "steps": self.steps,
            "called_stop": self.called_stop,
            "start_distance": self.start_distance_m,
            "target_seen": self.target_seen,
            "outcome": self.outcome.value,
        }

    @property
    def outcome(self) -> Outcome:
        """How the episode ended (:func:`episode_outcome`)."""
        return episode_outcome(self.success, self.called_stop, self.dts, self.target_seen, self.used_every_step)


@dataclass(frozen=True)
class EpisodeResult:
    """An ended episode: which it was and its metrics, read by evaluation's log and training's
    episode statistics (:meth:`objnav.task.env.ObjectNavEnv.episode_result`); ``info`` carries
    the same values under string keys for gymnasium tools."""

    episode_id: str
    scene_id: str
    category: str
    success: bool
    spl: float
    softspl: float
    dts: float
    path_length_m: float
    collisions: int
    steps: int
    start_distance_m: float
    called_stop: bool
    target_seen: bool
    outcome: Outcome

    @classmethod
    def of(cls, metrics: EpisodeMetrics, episode_id: str, scene_id: str, category: str) -> "EpisodeResult":
        return cls(
            episode_id=str(episode_id), scene_id=str(scene_id), category=str(category),
            success=metrics.success, spl=float(metrics.spl), softspl=float(metrics.softspl), dts=float(metrics.dts),
            path_length_m=float(metrics.path_length_m), collisions=int(metrics.collisions), steps=int(metrics.steps),
            start_distance_m=float(metrics.start_distance_m), called_stop=bool(metrics.called_stop),
            target_seen=bool(metrics.target_seen), outcome=metrics.outcome,
        )


@dataclass(frozen=True)
class MetricSummary:
    """Mean of one metric over episodes with its 95% confidence interval."""

    mean: float
    ci_low: float
    ci_high: float
    n: int
    std: float

    @property
    def half_width(self) -> float:
        return (self.ci_high - self.ci_low) / 2.0

    def __str__(self) -> str:
        return f"{self.mean:.3f} +- {self.half_width:.3f}"


def summarize(values: Sequence[float], method: str = "bootstrap") -> MetricSummary:
    """Mean and 95% CI of per-episode values (normal approximation or percentile bootstrap)."""
    if method not in CI_METHODS:
        raise ValueError(f"unknown CI method '{method}' (choose one of {CI_METHODS})")
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1 or len(x) == 0:
        raise ValueError("summarize needs a non-empty 1-D sequence of values")
    if not np.all(np.isfinite(x)):
        raise ValueError("summarize got non-finite values")
    n = len(x)
    mean = float(x.mean())
    std = float(x.std(ddof=1)) if n > 1 else math.nan
    if n < 2:
        return MetricSummary(mean, math.nan, math.nan, n, std)
    if method == "normal":
        half = Z_95 * std / math.sqrt(n)
        return MetricSummary(mean, mean - half, mean + half, n, std)
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    means = x[rng.integers(0, n, size=(BOOTSTRAP_RESAMPLES, n))].mean(axis=1)
    low, high = np.quantile(means, CI_QUANTILES)
    return MetricSummary(mean, float(low), float(high), n, std)


def aggregate(
    episodes: Iterable[Mapping[str, float]],
    keys: Sequence[str] = METRIC_KEYS,
    method: str = "bootstrap",
) -> dict[str, MetricSummary]:
    """Summarise per-episode metric dicts (e.g. :meth:`EpisodeMetrics.as_dict`) key by key."""
    rows = list(episodes)
    if not rows:
        raise ValueError("aggregate needs at least one episode")
    out = {}
    for key in keys:
        missing = [i for i, row in enumerate(rows) if key not in row]
        if missing:
            raise KeyError(f"metric '{key}' missing from episode #{missing[0]}")
        out[key] = summarize([float(row[key]) for row in rows], method=method)
    return out
