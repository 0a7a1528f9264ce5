"""RGB-D, semantic and instance rendering of a :class:`~objnav.sim.scene.Scene` with Embree.

One first-hit ray per pixel (embreex, one thread). Everything that does not depend on the
pose is done once: camera-frame rays per resolution, and per-face tables (shaded colour with
texture-noise levels, semantic id, instance id) indexed by Embree's ``primID``. Each table
has one extra row at the end for misses, so ``primID == -1`` indexes it without a branch.
Per frame the work is: set the origin, one (3 x 3) @ (3 x N) matmul for the directions,
the ray cast, a clip for depth and a few table lookups.

Camera convention (shared with mapping, see :func:`camera_to_world`): camera frame x right,
y down, z forward (as :meth:`CameraIntrinsics.pixel_rays`); the camera sits at
``(x, y, floor_height + camera_height)`` facing heading ``yaw`` (CCW from +x, Z up) and
pitched down by ``tilt_deg``. A world point is ``position + R @ (depth * ray)``.

A :class:`Renderer` keeps scratch buffers, so use one per thread. It pickles (the Embree
scene is dropped and rebuilt on first use), so it can be sent to worker processes.
"""

from __future__ import annotations

import ctypes
import functools
import math
import platform
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import as_strided
from embreex import mesh_construction, rtcore_scene

from objnav.sim.config import DEPTH_MAX_M, DEPTH_MIN_M, RGB_NOISE_STD, SimConfig
from objnav.sim.lighting import AMBIENT, LIGHT_DIRECTION, Lighting
from objnav.sim.scene import Scene
from objnav.sim.textures import COORD_OFFSET_M, HORIZONTAL_FLAG, PATTERN_BITS, PATTERN_CELLS, TEXELS_PER_M, TextureMap
from objnav.types import CameraIntrinsics

# Shading: colour = face_colour * texture gain * intensity * (ambient + (1 - ambient) |n . l|),
# with the scene's own :class:`~objnav.sim.lighting.Lighting` (defaults re-exported here).
DIFFUSE = 1.0 - AMBIENT
BACKGROUND_RGB: tuple[int, int, int] = (0, 0, 0)  # misses, as Habitat renders the void

# Textures (objnav.sim.textures): a hit's planar texture coordinates pick a texel of its
# face's pattern, whose brightness level selects one of ``levels`` shades of the face. The
# colour table holds every (face, level) pair, capped at MAX_COLOR_TABLE_ROWS rows so huge
# scans keep a bounded table (with fewer, coarser levels).
TEXTURE_LEVELS = 31  # gains 0.55 .. 1.3 in steps of 0.025, so 1.0 is a level
MIN_TEXTURE_LEVELS = 4
MAX_COLOR_TABLE_ROWS = 1 << 22
# glibc mallopt parameters and the values tune_malloc_for_frames sets (the mmap threshold
# cannot exceed 32 MiB on 64-bit glibc).
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 << 20
TRIM_THRESHOLD_BYTES = 128 << 20


@dataclass
class Frame:
    """One rendered view.

    ``depth`` is metric z-depth (along the optical axis, not ray length) clipped to the
    depth range; a miss reads the far limit. ``semantic`` / ``instance`` label every hit,
    also beyond the far limit (as Habitat's semantic sensor does); 0 means no hit.
    """

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres
    semantic: np.ndarray  # (H, W) uint8 category ids, 0 = void
    instance: np.ndarray  # (H, W) int32 instance ids, 0 = no hit


def camera_to_world(yaw: float, tilt_deg: float = 0.0) -> np.ndarray:
    """Rotation (3 x 3, float64) taking camera-frame vectors (x right, y down, z forward) to world.

    Columns are the camera's right, down and forward axes in the world (Z up): forward is
    ``(cos yaw cos t, sin yaw cos t, -sin t)`` for tilt ``t`` (positive looks down).
    """
    t = math.radians(tilt_deg)
    cy, sy, ct, st = math.cos(yaw), math.sin(yaw), math.cos(t), math.sin(t)
    right = (sy, -cy, 0.0)
    down = (-cy * st, -sy * st, -ct)
    forward = (cy * ct, sy * ct, -st)
    return np.array([right, down, forward], dtype=np.float64).T


