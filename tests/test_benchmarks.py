"""Every benchmark script runs, at its smallest size, and prints the figures it promises.

BENCHMARKS.md's numbers come from these scripts; one that no longer runs (an API it calls
changed) is found here, not when a machine is booked for it: ``scaling.py`` was broken
twice that way. Only the output's shape is checked, never a time (speed is read from the
scripts' figures, not asserted). The scripts run in a fresh interpreter each, in a folder
of their own whose ``models`` is the checkout's, so the val split they build lands there
and not in the checkout's ``data/``.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Callable

import pytest

from objnav.task.config import DEFAULT_DATASET_ROOT
from objnav.task.dataset import ensure_dataset

REPO = Path(__file__).resolve().parents[1]
BENCHMARKS = REPO / "benchmarks"
SCRIPT_TIMEOUT_S = 600  # a wedged script fails the test instead of holding the suite
SHORT_EPISODE = "task.max_episode_steps=20"


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A working folder with the checkout's committed models and a built val split."""
    folder = tmp_path_factory.mktemp("bench")
    (folder / "models").symlink_to(REPO / "models", target_is_directory=True)
    ensure_dataset(folder / DEFAULT_DATASET_ROOT, "val", progress=False)
    return folder


def run_script(workdir: Path, name: str, *args: str) -> str:
    """The script's standard output; its error output in the failure message."""
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    done = subprocess.run([sys.executable, str(BENCHMARKS / name), *args], cwd=workdir, env=env,
                          capture_output=True, text=True, timeout=SCRIPT_TIMEOUT_S)
    assert done.returncode == 0, f"{name} {' '.join(args)} exited {done.returncode}:\n{done.stderr[-3000:]}"
    return done.stdout


def positive(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0


def check_sim(d: dict) -> None:
    assert d["triangles"] > 0 and set(d["resolutions"]) >= {"160x120", "640x480"}
    assert all(positive(r["steps_per_s"]) for r in d["env_steps_per_s"].values())
    assert all(positive(m["render_fps"]) for r in d["resolutions"].values() for m in r.values())


def check_noise(d: dict) -> None:
    assert set(d["depth"]) >= {"160x120"} and positive(d["motion"]["actuation_us"])


def check_planning(d: dict) -> None:
    assert "window+reuse (default)" in d["typical"] and positive(d["worst"]["recompute_full_map_ms"])


def check_mapping(d: dict) -> None:
    assert d["frames"] == 5 and positive(d["speed"][0]["ms_per_frame_median"])


def check_perception(d: dict) -> None:
    assert d["resolution"] == "160x120" and d["frames"] == 3 and positive(d["cpu_ms_median"])
    assert d["weights"].endswith("segmenter_cpu.pt")  # the committed weights, not a stand-in


def check_update(d: dict) -> None:
    row, = d["results"]
    assert row["profile"] == "cpu" and positive(row["ms_per_update"])


def check_cli_start(d: dict) -> None:
    assert positive(d["this checkout"]["median_cpu_s"])


def check_agent(d: dict) -> None:
    assert d["episodes"] == 1 and d["steps"] == 20 and d["perception"] == "learned"
    assert set(d["ms_per_step"]) == {"sim", "perception", "mapping", "policy", "planning", "other"}


def check_cadence(d: dict) -> None:
    assert {"fixed", "early"} <= set(d) and d["fixed"]["episodes"] == 1


def check_schedule(d: dict) -> None:
    assert d["replay"] and all(positive(row["fixed_2"]) and positive(row["shared_2"]) for row in d["replay"])


def check_band(d: dict) -> None:
    assert d["steps"] > 0 and {"window", "whole map"} >= set(d["rows"])


def check_train(d: dict) -> None:
    row, = d["results"]
    assert row["frames"] >= 100 and positive(row["frames_per_s"])


def check_scaling(d: dict) -> None:
    assert {(r["case"], r["backend"]) for r in d["results"]} == {(c, b) for c in ("eval", "train")
                                                                  for b in ("local", "ray")}
    assert set(d["overhead"]) == {"eval", "train"}
    probe = d["paper_probe"]  # the paper profile in a Ray actor, with its segmenter
    assert probe["obs_shape"] == [14, 240, 240] and probe["segmenter"].startswith("learned")
    assert positive(probe["worker_peak_rss_mib"]) and len(d["paper_estimate"]) == 2


CASES: list[tuple[str, tuple[str, ...], Callable[[dict], None]]] = [
    ("sim_speed.py", ("--seconds", "0.2"), check_sim),
    ("robot_noise.py", ("--frames", "2"), check_noise),
    ("planning.py", ("--episodes", "1", "--steps", "20"), check_planning),
    ("mapping.py", ("--threads", "1", "--repeats", "1", "--max-frames", "5", "--speed-only"), check_mapping),
    ("perception.py", ("--frames", "3"), check_perception),
    ("drq_update.py", ("--only", "cpu", "--cpu-reps", "2"), check_update),
    ("cli_start.py", ("--runs", "1"), check_cli_start),
    ("agent_speed.py", ("--episodes", "1", "--set", SHORT_EPISODE), check_agent),
    ("decision_cadence.py", ("--episodes", "1", "--set", SHORT_EPISODE), check_cadence),
    ("eval_schedule.py", ("--no-measure",), check_schedule),
    ("fmm_band.py", ("--episodes", "1"), check_band),
    ("train_speed.py", ("--frames", "100", "--cases", "drq:1", "--set", SHORT_EPISODE), check_train),
]


@pytest.mark.parametrize("name, args, check", CASES, ids=[c[0] for c in CASES])
def test_a_benchmark_prints_its_figures(workdir: Path, name: str, args: tuple[str, ...],
                                        check: Callable[[dict], None]) -> None:
    check(json.loads(run_script(workdir, name, "--json", *args)))


def test_the_training_profile_writes_its_numbers(workdir: Path) -> None:
    out = workdir / "profile.json"
    run_script(workdir, "train_profile.py", "--frames", "100", "--workers", "1", "--set", SHORT_EPISODE,
               "--json", str(out))
    numbers = json.loads(out.read_text())
    assert {"summary", "main"} <= set(numbers)


def test_the_ray_scaling_benchmark_runs_with_its_paper_probe(workdir: Path) -> None:
    pytest.importorskip("ray", reason="the Ray extra is not installed (pip install 'objnav[ray]')")
    out = run_script(workdir, "scaling.py", "--json", "--workers", "1", "--episodes-per-scene", "1",
                     "--frames", "60", "--max-steps", "10")
    check_scaling(json.loads(out))
