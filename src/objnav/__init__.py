"""objnav: Object Goal Navigation with a semantic map, a DrQ long-term-goal policy and FMM.

Packages follow the pipeline, data flowing one way: ``sim`` -> ``task`` -> ``perception``
-> ``mapping`` -> ``planning`` -> ``agents`` -> ``train`` / ``eval``; ``cli`` on top.
"""

__version__ = "0.1.0"
