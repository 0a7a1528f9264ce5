"""A tiny glb writer for hand-made external files in tests (anyone may reuse it).

It writes exactly what a test spells out (nodes, meshes, materials, accessors), so files
look like other tools' output rather than objnav's own :func:`objnav.sim.gltf_io.save_scene`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from objnav.sim.glb import write_glb

FLOAT, UINT16, UINT32, UBYTE = 5126, 5123, 5125, 5121


class GltfWriter:
    """Build a glTF document and its one binary buffer, then save it as .glb."""

    def __init__(self) -> None:
        self.doc: dict[str, Any] = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": []}],
                                    "nodes": [], "meshes": [], "materials": [], "accessors": [], "bufferViews": []}
        self.blob = bytearray()

    def accessor(self, arr: np.ndarray, ctype: int, atype: str, **extra: Any) -> int:
        self.blob += b"\0" * (-len(self.blob) % 4)
        self.doc["bufferViews"].append({"buffer": 0, "byteOffset": len(self.blob), "byteLength": arr.nbytes})
        self.blob += arr.tobytes()
        self.doc["accessors"].append({"bufferView": len(self.doc["bufferViews"]) - 1, "componentType": ctype,
                                      "count": len(arr), "type": atype, **extra})
        return len(self.doc["accessors"]) - 1

    def triangle_mesh(self, pos: Any, indices: Any = None, extras: Any = None, colors: Any = None,
                      **prim: Any) -> int:
        """A one-primitive mesh; ``colors`` (V, 3) float linear RGB become ``COLOR_0``."""
        p = {"attributes": {"POSITION": self.accessor(np.asarray(pos, np.float32), FLOAT, "VEC3")}, **prim}
        if indices is not None:
            idx = np.asarray(indices)
            p["indices"] = (self.accessor(idx.astype(np.uint16), UINT16, "SCALAR") if idx.max() < 65535
                            else self.accessor(idx.astype(np.uint32), UINT32, "SCALAR"))
        if colors is not None:
            p["attributes"]["COLOR_0"] = self.accessor(np.asarray(colors, np.float32), FLOAT, "VEC3")
        mesh: dict[str, Any] = {"primitives": [p]}
        if extras is not None:
            mesh["extras"] = extras
        self.doc["meshes"].append(mesh)
        return len(self.doc["meshes"]) - 1

    def node(self, root: bool = True, **node: Any) -> int:
        self.doc["nodes"].append(node)
        i = len(self.doc["nodes"]) - 1
        if root:
            self.doc["scenes"][0]["nodes"].append(i)
        return i

    def save(self, path: Path) -> Path:
        self.doc["buffers"] = [{"byteLength": len(self.blob)}]
        path.write_bytes(write_glb(self.doc, bytes(self.blob)))
        return path
