"""A generated corpus of hostile, malformed and valid-but-unusual glTF inputs.

Every case is built in code from one small skinned character (`rig()`), drawn here:

    Armature (0)
    ├── Hips (1)            joint 0, at y = 0
    │   └── Spine (2)       joint 1, at y = 1, rotated by the animation "Bend"
    │       └── Head (3)    joint 2, at y = 2
    └── Body (4)            mesh 0 (a 2 x 4 vertex strip, 6 triangles), skin 0

`cases()` returns `Case`s: the files to write into an empty asset folder, which file is the
input, the exit code each command must give, and words its error message must contain. Files
outside the asset folder that hostile URIs aim at are written by the test into `../outside/`
with exactly the size the URI's buffer declares, so a reader that followed the URI would
succeed silently instead of failing: only the audit of opened paths can tell.
"""

from __future__ import annotations

import base64
import copy
import json
import struct
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from glb import pack

from skellod_cli.components import BYTE, FLOAT, SHORT
from skellod_cli.components import UNSIGNED_BYTE as UBYTE
from skellod_cli.components import UNSIGNED_INT as UINT
from skellod_cli.components import UNSIGNED_SHORT as USHORT
from skellod_cli.gltf_io.reader import CHUNK_BIN, CHUNK_JSON, GLB_MAGIC
from skellod_cli.gltf_io.writer import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER

COMMANDS = ("inspect", "validate", "build", "init", "verify", "batch")
SECRET_NAME = "secret.bin"     # in ../outside/, what hostile buffer URIs aim at
SECRET_IMAGE = "secret.png"

# Expected exit codes per command for the common kinds of input. `validate` reports what it
# can still read as findings (exit 1) and the rest as unreadable (exit 2).
MALFORMED = {"inspect": {2}, "validate": {1, 2}, "build": {2}, "init": {2}, "verify": {2},
             "batch": {1}}
# Readable by every command; only the build (or the data a build decodes) fails.
BUILD_ONLY = {"inspect": {0}, "validate": {0, 1, 2}, "build": {2}, "init": {0, 2},
              "verify": {2}, "batch": {1}}
SKINNED_OK = {"inspect": {0}, "validate": {0, 1}, "build": {0}, "init": {0}, "verify": {0},
              "batch": {0}}
UNSKINNED_OK = {"inspect": {0}, "validate": {0, 1, 2}, "build": {2}, "init": {2}, "verify": {2},
                "batch": {1}}
COMPRESSED_OK = {"inspect": {0}, "validate": {0, 1}, "build": {2}, "init": {0, 2},
                 "verify": {2}, "batch": {1}}
# A bad sidecar beside a good character: `init` refuses because the sidecar exists.
BAD_SIDECAR = {"inspect": {2}, "validate": {1, 2}, "build": {2}, "init": {2}, "verify": {2},
               "batch": {1}}
GRAPH = {**MALFORMED, "validate": {1, 2}}


@dataclass(frozen=True)
class Link:
    """A symbolic link to `target` (relative to the link's folder)."""

    target: str


@dataclass(frozen=True)
class Fifo:
    """A named pipe: reading it would block forever."""


@dataclass(frozen=True)
class Folder:
    """An empty folder."""


@dataclass(frozen=True)
class Case:
    """One input folder and what every command must do with it.

    files   relative path -> bytes (or Link / Fifo / Folder) written into the asset folder
    input   the file every command is given
    expect  command -> allowed exit codes
    words   text every error message of inspect, build and batch must contain
    valid   the Khronos glTF-Validator reports no error (then inspect must exit 0)
    secret  size of ../outside/secret.bin (the byteLength a hostile URI declares)
    args    extra arguments per command
    """

    name: str
    category: str
    files: dict
    input: str
    expect: dict
    words: tuple[str, ...] = ()
    valid: bool = False
    secret: int = 64
    args: dict = field(default_factory=dict)


# --- building glTF in code ---------------------------------------------------------------------


class Blob:
    """A binary buffer under construction: each added array becomes one aligned buffer view."""

    def __init__(self):
        self.data = bytearray()
        self.views: list[dict] = []

    def view(self, raw: bytes, target: int | None = None, stride: int | None = None) -> int:
        self.data.extend(b"\0" * (-len(self.data) % 4))
        view = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(raw)}
        if target:
            view["target"] = target
        if stride:
            view["byteStride"] = stride
        self.data.extend(raw)
        self.views.append(view)
        return len(self.views) - 1


def _accessor(gltf: dict, blob: Blob, values, ctype: int, type_: str, target=None,
              minmax: bool = False, normalized: bool = False) -> int:
    dtype = {FLOAT: "<f4", UBYTE: "u1", USHORT: "<u2", UINT: "<u4", BYTE: "i1", SHORT: "<i2"}[ctype]
    arr = np.asarray(values).astype(dtype)
    count = len(arr)
    acc = {"bufferView": blob.view(arr.tobytes(), target), "componentType": ctype,
           "count": count, "type": type_}
    if normalized:
        acc["normalized"] = True
    if minmax:
        flat = arr.reshape(count, -1)
        acc["min"] = [float(x) for x in flat.min(axis=0)]
        acc["max"] = [float(x) for x in flat.max(axis=0)]
    gltf.setdefault("accessors", []).append(acc)
    return len(gltf["accessors"]) - 1


def rig(animated: bool = True, names=("Hips", "Spine", "Head")) -> tuple[dict, bytes]:
    """The small skinned character drawn in the module docstring: (glTF JSON, buffer bytes)."""
    gltf: dict = {"asset": {"version": "2.0", "generator": "skellod hostile corpus"},
                  "scene": 0, "scenes": [{"nodes": [0]}]}
    blob = Blob()
    xs, ys = np.meshgrid([-0.5, 0.5], [0.0, 1.0, 2.0, 3.0])
    positions = np.stack([xs.ravel(), ys.ravel(), np.zeros(8)], axis=1)
    normals = np.tile([0.0, 0.0, 1.0], (8, 1))
    # rows 0..3 of the strip: Hips, Hips+Spine, Spine+Head, Head; unused slots joint 0, weight 0
    per_row_joints = [[0, 0, 0, 0], [0, 1, 0, 0], [1, 2, 0, 0], [2, 0, 0, 0]]
    per_row_weights = [[1, 0, 0, 0], [0.5, 0.5, 0, 0], [0.5, 0.5, 0, 0], [1, 0, 0, 0]]
    joints = np.repeat(per_row_joints, 2, axis=0)
    weights = np.repeat(per_row_weights, 2, axis=0)
    quads = [(2 * r, 2 * r + 1, 2 * r + 3, 2 * r, 2 * r + 3, 2 * r + 2) for r in range(3)]
    indices = np.array(quads).ravel()
    attrs = {
        "POSITION": _accessor(gltf, blob, positions, FLOAT, "VEC3", ARRAY_BUFFER, minmax=True),
        "NORMAL": _accessor(gltf, blob, normals, FLOAT, "VEC3", ARRAY_BUFFER),
        "JOINTS_0": _accessor(gltf, blob, joints, UBYTE, "VEC4", ARRAY_BUFFER),
        "WEIGHTS_0": _accessor(gltf, blob, weights, FLOAT, "VEC4", ARRAY_BUFFER),
    }
    idx = _accessor(gltf, blob, indices, USHORT, "SCALAR", ELEMENT_ARRAY_BUFFER)
    ibm = np.tile(np.eye(4), (3, 1, 1))
    ibm[1, 3, 1], ibm[2, 3, 1] = -1.0, -2.0  # column-major: translation is the last row here
    ibm_acc = _accessor(gltf, blob, ibm.reshape(3, 16), FLOAT, "MAT4")
    gltf["nodes"] = [
        {"name": "Armature", "children": [1, 4]},
        {"name": names[0], "children": [2]},
        {"name": names[1], "children": [3], "translation": [0, 1, 0]},
        {"name": names[2], "translation": [0, 1, 0]},
        {"name": "Body", "mesh": 0, "skin": 0},
    ]
    gltf["meshes"] = [{"name": "Body", "primitives": [{"attributes": attrs, "indices": idx}]}]
    gltf["skins"] = [{"joints": [1, 2, 3], "inverseBindMatrices": ibm_acc, "skeleton": 1}]
    if animated:
        times = _accessor(gltf, blob, [0.0, 0.5, 1.0], FLOAT, "SCALAR", minmax=True)
        quats = [[0, 0, 0, 1], [0, 0, np.sin(0.25), np.cos(0.25)], [0, 0, 0, 1]]
        rot = _accessor(gltf, blob, quats, FLOAT, "VEC4")
        gltf["animations"] = [{"name": "Bend", "samplers": [{"input": times, "output": rot}],
                               "channels": [{"sampler": 0, "target": {"node": 2,
                                                                      "path": "rotation"}}]}]
    gltf["bufferViews"] = blob.views
    gltf["buffers"] = [{"byteLength": len(blob.data)}]
    return gltf, bytes(blob.data)


def unskinned() -> tuple[dict, bytes]:
    """One triangle on one node: the simplest visible glTF."""
    gltf: dict = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}]}
    blob = Blob()
    pos = _accessor(gltf, blob, [[0, 0, 0], [1, 0, 0], [0, 1, 0]], FLOAT, "VEC3", ARRAY_BUFFER,
                    minmax=True)
    idx = _accessor(gltf, blob, [0, 1, 2], USHORT, "SCALAR", ELEMENT_ARRAY_BUFFER)
    gltf["nodes"] = [{"name": "Triangle", "mesh": 0}]
    gltf["meshes"] = [{"primitives": [{"attributes": {"POSITION": pos}, "indices": idx}]}]
    gltf["bufferViews"] = blob.views
    gltf["buffers"] = [{"byteLength": len(blob.data)}]
    return gltf, bytes(blob.data)


