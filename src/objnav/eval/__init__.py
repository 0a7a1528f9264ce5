"""Evaluation: paired episodes in worker processes, resumable logs, summaries with 95% CIs,
Markdown comparison tables and episode videos.

The library entry points are :func:`evaluate` and :func:`compare_table`; ``objnav eval``
is a thin layer over them (:mod:`objnav.cli.eval`). Submodules are imported on use, so
importing this package stays cheap.
"""

from __future__ import annotations

from typing import Any

__all__ = ["EvalError", "EvalSummary", "MetricStat", "compare_table", "evaluate", "load_summary", "select_episodes"]

_WHERE = {
    "EvalError": "objnav.eval.plan",
    "select_episodes": "objnav.eval.plan",
    "compare_table": "objnav.eval.results",
    "EvalSummary": "objnav.eval.summary",
    "MetricStat": "objnav.eval.summary",
    "load_summary": "objnav.eval.summary",
    "evaluate": "objnav.eval.harness",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'objnav.eval' has no attribute '{name}'")
