"""The glTF 2.0 binary container (.glb): parsing, accessors, node transforms, writing.

Kept apart from :mod:`objnav.sim.gltf_io` (which maps glTF onto our :class:`Scene`) so
that every structural check of an untrusted file lives in one place and names the file
and the offending part. Only what scenes need is read: buffers, buffer views, plain
(non-sparse) accessors and the node hierarchy.
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path
from typing import Any

import numpy as np

from objnav.errors import UserError

GLB_MAGIC = b"glTF"
GLB_VERSION = 2
HEADER_BYTES = 12
CHUNK_HEADER_BYTES = 8
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942

COMPONENT_DTYPES: dict[int, np.dtype] = {
    5120: np.dtype("<i1"),
    5121: np.dtype("<u1"),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}
TYPE_COMPONENTS: dict[str, int] = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
COMPONENT_FLOAT = 5126
COMPONENT_UINT = 5125
COMPONENT_UBYTE = 5121
TARGET_ARRAY_BUFFER = 34962
TARGET_ELEMENT_ARRAY_BUFFER = 34963


class SceneFileError(UserError, ValueError):
    """A scene file (glb or its JSON sidecar) that cannot be read; the message names it."""


def _align4(n: int) -> int:
    return (n + 3) & ~3


class Glb:
    """A parsed glb: the JSON document and its buffers, with checked accessor reads."""

    def __init__(self, path: Path, doc: dict[str, Any], buffers: list[bytes]) -> None:
        self.path = path
        self.doc = doc
        self.buffers = buffers

    def error(self, what: str) -> SceneFileError:
        return SceneFileError(f"{self.path}: {what}")

    def item(self, kind: str, index: Any, where: str) -> dict[str, Any]:
        items = self.doc.get(kind, [])
        if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(items):
            raise self.error(f"{where} refers to {kind}[{index}], but the file has {len(items)} {kind}")
        item = items[index]
        if not isinstance(item, dict):
            raise self.error(f"{kind}[{index}] is not a JSON object")
        return item

    def accessor(self, index: Any, where: str) -> np.ndarray:
        """Accessor ``index`` as an (count, components) array; normalised ints become floats."""
        acc = self.item("accessors", index, where)
        name = f"accessors[{index}] (used by {where})"
        if "sparse" in acc:
            raise self.error(f"{name} is sparse; sparse accessors are not supported")
        ctype, atype, count = acc.get("componentType"), acc.get("type"), acc.get("count")
        if ctype not in COMPONENT_DTYPES or atype not in TYPE_COMPONENTS:
            raise self.error(f"{name} has componentType {ctype!r} / type {atype!r}, not a valid pair")
        if not isinstance(count, int) or count < 0:
            raise self.error(f"{name} has an invalid count {count!r}")
        dtype, ncomp = COMPONENT_DTYPES[ctype], TYPE_COMPONENTS[atype]
        if "bufferView" not in acc:  # the spec says: all zeros
            data = np.zeros((count, ncomp), dtype=dtype)
        else:
            view = self.item("bufferViews", acc["bufferView"], name)
            buf = self.buffers[self._buffer_index(view, acc["bufferView"])]
            v_off = self._int(view, "byteOffset", 0, f"bufferViews[{acc['bufferView']}]")
            v_len = self._int(view, "byteLength", None, f"bufferViews[{acc['bufferView']}]")
            if v_off + v_len > len(buf):
                raise self.error(
                    f"bufferViews[{acc['bufferView']}] spans bytes {v_off}..{v_off + v_len} "
                    f"of a {len(buf)}-byte buffer (out of range)"
                )
            elem = dtype.itemsize * ncomp
            stride = self._int(view, "byteStride", 0, f"bufferViews[{acc['bufferView']}]") or elem
            a_off = self._int(acc, "byteOffset", 0, name)
            span = (count - 1) * stride + elem if count else 0
            need = a_off + span
            if stride < elem or need > v_len:
                raise self.error(
                    f"{name} is out of range: needs {need} bytes (offset {a_off}, {count} x stride "
                    f"{stride}) of bufferViews[{acc['bufferView']}], which has {v_len}"
                )
            raw = np.frombuffer(buf, dtype=np.uint8, count=span, offset=v_off + a_off)
            if count and stride != elem:
                rows = np.lib.stride_tricks.as_strided(raw, shape=(count, elem), strides=(stride, 1))
                raw = np.ascontiguousarray(rows).reshape(-1)
            data = raw.view(dtype).reshape(count, ncomp) if count else np.zeros((0, ncomp), dtype=dtype)
        if acc.get("normalized") and dtype.kind in "iu":
            data = data.astype(np.float64) / float(np.iinfo(dtype).max)
            data = np.maximum(data, -1.0)
        return data

    def _int(self, d: dict[str, Any], key: str, default: int | None, where: str) -> int:
        value = d.get(key, default)
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise self.error(f"{where}.{key} must be a non-negative integer, got {value!r}")
        return value

    def _buffer_index(self, view: dict[str, Any], view_index: int) -> int:
        b = view.get("buffer")
        if not isinstance(b, int) or not 0 <= b < len(self.buffers):
            raise self.error(f"bufferViews[{view_index}] refers to buffers[{b}], but the file has {len(self.buffers)}")
        return b


def srgb_to_linear(rgb: np.ndarray) -> np.ndarray:
    """sRGB bytes (0-255) -> linear floats (0-1), the colour space of glTF factors."""
    c = np.asarray(rgb, dtype=np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(lin: np.ndarray) -> np.ndarray:
    """Linear floats (0-1) -> sRGB bytes; inverts :func:`srgb_to_linear` exactly on bytes."""
    c = np.clip(np.asarray(lin, dtype=np.float64), 0.0, 1.0)
    s = np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1.0 / 2.4) - 0.055)
    return np.clip(np.round(s * 255.0), 0, 255).astype(np.uint8)


def read_glb(path: Path) -> Glb:
    """Parse and check the container of ``path``; every failure is a :class:`SceneFileError`."""
    path = Path(path)
    if not path.is_file():
        raise SceneFileError(f"{path}: scene file not found")
    data = path.read_bytes()
    if len(data) < HEADER_BYTES:
        raise SceneFileError(f"{path}: truncated: {len(data)} bytes, shorter than the 12-byte glb header")
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != GLB_MAGIC:
        raise SceneFileError(f"{path}: not a glTF binary (.glb): magic is {magic!r}, expected {GLB_MAGIC!r}")
    if version != GLB_VERSION:
        raise SceneFileError(f"{path}: glb version {version}; only glTF 2.0 is supported")
    if length != len(data):
        state = "truncated" if length > len(data) else "corrupt"
        raise SceneFileError(f"{path}: {state}: the header declares {length} bytes, the file has {len(data)}")
    chunks: list[tuple[int, bytes]] = []
    pos = HEADER_BYTES
    while pos < length:
        if pos + CHUNK_HEADER_BYTES > length:
            raise SceneFileError(f"{path}: truncated: chunk header at byte {pos} runs past the end ({length})")
        clen, ctype = struct.unpack_from("<II", data, pos)
        start = pos + CHUNK_HEADER_BYTES
        if start + clen > length:
            raise SceneFileError(
                f"{path}: truncated: chunk {len(chunks)} at byte {pos} declares {clen} bytes, only {length - start} remain"
            )
        chunks.append((ctype, data[start : start + clen]))
        pos = start + clen
    if not chunks or chunks[0][0] != CHUNK_JSON:
        raise SceneFileError(f"{path}: the first glb chunk must be JSON")
    try:
        doc = json.loads(chunks[0][1].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SceneFileError(f"{path}: invalid JSON chunk: {e}") from None
    if not isinstance(doc, dict):
        raise SceneFileError(f"{path}: invalid JSON chunk: top level is {type(doc).__name__}, not an object")
    bin_chunk = next((c for t, c in chunks[1:] if t == CHUNK_BIN), None)
    return Glb(path, doc, _load_buffers(path, doc, bin_chunk))


def _load_buffers(path: Path, doc: dict[str, Any], bin_chunk: bytes | None) -> list[bytes]:
    buffers = []
    for i, buf in enumerate(doc.get("buffers", [])):
        uri = buf.get("uri") if isinstance(buf, dict) else None
        if uri is None:
            if i != 0 or bin_chunk is None:
                raise SceneFileError(f"{path}: buffers[{i}] has no uri and the file has no BIN chunk for it")
            blob = bin_chunk
        elif uri.startswith("data:"):
            try:
                blob = base64.b64decode(uri.split(",", 1)[1])
            except (IndexError, ValueError) as e:
                raise SceneFileError(f"{path}: buffers[{i}] has a bad data uri: {e}") from None
        else:
            ext = path.parent / uri
            if not ext.is_file():
                raise SceneFileError(f"{path}: buffers[{i}] refers to '{uri}', which does not exist")
            blob = ext.read_bytes()
        declared = buf.get("byteLength") if isinstance(buf, dict) else None
        if not isinstance(declared, int) or declared > len(blob):
            raise SceneFileError(f"{path}: truncated: buffers[{i}] declares {declared} bytes, has {len(blob)}")
        buffers.append(blob)
    return buffers


def node_matrix(node: dict[str, Any]) -> np.ndarray:
    """The node's local 4x4 transform (``matrix``, column-major, or T * R * S)."""
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T
    m = np.eye(4)
    x, y, z, w = node.get("rotation", (0.0, 0.0, 0.0, 1.0))
    rot = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    m[:3, :3] = rot * np.asarray(node.get("scale", (1.0, 1.0, 1.0)), dtype=np.float64)[None, :]
    m[:3, 3] = node.get("translation", (0.0, 0.0, 0.0))
    return m


