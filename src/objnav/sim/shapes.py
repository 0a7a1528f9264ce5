"""Low-poly mesh primitives (boxes, cylinders, blobs) that objects and walls are made of.

Every primitive is a :class:`Part`: vertices, triangles wound counter-clockwise seen from
outside (outward normals), and one RGB colour per triangle. Colour jitter is drawn per
quad (both triangles of a box side get the same shade) so faces read as flat surfaces.
Parts are moved only by quarter turns about Z and translations, which keep winding and
keep axis-aligned bounding boxes tight.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from objnav.sim.textures import texture_of

# Box sides in the order the per-side colours are given: bottom, top, -y, +y, -x, +x.
BOX_SIDES = ("bottom", "top", "-y", "+y", "-x", "+x")
# fmt: off
_BOX_TRIS = np.array(
    [
        [0, 2, 1], [1, 2, 3],  # bottom (-z)
        [4, 5, 6], [5, 7, 6],  # top (+z)
        [0, 1, 5], [0, 5, 4],  # -y
        [2, 7, 3], [2, 6, 7],  # +y
        [0, 4, 6], [0, 6, 2],  # -x
        [1, 3, 7], [1, 7, 5],  # +x
    ],
    dtype=np.int64,
)
# Icosahedron (golden-ratio construction); faces are oriented outward on build.
_PHI = (1.0 + 5.0**0.5) / 2.0
_ICO_VERTS = np.array(
    [
        [-1, _PHI, 0], [1, _PHI, 0], [-1, -_PHI, 0], [1, -_PHI, 0],
        [0, -1, _PHI], [0, 1, _PHI], [0, -1, -_PHI], [0, 1, -_PHI],
        [_PHI, 0, -1], [_PHI, 0, 1], [-_PHI, 0, -1], [-_PHI, 0, 1],
    ],
    dtype=np.float64,
) / np.sqrt(1.0 + _PHI**2)
_ICO_TRIS = np.array(
    [
        [0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
        [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
        [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
        [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1],
    ],
    dtype=np.int64,
)
# fmt: on
DEFAULT_JITTER = 4.0  # RGB units of per-face shade noise


@dataclass
class Part:
    """A piece of mesh with per-triangle colours (float RGB 0-255)."""

    vertices: np.ndarray  # (N, 3)
    faces: np.ndarray  # (M, 3)
    colors: np.ndarray  # (M, 3)
    texture: int = 0  # texture kind of every face (objnav.sim.textures.TEXTURES)

    def aabb(self) -> np.ndarray:
        """Axis-aligned bounds as (xmin, ymin, zmin, xmax, ymax, zmax)."""
        return np.concatenate([self.vertices.min(axis=0), self.vertices.max(axis=0)])


def _shade(rng: np.random.Generator | None, color: np.ndarray, groups: np.ndarray, jitter: float) -> np.ndarray:
    """Per-face colours: ``color`` (one or one per group) plus one noise draw per group."""
    n_groups = int(groups.max()) + 1
    base = np.broadcast_to(np.asarray(color, dtype=np.float64).reshape(-1, 3), (n_groups, 3))
    if rng is not None and jitter > 0:
        base = base + rng.normal(0.0, jitter, size=(n_groups, 1))
    return np.clip(base[groups], 0, 255)


def box(
    lo: tuple[float, float, float] | np.ndarray,
    hi: tuple[float, float, float] | np.ndarray,
    color: object,
    rng: np.random.Generator | None = None,
    jitter: float = DEFAULT_JITTER,
    bottom: bool = True,
) -> Part:
    """Axis-aligned box; ``color`` is one RGB or six (see :data:`BOX_SIDES`).

    ``bottom=False`` drops the downward face of boxes that stand on the floor: it is
    never seen, and a face at z = 0 must not be mistaken for floor.
    """
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    if np.any(hi <= lo):
        raise ValueError(f"box with non-positive size: lo={lo.tolist()} hi={hi.tolist()}")
    idx = np.arange(8)
    verts = np.stack(
        [np.where(idx & 1, hi[0], lo[0]), np.where(idx & 2, hi[1], lo[1]), np.where(idx & 4, hi[2], lo[2])],
        axis=1,
    )
    groups = np.repeat(np.arange(6), 2)
    colors = _shade(rng, color, groups, jitter)
    faces = _BOX_TRIS
    if not bottom:
        faces, colors = faces[2:], colors[2:]
    return Part(verts, faces.copy(), colors, texture_of(color))


def bar(
    p0: tuple[float, float],
    p1: tuple[float, float],
    half_width: float,
    z0: float,
    z1: float,
    color: object,
    rng: np.random.Generator | None = None,
    jitter: float = DEFAULT_JITTER,
) -> Part:
    """A box from ``p0`` to ``p1`` in plan at any angle (a chair spoke, a lamp arm), z0..z1."""
    a, b = np.asarray(p0, dtype=np.float64), np.asarray(p1, dtype=np.float64)
    u = b - a
    length = float(np.linalg.norm(u))
    if length <= 0 or half_width <= 0 or z1 <= z0:
        raise ValueError(f"bar needs p0 != p1, half_width > 0 and z1 > z0, got {p0} {p1} {half_width} {z0} {z1}")
    u /= length
    w = np.array([-u[1], u[0]]) * half_width  # u, w right-handed, so the box's winding holds
    idx = np.arange(8)
    plan = a + np.where(idx & 1, 1.0, 0.0)[:, None] * (b - a) + np.where(idx & 2, 1.0, -1.0)[:, None] * w
    verts = np.concatenate([plan, np.where(idx & 4, z1, z0)[:, None]], axis=1)
    colors = _shade(rng, color, np.repeat(np.arange(6), 2), jitter)
    return Part(verts, _BOX_TRIS.copy(), colors, texture_of(color))


def cylinder(
    center: tuple[float, float],
    z0: float,
    z1: float,
    radius0: tuple[float, float],
    radius1: tuple[float, float] | None,
    color: object,
    segments: int = 10,
    rng: np.random.Generator | None = None,
    jitter: float = DEFAULT_JITTER,
    bottom: bool = True,
    top: bool = True,
) -> Part:
    """Elliptic frustum around a vertical axis: (rx, ry) radii at ``z0`` and at ``z1``."""
    if z1 <= z0 or segments < 3:
        raise ValueError(f"cylinder needs z1 > z0 and >= 3 segments, got z0={z0} z1={z1} n={segments}")
    radius1 = radius0 if radius1 is None else radius1
    ang = 2.0 * np.pi * np.arange(segments) / segments
    c, s = np.cos(ang), np.sin(ang)
    ring0 = np.stack([center[0] + radius0[0] * c, center[1] + radius0[1] * s, np.full(segments, z0)], axis=1)
    ring1 = np.stack([center[0] + radius1[0] * c, center[1] + radius1[1] * s, np.full(segments, z1)], axis=1)
    verts = np.concatenate([ring0, ring1])
    i = np.arange(segments)
    j = (i + 1) % segments
    tris = [np.stack([i, j, segments + j], 1), np.stack([i, segments + j, segments + i], 1)]
    groups = [i, i]
    fan = np.arange(1, segments - 1)
    if top:
        tris.append(np.stack([np.full_like(fan, segments), segments + fan, segments + fan + 1], 1))
        groups.append(np.full_like(fan, segments))
    if bottom:
        tris.append(np.stack([np.zeros_like(fan), fan + 1, fan], 1))
        groups.append(np.full_like(fan, segments + 1))
    faces = np.concatenate(tris)
    return Part(verts, faces, _shade(rng, color, np.concatenate(groups), jitter), texture_of(color))


def blob(
    center: tuple[float, float, float],
    radii: tuple[float, float, float],
    color: object,
    rng: np.random.Generator,
    roughness: float = 0.15,
    jitter: float = DEFAULT_JITTER * 2,
) -> Part:
    """A lumpy icosahedron (20 faces), e.g. a clump of foliage."""
    scale = 1.0 + rng.uniform(-roughness, roughness, size=(len(_ICO_VERTS), 1))
    verts = np.asarray(center) + _ICO_VERTS * scale * np.asarray(radii)
    faces = _ICO_TRIS.copy()
    cent = verts[faces].mean(axis=1) - np.asarray(center)
    normal = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
    flip = np.einsum("ij,ij->i", normal, cent) < 0
    faces[flip] = faces[flip][:, ::-1]
    return Part(verts, faces, _shade(rng, color, np.arange(len(faces)), jitter), texture_of(color))


def rotate_xy(xy: np.ndarray, quarter_turns: int) -> np.ndarray:
    """Rotate points (..., 2+) counter-clockwise about Z by ``quarter_turns`` x 90 degrees, exactly."""
    xy = np.array(xy, dtype=np.float64)
    x, y = xy[..., 0].copy(), xy[..., 1].copy()
    k = quarter_turns % 4
    if k == 1:
        xy[..., 0], xy[..., 1] = -y, x
    elif k == 2:
        xy[..., 0], xy[..., 1] = -x, -y
    elif k == 3:
        xy[..., 0], xy[..., 1] = y, -x
    return xy


def moved(part: Part, quarter_turns: int, offset: np.ndarray) -> Part:
    """A copy of ``part`` turned about Z through the origin, then translated by ``offset``."""
    verts = rotate_xy(part.vertices, quarter_turns) + np.asarray(offset, dtype=np.float64)
    return Part(verts, part.faces, part.colors, part.texture)


def aabb_of(parts: list[Part]) -> np.ndarray:
    """Joint bounds (xmin, ymin, zmin, xmax, ymax, zmax) of several parts."""
    boxes = np.stack([p.aabb() for p in parts])
    return np.concatenate([boxes[:, :3].min(axis=0), boxes[:, 3:].max(axis=0)])


def turned_aabb(aabb: np.ndarray, quarter_turns: int, offset: np.ndarray) -> np.ndarray:
    """Bounds of a box after :func:`moved` with the same turn and offset."""
    x0, y0, z0, x1, y1, z1 = (float(v) for v in aabb)
    k = quarter_turns % 4
    if k == 1:
        x0, y0, x1, y1 = -y1, x0, -y0, x1
    elif k == 2:
        x0, y0, x1, y1 = -x1, -y1, -x0, -y0
    elif k == 3:
        x0, y0, x1, y1 = y0, -x1, y1, -x0
    tx, ty = float(offset[0]), float(offset[1])
    tz = float(offset[2]) if len(offset) > 2 else 0.0
    return np.array([x0 + tx, y0 + ty, z0 + tz, x1 + tx, y1 + ty, z1 + tz])
