"""Reading .gltf, .glb and .vrm files into a Document: the JSON tree plus checked buffer bytes.

The JSON is decoded with the standard library rather than pygltflib: pygltflib's object model
costs over a second on a 400 KB JSON chunk, where `json.loads` takes milliseconds. Every index,
offset and length is checked against the real data before any array is made (see `structure`),
and every decoded accessor counts against a budget proportional to the file's real data, so a
small hostile file cannot make skellod allocate gigabytes.
"""

from __future__ import annotations

import json
import math
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skellod_cli.components import DTYPES
from skellod_cli.errors import InputError, Unsupported
from skellod_cli.gltf_io import resources, structure
from skellod_cli.gltf_io.accessors import COMPONENTS, decode_accessor, to_float
from skellod_cli.gltf_io.structure import MAX_DEPTH, MESHOPT, Layout, MissingBuffer

GLB_MAGIC = 0x46546C67
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942
MAX_JSON_BYTES = 256 * 1024 * 1024
MAX_INPUT_BYTES = 2 * 1024 * 1024 * 1024
# An integer literal longer than this is beyond 64 bits: no glTF field can hold it.
MAX_INT_DIGITS = 20
# Decoded arrays may take this much beyond a multiple of the real data (float64 copies of
# float32 data, LOD chains reading prefixes of one buffer view); past it, a file is an attack.
DECODE_BUDGET_BASE = 512 * 1024 * 1024
DECODE_BUDGET_FACTOR = 8
SUFFIXES = (".gltf", ".glb", ".vrm")

# Compressed geometry would need a decoder; refusing is better than writing broken LODs.
UNSUPPORTED_EXTENSIONS = {
    "KHR_draco_mesh_compression": "Draco mesh compression",
    "EXT_meshopt_compression": "meshopt compression",
    "KHR_meshopt_compression": "meshopt compression",
}

_LONE_SURROGATE_ESCAPE = re.compile(r"\\u[dD][89a-fA-F][0-9a-fA-F]{2}")


