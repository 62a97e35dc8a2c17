"""The kinds of file the Khronos glTF-Validator's own test suite holds, rebuilt in code.

Each case is a small document of one category of that suite (accessors without data, skins
without meshes, joints without a common root, unused buffers without a uri, custom
properties, pointer animations, quantized positions, GLB container faults...). Every command
runs on it in-process and must give an exit code from SPEC.md, never a traceback, write nothing
when it fails and leave the input as it was. A file the Khronos validator finds valid must be
read by `inspect`; a file it rejects gets one clear `skellod: error:` line where it is refused.
"""

from __future__ import annotations

import base64
import json
import struct
from dataclasses import dataclass, field
from pathlib import Path

import hostile_corpus as hc
import numpy as np
import pytest
from hostile_harness import leftovers, run_cli, snapshot

from skellod_cli.components import FLOAT, UNSIGNED_BYTE, UNSIGNED_SHORT
from skellod_cli.gltf_io import read
from skellod_cli.gltf_io.reader import CHUNK_BIN, CHUNK_JSON, GLB_MAGIC

ASSET = {"version": "2.0"}
# What SPEC.md allows each command to answer on any input.
SPEC_CODES = {"inspect": {0, 2}, "validate": {0, 1, 2}, "validate --strict": {0, 1, 2},
              "build": {0, 2, 3}, "init": {0, 2, 3}, "analyze": {0, 2, 3}}


@dataclass(frozen=True)
class Case:
    """One input file and what `inspect` and `build` must answer (None: any SPEC code).

    valid   the Khronos validator reports no error, so `inspect` must read it
    words   text the error line of a refusing `inspect` or `build` must contain
    extra   more files beside the input (name -> bytes)
    """

    name: str
    data: bytes
    suffix: str = ".gltf"
    inspect: int | None = 0
    build: int | None = 2
    valid: bool = False
    words: tuple[str, ...] = ()
    extra: dict = field(default_factory=dict)


def _doc(**parts) -> bytes:
    return json.dumps({"asset": ASSET, **parts}).encode()


def _positions(count: int = 3) -> dict:
    return {"type": "VEC3", "componentType": FLOAT, "count": count,
            "min": [0, 0, 0], "max": [1, 1, 1]}


def _skinned_without_data(**nodes_and_more) -> bytes:
    """A skinned triangle whose accessors have no buffer view (all zeros, as glTF defines)."""
    parts = {"meshes": [{"primitives": [{"attributes": {"POSITION": 0, "JOINTS_0": 1,
                                                         "WEIGHTS_0": 2}}]}],
             "accessors": [_positions(),
                           {"type": "VEC4", "componentType": UNSIGNED_SHORT, "count": 3},
                           {"type": "VEC4", "componentType": FLOAT, "count": 3}],
             "skins": [{"joints": [0]}]}
    parts.update(nodes_and_more)
    return _doc(**parts)


def _scale_clip(**node) -> dict:
    """An animation scaling node 0 from accessors without data, and that node."""
    return {"animations": [{"samplers": [{"input": 0, "output": 1}],
                            "channels": [{"sampler": 0, "target": {"node": 0, "path": "scale"}}]}],
            "accessors": [{"type": "SCALAR", "componentType": FLOAT, "count": 2, "min": [0],
                           "max": [1]}, {"type": "VEC3", "componentType": FLOAT, "count": 2}],
            "nodes": [{"extras": {"value": "not empty"}, **node}]}


def _glb(json_bytes: bytes, chunks: list[tuple[int, bytes]] | None = None,
         length: int | None = None, version: int = 2) -> bytes:
    """A GLB with the given JSON and chunks, and a header that may lie about its length."""
    body = struct.pack("<II", len(json_bytes), CHUNK_JSON) + json_bytes
    for kind, data in chunks or []:
        body += struct.pack("<II", len(data), kind) + data
    total = 12 + len(body) if length is None else length
    return struct.pack("<III", GLB_MAGIC, version, total) + body


def _padded(text: bytes) -> bytes:
    return text + b" " * (-len(text) % 4)


