"""The paper's tables as one command: ``objnav experiment table1|table2|table3``.

:mod:`.specs` says what each table trains and evaluates, :mod:`.runner` trains the runs
that are missing (resuming stopped ones) and evaluates every row on the same val episodes,
:mod:`.report` writes the table, the bar chart and the learning curves, :mod:`.status` says
where a table stands, and writes the table of the rows done so far, without running anything.
"""

from typing import Any

__all__ = ["ExperimentError", "Part", "TABLES", "TableSpec", "run_table"]
# name -> module, imported on first use: the runner brings torch, and the command line
# reads only the specs to build its help.
_LAZY = {"ExperimentError": "runner", "run_table": "runner", "TABLES": "specs", "Part": "specs", "TableSpec": "specs"}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
