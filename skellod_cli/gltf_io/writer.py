"""Writing a changed Document: accessors pruned and repacked into one tightly packed buffer.

Repacking from scratch is what makes outputs valid where inputs were not: animation and inverse
bind matrix data lose their byte strides, sparse accessors become dense, min/max are recomputed,
and external or data-URI images are embedded so a GLB stands on its own.
"""

from __future__ import annotations

import copy
import json
import struct
from dataclasses import dataclass, field

import numpy as np

from skellod_cli.components import (
    ARRAY_BUFFER,
    COMPONENT_TYPES,
    DTYPES,
    ELEMENT_ARRAY_BUFFER,
    FLOAT,
)
from skellod_cli.errors import InputError
from skellod_cli.gltf_io.accessors import TYPE_OF_WIDTH, layout
from skellod_cli.gltf_io.influences import mesh_has_joints
from skellod_cli.gltf_io.reader import CHUNK_BIN, CHUNK_JSON, GLB_MAGIC, Document, guess_mime
from skellod_cli.gltf_io.structure import accessor_refs

ALIGN = 4


@dataclass
class Output:
    """A document being changed: a private copy of the JSON plus replaced accessor data.

    `data[i]` overrides the stored values (count, components) of accessor i; accessors not in it
    keep the input's values. `warnings` collects what the writer could not carry over.
    """

    doc: Document
    json: dict = None
    data: dict[int, np.ndarray] = field(default_factory=dict)
    prefix_of: dict[int, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def __post_init__(self):
        if self.json is None:
            self.json = copy.deepcopy(self.doc.json)

    def values(self, index: int) -> np.ndarray:
        """Stored values of accessor `index` as they will be written."""
        return self.data[index] if index in self.data else self.doc.accessor(index)

    def add_accessor(self, values: np.ndarray, ctype: int | None = None, type_: str | None = None,
                     normalized: bool = False) -> int:
        """Append an accessor holding `values` (count, components); returns its index."""
        values = np.asarray(values)
        if values.ndim == 1:
            values = values[:, None]
        ctype = ctype or COMPONENT_TYPES[values.dtype.newbyteorder("<")]
        acc = {"componentType": ctype, "count": int(len(values)),
               "type": type_ or TYPE_OF_WIDTH[values.shape[1]]}
        if normalized:
            acc["normalized"] = True
        accessors = self.json.setdefault("accessors", [])
        accessors.append(acc)
        self.data[len(accessors) - 1] = values.astype(DTYPES[ctype], copy=False)
        return len(accessors) - 1

    def like(self, index: int, values: np.ndarray) -> int:
        """Append an accessor of the same kind as accessor `index` (type, normalized) with `values`."""
        acc = self.json["accessors"][index]
        return self.add_accessor(values, acc["componentType"], acc["type"],
                                 acc.get("normalized", False))

    def like_from(self, other: Output, index: int, values: np.ndarray) -> int:
        """Append an accessor of the same kind as accessor `index` of another output."""
        acc = other.json["accessors"][index]
        return self.add_accessor(values, acc["componentType"], acc["type"],
                                 acc.get("normalized", False))

    def add_prefix(self, base: int, count: int) -> int:
        """Append an accessor reading the first `count` elements of accessor `base`'s buffer view.

        This is how LODs share one vertex buffer: each LOD's accessors have their own count on
        the same buffer views.
        """
        acc = {k: v for k, v in self.json["accessors"][base].items() if k in
               ("componentType", "type", "normalized", "name")}
        acc["count"] = int(count)
        self.json["accessors"].append(acc)
        index = len(self.json["accessors"]) - 1
        self.data[index] = self.values(base)[:count]
        self.prefix_of[index] = base
        return index


def glb_chunks(out: Output, image_uris: dict[int, str] | None = None) -> list:
    """The output as a GLB file: bytes-like pieces (header, JSON chunk, then each buffer view
    as a view of its values) to write one after the other. Nothing big is copied, so a big
    character never holds a second, encoded copy of its binary; images in `image_uris`
    (index -> URI) are referenced, not embedded."""
    gltf, pieces, length = _pack(out, image_uris)
    if length:
        gltf["buffers"] = [{"byteLength": length}]
    else:
        gltf.pop("buffers", None)
    text = _dump(gltf)
    text += b" " * (-len(text) % 4)
    pad = -length % 4
    size = 12 + 8 + len(text) + (8 + length + pad if length else 0)
    head = [struct.pack("<III", GLB_MAGIC, 2, size), struct.pack("<II", len(text), CHUNK_JSON),
            text]
    if not length:
        return head
    return [*head, struct.pack("<II", length + pad, CHUNK_BIN), *pieces, b"\0" * pad]


def gltf_chunks(out: Output, bin_name: str, image_uris: dict[int, str] | None = None
                ) -> tuple[bytes, list]:
    """The output as (.gltf JSON bytes, the .bin as bytes-like pieces, see glb_chunks); the JSON
    refers to the .bin as `bin_name`."""
    gltf, pieces, length = _pack(out, image_uris)
    if length:
        gltf["buffers"] = [{"byteLength": length, "uri": bin_name}]
    else:
        gltf.pop("buffers", None)
    return _dump(gltf, indent=True), pieces


def to_glb(out: Output, image_uris: dict[int, str] | None = None) -> bytes:
    """The output as GLB bytes (glb_chunks joined)."""
    return b"".join(glb_chunks(out, image_uris))


def _dump(gltf: dict, indent: bool = False) -> bytes:
    text = json.dumps(gltf, ensure_ascii=False, allow_nan=False,
                      indent=1 if indent else None, separators=None if indent else (",", ":"))
    return text.encode("utf-8")


def image_data(doc: Document, index: int) -> tuple[bytes, str]:
    """Bytes and mime type of the input's image `index`, from its buffer view or its URI."""
    image = doc.json["images"][index]
    if "bufferView" in image:
        view = doc.json["bufferViews"][image["bufferView"]]
        start = view.get("byteOffset", 0)
        raw = bytes(doc.buffers[view["buffer"]][start:start + view["byteLength"]])
        return raw, image.get("mimeType") or guess_mime(raw)
    return doc.image_bytes(index)


def _pack(out: Output, image_uris: dict[int, str] | None = None) -> tuple[dict, list, int]:
    """The JSON to write, and the one binary buffer as pieces laid end to end (each view's
    bytes, padding between them) with its length."""
    gltf = copy.deepcopy(out.json)
    data = dict(out.data)
    prefix_of = dict(out.prefix_of)
    source = _prune_accessors(gltf, data, prefix_of)
    usage = _usage(gltf)
    pieces: list = []
    length = 0
    views: list[dict] = []

    def add_view(raw, target: int | None = None, stride: int | None = None) -> int:
        nonlocal length
        pad = -length % ALIGN
        if pad:
            pieces.append(b"\0" * pad)
            length += pad
        size = memoryview(raw).nbytes
        view = {"buffer": 0, "byteOffset": length, "byteLength": size}
        if stride:
            view["byteStride"] = stride
        if target:
            view["target"] = target
        pieces.append(raw)
        length += size
        views.append(view)
        return len(views) - 1

    inputs = _animation_inputs(gltf)
    shared = set(prefix_of.values())
    for i, acc in enumerate(gltf.get("accessors", [])):
        if i not in data and "bufferView" not in acc and "sparse" not in acc:
            continue  # all zeros by definition; nothing to store
        values = data[i] if i in data else out.doc.accessor(source[i])
        if values.dtype.kind == "f" and not np.isfinite(values).all():
            # JSON cannot hold the bounds, and no validator accepts the data
            raise InputError(f"accessor {source[i]} holds NaN or infinite values", out.doc.name)
        acc.pop("sparse", None)
        acc.pop("byteOffset", None)
        acc["count"] = int(len(values))
        if i in prefix_of:
            acc["bufferView"] = gltf["accessors"][prefix_of[i]]["bufferView"]
        else:
            vertex = usage.get(i) == ARRAY_BUFFER
            raw, stride = _encode(values, acc, vertex)
            # vertex accessors sharing a buffer view need an explicit byteStride
            if vertex and i in shared and stride is None:
                stride = len(raw) // max(1, len(values))
            acc["bufferView"] = add_view(raw, usage.get(i), stride)
        if "min" in acc or "max" in acc or usage.get(("POSITION", i)) or i in inputs:
            _bounds(acc, values)
    embedded: dict[bytes, int] = {}  # identical images share one buffer view
    for i, image in enumerate(gltf.get("images", [])):
        if image_uris and i in image_uris:
            image.pop("bufferView", None)
            image["uri"] = image_uris[i]
            continue
        try:
            data_bytes, mime = image_data(out.doc, i)
        except Exception as exc:  # a missing texture should not sink the skeleton work
            out.warnings.append(f"image {i} kept as an external reference: {getattr(exc, 'message', exc)}")
            continue
        image.pop("uri", None)
        image["mimeType"] = mime
        if data_bytes not in embedded:
            embedded[data_bytes] = add_view(data_bytes)
        image["bufferView"] = embedded[data_bytes]
    if views:
        gltf["bufferViews"] = views
    else:
        gltf.pop("bufferViews", None)
    _drop_idle_skins(gltf)
    _drop_empty_arrays(gltf)
    return gltf, pieces, length


def _drop_idle_skins(gltf: dict) -> None:
    """Leave out the skin of a node without a mesh, or whose mesh has no JOINTS_n: it moves
    nothing, and glTF forbids it."""
    meshes = gltf.get("meshes", [])
    for node in gltf.get("nodes", []):
        if "skin" in node and ("mesh" not in node or not mesh_has_joints(meshes[node["mesh"]])):
            del node["skin"]


# Optional glTF arrays below the top level; glTF requires every array it defines to hold an item.
_OPTIONAL_ARRAYS = {"nodes": ("children", "weights"), "scenes": ("nodes",), "meshes": ("weights",)}


def _drop_empty_arrays(gltf: dict) -> None:
    """Leave out the empty optional arrays an input may carry (`"animations": []`, a node's
    `"children": []`), which the glTF-Validator reports as EMPTY_ENTITY; extras are kept."""
    for key in [k for k, v in gltf.items() if v == [] and k != "extras"]:
        del gltf[key]
    for kind, keys in _OPTIONAL_ARRAYS.items():
        for item in gltf.get(kind, []):
            for key in keys:
                if item.get(key) == []:
                    del item[key]
    for mesh in gltf.get("meshes", []):
        for prim in mesh.get("primitives", []):
            if prim.get("targets") == []:
                del prim["targets"]


def _encode(values: np.ndarray, acc: dict, vertex: bool) -> tuple[np.ndarray, int | None]:
    """Bytes (b,) uint8 of (count, components) values in the accessor's layout, and a byteStride
    if needed; a view of `values` where its layout already is the stored one."""
    dtype = DTYPES[acc["componentType"]]
    cols, rows, padded = layout(acc["componentType"], acc["type"])
    values = np.ascontiguousarray(values, dtype=dtype).reshape(len(values), cols, rows)
    if padded != rows:
        values = np.pad(values, ((0, 0), (0, 0), (0, padded - rows)))
    rowbytes = values.reshape(len(values), -1).view(np.uint8)
    size = rowbytes.shape[1]
    # Vertex attribute elements must start on 4-byte boundaries; pad each element when they do not.
    if vertex and size % 4:
        stride = size + (-size % 4)
        rowbytes = np.pad(rowbytes, ((0, 0), (0, stride - size)))
        return rowbytes.reshape(-1), stride
    return rowbytes.reshape(-1), None


def _bounds(acc: dict, values: np.ndarray) -> None:
    if not len(values):
        return
    lo, hi = values.min(axis=0), values.max(axis=0)
    if acc["componentType"] == FLOAT:
        acc["min"] = [float(np.float32(x)) for x in lo]
        acc["max"] = [float(np.float32(x)) for x in hi]
    else:
        acc["min"] = [int(x) for x in lo]
        acc["max"] = [int(x) for x in hi]


def _usage(gltf: dict) -> dict:
    """Buffer view target of each accessor (vertex data or indices), and which are POSITIONs."""
    usage: dict = {}
    for mesh in gltf.get("meshes", []):
        for prim in mesh.get("primitives", []):
            for name, a in prim.get("attributes", {}).items():
                usage[a] = ARRAY_BUFFER
                if name == "POSITION":
                    usage[("POSITION", a)] = True
            for target in prim.get("targets", []):
                for name, a in target.items():
                    usage[a] = ARRAY_BUFFER
                    if name == "POSITION":
                        usage[("POSITION", a)] = True
            if "indices" in prim:
                usage[prim["indices"]] = ELEMENT_ARRAY_BUFFER
    return usage


def _animation_inputs(gltf: dict) -> set[int]:
    return {s["input"] for a in gltf.get("animations", []) for s in a.get("samplers", [])}


def _prune_accessors(gltf: dict, data: dict, prefix_of: dict) -> list[int]:
    """Drop accessors nothing refers to any more (replaced skin data), remapping every reference.

    Returns, for each kept accessor, its index before pruning.
    """
    accessors = gltf.get("accessors", [])
    referenced = {c[k] for c, k in accessor_refs(gltf)}
    used = sorted(referenced | {prefix_of[i] for i in referenced if i in prefix_of})
    if len(used) == len(accessors):
        return used
    remap = {old: new for new, old in enumerate(used)}
    for container, key in list(accessor_refs(gltf)):
        container[key] = remap[container[key]]
    gltf["accessors"] = [accessors[i] for i in used]
    moved = {remap[i]: v for i, v in data.items() if i in remap}
    data.clear()
    data.update(moved)
    bases = {remap[i]: remap[b] for i, b in prefix_of.items() if i in remap}
    prefix_of.clear()
    prefix_of.update(bases)
    if not gltf["accessors"]:
        del gltf["accessors"]
    return used
