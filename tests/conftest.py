"""Fixtures shared by the test modules.

``root``: a built dataset of the splits the module names in ``DATASET_SPLITS`` (a list of
:class:`~objnav.task.dataset.SplitSpec`). Datasets are built once per session and set of
splits, so modules that ask for the same splits share one (tests only read it).
``one_thread``: one torch thread per test, as the trainer's learner and workers use (a
shared 2-core machine); a module opts in with ``pytestmark = pytest.mark.usefixtures("one_thread")``.

``make test`` runs the modules on one process per core (pytest-xdist, ``--dist loadfile``:
a module's tests stay on one process, so its fixtures are built once). The slowest modules
are collected first, so that the processes take them at the start and finish together
instead of one waiting alone for a long module picked up last.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import torch

from objnav.task.dataset import SplitSpec, build_dataset

_DATASETS: dict[tuple[SplitSpec, ...], Path] = {}
# Slowest first (their summed test time, `pytest --durations=0`, 2026-12-24: 134, 124, 84,
# 74, 57, 41, 36 s of a 735 s suite). A scheduling hint only: an outdated list costs time,
# never a result.
SLOWEST_MODULES = ("test_benchmarks", "test_ray", "test_failures_procs", "test_train_schedule", "test_experiments",
                   "test_user_cli", "test_user_scenes", "test_train")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Move the :data:`SLOWEST_MODULES`' tests to the front (a stable sort: every other order kept)."""
    rank = {name: i for i, name in enumerate(SLOWEST_MODULES)}
    items.sort(key=lambda item: rank.get(item.module.__name__ if item.module else "", len(rank)))


@pytest.fixture(scope="module")
def root(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The dataset of the module's ``DATASET_SPLITS`` (read-only for tests)."""
    splits = tuple(getattr(request.module, "DATASET_SPLITS", ()))
    if not splits:
        raise RuntimeError(f"{request.module.__name__} uses the 'root' fixture but names no DATASET_SPLITS")
    if splits not in _DATASETS:
        path = tmp_path_factory.mktemp("dataset") / "objnav_v1"
        build_dataset(path, list(splits), progress=False)
        _DATASETS[splits] = path
    return _DATASETS[splits]


@pytest.fixture
def one_thread() -> Iterator[None]:
    """One torch thread for the test, the previous count restored after it."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
