"""`validate --strict` against the Khronos glTF-Validator, code by code and count by count.

Every sample (and the hostile corpus's small rig) is checked as exported and in many broken
variants, each made by one mutation of its skins, joints, weights, inverse bind matrices or
animations (`MUTATIONS`). The pinned Khronos validator and `skellod validate --strict --json`
run over all of them; for every skeleton-related Khronos code (the `Khronos` column of the
codes table) skellod must report the same number of issues, under the code it names, at a
severity no weaker: a Khronos error is a skellod error.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import hostile_corpus as hc
import numpy as np
import pytest
from conftest import ROOT, SAMPLE_FILES, SAMPLES, validate_files
from mutate import Asset

from skellod_cli import validate as V
from skellod_cli.components import FLOAT, SHORT, UNSIGNED_BYTE

# Every Khronos code skellod names: these are compared on every file.
SKELETON_CODES = {k for _, k, _ in V.RULES.values() if k}
# Codes the validator also uses for objects skellod does not check: compared only where the
# pointer is on a skeleton object.
# Where skeleton data is used: JOINTS_n/WEIGHTS_n, inverse bind matrices, animation samplers.
SKELETON_DATA = re.compile(r"^/(meshes/\d+/primitives/\d+/attributes/(JOINTS|WEIGHTS)_\d+|skins/\d+/"
                           r"inverseBindMatrices|animations/\d+/samplers/\d+/(input|output))$")
ON_SKELETON = {
    "DUPLICATE_ELEMENTS": re.compile(r"^/(skins/\d+/joints|nodes/\d+/children)/\d+$"),
    "UNRESOLVED_REFERENCE": re.compile(r"^/(animations/\d+/channels/\d+/target/node|skins/\d+/"
                                       r"(joints/\d+|skeleton|inverseBindMatrices)|nodes/\d+/skin"
                                       r"|animations/\d+/(channels/\d+/sampler|samplers/\d+/"
                                       r"(input|output)))$"),
    "INVALID_INDEX": re.compile(r"^/(animations/\d+/channels/\d+/target/node|skins/\d+/"
                                r"(joints/\d+|skeleton|inverseBindMatrices)|nodes/\d+/skin"
                                r"|animations/\d+/(channels/\d+/sampler|samplers/\d+/"
                                r"(input|output)))$"),
    "TYPE_MISMATCH": re.compile(r"^/(animations/\d+/channels/\d+/target/node|skins/\d+/"
                                r"(skeleton|inverseBindMatrices)|nodes/\d+/skin"
                                r"|animations/\d+/(channels/\d+/sampler|samplers/\d+/"
                                r"(input|output)))$"),
    "EMPTY_ENTITY": re.compile(r"^/(skins/\d+/joints|animations/\d+/(channels|samplers))$"),
    "UNDEFINED_PROPERTY": re.compile(r"^/(skins/\d+|animations/\d+(/channels/\d+(/target)?"
                                     r"|/samplers/\d+)?)$"),
    "VALUE_NOT_IN_LIST": re.compile(r"^/animations/\d+/(samplers/\d+/interpolation|channels/\d+/"
                                    r"target/path)$"),
    "UNSATISFIED_DEPENDENCY": re.compile(r"^/nodes/\d+/skin$"),
    "MESH_PRIMITIVE_ATTRIBUTES_ACCESSOR_INVALID_FORMAT": re.compile(
        r"^/meshes/\d+/primitives/\d+/attributes/(JOINTS|WEIGHTS)_\d+$"),
    "VALUE_NOT_IN_RANGE": re.compile(r"^/nodes/\d+/rotation/\d+$"),
    "MESH_PRIMITIVE_UNEQUAL_ACCESSOR_COUNT": re.compile(
        r"^/meshes/\d+/primitives/\d+/attributes/(JOINTS|WEIGHTS)_\d+$"),
    "MESH_PRIMITIVE_ACCESSOR_UNALIGNED": re.compile(
        r"^/meshes/\d+/primitives/\d+/attributes/(JOINTS|WEIGHTS)_\d+$"),
    "MESH_PRIMITIVE_ACCESSOR_WITHOUT_BYTESTRIDE": re.compile(
        r"^/meshes/\d+/primitives/\d+/attributes/(JOINTS|WEIGHTS)_\d+$"),
    "BUFFER_VIEW_TARGET_OVERRIDE": SKELETON_DATA,
    "ACCESSOR_USAGE_OVERRIDE": SKELETON_DATA,
    "ACCESSOR_INVALID_FLOAT": None,  # mesh data: compared where skellod reads it (all meshes)
}
# Codes whose pointer does not tell skeleton objects from others (every indexed attribute
# semantic): compared only where the message names JOINTS or WEIGHTS.
ON_SKELETON_MESSAGE = {
    "MESH_PRIMITIVE_INDEXED_SEMANTIC_CONTINUITY": re.compile(r".*semantic '(JOINTS|WEIGHTS)'"),
}
LOOP_DEPENDENT = ("SKIN_NO_COMMON_ROOT", "SKIN_SKELETON_INVALID", "NODE_SKIN_NO_SCENE")
# Khronos warnings skellod reports as info: glTF itself says the transform is ignored, and the
# mesh deforms as the joints say.
INFO_BY_DESIGN = {"NODE_SKINNED_MESH_NON_ROOT", "NODE_SKINNED_MESH_LOCAL_TRANSFORMS"}
SEVERITY = {0: V.ERROR, 1: V.WARNING, 2: V.INFO, 3: V.INFO}
RANK = {V.ERROR: 0, V.WARNING: 1, V.INFO: 2}


# -- mutations: each breaks one rule of one sample, or returns False where it cannot ------------

def _skinned(a: Asset):
    found = a.skinned()
    return found[0] if found else (None, None)


def _influences(a: Asset):
    """(joints accessor, weights accessor, joints (v, 4), weights (v, 4) in [0, 1], skin)."""
    s, prim = _skinned(a)
    if prim is None:
        return None
    attrs = prim["attributes"]
    return (attrs["JOINTS_0"], attrs["WEIGHTS_0"], a.values(attrs["JOINTS_0"]).astype(np.int64),
            a.floats(attrs["WEIGHTS_0"]), s)


def _store_weights(a: Asset, acc: int, w: np.ndarray) -> None:
    meta = a.gltf["accessors"][acc]
    if meta["componentType"] != FLOAT:
        w = np.rint(np.clip(w, 0, 1) * {UNSIGNED_BYTE: 255}.get(meta["componentType"], 65535))
    a.replace(acc, w)


def weights_unnormalized(a):
    found = _influences(a)
    if found is None:
        return False
    _, wa, _, w, _ = found
    w[:7] *= 0.9
    _store_weights(a, wa, w)


def weights_negative(a):
    found = _influences(a)
    if found is None or a.gltf["accessors"][found[1]]["componentType"] != FLOAT:
        return False
    ja, wa, j, w, _ = found
    j[:3, :2], w[:3] = [0, 1], [1.25, -0.25, 0, 0]
    a.replace(ja, j)
    _store_weights(a, wa, w)


def joints_out_of_range(a):
    found = _influences(a)
    if found is None:
        return False
    ja, _, j, _, s = found
    j[:5, 0] = min(len(a.gltf["skins"][s]["joints"]) + 3, 255)
    a.replace(ja, j)


def joints_zero_weight(a):
    found = _influences(a)
    if found is None:
        return False
    ja, _, j, w, _ = found
    free = np.flatnonzero((w[:, 3] == 0) & (j[:, 3] == 0))[:6]
    j[free, 3] = 1
    a.replace(ja, j)


def joints_duplicate(a):
    found = _influences(a)
    if found is None:
        return False
    ja, _, j, w, _ = found
    two = np.flatnonzero((w[:, 0] > 0) & (w[:, 1] > 0))[:4]
    if not len(two):
        return False
    j[two, 1] = j[two, 0]
    a.replace(ja, j)


def joints_normalized(a):
    _, prim = _skinned(a)
    if prim is None:
        return False
    a.gltf["accessors"][prim["attributes"]["JOINTS_0"]]["normalized"] = True


def joints_without_weights(a):
    _, prim = _skinned(a)
    if prim is None or "JOINTS_1" in prim["attributes"]:
        return False
    prim["attributes"]["JOINTS_1"] = prim["attributes"]["JOINTS_0"]


def weights_count(a):
    _, prim = _skinned(a)
    if prim is None:
        return False
    meta = dict(a.gltf["accessors"][prim["attributes"]["WEIGHTS_0"]])
    meta["count"] -= 1
    a.gltf["accessors"].append(meta)  # one vertex fewer than the others, in the same data
    prim["attributes"]["WEIGHTS_0"] = len(a.gltf["accessors"]) - 1


def _joint_node(a) -> dict:
    return a.gltf["nodes"][a.gltf["skins"][0]["joints"][-1]]


def node_rotation_not_unit(a):
    _joint_node(a)["rotation"] = [0.0, 0.0, 0.0, 0.99]


def node_rotation_out_of_range(a):
    _joint_node(a)["rotation"] = [0.0, 0.0, 1.25, -1.25]


def node_matrix_and_trs(a):
    node = _joint_node(a)
    if "matrix" in node:
        node["translation"] = [0.0, 0.0, 0.0]
    else:
        node["matrix"] = [1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0]
        node.setdefault("scale", [1.0, 1.0, 1.0])


def skin_joint_twice(a):
    skin = a.gltf["skins"][0]
    skin["joints"].append(skin["joints"][0])


def children_twice(a):
    node = next((n for n in a.gltf["nodes"] if n.get("children")), None)
    if node is None:
        return False
    node["children"].append(node["children"][0])


def _leaf_joint(a: Asset, s: int = 0) -> int | None:
    parents = a.parents()
    joints = a.gltf["skins"][s]["joints"]
    leaves = [j for j in joints if not a.gltf["nodes"][j].get("children") and j in parents]
    return leaves[-1] if leaves else None


def joint_not_in_scene(a):
    s, prim = _skinned(a)
    if prim is None:
        return False
    mesh = next(n["mesh"] for n in a.gltf["nodes"] if n.get("skin") == s and "mesh" in n)
    a.gltf["nodes"].append({"name": "Elsewhere", "mesh": mesh, "skin": s})
    a.gltf.setdefault("scenes", [{"nodes": a.roots()[:-1]}])
    a.gltf["scenes"].append({"nodes": [len(a.gltf["nodes"]) - 1]})


def skinned_mesh_without_skin(a):
    s, prim = _skinned(a)
    if prim is None:
        return False
    mesh = next(n["mesh"] for n in a.gltf["nodes"] if n.get("skin") == s and "mesh" in n)
    a.gltf["nodes"].append({"name": "Unskinned", "mesh": mesh})
    if a.gltf.get("scenes"):
        a.gltf["scenes"][a.gltf.get("scene", 0)]["nodes"].append(len(a.gltf["nodes"]) - 1)


def skin_on_mesh_without_joints(a):
    s, prim = _skinned(a)
    if prim is None:
        return False
    a.gltf["meshes"].append({"primitives": [{"attributes": {
        "POSITION": prim["attributes"]["POSITION"]}}]})
    a.gltf["nodes"].append({"name": "Rigid", "mesh": len(a.gltf["meshes"]) - 1, "skin": s})
    if a.gltf.get("scenes"):
        a.gltf["scenes"][a.gltf.get("scene", 0)]["nodes"].append(len(a.gltf["nodes"]) - 1)


def no_common_root(a):
    leaf = _leaf_joint(a)
    if leaf is None:
        return False
    parent = a.parents()[leaf]
    a.gltf["nodes"][parent]["children"].remove(leaf)
    if not a.gltf["nodes"][parent]["children"]:
        del a.gltf["nodes"][parent]["children"]
    if a.gltf.get("scenes"):
        a.gltf["scenes"][a.gltf.get("scene", 0)]["nodes"].append(leaf)


def two_parents(a):
    leaf = _leaf_joint(a)
    if leaf is None:
        return False
    other = next((j for j in a.gltf["skins"][0]["joints"] if j not in (a.parents()[leaf], leaf)),
                 None)
    if other is None:
        return False
    a.gltf["nodes"][other].setdefault("children", []).append(leaf)


def node_loop(a):
    leaf = _leaf_joint(a)
    if leaf is None:
        return False
    a.gltf["nodes"][leaf]["children"] = [a.parents()[leaf]]


def skeleton_not_root(a):
    leaf = _leaf_joint(a)
    if leaf is None:
        return False
    a.gltf["skins"][0]["skeleton"] = leaf


def _ibm(a: Asset):
    skin = a.gltf["skins"][0]
    acc = skin.get("inverseBindMatrices")
    if acc is None or "bufferView" not in a.gltf["accessors"][acc]:
        return None, None
    return acc, a.floats(acc)


def ibm_too_few(a):
    acc, m = _ibm(a)
    if acc is None:
        return False
    a.replace(acc, m[:-1])


def ibm_too_many(a):
    acc, m = _ibm(a)
    if acc is None:
        return False
    a.replace(acc, np.concatenate([m, np.eye(4).reshape(1, 16)]))


def ibm_strided(a):
    acc, m = _ibm(a)
    if acc is None:
        return False
    a.replace(acc, m, stride=80)


def ibm_not_affine(a):
    acc, m = _ibm(a)
    if acc is None:
        return False
    m[:2, 3] = 0.5
    m[0, 15] = 2.0
    a.replace(acc, m)


def ibm_zero(a):
    acc, m = _ibm(a)
    if acc is None:
        return False
    a.replace(acc, np.zeros_like(m))


def ibm_without_data(a):
    acc, _ = _ibm(a)
    if acc is None:
        return False
    a.gltf["accessors"][acc].pop("bufferView")
    a.gltf["accessors"][acc].pop("byteOffset", None)


def ibm_wrong_format(a):
    acc, _ = _ibm(a)
    if acc is None:
        return False
    a.gltf["accessors"][acc]["componentType"] = SHORT


# -- layout: where skeleton data sits in its buffer views, and what else uses them ----------------

def _own_view(a: Asset, acc: int) -> dict:
    """Store accessor `acc`'s values again in a buffer view of its own; returns that view."""
    a.replace(acc, a.values(acc))
    return a.gltf["bufferViews"][a.gltf["accessors"][acc]["bufferView"]]


