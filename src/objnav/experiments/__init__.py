"""The paper's tables as one command: ``objnav experiment table1|table2|table3``.

:mod:`.specs` says what each table trains and evaluates, :mod:`.runner` trains the runs
that are missing (resuming stopped ones) and evaluates every row on the same val episodes,
:mod:`.report` writes the table, the bar chart and the learning curves, :mod:`.status` says
where a table stands, and writes the table of the rows done so far, without running anything.
"""

from objnav.lazy import lazy_exports

__all__ = ["ExperimentError", "Part", "TABLES", "TableSpec", "run_table"]
# The runner brings torch, and the command line reads only the specs to build its help.
__getattr__, __dir__ = lazy_exports(__name__, {"ExperimentError": "runner", "run_table": "runner", "TABLES": "specs",
                                               "Part": "specs", "TableSpec": "specs"}, globals())
