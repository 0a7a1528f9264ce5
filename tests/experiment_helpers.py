"""What the experiment tests share: the tiny runs' frame budget and the PNG signature their
charts are checked by."""

from __future__ import annotations

FRAMES = 80  # one round of two 40-step episodes
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