def glb(gltf: dict, binary: bytes | None) -> bytes:
    """GLB bytes of compact JSON and the BIN chunk (if any)."""
    return pack(json.dumps(gltf, separators=(",", ":"), ensure_ascii=False).encode(), binary)


def data_uri(data: bytes, mime: str = "application/octet-stream") -> str:
    return f"data:{mime};base64," + base64.b64encode(data).decode()


def embedded(gltf: dict, binary: bytes) -> bytes:
    """.gltf bytes with the buffer inlined as a data URI."""
    gltf = copy.deepcopy(gltf)
    gltf["buffers"][0]["uri"] = data_uri(binary)
    return json.dumps(gltf, ensure_ascii=False).encode()


def external(gltf: dict, uri: str) -> bytes:
    """.gltf bytes whose buffer 0 is the file `uri`."""
    gltf = copy.deepcopy(gltf)
    gltf["buffers"][0]["uri"] = uri
    return json.dumps(gltf, ensure_ascii=False).encode()


def mutated(fn: Callable[[dict], object], base=rig) -> tuple[dict, bytes]:
    gltf, binary = base()
    fn(gltf)
    return gltf, binary


def _glb_case(name, category, gltf, binary, expect, words=(), **kw) -> Case:
    return Case(name, category, {"a.glb": glb(gltf, binary)}, "a.glb", expect, tuple(words), **kw)


def _json_case(name, category, text: bytes, expect, words=(), **kw) -> Case:
    return Case(name, category, {"a.gltf": text}, "a.gltf", expect, tuple(words), **kw)


# --- the corpus --------------------------------------------------------------------------------


def glb_container() -> list[Case]:
    """Truncation at every chunk boundary and around it, bad magic and versions, lying lengths."""
    gltf, binary = rig()
    good = glb(gltf, binary)
    json_len = struct.unpack_from("<I", good, 12)[0]
    json_end = 20 + json_len
    bin_start = json_end + 8
    cuts = sorted({1, 4, 8, 11, 12, 15, 16, 19, 20, 21, json_end - 1, json_end, json_end + 4,
                   bin_start - 1, bin_start, bin_start + 1, (bin_start + len(good)) // 2,
                   len(good) - 1})
    out = [Case("glb-empty", "glb", {"a.glb": b""}, "a.glb", MALFORMED, ("empty",))]
    for cut in cuts:
        out.append(Case(f"glb-truncated-at-{cut}", "glb", {"a.glb": good[:cut]}, "a.glb",
                        MALFORMED, ("truncated",)))
        if cut > 20:
            # truncated, with the header's length rewritten to match: chunks now lie
            fixed = struct.pack("<III", GLB_MAGIC, 2, cut) + good[12:cut]
            out.append(Case(f"glb-cut-consistent-at-{cut}", "glb", {"a.glb": fixed}, "a.glb",
                            MALFORMED, ()))

    def patched(offset: int, fmt: str, value) -> bytes:
        data = bytearray(good)
        struct.pack_into(fmt, data, offset, value)
        return bytes(data)

    for magic in (b"glTf", b"GLTF", b"\0\0\0\0", b"PK\x03\x04"):
        out.append(Case(f"glb-magic-{magic.hex()}", "glb", {"a.glb": magic + good[4:]}, "a.glb",
                        MALFORMED, ("bad magic",)))
    for version in (0, 1, 3, 0xFFFFFFFF):
        out.append(Case(f"glb-version-{version}", "glb", {"a.glb": patched(4, "<I", version)},
                        "a.glb", MALFORMED, (f"version {version}",)))
    for length in (0, 12, 19, len(good) + 1, 0xFFFFFFFF):
        out.append(Case(f"glb-length-{length}", "glb", {"a.glb": patched(8, "<I", length)},
                        "a.glb", MALFORMED, ()))
    for length in (0xFFFFFFFF, 0x7FFFFFF0, json_len + 4):
        out.append(Case(f"glb-json-chunk-length-{length}", "glb",
                        {"a.glb": patched(12, "<I", length)}, "a.glb", MALFORMED, ()))
    out.append(Case("glb-bin-chunk-length-huge", "glb",
                    {"a.glb": patched(json_end, "<I", 0xFFFFFFF0)}, "a.glb", MALFORMED,
                    ("claims",)))
    out.append(Case("glb-json-chunk-not-first", "glb", {"a.glb": patched(16, "<I", CHUNK_BIN)},
                    "a.glb", MALFORMED, ("JSON chunk",)))
    empty_json = struct.pack("<III", GLB_MAGIC, 2, 20) + struct.pack("<II", 0, CHUNK_JSON)
    out.append(Case("glb-json-chunk-empty", "glb", {"a.glb": empty_json}, "a.glb", MALFORMED,
                    ("empty",)))
    latin1 = json.dumps({"asset": {"version": "2.0"}, "nodes": [{"name": "é"}]}).replace(
        "\\u00e9", "\xe9").encode("latin-1")
    latin1 += b" " * (-len(latin1) % 4)
    out.append(Case("glb-json-not-utf8", "glb", {"a.glb": pack(latin1)}, "a.glb",
                    MALFORMED, ("UTF-8",)))
    out.append(Case("glb-json-array", "glb", {"a.glb": pack(b"[1, 2]  ")}, "a.glb",
                    MALFORMED, ("not an object",)))
    no_bin = glb(gltf, None)
    out.append(Case("glb-bin-chunk-missing", "glb", {"a.glb": no_bin}, "a.glb", MALFORMED,
                    ("no uri and there is no GLB binary chunk",)))
    short = copy.deepcopy(gltf)
    short["buffers"][0]["byteLength"] = len(binary) + 400
    out.append(_glb_case("glb-bin-chunk-shorter-than-byteLength", "glb", short, binary,
                         MALFORMED, ("byteLength",)))
    out.append(Case("glb-as-vrm", "glb", {"a.vrm": good}, "a.vrm", SKINNED_OK, valid=True))
    return out


