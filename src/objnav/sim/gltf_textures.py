"""Base-colour textures of glTF materials, sampled once per face for flat-shaded RGB.

The renderer shades one colour per triangle (:mod:`objnav.sim.render`), so a textured
surface gets the texel under its face's centroid UV (nearest texel, ``REPEAT`` wrapping,
glTF's UV origin at the image's top-left). PNG and JPEG images, embedded in a buffer view,
in a ``data:`` URI or in a file beside the glb, are decoded with Pillow. Other encodings
(HM3D's Basis Universal ``KHR_texture_basisu``, WebP) are not decoded: those faces keep
their material colour, and the caller says so.
"""

from __future__ import annotations

import base64
import io
import weakref
from typing import Any

import numpy as np

from objnav.sim.glb import Glb, srgb_to_linear

DECODED_MIME = ("image/png", "image/jpeg")
DATA_URI = "data:"
_DECODED: "weakref.WeakKeyDictionary[Glb, dict[int, np.ndarray | None]]" = weakref.WeakKeyDictionary()


def _image_bytes(glb: Glb, image: dict[str, Any], where: str) -> bytes | None:
    if "bufferView" in image:
        view = glb.item("bufferViews", image["bufferView"], where)
        buf = glb.buffers[int(view.get("buffer", 0))]
        start = int(view.get("byteOffset", 0))
        return buf[start : start + int(view.get("byteLength", 0))]
    uri = image.get("uri")
    if not isinstance(uri, str):
        return None
    if uri.startswith(DATA_URI):
        return base64.b64decode(uri.split(",", 1)[1]) if "," in uri else None
    path = glb.path.parent / uri
    return path.read_bytes() if path.is_file() else None


def _texels(glb: Glb, index: int, where: str) -> np.ndarray | None:
    """(H, W, 3) sRGB bytes of ``textures[index]``, or None when it cannot be decoded here."""
    cache = _DECODED.setdefault(glb, {})
    if index not in cache:
        texture = glb.item("textures", index, where)
        source = texture.get("source")
        cache[index] = None
        if isinstance(source, int):
            image = glb.item("images", source, f"textures[{index}]")
            data = _image_bytes(glb, image, f"images[{source}]")
            if data is not None and image.get("mimeType", "image/png") in DECODED_MIME:
                from PIL import Image, UnidentifiedImageError

                try:
                    cache[index] = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"), dtype=np.uint8)
                except (UnidentifiedImageError, OSError) as err:
                    raise glb.error(f"images[{source}] (used by {where}): cannot decode: {err}") from None
    return cache[index]


def texture_face_linear(glb: Glb, prim: dict[str, Any], material: dict[str, Any], faces: np.ndarray,
                        where: str) -> np.ndarray | None:
    """(F, 3) linear RGB of the base-colour texture at each face's centroid UV, or None."""
    ref = material.get("pbrMetallicRoughness", {}).get("baseColorTexture")
    if not isinstance(ref, dict) or "index" not in ref:
        return None
    attr = f"TEXCOORD_{int(ref.get('texCoord', 0))}"
    if attr not in prim.get("attributes", {}):
        return None
    texels = _texels(glb, ref["index"], where)
    if texels is None:
        return None
    uv = glb.accessor(prim["attributes"][attr], f"{where} {attr}").astype(np.float64)
    centre = uv[faces].mean(axis=1)
    h, w = texels.shape[:2]
    col = np.floor(np.mod(centre[:, 0], 1.0) * w).astype(np.int64).clip(0, w - 1)
    row = np.floor(np.mod(centre[:, 1], 1.0) * h).astype(np.int64).clip(0, h - 1)
    return srgb_to_linear(texels[row, col])
