"""GLB containers for test files: pack JSON and BIN chunks, and split them again."""

from __future__ import annotations

import json
import struct

from skellod_cli.gltf_io.reader import CHUNK_BIN, CHUNK_JSON, GLB_MAGIC


def pack(text: bytes, binary: bytes | None = None) -> bytes:
    """GLB bytes: the JSON chunk padded with spaces, the BIN chunk (if non-empty) with zeros."""
    text = text + b" " * (-len(text) % 4)
    chunks = struct.pack("<II", len(text), CHUNK_JSON) + text
    if binary:
        binary = binary + b"\0" * (-len(binary) % 4)
        chunks += struct.pack("<II", len(binary), CHUNK_BIN) + binary
    return struct.pack("<III", GLB_MAGIC, 2, 12 + len(chunks)) + chunks


def unpack(data: bytes) -> tuple[dict, bytes | None]:
    """(JSON, BIN chunk or None) of GLB bytes."""
    n = struct.unpack_from("<I", data, 12)[0]
    gltf = json.loads(data[20:20 + n])
    rest = data[20 + n:]
    return gltf, rest[8:8 + struct.unpack_from("<I", rest, 0)[0]] if len(rest) >= 8 else None
