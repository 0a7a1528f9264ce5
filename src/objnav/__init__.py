"""objnav: Object Goal Navigation with a semantic map, a DrQ long-term-goal policy and FMM.

Packages follow the pipeline, data flowing one way: ``sim`` -> ``task`` -> ``perception``
-> ``mapping`` -> ``planning`` -> ``agents`` -> ``eval`` -> ``train`` -> ``experiments``;
``cli`` on top; ``types``, ``embodiment``, ``config``, ``fileio`` and ``checkpoints`` are
foundations below them all (``lint-imports`` checks the order, see ``pyproject.toml``).
"""

__version__ = "0.1.0"
