"""The Ray backend on a local Ray (2 CPUs): same results as the local backend, lost workers
replaced without losing or repeating work, files shipped when a worker does not see them.

One Ray session serves the whole module (starting Ray costs seconds). Skipped, with the
reason, when Ray is not installed.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch

from objnav.agents.drq import DrqAgent
from objnav.checkpoints import read_checkpoint
from objnav.eval.backend import Backend, BackendError, BackendKind, DataMode, WorkerData, describe, house_files, \
    init_ray, require_ray, worker_seed
from objnav.eval.harness import EPISODES_FILE, evaluate
from objnav.eval.plan import episode_seed, select_episodes
from objnav.eval.rollout import RegistryAgent, WorkerJob
from objnav.mapping.policy_maps import policy_channels
from objnav.task.dataset import SplitSpec, load_split
from objnav.train.api import resolve_config, train
from objnav.train.config import Config, load_config
from objnav.train.episodes import StreamState, stream_episodes, stream_houses
from objnav.train.metrics_log import read_metrics
from objnav.train.workers import InlinePool, WorkerSpec, WorkUnit
from failure_helpers import alive, children, signal_set
from train_helpers import tiny_config, train_kwargs

try:
    import ray
except ImportError:
    ray = None
needs_ray = pytest.mark.skipif(ray is None, reason="Ray is not installed (pip install 'objnav[ray]')")

# One split of two houses for evaluation and training alike (every house built costs seconds).
SPLIT = SplitSpec("raytiny", (900_201, 900_202), 5)
DATASET_SPLITS = [SPLIT]  # the conftest's ``root`` fixture builds them
pytestmark = pytest.mark.usefixtures("one_thread")
PER_SCENE = 5  # 2 houses x 5: the 10 episodes of the evaluation plan
EVAL_STEPS = 25
TRAIN_FRAMES = 200  # three rounds of two streams' 40-step episodes (fewer steps when one STOPs)
VOLATILE = ("seconds", "wall_s", "paused_s", "frames_per_s", "update_seconds")  # timings differ between runs
RAY = Backend(BackendKind.RAY)
INIT_ATTEMPTS = 2  # on a heavily loaded machine Ray's own start-up can time out once
KILL_WAIT_S = 60.0  # ray.kill is asynchronous: the victim waits here for its end


@pytest.fixture(scope="module")
def session():
    if ray is None:
        pytest.skip("Ray is not installed (pip install 'objnav[ray]')")
    for attempt in range(INIT_ATTEMPTS):
        try:
            init_ray(ray, None, num_cpus=2, log_to_driver=False)  # as the CLI starts a local Ray
            break
        except Exception:  # noqa: BLE001 - "node timed out during startup": Ray waits 30 s at most
            ray.shutdown()
            if attempt == INIT_ATTEMPTS - 1:
                raise
    # Actors unpickle this module's helpers by value (tests/ is not on a worker's path).
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield ray
    ray.shutdown()


def eval_config() -> Config:
    return load_config("cpu", None, [f"task.max_episode_steps={EVAL_STEPS}"])


def records(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / EPISODES_FILE).read_text().splitlines()]


def without(record: dict, keys=VOLATILE) -> dict:
    return {k: v for k, v in record.items() if k not in keys}


def by_key(recs: list[dict]) -> dict[tuple[str, str], dict]:
    return {(r["scene_id"], r["episode_id"]): without(r) for r in recs}


@pytest.fixture(scope="module")
def local_eval(root: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("eval_local")
    evaluate("random-goal", eval_config(), SPLIT, PER_SCENE, 1, out, root=root, progress=False, video=1)
    return out


def test_without_ray_the_backend_says_how_to_install_it(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # what `import ray` meets when it is not installed
    with pytest.raises(BackendError, match=r"objnav\[ray\]"):
        require_ray()
    with pytest.raises(BackendError, match=r"--backend ray needs Ray"):
        Backend.parse("ray")
    with pytest.raises(BackendError, match="--ray-address needs --backend ray"):
        Backend.parse("local", "auto")


def test_worker_seeds_differ_by_worker_and_restart() -> None:
    seeds = {worker_seed(0, w, r) for w in range(4) for r in range(4)}
    assert len(seeds) == 16 and all(0 <= s < 2 ** 31 for s in seeds)
    assert worker_seed(0, 1, 2) == worker_seed(0, 1, 2) != worker_seed(1, 1, 2)


@dataclass(frozen=True)
class KillOnce:
    """A registry agent whose actor is killed (``ray.kill``) at one episode, the first time."""

    inner: RegistryAgent
    victim_seed: int
    marker: str

    def __call__(self, cfg: Config, seed: int):
        context = ray.get_runtime_context()
        if seed == self.victim_seed and context.get_actor_id() is not None and not Path(self.marker).exists():
            Path(self.marker).write_text("killed")
            ray.kill(context.current_actor, no_restart=True)
            time.sleep(KILL_WAIT_S)
        return self.inner(cfg, seed)


@needs_ray
def test_eval_on_ray_equals_the_local_backend_though_a_worker_is_killed(session, root: Path, local_eval: Path,
                                                                         tmp_path: Path) -> None:
    cfg = eval_config()
    plan = select_episodes(load_split(root, SPLIT), PER_SCENE)
    victim = plan[1]  # worker 0's second episode: its first is logged by then, its third queued
    marker = tmp_path / "killed"
    factory = KillOnce(RegistryAgent("random-goal"), episode_seed(cfg.seed, victim), str(marker))
    out = tmp_path / "out"
    summary = evaluate("random-goal", cfg, SPLIT, PER_SCENE, 2, out, root=root, progress=False, video=1,
                       agent_factory=factory, backend=RAY)
    assert marker.exists()  # worker 0 was killed in the middle of an episode, and replaced
    local, remote = records(local_eval), records(out)
    keys = [(r["scene_id"], r["episode_id"]) for r in remote]
    assert len(keys) == len(set(keys)) == len(plan) == 2 * PER_SCENE == summary.episodes  # none twice, none lost
    assert by_key(remote) == by_key(local)  # every per-episode result, exactly
    assert summary.backend == "ray"
    videos = [sorted(p.name for p in (folder / "videos").iterdir()) for folder in (out, local_eval)]
    assert videos[0] == videos[1] and videos[0]


@needs_ray
def test_an_idle_ray_actor_takes_over_half_of_a_queue(session, root: Path, local_eval: Path) -> None:
    """Worker 1 starts with no episodes: whatever it runs it took over from worker 0."""
    from objnav.eval.ray_backend import RayEvaluation

    cfg = eval_config()
    plan = select_episodes(load_split(root, SPLIT), PER_SCENE)
    keys = [(ep.scene_id, ep.episode_id) for ep in plan]
    jobs = [WorkerJob(cfg, root, SPLIT, keys, cfg.seed, RegistryAgent("random-goal"), worker_id=0, episodes=plan),
            WorkerJob(cfg, root, SPLIT, [], cfg.seed, RegistryAgent("random-goal"), worker_id=1, episodes=[])]
    run = RayEvaluation(session, jobs, RAY)
    try:
        remote = list(run.records(None))
    finally:
        run.close()
    taken = run.jobs[1].episodes or []
    assert len(plan) // 2 - 1 <= len(taken) < len(plan)  # the back half of worker 0's queue, at least once
    assert {(ep.scene_id, ep.episode_id) for ep in taken} <= set(keys[2:])  # worker 0 starts with 2 in flight
    got = [(r["scene_id"], r["episode_id"]) for r in remote]
    assert sorted(got) == sorted(keys)  # each once, none lost
    assert by_key(remote) == by_key(records(local_eval))


def unit_setup(root: Path):
    cfg = resolve_config(tiny_config("task.max_episode_steps=15"), "drq")
    channels = policy_channels(cfg.mapping)
    houses = stream_houses([SPLIT.house_name(s) for s in SPLIT.house_seeds], 2)
    spec = WorkerSpec(cfg, "drq", channels, root / "scenes", stream_episodes(load_split(root, SPLIT), houses))
    weights = DrqAgent(cfg.drq, channels, seed=1)
    state = {"encoder": weights.encoder.state_dict(), "actor": weights.actor.state_dict()}
    units = [WorkUnit(s, StreamState.start(s, len(spec.stream_episodes[s]), 0), 1, state, random_decisions=1)
             for s in range(2)]
    return spec, units


def assert_same_results(a, b) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.stream == y.stream and x.frames == y.frames and x.stream_state == y.stream_state
        assert len(x.episodes) == len(y.episodes)
        for p, q in zip(x.episodes, y.episodes):
            assert p.stats.episode_id == q.stats.episode_id
            for name in ("obs", "actions", "rewards", "random", "decision_steps", "values"):
                np.testing.assert_array_equal(getattr(p, name), getattr(q, name))


@needs_ray
def test_killed_training_actor_reruns_its_unit(session, root: Path) -> None:
    from objnav.train.ray_pool import RayPool

    spec, units = unit_setup(root)
    inline = InlinePool(spec)
    try:
        for unit in units:
            inline.submit(unit)
        expected = inline.gather()
    finally:
        inline.close()
    pool = RayPool(spec, 1, RAY)  # one actor for both streams: one actor start fewer
    try:
        for unit in units:
            pool.submit(unit)
        ray.kill(pool.actors[0], no_restart=True)  # while it runs the first unit
        got = pool.gather()
        assert pool.restarts == [1]
        assert_same_results(got, expected)  # each unit's episodes once, as if nothing happened
        assert all(ep.obs.flags.writeable for res in got for ep in res.episodes)  # copied out of the store
    finally:
        pool.close()


def test_worker_data_ships_what_a_worker_does_not_see(root: Path, tmp_path: Path) -> None:
    scene_ids = sorted({ep.scene_id for ep in load_split(root, SPLIT)})[:1]
    files = describe(house_files(root / "scenes", scene_ids))
    assert {Path(f.path).suffix for f in files} == {".glb", ".json", ".npz"}
    assert WorkerData(files, DataMode.AUTO).needs() == []  # same machine: read in place
    shipped = WorkerData(files, DataMode.OBJECT_STORE)
    try:
        assert shipped.needs() == [f.path for f in files]
        for f in files:
            shipped.receive(f.path, Path(f.path).read_bytes())
        scenes = shipped.local(root / "scenes")
        assert scenes != (root / "scenes").resolve()
        for sid in scene_ids:
            assert (scenes / sid).read_bytes() == (root / "scenes" / sid).read_bytes()
        with pytest.raises(BackendError, match="does not match"):
            shipped.receive(files[0].path, b"not the file")
    finally:
        shipped.close()
    moved = [type(f)(str(tmp_path / "elsewhere.glb"), f.size, f.sha256) for f in files]
    assert WorkerData(tuple(moved), DataMode.AUTO).needs() == [f.path for f in moved]
    # A worker that takes over another's houses: one that started with nothing decides then.
    assert WorkerData((), DataMode.AUTO).add(files) == []
    assert WorkerData((), DataMode.AUTO).add(moved) == [f.path for f in moved]
    grown = WorkerData(files[:1], DataMode.OBJECT_STORE)
    assert grown.add(files) == [f.path for f in files[1:]]  # only what it lacks
    with pytest.raises(BackendError, match="reads its first files in place"):
        WorkerData(files, DataMode.AUTO).add(moved)
    with pytest.raises(BackendError, match="not found on node"):
        WorkerData(tuple(moved), DataMode.SHARED)


@needs_ray
def test_training_on_ray_equals_the_local_backend(session, root: Path, tmp_path: Path) -> None:
    cfg = tiny_config(f"train.total_frames={TRAIN_FRAMES}", "drq.seed_decisions=4", "train.eval_every_frames=0")
    kwargs = {**train_kwargs(root), "train_split": SPLIT}
    local = train("drq", cfg, tmp_path / "local", **kwargs)
    remote = train("drq", cfg, tmp_path / "ray", backend=RAY, **kwargs)
    assert local.frames == remote.frames >= TRAIN_FRAMES and local.updates == remote.updates > 0
    rows = [[without(r) for r in read_metrics(tmp_path / name / "metrics.csv")] for name in ("local", "ray")]
    assert rows[0] == rows[1]
    a, b = (read_checkpoint(tmp_path / name / "last.pt").learner for name in ("local", "ray"))
    for net in ("encoder", "critic", "actor"):
        assert all(torch.equal(a[net][k], b[net][k]) for k in a[net])  # the same weights, bit for bit


@needs_ray
def test_more_workers_than_cluster_cpus_is_a_clear_error(session, root: Path, tmp_path: Path) -> None:
    with pytest.raises(BackendError, match="3 workers need 3 CPUs but the Ray cluster has 2"):
        evaluate("random-goal", eval_config(), SPLIT, 2, 3, tmp_path, root=root, progress=False, backend=RAY)


@pytest.mark.parametrize("command", ["eval --agent random", "train --agent drq", "experiment table1"])
def test_cli_backend_options_give_one_line_errors(command: str, tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from objnav.cli import app

    runner = CliRunner()
    base = command.split() + ["--out", str(tmp_path / "out")]
    bad = runner.invoke(app, base + ["--backend", "spark"])
    assert bad.exit_code == 2 and "--backend must be one of local, ray, got 'spark'" in bad.output
    stray = runner.invoke(app, base + ["--ray-address", "auto"])
    assert stray.exit_code == 2 and "--ray-address needs --backend ray" in stray.output
    assert not (tmp_path / "out").exists()  # refused before anything was written


PARENTS = {signal.SIGINT, signal.SIGTERM}
RAY_HEAD = {"gcs_server", "raylet"}  # the head processes every Ray task goes through
SIGNAL_SETTLE_S = 2.0  # long enough for a process to die of a signal it does not block


@needs_ray
def test_a_stop_signal_to_the_group_leaves_a_ray_started_here_running(session) -> None:
    """A terminal's Ctrl-C or a scheduler's SIGTERM reaches the whole process group, and a Ray
    that the run started has its head there: unblocked, the GCS died of SIGTERM (the run then
    saved its round but waited 60 s on the dead GCS and exited 1, not 130). Blocked, Ray
    still runs tasks after both."""
    head = {pid: name for pid, name in children(os.getpid()).items() if name in RAY_HEAD}
    assert set(head.values()) == RAY_HEAD, children(os.getpid())
    # Checked first: unblocked, the signals below end this process too (a driver whose
    # raylet dies exits at once), with no assertion to read.
    blocked = {head[pid]: sorted(signal.Signals(s).name for s in signal_set(pid, "SigBlk") & PARENTS)
               for pid in head}
    assert blocked == {name: ["SIGINT", "SIGTERM"] for name in RAY_HEAD}, blocked
    for pid in head:
        os.kill(pid, signal.SIGTERM)
        os.kill(pid, signal.SIGINT)
    time.sleep(SIGNAL_SETTLE_S)
    assert all(alive(pid) for pid in head), {head[p]: alive(p) for p in head}

    @ray.remote
    def one() -> int:
        return 1

    assert ray.get(one.remote(), timeout=KILL_WAIT_S) == 1