def _sparse_rig() -> bytes:
    """The hostile corpus's rig, its POSITION a sparse accessor over a tightly packed view that
    moves vertex 7 (the head's corner) to where it already is: the build must match the rig's."""
    gltf, binary = hc.rig()
    pos = gltf["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
    corner = np.frombuffer(binary, "<f4", 3, gltf["bufferViews"][pos]["byteOffset"] + 7 * 12)
    extra = np.array([7], "<u4").tobytes() + corner.tobytes()
    gltf["bufferViews"].append({"buffer": 0, "byteOffset": len(binary), "byteLength": 16})
    gltf["accessors"][pos]["sparse"] = {
        "count": 1, "indices": {"bufferView": len(gltf["bufferViews"]) - 1, "componentType": 5125},
        "values": {"bufferView": len(gltf["bufferViews"]) - 1, "byteOffset": 4}}
    gltf["buffers"][0]["byteLength"] = len(binary) + 16
    return hc.glb(gltf, binary + extra)


def _matrices() -> bytes:
    """MAT2 bytes and MAT3 unsigned bytes: columns padded to 4 bytes, the last one not."""
    data = bytes([1, 2, 0, 0, 253, 252, 0, 0, 5, 6, 0, 0, 249, 248, 0, 0])
    mat3 = bytes(range(1, 4)) + b"\0" + bytes(range(4, 7)) + b"\0" + bytes(range(7, 10)) + b"\0"
    mat3 += bytes(range(10, 13)) + b"\0" + bytes(range(13, 16)) + b"\0" + bytes(range(16, 19))
    views = [{"buffer": 0, "byteLength": 14}, {"buffer": 0, "byteOffset": 16, "byteLength": 23}]
    uri = "data:application/octet-stream;base64," + base64.b64encode(data + mat3).decode()
    return _doc(accessors=[{"type": "MAT2", "componentType": 5120, "count": 2, "bufferView": 0},
                           {"type": "MAT3", "componentType": UNSIGNED_BYTE, "count": 2,
                            "bufferView": 1}],
                bufferViews=views, buffers=[{"uri": uri, "byteLength": 39}])


def _rig_with(change) -> bytes:
    """The hostile corpus's rig (a skinned, animated strip) after `change(gltf)`."""
    gltf, binary = hc.rig()
    change(gltf)
    return hc.glb(gltf, binary)


def _as_floats(value):
    """Every integer of a JSON tree written as a float (3 as 3.0), as some exporters do."""
    if isinstance(value, dict):
        return {k: _as_floats(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_as_floats(v) for v in value]
    return float(value) if isinstance(value, int) and not isinstance(value, bool) else value


def _floats_everywhere(gltf: dict) -> None:
    floats = _as_floats(gltf)
    floats["asset"] = gltf["asset"]
    gltf.update(floats)


POINTER = {"KHR_animation_pointer": {"pointer": "/nodes/2/rotation"}}


def _empty_arrays(gltf: dict) -> None:
    """Every optional array an exporter may leave empty, at the top and inside objects."""
    for key in ("cameras", "materials", "textures", "images", "samplers", "extensionsUsed"):
        gltf[key] = []
    gltf["nodes"][3]["children"] = []
    gltf["scenes"].append({"nodes": []})
    gltf["extras"] = {"kept": []}


def skinned_cases() -> list[Case]:
    """A real skinned character with the suite's unusual but valid details: each builds."""
    def channel(target: dict):
        def change(gltf):
            gltf["extensionsUsed"] = ["KHR_animation_pointer"]
            gltf["animations"][0]["channels"].append({"sampler": 0, "target": target})
        return change

    def scenes(gltf, count: int, default: int | None):
        gltf["scenes"] = [{"nodes": [0]}] * count
        gltf.pop("scene")
        if not count:
            del gltf["scenes"]
        if default is not None:
            gltf["scene"] = default

    return [
        Case("rig-pointer-channel-on-joint", _rig_with(channel(
            {"node": 2, "path": "pointer", "extensions": POINTER})), ".glb", build=0),
        Case("rig-pointer-channel", _rig_with(channel({"path": "pointer", "extensions": POINTER})),
             ".glb", build=0, valid=True),
        Case("rig-channel-without-node", _rig_with(channel({"path": "rotation"})), ".glb", build=0,
             valid=True),
        Case("rig-empty-animation", _rig_with(lambda g: g["animations"].append(
            {"channels": [], "samplers": []})), ".glb", build=0),
        Case("rig-no-scene", _rig_with(lambda g: scenes(g, 0, None)), ".glb", build=0, valid=True),
        Case("rig-two-scenes", _rig_with(lambda g: scenes(g, 2, 1)), ".glb", build=0, valid=True),
        Case("rig-scenes-without-default", _rig_with(lambda g: scenes(g, 2, None)), ".glb",
             build=0, valid=True),
        Case("rig-integers-written-as-floats", _rig_with(_floats_everywhere), ".glb", build=0,
             valid=True),
        Case("rig-unused-accessor-of-unknown-type", _rig_with(lambda g: g["accessors"].append(
            dict(g["accessors"][0], type="NotaVEC3"))), ".glb", build=0, valid=True),
        Case("rig-empty-arrays", _rig_with(_empty_arrays), ".glb", build=0),
        Case("rig-custom-properties", _rig_with(lambda g: [o.update(customProperty=[1, {"a": 2}])
                                                          for o in (g, g["skins"][0], g["nodes"][1],
                                                                    g["animations"][0])]),
             ".glb", build=0, valid=True),
    ]


def valid_cases() -> list[Case]:
    """Files the Khronos validator accepts (no error in its report)."""
    ibm_zeros = _doc(nodes=[{"children": [1]}, {"children": [2, 3]}, {}, {}],
                     accessors=[{"type": "MAT4", "componentType": FLOAT, "count": 3}],
                     skins=[{"inverseBindMatrices": 0, "joints": [1, 2, 3], "skeleton": 0}])
    sparse_unused = _doc(
        accessors=[{"bufferView": 0, "type": "VEC3", "componentType": FLOAT, "count": 4,
                    "min": [0, 0, 0], "max": [1, 1, 1], "normalized": False,
                    "sparse": {"count": 2, "indices": {"bufferView": 1, "byteOffset": 24,
                                                       "componentType": UNSIGNED_BYTE},
                               "values": {"bufferView": 1}}}],
        bufferViews=[{"buffer": 0, "byteLength": 48},
                     {"buffer": 0, "byteOffset": 48, "byteLength": 26}],
        buffers=[{"byteLength": 74}])
    morphs = _doc(nodes=[{"weights": [0.5], "mesh": 0}, {"mesh": 1}],
                  meshes=[{"primitives": [{"attributes": {"POSITION": 0},
                                           "targets": [{"POSITION": 1}]}], "weights": [w]}
                          for w in (0.1, 0.2)],
                  accessors=[_positions(), _positions()])
    pointer = {"path": "pointer", "extensions": {"KHR_animation_pointer": {
        "pointer": "/materials/0/pbrMetallicRoughness/roughnessFactor"}}}
    pointer_clip = _doc(extensionsUsed=["KHR_animation_pointer"],
                        materials=[{"pbrMetallicRoughness": {}}],
                        accessors=[{"count": 2, "type": "SCALAR", "componentType": FLOAT,
                                    "min": [0], "max": [1]},
                                   {"count": 2, "type": "SCALAR", "componentType": FLOAT}],
                        animations=[{"channels": [{"target": pointer, "sampler": 0}],
                                     "samplers": [{"input": 0, "output": 1}]}])
    quantized = _doc(extensionsUsed=["KHR_mesh_quantization"],
                     extensionsRequired=["KHR_mesh_quantization"],
                     accessors=[{"type": "VEC3", "componentType": UNSIGNED_BYTE, "normalized": True,
                                 "count": 3, "min": [0, 0, 0], "max": [255, 255, 255]}],
                     meshes=[{"primitives": [{"attributes": {"POSITION": 0}}]}])
    textured = _doc(meshes=[{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1,
                                                            "_CUSTOM_ATTR": 1},
                                             "material": 0}]}],
                    accessors=[_positions(), {"type": "VEC2", "componentType": FLOAT, "count": 3}],
                    materials=[{"normalTexture": {"index": 0, "texCoord": 0}}], textures=[{}])
    node_valid = _skinned_without_data(
        nodes=[{"camera": 0, "mesh": 0, "skin": 0, "children": [1]},
               {"scale": [1, 1, 1], "rotation": [0, 0, 0, 1], "translation": [0, 0, 0]}],
        cameras=[{"type": "perspective", "perspective": {"znear": 0.1, "yfov": 1.5}}],
        skins=[{"joints": [1]}])
    external = _doc(buffers=[{"uri": "valid.bin", "byteLength": 16},
                             {"uri": "data:application/octet-stream;base64,AA==", "byteLength": 1}])
    glb_placeholder = _padded(_doc(buffers=[{"byteLength": 4}, {"byteLength": 4}]))
    glb_data_uri = _padded(_doc(buffers=[{"byteLength": 4, "uri": "data:application/octet-stream;"
                                          "base64," + base64.b64encode(bytes(4)).decode()}]))
    minimal = _padded(_doc())
    return [
        Case("skin-ibm-without-data", ibm_zeros, build=0, valid=True),
        Case("skin-joints-without-common-root", _doc(nodes=[{}, {}], skins=[{"joints": [0, 1]}]),
             build=0),
        Case("skin-custom-property", _doc(nodes=[{}], skins=[{"joints": [0], "customProperty": True}]),
             build=0, valid=True),
        Case("skin-joints-in-no-scene", _skinned_without_data(
            nodes=[{"children": [1]}, {}, {"skin": 0, "mesh": 0}], skins=[{"joints": [0, 1]}],
            scenes=[{"nodes": [2]}]), build=0),
        Case("skin-ignored-local-transform", _skinned_without_data(
            nodes=[{}, {"skin": 0, "mesh": 0, "translation": [1, 2, 3]}]), build=0, valid=True),
        Case("skin-without-skinned-mesh", _doc(
            nodes=[{"mesh": 0, "skin": 0}, {}], skins=[{"joints": [1]}],
            meshes=[{"primitives": [{"attributes": {"POSITION": 0}}]}],
            accessors=[_positions()]), build=0),
        Case("node-camera-mesh-skin", node_valid, build=0, valid=True),
        Case("skinned-mesh-without-skin", _skinned_without_data(nodes=[{"mesh": 0}], skins=[]),
             words=("no skins",), valid=False),
        Case("accessor-sparse-in-unused-buffer", sparse_unused, valid=True, words=("no skins",)),
        Case("accessor-sparse-over-packed-view", _sparse_rig(), ".glb", build=0, valid=True),
        Case("accessor-matrices-last-column-unpadded", _matrices(), valid=True,
             words=("no skins",)),
        Case("animation-without-data", _doc(**_scale_clip()), valid=True, words=("no skins",)),
        Case("animation-custom-properties", _doc(**_scale_clip(matrix=[
            2, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1])), words=("no skins",)),
        Case("animation-pointer", pointer_clip, valid=True, words=("no skins",)),
        Case("mesh-morph-weights-override", morphs, valid=True, words=("no skins",)),
        Case("mesh-quantized-positions", quantized, valid=True, words=("no skins",)),
        Case("mesh-texture-without-source", textured, valid=True, words=("no skins",)),
        Case("node-matrix-indecomposable", _doc(nodes=[{"matrix": [1] * 16}]), words=("no skins",)),
        Case("buffer-external-and-data-uri", external, valid=True, words=("no skins",),
             extra={"valid.bin": bytes(16)}),
        Case("asset-only", _doc(), valid=True, words=("no skins",)),
        Case("accessor-unknown-type", _doc(accessors=[{"componentType": FLOAT, "count": 24,
                                                       "type": "NotaVEC3", "min": [-1, -1, -1],
                                                       "max": [1, 1, 1]}]),
             valid=True, words=("no skins",)),
        Case("accessor-integer-written-as-float", _doc(accessors=[
            {"type": "SCALAR", "componentType": 5125.0, "count": 1.0, "min": [1.0]}]),
             valid=True, words=("no skins",)),
        Case("scenes-two-none-default", _doc(scenes=[{}, {"nodes": [0]}], nodes=[{}]),
             valid=True, words=("no skins",)),
        Case("glb-minimal", _glb(minimal), ".glb", valid=True, words=("no skins",)),
        Case("glb-placeholder-buffer", _glb(glb_placeholder, [(CHUNK_BIN, bytes(4))]), ".glb",
             valid=True, words=("no skins",)),
        Case("glb-buffer-without-bin-chunk", _glb(_padded(_doc(buffers=[{"byteLength": 4}]))),
             ".glb", words=("no skins",)),
        Case("glb-data-uri-buffer", _glb(glb_data_uri), ".glb", valid=True, words=("no skins",)),
        Case("glb-unknown-chunk", _glb(minimal, [(0x4E4B4E55, b"abcd")]), ".glb", valid=True,
             words=("no skins",)),
        Case("glb-extra-data", _glb(minimal) + bytes(8), ".glb", valid=True, words=("no skins",)),
    ]


