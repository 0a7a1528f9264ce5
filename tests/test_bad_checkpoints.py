"""Damaged checkpoints, policy files and run logs: one ``error:`` line naming the file and the
field, exit status 2, no traceback, and every file already written keeps its bytes.

One tiny real training run (and the policy file exported from it) is shared by the module;
each test copies what it damages. The commands run through the console script's ``app``
(typer's runner, as in ``test_failures.py``).
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path
from typing import Any, Callable

import pytest
import torch

from failure_helpers import digest, error_line, eval_args, invoke, train_args, val_root
from objnav.checkpoints import COUNTER_TYPES, LATER_COUNTERS, CheckpointError, read_checkpoint, read_policy
from objnav.train.checkpoint import LAST_CHECKPOINT
from objnav.train.loop import Counters
from objnav.train.metrics_log import COLUMNS, METRICS_FILE, read_metrics

FRAMES = 20  # the shared run's budget: one round
MORE = 60  # what a resume asks for
RUN_EXTRA = ("train.houses=1",)
# The shared run's map geometry, for an evaluation that reaches the weights.
EVAL_MAPPING = ["mapping.global_cells=240", "mapping.local_cells=120", "mapping.recenter_margin_cells=20"]


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    return val_root(tmp_path_factory)


@pytest.fixture(scope="module")
def run(root: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("bad_checkpoints") / "run"
    outcome = invoke(train_args(root, out, *RUN_EXTRA, frames=FRAMES))
    assert outcome.exit_code == 0, outcome.output
    return out


@pytest.fixture(scope="module")
def policy(run: Path) -> Path:
    out = run.parent / "policy.pt"
    outcome = invoke(["export", "--checkpoint", str(run / LAST_CHECKPOINT), "--out", str(out)])
    assert outcome.exit_code == 0, outcome.output
    return out


@pytest.fixture
def own_run(run: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(run, tmp_path / "run"))


def damage(path: Path, change: Callable[[dict[str, Any]], Any]) -> Path:
    """Apply ``change`` to the file's payload and save it back (as a careless script would)."""
    payload = torch.load(path, map_location="cpu", weights_only=True)
    change(payload)
    torch.save(payload, path)
    return path


def refused(outcome, path: Path, field: str | None = None) -> str:
    """Exit 2 with one ``error:`` line that names ``path`` (and ``field``); no traceback."""
    assert outcome.exit_code == 2, outcome.output
    line = error_line(outcome)
    assert str(path) in line, line
    if field is not None:
        assert f"'{field}'" in line, line
    return line


def resume_args(root: Path, run: Path, frames: int = MORE) -> list[str]:
    """``train --resume`` with the config stored in ``last.pt`` (``--frames`` extends it)."""
    return ["train", "--agent", "drq", "--out", str(run), "--resume", "--frames", str(frames), "--root", str(root),
            "--quiet", "--no-tensorboard"]


def first_tensor(state: dict[str, Any]) -> str:
    return next(iter(state))