def json_text() -> list[Case]:
    """Broken JSON, non-finite and out-of-range numbers, deep nesting, bad Unicode."""
    gltf, binary = rig()
    text = embedded(gltf, binary).decode()
    marker = '"translation": [0, 1, 0]'
    assert marker in text

    def variant(name, new: str, words, expect=MALFORMED) -> Case:
        return _json_case(f"json-{name}", "json", text.replace(marker, new, 1).encode(), expect,
                          words)

    out = [
        _json_case("json-invalid", "json", b"{not json", MALFORMED, ("invalid JSON",)),
        _json_case("json-truncated", "json", text[: len(text) // 2].encode(), MALFORMED,
                   ("invalid JSON",)),
        _json_case("json-root-array", "json", b"[]", MALFORMED, ("not an object",)),
        _json_case("json-root-string", "json", b'"glTF"', MALFORMED, ("not an object",)),
        _json_case("json-empty-object", "json", b"{}", MALFORMED, ("asset.version",)),
        _json_case("json-not-utf8", "json", b'{"asset": {"version": "2.0", "x": "\xff"}}',
                   MALFORMED, ("UTF-8",)),
        variant("nan", '"translation": [NaN, 1, 0]', ("NaN",)),
        variant("infinity", '"translation": [Infinity, 1, 0]', ("Infinity",)),
        variant("minus-infinity", '"translation": [-Infinity, 1, 0]', ("Infinity",)),
        variant("float-overflow", '"translation": [1e400, 1, 0]', ("out of range",)),
        variant("int-overflow", '"translation": [' + "9" * 400 + ", 1, 0]", ("out of range",)),
        variant("int-2-64", '"translation": [18446744073709551616, 1, 0]', (),
                {**SKINNED_OK, "validate": {0, 1}, "verify": {0, 1}}),
        variant("nested-array-100k", '"translation": [0, 1, 0], "extras": '
                + "[" * 100_000 + "]" * 100_000, ("nested",)),
        variant("nested-object-70", '"translation": [0, 1, 0], "extras": '
                + '{"a":' * 70 + "1" + "}" * 70, ("nested",)),
        variant("lone-surrogate", '"translation": [0, 1, 0], "name": "\\ud800x"', ("surrogate",)),
    ]
    counted = text.replace('"count": 8', '"count": 100000000000000000000', 1)
    out.append(_json_case("json-count-1e20", "json", counted.encode(), MALFORMED,
                          ("out of range",)))
    bom = ("\ufeff" + text).encode()
    out.append(_json_case("json-utf8-bom", "json", bom, SKINNED_OK))
    return out


def top_level() -> list[Case]:
    """The document's outer shape: asset, array types, extension lists, buffer declarations."""
    def case(name, fn, words, expect=MALFORMED):
        gltf, binary = mutated(fn)
        return _glb_case(f"top-{name}", "top", gltf, binary, expect, words)

    return [
        case("asset-missing", lambda g: g.pop("asset"), ("asset.version",)),
        case("version-1", lambda g: g["asset"].update(version="1.0"), ("version 1.0",)),
        case("version-3", lambda g: g["asset"].update(version="3.0"), ("version 3.0",)),
        case("version-number", lambda g: g["asset"].update(version=2.0), ("asset.version",)),
        case("nodes-object", lambda g: g.update(nodes={"0": {}}), ("'nodes' must be an array",)),
        case("nodes-entries-numbers", lambda g: g.update(nodes=[1, 2]), ("must be an object",)),
        case("meshes-null", lambda g: g.update(meshes=None), ("/meshes is null",)),
        case("extensions-used-number", lambda g: g.update(extensionsUsed=5), ("extensionsUsed",)),
        case("extensions-used-objects", lambda g: g.update(extensionsUsed=[{}]),
             ("extensionsUsed",)),
        case("node-extensions-list", lambda g: g["nodes"][1].update(extensions=[1]),
             ("'extensions' must be an object",)),
        case("byteLength-negative", lambda g: g["buffers"][0].update(byteLength=-1),
             ("byteLength",)),
        case("byteLength-2-64", lambda g: g["buffers"][0].update(byteLength=2**64),
             ("byteLength",)),
        case("byteLength-string", lambda g: g["buffers"][0].update(byteLength="12"),
             ("byteLength",)),
        case("buffer-uri-number", lambda g: g["buffers"][0].update(uri=7), ("uri must be",)),
        case("image-uri-list", lambda g: g.update(images=[{"uri": ["a.png"]}]),
             ("uri must be",)),
    ]


# Every place that names another object: (label, kind of array, setter on a rig's JSON).
def _references() -> list[tuple[str, str, Callable[[dict, object], None]]]:
    def prim(g):
        return g["meshes"][0]["primitives"][0]

    def with_texture(g, v):
        g["images"] = [{"uri": "tex.png"}]
        g["textures"] = [{"source": 0}]
        g["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": v}}}]
        prim(g)["material"] = 0

    return [
        ("scene-nodes", "node", lambda g, v: g["scenes"][0].update(nodes=[v])),
        ("scene", "scene", lambda g, v: g.update(scene=v)),
        ("node-child", "node", lambda g, v: g["nodes"][3].update(children=[v])),
        ("node-mesh", "mesh", lambda g, v: g["nodes"][4].update(mesh=v)),
        ("node-skin", "skin", lambda g, v: g["nodes"][4].update(skin=v)),
        ("node-camera", "camera", lambda g, v: g["nodes"][3].update(camera=v)),
        ("attribute-position", "accessor", lambda g, v: prim(g)["attributes"].update(POSITION=v)),
        ("attribute-joints", "accessor", lambda g, v: prim(g)["attributes"].update(JOINTS_0=v)),
        ("indices", "accessor", lambda g, v: prim(g).update(indices=v)),
        ("material", "material", lambda g, v: prim(g).update(material=v)),
        ("target-position", "accessor", lambda g, v: prim(g).update(targets=[{"POSITION": v}])),
        ("skin-joint", "node", lambda g, v: g["skins"][0]["joints"].append(v)),
        ("skin-skeleton", "node", lambda g, v: g["skins"][0].update(skeleton=v)),
        ("skin-ibm", "accessor", lambda g, v: g["skins"][0].update(inverseBindMatrices=v)),
        ("channel-sampler", "sampler", lambda g, v: g["animations"][0]["channels"][0].update(sampler=v)),
        ("channel-node", "node", lambda g, v: g["animations"][0]["channels"][0]["target"].update(node=v)),
        ("sampler-input", "accessor", lambda g, v: g["animations"][0]["samplers"][0].update(input=v)),
        ("sampler-output", "accessor", lambda g, v: g["animations"][0]["samplers"][0].update(output=v)),
        ("accessor-view", "bufferView", lambda g, v: g["accessors"][0].update(bufferView=v)),
        ("view-buffer", "buffer", lambda g, v: g["bufferViews"][0].update(buffer=v)),
        ("sparse-indices-view", "bufferView", lambda g, v: g["accessors"][0].update(sparse={
            "count": 1, "indices": {"bufferView": v, "componentType": USHORT},
            "values": {"bufferView": 0}})),
        ("sparse-values-view", "bufferView", lambda g, v: g["accessors"][0].update(sparse={
            "count": 1, "indices": {"bufferView": 4, "componentType": USHORT},
            "values": {"bufferView": v}})),
        ("texture-source", "image", lambda g, v: g.update(images=[{"uri": "t.png"}],
                                                          textures=[{"source": v}])),
        ("texture-sampler", "sampler", lambda g, v: g.update(textures=[{"sampler": v}])),
        ("image-view", "bufferView", lambda g, v: g.update(images=[{"bufferView": v,
                                                                    "mimeType": "image/png"}])),
        ("material-texture", "texture", with_texture),
        ("instancing-attribute", "accessor", lambda g, v: g["nodes"][3].update(extensions={
            "EXT_mesh_gpu_instancing": {"attributes": {"TRANSLATION": v}}})),
    ]


def index_ranges() -> list[Case]:
    """Each reference one past its array; a few of them also negative, fractional, boolean,
    a string and beyond 64 bits."""
    gltf, _ = rig()
    sizes = {"node": len(gltf["nodes"]), "mesh": 1, "skin": 1, "camera": 0, "accessor":
             len(gltf["accessors"]), "material": 0, "sampler": 1, "bufferView":
             len(gltf["bufferViews"]), "buffer": 1, "scene": 1, "image": 1, "texture": 1}
    out = []
    for label, kind, setter in _references():
        n = sizes[kind] if label not in ("texture-sampler",) else 0
        if label == "material-texture":
            n = 1

        def fn(g, setter=setter, n=n):
            setter(g, n)

        gltf_, binary = mutated(fn)
        out.append(_glb_case(f"ref-{label}-past-end", "index", gltf_, binary, MALFORMED,
                             ("refers to",)))
        if label in ("node-mesh", "skin-joint", "sampler-input", "accessor-view", "view-buffer",
                     "scene-nodes", "channel-node"):
            for tag, bad in (("negative", -1), ("fraction", 1.5), ("bool", True),
                             ("string", "0"), ("huge", 2**64 - 1)):
                def fn2(g, setter=setter, bad=bad):
                    setter(g, bad)

                gltf_, binary = mutated(fn2)
                out.append(_glb_case(f"ref-{label}-{tag}", "index", gltf_, binary, MALFORMED,
                                     ("refers to",)))
    return out


def accessor_overflow() -> list[Case]:
    """Counts, offsets, strides and lengths that reach past the data, and sparse accessors."""
    def case(name, fn, words=(), expect=MALFORMED):
        gltf, binary = mutated(fn)
        return _glb_case(f"acc-{name}", "accessor", gltf, binary, expect, words)

    pos = 0  # POSITION accessor / buffer view of the rig
    out = [case(f"count-{n}", lambda g, n=n: g["accessors"][pos].update(count=n), ("count",))
           for n in (0, -1, 2**31, 2**32, 2**53, 2**64 - 1)]
    out += [
        case("count-one-past-view", lambda g: g["accessors"][pos].update(count=9),
             ("past the end of buffer view",)),
        case("offset-past-view", lambda g: g["accessors"][pos].update(byteOffset=96),
             ("past the end of buffer view",)),
        case("offset-2-62", lambda g: g["accessors"][pos].update(byteOffset=2**62),
             ("byteOffset",)),
        case("offset-misaligned", lambda g: g["accessors"][pos].update(byteOffset=2),
             ("past the end of buffer view",)),
        case("offset-without-view", lambda g: g["accessors"][pos].update(byteOffset=4) or
             g["accessors"][pos].pop("bufferView"), ("without a bufferView",)),
        case("view-past-buffer", lambda g: g["bufferViews"][pos].update(byteLength=10**6),
             ("past the end of buffer",)),
        case("view-offset-huge", lambda g: g["bufferViews"][pos].update(byteOffset=2**53),
             ("past the end of buffer",)),
        case("view-offset-beyond-2-53", lambda g: g["bufferViews"][pos].update(byteOffset=2**60),
             ("byteOffset",)),
        case("view-length-zero", lambda g: g["bufferViews"][pos].update(byteLength=0),
             ("byteLength",)),
        case("view-length-negative", lambda g: g["bufferViews"][pos].update(byteLength=-96),
             ("byteLength",)),
        case("stride-3", lambda g: g["bufferViews"][pos].update(byteStride=3), ("byteStride",)),
        case("stride-256", lambda g: g["bufferViews"][pos].update(byteStride=256),
             ("byteStride",)),
        case("stride-below-element", lambda g: g["bufferViews"][pos].update(byteStride=8),
             ("do not fit",)),
        case("stride-reads-past-view", lambda g: g["bufferViews"][pos].update(byteStride=16),
             ("past the end of buffer view",)),
        case("component-type-int32", lambda g: g["accessors"][pos].update(componentType=5124),
             ("componentType",)),
        case("component-type-string", lambda g: g["accessors"][pos].update(componentType="FLOAT"),
             ("componentType",)),
        case("type-vec5", lambda g: g["accessors"][pos].update(type="VEC5"), ("type",)),
        case("normalized-float", lambda g: g["accessors"][pos].update(normalized=True),
             ("normalized",)),
        case("normalized-string", lambda g: g["accessors"][pos].update(normalized="yes"),
             ("normalized",)),
    ]
    sparse_base = {"count": 1, "indices": {"bufferView": 4, "componentType": USHORT},
                   "values": {"bufferView": 0}}

    def sparse(**changes):
        def fn(g):
            s = copy.deepcopy(sparse_base)
            for key, value in changes.items():
                if isinstance(value, dict):
                    s[key].update(value)
                else:
                    s[key] = value
            g["accessors"][pos]["sparse"] = s
        return fn

    out += [
        case("sparse-count-zero", sparse(count=0), ("sparse",)),
        case("sparse-count-past-count", sparse(count=9), ("sparse",)),
        case("sparse-indices-float", sparse(indices={"componentType": FLOAT}), ("sparse",)),
        case("sparse-values-missing", sparse(values=None), ("sparse",)),
        case("sparse-indices-past-view", sparse(count=8, indices={"byteOffset": 30}),
             ("past the end",)),
        case("sparse-values-past-view", sparse(values={"byteOffset": 90}), ("past the end",)),
        case("sparse-is-list", lambda g: g["accessors"][pos].update(sparse=[1]), ("sparse",)),
    ]
    # A sparse index past the count is only seen in the data: every command that decodes it.
    def sparse_index_past(g):
        g["bufferViews"].append({"buffer": 0, "byteOffset": 0, "byteLength": 4})
        g["accessors"][6]["sparse"] = {"count": 1, "indices": {"bufferView": len(g["bufferViews"]) - 1,
                                                                "componentType": UINT},
                                       "values": {"bufferView": 6}}
    gltf, binary = mutated(sparse_index_past)
    # the first 4 bytes of the buffer are the float -0.5: as uint32 a huge index
    out.append(_glb_case("acc-sparse-index-past-count", "accessor", gltf, binary,
                         {**MALFORMED, "validate": {1, 2}, "init": {0, 2}},
                         ("sparse index",)))
    # Zeros without a buffer view: 2^31 key times and rotations asked for in a few bytes.
    def zero_keys(g):
        g["accessors"].append({"componentType": FLOAT, "count": 2**31 - 1, "type": "SCALAR"})
        g["accessors"].append({"componentType": FLOAT, "count": 2**31 - 1, "type": "VEC4"})
        g["animations"][0]["samplers"][0].update(input=len(g["accessors"]) - 2,
                                                 output=len(g["accessors"]) - 1)
    gltf, binary = mutated(zero_keys)
    out.append(_glb_case("acc-zeros-2-31-key-times", "accessor", gltf, binary,
                         {"inspect": {2}, "validate": {1, 2}, "build": {0, 2}, "init": {0},
                          "verify": {2}, "batch": {0, 1}}, ("MiB",)))

    def zero_mismatch(g):
        g["accessors"].append({"componentType": FLOAT, "count": 2**31 - 1, "type": "SCALAR"})
        g["animations"][0]["samplers"][0]["input"] = len(g["accessors"]) - 1
    gltf, binary = mutated(zero_mismatch)
    out.append(_glb_case("acc-zeros-key-count-mismatch", "accessor", gltf, binary,
                         {**MALFORMED, "validate": {1, 2}}, ("key times",)))
    return out