def _bounded(values: np.ndarray, ctype: int, low: list, high: list) -> bytes:
    """One VEC3 accessor of `values` (n, 3) in a data URI, declaring `low` and `high` bounds."""
    raw = np.asarray(values, {FLOAT: "<f4", UNSIGNED_BYTE: "u1"}[ctype]).tobytes()
    uri = "data:application/octet-stream;base64," + base64.b64encode(raw).decode()
    return _doc(accessors=[{"bufferView": 0, "type": "VEC3", "componentType": ctype,
                            "count": len(values), "min": low, "max": high}],
                bufferViews=[{"buffer": 0, "byteLength": len(raw)}],
                buffers=[{"uri": uri, "byteLength": len(raw)}])


BOUNDS = {
    "accessor-float-out-of-bounds": _bounded([[-1, 0.5, 2], [0.25, 0.5, 0.75]], FLOAT,
                                             [0, 0, 0], [1, 1, 1]),
    "accessor-uint8-out-of-bounds": _bounded([[1, 3, 5], [4, 4, 4]], UNSIGNED_BYTE, [3, 3, 3],
                                             [4, 4, 4]),
    "accessor-nan-first": _bounded([[np.nan, 0, 0], [1, np.inf, 1]], FLOAT, [1, 0, 0],
                                   [1, 1, 1]),
}