# ---------------------------------------------------------------- export (defect 1)
def test_export_never_replaces_a_training_checkpoint(own_run: Path, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    last = own_run / LAST_CHECKPOINT
    link = tmp_path / "link.pt"
    link.symlink_to(last)
    other = Path(shutil.copy(last, tmp_path / "other.pt"))  # another run's checkpoint
    before, other_bytes = digest(own_run), other.read_bytes()
    for out in (last, link, tmp_path / ".." / tmp_path.name / "run" / LAST_CHECKPOINT):
        line = refused(invoke(["export", "--checkpoint", str(last), "--out", str(out)]), out)
        assert "is the checkpoint read" in line, line
    monkeypatch.chdir(own_run)
    line = refused(invoke(["export", "--checkpoint", LAST_CHECKPOINT, "--out", f"./{LAST_CHECKPOINT}"]),
                   Path(LAST_CHECKPOINT))
    assert "is the checkpoint read" in line
    line = refused(invoke(["export", "--checkpoint", LAST_CHECKPOINT, "--out", str(other)]), other)
    assert "holds a training checkpoint" in line, line
    assert digest(own_run) == before and other.read_bytes() == other_bytes
    assert read_checkpoint(last).frames == FRAMES  # still resumable
    # A policy file (or any file that is no objnav checkpoint) is replaced, as before.
    shipped = tmp_path / "policy.pt"
    shipped.write_bytes(b"not a checkpoint")
    for _ in range(2):
        assert invoke(["export", "--checkpoint", LAST_CHECKPOINT, "--out", str(shipped)]).exit_code == 0
    assert read_policy(shipped).frames == FRAMES


# ---------------------------------------------------------------- checkpoint fields (defects 2, 4, 7)
def _pop(key: str) -> Callable[[dict[str, Any]], Any]:
    section, name = key.split(".")
    return lambda p: p[section].pop(name)


FIELD_DAMAGES = [
    ("counters.frames", _pop("counters.frames")),
    ("counters.rounds", _pop("counters.rounds")),
    ("counters.frames", lambda p: p["counters"].update(frames="20")),
    ("counters.decisions", lambda p: p["counters"].update(decisions=4.5)),
    ("counters.wall_s", lambda p: p["counters"].update(wall_s=float("nan"))),
    ("counters.episodes", lambda p: p["counters"].update(episodes=-1)),
    ("counters.bogus", lambda p: p["counters"].update(bogus=1)),
    ("counters", lambda p: p.update(counters=[20, 2])),
    ("streams", lambda p: p.update(streams="oops")),
    ("streams", lambda p: p.update(streams=[])),
    ("streams[0]", lambda p: p.update(streams=[1])),
    ("streams", lambda p: p["streams"].append(dict(p["streams"][0]))),  # two streams, train.workers 1
    ("streams[0].cursor", lambda p: p["streams"][0].pop("cursor")),
    ("streams[0].order[0]", lambda p: p["streams"][0].update(order=["a"])),
    ("streams[0].rng", lambda p: p["streams"][0].update(rng="x")),
    ("in_channels", lambda p: p.update(in_channels="abc")),
    ("in_channels", lambda p: p.update(in_channels=True)),
    ("kind", lambda p: p.update(kind="ppo")),
    ("config", lambda p: p.update(config="nope")),
    ("learner", lambda p: p.update(learner=torch.zeros(3))),
    ("learner.actor", lambda p: p["learner"].pop("actor")),
    ("learner_extra", lambda p: p.update(learner_extra=[1])),
    ("learner_extra.version", lambda p: p["learner_extra"].pop("version")),
    ("learner_extra.update_seconds", lambda p: p["learner_extra"].update(update_seconds="0")),
    ("acting.state.actor", lambda p: p["acting"]["state"].pop("actor")),
    ("recent[0]", lambda p: p.update(recent=["x"])),
    ("houses[0]", lambda p: p.update(houses=[7])),
    ("last_eval_frames", lambda p: p.update(last_eval_frames="never")),
    ("rng", lambda p: p.update(rng=3)),
    ("acting.version", lambda p: p["acting"].update(version="v")),
    ("replay_file", lambda p: p.update(replay_file=5)),
]


@pytest.mark.parametrize("field, change", FIELD_DAMAGES, ids=[f"{f}-{i}" for i, (f, _) in enumerate(FIELD_DAMAGES)])
def test_resume_refuses_a_checkpoint_field_of_the_wrong_kind(field: str, change, root: Path, own_run: Path) -> None:
    """Without ``counters.frames`` the run used to start again at frame 0 and drop its rows;
    ``streams`` of text failed as a TypeError traceback."""
    last = damage(own_run / LAST_CHECKPOINT, change)
    before = digest(own_run)
    refused(invoke(resume_args(root, own_run)), last, field)
    assert digest(own_run) == before


def test_export_and_eval_refuse_a_damaged_training_checkpoint(root: Path, own_run: Path, tmp_path: Path) -> None:
    last = damage(own_run / LAST_CHECKPOINT, lambda p: p.update(in_channels="abc"))
    out = tmp_path / "policy.pt"
    refused(invoke(["export", "--checkpoint", str(last), "--out", str(out)]), last, "in_channels")
    assert not out.exists()
    evaluation = tmp_path / "eval"
    refused(invoke(eval_args(root, evaluation, "--agent", "drq", "--checkpoint", str(last))), last, "in_channels")
    assert digest(evaluation) is None


# ---------------------------------------------------------------- weights that do not fit (defect 3)
def _reshape_actor(p: dict[str, Any]) -> None:
    name = first_tensor(p["learner"]["actor"])
    p["learner"]["actor"][name] = torch.zeros(3, 3)


LEARNER_DAMAGES = [
    ("learner.critic.", lambda p: p["config"]["drq"].update(hidden_dim=48)),  # the weights are 32 wide
    ("learner.actor.", _reshape_actor),
    ("acting.state.actor.", lambda p: p["acting"]["state"].update(actor={
        k: torch.zeros(2) for k in p["acting"]["state"]["actor"]})),
    ("learner", lambda p: p["learner"].update(in_channels=99)),  # fits the networks, fails in load_state_dict
    ("learner", lambda p: p["learner"]["actor_opt"].update(param_groups=[])),
    ("recent[0]", lambda p: p.update(recent=[{"episode_id": "e"}])),
    ("rng", lambda p: p.update(rng={"python": 1})),
]


@pytest.mark.parametrize("field, change", LEARNER_DAMAGES, ids=[f"{f}-{i}" for i, (f, _) in enumerate(LEARNER_DAMAGES)])
def test_resume_refuses_weights_that_do_not_fit_the_stored_config(field: str, change, root: Path,
                                                                  own_run: Path) -> None:
    last = damage(own_run / LAST_CHECKPOINT, change)
    before = digest(own_run)
    line = refused(invoke(resume_args(root, own_run)), last)
    assert f"field '{field}" in line, line
    if field.endswith("."):
        assert "has shape" in line and "the stored config builds" in line, line
    assert digest(own_run) == before


# ---------------------------------------------------------------- policy files (defects 5, 6, 7, 3)
def _wrong_shape(p: dict[str, Any]) -> None:
    actor = p["policy_state"]["actor"]
    actor[first_tensor(actor)] = torch.zeros(5, 5)


POLICY_DAMAGES = [
    ("policy_state", lambda p: p.update(policy_state=torch.zeros(3))),
    ("policy_state.actor", lambda p: p["policy_state"].pop("actor")),
    ("policy_state.encoder", lambda p: p["policy_state"].update(encoder="weights")),
    ("config", lambda p: p.update(config="nope")),
    ("in_channels", lambda p: p.update(in_channels="abc")),
    ("kind", lambda p: p.update(kind=["drq"])),
    ("policy_state.actor.", _wrong_shape),
]


@pytest.mark.parametrize("field, change", POLICY_DAMAGES, ids=[f for f, _ in POLICY_DAMAGES])
def test_eval_refuses_a_policy_file_of_the_wrong_kind(field: str, change, root: Path, policy: Path,
                                                     tmp_path: Path) -> None:
    bad = damage(Path(shutil.copy(policy, tmp_path / "policy.pt")), change)
    data = bad.read_bytes()
    out = tmp_path / "eval"
    line = refused(invoke(eval_args(root, out, "--agent", "drq", "--checkpoint", str(bad), *EVAL_MAPPING)), bad)
    assert f"'{field}" in line, line
    assert digest(out) is None and bad.read_bytes() == data


def test_a_policy_config_section_of_the_wrong_kind_names_it(policy: Path, tmp_path: Path) -> None:
    from objnav.agents.learned import factory_from_checkpoint

    bad = damage(Path(shutil.copy(policy, tmp_path / "policy.pt")), lambda p: p["config"].update(drq=3))
    with pytest.raises(CheckpointError, match=r"policy\.pt: field 'config\.drq' is a int, not a mapping"):
        factory_from_checkpoint("drq", bad).policy()


# ---------------------------------------------------------------- a folder for a file (defect 8)
def test_a_folder_is_not_called_missing(root: Path, own_run: Path, tmp_path: Path) -> None:
    from objnav.agents.learned import factory_from_checkpoint

    folder = tmp_path / "exdir"
    folder.mkdir()
    out = tmp_path / "policy.pt"
    line = refused(invoke(["export", "--checkpoint", str(folder), "--out", str(out)]), folder)
    assert line == f"error: {folder}: a folder, not a checkpoint file" and not out.exists()
    with pytest.raises(CheckpointError, match="a folder, not a checkpoint file"):
        factory_from_checkpoint("drq", folder)
    evaluated = tmp_path / "eval"
    line = refused(invoke(["eval", "--agent", "drq", "--checkpoint", str(folder), "--out", str(evaluated),
                           "--root", str(root)]), folder)
    assert line == f"error: {folder}: a folder, not a checkpoint file" and not evaluated.exists()
    last = own_run / LAST_CHECKPOINT
    last.unlink()
    last.mkdir()
    before = digest(own_run)
    for args in (resume_args(root, own_run), train_args(root, own_run, *RUN_EXTRA, "--resume", frames=MORE)):
        assert refused(invoke(args), last) == f"error: {last}: a folder, not a checkpoint file"
    assert digest(own_run) == before


# ---------------------------------------------------------------- metrics.csv (defects 9, 10)
LONG_FIELD = 200_000  # over csv's field size limit (131072): a csv.Error


@pytest.mark.parametrize("content, where", [
    (b"\x00\xffgarbage,1,2\nx\n", "line 1 is not UTF-8"),
    (",".join(COLUMNS).encode() + b"\n20,4\n" + b"20,\xe9\n", "line 3 is not UTF-8"),
    (",".join(COLUMNS).encode() + b"\n" + b"x" * LONG_FIELD + b"\n", "line 2 is not CSV"),
    (",".join(COLUMNS).encode() + b"\nmany,4\n", "line 2 is not a metrics row"),
], ids=["binary", "latin1-row", "huge-field", "text-value"])
def test_a_failed_resume_writes_nothing(content: bytes, where: str, root: Path, own_run: Path) -> None:
    """config.yaml was rewritten (total_frames 20 -> 60) before metrics.csv failed to read."""
    metrics = own_run / METRICS_FILE
    metrics.write_bytes(content)
    before = digest(own_run)
    line = refused(invoke(resume_args(root, own_run)), metrics)
    assert where in line, line
    assert digest(own_run) == before


def test_status_names_a_metrics_csv_that_is_not_text(run: Path, tmp_path: Path) -> None:
    runs, results = tmp_path / "runs", tmp_path / "results"
    drq = runs / "cpu" / "drq"
    drq.mkdir(parents=True)
    shutil.copy(run / LAST_CHECKPOINT, drq / LAST_CHECKPOINT)
    (drq / METRICS_FILE).write_bytes(b"\x00\xffgarbage,1,2\nx\n")
    before = digest(runs)
    outcome = invoke(["experiment", "table1", "--status", "--runs", str(runs), "--out", str(results),
                      "--root", str(tmp_path / "no_dataset")])
    assert refused(outcome, drq / METRICS_FILE) == (f"error: {drq / METRICS_FILE}: line 1 is not UTF-8 text "
                                                    "(byte 0xff): not a metrics.csv written by objnav")
    assert digest(runs) == before and not results.exists()


# ---------------------------------------------------------------- checkpoints of older commits
def test_the_counter_schema_is_the_loops() -> None:
    fields = {f.name: f.type for f in dataclasses.fields(Counters)}
    assert list(fields) == list(COUNTER_TYPES)
    assert all(fields[k] == COUNTER_TYPES[k].__name__ for k in fields), fields
    assert set(LATER_COUNTERS) <= set(fields)


def test_a_checkpoint_of_an_older_commit_still_resumes(root: Path, own_run: Path) -> None:
    """Before collect_s and paused_s were counted, and before ``acting`` kept its decisions."""
    last = own_run / LAST_CHECKPOINT

    def older(p: dict[str, Any]) -> None:
        for key in LATER_COUNTERS:
            p["counters"].pop(key)
        if p.get("acting") is not None:
            p["acting"].pop("decisions", None)

    damage(last, older)
    ckpt = read_checkpoint(last)
    assert ckpt.frames == FRAMES and all(ckpt.counters[k] == 0.0 for k in LATER_COUNTERS)
    rows = read_metrics(own_run / METRICS_FILE)
    outcome = invoke(resume_args(root, own_run, frames=2 * FRAMES))
    assert outcome.exit_code == 0, outcome.output
    resumed = read_metrics(own_run / METRICS_FILE)
    assert resumed[: len(rows)] == rows and resumed[-1]["frames"] >= 2 * FRAMES
    assert read_checkpoint(last).frames == resumed[-1]["frames"]