def _shifted(a: Asset, acc: int, pad: int) -> None:
    """Store accessor `acc`'s bytes again, `pad` bytes into a fresh view (byteOffset `pad`)."""
    view = _own_view(a, acc)
    raw = bytes(a.blob[view["byteOffset"]:view["byteOffset"] + view["byteLength"]])
    a.gltf["accessors"][acc].update(bufferView=a.view(bytes(pad) + raw), byteOffset=pad)


def ibm_view_targeted(a):
    acc, _ = _ibm(a)
    if acc is None:
        return False
    a.gltf["bufferViews"][a.gltf["accessors"][acc]["bufferView"]]["target"] = 34962


def anim_view_targeted(a):
    if not a.gltf.get("animations"):
        return False
    sampler = a.gltf["animations"][0]["samplers"][0]
    for key in ("input", "output"):
        a.gltf["bufferViews"][a.gltf["accessors"][sampler[key]]["bufferView"]]["target"] = 34962


def joints_in_index_view(a):
    _, prim = _skinned(a)
    if prim is None:
        return False
    acc = a.gltf["accessors"][prim["attributes"]["JOINTS_0"]]
    a.gltf["bufferViews"][acc["bufferView"]]["target"] = 34963


def ibm_as_animation_values(a):
    acc, _ = _ibm(a)
    if acc is None or not a.gltf.get("animations"):
        return False
    a.gltf["animations"][0]["samplers"][0]["output"] = acc