def walk_nodes(glb: Glb) -> list[tuple[int, np.ndarray]]:
    """(node index, world matrix) of every node reached from the default scene, in order."""
    nodes = glb.doc.get("nodes", [])
    scenes = glb.doc.get("scenes", [])
    if scenes:
        s = glb.doc.get("scene", 0)
        roots = glb.item("scenes", s, "the 'scene' field").get("nodes", [])
    else:
        children = {c for n in nodes if isinstance(n, dict) for c in n.get("children", [])}
        roots = [i for i in range(len(nodes)) if i not in children]
    out: list[tuple[int, np.ndarray]] = []
    seen: set[int] = set()
    stack = [(r, np.eye(4), "scene root") for r in reversed(list(roots))]
    while stack:
        i, parent, where = stack.pop()
        node = glb.item("nodes", i, where)
        if i in seen:
            raise glb.error(f"nodes[{i}] is reached twice (a cycle or a shared child); the hierarchy must be a tree")
        seen.add(i)
        try:
            world = parent @ node_matrix(node)
        except (TypeError, ValueError) as e:
            raise glb.error(f"nodes[{i}] has a bad transform: {e}") from None
        out.append((i, world))
        stack.extend((c, world, f"nodes[{i}].children") for c in reversed(node.get("children", [])))
    return out


def write_glb(doc: dict[str, Any], blob: bytes) -> bytes:
    """Pack a glTF JSON document and its binary buffer into glb bytes (4-byte aligned)."""
    js = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode("utf-8")
    js += b" " * (_align4(len(js)) - len(js))
    blob = blob + b"\0" * (_align4(len(blob)) - len(blob))
    total = HEADER_BYTES + CHUNK_HEADER_BYTES + len(js) + (CHUNK_HEADER_BYTES + len(blob) if blob else 0)
    out = [struct.pack("<4sII", GLB_MAGIC, GLB_VERSION, total), struct.pack("<II", len(js), CHUNK_JSON), js]
    if blob:
        out += [struct.pack("<II", len(blob), CHUNK_BIN), blob]
    return b"".join(out)
