"""Animation rules: key times, rotation keys, and how sampler data is laid out."""

from __future__ import annotations

import numpy as np

from skellod_cli.components import BYTE, FLOAT, SHORT, UNSIGNED_BYTE, UNSIGNED_SHORT
from skellod_cli.gltf_io.structure import PATH_TYPES
from skellod_cli.rules import QUATERNION_TOLERANCE, Problem, pointer
from skellod_cli.rules.names import anim_text

# the component types glTF allows for each channel path's values (normalized if integer)
OUTPUT_COMPONENTS = {"translation": {FLOAT}, "scale": {FLOAT},
                     "rotation": {FLOAT, BYTE, UNSIGNED_BYTE, SHORT, UNSIGNED_SHORT},
                     "weights": {FLOAT, BYTE, UNSIGNED_BYTE, SHORT, UNSIGNED_SHORT}}


def output_format_ok(acc: dict, path: str) -> bool:
    """Whether a sampler output accessor has a format glTF allows for the channel's path."""
    ctype = acc.get("componentType")
    return (acc.get("type") == PATH_TYPES[path] and ctype in OUTPUT_COMPONENTS[path]
            and (ctype == FLOAT) != bool(acc.get("normalized", False)))


def bad_times(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(non_increasing, negative), each (n,) bool, for key times t (n,) float, as the validator
    reads them: a negative key is reported and skipped; any other key must be above the last
    non-negative key before it. Non-finite keys count as not increasing."""
    t = np.asarray(t, np.float64)
    n = len(t)
    negative = t < 0
    index = np.where(negative, -1, np.arange(n))
    last = np.maximum.accumulate(np.concatenate([[-1], index[:-1]])) if n else index
    previous = np.where(last >= 0, t[np.maximum(last, 0)], 0.0)
    not_increasing = (~negative & (np.arange(n) > 0) & ~(t > previous)) | ~np.isfinite(t)
    return not_increasing, negative


def rotation_not_unit(q: np.ndarray, cubic: bool) -> np.ndarray | None:
    """(keys,) bool: rotation keys whose length is off 1 by more than QUATERNION_TOLERANCE.

    q (n, 4) float (normalized integers mapped to [-1, 1]); for CUBICSPLINE only the values are
    checked, not the tangents. None when the data has no quaternion shape. Non-finite keys
    are left to the non-finite values rule.
    """
    q = np.asarray(q, np.float64)
    if q.ndim != 2 or q.shape[1] != 4:
        return None
    if cubic:
        if len(q) % 3:
            return None
        q = q.reshape(-1, 3, 4)[:, 1]
    length = np.sqrt((q * q).sum(axis=1))
    # NaN or infinite keys are not judged here: they are non-finite values, as the validator says
    return np.isfinite(length) & (np.abs(length - 1.0) > QUATERNION_TOLERANCE)


def strided_sampler_data(gltf: dict) -> list[tuple[int, int, str]]:
    """(animation, sampler, "input" or "output") of every sampler accessor whose buffer view has
    a byteStride, which glTF forbids for animation data."""
    out = []
    for a, anim in enumerate(gltf.get("animations", [])):
        for s, sampler in enumerate(anim.get("samplers", [])):
            for key in ("input", "output"):
                if _strided(gltf, sampler.get(key)):
                    out.append((a, s, key))
    return out


def strided_ibm(gltf: dict) -> list[int]:
    """Skins whose inverse bind matrices sit in a buffer view with a byteStride (forbidden)."""
    return [s for s, skin in enumerate(gltf.get("skins", []))
            if _strided(gltf, skin.get("inverseBindMatrices"))]


def inputs_without_bounds(gltf: dict) -> list[tuple[int, int]]:
    """(animation, sampler) whose key times accessor lacks min or max (glTF requires both)."""
    accessors = gltf.get("accessors", [])
    out = []
    for a, anim in enumerate(gltf.get("animations", [])):
        for s, sampler in enumerate(anim.get("samplers", [])):
            i = sampler.get("input")
            if _index(i, len(accessors)) and ("min" not in accessors[i] or "max" not in accessors[i]):
                out.append((a, s))
    return out


def anim_input(gltf: dict, a: int, s: int) -> int:
    return gltf["animations"][a]["samplers"][s]["input"]


def _strided(gltf: dict, accessor) -> bool:
    accessors, views = gltf.get("accessors", []), gltf.get("bufferViews", [])
    if not _index(accessor, len(accessors)):
        return False
    view = accessors[accessor].get("bufferView")
    return _index(view, len(views)) and views[view].get("byteStride") is not None


def _index(value, count: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value < count


def layout_problems(gltf: dict) -> list[Problem]:
    """Per animation: sampler data with a byteStride, and key times without min and max."""
    out = []
    strided: dict[int, list[tuple[int, str]]] = {}
    for a, s, key in strided_sampler_data(gltf):
        strided.setdefault(a, []).append((s, key))
    for a, items in strided.items():
        first = items[0]
        out.append(Problem("anim-data-strided", f"{anim_text(gltf, a)}: {len(items)} sampler "
                           "accessor(s) sit in buffer views with a byteStride, which glTF forbids "
                           f"for animation data (first: sampler {first[0]} {first[1]})",
                           pointer("animations", a, "samplers", first[0], first[1]),
                           count=len(items)))
    for a, s in times_not_float(gltf):
        acc = gltf["accessors"][anim_input(gltf, a, s)]
        out.append(Problem("anim-times-format", f"{anim_text(gltf, a)} sampler {s}: its key times "
                           f"are {acc.get('type')} of component type {acc.get('componentType')}"
                           f"{' (normalized)' if acc.get('normalized') else ''}, not float "
                           "SCALAR as glTF requires", pointer("animations", a, "samplers", s,
                                                              "input")))
    unbounded: dict[int, list[int]] = {}
    for a, s in inputs_without_bounds(gltf):
        unbounded.setdefault(a, []).append(s)
    for a, samplers in unbounded.items():
        out.append(Problem("anim-times-no-bounds", f"{anim_text(gltf, a)}: the key times of "
                           f"{len(samplers)} sampler(s) have no min and max (first: sampler "
                           f"{samplers[0]})", pointer("animations", a, "samplers", samplers[0],
                                                      "input"), count=len(samplers)))
    return out


def channel_problems(gltf: dict) -> list[Problem]:
    """Per animation: channels that target the same node and path as an earlier channel, TRS
    channels on a node that has a matrix, and samplers with more values than their key times
    call for (glTF requires exactly one per key, three for CUBICSPLINE)."""
    nodes, accessors = gltf.get("nodes", []), gltf.get("accessors", [])
    out = []
    for a, anim in enumerate(gltf.get("animations", [])):
        channels, samplers = anim.get("channels", []), anim.get("samplers", [])
        seen: dict[tuple[int, str], int] = {}
        duplicates, matrix, counts, no_morphs, skinned, formats = [], [], [], [], [], []
        for c, channel in enumerate(channels):
            target = channel["target"]
            if "node" not in target or not _index(target["node"], len(nodes)):
                continue
            key = (target["node"], target.get("path"))
            if key in seen:
                duplicates.append(c)
            seen.setdefault(key, c)
            node = nodes[target["node"]]
            if target.get("path") in ("translation", "rotation", "scale"):
                if "matrix" in node:
                    matrix.append(c)
                if "skin" in node and "mesh" in node:
                    skinned.append(c)
            elif weights_without_morphs(gltf, channel):
                no_morphs.append(c)
            sampler = samplers[channel["sampler"]]
            if target.get("path") in PATH_TYPES and not output_format_ok(
                    accessors[sampler["output"]], target["path"]):
                formats.append(c)  # its count is still checked, as by the validator
            expected = accessors[sampler["input"]]["count"]
            expected *= 3 if sampler.get("interpolation") == "CUBICSPLINE" else 1
            if target.get("path") == "weights":
                expected *= _morph_targets(gltf, node)
            if expected and accessors[sampler["output"]]["count"] != expected:  # more or fewer
                counts.append(c)
        name = anim_text(gltf, a)
        # the validator reports each later channel once per earlier one with the same target
        pairs = sum(sum(1 for d in channels[:c] if _same_target(d, channels[c]))
                    for c in duplicates)
        if duplicates:
            out.append(Problem("anim-duplicate-target", f"{name}: {len(duplicates)} channel(s) "
                               f"target the same node and path as an earlier channel (first: "
                               f"channel {duplicates[0]})",
                               pointer("animations", a, "channels", duplicates[0], "target"),
                               count=pairs))
        if matrix:
            out.append(Problem("anim-target-matrix", f"{name}: {len(matrix)} channel(s) animate "
                               "translation, rotation or scale of a node defined by a matrix "
                               f"(first: channel {matrix[0]})",
                               pointer("animations", a, "channels", matrix[0], "target"),
                               count=len(matrix)))
        few = [s for s, sampler in enumerate(samplers) if sampler.get("interpolation") ==
               "CUBICSPLINE" and accessors[sampler["input"]]["count"] < 2]
        if few:
            out.append(Problem("anim-cubic-one-key", f"{name}: {len(few)} CUBICSPLINE sampler(s) "
                               f"have fewer than 2 keys (first: sampler {few[0]})",
                               pointer("animations", a, "samplers", few[0], "input"),
                               count=len(few)))
        if no_morphs:
            out.append(Problem("anim-weights-no-morphs", f"{name}: {len(no_morphs)} channel(s) "
                               "animate the morph weights of a node whose mesh has no morph "
                               f"targets (first: channel {no_morphs[0]})",
                               pointer("animations", a, "channels", no_morphs[0], "target"),
                               count=len(no_morphs)))
        if skinned:
            out.append(Problem("anim-target-skinned-node", f"{name}: {len(skinned)} channel(s) "
                               "animate translation, rotation or scale of a skinned node, which "
                               "glTF ignores for a skinned mesh (animate its joints instead; "
                               f"first: channel {skinned[0]})",
                               pointer("animations", a, "channels", skinned[0], "target"),
                               count=len(skinned)))
        if formats:
            out.append(Problem("anim-output-format", f"{name}: {len(formats)} channel(s) use "
                               "samplers whose values have a format glTF does not allow for "
                               "their path (translation and scale: float VEC3; rotation: float "
                               "or normalized VEC4; weights: float or normalized SCALAR; first: "
                               f"channel {formats[0]})",
                               pointer("animations", a, "channels", formats[0], "sampler"),
                               count=len(formats)))
        if counts:
            out.append(Problem("anim-output-count", f"{name}: {len(counts)} channel(s) use "
                               "samplers with more values than their key times call for (first: "
                               f"channel {counts[0]})",
                               pointer("animations", a, "channels", counts[0], "sampler"),
                               count=len(counts)))
    return out


def weights_without_morphs(gltf: dict, channel: dict) -> bool:
    """Whether a channel animates the morph weights of a node whose mesh has no morph targets
    (or of a node without a mesh): glTF forbids it, and it moves nothing."""
    target = channel.get("target", {})
    nodes = gltf.get("nodes", [])
    return target.get("path") == "weights" and _index(target.get("node"), len(nodes)) and \
        not _morph_targets(gltf, nodes[target["node"]])


def _morph_targets(gltf: dict, node: dict) -> int:
    mesh = node.get("mesh")
    prims = gltf["meshes"][mesh]["primitives"] if mesh is not None else []
    return len(prims[0].get("targets", [])) if prims else 0


def times_not_float(gltf: dict) -> list[tuple[int, int]]:
    """(animation, sampler) whose key times accessor is not float SCALAR, as glTF requires."""
    accessors = gltf.get("accessors", [])
    out = []
    for a, anim in enumerate(gltf.get("animations", [])):
        for s, sampler in enumerate(anim.get("samplers", [])):
            i = sampler.get("input")
            if _index(i, len(accessors)) and (
                    accessors[i].get("type") != "SCALAR" or accessors[i].get("componentType") != FLOAT
                    or accessors[i].get("normalized", False)):
                out.append((a, s))
    return out


def _same_target(a: dict, b: dict) -> bool:
    ta, tb = a["target"], b["target"]
    return "node" in ta and ta.get("node") == tb.get("node") and ta.get("path") == tb.get("path")