def ibm_normalized(a):
    acc, _ = _ibm(a)
    if acc is None:
        return False
    a.gltf["accessors"][acc]["normalized"] = True


def ibm_offset_unaligned(a):
    acc, _ = _ibm(a)
    if acc is None:
        return False
    _shifted(a, acc, 2)


def ibm_view_unaligned(a):
    acc, _ = _ibm(a)
    if acc is None:
        return False
    _own_view(a, acc)["byteOffset"] += 2
    a.blob.extend(bytes(8))
    a.gltf["buffers"][0]["byteLength"] = len(a.blob)


def joints_offset_unaligned(a):
    _, prim = _skinned(a)
    if prim is None:
        return False
    acc = prim["attributes"]["JOINTS_0"]
    _shifted(a, acc, 2 if a.gltf["accessors"][acc]["componentType"] != 5121 else 1)


def influences_in_one_view(a):
    _, prim = _skinned(a)
    if prim is None:
        return False
    joints, weights = prim["attributes"]["JOINTS_0"], prim["attributes"]["WEIGHTS_0"]
    raw = a.values(joints).tobytes()
    raw += bytes(-len(raw) % 4)
    view = a.view(raw + a.values(weights).tobytes())
    a.gltf["accessors"][joints].update(bufferView=view, byteOffset=0)
    a.gltf["accessors"][weights].update(bufferView=view, byteOffset=len(raw))