@dataclass
class Document:
    """A glTF asset in memory.

    `json` is the parsed glTF JSON (already checked by `structure.check`); `buffers[i]` holds the
    bytes of buffer i (a `MissingBuffer` for a buffer declared without data). `image_paths` maps
    image index to the checked path of an external image file (which may not exist).
    `problems` holds node-graph problems read with strict=False; `layout` what the checks
    learned for decoding (computed on first use when a Document is built by hand).
    """

    path: Path
    json: dict
    buffers: list[bytes]
    root: Path
    is_glb: bool
    problems: list[str] = field(default_factory=list)
    layout: Layout | None = None
    image_paths: dict[int, Path] = field(default_factory=dict)
    buffer_paths: dict[int, Path] = field(default_factory=dict)
    _cache: dict = field(default_factory=dict, repr=False)
    _decoded: int = field(default=0, repr=False)

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def warnings(self) -> list[str]:
        """Findings that do not stop reading, such as joints that no scene contains."""
        return list(self._layout().notes)

    def _layout(self) -> Layout:
        if self.layout is None:
            self.layout = structure.check_all(self.json, self.buffers, self.name, strict=False,
                                              raise_problems=False)[1]
        return self.layout

    def index_limit(self, index: int) -> int | None:
        """The vertex count accessor `index` indexes into, when it is used as indices."""
        return self._layout().index_limit.get(index)

    def has_data(self, index: int) -> bool:
        """Whether accessor `index` can be decoded (False for compressed or fallback data)."""
        return index not in self._layout().no_data

    def leave_unchecked(self, indices) -> None:
        """Treat accessors `indices` as holding no data: `validate` checks no value of an
        accessor whose bytes are misplaced in their buffer view, as the glTF-Validator."""
        self._layout().no_data.update(indices)

    def accessor(self, index: int) -> np.ndarray:
        """Stored values of accessor `index` as (count, components) in its component dtype.

        Read-only and cached: callers copy before they change it. Raises Unsupported for data
        that is compressed, and InputError for values the accessor's use rules out (indices
        past the vertices, non-finite geometry or key times).
        """
        key = ("raw", index)
        if key not in self._cache:
            layout = self._layout()
            acc = self.json["accessors"][index]
            if index in layout.no_data:
                raise self._no_data(index)
            self._spend(acc["count"] * COMPONENTS[acc["type"]] * DTYPES[acc["componentType"]].itemsize)
            array = decode_accessor(self.json, self.buffers, index, self.name)
            self._check_values(index, array, layout)
            array.flags.writeable = False
            self._cache[key] = array
        return self._cache[key]

    def _no_data(self, index: int) -> InputError:
        """Why accessor `index` has no bytes: compressed, or in a buffer declared without data."""
        missing = _missing_data(self.json, index, self.is_glb)
        if missing:
            return InputError(missing[1], self.name)
        return Unsupported(f"accessor {index} holds compressed data (Draco or meshopt), which "
                           "skellod cannot decode", self.name,
                           hint="decompress first, e.g. `gltf-transform copy` or `gltfpack -noq`")

    def floats(self, index: int) -> np.ndarray:
        """Accessor `index` as float64 (count, components), normalized integers mapped to [0, 1] / [-1, 1]."""
        key = ("float", index)
        if key not in self._cache:
            acc = self.json["accessors"][index]
            raw = self.accessor(index)
            self._spend(raw.size * 8)
            array = to_float(raw, acc["componentType"], acc.get("normalized", False))
            array.flags.writeable = False
            self._cache[key] = array
        return self._cache[key]

    def forget_floats(self) -> None:
        """Drop the float64 copies `floats` keeps (they are made again when asked for): on a big
        mesh they weigh as much as the file, and a long step may not need them."""
        for key in [k for k in self._cache if k[0] == "float"]:
            del self._cache[key]

    def image_bytes(self, index: int) -> tuple[bytes, str] | None:
        """Bytes and mime type of image `index` when it lives in a URI; None when in a buffer view."""
        image = self.json["images"][index]
        uri = image.get("uri")
        if uri is None:
            return None
        where = f"image {index}"
        if resources.is_data_uri(uri):
            data, mime = resources.decode_data_uri(uri, where, self.name)
            return data, image.get("mimeType") or mime or guess_mime(data)
        path = self.image_paths.get(index)
        if path is None:
            path = resources.resolve_uri(uri, self.path.parent, self.root, where, self.name)
        data = resources.read_resource(path, where, self.name)
        return data, image.get("mimeType") or guess_mime(data)

    def source_paths(self) -> list[Path]:
        """Every file this document was read from or refers to: the asset, buffers, images.

        An output must never replace one of them.
        """
        return [self.path, *self.buffer_paths.values(), *self.image_paths.values()]

    def _spend(self, nbytes: int) -> None:
        data = sum(len(b) for b in self.buffers) + len(str(self.path))
        budget = DECODE_BUDGET_BASE + DECODE_BUDGET_FACTOR * data
        if self._decoded + nbytes > budget:
            raise InputError(f"decoding its accessors would take more than {budget >> 20} MiB; "
                             "accessors claim far more data than the file holds", self.name)
        self._decoded += nbytes

    def _check_values(self, index: int, array: np.ndarray, layout: Layout) -> None:
        limit = layout.index_limit.get(index)
        if limit is not None and array.size and int(array.max()) >= limit:
            raise InputError(f"accessor {index}: index {int(array.max())} is past the {limit} "
                             "vertices it indexes", self.name)
        if index in layout.finite and array.dtype.kind == "f" and not np.isfinite(array).all():
            raise InputError(f"accessor {index} holds NaN or infinite values", self.name)


