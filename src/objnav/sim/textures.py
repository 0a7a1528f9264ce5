"""Procedural surface textures: wood grain, tiles, carpet, paint, wallpaper, fabric ...

Real surfaces are not flat colours (SPEC 2.1, "Appearance"). Every triangle carries a
texture kind (:data:`TEXTURES`, stored per face in the scene and its .glb). The renderer
maps a hit point to planar texture coordinates in world units, (x, y) on faces that face
up or down and (x + y, z) on all others, so a pattern runs on across the triangles of a
wall or a floor, and looks up a brightness in a small tileable pattern image of the face's
kind. Patterns are drawn per house from a seed (plank width, tile size, wallpaper motif),
so houses differ.

Costs a few small images at build time and, per pixel, a dozen cheap vector operations and
two table lookups (see :class:`TextureMap`), so rendering stays near the raw ray-cast rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Texture kinds; index = the id stored per face. "plain" is smooth (metal, ceramic, plastic).
TEXTURES: tuple[str, ...] = (
    "plain", "paint", "wallpaper", "wood", "tile", "carpet", "fabric", "stone", "leaf", "concrete",
)
TEXTURE_ID: dict[str, int] = {name: i for i, name in enumerate(TEXTURES)}
PLAIN = 0
# Furniture material kinds (objnav.sim.materials.FURNITURE) -> texture kind.
MATERIAL_TEXTURE: dict[str, str] = {
    "wood": "wood", "fabric": "fabric", "linen": "fabric", "metal": "plain", "appliance": "plain",
    "ceramic": "plain", "stone": "stone", "pot": "plain", "plant": "leaf", "rug": "carpet",
    "plastic": "plain", "paper": "paint",
}
PATTERN_CELLS = 128  # pattern images are PATTERN_CELLS x PATTERN_CELLS texels (a power of two)
PATTERN_BITS = 7
TEXELS_PER_M = 100.0  # one texel is 1 cm: a pattern repeats every 1.28 m
HORIZONTAL_FLAG = 1 << 24  # above every pattern offset (K * N * N < 2**24)
COORD_OFFSET_M = 1000.0  # keeps texture coordinates positive (int conversion truncates)
# Brightness gains a pattern may use; the renderer quantises them to its colour levels.
GAIN_RANGE = (0.55, 1.3)
TILE_CELLS = (16, 32)  # tile edge in texels (divides PATTERN_CELLS, so tiles repeat seamlessly)


class Tinted(np.ndarray):
    """An RGB colour (float 0-255) that remembers its texture kind through arithmetic."""

    texture: int

    def __new__(cls, rgb: object, texture: int) -> "Tinted":
        obj = np.asarray(rgb, dtype=np.float64).view(cls)
        obj.texture = int(texture)
        return obj

    def __array_finalize__(self, obj: object) -> None:
        self.texture = getattr(obj, "texture", PLAIN)


def texture_of(color: object, default: int = PLAIN) -> int:
    """The texture kind of a colour (``default`` for plain arrays and tuples)."""
    return int(getattr(color, "texture", default))


def tinted(rgb: object, kind: str) -> Tinted:
    return Tinted(rgb, TEXTURE_ID[kind])


def _smooth(noise: np.ndarray, passes: int) -> np.ndarray:
    """Tileable box blur (wrapping), for blotches and low-frequency variation."""
    for _ in range(passes):
        noise = (noise + np.roll(noise, 1, 0) + np.roll(noise, -1, 0) + np.roll(noise, 1, 1) + np.roll(noise, -1, 1)) / 5
    return noise / (noise.std() + 1e-9)


def _patterns(rng: np.random.Generator, rgb_noise: float) -> np.ndarray:
    """Brightness gains (K, N, N) of every texture kind, tileable; axis 1 is t, axis 2 is s."""
    n = PATTERN_CELLS
    t, s = np.mgrid[0:n, 0:n].astype(np.float64)
    white = rng.normal(0.0, 1.0, size=(len(TEXTURES), n, n))
    out = np.ones((len(TEXTURES), n, n))
    out[TEXTURE_ID["plain"]] += rgb_noise * np.clip(white[0], -1.0, 1.0)
    out[TEXTURE_ID["paint"]] += 0.012 * _smooth(white[1], 3) + 0.3 * rgb_noise * white[1].clip(-1, 1)
    # Wallpaper: stripes, or a grid of dots; two tones.
    period = int(rng.choice([8, 16, 32]))
    if rng.random() < 0.5:
        motif = ((s % period) < period * rng.uniform(0.3, 0.6)).astype(float)
    else:
        d = np.hypot((s % period) - period / 2, (t % period) - period / 2)
        motif = (d < period * rng.uniform(0.15, 0.3)).astype(float)
    out[TEXTURE_ID["wallpaper"]] += rng.uniform(0.08, 0.16) * (motif - 0.5) + 0.01 * white[2]
    # Wood: planks across t (shade per plank, dark joints), grain along s with a wobble.
    plank = int(rng.choice([8, 16, 32]))
    board = (t // plank).astype(int)
    shade = rng.normal(0.0, 0.06, size=n // plank + 1)[board]
    wobble = 2.0 * np.sin(2 * np.pi * s / n * rng.integers(1, 4) + board)
    grain = np.sin(2 * np.pi * (t + wobble) / rng.uniform(2.5, 4.5))
    joint = (t % plank == 0) | ((s + board * rng.integers(17, 60)) % n == 0)
    out[TEXTURE_ID["wood"]] += shade + 0.05 * grain + 0.015 * white[3] - 0.2 * joint
    # Tile: square tiles with grout lines and a slight shade per tile.
    cells = int(rng.choice(TILE_CELLS))
    tile = (s // cells).astype(int) * 64 + (t // cells).astype(int)
    tile_shade = rng.normal(0.0, 0.04, size=int(tile.max()) + 1)[tile]
    grout = (s % cells == 0) | (t % cells == 0)
    out[TEXTURE_ID["tile"]] += tile_shade + 0.01 * white[4] - 0.25 * grout
    out[TEXTURE_ID["carpet"]] += 0.09 * white[5].clip(-2, 2) + 0.04 * _smooth(white[5], 4)
    weave = ((s // 2 + t // 2) % 2) * 2.0 - 1.0
    out[TEXTURE_ID["fabric"]] += 0.05 * weave + 0.03 * white[6].clip(-2, 2)
    out[TEXTURE_ID["stone"]] += 0.07 * white[7].clip(-2, 2) + 0.05 * _smooth(white[7], 3)
    out[TEXTURE_ID["leaf"]] += 0.14 * white[8].clip(-2, 2)
    out[TEXTURE_ID["concrete"]] += 0.06 * _smooth(white[9], 5) + 0.03 * white[9].clip(-2, 2)
    return np.clip(out, *GAIN_RANGE)


def face_codes(vertices: np.ndarray, faces: np.ndarray, face_texture: np.ndarray) -> np.ndarray:
    """Per face (F,) int32: the kind's offset into the pattern table, plus HORIZONTAL_FLAG for
    faces that face up or down (their texture runs on x, y; all others on x + y, z)."""
    tri = vertices[faces].astype(np.float64)
    normal = np.abs(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    horizontal = np.argmax(normal, axis=1) == 2
    base = np.asarray(face_texture, dtype=np.int32) * np.int32(PATTERN_CELLS * PATTERN_CELLS)
    return np.where(horizontal, base | HORIZONTAL_FLAG, base).astype(np.int32)


@dataclass
class TextureMap:
    """What the renderer needs: per-face codes and the pattern level images.

    ``levels`` (K * N * N,) holds, per kind and texel, the index of the brightness level
    (into ``gains``); ``codes`` (F + 1,) is each face's kind offset into ``levels`` with
    HORIZONTAL_FLAG set for floors, ceilings and table tops (last row: misses).
    """

    codes: np.ndarray  # (F + 1,) int32
    levels: np.ndarray  # (K * N * N,) int32
    gains: np.ndarray  # (L,) float64

    @classmethod
    def build(cls, vertices: np.ndarray, faces: np.ndarray, face_texture: np.ndarray, n_levels: int, seed: int,
              rgb_noise: float) -> "TextureMap":
        gains = np.linspace(GAIN_RANGE[0], GAIN_RANGE[1], n_levels)
        pattern = _patterns(np.random.default_rng(seed), rgb_noise)
        levels = np.clip(np.round((pattern - gains[0]) / (gains[1] - gains[0])), 0, n_levels - 1)
        codes = np.append(face_codes(vertices, faces, face_texture), np.int32(0))
        return cls(codes.astype(np.int32), levels.astype(np.int32).ravel(), gains)
