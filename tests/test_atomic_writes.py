"""Writes that fail once their temporary exists: nothing already written is lost.

The project's rule (``objnav.fileio``): a file is written to a temporary beside it and
renamed over it, so a full disk or a failing writer leaves the target as it was and no
temporary behind. Here the failure comes mid-write, after the temporary was created and
partly filled, for text files and for ``torch.save`` checkpoints; and a training run
whose second ``last.pt`` fails keeps the first checkpoint and the replay file it names
(the replay is written first, ``last.pt`` replaced next, stale replays removed last).
"""

from __future__ import annotations

import errno
import os
from pathlib import Path
from typing import Any

import pytest
import torch

import objnav.train.checkpoint as train_checkpoint
import objnav.train.loop as train_loop
from objnav.checkpoints import atomic_save, read_checkpoint
from objnav.config import from_dict
from objnav.errors import OutputError
from objnav.fileio import TEMP_PATTERN, atomic_write_text
from objnav.train.api import train
from objnav.train.checkpoint import LAST_CHECKPOINT, load_replay
from objnav.train.drq_trainer import DrqLearner
from train_helpers import HALF, TRAIN_SPLIT, VAL_SPLIT, drq_config, train_kwargs

DATASET_SPLITS = [TRAIN_SPLIT, VAL_SPLIT]
pytestmark = pytest.mark.usefixtures("one_thread")

OLD_TEXT = "old"
NEW_TEXT = "x" * 100
FEW_BYTES = 3  # what the full disk still takes before it refuses
JUNK = b"\x80\x02 half a pickle"
# At most HALF frames a round (two streams of MAX_STEPS-step episodes), so at least two rounds,
# each checkpointed: the run's second last.pt is the one made to fail.
FRAMES = 2 * HALF
EVERY_ROUND = 1  # checkpoint_every_frames: every round passes the next threshold


def enospc() -> OSError:
    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def disk_fills_mid_write(monkeypatch: pytest.MonkeyPatch, folder: Path) -> list[Path]:
    """Each file under ``folder`` takes FEW_BYTES (one short write), then ENOSPC; returns the
    files written to, so a test can check the failure came once a temporary existed."""
    real_write = os.write
    written: list[Path] = []

    def write(fd: int, data: Any) -> int:
        try:
            path = Path(os.readlink(f"/proc/self/fd/{fd}"))
        except OSError:
            return real_write(fd, data)
        if path.parent != folder.resolve():
            return real_write(fd, data)
        if path in written:
            raise enospc()
        written.append(path)
        return real_write(fd, bytes(data[:FEW_BYTES]))

    monkeypatch.setattr(os, "write", write)
    return written


def test_a_text_write_that_fills_the_disk_keeps_the_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "notes.txt"
    target.write_text(OLD_TEXT)
    written = disk_fills_mid_write(monkeypatch, tmp_path)
    with pytest.raises(OutputError) as caught:
        atomic_write_text(target, NEW_TEXT)
    monkeypatch.undo()
    assert caught.value.file == str(target) and str(target) in str(caught.value)
    assert os.strerror(errno.ENOSPC) in str(caught.value)
    # The failure hit a temporary beside the target, partly written, never the target itself.
    assert len(written) == 1 and TEMP_PATTERN.match(written[0].name), written
    assert target.read_text() == OLD_TEXT
    assert sorted(tmp_path.iterdir()) == [target]


class FailingSave:
    """``torch.save`` that writes JUNK into the file it is given, then raises ``error``."""

    def __init__(self, error: BaseException) -> None:
        self.error = error
        self.files: list[Path] = []

    def __call__(self, obj: Any, f: Any, *args: Any, **kwargs: Any) -> None:
        if hasattr(f, "write"):
            self.files.append(Path(f.name))
            f.write(JUNK)
            f.flush()
        else:
            self.files.append(Path(f))
            Path(f).write_bytes(JUNK)
        raise self.error