def data_less_cases() -> list[Case]:
    """Valid for the Khronos validator, which loads no buffer of a .gltf without a uri: the
    reports read them, and a build, which needs the data, says which buffer has none."""
    view = {"buffer": 0, "byteLength": 256}
    ibm = _doc(skins=[{"inverseBindMatrices": 0, "joints": [0]}], nodes=[{}],
               accessors=[{"bufferView": 0, "type": "MAT4", "componentType": FLOAT, "count": 1}],
               bufferViews=[view], buffers=[{"byteLength": 256}])
    mesh = _doc(meshes=[{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
                accessors=[{**_positions(4), "bufferView": 0},
                           {"type": "SCALAR", "componentType": 5125, "count": 6,
                            "bufferView": 1}],
                bufferViews=[{"buffer": 0, "byteLength": 48},
                             {"buffer": 0, "byteOffset": 48, "byteLength": 24}],
                buffers=[{"byteLength": 72}])
    clip = _scale_clip()
    clip["accessors"][0]["bufferView"] = 0
    clip["bufferViews"], clip["buffers"] = [{"buffer": 0, "byteLength": 8}], [{"byteLength": 8}]
    return [
        Case("data-less-inverse-bind-matrices", ibm, build=2, valid=True, words=("has no uri",)),
        Case("data-less-mesh", mesh, build=2, valid=True, words=("has no uri",)),
        Case("data-less-key-times", _doc(**clip), build=2, valid=True, words=("has no uri",)),
    ]


def _set(*path_and_value):
    """A change of the rig setting the value at a path of keys and indices."""
    *path, key, value = path_and_value

    def change(gltf: dict) -> None:
        target = gltf
        for step in path:
            target = target[step]
        target[key] = value
    return change


# References that are no index at all: negative, fractional, of another JSON type. The
# validator's code depends on the place: INVALID_INDEX for any such joint and for a negative
# skin, skeleton, inverseBindMatrices or target node; TYPE_MISMATCH for a non-integer one.
NOT_INDICES = {
    "skin-negative-joint": _set("skins", 0, "joints", 1, -1),
    "skin-fractional-joint": _set("skins", 0, "joints", 1, 0.5),
    "skin-string-joint": _set("skins", 0, "joints", 0, "Hips"),
    "skin-no-joint-is-a-node": _set("skins", 0, "joints", [-1, 0.5, 40]),
    "skin-negative-skeleton": _set("skins", 0, "skeleton", -1),
    "skin-fractional-skeleton": _set("skins", 0, "skeleton", 1.5),
    "skin-negative-ibm": _set("skins", 0, "inverseBindMatrices", -1),
    "skin-fractional-ibm": _set("skins", 0, "inverseBindMatrices", 1.5),
    "node-negative-skin": _set("nodes", 4, "skin", -1),
    "node-fractional-skin": _set("nodes", 4, "skin", 0.5),
    "node-string-skin": _set("nodes", 4, "skin", "0"),
    "animation-negative-target": _set("animations", 0, "channels", 0, "target", "node", -2),
    "animation-fractional-target": _set("animations", 0, "channels", 0, "target", "node", 2.5),
}


def _skin_in_unread_buffer(uri: str) -> bytes:
    """Two root joints and MAT3 matrices, in a buffer whose URI reads nothing."""
    return _doc(nodes=[{}, {}], skins=[{"inverseBindMatrices": 0, "joints": [0, 1]}],
                accessors=[{"type": "MAT3", "componentType": FLOAT, "count": 2, "bufferView": 0}],
                bufferViews=[{"buffer": 0, "byteLength": 72}],
                buffers=[{"uri": uri, "byteLength": 72}])


def _scale_values_wrong_twice() -> bytes:
    """A CUBICSPLINE scale channel whose values are SCALAR (not VEC3) and 2 (not 6)."""
    return _doc(nodes=[{}], animations=[{"samplers": [{"input": 0, "output": 1,
                                                       "interpolation": "CUBICSPLINE"}],
                                         "channels": [{"sampler": 0, "target": {
                                             "node": 0, "path": "scale"}}]}],
                accessors=[{"type": "SCALAR", "componentType": FLOAT, "count": 2, "min": [0],
                            "max": [1]}, {"type": "SCALAR", "componentType": FLOAT, "count": 2}])


# Buffers that cannot be read, and nodes naming a mesh, camera or child that does not exist:
# the file is unreadable, but the skin's problems need neither.
UNREAD_BUFFERS = {"skin-buffer-empty-uri": _skin_in_unread_buffer(""),
                  "skin-buffer-file-missing": _skin_in_unread_buffer("missing.bin"),
                  "skin-buffer-broken-data-uri": _skin_in_unread_buffer(
                      "data:application/octet-stream;;base64,AA=="),
                  "node-missing-mesh-camera-child-and-skin": _doc(
                      nodes=[{"camera": 0, "mesh": 0, "skin": 0}, {}, {"children": [4]}])}


def invalid_cases() -> list[Case]:
    """Files the Khronos validator rejects: refused with one line, or read where harmless."""
    json_text = _padded(_doc())
    return [
        Case("skin-empty-joints", _doc(nodes=[{}], skins=[{"joints": []}]), inspect=2,
             words=("joints must be a non-empty array",)),
        Case("skin-empty-object", _doc(skins=[{}]), inspect=2, words=("joints",)),
        Case("skin-unresolved-ibm", _doc(nodes=[{}], skins=[{"inverseBindMatrices": 0,
                                                             "joints": [0]}]),
             inspect=2, words=("accessor 0",)),
        Case("skin-unresolved-joint", _doc(nodes=[{}], skins=[{"joints": [0, 1]}]), inspect=2,
             words=("node 1",)),
        Case("skin-unresolved-skeleton", _doc(nodes=[{}], skins=[{"joints": [0], "skeleton": 1}]),
             inspect=2, words=("skeleton",)),
        *[Case(name, _rig_with(change), ".glb", inspect=2, words=("which is not an index",))
          for name, change in NOT_INDICES.items()],
        *[Case(name, data, inspect=2, words=("buffer 0" if "buffer" in name else "node 0",))
          for name, data in UNREAD_BUFFERS.items()],
        Case("mesh-positions-of-unknown-type", _rig_with(lambda g: g["accessors"][0].update(
            type="NotaVEC3")), ".glb", inspect=2, words=("'NotaVEC3' is not a glTF accessor type",)),
        Case("skin-on-node-without-mesh", _doc(nodes=[{"skin": 0}, {}], skins=[{"joints": [1]}]),
             build=0),
        Case("skin-unresolved-on-node", _doc(nodes=[{"skin": 0}]), inspect=2, words=("skin 0",)),
        Case("skin-unresolved-everything", _doc(skins=[{"inverseBindMatrices": 0, "joints": [0],
                                                        "skeleton": 0}]),
             inspect=2, words=("node 0",)),
        Case("skin-ibm-too-few", _doc(nodes=[{}, {}, {}, {"children": [0, 1, 2]}],
                                      skins=[{"inverseBindMatrices": 0, "joints": [0, 1, 2]}],
                                      accessors=[{"type": "MAT4", "count": 2,
                                                  "componentType": FLOAT}]),
             inspect=2, words=("2 inverse bind matrices for 3 joints",)),
        Case("skin-ibm-mat3", _doc(nodes=[{}], skins=[{"inverseBindMatrices": 0, "joints": [0]}],
                                   accessors=[{"type": "MAT3", "count": 1, "componentType": FLOAT}]),
             inspect=2, words=("float MAT4",)),
        Case("skin-skeleton-not-a-root", _doc(nodes=[{"children": [1]}, {}, {}],
                                              skins=[{"joints": [0, 1], "skeleton": 2}]),
             build=0),
        Case("mesh-unequal-joints", _skinned_without_data(
            meshes=[{"primitives": [{"attributes": {"POSITION": 0, "JOINTS_0": 1, "WEIGHTS_0": 2,
                                                    "JOINTS_1": 1}}]}], skins=[]),
             inspect=2, words=("2 JOINTS attribute(s) but 1 WEIGHTS",)),
        Case("animation-empty-objects", _doc(animations=[
            {}, {"channels": [], "samplers": []},
            {"channels": [{}, {"target": {}}], "samplers": [{}]}]), inspect=2,
             words=("animation 2 sampler 0",)),
        Case("animation-duplicate-targets", _doc(**{**_scale_clip(), "animations": [{
            "samplers": [{"input": 0, "output": 1}],
            "channels": [{"sampler": 0, "target": {"node": 0, "path": "scale"}}] * 2}]}),
             words=("no skins",)),
        *[Case(name, data, words=("no skins",)) for name, data in BOUNDS.items()],
        Case("buffer-empty-uri", _doc(buffers=[{"uri": "", "byteLength": 4}]), inspect=2,
             words=("uri",)),
        Case("asset-version-1", json.dumps({"asset": {"version": "1.0"}}).encode(), inspect=2,
             words=("1.0",)),
        Case("glb-bom", _glb(b"\xef\xbb\xbf" + json_text[:-3]), ".glb", inspect=None),
        Case("glb-chunk-too-big", _glb(json_text)[:-4], ".glb", inspect=2, words=("truncated",)),
        Case("glb-empty-json-chunk", _glb(b""), ".glb", inspect=2, words=("empty",)),
        Case("glb-invalid-json", _glb(b"{]  "), ".glb", inspect=2, words=("invalid JSON",)),
        Case("glb-version-1", _glb(json_text, version=1), ".glb", inspect=2, words=("version",)),
        Case("glb-length-too-long", _glb(json_text, length=12 + 8 + len(json_text) + 8), ".glb",
             inspect=2, words=("truncated",)),
        Case("glb-only-header", struct.pack("<III", GLB_MAGIC, 2, 12), ".glb", inspect=2,
             words=("GLB",)),
        Case("glb-only-bin-chunk", struct.pack("<III", GLB_MAGIC, 2, 20) + struct.pack(
            "<II", 0, CHUNK_BIN), ".glb", inspect=2, words=("JSON chunk",)),
        Case("glb-truncated-chunk-header", _glb(json_text)[:-len(json_text) - 4], ".glb",
             inspect=2, words=("truncated",)),
        Case("glb-zero-chunk-header", struct.pack("<III", GLB_MAGIC, 2, 20) + bytes(8), ".glb",
             inspect=2, words=("JSON chunk",)),
        Case("glb-zero-length", struct.pack("<III", GLB_MAGIC, 2, 0), ".glb", inspect=2,
             words=("GLB",)),
        Case("glb-empty-file", b"", ".glb", inspect=2, words=("empty",)),
        Case("glb-bad-magic", b"glTf" + bytes(16), ".glb", inspect=2, words=("magic",)),
        Case("glb-two-json-chunks", _glb(json_text, [(CHUNK_JSON, json_text)]), ".glb",
             inspect=None),
        Case("glb-misplaced-bin-chunk", struct.pack("<III", GLB_MAGIC, 2, 28 + len(json_text))
             + struct.pack("<II", 0, CHUNK_BIN) + struct.pack("<II", len(json_text), CHUNK_JSON)
             + json_text, ".glb", inspect=2, words=("JSON chunk",)),
        Case("glb-unaligned-chunk", _glb(json_text[:-1], [(CHUNK_BIN, bytes(4))]), ".glb",
             inspect=2, words=("not a multiple of 4",)),
    ]


CASES = valid_cases() + skinned_cases() + data_less_cases() + invalid_cases()
COMMANDS = tuple(SPEC_CODES)


def _run(case: Case, command: str, tmp: Path, capsys) -> tuple[int, str, str, Path]:
    asset = tmp / "asset"
    asset.mkdir(exist_ok=True)
    input_path = asset / f"a{case.suffix}"
    input_path.write_bytes(case.data)
    for name, data in case.extra.items():
        (asset / name).write_bytes(data)
    out = tmp / "out"
    args = {"build": ["-o", out], "analyze": ["-o", out / "a.skellod.yaml"],
            "init": ["-o", out / "a.skellod.yaml"]}.get(command, [])
    before = snapshot(asset)
    code, stdout, stderr = run_cli(capsys, *command.split(), input_path, *args)
    where = f"{case.name}: skellod {command} exit {code}\n{stderr[-1500:]}"
    assert code in SPEC_CODES[command], where
    assert "Traceback" not in stdout + stderr, where
    assert snapshot(asset) == before, f"{where}\nthe input folder changed"
    assert not leftovers(tmp), where
    written = sorted(p.name for p in out.rglob("*")) if out.exists() else []
    if code and command != "validate --strict" and command != "validate":
        assert written == [], f"{where}\nfailed but wrote {written}"
        lines = [ln for ln in stderr.splitlines() if ln.startswith("skellod: error: ")]
        assert len(lines) == 1 and lines[0].startswith(f"skellod: error: {input_path.name}: "), where
    return code, stdout, stderr, out


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_every_command_answers_cleanly(case: Case, tmp_path: Path, capsys):
    for command in COMMANDS:
        folder = tmp_path / command.replace(" ", "")
        folder.mkdir()
        code, stdout, stderr, out = _run(case, command, folder, capsys)
        expected = {"inspect": case.inspect, "build": case.build}.get(command)
        if expected is not None:
            assert code == expected, f"{case.name}: {command} exit {code}\n{stderr}"
        if code and command in ("inspect", "build") and (expected or case.words):
            for word in case.words:
                assert word in stderr or code == 0, (case.name, command, word, stderr)
        if command == "build" and code == 0:
            assert {"a.skellod.json", "a.lod0.glb"} <= {p.name for p in out.iterdir()}


@pytest.mark.parametrize("case", [c for c in CASES if c.valid], ids=lambda c: c.name)
def test_valid_files_are_inspected_as_text_and_json(case: Case, tmp_path: Path, capsys):
    code, stdout, stderr, _ = _run(case, "inspect", tmp_path, capsys)
    assert code == 0, stderr
    text = stdout
    code, stdout, stderr = run_cli(capsys, "inspect", tmp_path / "asset" / f"a{case.suffix}",
                                   "--json")
    assert code == 0, stderr
    report = json.loads(stdout)
    assert report["file"] == f"a{case.suffix}"
    assert ("no skins" in text) == (not report["skins"])


def test_data_less_skin_is_reported_without_its_influences(tmp_path: Path, capsys):
    """Joints and skins come from the JSON; what needs the missing bytes is left out, said so."""
    case = next(c for c in CASES if c.name == "data-less-inverse-bind-matrices")
    _run(case, "inspect", tmp_path, capsys)
    code, stdout, stderr = run_cli(capsys, "inspect", tmp_path / "asset" / "a.gltf", "--json")
    report = json.loads(stdout)
    assert code == 0 and len(report["joints"]) == 1 and report["skins"][0]["joints"] == 1
    assert report["mirror_pairs"] == []


def test_matrix_columns_are_padded_except_after_the_last(tmp_path: Path):
    path = tmp_path / "m.gltf"
    path.write_bytes(_matrices())
    doc = read(path)
    assert doc.accessor(0).tolist() == [[1, 2, -3, -4], [5, 6, -7, -8]]
    assert doc.accessor(1).tolist() == [list(range(1, 10)), list(range(10, 19))]


def test_integers_written_as_floats_read_as_the_integers(tmp_path: Path):
    plain, floats = tmp_path / "p.glb", tmp_path / "f.glb"
    plain.write_bytes(hc.glb(*hc.rig()))
    floats.write_bytes(_rig_with(_floats_everywhere))
    a, b = read(plain), read(floats)
    assert a.json == b.json and isinstance(b.json["skins"][0]["joints"][0], int)
    assert all(np.array_equal(a.accessor(i), b.accessor(i)) for i in range(len(a.json["accessors"])))


def test_sparse_values_over_a_packed_view_replace_their_elements(tmp_path: Path):
    path = tmp_path / "s.glb"
    path.write_bytes(_sparse_rig())
    plain = tmp_path / "p.glb"
    plain.write_bytes(hc.glb(*hc.rig()))
    assert np.array_equal(read(path).accessor(0), read(plain).accessor(0))
    gltf = read(path).json
    gltf["buffers"] = [{"byteLength": 4, "uri": "data:application/octet-stream;base64,"
                        + base64.b64encode(np.array([1.5], "<f4").tobytes()).decode()},
                       {"byteLength": 4, "uri": "data:application/octet-stream;base64,"
                        + base64.b64encode(np.array([1], "<u4").tobytes()).decode()}]
    gltf["bufferViews"] = [{"buffer": 0, "byteLength": 4}, {"buffer": 1, "byteLength": 4}]
    gltf["accessors"] = [{"type": "SCALAR", "componentType": FLOAT, "count": 2, "sparse": {
        "count": 1, "indices": {"bufferView": 1, "componentType": 5125},
        "values": {"bufferView": 0}}}]
    for key in ("meshes", "skins", "animations", "nodes", "scenes", "scene"):
        gltf.pop(key, None)
    path = tmp_path / "z.gltf"
    path.write_text(json.dumps(gltf))
    assert read(path).accessor(0).ravel().tolist() == [0.0, 1.5]


def test_the_corpus_covers_every_category():
    names = {c.name.split("-")[0] for c in CASES}
    assert {"skin", "node", "accessor", "animation", "mesh", "buffer", "asset", "scenes",
            "glb", "data", "rig"} <= names
    assert sum(c.valid for c in CASES) >= 29 and len(CASES) >= 65


def test_cases_marked_valid_are_valid_for_the_khronos_validator(tmp_path: Path):
    """The corpus's own claim, checked: what it marks valid, the Khronos validator accepts."""
    from conftest import validate_files

    paths = []
    for case in CASES:
        if case.valid:
            folder = tmp_path / case.name
            folder.mkdir()
            (folder / f"a{case.suffix}").write_bytes(case.data)
            for name, data in case.extra.items():
                (folder / name).write_bytes(data)
            paths.append(folder / f"a{case.suffix}")
    reports = validate_files(paths)
    errors = {Path(r["file"]).parent.name: [m["code"] for m in r.get("messages", [])
                                            if m["severity"] == 0] or r.get("fatal")
              for r in reports if r.get("errors")}
    assert len(reports) == len(paths) and not errors, errors


@pytest.mark.parametrize("name", ["data-less-inverse-bind-matrices", "data-less-mesh",
                                  "data-less-key-times"])
def test_validate_passes_what_has_no_data_to_check(tmp_path: Path, capsys, name):
    """Bytes a .gltf does not carry are not checked, as by the glTF-Validator: no error."""
    case = next(c for c in CASES if c.name == name)
    _run(case, "inspect", tmp_path, capsys)
    code, stdout, stderr = run_cli(capsys, "validate", tmp_path / "asset" / "a.gltf", "--json")
    findings = json.loads(stdout)["findings"]
    assert code == 0, stderr
    assert not [f for f in findings if f["severity"] == "error"], findings


UNRESOLVED = ("skin-unresolved-ibm", "skin-unresolved-joint", "skin-unresolved-skeleton",
              "skin-unresolved-everything", "skin-unresolved-on-node")


def test_unresolved_skin_references_are_findings_with_the_khronos_count(tmp_path: Path, capsys):
    """A skin naming a node or accessor that does not exist is a finding of validate, under
    the validator's code and with its count; build refuses it (the cases' own test)."""
    from conftest import validate_files

    paths = []
    for name in UNRESOLVED:
        folder = tmp_path / name
        folder.mkdir()
        (folder / "a.gltf").write_bytes(next(c for c in CASES if c.name == name).data)
        paths.append(folder / "a.gltf")
    theirs = {Path(r["file"]).parent.name: sum(m["code"] == "UNRESOLVED_REFERENCE" for m in
                                               r["messages"]) for r in validate_files(paths)}
    for path in paths:
        code, stdout, stderr = run_cli(capsys, "validate", path, "--json")
        assert code == 1, stderr
        found = [f for f in json.loads(stdout)["findings"] if f["code"] == "skin-reference-missing"]
        assert all(f["khronos"] == "UNRESOLVED_REFERENCE" and f["severity"] == "error" and
                   f["pointer"].startswith(("/skins/0/", "/nodes/0/skin")) for f in found)
        assert sum(f["count"] for f in found) == theirs[path.parent.name] > 0, path.parent.name
    assert theirs["skin-unresolved-everything"] == 3


# Khronos codes that a reference which is no index gives, and the pointers they are on.
NOT_INDEX_CODES = ("INVALID_INDEX", "TYPE_MISMATCH", "SKIN_NO_COMMON_ROOT",
                   "NODE_SKINNED_MESH_WITHOUT_SKIN", "UNRESOLVED_REFERENCE")


def test_references_that_are_no_index_are_findings_with_the_khronos_codes(tmp_path: Path,
                                                                           capsys):
    """A skin, joint, skeleton, matrices accessor or target node that is negative or not an
    integer: validate reports each under the validator's code, as many times, and still runs
    its other rules; inspect and build refuse the file with one line (the cases' own test)."""
    from conftest import validate_files

    paths = []
    for name in NOT_INDICES:
        folder = tmp_path / name
        folder.mkdir()
        (folder / "a.glb").write_bytes(next(c for c in CASES if c.name == name).data)
        paths.append(folder / "a.glb")
    reports = {Path(r["file"]).parent.name: r for r in validate_files(paths)}
    for path in paths:
        name = path.parent.name
        theirs = {code: sum(m["code"] == code for m in reports[name]["messages"])
                  for code in NOT_INDEX_CODES}
        code, stdout, stderr = run_cli(capsys, "validate", "--strict", path, "--json")
        findings = json.loads(stdout)["findings"]
        ours = {k: sum(f["count"] for f in findings if f["khronos"] == k) for k in NOT_INDEX_CODES}
        assert code == 1 and "unreadable" not in {f["code"] for f in findings}, (name, stderr)
        assert ours == theirs, name
        assert theirs["INVALID_INDEX"] + theirs["TYPE_MISMATCH"] >= 1, name
    # the validator finds no common root for a skin none of whose joints is a node
    assert sum(m["code"] == "SKIN_NO_COMMON_ROOT" for m in
               reports["skin-no-joint-is-a-node"]["messages"]) == 1
    assert {m["code"] for m in reports["node-string-skin"]["messages"]} >= {
        "TYPE_MISMATCH", "NODE_SKINNED_MESH_WITHOUT_SKIN"}


def test_rules_that_need_no_data_report_when_a_buffer_cannot_be_read(tmp_path: Path, capsys):
    """The validator reports a buffer it cannot read, or a node's mesh that does not exist, and
    still checks the skins; so does validate: each is an unreadable finding (exit 2), and the
    skin's problems are reported under the validator's codes, as many times."""
    from conftest import validate_files

    paths = []
    for name, data in UNREAD_BUFFERS.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "a.gltf").write_bytes(data)
        paths.append(tmp_path / name / "a.gltf")
    reports = {Path(r["file"]).parent.name: r for r in validate_files(paths)}
    for path in paths:
        name = path.parent.name
        skin_codes = {"SKIN_IBM_INVALID_FORMAT": 1, "SKIN_NO_COMMON_ROOT": 1}
        if name.startswith("node"):
            skin_codes = {"UNRESOLVED_REFERENCE": 1}  # on /nodes/0/skin; the others are not
        theirs = {k: sum(m["code"] == k and (k != "UNRESOLVED_REFERENCE" or
                                             m["pointer"] == "/nodes/0/skin")
                         for m in reports[name]["messages"]) for k in skin_codes}
        code, stdout, stderr = run_cli(capsys, "validate", "--strict", path, "--json")
        findings = json.loads(stdout)["findings"]
        ours = {k: sum(f["count"] for f in findings if f["khronos"] == k) for k in skin_codes}
        assert theirs == ours == skin_codes, name
        assert code == 2, name
        unread = [f["message"] for f in findings if f["code"] == "unreadable"]
        assert len(unread) == (3 if name.startswith("node") else 1), (name, unread)
        assert all(("buffer 0" if "buffer" in name else "node") in m for m in unread), unread


def test_values_of_a_forbidden_format_still_have_their_count_checked(tmp_path: Path, capsys):
    from conftest import validate_files

    path = tmp_path / "a.gltf"
    path.write_bytes(_scale_values_wrong_twice())
    codes = ("ANIMATION_SAMPLER_OUTPUT_ACCESSOR_INVALID_FORMAT",
             "ANIMATION_SAMPLER_OUTPUT_ACCESSOR_INVALID_COUNT")
    report = validate_files([path])[0]
    theirs = {k: sum(m["code"] == k for m in report["messages"]) for k in codes}
    code, stdout, stderr = run_cli(capsys, "validate", "--strict", path, "--json")
    findings = json.loads(stdout)["findings"]
    assert {k: sum(f["count"] for f in findings if f["khronos"] == k) for k in codes} == theirs
    assert theirs == {k: 1 for k in codes} and code == 1


def test_empty_arrays_of_the_input_are_left_out_of_outputs(tmp_path: Path, capsys):
    case = next(c for c in CASES if c.name == "rig-empty-arrays")
    _, _, _, out = _run(case, "build", tmp_path, capsys)
    from conftest import validate_files

    outputs = sorted(out.glob("*.glb"))
    reports = validate_files(outputs)
    assert outputs and all(r["errors"] == 0 for r in reports), reports
    for path in outputs:
        gltf = read(path).json
        assert "cameras" not in gltf and "extensionsUsed" not in gltf
        assert "children" not in gltf["nodes"][3] and "nodes" not in gltf["scenes"][1]
        assert gltf["extras"] == {"kept": []}  # user data is not glTF's to prune


def test_init_refuses_what_build_refuses(tmp_path: Path, capsys):
    """A file whose geometry needs a decoder skellod lacks: no sidecar for a build that
    cannot happen, the same line as build's."""
    gltf, binary = hc.rig()
    gltf["extensionsUsed"] = gltf["extensionsRequired"] = ["EXT_meshopt_compression"]
    case = Case("rig-meshopt-required", hc.glb(gltf, binary), ".glb")
    lines = {}
    for command in ("build", "init"):
        folder = tmp_path / command
        folder.mkdir()
        code, _, stderr, _ = _run(case, command, folder, capsys)
        assert code == 2, stderr
        lines[command] = stderr.splitlines()[0]
    assert lines["init"] == lines["build"] and "EXT_meshopt_compression" in lines["init"]
    code, stdout, _ = run_cli(capsys, "inspect", tmp_path / "init" / "asset" / "a.glb")
    assert code == 0 and "EXT_meshopt_compression" in stdout


def test_strict_passes_valid_files_whatever_their_joint_names(tmp_path: Path, capsys):
    """Unnamed and unweighted joints are advice: --strict fails none of the valid cases for
    them. Only zero inverse bind matrices (valid glTF, but every vertex collapses) fail it."""
    failed = {}
    for case in CASES:
        if case.valid:
            folder = tmp_path / case.name
            folder.mkdir()
            code, _, _, _ = _run(case, "validate --strict", folder, capsys)
            if code:
                failed[case.name] = code
    assert failed == {"skin-ibm-without-data": 1}


def test_a_skin_on_a_node_without_mesh_is_left_out_of_outputs(tmp_path: Path, capsys):
    """glTF forbids it and it moves nothing: validate says so as the validator does, build
    says what it did and writes valid outputs."""
    from conftest import validate_files

    case = next(c for c in CASES if c.name == "skin-on-node-without-mesh")
    code, _, stderr, out = _run(case, "build", tmp_path, capsys)
    assert code == 0 and "have a skin but no mesh" in stderr
    assert all(r["errors"] == 0 for r in validate_files(sorted(out.glob("*.glb"))))
    assert "skin" not in read(out / "a.lod0.glb").json["nodes"][0]
    code, stdout, _ = run_cli(capsys, "validate", tmp_path / "asset" / "a.gltf", "--json")
    found = [f for f in json.loads(stdout)["findings"] if f["code"] == "skin-node-without-mesh"]
    assert code == 1 and [(f["khronos"], f["count"], f["pointer"]) for f in found] == [
        ("UNSATISFIED_DEPENDENCY", 1, "/nodes/0/skin")]


def test_a_skin_on_a_mesh_without_joints_is_left_out_and_the_rest_verifies(tmp_path: Path,
                                                                           capsys):
    """A real export with one more node drawing a mesh without JOINTS_n with the skin: glTF
    forbids it and it moves nothing, so build warns, leaves that skin out, writes valid files,
    and verify plays the rest."""
    import glb
    from conftest import sample, validate_files

    gltf, binary = glb.unpack(sample("RiggedSimple.glb").read_bytes())
    prim = gltf["meshes"][0]["primitives"][0]
    gltf["meshes"].append({"primitives": [{"attributes": {
        "POSITION": prim["attributes"]["POSITION"]}}]})
    gltf["nodes"].append({"name": "Rigid", "mesh": len(gltf["meshes"]) - 1, "skin": 0})
    gltf["scenes"][gltf.get("scene", 0)]["nodes"].append(len(gltf["nodes"]) - 1)
    asset = tmp_path / "rigid.glb"
    asset.write_bytes(glb.pack(json.dumps(gltf).encode(), binary))
    code, stdout, _ = run_cli(capsys, "validate", asset, "--json")
    found = [f for f in json.loads(stdout)["findings"] if f["code"] == "skin-mesh-not-skinned"]
    assert code == 1 and [(f["khronos"], f["count"]) for f in found] == [
        ("NODE_SKIN_WITH_NON_SKINNED_MESH", 1)]
    out = tmp_path / "out"
    code, _, stderr = run_cli(capsys, "build", asset, "-o", out, "--verify")
    assert code == 0 and "mesh without JOINTS_n" in stderr and "left out" in stderr
    assert all(r["errors"] == 0 for r in validate_files(sorted(out.glob("*.glb"))))
    nodes = read(out / "rigid.lod0.glb").json["nodes"]
    assert "skin" not in nodes[-1] and "skin" in nodes[2]
    code, stdout, _ = run_cli(capsys, "verify", asset, out / "rigid.skellod.json", "--json")
    assert code == 0 and json.loads(stdout)["lods"][0]["error"] == 0.0


def test_declared_bounds_are_checked_as_the_validator_checks_them(tmp_path: Path, capsys):
    from conftest import validate_files

    codes = ("ACCESSOR_MIN_MISMATCH", "ACCESSOR_MAX_MISMATCH", "ACCESSOR_ELEMENT_OUT_OF_MIN_BOUND",
             "ACCESSOR_ELEMENT_OUT_OF_MAX_BOUND")
    paths = []
    for name, data in BOUNDS.items():
        (tmp_path / f"{name}.gltf").write_bytes(data)
        paths.append(tmp_path / f"{name}.gltf")
    for report in validate_files(paths):
        theirs = {c: sum(m["code"] == c for m in report["messages"]) for c in codes}
        code, stdout, _ = run_cli(capsys, "validate", report["file"], "--json")
        ours = {c: sum(f["count"] for f in json.loads(stdout)["findings"] if f["khronos"] == c)
                for c in codes}
        assert code == 1 and ours == theirs and sum(theirs.values()) >= 2, report["file"]


def test_influence_attributes_are_checked_without_skins(tmp_path: Path, capsys):
    """JOINTS_n without WEIGHTS_n is an error of the mesh, skin or no skin, as the validator says."""
    case = next(c for c in CASES if c.name == "mesh-unequal-joints")
    _run(case, "inspect", tmp_path, capsys)
    code, stdout, _ = run_cli(capsys, "validate", tmp_path / "asset" / "a.gltf", "--json")
    found = {f["code"]: (f["khronos"], f["count"]) for f in json.loads(stdout)["findings"]}
    assert code == 1 and found["skin-attributes-unpaired"] == (
        "MESH_PRIMITIVE_JOINTS_WEIGHTS_MISMATCH", 1) and "no-skins" in found


def _broken_clips(gltf: dict) -> None:
    """Beside the rig's clip (given a duplicate target, a finding of the rules that still run),
    one clip per way a channel or sampler can be broken, and a skin without joints."""
    bend = gltf["animations"][0]

    def clip(channel: dict | None = None, sampler: dict | None = None, drop: str | None = None):
        out = json.loads(json.dumps(bend))
        out["channels"][0].update(channel or {})
        out["samplers"][0].update(sampler or {})
        if drop:
            part, key = drop.split(".")
            del (out["channels"][0] if part == "channel" else
                 out["channels"][0]["target"] if part == "target" else out["samplers"][0])[key]
        return out

    gltf["animations"] += [
        clip({"sampler": 7}), clip({"sampler": -1}), clip(sampler={"input": "6"}),
        clip(sampler={"output": 99}), clip(drop="sampler.output"), clip(drop="channel.target"),
        clip(drop="target.path"), clip(sampler={"interpolation": "CUBIC"}),
        clip({"target": {"node": 2, "path": "position"}}),
        {"samplers": bend["samplers"]}, {"channels": [], "samplers": []}]
    bend["channels"].append(dict(bend["channels"][0]))
    gltf["skins"].append({"joints": []})


STRUCTURE_CODES = ("EMPTY_ENTITY", "UNDEFINED_PROPERTY", "UNRESOLVED_REFERENCE", "INVALID_INDEX",
                   "TYPE_MISMATCH", "VALUE_NOT_IN_LIST", "ANIMATION_DUPLICATE_TARGETS")


def test_broken_clips_and_skins_are_findings_with_the_khronos_counts(tmp_path: Path, capsys):
    """Channels and samplers that miss a part or name nothing, values glTF does not define and
    a skin without joints: validate reports each under the validator's code, as many times, and
    the rules still run on the rest (exit 1, not unreadable); build refuses it with one line."""
    from conftest import validate_files

    path = tmp_path / "a.glb"
    path.write_bytes(_rig_with(_broken_clips))
    report = validate_files([path])[0]
    theirs = {k: sum(m["code"] == k for m in report["messages"]) for k in STRUCTURE_CODES}
    code, stdout, stderr = run_cli(capsys, "validate", "--strict", path, "--json")
    findings = json.loads(stdout)["findings"]
    ours = {k: sum(f["count"] for f in findings if f["khronos"] == k) for k in STRUCTURE_CODES}
    assert code == 1 and "unreadable" not in {f["code"] for f in findings}, stderr
    assert ours == theirs and all(theirs.values()), (ours, theirs)
    code, _, stderr = run_cli(capsys, "build", path, "-o", tmp_path / "out")
    assert code == 2 and stderr.count("skellod: error: a.glb: ") == 1, stderr
    assert not (tmp_path / "out").exists()


def test_clips_without_channels_or_with_unknown_paths_are_built_valid(tmp_path: Path, capsys):
    """An animation without channels is written with one still channel, and a channel whose
    path glTF does not define is carried over: build warns for each as validate reports them,
    its outputs keep every clip and have no Khronos error, and they verify."""
    from conftest import validate_files

    def change(gltf):
        bend = gltf["animations"][0]
        gltf["animations"] += [{"name": "Empty", "channels": [], "samplers": []},
                               {"name": "Unset", "samplers": bend["samplers"]}]
        bend["channels"].append({"sampler": 0, "target": {"node": 3, "path": "position"}})

    path = tmp_path / "a.glb"
    path.write_bytes(_rig_with(change))
    code, stdout, _ = run_cli(capsys, "validate", path, "--json")
    found = {f["code"]: f["message"] for f in json.loads(stdout)["findings"]}
    assert code == 1 and {"anim-structure-empty", "anim-property-undefined",
                          "anim-path-unknown"} <= set(found)
    (tmp_path / "a.skellod.yaml").write_text("skellod: 1\ndefault_importance: 1\n"
                                             "lods:\n  - bones: 2\n")
    code, _, stderr = run_cli(capsys, "build", path, "-o", tmp_path / "out", "--chain")
    assert code == 0, stderr
    for code_name in ("anim-structure-empty", "anim-property-undefined", "anim-path-unknown"):
        assert stderr.count(found[code_name]) == 1, (code_name, stderr)
    outputs = sorted((tmp_path / "out").glob("*.glb"))
    for report in validate_files(outputs):
        assert report["errors"] == 0, report
    for output in outputs:
        clips = read(output).json["animations"]
        assert [c.get("name") for c in clips] == ["Bend", "Empty", "Unset"]
        assert all(len(c["channels"]) == len(c["samplers"]) == 1 for c in clips[1:])
    code, _, stderr = run_cli(capsys, "verify", path, tmp_path / "out" / "a.skellod.json")
    assert code == 0, stderr