def data_level() -> list[Case]:
    """Values only the data shows: indices past the vertices, NaN geometry, wild joints."""
    gltf, binary = rig()

    def patch(name, accessor: int, values, expect, words=(), valid=False):
        acc = gltf["accessors"][accessor]
        view = gltf["bufferViews"][acc["bufferView"]]
        data = bytearray(binary)
        raw = np.asarray(values, {FLOAT: "<f4", USHORT: "<u2", UBYTE: "u1"}[acc["componentType"]]).tobytes()
        data[view["byteOffset"]:view["byteOffset"] + len(raw)] = raw
        g = gltf
        if valid:  # keep the declared bounds true to the data
            g = copy.deepcopy(gltf)
            g["accessors"][accessor]["max"] = [float(np.max(values))]
        return _glb_case(f"data-{name}", "data", g, bytes(data), expect, words, valid=valid)

    def texcoord_nan():
        g = copy.deepcopy(gltf)
        blob = Blob()
        blob.data, blob.views = bytearray(binary), g["bufferViews"]
        uv = np.zeros((8, 2))
        uv[0, 0] = np.nan
        a = _accessor(g, blob, uv, FLOAT, "VEC2", ARRAY_BUFFER)
        g["accessors"][a].update(min=[0, 0], max=[1, 1])  # bounds a writer would recompute
        g["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = a
        g["buffers"][0]["byteLength"] = len(blob.data)
        return _glb_case("data-texcoord-nan", "data", g, bytes(blob.data), BUILD_ONLY, ("NaN",))

    return [
        texcoord_nan(),
        patch("index-past-vertices", 4, [0, 1, 60000], BUILD_ONLY, ("past the",)),
        patch("position-nan", 0, [np.nan, 0, 0], BUILD_ONLY, ("NaN",)),
        patch("position-inf", 0, [np.inf, 0, 0], BUILD_ONLY, ("NaN",)),
        patch("ibm-nan", 5, [np.nan] * 16, BUILD_ONLY, ("NaN",)),
        patch("key-times-nan", 6, [0.0, np.nan, 1.0], {**MALFORMED, "validate": {1, 2},
                                                       "init": {0}}, ("NaN",)),
        patch("rotation-inf", 7, [np.inf] * 4, {**MALFORMED, "inspect": {0}, "init": {0},
                                                "validate": {0, 1, 2}}, ()),
        patch("joint-index-past-skin", 2, [200, 0, 0, 0], {**BUILD_ONLY, "init": {0}},
              ("JOINTS index",)),
        patch("weights-nan", 3, [np.nan, 0, 0, 0], {"inspect": {0}, "validate": {0, 1, 2},
                                                     "build": {0, 2}, "init": {0},
                                                     "verify": {0, 1, 2}, "batch": {0, 1}}),
        # valid: nothing bounds key times, so a player must not allocate per frame blindly
        patch("key-times-1e9", 6, [0.0, 0.5, 1e9], {**SKINNED_OK, "verify": {0, 1, 2}},
              valid=True),
        patch("key-times-decreasing", 6, [1.0, 0.5, 0.0], {"inspect": {0}, "validate": {0, 1, 2},
                                                           "build": {0, 2}, "init": {0},
                                                           "verify": {0, 1, 2},
                                                           "batch": {0, 1}}),
    ]


def semantics() -> list[Case]:
    """Accessor formats that contradict their use, and sampler/attribute disagreements."""
    def case(name, fn, words, expect=MALFORMED):
        gltf, binary = mutated(fn)
        return _glb_case(f"sem-{name}", "semantics", gltf, binary, expect, words)

    def prim(g):
        return g["meshes"][0]["primitives"][0]

    return [
        case("joints-float", lambda g: g["accessors"][2].update(componentType=FLOAT, bufferView=3),
             ("JOINTS_0",)),
        case("weights-ubyte-unnormalized", lambda g: g["accessors"][3].update(
            componentType=UBYTE, count=8), ("WEIGHTS_0",)),
        case("position-vec2", lambda g: g["accessors"][0].update(type="VEC2"), ("VEC3",)),
        case("unequal-counts", lambda g: g["accessors"][1].update(count=7), ("different counts",)),
        case("joints-without-weights", lambda g: prim(g)["attributes"].pop("WEIGHTS_0"),
             ("WEIGHTS",)),
        case("indices-float", lambda g: g["accessors"][4].update(componentType=FLOAT, count=9),
             ("indices must be",)),
        case("indices-vec2", lambda g: g["accessors"][4].update(type="VEC2", count=9),
             ("indices must be",)),
        case("mode-9", lambda g: prim(g).update(mode=9), ("mode",)),
        case("ibm-vec4", lambda g: g["accessors"][5].update(type="VEC4", count=12), ("MAT4",)),
        case("ibm-too-few", lambda g: g["accessors"][5].update(count=2), ("inverse bind",)),
        case("key-times-vec2", lambda g: g["accessors"][6].update(type="VEC2", count=1),
             ("key times",)),
        case("rotation-vec3", lambda g: g["accessors"][7].update(type="VEC3", count=4),
             ("rotation output",)),
        case("rotation-too-few", lambda g: g["accessors"][7].update(count=2), ("values for",)),
        case("cubic-too-few", lambda g: g["animations"][0]["samplers"][0].update(
            interpolation="CUBICSPLINE"), ("CUBICSPLINE",)),
        case("interpolation-unknown", lambda g: g["animations"][0]["samplers"][0].update(
            interpolation="CUBIC"), ("interpolation",)),
        case("target-path-number", lambda g: g["animations"][0]["channels"][0]["target"].update(
            path=5), ("path",)),
        case("channel-target-missing", lambda g: g["animations"][0]["channels"][0].pop("target"),
             ("target",)),
        case("primitives-empty", lambda g: g["meshes"][0].update(primitives=[]), ("primitives",)),
        case("attributes-list", lambda g: prim(g).update(attributes=[0]), ("attributes",)),
        case("skin-joints-empty", lambda g: g["skins"][0].update(joints=[]), ("joints",)),
        case("skin-joint-twice", lambda g: g["skins"][0]["joints"].append(2) or
             g["accessors"][5].update(count=3), ("twice",), {**MALFORMED, "validate": {1, 2}}),
        case("node-matrix-15", lambda g: g["nodes"][2].update(matrix=[1] * 15), ("matrix",)),
        case("node-rotation-strings", lambda g: g["nodes"][2].update(rotation=["0"] * 4),
             ("rotation",)),
        case("node-weights-object", lambda g: g["nodes"][4].update(weights={}), ("weights",)),
        case("draco-extension-bad", lambda g: prim(g).update(extensions={
            "KHR_draco_mesh_compression": {"bufferView": "x"}}) or
            g.update(extensionsUsed=["KHR_draco_mesh_compression"]),
            ("KHR_draco_mesh_compression",), {**MALFORMED, "validate": {1, 2}}),
    ]


def graphs() -> list[Case]:
    """Cycles, two parents, self-references, joints outside the scene, very deep and wide trees."""
    def case(name, fn, words, expect=GRAPH):
        gltf, binary = mutated(fn)
        return _glb_case(f"graph-{name}", "graph", gltf, binary, expect, words)

    out = [
        case("cycle-2", lambda g: g["nodes"][1].update(children=[]) or
             g["nodes"][3].update(children=[2]), ("cycle",)),
        case("self-child", lambda g: g["nodes"][3].update(children=[3]), ("itself",)),
        case("cycle-through-root", lambda g: g["nodes"][3].update(children=[0]), ("cycle",)),
        case("two-parents", lambda g: g["nodes"][4].update(children=[3]), ("two parents",)),
        case("child-twice", lambda g: g["nodes"][2].update(children=[3, 3]), ("twice",)),
        case("joints-outside-scene", lambda g: g["scenes"][0].update(nodes=[4]) or
             g["nodes"][0].update(children=[]), (), {**SKINNED_OK, "verify": {0, 1, 2}}),
        case("no-scene-property", lambda g: g.pop("scene"), (), {**SKINNED_OK, "verify": {0, 1}}),
    ]

    def long_cycle(g):
        # 2000 extra nodes in a ring, hung nowhere, one of them a joint
        base = len(g["nodes"])
        for k in range(2000):
            g["nodes"].append({"children": [base + (k + 1) % 2000]})
        g["skins"][0]["joints"].append(base)
        g["skins"][0].pop("inverseBindMatrices")  # so the cycle is the only problem
    gltf, binary = mutated(long_cycle)
    out.append(_glb_case("graph-cycle-2000", "graph", gltf, binary, GRAPH, ("cycle",)))
    out.append(deep_chain(3000))
    out.append(deep_chain(300, chain=False, joints_type=UBYTE))
    out.append(wide_tree(20000))
    return out


def deep_chain(depth: int, chain: bool = True, joints_type: int = USHORT) -> Case:
    """A valid skin with `depth` extra joints, as one chain (no recursion may follow it) or all
    children of Head; JOINTS_0 stored as `joints_type`."""
    gltf, binary = rig(animated=False)
    blob = Blob()
    blob.data = bytearray(binary)
    blob.views = gltf["bufferViews"]
    base = len(gltf["nodes"])
    gltf["nodes"][3]["children"] = [base] if chain else list(range(base, base + depth))
    for k in range(depth):
        node = {"name": f"Bone{k}", "translation": [0, 0.001, 0]}
        if chain and k + 1 < depth:
            node["children"] = [base + k + 1]
        gltf["nodes"].append(node)
    joints = [1, 2, 3] + list(range(base, base + depth))
    ibm = np.tile(np.eye(4).reshape(16), (len(joints), 1))
    gltf["skins"][0]["joints"] = joints
    gltf["skins"][0]["inverseBindMatrices"] = _accessor(gltf, blob, ibm, FLOAT, "MAT4")
    prim = gltf["meshes"][0]["primitives"][0]
    stored = np.repeat([[0, 0, 0, 0], [0, 1, 0, 0], [1, 2, 0, 0], [2, 0, 0, 0]], 2, axis=0)
    prim["attributes"]["JOINTS_0"] = _accessor(gltf, blob, stored, joints_type, "VEC4",
                                               ARRAY_BUFFER)
    gltf["bufferViews"] = blob.views
    gltf["buffers"][0]["byteLength"] = len(blob.data)
    kind = "deep-chain" if chain else "wide-skin"
    type_name = {UBYTE: "ubyte", USHORT: "ushort"}[joints_type]
    return _glb_case(f"graph-{kind}-{depth}-{type_name}", "graph", gltf, bytes(blob.data),
                     {**SKINNED_OK, "verify": {0, 1}}, valid=True)


def wide_tree(n: int) -> Case:
    """`n` leaf nodes under the root, none of them joints."""
    def fn(g):
        base = len(g["nodes"])
        g["nodes"].extend({"name": f"Leaf{k}"} for k in range(n))
        g["nodes"][0]["children"] += list(range(base, base + n))
    gltf, binary = mutated(fn)
    return _glb_case(f"graph-wide-{n}", "graph", gltf, binary, SKINNED_OK, valid=True)


HOSTILE_BUFFER_URIS = [
    ("parent", "../outside/secret.bin", "outside the asset folder"),
    ("parent-twice", "../../outside/secret.bin", "outside the asset folder"),
    ("sub-then-up", "sub/../../outside/secret.bin", "outside the asset folder"),
    ("etc-passwd", "../../../../../../../../etc/passwd", "outside the asset folder"),
    ("absolute", "/etc/passwd", "absolute"),
    ("absolute-proc", "/proc/self/environ", "absolute"),
    ("unc", "//example.com/share/secret.bin", "absolute"),
    ("backslash-root", "\\\\server\\share\\secret.bin", "absolute"),
    ("windows-drive", "C:\\Windows\\secret.bin", "absolute"),
    ("windows-drive-slash", "C:/secret.bin", "absolute"),
    ("file-scheme", "file:///etc/passwd", "scheme 'file:'"),
    ("file-relative", "file:secret.bin", "scheme 'file:'"),
    ("file-upper", "FILE:secret.bin", "scheme 'file:'"),
    ("http", "http://127.0.0.1:9/secret.bin", "scheme 'http:'"),
    ("https", "https://example.com/secret.bin", "scheme 'https:'"),
    ("percent-dots", "%2e%2e/outside/secret.bin", "outside the asset folder"),
    ("percent-all", "%2E%2E%2Foutside%2Fsecret.bin", "outside the asset folder"),
    ("percent-absolute", "%2Fetc%2Fpasswd", "absolute"),
    ("percent-scheme", "file%3A%2F%2F%2Fetc%2Fpasswd", "scheme 'file:'"),
    ("backslash-dots", "..\\outside\\secret.bin", "outside the asset folder"),
    ("percent-backslash", "..%5Coutside%5Csecret.bin", "outside the asset folder"),
    ("nul", "a.bin%00.png", "NUL"),
    ("long", "a/" * 3000 + "b.bin", "longer than any path"),
]


def uris() -> list[Case]:
    """Buffer and image URIs that try to leave the folder, links, pipes, folders, bad data URIs."""
    gltf, binary = rig()
    size = len(binary)
    out = []
    for tag, uri, words in HOSTILE_BUFFER_URIS:
        out.append(Case(f"uri-{tag}", "uri", {"a.gltf": external(gltf, uri)}, "a.gltf",
                        MALFORMED, (words,), secret=size))
    out += [
        Case("uri-link-outside", "uri", {"a.gltf": external(gltf, "a.bin"),
                                         "a.bin": Link("../outside/secret.bin")}, "a.gltf",
             MALFORMED, ("link",), secret=size),
        Case("uri-folder-link-outside", "uri", {"a.gltf": external(gltf, "sub/secret.bin"),
                                                "sub": Link("../outside")}, "a.gltf",
             MALFORMED, ("link",), secret=size),
        Case("uri-link-loop", "uri", {"a.gltf": external(gltf, "a.bin"), "a.bin": Link("b.bin"),
                                      "b.bin": Link("a.bin")}, "a.gltf", MALFORMED, ()),
        Case("uri-fifo", "uri", {"a.gltf": external(gltf, "a.bin"), "a.bin": Fifo()}, "a.gltf",
             MALFORMED, ("not a regular file",)),
        Case("uri-folder", "uri", {"a.gltf": external(gltf, "a.bin"), "a.bin": Folder()},
             "a.gltf", MALFORMED, ("folder",)),
        Case("uri-dot", "uri", {"a.gltf": external(gltf, ".")}, "a.gltf", MALFORMED,
             ("folder",)),
        Case("uri-missing", "uri", {"a.gltf": external(gltf, "nothing.bin")}, "a.gltf",
             MALFORMED, ("not found",)),
        Case("uri-link-inside", "uri", {"a.gltf": external(gltf, "a.bin"), "real.bin": binary,
                                        "a.bin": Link("real.bin")}, "a.gltf", SKINNED_OK,
             valid=True),
        Case("uri-percent-encoded-name", "uri", {"a.gltf": external(gltf, "my%20data%C3%A9.bin"),
                                                 "my dataé.bin": binary}, "a.gltf",
             SKINNED_OK, valid=True),
        Case("uri-unicode-name", "uri", {"a.gltf": external(gltf, "データ❤.bin"),
                                         "データ❤.bin": binary}, "a.gltf", SKINNED_OK,
             valid=True),
        Case("uri-subfolder", "uri", {"a.gltf": external(gltf, "bin/./a.bin"),
                                      "bin/a.bin": binary}, "a.gltf", SKINNED_OK, valid=True),
        Case("uri-data-not-base64", "uri", {"a.gltf": external(
            gltf, "data:application/octet-stream,hello")}, "a.gltf", MALFORMED, ("base64",)),
        Case("uri-data-bad-base64", "uri", {"a.gltf": external(
            gltf, "data:application/octet-stream;base64,@@@@")}, "a.gltf", MALFORMED,
             ("base64",)),
        Case("uri-data-no-comma", "uri", {"a.gltf": external(gltf, "data:;base64")}, "a.gltf",
             MALFORMED, ("data URI",)),
        Case("uri-data-short", "uri", {"a.gltf": external(gltf, data_uri(binary[:40]))},
             "a.gltf", MALFORMED, ("byteLength",)),
        Case("uri-data-upper-scheme", "uri", {"a.gltf": external(
            gltf, "DATA:application/octet-stream;BASE64," + base64.b64encode(binary).decode())},
             "a.gltf", SKINNED_OK),
    ]

    def with_image(uri):
        g = copy.deepcopy(gltf)
        g["images"] = [{"uri": uri}]
        g["textures"] = [{"source": 0}]
        g["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
        g["meshes"][0]["primitives"][0]["material"] = 0
        return g

    for tag, uri, words in (("parent", "../outside/secret.png", "outside the asset folder"),
                            ("absolute", "/etc/passwd", "absolute"),
                            ("http", "http://127.0.0.1:9/a.png", "scheme 'http:'"),
                            ("percent-dots", "%2e%2e/outside/secret.png",
                             "outside the asset folder")):
        out.append(_glb_case(f"uri-image-{tag}", "uri", with_image(uri), binary, MALFORMED,
                             (words,)))
    out.append(Case("uri-image-link-outside", "uri", {"a.glb": glb(with_image("t.png"), binary),
                                                      "t.png": Link("../outside/secret.png")},
                    "a.glb", MALFORMED, ("link",)))
    missing = with_image("missing.png")
    out.append(_glb_case("uri-image-missing", "uri", missing, binary, SKINNED_OK))
    out.append(Case("uri-image-fifo", "uri", {"a.glb": glb(with_image("t.png"), binary),
                                              "t.png": Fifo()}, "a.glb", SKINNED_OK))
    return out


YAML_CASES = [
    # (name, text, words)
    ("billion-laughs", "skellod: 1\n" + "".join(
        f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}" if i else '"lol"'] * 9) + "]\n"
        for i in range(10)) + "lods: *a9\n", ("line",)),
    ("alias-lods", "skellod: 1\nx: &m {bones: 1}\nlods: [" + ", ".join(["*m"] * 5000) + "]\n",
     ("LODs",)),
    ("python-object", "skellod: 1\nimportance: !!python/object/apply:os.system ['touch pwned']\n",
     ("tag",)),
    ("python-name", "skellod: 1\nimportance:\n  Hips: !!python/name:os.system\n", ("tag",)),
    ("python-module-key", "skellod: 1\n!!python/module:os : 1\n", ("tag",)),
    ("custom-tag", "skellod: 1\nimportance: !include /etc/passwd\n", ("tag",)),
    ("nested-flow-5000", "skellod: 1\nimportance: " + "[" * 5000 + "]" * 5000 + "\n",
     ("nested",)),
    ("nested-block-100", "skellod: 1\nimportance:\n" + "".join(
        "  " * (i + 1) + f"k{i}:\n" for i in range(100)) + "  " * 101 + "v: 1\n", ("nested",)),
    ("too-large", "skellod: 1\n" + "# padding\n" * 120_000, ("limit",)),
    ("key-no", "skellod: 1\nimportance:\n  No: 3\n", ("line 3", "boolean", "quote")),
    ("key-on", "skellod: 1\nimportance:\n  on: 3\n", ("line 3", "boolean")),
    ("key-null", "skellod: 1\nimportance:\n  ~: 3\n", ("line 3", "null")),
    ("key-date", "skellod: 1\nimportance:\n  2024-01-01: 3\n", ("line 3", "date")),
    ("key-number", "skellod: 1\nimportance:\n  12:30: 3\n", ("line 3", "number")),
    ("key-float", "skellod: 1\nimportance:\n  1.5: 3\n", ("line 3", "number")),
    ("value-inf", "skellod: 1\nimportance:\n  Hips: .inf\n", ("line 3", "finite")),
    ("value-nan", "skellod: 1\nimportance:\n  Hips: .nan\n", ("line 3", "finite")),
    ("value-huge-int", "skellod: 1\nimportance:\n  Hips: 1" + "0" * 400 + "\n",
     ("line 3", "out of range")),
    ("value-digits-limit", "skellod: 1\nimportance:\n  Hips: 1" + "0" * 5000 + "\n", ("line 3",)),
    ("value-negative", "skellod: 1\nimportance:\n  Hips: -1\n", ("line 3", "greater than 0")),
    ("value-string", "skellod: 1\nimportance:\n  Hips: lots\n", ("line 3", "number")),
    ("bones-huge", "skellod: 1\nlods:\n  - bones: 99999999999999999999\n", ("line 3",)),
    ("duplicate-key", "skellod: 1\nimportance:\n  Hips: 3\n  Hips: 4\n", ("line 4", "twice")),
    ("merge-key", "skellod: 1\nbase: &b {Hips: 2}\nimportance:\n  <<: *b\n", ("line",)),
    ("complex-key", "skellod: 1\nimportance:\n  ? [Hips, Spine]\n  : 3\n", ("line 3",)),
    ("empty", "", ("empty",)),
    ("comment-only", "# nothing here\n", ("empty",)),
    ("list-root", "- skellod: 1\n", ("mapping",)),
    ("scalar-root", "skellod\n", ("mapping",)),
    ("tabs", "skellod: 1\nimportance:\n\tHips: 3\n", ("invalid YAML",)),
    ("unclosed", "skellod: 1\nimportance: [\n", ("invalid YAML",)),
    ("nul-byte", "skellod: 1\nimportance:\n  Hips\0: 3\n", ("YAML",)),
    ("unknown-key", "skellod: 1\nimportanse: {}\n", ("line 2", "unknown key")),
    ("version-2", "skellod: 2\n", ("line 1", "version")),
]


