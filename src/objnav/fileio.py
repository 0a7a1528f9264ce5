"""Atomic, byte-deterministic file writing, shared by every stage.

Nothing already written may be lost to a crash or a full disk: every file is written to a
temporary file in the same folder and renamed over its target. Dataset files must also
be reproducible: same inputs give byte-identical files (a dataset built twice is the same dataset), so
gzip headers carry mtime 0 and no file name, JSON has a fixed key order, and ``.npz``
archives get a fixed timestamp instead of numpy's current time.

A write that fails (no permission, a full disk) raises :class:`objnav.errors.OutputError`
naming the file, with the target untouched and the temporary removed. A temporary left by
a killed process is swept by the next run that holds the folder's :func:`folder_lock`.
"""

from __future__ import annotations

import fcntl
import gzip
import io
import json
import os
import re
import tempfile
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from objnav.errors import OutputError, output_error

GZIP_LEVEL = 6
# zip timestamps cannot be earlier than 1980; any fixed value makes archives reproducible.
ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)
FILE_MODE = 0o644  # mkstemp makes 0600 files; results and scenes are meant to be shared
TEMP_MARK = ".tmp"
# ".<stem>.<mkstemp's 8 random characters>.tmp<suffix>": what temp_file makes, nothing else.
TEMP_PATTERN = re.compile(r"^\..*\.[A-Za-z0-9_]{8}\.tmp(\.[^/]*)?$")


def temp_file(path: Path, suffix: str | None = None) -> tuple[int, Path]:
    """A new temporary file beside ``path`` (its descriptor and name); swept if left behind."""
    suffix = path.suffix if suffix is None else suffix
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f"{TEMP_MARK}{suffix}", dir=path.parent)
    except OSError as err:
        raise output_error(path, err) from err
    return fd, Path(tmp)


def sweep_temp_files(folder: Path | str) -> list[Path]:
    """Delete the temporaries killed writers left under ``folder`` (hold its lock first)."""
    swept = []
    for path in sorted(Path(folder).rglob(".*")):
        if TEMP_PATTERN.match(path.name) and path.is_file():
            path.unlink(missing_ok=True)
            swept.append(path)
    return swept


@contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed over ``path``.

    For writers that want a file name (``torch.save``, ``imageio``, ``savefig``). The
    temporary name keeps the target's suffix so format detection by extension works.
    """
    path = Path(path)
    fd, tmp = temp_file(path)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise output_error(path, err) from err
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_all(fd: int, data: bytes) -> None:
    """``os.write`` until all of ``data`` is written (a pipe or signal may cut a write short)."""
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def atomic_write_bytes(path: Path | str, data: bytes) -> None:
    """Write ``data`` to a temporary file in the same folder, then rename it over ``path``."""
    with atomic_path(path) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_TRUNC)
        try:
            write_all(fd, data)
        finally:
            os.close(fd)


def append_bytes(path: Path | str, data: bytes, hint: str) -> None:
    """Append ``data`` with one ``write`` on an ``O_APPEND`` descriptor (a line is never split
    between two writers); a failed or short write is an :class:`OutputError` with ``hint``."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, FILE_MODE)
        try:
            written = os.write(fd, data)
        finally:
            os.close(fd)
    except OSError as err:
        raise output_error(path, err, hint) from err
    if written != len(data):
        raise OutputError(f"{path}: short write ({written} of {len(data)} bytes); {hint}", file=path)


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


LOCK_FILE = ".objnav.lock"
PROC_LOCKS = "/proc/locks"  # Linux: every held lock, with its holder's pid and file


@contextmanager
def folder_lock(folder: Path | str) -> Iterator[Path]:
    """Hold ``folder`` for one run: a second run into it is refused naming the holder's pid.

    The lock is an ``flock`` on ``folder/.objnav.lock`` (the holder's pid inside, for the
    message): the kernel drops it when the holder dies, however it dies, so a lock file a
    killed run left behind is simply taken over. Temporaries that killed writers left in the
    folder are swept once it is held. On release the lock file goes, and so does the folder
    when this call created it and nothing was written into it.
    """
    folder = Path(folder)
    created = not folder.exists()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise output_error(folder, err, "nothing was written", action="create the output folder") from err
    lock = folder / LOCK_FILE
    fd = _take_lock(folder, lock)
    try:
        sweep_temp_files(folder)
        yield folder
    finally:
        lock.unlink(missing_ok=True)
        os.close(fd)  # after the unlink: a waiting process then finds the file gone and retries
        if created:
            try:
                folder.rmdir()  # only when empty
            except OSError:
                pass


def lock_holder(folder: Path | str) -> int | None:
    """The pid of the process that holds ``folder``'s lock, or None; takes no lock itself.

    For reports (``objnav experiment --status``) that must not get in a run's way. On Linux
    the kernel's table of held locks (``/proc/locks``) is matched against the lock file's
    device and inode, so a file a killed run left behind reads as free. Elsewhere the pid
    inside the file is asked whether it is alive.
    """
    lock = Path(folder) / LOCK_FILE
    try:
        info = lock.stat()
        text = lock.read_text("ascii", errors="replace").strip()
    except OSError:
        return None
    try:
        table = Path(PROC_LOCKS).read_text("ascii")
    except OSError:
        table = None
    if table is not None:
        # "1: FLOCK ADVISORY WRITE <pid> <major>:<minor>:<inode> 0 EOF"; "->" lines are waiters.
        wanted = f"{os.major(info.st_dev):02x}:{os.minor(info.st_dev):02x}:{info.st_ino}"
        for fields in (line.split() for line in table.splitlines() if "->" not in line):
            if len(fields) >= 6 and fields[1] == "FLOCK" and fields[5] == wanted:
                return int(fields[4])
        return None
    try:
        pid = int(text)
        os.kill(pid, 0)
    except (ValueError, ProcessLookupError):
        return None
    except PermissionError:
        pass  # alive, someone else's
    return pid


def _take_lock(folder: Path, lock: Path) -> int:
    """A descriptor of ``lock`` holding its exclusive flock, our pid written inside."""
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, FILE_MODE)
        except OSError as err:
            raise output_error(lock, err, "nothing was written", action="lock the output folder") from err
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 64).decode("ascii", "replace").strip() or "?"
            os.close(fd)
            raise OutputError(f"{folder} is in use by process {holder} (lock {lock}); wait for that run to end "
                              "or choose another output folder", file=lock) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if not same:  # the holder released (unlinked) it between our open and flock: again
            os.close(fd)
            continue
        try:
            os.ftruncate(fd, 0)
            write_all(fd, f"{os.getpid()}\n".encode("ascii"))
        except OSError as err:
            lock.unlink(missing_ok=True)
            os.close(fd)
            raise output_error(lock, err, "nothing was written", action="lock the output folder") from err
        return fd
