"""Which episodes an evaluation runs, in which order, on which worker, with which seed.

Paired trials (SPEC section 4) need every method to see exactly the same episodes in the
same order. The plan is therefore a pure function of the split's episode files and
``episodes_per_scene``: houses sorted by ``scene_id``, and the first N episodes of each
house in file order. Its :func:`plan_digest` goes into every summary, so two summaries can
be checked for pairing without the episode files.

Per-episode seeds are derived from (seed, scene, episode), never from how many episodes a
process ran before, so 1 or 8 workers and a resumed run all give the same per-episode results.
"""

from __future__ import annotations

import hashlib
import re
from typing import MutableSequence, Sequence

from objnav.errors import UserError
from objnav.task.episodes import Episode, episodes_by_scene

SEED_BITS = 31  # seeds fit numpy, torch and python's random alike
_UNSAFE_FILE_CHARS = re.compile(r"[^A-Za-z0-9_.-]")

EpisodeKey = tuple[str, str]  # (scene_id, episode_id): episode ids need not be unique across scenes


class EvalError(UserError, ValueError):
    """Bad evaluation input (agent, split, checkpoint, output folder); the message says which."""


def episode_key(ep: Episode) -> EpisodeKey:
    return (ep.scene_id, ep.episode_id)


def select_episodes(episodes: Sequence[Episode], episodes_per_scene: int | None) -> list[Episode]:
    """The evaluation plan: the first ``episodes_per_scene`` episodes of each house (all when None).

    Houses are sorted by ``scene_id`` so the plan does not depend on the order in which
    the split lists its houses; within a house the file order is kept.
    """
    if episodes_per_scene is not None and episodes_per_scene < 1:
        raise EvalError(f"episodes_per_scene must be >= 1, got {episodes_per_scene}")
    by_scene = episodes_by_scene(episodes)
    plan: list[Episode] = []
    for scene_id in sorted(by_scene):
        eps = by_scene[scene_id]
        plan.extend(eps if episodes_per_scene is None else eps[:episodes_per_scene])
    keys = [episode_key(ep) for ep in plan]
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise EvalError(f"episode '{dup[1]}' of scene '{dup[0]}' appears twice in the split")
    return plan


def plan_digest(plan: Sequence[Episode]) -> str:
    """SHA-256 of the ordered (scene_id, episode_id) list: equal digests mean paired episodes."""
    h = hashlib.sha256()
    for scene_id, episode_id in map(episode_key, plan):
        h.update(f"{scene_id}\t{episode_id}\n".encode("utf-8"))
    return h.hexdigest()


def episode_seed(seed: int, ep: Episode) -> int:
    """A seed for one episode that depends only on the run seed and the episode's identity."""
    text = f"{int(seed)}\t{ep.scene_id}\t{ep.episode_id}".encode("utf-8")
    return int.from_bytes(hashlib.sha256(text).digest()[:8], "little") % (1 << SEED_BITS)


def split_for_workers(positions: Sequence[int], workers: int) -> list[list[int]]:
    """Split plan positions (in plan order) into at most ``workers`` contiguous, near-equal chunks.

    The plan is grouped by house, so a contiguous chunk touches at most
    ceil(houses / workers) + 1 houses: each worker loads few houses (one Embree scene
    each), and the chunks stay balanced however many episodes each house contributes.
    """
    if workers < 1:
        raise EvalError(f"workers must be >= 1, got {workers}")
    n = len(positions)
    chunks = min(workers, n)
    out = [list(positions[(w * n) // chunks:((w + 1) * n) // chunks]) for w in range(chunks)]
    return [c for c in out if c]


def take_next(bounds: MutableSequence[int], worker: int) -> int | None:
    """The next plan position for ``worker``, or None when no worker has any left.

    ``bounds`` holds ``[next, end)`` per worker, flattened (``2 * worker`` and ``2 * worker + 1``):
    the contiguous shares of :func:`split_for_workers`, consumed from the front. A worker whose
    share is empty takes the back half of the largest remaining share (work stealing), so no
    worker idles while another still has a queue, and each keeps walking a contiguous run of
    houses. The caller holds the lock of a shared ``bounds`` (``multiprocessing.Array``).
    """
    own = 2 * worker
    if bounds[own] < bounds[own + 1]:
        bounds[own] += 1
        return bounds[own] - 1
    left = [bounds[2 * w + 1] - bounds[2 * w] for w in range(len(bounds) // 2)]
    victim = max(range(len(left)), key=left.__getitem__)
    if left[victim] <= 0:
        return None
    v = 2 * victim
    mid = bounds[v] + left[victim] // 2  # the victim keeps [next, mid), this worker takes [mid, end)
    bounds[own], bounds[own + 1] = mid + 1, bounds[v + 1]
    bounds[v + 1] = mid
    return mid


def share_bounds(shares: Sequence[Sequence[int]]) -> list[int]:
    """Flattened ``[next, end)`` per share of consecutive positions 0..n-1, for :func:`take_next`."""
    out: list[int] = []
    start = 0
    for share in shares:
        out += [start, start + len(share)]
        start += len(share)
    return out


def video_file_stem(episode_id: str) -> str:
    """A file-system-safe name for an episode's video and still."""
    return _UNSAFE_FILE_CHARS.sub("_", episode_id) or "episode"
