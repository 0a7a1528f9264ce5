"""Where workers run: this machine's processes (``local``) or a Ray cluster (``ray``).

:class:`Backend` is the typed choice that ``objnav eval``, ``objnav train`` and
``objnav experiment`` pass down (``--backend``, ``--ray-address``); it changes where
episodes run, never what they compute, so it is not part of the config (results and
resumable folders do not depend on it). This module holds what the Ray evaluation
(:mod:`objnav.eval.ray_backend`) and the Ray training pool (:mod:`objnav.train.ray_pool`)
share: the lazy import of Ray with a one-line error, the session, the per-incarnation
worker seeds, and how a worker's files (houses, a checkpoint) reach it:

- every file is named by its absolute path on the driver, with its size and SHA-256;
- a worker first checks whether it sees those very files at those paths (a shared
  folder, or the same machine): then it reads them in place;
- otherwise (``data`` ``auto``), or always (``data`` ``object_store``), the driver puts
  each file into Ray's object store once and the worker writes its own files into a
  private temporary folder, at the same relative places. ``data`` ``shared`` never ships
  and fails with a clear error on a node that lacks the files.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import shutil
import tempfile
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from objnav.errors import UserError
from objnav.procs import parents_signals_blocked, signal_handlers_kept

RAY_INSTALL_HINT = "pip install 'objnav[ray]'"
# Evaluation worker processes of a table run, one per core of the 2-core machine it was sized for.
DEFAULT_EVAL_WORKERS = 2
# The help of the command line's --backend and --ray-address (train, eval, experiment).
BACKEND_HELP = "Where the workers run: local (this machine's processes) or ray (Ray actors; pip install 'objnav[ray]')."
RAY_ADDRESS_HELP = ("With --backend ray: auto (the cluster that `ray start` runs on this machine) or HOST:PORT of "
                    "its head node; default: start Ray on this machine alone.")
DEFAULT_MAX_RESTARTS = 3  # per worker, per run: a worker that keeps dying is a bug, not bad luck
DEFAULT_WORKER_CPUS = 1.0  # one torch thread and one Embree thread per worker (README "Many machines")
STAGING_PREFIX = "objnav-ray-data-"
HASH_CHUNK = 1 << 20
NAVGRID_SUFFIX = ".navgrid.npz"  # objnav.task.houses caches a house's grid beside its .glb
SIDECAR_SUFFIX = ".json"


class BackendError(UserError, ValueError):
    """A backend that cannot be used as asked (Ray missing, bad address); one line."""


class BackendKind(str, enum.Enum):
    LOCAL = "local"
    RAY = "ray"


class DataMode(str, enum.Enum):
    """How a Ray worker gets its houses: see the module docstring."""

    AUTO = "auto"
    SHARED = "shared"
    OBJECT_STORE = "object_store"


@dataclass(frozen=True)
class Backend:
    """Where workers run. ``address``: None starts a Ray on this machine (or joins the one
    this process already started); ``"auto"`` joins the cluster that ``ray start`` runs here;
    ``"HOST:PORT"`` joins that head node."""

    kind: BackendKind = BackendKind.LOCAL
    address: str | None = None
    data: DataMode = DataMode.AUTO
    max_restarts: int = DEFAULT_MAX_RESTARTS
    worker_cpus: float = DEFAULT_WORKER_CPUS

    @classmethod
    def parse(cls, kind: str, address: str | None = None, **kwargs: Any) -> "Backend":
        """From the command line's strings; bad values raise :class:`BackendError`."""
        try:
            backend_kind = BackendKind(kind)
        except ValueError:
            raise BackendError(f"--backend must be one of {', '.join(k.value for k in BackendKind)}, "
                               f"got '{kind}'") from None
        if address is not None and backend_kind is not BackendKind.RAY:
            raise BackendError("--ray-address needs --backend ray")
        backend = cls(backend_kind, address or None, **kwargs)
        backend.validate()
        if backend.is_ray:
            require_ray()  # now, before any work, rather than when the first worker starts
        return backend

    def validate(self) -> None:
        if self.max_restarts < 0:
            raise BackendError(f"backend max_restarts must be >= 0, got {self.max_restarts}")
        if self.worker_cpus <= 0:
            raise BackendError(f"backend worker_cpus must be > 0, got {self.worker_cpus}")

    @property
    def is_ray(self) -> bool:
        return self.kind is BackendKind.RAY


