"""Fixtures shared by the test modules.

``root``: a built dataset of the splits the module names in ``DATASET_SPLITS`` (a list of
:class:`~objnav.task.dataset.SplitSpec`). Datasets are built once per session and set of
splits, so modules that ask for the same splits share one (tests only read it).
``one_thread``: one torch thread per test, as the trainer's learner and workers use (a
shared 2-core machine); a module opts in with ``pytestmark = pytest.mark.usefixtures("one_thread")``.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import torch

from objnav.task.dataset import SplitSpec, build_dataset

_DATASETS: dict[tuple[SplitSpec, ...], Path] = {}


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