def read(path: str | Path, resource_root: str | Path | None = None, strict: bool = True,
         allow_compressed: bool = False) -> Document:
    """Read and check a glTF asset. Raises InputError (exit 2) on anything malformed.

    With `strict` False a broken node graph (cycle, two parents) is kept in `problems` instead.
    With `allow_compressed` a file is read for reports: a Draco or meshopt file, or one whose
    used accessors lie in a buffer declared without data (valid glTF, so `inspect` must read
    it); those accessors then cannot be decoded (`Document.has_data`).
    """
    path = Path(path)
    name = path.name
    if path.suffix.lower() not in SUFFIXES:
        raise InputError(f"unknown file type '{path.suffix}'; expected .gltf, .glb or .vrm", name)
    raw = resources.read_file(path, MAX_INPUT_BYTES, str(path))
    root = Path(resource_root) if resource_root else path.parent
    if not raw:
        raise InputError("file is empty", name)
    # a file cut inside the magic itself is a truncated GLB, not a foreign format
    is_glb = raw[:4] == b"glTF" or (len(raw) < 4 and b"glTF".startswith(raw))
    if not is_glb and path.suffix.lower() != ".gltf" and raw.lstrip()[:1] != b"{":
        raise InputError("not a GLB file (bad magic) and not glTF JSON", name)
    if is_glb:
        json_bytes, bin_chunk = _split_glb(raw, name)
    else:
        json_bytes, bin_chunk = raw, None
    gltf = _parse_json(json_bytes, name)
    structure.check_top(gltf, name)
    if not allow_compressed:
        refuse_unsupported(gltf, name)
    buffer_paths: dict[int, Path] = {}
    buffers = _load_buffers(gltf, bin_chunk, path, root, name, paths=buffer_paths)
    image_paths = _image_paths(gltf, path, root, name)
    graph, layout = structure.check_all(gltf, buffers, name, strict)
    _refuse_used_missing_data(gltf, layout, is_glb, name, reports=allow_compressed)
    return Document(path=path, json=gltf, buffers=buffers, root=root, is_glb=is_glb,
                    problems=graph, layout=layout, image_paths=image_paths,
                    buffer_paths=buffer_paths)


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
    if length < 20:
        raise InputError(f"GLB header says the file has {length} bytes; a header and a chunk "
                         "need 20", name)
    offset, chunks = 12, []
    while offset < length:
        if offset + 8 > length:
            raise InputError(f"GLB chunk header at byte {offset} is truncated", name)
        chunk_length, chunk_type = struct.unpack_from("<II", raw, offset)
        start = offset + 8
        if start + chunk_length > length:
            raise InputError(f"GLB chunk at byte {offset} claims {chunk_length} bytes, only "
                             f"{length - start} remain", name)
        if chunk_length % 4 and start + chunk_length < length:
            # the length includes the padding, so the next chunk header would be misread
            raise InputError(f"GLB chunk at byte {offset} has length {chunk_length}, not a "
                             "multiple of 4", name)
        chunks.append((chunk_type, raw[start:start + chunk_length]))
        offset = start + chunk_length
    if not chunks or chunks[0][0] != CHUNK_JSON:
        raise InputError("GLB does not start with a JSON chunk", name)
    if not chunks[0][1].strip(b" \t\r\n\0"):
        raise InputError("GLB JSON chunk is empty", name)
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

    def finite(token: str) -> float:
        value = float(token)
        if not math.isfinite(value):
            raise ValueError(f"number {token[:30]} is out of range")
        return value

    def bounded(token: str) -> int:
        if len(token.lstrip("-")) > MAX_INT_DIGITS:
            raise ValueError(f"integer of {len(token)} digits is out of range")
        return int(token)

    try:
        gltf = json.loads(text, parse_constant=no_constants, parse_float=finite, parse_int=bounded,
                          object_hook=_integral_floats_as_ints)
    except json.JSONDecodeError as exc:
        raise InputError(f"invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}",
                         name) from None
    except ValueError as exc:
        raise InputError(f"invalid JSON: {exc}", name) from None
    except RecursionError:
        raise InputError("JSON is nested too deeply", name) from None
    except MemoryError:
        raise InputError("JSON is too large to parse in memory", name) from None
    if not isinstance(gltf, dict):
        raise InputError("JSON root is not an object", name)
    if _LONE_SURROGATE_ESCAPE.search(text):
        _refuse_lone_surrogates(gltf, name)
    return gltf


# Properties whose values are glTF integers (indices, counts, sizes, enums), alone or in lists.
_INTEGER_KEYS = frozenset((
    "buffer", "bufferView", "byteOffset", "byteLength", "byteStride", "count", "componentType",
    "target", "mode", "indices", "material", "mesh", "skin", "camera", "skeleton",
    "inverseBindMatrices", "sampler", "input", "output", "node", "scene", "source", "index",
    "texCoord", "magFilter", "minFilter", "wrapS", "wrapT", "light", "children", "joints",
    "nodes"))
_INDEX_MAPS = ("attributes", "targets")


def _whole(value):
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, list):
        return [_whole(v) if isinstance(v, float) else v for v in value]
    return value


def _integral_floats_as_ints(obj: dict) -> dict:
    """JSON does not tell 1 from 1.0, and the glTF-Validator accepts `"count": 3.0`: an integer
    property written as a whole float is read as that integer."""
    for key in _INTEGER_KEYS.intersection(obj):
        obj[key] = _whole(obj[key])
    for key in _INDEX_MAPS:
        maps = obj.get(key)
        for mapping in [maps] if isinstance(maps, dict) else maps if isinstance(maps, list) else []:
            if isinstance(mapping, dict):
                for name, value in mapping.items():
                    mapping[name] = _whole(value)
    return obj


def _refuse_lone_surrogates(gltf: dict, name: str) -> None:
    """Strings must be valid Unicode: a lone UTF-16 surrogate cannot be printed or written."""
    stack = [(gltf, 0)]
    while stack:
        value, depth = stack.pop()
        if depth > MAX_DEPTH + 1:
            raise InputError(f"JSON is nested more than {MAX_DEPTH} levels deep", name)
        items = value.items() if isinstance(value, dict) else enumerate(value)
        for key, item in items:
            for s in (key, item):
                if isinstance(s, str):
                    try:
                        s.encode("utf-8")
                    except UnicodeEncodeError:
                        raise InputError(f"JSON string {s[:20]!r} holds a lone UTF-16 surrogate "
                                         "escape; it is not valid Unicode", name) from None
            if isinstance(item, (dict, list)):
                stack.append((item, depth + 1))


