"""The training loop shared by DrQ and PPO: rounds, budget, logs, evaluation, checkpoints.

A *round*: every stream runs a work unit (see the learner's ``round_settings``), the
learner learns from the round's episodes (in stream order), one ``metrics.csv`` row is
written; then, when due, the val evaluation (its numbers go into that row; a failed
evaluation is reported and skipped: the curve loses a point, the run goes on) and the
checkpoint. The run stops after the round that reaches ``train.total_frames``, with a
last evaluation and checkpoint.

When each unit goes to the workers, and with which weights, is the
:class:`~objnav.train.schedule.RoundSchedule`'s: with the learner's ``actor_lag_rounds``
0 (PPO; DrQ's ``drq.actor_lag_rounds: 0``) a round acts with the weights of every earlier
round and waits for the slowest stream; with 1 (the ``cpu`` profile's DrQ) round k acts
with the weights of before round k - 1's updates, so each stream starts its next round as
soon as its own is in, while the learner learns the last one. Which weights each round
acts with is fixed by its number alone, so results are the same whatever the timing; the
weights the next round acts with (``acting``) are part of the state between rounds and of
the checkpoint.

Exact resume: all state lives here between rounds (the workers keep none that changes
results), ``last.pt`` captures it (see :mod:`objnav.train.checkpoint`), and a resumed run
repeats what the uninterrupted one does round for round, bit for bit with the same
number of streams, whether they ran inline or in processes. Evaluations never touch the
training state. The first Ctrl-C (or SIGTERM) lets the round in progress finish, saves
``last.pt`` and stops (:mod:`objnav.train.stop`); a second one stops at once, saving only
if it came between rounds.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from objnav.checkpoints import CheckpointError, TrainingCheckpoint, atomic_save
from objnav.clock import Span, StopWatch
from objnav.config import to_dict
from objnav.errors import UserError
from objnav.train.checkpoint import (
    LAST_CHECKPOINT,
    load_replay,
    remove_stale_replays,
    restore_rng_states,
    rng_states,
    save_replay,
)
from objnav.train.config import Config
from objnav.train.episodes import StreamState
from objnav.train.learner import Learner
from objnav.train.metrics_log import MetricsLog
from objnav.train.rollout import EpisodeStats
from objnav.train.schedule import RoundSchedule, Snapshot, frozen_state
from objnav.train.stop import RunStopped, stop_on_signals
from objnav.weights_fit import load_error_line, mismatch_error
from objnav.train.workers import WorkerPool

EVAL_DIR = "eval"


@dataclass
class Counters:
    """Run progress; ``next_eval`` / ``next_checkpoint`` are frame thresholds (0: never)."""

    frames: int = 0
    decisions: int = 0
    episodes: int = 0
    rounds: int = 0
    wall_s: float = 0.0  # wall time of the rounds and evaluations, stops included
    paused_s: float = 0.0  # ... of which the process was stopped (:mod:`objnav.clock`)
    train_s: float = 0.0  # running time of the rounds alone (frames/s): no evaluations, no stops
    collect_s: float = 0.0  # ... of which waiting for the workers' episodes
    next_eval: int = 0
    next_checkpoint: int = 0


def _restoring(path: Path, field: str, restore: Callable[..., Any], *args: Any) -> Any:
    """``restore(*args)``, its failure on a value of ``last.pt``'s ``field`` as a :class:`CheckpointError`."""
    try:
        return restore(*args)
    except UserError:
        raise
    except (KeyError, IndexError, TypeError, ValueError, RuntimeError, AttributeError) as err:
        raise CheckpointError(f"{path}: field '{field}' does not fit this run ({load_error_line(err)})",
                              file=path, field=field) from err