@pytest.mark.parametrize(("error", "raised"), [(enospc(), OutputError), (RuntimeError("cannot pickle"), RuntimeError)],
                         ids=["disk-full", "writer-bug"])
def test_a_checkpoint_save_that_fails_keeps_the_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                         error: BaseException, raised: type) -> None:
    """A disk error becomes an OutputError naming the file; any other error goes up as it is."""
    target = tmp_path / LAST_CHECKPOINT
    atomic_save({"frames": 80, "weights": torch.arange(6.0)}, target)
    before = target.read_bytes()
    save = FailingSave(error)
    monkeypatch.setattr(torch, "save", save)
    with pytest.raises(raised) as caught:
        atomic_save({"frames": 160, "weights": torch.zeros(6)}, target)
    monkeypatch.undo()
    if raised is OutputError:
        assert caught.value.file == str(target) and str(target) in str(caught.value)
    assert len(save.files) == 1 and save.files[0].parent == tmp_path and TEMP_PATTERN.match(save.files[0].name)
    assert target.read_bytes() == before
    assert sorted(tmp_path.iterdir()) == [target]


def run_with_second_save_failing(module: Any, root: Path, run_dir: Path,
                                 monkeypatch: pytest.MonkeyPatch) -> tuple[list[tuple[Any, Path]], Any]:
    """A tiny DrQ run, a checkpoint (and replay file) every round, whose second call of
    ``module.atomic_save`` fails with ENOSPC; returns the calls (object, path) and the config."""
    cfg = drq_config(FRAMES, "train.eval_every_frames=0", f"train.checkpoint_every_frames={EVERY_ROUND}",
                     "train.save_replay=true")
    calls: list[tuple[Any, Path]] = []

    def second_save_fails(obj: Any, path: Path) -> None:
        calls.append((obj, Path(path)))
        if len(calls) == 2:
            raise enospc()
        atomic_save(obj, path)

    monkeypatch.setattr(module, "atomic_save", second_save_fails)
    with pytest.raises(OSError):
        train("drq", cfg, run_dir, plot=False, **train_kwargs(root))
    monkeypatch.undo()
    assert len(calls) == 2
    return calls, cfg


def assert_resumable_from_first_replay(run_dir: Path, cfg: Any, replay: Path) -> None:
    """last.pt names ``replay``, which exists and loads into a fresh learner's buffer."""
    ckpt = read_checkpoint(run_dir / LAST_CHECKPOINT)
    assert run_dir / ckpt.replay_file == replay and replay.is_file()
    learner = DrqLearner(from_dict(type(cfg), ckpt.config), ckpt.in_channels)
    load_replay(learner.replay, replay, ckpt.frames)
    assert learner.replay.writes > 0


def test_a_failed_last_checkpoint_keeps_the_previous_one_and_its_replay(root: Path, tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """The run's second last.pt fails: the first one and the replay file it names must survive."""
    calls, cfg = run_with_second_save_failing(train_loop, root, tmp_path, monkeypatch)
    (first, _), (second, _) = calls
    assert first["replay_file"] is not None and second["replay_file"] != first["replay_file"]
    assert read_checkpoint(tmp_path / LAST_CHECKPOINT).frames == first["counters"]["frames"] < second["counters"]["frames"]
    assert_resumable_from_first_replay(tmp_path, cfg, tmp_path / first["replay_file"])


def test_a_failed_replay_save_keeps_the_previous_checkpoint_and_its_replay(root: Path, tmp_path: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """The run's second replay file fails to write: last.pt must still be the first checkpoint,
    naming the first replay (a checkpoint written before its replay would name a missing file)."""
    calls, cfg = run_with_second_save_failing(train_checkpoint, root, tmp_path, monkeypatch)
    (_, first_replay), (_, second_replay) = calls
    assert not second_replay.exists()
    assert_resumable_from_first_replay(tmp_path, cfg, first_replay)