def weights_stride_too_small(a):
    _, prim = _skinned(a)
    if prim is None:
        return False
    _own_view(a, prim["attributes"]["WEIGHTS_0"])["byteStride"] = 4


def anim_values_too_long(a):
    if not a.gltf.get("animations"):
        return False
    acc = a.gltf["accessors"][a.gltf["animations"][0]["samplers"][0]["output"]]
    a.gltf["bufferViews"][acc["bufferView"]]["byteLength"] -= 4


def ibm_view_past_buffer(a):
    acc, _ = _ibm(a)
    if acc is None:
        return False
    _own_view(a, acc)["byteLength"] += 64


def _sampler(a: Asset, path: str | None = None, keys: int = 1):
    """(animation, channel, sampler dict) of the first channel on a node (of `path`) whose
    sampler has at least `keys` key times."""
    for anim in a.gltf.get("animations", []):
        for channel in anim["channels"]:
            target = channel["target"]
            sampler = anim["samplers"][channel["sampler"]]
            if "node" in target and (path is None or target["path"] == path) and \
                    a.gltf["accessors"][sampler["input"]]["count"] >= keys:
                return anim, channel, sampler
    return None, None, None


def anim_output_strided(a):
    _, _, sampler = _sampler(a)
    if sampler is None:
        return False
    out = sampler["output"]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[a.gltf["accessors"][out]["type"]]
    a.replace(out, a.values(out), stride=4 * width + 4)


def anim_input_strided(a):
    _, _, sampler = _sampler(a)
    if sampler is None:
        return False
    a.replace(sampler["input"], a.values(sampler["input"]), stride=8)


def times_not_increasing(a):
    _, _, sampler = _sampler(a, keys=4)
    if sampler is None:
        return False
    t = a.floats(sampler["input"])
    t[[1, 2]] = t[[2, 1]]
    a.replace(sampler["input"], t)


def times_negative(a):
    _, _, sampler = _sampler(a, keys=2)
    if sampler is None:
        return False
    t = a.floats(sampler["input"])
    t[0] = -0.5
    a.replace(sampler["input"], t)


def times_without_bounds(a):
    _, _, sampler = _sampler(a)
    if sampler is None:
        return False
    a.gltf["accessors"][sampler["input"]].pop("min", None)
    a.gltf["accessors"][sampler["input"]].pop("max", None)


def times_bounds_off(a):
    _, _, sampler = _sampler(a, keys=3)
    if sampler is None:
        return False
    times = a.floats(sampler["input"]).ravel()
    a.gltf["accessors"][sampler["input"]].update(min=[float(times[0]) - 1.0],
                                                 max=[float(times[-1]) / 2])


def rotation_bounds_off(a):
    _, _, sampler = _sampler(a, "rotation")
    if sampler is None:
        return False
    a.gltf["accessors"][sampler["output"]].update(min=[0, 0, 0, 0], max=[1, 1, 1, 1])


def ibm_bounds_off(a):
    ibm, matrices = _ibm(a)
    if ibm is None:
        return False
    a.gltf["accessors"][ibm].update(min=[float(v) + 0.5 for v in matrices.min(axis=0)])


def _values_not_finite(a, path: str, rows: list[int]):
    _, _, sampler = _sampler(a, path, keys=max(rows) + 1)
    if sampler is None or a.gltf["accessors"][sampler["output"]]["componentType"] != FLOAT:
        return False
    values = a.floats(sampler["output"]).copy()
    values[rows, 0] = [np.nan, np.inf][:len(rows)]
    a.replace(sampler["output"], values.astype(np.float32))


def translation_not_finite(a):
    return _values_not_finite(a, "translation", [1, 2])


def rotation_not_finite(a):
    return _values_not_finite(a, "rotation", [0])


def times_wrong_format(a):
    _, _, sampler = _sampler(a)
    if sampler is None:
        return False
    t = a.floats(sampler["input"])
    keys = np.clip(np.rint(t * 10), 0, 255).astype(np.int64)
    sampler["input"] = a.accessor(keys, UNSIGNED_BYTE, "SCALAR", min=[int(keys.min())],
                                  max=[int(keys.max())])


def output_count(a):
    _, _, sampler = _sampler(a)
    if sampler is None:
        return False
    v = a.values(sampler["output"])
    a.replace(sampler["output"], np.concatenate([v, v[-1:]]))


def output_format(a):
    _, channel, sampler = _sampler(a, "rotation")
    if sampler is None:
        return False
    count = a.gltf["accessors"][sampler["input"]]["count"]
    sampler["output"] = a.accessor(np.zeros((count, 3)), FLOAT, "VEC3")


def output_format_and_count(a):
    # a format glTF forbids does not spare the count its own check
    _, channel, sampler = _sampler(a, "rotation")
    if sampler is None:
        return False
    count = a.gltf["accessors"][sampler["input"]]["count"]
    sampler["output"] = a.accessor(np.zeros((count + 1, 3)), FLOAT, "VEC3")


def output_too_few(a):
    _, _, sampler = _sampler(a, keys=2)
    if sampler is None:
        return False
    a.replace(sampler["output"], a.values(sampler["output"])[:-1])


def cubic_one_key(a):
    anim, channel, sampler = _sampler(a, "translation")
    if sampler is None:
        return False
    inp = a.accessor([0.0], FLOAT, "SCALAR", min=[0.0], max=[0.0])
    out = a.accessor(np.zeros((3, 3)), FLOAT, "VEC3")
    anim["samplers"].append({"input": inp, "output": out, "interpolation": "CUBICSPLINE"})
    channel["sampler"] = len(anim["samplers"]) - 1


def rotation_not_unit(a):
    _, _, sampler = _sampler(a, "rotation", keys=3)
    if sampler is None or a.gltf["accessors"][sampler["output"]]["componentType"] != FLOAT:
        return False
    q = a.floats(sampler["output"])
    q[:3] *= 1.2
    a.replace(sampler["output"], q)


