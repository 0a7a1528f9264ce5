"""Atomic, byte-deterministic file writing, shared by every stage.

Nothing already written may be lost to a crash or a full disk: every file is written to a
temporary file in the same folder and renamed over its target. Dataset files must also
be reproducible: same inputs give byte-identical files (a dataset built twice is the same dataset), so
gzip headers carry mtime 0 and no file name, JSON has a fixed key order, and ``.npz``
archives get a fixed timestamp instead of numpy's current time.
"""

from __future__ import annotations

import gzip
import io
import json
import os
import tempfile
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

GZIP_LEVEL = 6
# zip timestamps cannot be earlier than 1980; any fixed value makes archives reproducible.
ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)
FILE_MODE = 0o644  # mkstemp makes 0600 files; results and scenes are meant to be shared


@contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed over ``path``.

    For writers that want a file name (``torch.save``, ``imageio``, ``savefig``). The
    temporary name keeps the target's suffix so format detection by extension works.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: Path | str, data: bytes) -> None:
    """Write ``data`` to a temporary file in the same folder, then rename it over ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: Path | str, text: str) -> None:
    """UTF-8 text, atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def json_bytes(obj: Any, gz: bool) -> bytes:
    """Compact JSON (insertion key order), gzipped deterministically when ``gz``."""
    raw = json.dumps(obj, separators=(",", ":"), allow_nan=False).encode("utf-8")
    return gzip.compress(raw, compresslevel=GZIP_LEVEL, mtime=0) if gz else raw


def write_json(path: Path | str, obj: Any) -> None:
    """Atomically write JSON, gzipped when the name ends in ``.gz``."""
    path = Path(path)
    atomic_write_bytes(path, json_bytes(obj, gz=path.name.endswith(".gz")))


def read_json(path: Path | str) -> Any:
    """Read a JSON or JSON.gz file (raises OSError / ValueError for the caller to wrap)."""
    path = Path(path)
    data = path.read_bytes()
    if path.name.endswith(".gz"):
        data = gzip.decompress(data)
    return json.loads(data.decode("utf-8"))


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An ``.npz`` archive (readable by ``np.load``) with fixed timestamps and member order."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name in sorted(arrays):
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asarray(arrays[name]), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


def write_npz(path: Path | str, arrays: dict[str, np.ndarray]) -> None:
    atomic_write_bytes(path, npz_bytes(arrays))