def texture_seed(scene: Scene) -> int:
    """The per-house seed of texture patterns and noise: the same house always looks the same."""
    return zlib.crc32(scene.name.encode("utf-8"))


def build_embree_scene(scene: Scene) -> rtcore_scene.EmbreeScene:
    """An Embree scene of ``scene``'s triangles; triangle ``i`` comes back as ``primID == i``."""
    embree = rtcore_scene.EmbreeScene()
    mesh_construction.TriangleMesh(embree, scene.vertices, scene.faces)
    return embree


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals (F x 3, float64); degenerate triangles get a zero normal."""
    tri = vertices[faces].astype(np.float64)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


def lambert_factors(normals: np.ndarray, lighting: Lighting | None = None) -> np.ndarray:
    """Two-sided Lambertian brightness per face (the default light: AMBIENT + DIFFUSE * |n . l|)."""
    return (lighting or Lighting()).factors(normals)


@functools.cache
def tune_malloc_for_frames() -> bool:
    """Keep freed frame-sized buffers in the heap instead of returning them to the OS.

    Embree's per-call result arrays and the frame images are megabytes each; with glibc's
    default (dynamic) thresholds they are unmapped or trimmed after every frame and
    faulted in again on the next (thousands of page faults per 640x480 frame). This raises
    the mmap and trim thresholds for the whole process (at most TRIM_THRESHOLD_BYTES of
    freed memory stay mapped). Opt-in, because it is process-wide: call it once in a
    process (e.g. an env worker) that renders large frames. Returns whether it applied
    (glibc only).
    """
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    return bool(libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(
        libc.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES)
    )


class _RayCache:
    """Pose-independent per-resolution data and scratch buffers.

    Scratch buffers matter for speed: fresh multi-megabyte temporaries each frame cost
    thousands of page faults (about 25% of a 640x480 frame), more than the arithmetic.
    """

    def __init__(self, intrinsics: CameraIntrinsics) -> None:
        self.shape = (intrinsics.height, intrinsics.width)
        # Rays as 3 x N so the per-frame rotation is a (3, 3) @ (3, N) GEMM (twice as fast
        # as (N, 3) @ (3, 3)); Embree reads the transposed, strided view directly.
        self.camera_rays_t = np.ascontiguousarray(intrinsics.pixel_rays().reshape(-1, 3).T)
        n = self.camera_rays_t.shape[1]
        self.directions_t = np.empty((3, n), dtype=np.float32)
        # All rays share the camera position: a zero-stride (N, 3) view of one point.
        self.position = np.zeros(3, dtype=np.float32)
        self.origins = as_strided(self.position, shape=(n, 3), strides=(0, self.position.itemsize), writeable=True)
        self.scaled = np.empty(n, dtype=np.float32)
        self.a = np.empty(n, dtype=np.float32)
        self.b = np.empty(n, dtype=np.float32)
        self.c = np.empty(n, dtype=np.float32)
        self.flag = np.empty(n, dtype=bool)
        self.s_int = np.empty(n, dtype=np.int32)
        self.index = np.empty(n, dtype=np.int32)
        self.work = np.empty(n, dtype=np.int32)

    @property
    def directions(self) -> np.ndarray:
        return self.directions_t.T


class Renderer:
    """Renders :class:`Frame` s of one scene at one set of intrinsics (others on request)."""

    def __init__(
        self,
        scene: Scene,
        intrinsics: CameraIntrinsics,
        depth_range: tuple[float, float] = (DEPTH_MIN_M, DEPTH_MAX_M),
        rgb_noise: float = RGB_NOISE_STD,
        seed: int = 0,
        textures: bool = True,
    ) -> None:
        depth_min, depth_max = (float(v) for v in depth_range)
        if not 0.0 <= depth_min < depth_max:
            raise ValueError(f"Renderer depth_range must satisfy 0 <= min < max, got {depth_range}")
        if not 0.0 <= rgb_noise < 1.0:
            raise ValueError(f"Renderer rgb_noise must be in [0, 1), got {rgb_noise}")
        if scene.num_triangles == 0:
            raise ValueError(f"scene '{scene.name}' has no triangles to render")
        self.scene = scene
        self.intrinsics = intrinsics
        self.depth_range = (depth_min, depth_max)
        self.rgb_noise = float(rgb_noise)
        self.seed = int(seed)
        self.textures = bool(textures)
        self._build_tables()
        self._embree: rtcore_scene.EmbreeScene | None = None
        self._rays: dict[CameraIntrinsics, _RayCache] = {}

    @classmethod
    def from_config(cls, scene: Scene, sim_cfg: SimConfig, seed: int = 0) -> "Renderer":
        """A renderer with the sensor settings of ``sim_cfg`` (resolution, HFOV, depth range, noise)."""
        sim_cfg.validate()
        intrinsics = CameraIntrinsics.from_hfov(sim_cfg.width, sim_cfg.height, sim_cfg.hfov_deg)
        return cls(
            scene,
            intrinsics,
            depth_range=(sim_cfg.depth_min_m, sim_cfg.depth_max_m),
            rgb_noise=sim_cfg.rgb_noise,
            seed=seed,
            textures=sim_cfg.textures,
        )

    # -- construction -------------------------------------------------------------------

    def _build_tables(self) -> None:
        """Per-face lookup tables, each with a trailing miss row (``primID == -1``)."""
        scene = self.scene
        n_faces = scene.num_triangles
        self._semantic = np.append(scene.face_semantic, np.uint8(0))
        self._instance = np.append(scene.face_instance, np.int32(0))

        lighting = Lighting.from_metadata(scene.metadata)
        shaded = scene.face_colors.astype(np.float64) * lighting.factors(face_normals(scene.vertices, scene.faces))[:, None]
        face_texture = scene.face_texture if self.textures else np.zeros(n_faces, dtype=np.uint8)
        textured = self.rgb_noise > 0.0 or bool(face_texture.any())
        levels = int(np.clip(MAX_COLOR_TABLE_ROWS // (n_faces + 1), MIN_TEXTURE_LEVELS, TEXTURE_LEVELS)) if textured else 1
        self._levels = levels
        self._texture: TextureMap | None = None
        gains = np.ones(1)
        if textured:
            self._texture = TextureMap.build(scene.vertices, scene.faces, face_texture, levels, self.seed,
                                             self.rgb_noise)
            gains = self._texture.gains
        table = shaded[:, None, :] * gains[None, :, None]  # (F, L, 3)
        background = np.broadcast_to(np.asarray(BACKGROUND_RGB, dtype=np.float64), (1, levels, 3))
        table = np.concatenate([table, background])
        self._colors = np.ascontiguousarray(np.clip(np.round(table), 0, 255).astype(np.uint8).reshape(-1, 3))

    @property
    def embree_scene(self) -> rtcore_scene.EmbreeScene:
        """The Embree scene, built on first use (it cannot be pickled)."""
        if self._embree is None:
            self._embree = build_embree_scene(self.scene)
        return self._embree

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_embree"] = None
        state["_rays"] = {}  # scratch buffers: cheap to rebuild, large to send
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    # -- per frame -----------------------------------------------------------------------

    def _ray_cache(self, intrinsics: CameraIntrinsics) -> _RayCache:
        cache = self._rays.get(intrinsics)
        if cache is None:
            cache = self._rays[intrinsics] = _RayCache(intrinsics)
        return cache

    def camera_position(self, x: float, y: float, camera_height: float) -> np.ndarray:
        """World position of the camera (3,) for an agent at (x, y)."""
        return np.array([x, y, self.scene.floor_height + camera_height], dtype=np.float64)

    def _set_rays(
        self, cache: _RayCache, x: float, y: float, yaw: float, camera_height: float, tilt_deg: float
    ) -> None:
        cache.position[:] = self.camera_position(x, y, camera_height)
        np.matmul(camera_to_world(yaw, tilt_deg).astype(np.float32), cache.camera_rays_t, out=cache.directions_t)

    def world_rays(
        self,
        x: float,
        y: float,
        yaw: float,
        camera_height: float,
        tilt_deg: float = 0.0,
        intrinsics: CameraIntrinsics | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Contiguous copies of the (N x 3) float32 origins and directions :meth:`render` casts."""
        cache = self._ray_cache(intrinsics or self.intrinsics)
        self._set_rays(cache, x, y, yaw, camera_height, tilt_deg)
        return np.ascontiguousarray(cache.origins), np.ascontiguousarray(cache.directions)

    def render(
        self,
        x: float,
        y: float,
        yaw: float,
        camera_height: float,
        tilt_deg: float = 0.0,
        intrinsics: CameraIntrinsics | None = None,
    ) -> Frame:
        """Render the view of a camera at (x, y) and ``camera_height`` above the floor.

        ``yaw`` is the heading in radians (CCW from +x); ``tilt_deg`` > 0 looks down.
        ``intrinsics`` overrides the renderer's resolution/FOV for this call. The returned
        arrays are fresh (not reused by later calls).
        """
        cache = self._ray_cache(intrinsics or self.intrinsics)
        self._set_rays(cache, x, y, yaw, camera_height, tilt_deg)
        hit = self.embree_scene.run(cache.origins, cache.directions, output=1)
        prim = hit["primID"]
        height, width = cache.shape
        rows = self._color_rows(cache, prim, hit["tfar"])  # before tfar is clipped
        # Directions have unit forward component, so the ray parameter is the z-depth.
        depth = np.clip(hit["tfar"], self.depth_range[0], self.depth_range[1], out=hit["tfar"])
        # mode="wrap": primID -1 picks the trailing miss row, and "raise" would buffer ``out``.
        semantic = self._semantic.take(prim, mode="wrap")
        instance = self._instance.take(prim, mode="wrap")
        rgb = np.empty((height, width, 3), dtype=np.uint8)
        self._colors.take(rows, axis=0, mode="wrap", out=rgb.reshape(-1, 3))
        return Frame(
            rgb=rgb,
            depth=depth.reshape(height, width),
            semantic=semantic.reshape(height, width),
            instance=instance.reshape(height, width),
        )

    def _color_rows(self, cache: _RayCache, prim: np.ndarray, tfar: np.ndarray) -> np.ndarray:
        """Row of the colour table per pixel: face * levels + the level of its texel.

        The texel comes from the hit point (camera position + tfar * direction, in
        :data:`~objnav.sim.textures.TEXELS_PER_M` units), see :mod:`objnav.sim.textures`.
        Misses (-1, tfar huge) land in the trailing background rows by wrapping. Must run
        before ``tfar`` is clipped; works in the cache's scratch buffers.
        """
        tex = self._texture
        if tex is None:
            return prim
        scaled, a, b, c = cache.scaled, cache.a, cache.b, cache.c
        index, work = cache.index, cache.work
        d = cache.directions_t
        origin = (cache.position.astype(np.float64) + COORD_OFFSET_M) * TEXELS_PER_M
        with np.errstate(over="ignore", invalid="ignore"):  # misses: tfar is huge, any texel will do
            np.multiply(tfar, np.float32(TEXELS_PER_M), out=scaled)
            np.multiply(d[0], scaled, out=a)
            a += np.float32(origin[0])  # x
            np.multiply(d[1], scaled, out=b)
            b += np.float32(origin[1])  # y
            np.multiply(d[2], scaled, out=c)
            c += np.float32(origin[2])  # z
            code = tex.codes.take(prim, mode="wrap", out=work)
            flat = np.greater_equal(code, HORIZONTAL_FLAG, out=cache.flag)
            np.add(a, b, out=scaled)  # s: x + y on walls and sides, x on floors
            np.copyto(scaled, a, where=flat)
            np.copyto(c, b, where=flat)  # t: z on walls and sides, y on floors
            np.copyto(index, c, casting="unsafe")  # truncation = floor: coordinates are positive
            np.copyto(cache.s_int, scaled, casting="unsafe")
        index &= PATTERN_CELLS - 1
        index <<= PATTERN_BITS
        cache.s_int &= PATTERN_CELLS - 1
        index += cache.s_int
        code &= HORIZONTAL_FLAG - 1
        index += code
        level = tex.levels.take(index, mode="wrap", out=work)
        rows = np.multiply(prim, np.int32(self._levels), out=index)
        rows += level
        return rows