def _next_threshold(current: int, every: int) -> int:
    """The first multiple of ``every`` above ``current`` (0 when ``every`` is 0)."""
    return 0 if every <= 0 else (current // every + 1) * every


class TrainingLoop:
    """Drives one run; built by :func:`objnav.train.api.train` (which owns the set-up).

    ``pool`` may be given later (the pool is started last, after a resume succeeded);
    ``evaluate(frames) -> {eval column: value}`` runs the periodic evaluation.
    """

    def __init__(self, cfg: Config, learner: Learner, pool: WorkerPool | None, streams: list[StreamState], run_dir: Path,
                 in_channels: int, houses: list[str], evaluate: Callable[[int], dict[str, float]] | None,
                 progress: bool = True) -> None:
        self.cfg, self.learner, self.pool, self.streams = cfg, learner, pool, streams
        self.run_dir, self.in_channels, self.houses = Path(run_dir), in_channels, houses
        self.episode_digests: list[str] = []  # per stream, of its episode list (checked on resume)
        self.evaluate = evaluate
        self.progress = progress
        self.counters = Counters(next_eval=_next_threshold(0, cfg.train.eval_every_frames),
                                 next_checkpoint=_next_threshold(0, cfg.train.checkpoint_every_frames))
        self.recent: deque[EpisodeStats] = deque(maxlen=cfg.train.stats_window)
        self.last_eval_frames = -1
        self.learning = False  # True while the learner and counters are between two states
        self.logged_frames = 0  # frames of the last row written to metrics.csv
        # With an actor lag, the learner of one round before, which the next round acts with
        # (None without a lag: the learner's current weights); part of the checkpoint.
        self.acting: Snapshot | None = None
        self.schedule: RoundSchedule | None = None  # built at the first round (after a resume)
        self.watch: StopWatch | None = None  # while :meth:`run` runs: the time the process was stopped

    # ------------------------------------------------------------ checkpoints
    def checkpoint(self) -> Path:
        tc = self.cfg.train
        replay_file = None
        if tc.save_replay and self.learner.replay is not None:
            replay_file = save_replay(self.learner.replay, self.run_dir, self.counters.frames)
        ckpt = TrainingCheckpoint(
            kind=self.learner.kind, config=to_dict(self.cfg), in_channels=self.in_channels,
            learner=self.learner.state_dict(), counters=dataclasses.asdict(self.counters),
            streams=[s.as_dict() for s in self.streams], houses=list(self.houses),
            episode_digests=list(self.episode_digests), learner_extra=self.learner.extra_state(),
            recent=[dataclasses.asdict(s) for s in self.recent], last_eval_frames=self.last_eval_frames,
            rng=rng_states(), replay_file=None if replay_file is None else replay_file.name,
            acting=None if self.acting is None else dataclasses.asdict(self.acting),
        )
        path = self.run_dir / LAST_CHECKPOINT
        atomic_save(ckpt.to_payload(), path)
        remove_stale_replays(self.run_dir, replay_file)
        return path

    def restore(self, ckpt: TrainingCheckpoint, notice: Callable[[str], None]) -> None:
        """Continue from a checkpoint read by :func:`objnav.checkpoints.read_checkpoint` (its
        fields' types checked there); state that does not fit this run's learner is a
        :class:`CheckpointError` naming ``last.pt`` and the first tensor or field that differs."""
        path = self.run_dir / LAST_CHECKPOINT
        unfit = mismatch_error(path, self.learner.state_dict(), ckpt.learner, "learner")
        if unfit is None and ckpt.acting is not None:
            unfit = mismatch_error(path, self.learner.policy_state(), ckpt.acting["state"], "acting.state")
        if unfit is not None:
            raise unfit
        _restoring(path, "learner", self.learner.load_state_dict, ckpt.learner, ckpt.learner_extra)
        self.counters = Counters(**ckpt.counters)
        self.streams = [_restoring(path, f"streams[{i}]", StreamState.from_dict, s) for i, s in enumerate(ckpt.streams)]
        self.recent.extend(_restoring(path, f"recent[{i}]", lambda s=s: EpisodeStats(**s))
                           for i, s in enumerate(ckpt.recent))
        self.last_eval_frames = ckpt.last_eval_frames
        self.logged_frames = self.counters.frames
        acting = ckpt.acting
        # Checkpoints before the decision count was saved: the random-goal share of the
        # next round is then taken from the last round's count.
        self.acting = None if acting is None else Snapshot(int(acting["version"]), acting["state"],
                                                           int(acting.get("decisions", self.counters.decisions)))
        self.schedule = None
        if self.learner.replay is not None:
            if ckpt.replay_file is not None:
                load_replay(self.learner.replay, self.run_dir / ckpt.replay_file, self.counters.frames)
            else:
                notice("note: the checkpoint holds no replay buffer (train.save_replay was off): "
                       "resuming with an empty one, so the run will not repeat the uninterrupted one")
        _restoring(path, "rng", restore_rng_states, ckpt.rng)

    # ------------------------------------------------------------ one round
    def run_round(self) -> tuple[list[EpisodeStats], dict[str, float], int, float]:
        """Wait for the next round's episodes and learn them; returns (episode stats, learner
        metrics, frames, seconds running: a stop of the process left out). Units go out as soon as
        their weights exist (module docstring)."""
        if self.pool is None:
            raise RuntimeError("TrainingLoop.run_round needs a worker pool (set loop.pool)")
        span = Span(self.watch)
        c = self.counters
        if self.schedule is None:
            self.schedule = self._new_schedule()
        n = c.rounds
        self.schedule.dispatch(self.pool, c.frames)
        while not self.schedule.complete(n):
            self.schedule.file(self.pool.finished(wait=True))
            self.schedule.dispatch(self.pool, c.frames)
        collect_s = span.running_s()
        results = self.schedule.take(n)
        episodes = [ep for res in results for ep in res.episodes]
        before = c.decisions
        frames = sum(res.frames for res in results)
        self.learning = True
        metrics = self.learner.learn(episodes, before)
        # Only now, with the round learnt, does the state move on (Ctrl-C safe).
        self.streams = [res.stream_state for res in results]
        c.frames += frames
        c.decisions += sum(ep.num_decisions for ep in episodes)
        c.episodes += len(episodes)
        c.rounds += 1
        self.schedule.learnt(c.rounds, self._snapshot())
        self.acting = self.schedule.snapshots[c.rounds - 1] if self.learner.actor_lag_rounds else None
        self.schedule.dispatch(self.pool, c.frames)  # the new weights' units go out before evaluating
        seconds, paused = span.read()
        c.wall_s += seconds
        c.paused_s += paused
        seconds -= paused
        c.train_s += seconds
        c.collect_s += collect_s
        stats = [ep.stats for ep in episodes]
        self.recent.extend(stats)
        self.learning = False
        return stats, metrics, frames, seconds

    def _snapshot(self) -> Snapshot:
        """The learner now, as later rounds act with it (a copy: updates change it in place)."""
        return Snapshot(self.learner.version, frozen_state(self.learner.policy_state()), self.counters.decisions)

    def _new_schedule(self) -> RoundSchedule:
        """The schedule from the state between rounds: every stream's next unit is round ``rounds``."""
        n, lag = self.counters.rounds, self.learner.actor_lag_rounds
        snapshots = {n: self._snapshot()}
        if lag and n > 0:
            if self.acting is None:
                raise RuntimeError("a lagged run's state lacks the weights its next round acts with")
            snapshots[n - 1] = self.acting
        return RoundSchedule(self.learner, lag, self.cfg.train.total_frames, self.streams, n, snapshots)

    def row(self, metrics: dict[str, float], frames: int, seconds: float) -> dict[str, Any]:
        c, recent = self.counters, list(self.recent)

        def mean(values: list[float]) -> float | None:
            return sum(values) / len(values) if values else None

        return {
            "frames": c.frames, "decisions": c.decisions, "episodes": c.episodes, "updates": self.learner.updates,
            "rounds": c.rounds, "wall_s": c.wall_s, "paused_s": c.paused_s,
            "frames_per_s": frames / seconds if seconds > 0 else None,
            "train_success": mean([float(s.success) for s in recent]), "train_spl": mean([s.spl for s in recent]),
            "train_dts": mean([s.dts for s in recent]), "train_return": mean([s.episode_return for s in recent]),
            **metrics,
        }

    # ------------------------------------------------------------ the run
    def run(self, log: MetricsLog) -> None:
        from tqdm import tqdm

        tc, c = self.cfg.train, self.counters
        session_frames, session_s = 0, 0.0
        bar = tqdm(total=tc.total_frames, initial=min(c.frames, tc.total_frames), unit="frame", unit_scale=True,
                   desc=f"train {self.learner.kind}", disable=not self.progress, dynamic_ncols=True)
        saved_frames = c.frames
        try:
            with stop_on_signals() as stop, StopWatch() as self.watch:
                self.learner.watch = self.watch  # its updates' seconds leave stops out too
                while c.frames < tc.total_frames:
                    _, metrics, frames, seconds = self.run_round()
                    session_frames, session_s = session_frames + frames, session_s + seconds
                    final = c.frames >= tc.total_frames
                    row = self.row(metrics, frames, seconds)
                    if self.evaluate is not None and (final or (c.next_eval and c.frames >= c.next_eval)):
                        self._evaluate(row, bar)
                    log.append(row)
                    self.logged_frames = c.frames
                    if final or (c.next_checkpoint and c.frames >= c.next_checkpoint):
                        c.next_checkpoint = _next_threshold(c.frames, tc.checkpoint_every_frames)
                        self.checkpoint()
                        saved_frames = c.frames
                    bar.update(min(c.frames, tc.total_frames) - bar.n)
                    bar.set_postfix(fps=f"{session_frames / max(session_s, 1e-9):.1f}",
                                    success=_fmt(row.get("train_success")), val=_fmt(row.get("eval_success")))
                    if stop.signal_name is not None and not final:
                        if c.frames > saved_frames:
                            self.checkpoint()
                            saved_frames = c.frames
                        bar.write(f"{stop.signal_name}: saved {self.run_dir / LAST_CHECKPOINT} at {c.frames} "
                                  "frames (continue with --resume)", file=sys.stderr)
                        raise RunStopped(f"stopped on {stop.signal_name} at {c.frames} frames")
        except RunStopped:  # a KeyboardInterrupt too, already said and saved
            raise
        except KeyboardInterrupt:
            # A second signal: consistent only between rounds whose row is written; otherwise
            # keep the last checkpoint.
            last = self.run_dir / LAST_CHECKPOINT
            if c.frames > saved_frames and not self.learning and self.logged_frames == c.frames:
                self.checkpoint()
                bar.write(f"interrupted: saved {last} at {c.frames} frames (continue with --resume)", file=sys.stderr)
            elif last.is_file():
                bar.write(f"interrupted: the round in progress is lost; {last} holds {saved_frames} frames "
                          "(continue with --resume)", file=sys.stderr)
            else:
                bar.write("interrupted before the first checkpoint: nothing to resume, the same command starts "
                          "the run again", file=sys.stderr)
            raise
        finally:
            self.watch = self.learner.watch = None
            bar.close()

    def _evaluate(self, row: dict[str, Any], bar: Any) -> None:
        """The periodic evaluation into ``row`` (a failure costs the curve a point, not the run)."""
        c, span = self.counters, Span(self.watch)
        try:
            row.update(self.evaluate(c.frames))
            self.last_eval_frames = c.frames
        except Exception as err:  # noqa: BLE001 - a curve point is not worth the run
            bar.write(f"warning: evaluation at {c.frames} frames failed, training goes on: "
                      f"{type(err).__name__}: {err}")
        seconds, paused = span.read()
        c.wall_s += seconds
        c.paused_s += paused
        c.next_eval = _next_threshold(c.frames, self.cfg.train.eval_every_frames)
        row["wall_s"], row["paused_s"] = c.wall_s, c.paused_s


def _fmt(value: float | None) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.2f}"
