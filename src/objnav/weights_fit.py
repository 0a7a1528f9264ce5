"""Where stored weights do not fit the networks their config builds: the first tensor that differs.

A resumed run (``last.pt``) and a learned agent (a policy file) build their networks from the
stored config, then load the stored tensors; a file edited or written by other code can hold
tensors of other shapes. Checked before ``load_state_dict``, the error names that tensor (torch's
own lists every tensor, one a line).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from objnav.checkpoints import CheckpointError
from objnav.stored import shown


def first_mismatch(expected: Any, given: Any, prefix: str) -> tuple[str, str] | None:
    """(field, what differs) where the state ``given`` (read from a file) first differs from
    ``expected`` (what the stored config builds) in a tensor's place or shape, e.g.
    ("learner.actor.trunk.0.weight", "has shape (32, 16) in the file, the stored config builds
    (48, 16)"); None where every tensor of ``expected`` has its match. Keys that only
    ``given`` has are left to ``load_state_dict``."""
    if isinstance(expected, dict):
        if not isinstance(given, dict):
            return prefix, f"is {shown(given)}, not a mapping"
        for key, value in expected.items():
            if key in given:
                found = first_mismatch(value, given[key], f"{prefix}.{key}")
                if found:
                    return found
            elif torch.is_tensor(value) or (isinstance(value, dict) and value):
                return f"{prefix}.{key}", "is missing"
    elif torch.is_tensor(expected):
        if not torch.is_tensor(given):
            return prefix, f"is {shown(given)}, not a tensor"
        if tuple(given.shape) != tuple(expected.shape):
            return prefix, (f"has shape {tuple(given.shape)} in the file, the stored config builds "
                            f"{tuple(expected.shape)}")
    return None


def mismatch_error(path: Path | str, expected: Any, given: Any, prefix: str) -> CheckpointError | None:
    """:func:`first_mismatch` as the error to raise (None: the tensors fit)."""
    found = first_mismatch(expected, given, prefix)
    if found is None:
        return None
    where, problem = found
    return CheckpointError(f"{path}: the weights do not fit the stored config: field '{where}' {problem}",
                           file=path, field=where)


def load_error_line(err: BaseException) -> str:
    """The first line of a ``load_state_dict`` error (torch's lists every tensor, one a line)."""
    lines = [line.strip().rstrip(":") for line in str(err).splitlines() if line.strip()] or ["(no message)"]
    return f"{type(err).__name__}: {': '.join(lines[:2] if lines[0].startswith('Error(s) in loading') else lines[:1])}"
