"""Accessor layout rules of glTF 2.0 and decoding of accessor data into numpy arrays.

`structure.check` has already verified that every range read here lies inside its buffer.
"""

from __future__ import annotations

import numpy as np

from skellod_cli.components import BYTE, DTYPES, NORM_MAX, SHORT
from skellod_cli.errors import InputError

COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
TYPE_OF_WIDTH = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}
# Accessors without a buffer view are zeros; beyond this they are an allocation attack.
MAX_ZERO_ACCESSOR_BYTES = 256 * 1024 * 1024


def layout(ctype: int, type_: str) -> tuple[int, int, int]:
    """(columns, rows, padded rows) of an element: matrix columns start on 4-byte boundaries."""
    size = DTYPES[ctype].itemsize
    if type_ in ("MAT2", "MAT3", "MAT4"):
        n = int(type_[3])
        padded = n if (n * size) % 4 == 0 else (n * size + 3) // 4 * 4 // size
        return n, n, padded
    return 1, COMPONENTS[type_], COMPONENTS[type_]


def element_size(ctype: int, type_: str) -> int:
    """Bytes one element occupies in a tightly packed buffer view (matrix padding included)."""
    cols, _, padded = layout(ctype, type_)
    return cols * padded * DTYPES[ctype].itemsize


def span(ctype: int, type_: str, count: int, stride: int | None = None) -> int:
    """Bytes `count` elements reach from the first one's start: the last matrix needs no
    padding after its last column (the glTF-Validator's rule too)."""
    cols, rows, padded = layout(ctype, type_)
    item = DTYPES[ctype].itemsize
    last = ((cols - 1) * padded + rows) * item
    return (stride or element_size(ctype, type_)) * (count - 1) + last if count else 0


def decode_accessor(gltf: dict, buffers: list[bytes], index: int, file: str) -> np.ndarray:
    """Accessor values as (count, components) in the accessor's dtype, sparse applied: a
    read-only view of the buffer where the values are tightly packed, else a new array."""
    acc = gltf["accessors"][index]
    ctype, type_, count = acc["componentType"], acc["type"], acc["count"]
    dtype, ncomp = DTYPES[ctype], COMPONENTS[type_]
    sparse = acc.get("sparse") or {}
    for v in (acc.get("bufferView"), sparse.get("indices", {}).get("bufferView"),
              sparse.get("values", {}).get("bufferView")):
        # a buffer declared without data (checked against its byteLength) holds no bytes
        if v is not None and not len(buffers[gltf["bufferViews"][v]["buffer"]]):
            raise InputError(f"accessor {index} reads buffer {gltf['bufferViews'][v]['buffer']}, "
                             "which has no data", file)
    if "bufferView" in acc:
        view = gltf["bufferViews"][acc["bufferView"]]
        values = _strided(buffers[view["buffer"]], view.get("byteOffset", 0) + acc.get("byteOffset", 0),
                          view.get("byteStride"), count, ctype, type_)
    else:
        if count * ncomp * dtype.itemsize > MAX_ZERO_ACCESSOR_BYTES:
            raise InputError(f"accessor {index}: {count} elements without a buffer view is "
                             "larger than any real asset", file)
        values = np.zeros((count, ncomp), dtype)
    sparse = acc.get("sparse")
    if sparse:
        n = sparse["count"]
        ind, val = sparse["indices"], sparse["values"]
        iview = gltf["bufferViews"][ind["bufferView"]]
        vview = gltf["bufferViews"][val["bufferView"]]
        idx = _strided(buffers[iview["buffer"]], iview.get("byteOffset", 0) + ind.get("byteOffset", 0),
                       None, n, ind["componentType"], "SCALAR")[:, 0].astype(np.int64)
        if n and (idx.max() >= count):
            raise InputError(f"accessor {index}: sparse index {int(idx.max())} is past its count "
                             f"{count}", file)
        vals = _strided(buffers[vview["buffer"]], vview.get("byteOffset", 0) + val.get("byteOffset", 0),
                        None, n, ctype, type_)
        values = values.copy()  # never write into the buffer a view may read
        values[idx] = vals
    return values


def _strided(data: bytes, offset: int, stride: int | None, count: int, ctype: int,
             type_: str) -> np.ndarray:
    dtype = DTYPES[ctype]
    cols, rows, padded = layout(ctype, type_)
    size = cols * padded * dtype.itemsize
    stride = stride or size
    need = stride * (count - 1) + size if count else 0
    have = min(need, span(ctype, type_, count, stride))
    base = np.frombuffer(data, np.uint8, count=have, offset=offset)
    if stride == size and rows == padded:  # tightly packed: a view of the buffer, not a copy
        return base.view(dtype).reshape(count, cols * rows)
    if have < need:  # the last matrix's column padding may lie past the data: never read
        base = np.concatenate([base, np.zeros(need - have, np.uint8)])
    rows_bytes = np.lib.stride_tricks.as_strided(base, shape=(count, size), strides=(stride, 1))
    flat = np.ascontiguousarray(rows_bytes).view(dtype).reshape(count, cols, padded)
    return np.ascontiguousarray(flat[:, :, :rows].reshape(count, cols * rows))


def to_float(values: np.ndarray, ctype: int, normalized: bool) -> np.ndarray:
    """Stored values as float64; normalized integers mapped as the glTF spec says (clamped at -1)."""
    out = values.astype(np.float64)
    if normalized and ctype in NORM_MAX:
        out /= NORM_MAX[ctype]
        if ctype in (BYTE, SHORT):
            np.maximum(out, -1.0, out=out)
    return out
