"""Torch devices named in settings (``train.device``, ``perception.train.device``).

A name is checked when its config is validated (a typo is a config error), and whether
this machine's torch can use it is checked before a run starts: a CPU-only torch asked for
``cuda`` would otherwise fail deep inside the first network built, as a traceback.
"""

from __future__ import annotations

import re

DEVICE_PATTERN = re.compile(r"cpu|cuda(:\d+)?|mps")
DEVICE_CHOICES = "cpu, cuda, cuda:N or mps"


def check_device_name(field: str, value: str) -> None:
    """Raise ``ValueError`` naming ``field`` unless ``value`` is a device name objnav knows."""
    if not DEVICE_PATTERN.fullmatch(value):
        raise ValueError(f"{field} must be {DEVICE_CHOICES}, got '{value}'")


def device_unavailable(device: str) -> str | None:
    """Why this machine's torch cannot use ``device`` (None: it can)."""
    import torch

    kind, _, index = device.partition(":")
    if kind == "cuda":
        if torch.version.cuda is None:
            return "this torch is a CPU-only build (install a CUDA build of torch for a GPU)"
        count = torch.cuda.device_count()
        if count == 0:
            return f"no CUDA GPU is visible to torch (a CUDA {torch.version.cuda} build)"
        if index and int(index) >= count:
            return f"this machine has {count} CUDA GPU(s), cuda:0 to cuda:{count - 1}"
    if kind == "mps" and not torch.backends.mps.is_available():
        return "MPS (an Apple GPU) is not available to this torch"
    return None


def require_device(field: str, device: str) -> None:
    """Raise ``ValueError`` naming ``field`` when this machine's torch cannot use ``device``."""
    why = device_unavailable(device)
    if why is not None:
        raise ValueError(f"{field} '{device}': {why}; use {field}=cpu")
