"""Broken variants of real exports: one sample's glTF JSON and its buffers merged into one GLB
BIN chunk, edited in code and written as a GLB beside a copy of the sample's other files (so
image URIs still resolve)."""

from __future__ import annotations

import base64
import copy
import json
from pathlib import Path

import glb
import numpy as np

from skellod_cli.components import DTYPES, FLOAT, NORM_MAX

WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


class Asset:
    """A sample as (glTF JSON, one binary buffer) that mutations edit in place."""

    def __init__(self, path: Path):
        path = Path(path)
        raw = path.read_bytes()
        chunk = None
        if raw[:4] == b"glTF":
            gltf, chunk = glb.unpack(raw)
        else:
            gltf = json.loads(raw)
        buffers = []
        for b in gltf.get("buffers", []):
            uri = b.get("uri")
            if uri is None:
                data = chunk or b""
            elif uri.startswith("data:"):
                data = base64.b64decode(uri.split(",", 1)[1])
            else:
                data = (path.parent / uri).read_bytes()
            buffers.append(data[:b["byteLength"]].ljust(b["byteLength"], b"\0"))
        starts, blob = [], bytearray()
        for data in buffers:
            blob.extend(b"\0" * (-len(blob) % 8))
            starts.append(len(blob))
            blob.extend(data)
        for view in gltf.get("bufferViews", []):
            view["byteOffset"] = view.get("byteOffset", 0) + starts[view["buffer"]]
            view["buffer"] = 0
        if buffers:
            gltf["buffers"] = [{"byteLength": len(blob)}]
        self.gltf = gltf
        self.blob = blob
        self.name = path.stem

    def copy(self) -> Asset:
        other = copy.copy(self)
        other.gltf = copy.deepcopy(self.gltf)
        other.blob = bytearray(self.blob)
        return other

    # -- reading -------------------------------------------------------------------------------

    def values(self, accessor: int) -> np.ndarray:
        """(count, width) stored values of a dense accessor (normalized integers as stored)."""
        acc = self.gltf["accessors"][accessor]
        dtype, width = DTYPES[acc["componentType"]], WIDTH[acc["type"]]
        if "bufferView" not in acc:
            return np.zeros((acc["count"], width), dtype)
        view = self.gltf["bufferViews"][acc["bufferView"]]
        stride = view.get("byteStride") or width * dtype.itemsize
        start = view["byteOffset"] + acc.get("byteOffset", 0)
        size = width * dtype.itemsize
        at = start + np.arange(acc["count"])[:, None] * stride + np.arange(size)[None, :]
        raw = np.frombuffer(bytes(self.blob), np.uint8)[at]
        return raw.reshape(-1).view(dtype).reshape(acc["count"], width).copy()

    def floats(self, accessor: int) -> np.ndarray:
        acc = self.gltf["accessors"][accessor]
        x = self.values(accessor).astype(np.float64)
        return x / NORM_MAX[acc["componentType"]] if acc.get("normalized") else x

    # -- writing -------------------------------------------------------------------------------

    def view(self, raw: bytes, stride: int | None = None, target: int | None = None) -> int:
        """A new buffer view over `raw`, appended to the buffer, 8-byte aligned."""
        self.blob.extend(b"\0" * (-len(self.blob) % 8))
        view = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(raw)}
        if stride:
            view["byteStride"] = stride
        if target:
            view["target"] = target
        self.blob.extend(raw)
        self.gltf.setdefault("bufferViews", []).append(view)
        if not self.gltf.get("buffers"):
            self.gltf["buffers"] = [{}]
        self.gltf["buffers"][0]["byteLength"] = len(self.blob)
        return len(self.gltf["bufferViews"]) - 1

    def replace(self, accessor: int, values, stride: int | None = None) -> None:
        """Store new values for an accessor in a fresh buffer view (same type and component
        type; `stride` pads each element to that many bytes); count follows the values."""
        acc = self.gltf["accessors"][accessor]
        dtype, width = DTYPES[acc["componentType"]], WIDTH[acc["type"]]
        arr = np.asarray(values).astype(dtype).reshape(-1, width)
        raw = arr.tobytes()
        if stride:
            size = width * dtype.itemsize
            padded = np.zeros((len(arr), stride), np.uint8)
            padded[:, :size] = np.frombuffer(raw, np.uint8).reshape(len(arr), size)
            raw = padded.tobytes()
        old = self.gltf["bufferViews"][acc["bufferView"]] if "bufferView" in acc else {}
        acc["bufferView"] = self.view(raw, stride, old.get("target"))
        acc.pop("byteOffset", None)
        acc.pop("sparse", None)
        acc["count"] = len(arr)
        if "min" in acc and acc["componentType"] == FLOAT and np.isfinite(arr).any(axis=0).all():
            finite = np.where(np.isfinite(arr), arr, np.nan)  # JSON cannot hold NaN bounds
            acc["min"] = [float(x) for x in np.nanmin(finite, axis=0)]
            acc["max"] = [float(x) for x in np.nanmax(finite, axis=0)]

    def accessor(self, values, ctype: int, type_: str, **props) -> int:
        arr = np.asarray(values).astype(DTYPES[ctype]).reshape(-1, WIDTH[type_])
        acc = {"bufferView": self.view(arr.tobytes()), "componentType": ctype,
               "count": len(arr), "type": type_, **props}
        self.gltf.setdefault("accessors", []).append(acc)
        return len(self.gltf["accessors"]) - 1

    def write(self, path: Path) -> Path:
        binary = bytes(self.blob) if self.gltf.get("buffers") else None
        path.write_bytes(glb.pack(json.dumps(self.gltf).encode(), binary))
        return path

    # -- finding things ------------------------------------------------------------------------

    def skinned(self) -> list[tuple[int, dict]]:
        """(skin, primitive) of each primitive with JOINTS_0 of a mesh a skinned node uses."""
        out, seen = [], set()
        for node in self.gltf.get("nodes", []):
            if "skin" in node and "mesh" in node and node["mesh"] not in seen:
                seen.add(node["mesh"])
                for prim in self.gltf["meshes"][node["mesh"]]["primitives"]:
                    if "JOINTS_0" in prim.get("attributes", {}):
                        out.append((node["skin"], prim))
        return out

    def parents(self) -> dict[int, int]:
        return {c: i for i, n in enumerate(self.gltf.get("nodes", [])) for c in n.get("children", [])}

    def roots(self) -> list[int]:
        parents = self.parents()
        return [i for i in range(len(self.gltf.get("nodes", []))) if i not in parents]