def sidecars() -> list[Case]:
    """Hostile and mistaken sidecar YAML beside a good character."""
    gltf, binary = rig()
    asset = glb(gltf, binary)
    out = [Case(f"yaml-{name}", "yaml", {"a.glb": asset, "a.skellod.yaml": text.encode()},
                "a.glb", BAD_SIDECAR, words) for name, text, words in YAML_CASES]
    out += [
        Case("yaml-not-utf8", "yaml", {"a.glb": asset, "a.skellod.yaml": b"skellod: 1\n# \xff\xfe\n"},
             "a.glb", BAD_SIDECAR, ("UTF-8",)),
        Case("yaml-fifo", "yaml", {"a.glb": asset, "a.skellod.yaml": Fifo()}, "a.glb",
             {**BAD_SIDECAR, "validate": {0, 1, 2}}, ("regular file",)),
        Case("yaml-folder", "yaml", {"a.glb": asset, "a.skellod.yaml": Folder()}, "a.glb",
             {**BAD_SIDECAR, "validate": {0, 1, 2}}, ("regular file",)),
        Case("yaml-good", "yaml", {"a.glb": asset, "a.skellod.yaml":
                                   b"skellod: 1\nimportance:\n  Hips: 3\n  Spine: 2\n  Head: 1\n"
                                   b"lods:\n  - bones: 2\n    max_influences: 2\n"},
             "a.glb", {**SKINNED_OK, "init": {2}, "verify": {0, 1}}, valid=True),
    ]
    return out


