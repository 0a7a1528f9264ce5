"""Where a result came from: the git commit of the code and the machine that ran it.

Summaries carry both so a number in the README can be traced to the code and hardware
that produced it (and timings are never compared across machines by mistake).
"""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path
from typing import Any

GIT_TIMEOUT_S = 10.0
PACKAGE_DIR = Path(__file__).resolve().parents[1]


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(PACKAGE_DIR), *args], capture_output=True, text=True,
                             timeout=GIT_TIMEOUT_S, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def git_commit() -> dict[str, Any]:
    """``{"git_commit": sha or None, "git_dirty": bool or None}`` of the installed package's checkout."""
    sha = _git("rev-parse", "HEAD")
    if not sha:
        return {"git_commit": None, "git_dirty": None}
    status = _git("status", "--porcelain", "--untracked-files=no", "--", str(PACKAGE_DIR))
    return {"git_commit": sha, "git_dirty": None if status is None else bool(status)}


def short_commit() -> str:
    """The short SHA of HEAD for benchmark printouts, or "unknown" outside a checkout."""
    return _git("rev-parse", "--short", "HEAD") or "unknown"


def machine_info() -> dict[str, Any]:
    """Host, OS, CPU, core count and library versions of this process."""
    import numpy
    import torch

    return {
        "hostname": platform.node(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "torch": torch.__version__,
    }
