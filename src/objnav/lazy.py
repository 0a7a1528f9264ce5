"""Packages that import their modules on first use (PEP 562), so that reading a light part
of a package (a config dataclass, a table spec) does not import its heavy parts (scipy,
torch): the command line builds its help from such parts, and every command starts with it.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable, Mapping


def lazy_exports(package: str, names: Mapping[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` for ``package`` giving each of ``names`` (name -> submodule)
    from its submodule, imported when the name is first read."""

    def __getattr__(name: str) -> Any:
        if name not in names:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{names[name]}"), name)

    return __getattr__
