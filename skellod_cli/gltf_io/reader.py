"""Reading .gltf, .glb and .vrm files into a Document: the JSON tree plus checked buffer bytes.

The JSON is decoded with the standard library rather than pygltflib: pygltflib's object model
costs over a second on a 400 KB JSON chunk, where `json.loads` takes milliseconds. Every index,
offset and length is checked against the real data before any array is made (see `structure`).
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skellod_cli.errors import InputError, Unsupported
from skellod_cli.gltf_io import resources
from skellod_cli.gltf_io.accessors import decode_accessor, to_float

GLB_MAGIC = 0x46546C67
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942
MAX_JSON_BYTES = 256 * 1024 * 1024
SUFFIXES = (".gltf", ".glb", ".vrm")

# Compressed geometry would need a decoder; refusing is better than writing broken LODs.
UNSUPPORTED_EXTENSIONS = {
    "KHR_draco_mesh_compression": "Draco mesh compression",
    "EXT_meshopt_compression": "meshopt compression",
    "KHR_meshopt_compression": "meshopt compression",
}


@dataclass
class Document:
    """A glTF asset in memory.

    `json` is the parsed glTF JSON (already checked by `structure.check`); `buffers[i]` holds the
    bytes of buffer i. `images` maps image index to (bytes, mime type) for images stored outside
    the JSON (external files and data URIs), resolved lazily by `image_bytes`.
    """

    path: Path
    json: dict
    buffers: list[bytes]
    root: Path
    is_glb: bool
    problems: list[str] = field(default_factory=list)  # node-graph problems read with strict=False
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def name(self) -> str:
        return self.path.name

    def accessor(self, index: int) -> np.ndarray:
        """Stored values of accessor `index` as (count, components) in its component dtype.

        Read-only and cached: callers copy before they change it.
        """
        key = ("raw", index)
        if key not in self._cache:
            array = decode_accessor(self.json, self.buffers, index, self.name)
            array.flags.writeable = False
            self._cache[key] = array
        return self._cache[key]

    def floats(self, index: int) -> np.ndarray:
        """Accessor `index` as float64 (count, components), normalized integers mapped to [0, 1] / [-1, 1]."""
        key = ("float", index)
        if key not in self._cache:
            acc = self.json["accessors"][index]
            array = to_float(self.accessor(index), acc["componentType"], acc.get("normalized", False))
            array.flags.writeable = False
            self._cache[key] = array
        return self._cache[key]

    def image_bytes(self, index: int) -> tuple[bytes, str] | None:
        """Bytes and mime type of image `index` when it lives in a URI; None when in a buffer view."""
        image = self.json["images"][index]
        uri = image.get("uri")
        if uri is None:
            return None
        where = f"image {index}"
        if uri.startswith("data:"):
            data, mime = resources.decode_data_uri(uri, where, self.name)
            return data, image.get("mimeType") or mime or _guess_mime(data)
        path = resources.resolve_uri(uri, self.path.parent, self.root, where, self.name)
        data = resources.read_resource(path, where, self.name)
        return data, image.get("mimeType") or _guess_mime(data)


def read(path: str | Path, resource_root: str | Path | None = None, strict: bool = True) -> Document:
    """Read and check a glTF asset. Raises InputError (exit 2) on anything malformed.

    With `strict` False a broken node graph (cycle, two parents) is kept in `problems` instead.
    """
    from skellod_cli.gltf_io import structure

    path = Path(path)
    name = path.name
    if path.suffix.lower() not in SUFFIXES:
        raise InputError(f"unknown file type '{path.suffix}'; expected .gltf, .glb or .vrm", name)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError("file not found", str(path)) from None
    except IsADirectoryError:
        raise InputError("is a folder, not a glTF file", str(path)) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", str(path)) from None
    root = Path(resource_root) if resource_root else path.parent
    if not raw:
        raise InputError("file is empty", name)
    is_glb = raw[:4] == b"glTF"
    if not is_glb and path.suffix.lower() != ".gltf" and raw.lstrip()[:1] != b"{":
        raise InputError("not a GLB file (bad magic) and not glTF JSON", name)
    if is_glb:
        json_bytes, bin_chunk = _split_glb(raw, name)
    else:
        json_bytes, bin_chunk = raw, None
    gltf = _parse_json(json_bytes, name)
    _refuse_unsupported(gltf, name)
    structure.check_top(gltf, name)
    buffers = _load_buffers(gltf, bin_chunk, path, root, name)
    graph = structure.check(gltf, buffers, name, strict)
    return Document(path=path, json=gltf, buffers=buffers, root=root, is_glb=is_glb,
                    problems=graph)


def _split_glb(raw: bytes, name: str) -> tuple[bytes, bytes | None]:
    if len(raw) < 20:
        raise InputError(f"GLB is truncated: {len(raw)} bytes, a header and a chunk need 20", name)
    magic, version, length = struct.unpack_from("<III", raw, 0)
    if magic != GLB_MAGIC:
        raise InputError("not a GLB file (bad magic)", name)
    if version != 2:
        raise InputError(f"GLB version {version} is not supported; only glTF 2.0", name)
    if length > len(raw):
        raise InputError(f"GLB is truncated: header says {length} bytes, file has {len(raw)}", name)
    offset, chunks = 12, []
    while offset < length:
        if offset + 8 > length:
            raise InputError(f"GLB chunk header at byte {offset} is truncated", name)
        chunk_length, chunk_type = struct.unpack_from("<II", raw, offset)
        start = offset + 8
        if start + chunk_length > length:
            raise InputError(f"GLB chunk at byte {offset} claims {chunk_length} bytes, only "
                             f"{length - start} remain", name)
        chunks.append((chunk_type, raw[start:start + chunk_length]))
        offset = start + chunk_length + (-chunk_length % 4 if start + chunk_length < length else 0)
    if not chunks or chunks[0][0] != CHUNK_JSON:
        raise InputError("GLB does not start with a JSON chunk", name)
    bins = [data for kind, data in chunks[1:] if kind == CHUNK_BIN]
    return chunks[0][1], (bins[0] if bins else None)


def _parse_json(data: bytes, name: str) -> dict:
    if len(data) > MAX_JSON_BYTES:
        raise InputError(f"JSON of {len(data) >> 20} MiB is larger than the "
                         f"{MAX_JSON_BYTES >> 20} MiB limit", name)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"JSON is not UTF-8 (byte {exc.start})", name) from None

    def no_constants(token: str):
        raise ValueError(f"'{token}' is not valid JSON")

    try:
        gltf = json.loads(text, parse_constant=no_constants)
    except json.JSONDecodeError as exc:
        raise InputError(f"invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}",
                         name) from None
    except ValueError as exc:
        raise InputError(f"invalid JSON: {exc}", name) from None
    except RecursionError:
        raise InputError("JSON is nested too deeply", name) from None
    if not isinstance(gltf, dict):
        raise InputError("JSON root is not an object", name)
    return gltf


def _refuse_unsupported(gltf: dict, name: str) -> None:
    used = gltf.get("extensionsUsed", []) or []
    required = gltf.get("extensionsRequired", []) or []
    for ext in list(required) + list(used):
        if isinstance(ext, str) and ext in UNSUPPORTED_EXTENSIONS:
            raise Unsupported(f"{UNSUPPORTED_EXTENSIONS[ext]} ({ext}) is not supported", name,
                              hint="decompress first, e.g. `gltf-transform copy` or `gltfpack -noq`")


def _load_buffers(gltf: dict, bin_chunk: bytes | None, path: Path, root: Path,
                  name: str) -> list[bytes]:
    out = []
    for i, buf in enumerate(gltf.get("buffers", [])):
        where = f"buffer {i}"
        uri = buf.get("uri")
        if uri is None:
            if i != 0 or bin_chunk is None:
                raise InputError(f"{where} has no uri and there is no GLB binary chunk", name)
            data = bin_chunk
        elif isinstance(uri, str) and uri.startswith("data:"):
            data, _ = resources.decode_data_uri(uri, where, name)
        else:
            target = resources.resolve_uri(uri, path.parent, root, where, name)
            data = resources.read_resource(target, where, name)
        length = buf.get("byteLength")
        if len(data) < length:
            raise InputError(f"{where} has {len(data)} bytes, its byteLength says {length}", name)
        out.append(data)
    return out


def _guess_mime(data: bytes) -> str:
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return "image/png"
    if data[:3] == b"\xff\xd8\xff":
        return "image/jpeg"
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return "image/webp"
    if data[:4] == b"\xabKTX":
        return "image/ktx2"
    return "application/octet-stream"