def duplicate_target(a):
    anim, channel, _ = _sampler(a)
    if anim is None:
        return False
    anim["channels"].append(dict(channel))


def target_matrix(a):
    _, channel, _ = _sampler(a, "rotation")
    if channel is None:
        return False
    node = a.gltf["nodes"][channel["target"]["node"]]
    t = node.pop("translation", [0.0, 0.0, 0.0])
    node.pop("rotation", None)
    node.pop("scale", None)
    node["matrix"] = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, t[0], t[1], t[2] + 0.01, 1]


def weights_without_morphs(a):
    anim, channel, sampler = _sampler(a)
    if anim is None:
        return False
    count = a.gltf["accessors"][sampler["input"]]["count"]
    anim["samplers"].append({"input": sampler["input"],
                             "output": a.accessor(np.zeros(count), FLOAT, "SCALAR")})
    anim["channels"].append({"sampler": len(anim["samplers"]) - 1,
                             "target": {"node": channel["target"]["node"], "path": "weights"}})


def channel_on_skinned_node(a):
    anim, _, sampler = _sampler(a)
    skinned = [i for i, n in enumerate(a.gltf["nodes"]) if "skin" in n and "mesh" in n]
    if anim is None or not skinned:
        return False
    count = a.gltf["accessors"][sampler["input"]]["count"]
    anim["samplers"].append({"input": sampler["input"],
                             "output": a.accessor(np.zeros((count, 3)), FLOAT, "VEC3")})
    anim["channels"].append({"sampler": len(anim["samplers"]) - 1,
                             "target": {"node": skinned[0], "path": "scale"}})