def outputs() -> list[Case]:
    """Outputs that would replace an input: refused, and the input left as it was."""
    gltf, binary = rig()
    return [
        Case("out-build-over-buffer", "output", {"a.gltf": external(gltf, "a.lod0.bin"),
                                                 "a.lod0.bin": binary}, "a.gltf",
             {"build": {2}}, ("overwrite an input",),
             args={"build": ["--format", "gltf", "-o", "{asset}"]}),
        Case("out-build-over-encoded-buffer", "output", {"a.gltf": external(gltf, "a.lod0%2Ebin"),
                                                         "a.lod0.bin": binary}, "a.gltf",
             {"build": {2}}, ("overwrite an input",),
             args={"build": ["--format", "gltf", "-o", "{asset}"]}),
        Case("out-init-over-input", "output", {"a.glb": glb(gltf, binary)}, "a.glb",
             {"init": {2}}, ("input",), args={"init": ["-o", "{asset}/a.glb", "--force"]}),
        Case("out-init-over-buffer", "output", {"a.gltf": external(gltf, "a.bin"),
                                                "a.bin": binary}, "a.gltf", {"init": {2}},
             ("overwrite an input",), args={"init": ["-o", "{asset}/a.bin", "--force"]}),
        Case("out-init-over-buffer-link", "output", {"a.gltf": external(gltf, "a.bin"),
                                                     "a.bin": binary, "l.bin": Link("a.bin")},
             "a.gltf", {"init": {2}}, ("overwrite an input",),
             args={"init": ["-o", "{asset}/l.bin", "--force"]}),
        Case("out-init-exists", "output", {"a.glb": glb(gltf, binary), "x.yaml": b"keep"},
             "a.glb", {"init": {2}}, ("exists",), args={"init": ["-o", "{asset}/x.yaml"]}),
        Case("out-build-into-file", "output", {"a.glb": glb(gltf, binary), "f": b"keep"},
             "a.glb", {"build": {3}}, ("cannot write",), args={"build": ["-o", "{asset}/f/sub"]}),
    ]


def inputs() -> list[Case]:
    """The input itself is not a file: a named pipe or a folder with a glTF name."""
    odd = {**MALFORMED, "validate": {2}, "batch": {1, 2}}
    return [
        Case("input-fifo", "input", {"a.glb": Fifo()}, "a.glb", odd, ("not a regular file",)),
        # validate takes folders too: one named a.glb is searched, and holds nothing
        Case("input-folder", "input", {"a.glb": Folder()}, "a.glb", {**odd, "validate": {1, 2}},
             ("folder",)),
        Case("input-gltf-folder", "input", {"a.gltf": Folder(), "b.glb": glb(*rig())}, "a.gltf",
             {**odd, "validate": {1, 2}}, ("folder",)),
    ]


