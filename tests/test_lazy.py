"""Packages that import their modules on first use, and the command line that relies on them."""

from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = ("torch", "scipy", "skfmm", "trimesh", "matplotlib")


def test_building_the_command_line_imports_no_heavy_library() -> None:
    """Every command (and its --help, and a mistyped flag's error) starts by building the whole
    command line: it must not pay for torch or scipy before it runs anything."""
    code = ("import sys; import objnav.cli; "
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"imported while building the command line: {out.stdout.strip()}"


@pytest.mark.parametrize("package, name, module", [
    ("objnav.planning", "FMMPlanner", "objnav.planning.planner"),
    ("objnav.planning", "frontier_mask", "objnav.planning.frontier"),
    ("objnav.experiments", "TABLES", "objnav.experiments.specs"),
    ("objnav.experiments", "run_table", "objnav.experiments.runner"),
])
def test_a_lazy_name_is_its_modules_object_listed_and_a_wrong_one_is_an_attribute_error(
        package: str, name: str, module: str) -> None:
    import importlib

    pkg, mod = importlib.import_module(package), importlib.import_module(module)
    assert getattr(pkg, name) is getattr(mod, name)
    assert name in dir(pkg) and set(pkg.__all__) <= set(dir(pkg))
    with pytest.raises(AttributeError, match=f"module '{package}' has no attribute 'no_such_name'"):
        getattr(pkg, "no_such_name")
