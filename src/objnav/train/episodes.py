"""Which training episodes run where: house selection, env streams and their seeded order.

The training houses (``train.houses``) are split round-robin over ``train.workers``
*streams*; a stream owns its houses (one worker keeps only those loaded) and an endless,
seeded sequence of their episodes, reshuffled every pass. A stream's whole position is a
small picklable :class:`StreamState` that travels with every work unit and comes back
advanced, so the trainer alone holds it: checkpoints capture it and ``--resume``
continues the same sequence. Each drawn episode gets a seed derived from (run seed,
stream, draw count), so what an episode does depends neither on the process that runs it
nor on what that process ran before.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from objnav.errors import UserError
from objnav.task.dataset import SplitSpec
from objnav.task.episodes import Episode
from objnav.train.config import ALL_HOUSES, TrainConfig

SEED_BITS = 31  # seeds fit numpy, torch and python's random alike


class TrainDataError(UserError, ValueError):
    """Training houses or episodes that do not fit the settings (names the setting)."""


def house_name_of(scene_id: str) -> str:
    """``"train/house_100003.glb"`` -> ``"house_100003"``."""
    return Path(scene_id).stem


def select_houses(spec: SplitSpec, cfg: TrainConfig) -> list[str]:
    """The training houses of ``spec`` under ``train.houses`` (sorted by name).

    A number draws that many houses without replacement with ``houses_seed``, so Table II's
    five repetitions are ``houses_seed`` 0..4 with ``houses: 10``.
    """
    return _select(sorted(spec.house_name(s) for s in spec.house_seeds), cfg, f"split '{spec.name}'")


def select_scene_houses(episodes: Sequence[Episode], cfg: TrainConfig) -> list[str]:
    """The training houses (scene file stems) of a user's episodes under ``train.houses``."""
    stems: dict[str, str] = {}
    for ep in episodes:
        other = stems.setdefault(house_name_of(ep.scene_id), ep.scene_id)
        if other != ep.scene_id:
            raise TrainDataError(f"scenes '{other}' and '{ep.scene_id}' share the name "
                                 f"'{house_name_of(ep.scene_id)}'; training needs distinct scene file names")
    return _select(sorted(stems), cfg, "the episode file")


def _select(names: list[str], cfg: TrainConfig, where: str) -> list[str]:
    houses = cfg.houses
    if houses == ALL_HOUSES:
        return names
    if isinstance(houses, int):
        if houses > len(names):
            raise TrainDataError(f"train.houses={houses} but {where} has {len(names)} houses")
        rng = np.random.default_rng(cfg.houses_seed)
        return sorted(names[i] for i in rng.choice(len(names), size=houses, replace=False))
    unknown = [h for h in houses if h not in names]
    if unknown:
        raise TrainDataError(f"train.houses: {unknown[0]} is not a house of {where} "
                             f"(houses: {', '.join(names)})")
    return sorted(houses)


def stream_houses(houses: Sequence[str], streams: int) -> list[list[str]]:
    """Round-robin split of the houses over ``streams`` (each stream gets at least one)."""
    if streams > len(houses):
        raise TrainDataError(f"train.workers={streams} streams but only {len(houses)} training houses: "
                             "every stream needs a house of its own")
    return [list(houses[s::streams]) for s in range(streams)]


def stream_episodes(episodes: Sequence[Episode], houses: Sequence[Sequence[str]]) -> list[list[Episode]]:
    """The episodes of each stream's houses, in file order."""
    out = []
    for s, names in enumerate(houses):
        wanted = set(names)
        eps = [ep for ep in episodes if house_name_of(ep.scene_id) in wanted]
        if not eps:
            raise TrainDataError(f"stream {s} (houses {', '.join(names)}) has no episodes")
        out.append(eps)
    return out


def draw_seed(run_seed: int, stream: int, draw: int) -> int:
    """Seed of a stream's ``draw``-th episode: a hash of the three numbers."""
    text = f"train\t{int(run_seed)}\t{int(stream)}\t{int(draw)}".encode("utf-8")
    return int.from_bytes(hashlib.sha256(text).digest()[:8], "little") % (1 << SEED_BITS)


@dataclass
class StreamState:
    """Where a stream is in its episode sequence; plain values (picklable, checkpointable)."""

    stream: int
    num_episodes: int
    run_seed: int
    order: list[int] = field(default_factory=list)
    cursor: int = 0
    draws: int = 0
    rng: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def start(cls, stream: int, num_episodes: int, run_seed: int) -> "StreamState":
        rng = np.random.default_rng([int(run_seed), int(stream)])
        return cls(stream, num_episodes, run_seed, rng=rng.bit_generator.state)

    def next_episode(self) -> tuple[int, int]:
        """(index into the stream's episode list, episode seed); advances the state."""
        if self.cursor >= len(self.order):
            rng = np.random.default_rng()
            rng.bit_generator.state = self.rng
            self.order = [int(i) for i in rng.permutation(self.num_episodes)]
            self.rng = rng.bit_generator.state
            self.cursor = 0
        index = self.order[self.cursor]
        seed = draw_seed(self.run_seed, self.stream, self.draws)
        self.cursor += 1
        self.draws += 1
        return index, seed

    def as_dict(self) -> dict[str, Any]:
        return {"stream": self.stream, "num_episodes": self.num_episodes, "run_seed": self.run_seed,
                "order": list(self.order), "cursor": self.cursor, "draws": self.draws, "rng": self.rng}

    @classmethod
    def from_dict(cls, state: dict[str, Any]) -> "StreamState":
        return cls(int(state["stream"]), int(state["num_episodes"]), int(state["run_seed"]),
                   [int(i) for i in state["order"]], int(state["cursor"]), int(state["draws"]), dict(state["rng"]))