def valid_unusual() -> list[Case]:
    """Files the Khronos validator accepts that are unusual: inspect must read every one."""
    out = []

    def add(name, gltf, binary=None, expect=UNSKINNED_OK, valid=True, as_glb=True):
        if as_glb:
            out.append(_glb_case(f"valid-{name}", "valid", gltf, binary, expect, valid=valid))
        else:
            text = embedded(gltf, binary) if binary else json.dumps(gltf).encode()
            out.append(_json_case(f"valid-{name}", "valid", text, expect, valid=valid))

    add("asset-only", {"asset": {"version": "2.0"}}, as_glb=False)
    add("asset-only-glb", {"asset": {"version": "2.0"}})
    add("empty-scene", {"asset": {"version": "2.0"}, "scenes": [{}], "scene": 0}, as_glb=False)
    add("nodes-no-scene", {"asset": {"version": "2.0"}, "nodes": [{"name": "lonely"}]},
        as_glb=False)
    add("version-2-1", {"asset": {"version": "2.1", "minVersion": "2.0"}}, as_glb=False)
    add("camera-only", {"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [
        {"camera": 0}], "cameras": [{"type": "perspective", "perspective": {
            "yfov": 0.8, "znear": 0.1}}]}, as_glb=False)
    g, b = unskinned()
    add("triangle", g, b)
    add("triangle-embedded", g, b, as_glb=False)
    g2 = copy.deepcopy(g)
    del g2["meshes"][0]["primitives"][0]["indices"]
    add("triangle-without-indices", g2, b)
    for mode in (0, 1, 2, 3, 5, 6):
        g3 = copy.deepcopy(g2)
        g3["meshes"][0]["primitives"][0]["mode"] = mode
        add(f"mode-{mode}", g3, b)
    add("unicode-names", mutated(lambda g: g["nodes"][0].update(name="三角形 ❤ \u202eRTL 😀"),
                                 unskinned)[0], b)
    # Sparse POSITION without a buffer view: zeros plus two moved vertices.
    g4, b4 = unskinned()
    blob = Blob()
    blob.data, blob.views = bytearray(b4), g4["bufferViews"]
    iv = blob.view(np.array([1, 2], "<u2").tobytes())
    vv = blob.view(np.array([[1, 0, 0], [0, 1, 0]], "<f4").tobytes())
    g4["accessors"][0] = {"componentType": FLOAT, "count": 3, "type": "VEC3",
                          "min": [0, 0, 0], "max": [1, 1, 0],
                          "sparse": {"count": 2, "indices": {"bufferView": iv, "componentType": USHORT},
                                     "values": {"bufferView": vv}}}
    g4["bufferViews"], g4["buffers"][0]["byteLength"] = blob.views, len(blob.data)
    add("sparse-without-view", g4, bytes(blob.data))
    # KHR_mesh_quantization: SHORT positions, scaled back by the node.
    g5, b5 = unskinned()
    blob = Blob()
    qv = blob.view(np.array([[0, 0, 0, 0], [100, 0, 0, 0], [0, 100, 0, 0]], "<i2").tobytes(),
                   ARRAY_BUFFER, stride=8)
    g5["accessors"][0] = {"bufferView": qv, "componentType": SHORT, "count": 3, "type": "VEC3",
                          "min": [0, 0, 0], "max": [100, 100, 0]}
    iv = blob.view(np.array([0, 1, 2], "<u2").tobytes(), ELEMENT_ARRAY_BUFFER)
    g5["accessors"][1]["bufferView"] = iv
    g5["bufferViews"], g5["buffers"][0]["byteLength"] = blob.views, len(blob.data)
    g5["nodes"][0]["scale"] = [0.01, 0.01, 0.01]
    g5["extensionsUsed"] = g5["extensionsRequired"] = ["KHR_mesh_quantization"]
    add("mesh-quantization", g5, bytes(blob.data))
    # Images: embedded, in a buffer view, external and missing.
    png = base64.b64decode("iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQ"
                           "DwAEhQGAhKmMIQAAAABJRU5ErkJggg==")
    for tag, image, expect, valid in (("data", {"uri": data_uri(png, "image/png")}, UNSKINNED_OK, True),
                                      ("missing", {"uri": "missing.png"}, UNSKINNED_OK, False)):
        g6, b6 = unskinned()
        blob = Blob()
        blob.data, blob.views = bytearray(b6), g6["bufferViews"]
        uv = _accessor(g6, blob, [[0, 0], [1, 0], [0, 1]], FLOAT, "VEC2", ARRAY_BUFFER)
        g6["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = uv
        g6["buffers"][0]["byteLength"] = len(blob.data)
        b6 = bytes(blob.data)
        g6["images"] = [image]
        g6["textures"] = [{"source": 0}]
        g6["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
        g6["meshes"][0]["primitives"][0]["material"] = 0
        add(f"image-{tag}", g6, b6, expect, valid)
    # Skinned characters in every container and with unusual but valid details.
    g, b = rig()
    add("rig-glb", g, b, SKINNED_OK)
    add("rig-embedded", g, b, SKINNED_OK, as_glb=False)
    out.append(Case("valid-rig-external", "valid", {"a.gltf": external(g, "a.bin"), "a.bin": b},
                    "a.gltf", SKINNED_OK, valid=True))
    add("rig-unicode-joints", *rig(names=("腰 Hips", "Spine 😀", "Head\u2028Top")), SKINNED_OK)
    add("rig-duplicate-names", *rig(names=("Bone", "Bone", "Bone")), SKINNED_OK)
    add("rig-no-animation", *rig(animated=False), {**SKINNED_OK, "verify": {0}})
    add("rig-no-ibm", *mutated(lambda g: g["skins"][0].pop("inverseBindMatrices")),
        {**SKINNED_OK, "verify": {0, 1}})
    add("rig-step", *mutated(lambda g: g["animations"][0]["samplers"][0].update(
        interpolation="STEP")), SKINNED_OK)
    add("rig-matrix-node", *mutated(lambda g: g["nodes"][0].update(matrix=[
        1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 5, 1])), SKINNED_OK)
    add("rig-matrix-and-trs", *mutated(lambda g: g["nodes"][0].update(
        matrix=[1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1], translation=[1, 0, 0])),
        {**SKINNED_OK, "validate": {0, 1, 2}, "verify": {0, 1}}, valid=False)
    add("rig-extras-deep", *mutated(lambda g: g["nodes"][1].update(
        extras=json.loads('{"a":' * 40 + "1" + "}" * 40))), SKINNED_OK)
    add("rig-unknown-extension", *mutated(lambda g: g.update(extensionsUsed=["EXT_unknown"]) or
                                          g["nodes"][1].update(extensions={"EXT_unknown": {"list": [1]}})),
        SKINNED_OK)
    add("rig-two-skins", *mutated(lambda g: g["skins"].append(copy.deepcopy(g["skins"][0])) or
                                  g["nodes"].append({"mesh": 0, "skin": 1}) or
                                  g["nodes"][0]["children"].append(5)), SKINNED_OK)
    add("rig-morph-weights", *_morph_rig(), SKINNED_OK)
    add("rig-instancing", *_instanced_rig(), SKINNED_OK)
    out += buffers_without_data()
    out += compressed()
    return out


def buffers_without_data() -> list[Case]:
    """Valid files with data no command needs: buffers without a uri that nothing reads, a data
    URI in a GLB, bytes past the GLB's end and unknown GLB chunks (the glTF-Validator's own
    test suite has files like these)."""
    out = []
    g, b = rig()
    placeholder = mutated(lambda g: g["buffers"].append({"byteLength": 8}))[0]
    out.append(_glb_case("valid-glb-placeholder-buffer", "valid", placeholder, b, SKINNED_OK,
                         valid=True))
    out.append(_json_case("valid-gltf-unused-buffer-without-uri", "valid", embedded(placeholder, b),
                          SKINNED_OK, valid=True))
    view = copy.deepcopy(placeholder)
    view["bufferViews"].append({"buffer": 1, "byteLength": 8})
    out.append(_json_case("valid-gltf-unused-view-without-data", "valid", embedded(view, b),
                          SKINNED_OK, valid=True))
    out.append(_glb_case("valid-glb-data-uri-buffer", "valid", mutated(lambda g: g["buffers"].append(
        {"byteLength": 4, "uri": data_uri(b"\0\1\2\3")}))[0], b, SKINNED_OK, valid=True))
    only_uri = copy.deepcopy(g)
    only_uri["buffers"][0]["uri"] = data_uri(b)
    out.append(_glb_case("valid-glb-data-uri-only", "valid", only_uri, None, SKINNED_OK,
                         valid=True))
    trailing = glb(g, b) + b"\0" * 12
    out.append(Case("valid-glb-extra-data", "valid", {"a.glb": trailing}, "a.glb", SKINNED_OK,
                    valid=True))
    data = glb(g, b)
    unknown = data + struct.pack("<II", 4, 0x4E4B4E55) + b"abcd"
    unknown = struct.pack("<III", GLB_MAGIC, 2, len(unknown)) + unknown[12:]
    out.append(Case("valid-glb-unknown-chunk", "valid", {"a.glb": unknown}, "a.glb", SKINNED_OK,
                    valid=True))
    unused = {"asset": {"version": "2.0"}, "buffers": [{"byteLength": 74}],
              "bufferViews": [{"buffer": 0, "byteLength": 48},
                              {"buffer": 0, "byteOffset": 48, "byteLength": 26}],
              "accessors": [{"bufferView": 0, "type": "VEC3", "componentType": FLOAT, "count": 4,
                             "min": [0, 0, 0], "max": [1, 1, 1], "sparse": {
                                 "count": 2, "indices": {"bufferView": 1, "byteOffset": 24,
                                                         "componentType": UBYTE},
                                 "values": {"bufferView": 1}}}]}
    out.append(_json_case("valid-gltf-unused-accessor-without-data", "valid",
                          json.dumps(unused).encode(), UNSKINNED_OK, valid=True))
    # accessors without a buffer view are zeros: all-zero inverse bind matrices are valid glTF,
    # though they cannot skin anything
    zeros = {"asset": {"version": "2.0"}, "nodes": [{"children": [1]}, {"children": [2, 3]}, {}, {}],
             "accessors": [{"type": "MAT4", "componentType": FLOAT, "count": 3}],
             "skins": [{"inverseBindMatrices": 0, "joints": [1, 2, 3], "skeleton": 0}]}
    out.append(_json_case("valid-skin-ibm-without-data", "valid", json.dumps(zeros).encode(),
                          {**SKINNED_OK, "verify": {0, 1}}, valid=True))
    # used, a buffer without data is read by the reports and refused, with its reason, by
    # what needs the data
    used = copy.deepcopy(g)
    del used["buffers"][0]
    used["buffers"] = [{"byteLength": len(b)}]
    out.append(_json_case("gltf-used-buffer-without-uri", "data", json.dumps(used).encode(),
                          BUILD_ONLY, ("has no uri",)))
    return out


def _morph_rig() -> tuple[dict, bytes]:
    """The rig with one POSITION morph target animated by a weights channel."""
    gltf, binary = rig()
    blob = Blob()
    blob.data, blob.views = bytearray(binary), gltf["bufferViews"]
    delta = _accessor(gltf, blob, np.tile([0.1, 0.0, 0.0], (8, 1)), FLOAT, "VEC3", ARRAY_BUFFER,
                      minmax=True)
    gltf["meshes"][0]["primitives"][0]["targets"] = [{"POSITION": delta}]
    gltf["meshes"][0]["weights"] = [0.0]
    w = _accessor(gltf, blob, [[0.0], [1.0], [0.0]], FLOAT, "SCALAR")
    gltf["animations"][0]["samplers"].append({"input": gltf["animations"][0]["samplers"][0]["input"],
                                              "output": w})
    gltf["animations"][0]["channels"].append({"sampler": 1, "target": {"node": 4,
                                                                       "path": "weights"}})
    gltf["buffers"][0]["byteLength"] = len(blob.data)
    return gltf, bytes(blob.data)


def _instanced_rig() -> tuple[dict, bytes]:
    gltf, binary = rig()
    blob = Blob()
    blob.data, blob.views = bytearray(binary), gltf["bufferViews"]
    t = _accessor(gltf, blob, [[0, 0, 0], [2, 0, 0]], FLOAT, "VEC3")
    gltf["nodes"].append({"mesh": 0, "extensions": {"EXT_mesh_gpu_instancing": {
        "attributes": {"TRANSLATION": t}}}})
    gltf["nodes"][0]["children"].append(len(gltf["nodes"]) - 1)
    gltf["extensionsUsed"] = ["EXT_mesh_gpu_instancing"]
    gltf["buffers"][0]["byteLength"] = len(blob.data)
    return gltf, bytes(blob.data)


def compressed() -> list[Case]:
    """Draco and meshopt files: readable by inspect (geometry not decoded), refused by build."""
    out = []
    # Draco: the primitive's accessors have no buffer view; the payload is opaque bytes.
    gltf, binary = rig()
    blob = Blob()
    blob.data, blob.views = bytearray(binary), gltf["bufferViews"]
    payload = blob.view(b"DRACO" + bytes(59))
    prim = gltf["meshes"][0]["primitives"][0]
    for name in ("POSITION", "NORMAL", "JOINTS_0", "WEIGHTS_0"):
        gltf["accessors"][prim["attributes"][name]].pop("bufferView")
    gltf["accessors"][prim["indices"]].pop("bufferView")
    prim["extensions"] = {"KHR_draco_mesh_compression": {
        "bufferView": payload, "attributes": {"POSITION": 0, "NORMAL": 1, "JOINTS_0": 2,
                                              "WEIGHTS_0": 3}}}
    gltf["extensionsUsed"] = gltf["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    gltf["buffers"][0]["byteLength"] = len(blob.data)
    out.append(_glb_case("valid-draco", "valid", gltf, bytes(blob.data), COMPRESSED_OK,
                         valid=True))
    # meshopt: every buffer view compressed into buffer 0; buffer 1 is the fallback, no data.
    gltf, binary = rig()
    fallback = {"byteLength": len(binary), "extensions": {"EXT_meshopt_compression": {
        "fallback": True}}}
    compressed_bytes = bytes(len(binary))  # stands in for the meshopt stream
    for view in gltf["bufferViews"]:
        stride = view.get("byteStride", 4)
        view["extensions"] = {"EXT_meshopt_compression": {
            "buffer": 0, "byteOffset": view["byteOffset"], "byteLength": view["byteLength"],
            "byteStride": stride, "count": max(1, view["byteLength"] // stride),
            "mode": "ATTRIBUTES"}}
        view["buffer"] = 1
    gltf["buffers"] = [{"byteLength": len(compressed_bytes)}, fallback]
    gltf["extensionsUsed"] = gltf["extensionsRequired"] = ["EXT_meshopt_compression"]
    out.append(_glb_case("valid-meshopt", "valid", gltf, compressed_bytes, COMPRESSED_OK,
                         valid=True))
    # a Draco file whose mesh is not skinned
    g, b = unskinned()
    blob = Blob()
    blob.data, blob.views = bytearray(b), g["bufferViews"]
    payload = blob.view(bytes(16))
    prim = g["meshes"][0]["primitives"][0]
    g["accessors"][0].pop("bufferView")
    g["accessors"][1].pop("bufferView")
    prim["extensions"] = {"KHR_draco_mesh_compression": {"bufferView": payload,
                                                         "attributes": {"POSITION": 0}}}
    g["extensionsUsed"] = g["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    g["buffers"][0]["byteLength"] = len(blob.data)
    out.append(_glb_case("valid-draco-unskinned", "valid", g, bytes(blob.data), COMPRESSED_OK,
                         valid=True))
    return out


def cases() -> list[Case]:
    """The whole corpus."""
    out = (glb_container() + json_text() + top_level() + index_ranges() + accessor_overflow()
           + data_level() + semantics() + graphs() + uris() + sidecars() + outputs()
           + inputs() + valid_unusual())
    names = [c.name for c in out]
    assert len(names) == len(set(names)), "case names must be unique"
    return out


def large_character(rows: int = 300) -> tuple[dict, bytes]:
    """A skinned grid of rows x rows vertices bent by three joints: slow enough to interrupt."""
    gltf, _ = rig()
    blob = Blob()
    xs, ys = np.meshgrid(np.linspace(-0.5, 0.5, rows), np.linspace(0.0, 3.0, rows))
    positions = np.stack([xs.ravel(), ys.ravel(), np.zeros(rows * rows)], axis=1)
    y = positions[:, 1]
    joints = np.zeros((len(y), 4), int)
    joints[:, 0] = np.minimum(y.astype(int), 2)
    joints[:, 1] = np.minimum(joints[:, 0] + 1, 2)
    weights = np.zeros((len(y), 4))
    weights[:, 1] = np.clip(y - joints[:, 0], 0, 1) * (joints[:, 0] < 2)
    weights[:, 0] = 1 - weights[:, 1]
    r = np.arange(rows - 1)
    a = (r[:, None] * rows + r[None, :]).ravel()
    quads = np.stack([a, a + 1, a + rows + 1, a, a + rows + 1, a + rows], axis=1).ravel()
    gltf["accessors"] = []
    attrs = {
        "POSITION": _accessor(gltf, blob, positions, FLOAT, "VEC3", ARRAY_BUFFER, minmax=True),
        "NORMAL": _accessor(gltf, blob, np.tile([0.0, 0.0, 1.0], (len(y), 1)), FLOAT, "VEC3",
                            ARRAY_BUFFER),
        "JOINTS_0": _accessor(gltf, blob, joints, UBYTE, "VEC4", ARRAY_BUFFER),
        "WEIGHTS_0": _accessor(gltf, blob, weights, FLOAT, "VEC4", ARRAY_BUFFER),
    }
    idx = _accessor(gltf, blob, quads, UINT, "SCALAR", ELEMENT_ARRAY_BUFFER)
    ibm = np.tile(np.eye(4), (3, 1, 1))
    ibm[1, 3, 1], ibm[2, 3, 1] = -1.0, -2.0
    gltf["skins"][0]["inverseBindMatrices"] = _accessor(gltf, blob, ibm.reshape(3, 16), FLOAT,
                                                        "MAT4")
    times = _accessor(gltf, blob, [0.0, 0.5, 1.0], FLOAT, "SCALAR", minmax=True)
    rot = _accessor(gltf, blob, [[0, 0, 0, 1], [0, 0, 0.2474, 0.9689], [0, 0, 0, 1]], FLOAT, "VEC4")
    gltf["animations"][0]["samplers"] = [{"input": times, "output": rot}]
    gltf["meshes"][0]["primitives"] = [{"attributes": attrs, "indices": idx}]
    gltf["bufferViews"] = blob.views
    gltf["buffers"] = [{"byteLength": len(blob.data)}]
    return gltf, bytes(blob.data)
