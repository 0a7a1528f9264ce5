"""What the failure tests share: a real val split, the CLI, folder digests and the README table.

Each failure test runs a command through the CLI entry point and checks its outcome against
its row of the README's reliability table (:func:`expect`): the table is the specification,
the tests prove the CLI prints it, so the docs cannot drift from the code.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from typer.testing import CliRunner

from objnav.cli import app
from objnav.task.dataset import build_dataset

README = Path(__file__).resolve().parents[1] / "README.md"
TABLE_HEADING = "### Failure table"
CLI_SPLIT = "val"  # the CLI takes the default splits only: the real val split (5 houses, ~10 s to build)
EVAL_FAST = ["task.max_episode_steps=5", "sim.width=160", "sim.height=120"]
# A drq run of a few frames on one val house (the learner's sizes of tests/train_helpers.py).
TRAIN_FAST = [
    "sim.width=160", "sim.height=120", "task.max_episode_steps=20", "embodiment.decision_interval=10",
    "mapping.global_cells=240", "mapping.local_cells=120",
    "mapping.recenter_margin_cells=20", "drq.crop_size=26", "drq.input_size=30", "drq.shift_pad=2",
    "drq.hidden_dim=32", "drq.feature_dim=8", "drq.batch_size=4", "drq.replay_capacity=200",
    f"train.train_split={CLI_SPLIT}", "train.eval_every_frames=0", "train.save_replay=false",
]
PROCESS_START_S = 180.0  # spawned workers import torch: slow on a busy 2-core machine
# A worker notices its parent's death within a second once it runs, but one killed while
# still importing only gets there after its imports: allow for a slow start-up.
GONE_S = PROCESS_START_S


def val_root(tmp_path_factory) -> Path:
    """The val split, built once per session (a second call finds it complete)."""
    root = tmp_path_factory.getbasetemp() / "failures_dataset" / "objnav_v1"
    build_dataset(root, [CLI_SPLIT], progress=False)
    return root


def copy_root(root: Path, dest: Path) -> Path:
    """A private copy of the dataset, for a test that damages it."""
    shutil.copytree(root, dest)
    return dest


def eval_args(root: Path, out: Path, *extra: str, episodes: int = 1) -> list[str]:
    return ["eval", "--agent", "random", "--root", str(root), "--out", str(out), "--episodes-per-scene",
            str(episodes), "--quiet", *extra, *EVAL_FAST]


def train_args(root: Path, out: Path, *extra: str, frames: int = 20, workers: int = 1) -> list[str]:
    return ["train", "--agent", "drq", "--root", str(root), "--out", str(out), "--quiet", "--no-tensorboard",
            "--frames", str(frames), "--workers", str(workers), *extra, *TRAIN_FAST]


@dataclass
class Outcome:
    exit_code: int
    stderr: str
    output: str


def invoke(args: list[str]) -> Outcome:
    """Run the CLI in this process (typer's runner, the same ``app`` as the console script)."""
    result = CliRunner().invoke(app, args)
    return Outcome(result.exit_code, result.stderr, result.output)


def run_cli(args: list[str], timeout: float = 600.0) -> Outcome:
    """Run ``python -m objnav.cli`` as its own process (for worker and kill cases)."""
    proc = subprocess.run([sys.executable, "-m", "objnav.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env=os.environ.copy())
    return Outcome(proc.returncode, proc.stderr, proc.stdout + proc.stderr)


def start_cli(args: list[str], own_group: bool = False) -> subprocess.Popen:
    """``own_group``: in a process group of its own, as a terminal's job (for signals to the group)."""
    return subprocess.Popen([sys.executable, "-m", "objnav.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=os.environ.copy(), start_new_session=own_group)


def digest(folder: Path) -> dict[str, str] | None:
    """Every file under ``folder`` with its SHA-256 (None: no folder)."""
    if not folder.exists():
        return None
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


# ---------------------------------------------------------------- processes (Linux /proc)
def _stat(pid: int) -> list[str] | None:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text[text.rindex(")") + 2:].split()  # fields after the command name: state, ppid, ...


def children(pid: int) -> dict[int, str]:
    """The child processes of ``pid``, with their names (``/proc/<child>/comm``)."""
    found = {}
    for entry in Path("/proc").iterdir():
        stat = _stat(int(entry.name)) if entry.name.isdigit() else None
        if stat is not None and int(stat[1]) == pid:
            try:
                found[int(entry.name)] = (entry / "comm").read_text().strip()
            except OSError:
                continue
    return found


def descendants(pid: int) -> list[int]:
    """Every process started by ``pid``, its children's children included."""
    found, todo = [], [pid]
    while todo:
        kids = list(children(todo.pop()))
        found += kids
        todo += kids
    return sorted(found)


def workers_of(pid: int) -> list[int]:
    """Worker processes (spawned by multiprocessing, its resource tracker left out) of ``pid``."""
    out = []
    for child in children(pid):
        try:
            cmdline = Path(f"/proc/{child}/cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        if b"multiprocessing" in cmdline and b"resource_tracker" not in cmdline:
            out.append(child)
    return sorted(out)


def _started(pid: int) -> bool:
    """Whether a spawned worker has loaded torch: by then it has read its start-up data from
    the parent's pipe, so killing the parent can no longer cut that read short (an
    EOFError traceback in multiprocessing's spawn_main, not objnav's behaviour)."""
    try:
        return "libtorch" in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


def wait_for_workers(proc: subprocess.Popen, count: int) -> list[int]:
    deadline = time.monotonic() + PROCESS_START_S
    while time.monotonic() < deadline:
        found = workers_of(proc.pid)
        if len(found) >= count and all(_started(p) for p in found):
            return found
        if proc.poll() is not None:
            raise AssertionError(f"the command ended before its workers started: {proc.communicate()}")
        time.sleep(0.2)
    raise AssertionError(f"{count} workers did not start within {PROCESS_START_S} s")


def signal_set(pid: int, field: str) -> set[int]:
    """The signals in ``/proc/<pid>/status``'s ``field`` (SigIgn: ignored, SigCgt: handled)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            mask = int(line.split()[1], 16)
            return {s for s in range(1, 65) if mask >> (s - 1) & 1}
    raise AssertionError(f"/proc/{pid}/status has no {field}")


def wait_for(condition, what: str, seconds: float = PROCESS_START_S) -> None:
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {seconds} s")
        time.sleep(0.1)


def alive(pid: int) -> bool:
    stat = _stat(pid)
    return stat is not None and stat[0] not in ("Z", "X")


def wait_gone(pids: list[int], seconds: float = GONE_S) -> list[int]:
    """The ``pids`` still alive after ``seconds`` (zombies count as gone)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and any(alive(p) for p in pids):
        time.sleep(0.2)
    return [p for p in pids if alive(p)]


# ---------------------------------------------------------------- the README table
@dataclass(frozen=True)
class Row:
    case: str
    bad_input: str
    command: str
    message: str
    exit_code: str
    files_left: str


def readme_rows() -> dict[str, Row]:
    """The rows of the README's failure table, by case name."""
    text = README.read_text()
    table = text[text.index(TABLE_HEADING):].split("\n\n")[1]
    rows = {}
    for line in table.splitlines()[2:]:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        case, bad, command, message, code, files = cells
        rows[case.strip("`")] = Row(case.strip("`"), bad, command, message.strip("`"), code, files)
    return rows


NO_MESSAGE = "—"  # a row whose command prints no error (it succeeds, or is killed)
PLACEHOLDERS = {"<n>": r"-?\d+", "<id>": r"[^']+", "<pid>": r"\d+", "…": r".*"}


def message_pattern(template: str, paths: dict[str, Path]) -> re.Pattern:
    """A README message as a regex: ``<out>``-like names are the test's paths, ``<n>`` a number."""
    pattern = re.escape(template)
    for name, path in paths.items():
        pattern = pattern.replace(re.escape(f"<{name}>"), re.escape(str(path)))
    for name, regex in PLACEHOLDERS.items():
        pattern = pattern.replace(re.escape(name), regex)
    return re.compile(pattern)


def error_line(outcome: Outcome) -> str:
    """The one ``error:`` line of a failed command (nothing else on stderr but warnings)."""
    assert "Traceback" not in outcome.output, outcome.output
    errors = [line for line in outcome.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1, outcome.stderr
    assert "weights_only" not in outcome.output
    return errors[0]


def expect(case: str, outcome: Outcome, files_left: str, **paths: Path) -> None:
    """``outcome`` is what README's row ``case`` says: exit code, message, files left."""
    row = readme_rows()[case]
    assert str(outcome.exit_code) == row.exit_code.split()[0], (outcome.exit_code, outcome.output)
    assert files_left == row.files_left, (case, files_left, row.files_left)
    if row.message == NO_MESSAGE:
        assert "Traceback" not in outcome.output, outcome.output
        if outcome.exit_code == 0:
            assert "error:" not in outcome.stderr, outcome.stderr
        return
    line = error_line(outcome)
    assert message_pattern(row.message, paths).fullmatch(line), (case, line, row.message)