def skin_joint_missing(a):
    skin = a.gltf["skins"][0]
    skin["joints"][len(skin["joints"]) // 2] = len(a.gltf["nodes"]) + 2


def skin_skeleton_missing(a):
    a.gltf["skins"][0]["skeleton"] = len(a.gltf["nodes"])


def skin_ibm_missing(a):
    a.gltf["skins"][-1]["inverseBindMatrices"] = len(a.gltf["accessors"]) + 7


def node_skin_missing(a):
    s, _ = _skinned(a)
    if s is None:
        return False
    node = next(n for n in a.gltf["nodes"] if n.get("skin") == s)
    node["skin"] = len(a.gltf["skins"]) + 3


def skin_without_mesh(a):
    a.gltf["nodes"].append({"name": "skinned but meshless", "skin": 0})


def target_missing(a):
    _, channel, _ = _sampler(a)
    if channel is None:
        return False
    channel["target"]["node"] = len(a.gltf["nodes"]) + 5


def skin_joint_negative(a):
    skin = a.gltf["skins"][0]
    skin["joints"][len(skin["joints"]) // 2] = -1


def skin_joints_none_a_node(a):
    # every joint: the validator then finds no common root either
    skin = a.gltf["skins"][-1]
    skin["joints"] = [-1 - k if k % 2 else k + 0.5 for k in range(len(skin["joints"]))]


def skin_skeleton_fractional(a):
    a.gltf["skins"][0]["skeleton"] = 0.5


def skin_ibm_negative(a):
    a.gltf["skins"][-1]["inverseBindMatrices"] = -3


def node_skin_negative(a):
    s, _ = _skinned(a)
    if s is None:
        return False
    next(n for n in a.gltf["nodes"] if n.get("skin") == s)["skin"] = -1


def node_skin_string(a):
    s, _ = _skinned(a)
    if s is None:
        return False
    next(n for n in a.gltf["nodes"] if n.get("skin") == s)["skin"] = str(s)


def target_negative(a):
    _, channel, _ = _sampler(a)
    if channel is None:
        return False
    channel["target"]["node"] = -4


def target_fractional(a):
    _, channel, _ = _sampler(a)
    if channel is None:
        return False
    channel["target"]["node"] = 1.25


# -- broken structure: skins without joints, channels and samplers missing a part or naming
# nothing, values glTF does not define, influence sets numbered with a gap ------------------------

def skin_joints_empty(a):
    a.gltf["skins"][0]["joints"] = []


def skin_without_joints(a):
    del a.gltf["skins"][0]["joints"]


def _first_animation(a: Asset):
    anim, _, _ = _sampler(a)
    return anim


def channels_empty(a):
    anim = _first_animation(a)
    if anim is None:
        return False
    anim["channels"] = []


def samplers_empty(a):
    anim = _first_animation(a)
    if anim is None:
        return False
    anim["samplers"] = []


def _channel_edit(a, change):
    anim, channel, sampler = _sampler(a)
    if anim is None:
        return False
    change(anim, channel, sampler)


def channel_without_sampler(a):
    return _channel_edit(a, lambda anim, channel, sampler: channel.pop("sampler"))


def channel_without_target(a):
    return _channel_edit(a, lambda anim, channel, sampler: channel.pop("target"))


def target_without_path(a):
    return _channel_edit(a, lambda anim, channel, sampler: channel["target"].pop("path"))


def channel_sampler_missing(a):
    return _channel_edit(a, lambda anim, channel, sampler: channel.update(
        sampler=len(anim["samplers"]) + 3))


def channel_sampler_negative(a):
    return _channel_edit(a, lambda anim, channel, sampler: channel.update(sampler=-1))


def channel_sampler_fractional(a):
    return _channel_edit(a, lambda anim, channel, sampler: channel.update(sampler=0.5))


def sampler_input_missing(a):
    return _channel_edit(a, lambda anim, channel, sampler: sampler.update(
        input=len(a.gltf["accessors"]) + 9))


def sampler_output_missing(a):
    return _channel_edit(a, lambda anim, channel, sampler: sampler.update(
        output=len(a.gltf["accessors"]) + 9))


def sampler_input_negative(a):
    return _channel_edit(a, lambda anim, channel, sampler: sampler.update(input=-2))


def sampler_input_string(a):
    return _channel_edit(a, lambda anim, channel, sampler: sampler.update(
        input=str(sampler["input"])))


def sampler_output_negative(a):
    return _channel_edit(a, lambda anim, channel, sampler: sampler.update(output=-1))


def sampler_output_fractional(a):
    return _channel_edit(a, lambda anim, channel, sampler: sampler.update(output=1.5))


def sampler_without_input(a):
    return _channel_edit(a, lambda anim, channel, sampler: sampler.pop("input"))


def sampler_without_output(a):
    return _channel_edit(a, lambda anim, channel, sampler: sampler.pop("output"))


def interpolation_unknown(a):
    return _channel_edit(a, lambda anim, channel, sampler: sampler.update(interpolation="CUBIC"))


def path_unknown(a):
    # on RobotExpressive a weights channel, whose count is then no longer checked either
    return _channel_edit(a, lambda anim, channel, sampler: channel["target"].update(
        path="position"))


def influence_sets_gap(a):
    # the last JOINTS_n/WEIGHTS_n set moves one number up: the validator then ignores them all,
    # and a node whose mesh has no other influences is a skinned node without joints
    _, prim = _skinned(a)
    if prim is None:
        return False
    attrs = prim["attributes"]
    last = max(int(k.split("_")[1]) for k in attrs if k.startswith("JOINTS_"))
    for kind in ("JOINTS", "WEIGHTS"):
        attrs[f"{kind}_{last + 1}"] = attrs.pop(f"{kind}_{last}")


# mutation -> the Khronos code it must make the validator report on at least one sample
MUTATIONS = {
    weights_unnormalized: "ACCESSOR_WEIGHTS_NON_NORMALIZED",
    weights_negative: "ACCESSOR_WEIGHTS_NEGATIVE",
    joints_out_of_range: "ACCESSOR_JOINTS_INDEX_OOB",
    joints_zero_weight: "ACCESSOR_JOINTS_USED_ZERO_WEIGHT",
    joints_duplicate: "ACCESSOR_JOINTS_INDEX_DUPLICATE",
    joints_without_weights: "MESH_PRIMITIVE_JOINTS_WEIGHTS_MISMATCH",
    joints_normalized: "MESH_PRIMITIVE_ATTRIBUTES_ACCESSOR_INVALID_FORMAT",
    weights_count: "MESH_PRIMITIVE_UNEQUAL_ACCESSOR_COUNT",
    node_rotation_not_unit: "ROTATION_NON_UNIT",
    node_rotation_out_of_range: "VALUE_NOT_IN_RANGE",
    node_matrix_and_trs: "NODE_MATRIX_TRS",
    skin_joint_twice: "DUPLICATE_ELEMENTS",
    children_twice: "DUPLICATE_ELEMENTS",
    joint_not_in_scene: "NODE_SKIN_NO_SCENE",
    skinned_mesh_without_skin: "NODE_SKINNED_MESH_WITHOUT_SKIN",
    skin_on_mesh_without_joints: "NODE_SKIN_WITH_NON_SKINNED_MESH",
    no_common_root: "SKIN_NO_COMMON_ROOT",
    two_parents: "NODE_PARENT_OVERRIDE",
    node_loop: "NODE_LOOP",
    skeleton_not_root: "SKIN_SKELETON_INVALID",
    ibm_too_few: "INVALID_IBM_ACCESSOR_COUNT",
    ibm_too_many: None,  # glTF allows more matrices than joints
    ibm_strided: "SKIN_IBM_ACCESSOR_WITH_BYTESTRIDE",
    ibm_not_affine: "ACCESSOR_INVALID_IBM",
    ibm_zero: "ACCESSOR_INVALID_IBM",
    ibm_without_data: None,  # zeros by definition: valid, as in the validator's own test files
    ibm_wrong_format: "SKIN_IBM_INVALID_FORMAT",
    ibm_view_targeted: "BUFFER_VIEW_TARGET_OVERRIDE",
    anim_view_targeted: "BUFFER_VIEW_TARGET_OVERRIDE",
    joints_in_index_view: "BUFFER_VIEW_TARGET_OVERRIDE",
    ibm_as_animation_values: "ACCESSOR_USAGE_OVERRIDE",
    ibm_normalized: "ACCESSOR_NORMALIZED_INVALID",
    ibm_offset_unaligned: "ACCESSOR_OFFSET_ALIGNMENT",
    ibm_view_unaligned: "ACCESSOR_TOTAL_OFFSET_ALIGNMENT",
    joints_offset_unaligned: "MESH_PRIMITIVE_ACCESSOR_UNALIGNED",
    influences_in_one_view: "MESH_PRIMITIVE_ACCESSOR_WITHOUT_BYTESTRIDE",
    weights_stride_too_small: "ACCESSOR_SMALL_BYTESTRIDE",
    anim_values_too_long: "ACCESSOR_TOO_LONG",
    ibm_view_past_buffer: "BUFFER_VIEW_TOO_LONG",
    anim_output_strided: "ANIMATION_SAMPLER_ACCESSOR_WITH_BYTESTRIDE",
    anim_input_strided: "ANIMATION_SAMPLER_ACCESSOR_WITH_BYTESTRIDE",
    times_not_increasing: "ACCESSOR_ANIMATION_INPUT_NON_INCREASING",
    times_negative: "ACCESSOR_ANIMATION_INPUT_NEGATIVE",
    times_without_bounds: "ANIMATION_SAMPLER_INPUT_ACCESSOR_WITHOUT_BOUNDS",
    times_wrong_format: "ANIMATION_SAMPLER_INPUT_ACCESSOR_INVALID_FORMAT",
    times_bounds_off: "ACCESSOR_ELEMENT_OUT_OF_MAX_BOUND",
    rotation_bounds_off: "ACCESSOR_MIN_MISMATCH",
    ibm_bounds_off: "ACCESSOR_ELEMENT_OUT_OF_MIN_BOUND",
    output_count: "ANIMATION_SAMPLER_OUTPUT_ACCESSOR_INVALID_COUNT",
    output_too_few: "ANIMATION_SAMPLER_OUTPUT_ACCESSOR_INVALID_COUNT",
    output_format: "ANIMATION_SAMPLER_OUTPUT_ACCESSOR_INVALID_FORMAT",
    output_format_and_count: "ANIMATION_SAMPLER_OUTPUT_ACCESSOR_INVALID_COUNT",
    cubic_one_key: "ANIMATION_SAMPLER_INPUT_ACCESSOR_TOO_FEW_ELEMENTS",
    rotation_not_unit: "ACCESSOR_ANIMATION_SAMPLER_OUTPUT_NON_NORMALIZED_QUATERNION",
    translation_not_finite: "ACCESSOR_INVALID_FLOAT",
    rotation_not_finite: "ACCESSOR_INVALID_FLOAT",
    duplicate_target: "ANIMATION_DUPLICATE_TARGETS",
    target_matrix: "ANIMATION_CHANNEL_TARGET_NODE_MATRIX",
    weights_without_morphs: "ANIMATION_CHANNEL_TARGET_NODE_WEIGHTS_NO_MORPHS",
    channel_on_skinned_node: "ANIMATION_CHANNEL_TARGET_NODE_SKIN",
    target_missing: "UNRESOLVED_REFERENCE",
    skin_joint_missing: "UNRESOLVED_REFERENCE",
    skin_skeleton_missing: "UNRESOLVED_REFERENCE",
    skin_ibm_missing: "UNRESOLVED_REFERENCE",
    node_skin_missing: "UNRESOLVED_REFERENCE",
    skin_without_mesh: "UNSATISFIED_DEPENDENCY",
    skin_joint_negative: "INVALID_INDEX",
    skin_joints_none_a_node: "INVALID_INDEX",
    skin_skeleton_fractional: "TYPE_MISMATCH",
    skin_ibm_negative: "INVALID_INDEX",
    node_skin_negative: "INVALID_INDEX",
    node_skin_string: "TYPE_MISMATCH",
    target_negative: "INVALID_INDEX",
    target_fractional: "TYPE_MISMATCH",
    # broken structure
    skin_joints_empty: "EMPTY_ENTITY",
    skin_without_joints: "UNDEFINED_PROPERTY",
    channels_empty: "EMPTY_ENTITY",
    samplers_empty: "EMPTY_ENTITY",
    channel_without_sampler: "UNDEFINED_PROPERTY",
    channel_without_target: "UNDEFINED_PROPERTY",
    target_without_path: "UNDEFINED_PROPERTY",
    channel_sampler_missing: "UNRESOLVED_REFERENCE",
    channel_sampler_negative: "INVALID_INDEX",
    channel_sampler_fractional: "TYPE_MISMATCH",
    sampler_input_missing: "UNRESOLVED_REFERENCE",
    sampler_output_missing: "UNRESOLVED_REFERENCE",
    sampler_input_negative: "INVALID_INDEX",
    sampler_input_string: "TYPE_MISMATCH",
    sampler_output_negative: "INVALID_INDEX",
    sampler_output_fractional: "TYPE_MISMATCH",
    sampler_without_input: "UNDEFINED_PROPERTY",
    sampler_without_output: "UNDEFINED_PROPERTY",
    interpolation_unknown: "VALUE_NOT_IN_LIST",
    path_unknown: "VALUE_NOT_IN_LIST",
    influence_sets_gap: "MESH_PRIMITIVE_INDEXED_SEMANTIC_CONTINUITY",
}


# -- the corpus, both validators run once ----------------------------------------------------------

def _bases(folder: Path) -> list[tuple[Path, Asset]]:
    """(folder to write variants into, asset) per sample, plus the hostile corpus's rig."""
    out = []
    for path in [*SAMPLE_FILES, SAMPLES / "humanoid" / "humanoid.glb"]:
        home = folder / path.parent.name
        if not home.exists():  # a copy of the sample's folder, so image URIs resolve
            shutil.copytree(path.parent, home, ignore=shutil.ignore_patterns("out", "*.yaml"))
        out.append((home, Asset(path)))
    rig = folder / "rig" / "rig.glb"
    rig.parent.mkdir()
    rig.write_bytes(hc.glb(*hc.rig()))
    out.append((rig.parent, Asset(rig)))
    return out


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("parity")
    files: dict[Path, str | None] = {}  # variant -> mutation name (None: as exported)
    for home, asset in _bases(folder):
        files[asset.write(home / f"{asset.name}.asis.glb")] = None
        for mutation in MUTATIONS:
            variant = asset.copy()
            if mutation(variant) is False:
                continue
            files[variant.write(home / f"{asset.name}.{mutation.__name__}.glb")] = mutation.__name__
    paths = sorted(files)
    khronos = {Path(r["file"]): r for r in validate_files(paths)}
    result = subprocess.run([sys.executable, "-m", "skellod_cli", "validate", "--strict",
                             "--json", *map(str, paths)], capture_output=True, text=True,
                            cwd=ROOT, timeout=600)
    ours = json.loads(result.stdout)
    assert "Traceback" not in result.stderr, result.stderr
    plain = V.run(paths)  # the severities as they are, before --strict
    return {"files": files, "khronos": khronos, "strict": ours, "plain": plain}


def _theirs(report: dict) -> Counter:
    counts: Counter = Counter()
    for m in report.get("messages", []):
        code = m["code"]
        if code not in SKELETON_CODES:
            continue
        pattern = ON_SKELETON.get(code)
        if pattern is not None and not pattern.match(m.get("pointer") or ""):
            continue
        if code in ON_SKELETON_MESSAGE and not ON_SKELETON_MESSAGE[code].match(m["message"]):
            continue
        counts[code] += 1
    return counts


def _ours(findings, file: Path) -> Counter:
    counts: Counter = Counter()
    for f in findings:
        if Path(f["file"]) == file and f["khronos"]:
            counts[f["khronos"]] += f["count"]
    return counts


def _errors(report: dict) -> set[str]:
    return {m["code"] for m in report.get("messages", []) if m["severity"] == 0}


def _common_roots_missed(gltf: dict) -> int:
    """Skins whose joints share no root that the validator's running intersection misses."""
    parent = {c: i for i, n in enumerate(gltf.get("nodes", [])) for c in n.get("children", [])}

    def chain(j: int) -> list[int]:
        out = [j]
        while out[-1] in parent and parent[out[-1]] not in out:
            out.append(parent[out[-1]])
        return out

    missed = 0
    for skin in gltf.get("skins", []):
        chains = [chain(j) for j in skin.get("joints", [])]
        running: set[int] = set()
        for c in chains:
            running = set(c) if not running else running & set(c)
        missed += bool(running) and not set.intersection(*map(set, chains))
    return missed


def test_every_mutation_hits_its_code(corpus):
    hit: dict[str, int] = Counter()
    asis = {p.parent: corpus["khronos"][p] for p, m in corpus["files"].items() if m is None}
    codes = {m.__name__: code for m, code in MUTATIONS.items()}
    for path, mutation in corpus["files"].items():
        if mutation is not None:
            report = corpus["khronos"][path]
            code = codes[mutation]
            # a mutation meant to stay valid adds no error to the sample's own
            hit[mutation] += code in {m["code"] for m in report.get("messages", [])} if code \
                else _errors(report) <= _errors(asis[path.parent])
    missed = [m for m in codes if not hit[m]]
    assert missed == [], {p.name: _theirs(corpus["khronos"][p]) for p, m in corpus["files"].items()
                          if m in missed}
    # every Khronos code skellod names appears on some file (mesh data has its own tests)
    seen = set().union(*(_theirs(r) for r in corpus["khronos"].values()))
    assert SKELETON_CODES - seen == {"ACCESSOR_INDEX_OOB"}


def test_same_codes_and_counts_as_khronos(corpus):
    mismatches = []
    for path in corpus["files"]:
        theirs = _theirs(corpus["khronos"][path])
        ours = _ours(corpus["strict"]["findings"], path)
        if theirs["NODE_LOOP"]:
            # The validator finds common roots walking up through the loop, and starts over
            # whenever the joints seen so far share none; skellod cuts the loop first.
            for code in LOOP_DEPENDENT:
                theirs.pop(code, None)
                ours.pop(code, None)
        # The validator resets its running set of common roots whenever it empties, so it misses
        # a skin without a common root when a later joint starts a new set.
        missed = _common_roots_missed(Asset(path).gltf)
        if missed and ours["SKIN_NO_COMMON_ROOT"] - theirs["SKIN_NO_COMMON_ROOT"] == missed:
            ours["SKIN_NO_COMMON_ROOT"] -= missed
        if theirs != ours:
            mismatches.append(f"{path.parent.name}/{path.name}: Khronos {dict(theirs)}, "
                              f"skellod {dict(ours)}")
    assert not mismatches, "\n".join(mismatches)


def test_severities_follow_khronos(corpus):
    weaker = set()
    for path in corpus["files"]:
        severity = {}
        for m in corpus["khronos"][path].get("messages", []):
            severity[m["code"]] = SEVERITY[m["severity"]]
        for f in corpus["plain"].findings:
            if Path(f.file) == path and f.khronos in severity:
                if RANK[f.severity] > RANK[severity[f.khronos]] and f.khronos not in INFO_BY_DESIGN:
                    weaker.add((f.code, f.severity, f.khronos, severity[f.khronos]))
    assert weaker == set()


def test_strict_fails_exactly_where_khronos_finds_skeleton_errors(corpus):
    failed = {Path(f["file"]) for f in corpus["strict"]["findings"] if f["severity"] == V.ERROR}
    for path in corpus["files"]:
        errors = any(m["severity"] == 0 and m["code"] in _theirs(corpus["khronos"][path])
                     for m in corpus["khronos"][path].get("messages", []))
        if errors:
            assert path in failed, path.name
    assert corpus["strict"]["summary"]["exit_code"] in (1, 2)


def test_valid_inverse_bind_matrices_without_data_pass(corpus):
    # the validator's own valid skin has zero matrices (an accessor without data): not an error
    for path, mutation in corpus["files"].items():
        if mutation == "ibm_without_data":
            codes = {f.code: f.severity for f in corpus["plain"].findings if Path(f.file) == path}
            assert codes.get("ibm-not-invertible") in (None, V.WARNING), path.name


def test_build_copes_with_zero_inverse_bind_matrices(corpus, tmp_path):
    # zero matrices collapse every vertex onto its joints' origin, but they are valid glTF:
    # build writes them (with the last row glTF requires) and its outputs stay valid
    from skellod_cli import pipeline

    paths = [p for p, m in corpus["files"].items() if m in ("ibm_zero", "ibm_without_data")
             and p.parent.name in ("Khronos_RiggedSimple_glb", "rig")]
    assert len(paths) == 4
    outputs = []
    for path in paths:
        result = pipeline.build(path, pipeline.BuildOptions(out_dir=tmp_path / path.stem))
        outputs += [f for f in result.files if f.suffix == ".glb"]
    for report in validate_files(outputs):
        assert report["errors"] == 0, report["file"]
