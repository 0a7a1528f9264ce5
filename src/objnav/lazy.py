"""Packages that import their modules on first use (PEP 562), so that reading a light part
of a package (a config dataclass, a table spec) does not import its heavy parts (scipy,
torch): the command line builds its help from such parts, and every command starts with it.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable, Mapping


def lazy_exports(package: str, names: Mapping[str, str],
                 module_globals: Mapping[str, Any]) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """A module's ``__getattr__`` and ``__dir__`` for ``package``: each of ``names`` (name ->
    submodule) comes from its submodule, imported when the name is first read, and is listed
    by ``dir()`` (tab completion) beside the module's own ``module_globals``."""

    def __getattr__(name: str) -> Any:
        if name not in names:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{names[name]}"), name)

    def __dir__() -> list[str]:
        return sorted({*module_globals, *names})

    return __getattr__, __dir__