LOCAL = Backend()


def require_ray() -> Any:
    """The ``ray`` module, or a one-line :class:`BackendError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise BackendError(f"--backend ray needs Ray, which is not installed: {RAY_INSTALL_HINT}") from None
    return ray


def init_ray(ray: Any, address: str | None, **options: Any) -> None:
    """``ray.init``. A Ray started here (``address`` None) runs its head processes (GCS,
    raylet, ...) in this process's group, where a terminal's Ctrl-C and a scheduler's SIGTERM
    reach them too: they are born with both blocked, so they outlive such a signal and a
    training run can finish its round on them (:mod:`objnav.train.stop`). ``ray.shutdown``
    then ends them with SIGKILL a second after its SIGTERM (about 4 s more). The driver's
    own SIGTERM handler, which ``ray.init`` replaces, is put back (before a signal that came
    meanwhile is taken): an evaluation stopped by a scheduler then says what it kept, as
    without Ray, and shuts its Ray down."""
    with parents_signals_blocked() if address is None else nullcontext(), signal_handlers_kept():
        ray.init(address=address, include_dashboard=False, **options)


@contextmanager
def ray_session(backend: Backend) -> Iterator[Any]:
    """Ray, connected: joins a session this process already holds (left open), or starts or
    joins one as ``backend.address`` says (shut down again on exit)."""
    ray = require_ray()
    if ray.is_initialized():
        yield ray
        return
    try:
        init_ray(ray, backend.address, log_to_driver=True)
    except Exception as err:  # noqa: BLE001 - Ray raises plain Exception when its node does not start
        ray.shutdown()
        where = f"--ray-address {backend.address}: cannot connect to Ray" if backend.address else "cannot start Ray"
        raise BackendError(f"{where}: {err}") from err
    try:
        yield ray
    finally:
        ray.shutdown()


def check_capacity(ray: Any, workers: int, backend: Backend) -> None:
    """Refuse more workers than the cluster has CPUs for: Ray would wait for them forever."""
    have = float(ray.cluster_resources().get("CPU", 0.0))
    need = workers * backend.worker_cpus
    if need > have:
        raise BackendError(f"{workers} workers need {need:g} CPUs but the Ray cluster has {have:g}: "
                           "lower --workers (or train.workers), or add nodes with `ray start --address`")


def worker_seed(run_seed: int, worker: int, restarts: int) -> int:
    """Seed of one incarnation of a worker (its global generators before any episode).

    Episodes are seeded from their own identity (a stream draw, an episode key), so a unit
    that reruns after a restart repeats itself exactly; this seed only keeps two
    incarnations from ever sharing a random stream.
    """
    seq = np.random.SeedSequence([int(run_seed), int(worker), int(restarts)])
    return int(seq.generate_state(1, np.uint32)[0] >> 1)


def cpu_copy(value: Any) -> Any:
    """``value`` with every numpy array copied into writable memory of this process.

    Arrays that Ray hands back are read-only views of the object store, pinned as long as
    they live; the learners copy them (the replay) or wrap them (PPO), so they get copies.
    """
    if isinstance(value, np.ndarray):
        return np.array(value, copy=True)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.replace(value, **{f.name: cpu_copy(getattr(value, f.name))
                                             for f in dataclasses.fields(value) if f.init})
    if isinstance(value, list):
        return [cpu_copy(v) for v in value]
    if isinstance(value, dict):
        return {k: cpu_copy(v) for k, v in value.items()}
    return value


# ---------------------------------------------------------------- files to the workers
@dataclass(frozen=True)
class DataFile:
    """One file a worker needs, named by its absolute path on the driver."""

    path: str
    size: int
    sha256: str

    @classmethod
    def of(cls, path: Path) -> "DataFile":
        path = Path(path).resolve()
        h = hashlib.sha256()
        with open(path, "rb") as fh:
            for chunk in iter(lambda: fh.read(HASH_CHUNK), b""):
                h.update(chunk)
        return cls(str(path), path.stat().st_size, h.hexdigest())

    def present(self, check_hash: bool) -> bool:
        """Whether this machine sees this very file at this path."""
        path = Path(self.path)
        if not path.is_file() or path.stat().st_size != self.size:
            return False
        return not check_hash or DataFile.of(path).sha256 == self.sha256


def house_files(scenes_dir: Path, scene_ids: Sequence[str]) -> list[Path]:
    """The files of these houses: mesh, sidecar and the navigable-grid cache when present
    (and an HM3D-Semantics scene's semantic mesh, table and render mesh)."""
    from objnav.sim.hm3d import hm3d_files

    out: list[Path] = []
    for scene_id in sorted(set(scene_ids)):
        mesh = Path(scenes_dir) / scene_id
        for path in (mesh, mesh.with_suffix(SIDECAR_SUFFIX), mesh.with_name(mesh.stem + NAVGRID_SUFFIX)):
            if path.is_file() or path == mesh:  # a missing mesh fails below, naming it
                out.append(path)
        hm3d = hm3d_files(mesh)
        if hm3d is not None:
            out += [p for p in (hm3d.semantic_glb, hm3d.semantic_txt, hm3d.render) if p is not None and p not in out]
    return out


def describe(paths: Sequence[Path]) -> tuple[DataFile, ...]:
    """The driver's description of the files, for :class:`WorkerData` on a worker."""
    missing = [p for p in paths if not Path(p).is_file()]
    if missing:
        raise BackendError(f"{missing[0]}: file not found on the driver")
    return tuple(DataFile.of(p) for p in paths)


class WorkerData:
    """A worker's view of its files: in place, or staged from the object store."""

    def __init__(self, files: tuple[DataFile, ...], mode: DataMode) -> None:
        self.files, self.mode = files, mode
        self.staged: Path | None = None
        self.in_place = self._in_place(files)

    def _in_place(self, files: Sequence[DataFile]) -> bool:
        if self.mode is DataMode.SHARED:
            absent = [f.path for f in files if not f.present(check_hash=False)]
            if absent:
                import socket

                raise BackendError(f"{absent[0]}: not found on node {socket.gethostname()} (data mode 'shared'); "
                                   "put the dataset on a folder every node sees, or use data mode 'auto'")
        return self.mode is DataMode.SHARED or (
            self.mode is DataMode.AUTO and all(f.present(check_hash=True) for f in files))

    def needs(self) -> list[str]:
        """Paths the driver must send (all of them unless the files are read in place)."""
        return [] if self.in_place else [f.path for f in self.files]

    def add(self, files: Sequence[DataFile]) -> list[str]:
        """More files (houses of a share taken over from another worker): the paths to send."""
        new = tuple(f for f in files if f not in self.files)
        if not self.files:  # a worker that started with nothing decides now
            self.files, self.in_place = new, self._in_place(new)
            return self.needs()
        if self.in_place and not self._in_place(new):
            import socket

            raise BackendError(f"{new[0].path}: this node ({socket.gethostname()}) reads its first files in place "
                               "but does not see these; use data mode 'object_store'")
        self.files += new
        return [] if self.in_place else [f.path for f in new]

    def receive(self, path: str, data: bytes) -> None:
        """Write one shipped file into the private folder, checking it arrived whole."""
        want = next(f for f in self.files if f.path == path)
        if hashlib.sha256(data).hexdigest() != want.sha256:
            raise BackendError(f"{path}: the copy from the object store does not match the driver's file")
        if self.staged is None:
            self.staged = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX))
        dest = self.local(Path(path))
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_bytes(data)

    def local(self, path: Path) -> Path:
        """Where the driver's ``path`` (or a folder of it) lies for this worker."""
        path = Path(path).resolve()
        if self.in_place or self.staged is None:
            return path
        return self.staged / path.relative_to(path.anchor)

    def close(self) -> None:
        if self.staged is not None:
            shutil.rmtree(self.staged, ignore_errors=True)
            self.staged = None


class Shipper:
    """Driver side: puts each file into the object store once, for all workers that need it."""

    def __init__(self, ray: Any) -> None:
        self.ray = ray
        self.refs: dict[str, Any] = {}

    def ship(self, actor: Any, paths: Sequence[str]) -> None:
        """Send ``paths`` to ``actor`` (which has a ``receive(path, data)`` method); waits."""
        calls = []
        for path in paths:
            if path not in self.refs:
                self.refs[path] = self.ray.put(Path(path).read_bytes())
            calls.append(actor.receive.remote(path, self.refs[path]))
        self.ray.get(calls)