def refuse_unsupported(gltf: dict, name: str) -> None:
    """Raise Unsupported when the file uses an extension whose data skellod cannot decode."""
    used = gltf.get("extensionsUsed", [])
    required = gltf.get("extensionsRequired", [])
    names = [x for value in (required, used) if isinstance(value, list) for x in value]
    for ext in names:
        if isinstance(ext, str) and ext in UNSUPPORTED_EXTENSIONS:
            raise Unsupported(f"{UNSUPPORTED_EXTENSIONS[ext]} ({ext}) is not supported", name,
                              hint="decompress first, e.g. `gltf-transform copy` or `gltfpack -noq`")


def _refuse_used_missing_data(gltf: dict, layout: Layout, is_glb: bool, name: str,
                              reports: bool = False) -> None:
    """A buffer without data is valid while nothing uses an accessor that reads it.

    For `reports` only a GLB whose buffer 0 lacks its binary chunk is refused (a truncated
    file); a buffer without a uri is valid glTF, and a report needs no accessor data.
    """
    if not layout.no_data:
        return
    used = {holder[key] for holder, key in structure.accessor_refs(gltf)}
    for index in sorted(layout.no_data & used):
        missing = _missing_data(gltf, index, is_glb)
        if missing and (not reports or (is_glb and missing[0] == 0)):
            raise InputError(missing[1], name)


def _missing_data(gltf: dict, index: int, is_glb: bool) -> tuple[int, str] | None:
    """(buffer, why) accessor `index` of a checked tree cannot be read, when a buffer it reads
    was declared without data (no uri, and not the GLB binary chunk); None otherwise."""
    acc = gltf["accessors"][index]
    sparse = acc.get("sparse", {})
    for v in (acc.get("bufferView"), sparse.get("indices", {}).get("bufferView"),
              sparse.get("values", {}).get("bufferView")):
        if v is None:
            continue
        b = gltf["bufferViews"][v]["buffer"]
        buf = gltf["buffers"][b]
        if "uri" not in buf and not _is_fallback(buf):
            chunk = " and there is no GLB binary chunk" if is_glb and b == 0 else ""
            return b, f"accessor {index} reads buffer {b}, which has no uri{chunk}"
    return None


def _is_fallback(buf: dict) -> bool:
    """A meshopt fallback buffer: declared for loaders without the extension, may hold no data."""
    ext = buf.get("extensions")
    if not isinstance(ext, dict):
        return False
    return any(isinstance(ext.get(n), dict) and ext[n].get("fallback") is True for n in MESHOPT)


def _load_buffers(gltf: dict, bin_chunk: bytes | None, path: Path, root: Path,
                  name: str, paths: dict[int, Path] | None = None,
                  failed: list[InputError] | None = None) -> list[bytes]:
    """Bytes of every buffer: GLB chunk, data URI or a file inside `root`; `paths` gets the files.

    With `failed` given, a buffer that cannot be read (no file, a broken data URI, too short)
    is kept as a MissingBuffer and its error appended there instead of raised.
    """
    out = []
    for i, buf in enumerate(gltf.get("buffers", [])):
        try:
            out.append(_load_buffer(i, buf, bin_chunk, path, root, name, paths))
        except InputError as exc:
            if failed is None:
                raise
            failed.append(exc)
            out.append(MissingBuffer())
    return out


def _load_buffer(i: int, buf: dict, bin_chunk: bytes | None, path: Path, root: Path, name: str,
                 paths: dict[int, Path] | None) -> bytes:
    where = f"buffer {i}"
    uri = buf.get("uri")
    length = buf.get("byteLength")
    if uri is None:
        if i != 0 or bin_chunk is None:
            # valid while nothing reads it (a meshopt fallback, a placeholder): decoding
            # an accessor in it is the error
            return MissingBuffer()
        data = bin_chunk
    elif resources.is_data_uri(uri):
        data, _ = resources.decode_data_uri(uri, where, name)
    else:
        target = resources.resolve_uri(uri, path.parent, root, where, name)
        if paths is not None:
            paths[i] = target
        data = resources.read_resource(target, where, name)
    if not isinstance(length, int) or len(data) < length:
        raise InputError(f"{where} has {len(data)} bytes, its byteLength says {length}", name)
    return data


def _image_paths(gltf: dict, path: Path, root: Path, name: str) -> dict[int, Path]:
    """Checked paths of external images, resolved (never read) so a hostile URI fails early."""
    out = {}
    for i, image in enumerate(gltf.get("images", [])):
        uri = image.get("uri")
        if isinstance(uri, str) and not resources.is_data_uri(uri):
            out[i] = resources.resolve_uri(uri, path.parent, root, f"image {i}", name)
    return out


def guess_mime(data: bytes) -> str:
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return "image/png"
    if data[:3] == b"\xff\xd8\xff":
        return "image/jpeg"
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return "image/webp"
    if data[:4] == b"\xabKTX":
        return "image/ktx2"
    return "application/octet-stream"
