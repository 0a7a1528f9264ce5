"""Training the learned long-term-goal policies: DrQ (the paper) and SemExp's PPO baseline.

Both learn in one pipeline -- same map input, same reward, same frame budget -- from
decisions of the modular agent in the train houses (:mod:`objnav.train.rollout`), run by
a worker pool (:mod:`objnav.train.workers`), handed out by a schedule
(:mod:`objnav.train.schedule`) and driven by one loop (:mod:`objnav.train.loop`). Entry points: :func:`train` (``objnav train``) and
:func:`plot_learning_curve`. Submodules are imported on use, so importing this package
(and its torch-free :mod:`objnav.train.config`) stays cheap.
"""

from __future__ import annotations

from typing import Any

__all__ = ["TrainError", "TrainResult", "plot_learning_curve", "train"]

_WHERE = {
    "TrainError": "objnav.train.api",
    "TrainResult": "objnav.train.api",
    "train": "objnav.train.api",
    "plot_learning_curve": "objnav.train.curve",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'objnav.train' has no attribute '{name}'")
