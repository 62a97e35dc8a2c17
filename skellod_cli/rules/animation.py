"""Animation rules: key times, rotation keys, and how sampler data is laid out."""

from __future__ import annotations

import numpy as np

from skellod_cli.components import BYTE, FLOAT, SHORT, UNSIGNED_BYTE, UNSIGNED_SHORT
from skellod_cli.gltf_io.structure import INTERPOLATIONS, PATH_TYPES
from skellod_cli.rules import QUATERNION_TOLERANCE, Problem, pointer
from skellod_cli.rules.names import (
    LISTED,
    anim_text,
    is_index,
    is_int,
    not_index,
    not_index_code,
    past,
    show,
)

# With this extension used, "pointer" is a target path too (the extension names the property).
POINTER_EXTENSION = "KHR_animation_pointer"

# the component types glTF allows for each channel path's values (normalized if integer)
OUTPUT_COMPONENTS = {"translation": {FLOAT}, "scale": {FLOAT},
                     "rotation": {FLOAT, BYTE, UNSIGNED_BYTE, SHORT, UNSIGNED_SHORT},
                     "weights": {FLOAT, BYTE, UNSIGNED_BYTE, SHORT, UNSIGNED_SHORT}}


def output_format_ok(acc: dict, path: str) -> bool:
    """Whether a sampler output accessor has a format glTF allows for the channel's path."""
    ctype = acc.get("componentType")
    return (acc.get("type") == PATH_TYPES[path] and ctype in OUTPUT_COMPONENTS[path]
            and (ctype == FLOAT) != bool(acc.get("normalized", False)))


def linked(anim: dict) -> bool:
    """Whether the validator checks an animation's samplers and channels: it checks nothing
    more of one whose channels or samplers are missing or empty (a finding of its own)."""
    return all(isinstance(anim.get(k), list) and anim[k] for k in ("channels", "samplers"))


def checked(gltf: dict) -> list[tuple[int, dict]]:
    """(index, animation) of each animation the validator checks (see `linked`)."""
    return [(a, anim) for a, anim in enumerate(gltf.get("animations", [])) if linked(anim)]


def sampler_of(anim: dict, channel: dict) -> dict | None:
    """The sampler a channel names, None where it names none."""
    s = channel.get("sampler")
    return anim["samplers"][s] if is_index(s, len(anim["samplers"])) else None


def accessor_of(gltf: dict, sampler: dict | None, key: str) -> int | None:
    """A sampler's "input" or "output" accessor, None where it names none."""
    i = sampler.get(key) if sampler is not None else None
    return i if is_index(i, len(gltf.get("accessors", []))) else None


def structure_problems(gltf: dict) -> list[Problem]:
    """Per animation and code, as the validator reports them: channels or samplers missing or
    empty, a channel without sampler or target, a target without path, a sampler without input
    or output, references that are no index, references past their array (only where the
    animation is checked at all, see `linked`), interpolations and paths glTF does not define."""
    paths = set(PATH_TYPES) | ({"pointer"} if POINTER_EXTENSION in gltf.get("extensionsUsed", [])
                               else set())
    out = []
    for a, anim in enumerate(gltf.get("animations", [])):
        found: dict[str, list[tuple[str, str]]] = {}  # code -> (what, pointer) of each issue
        for code, what, at in _structure(anim, len(gltf.get("accessors", [])), paths):
            found.setdefault(code, []).append((what, pointer("animations", a, *at)))
        for code, items in found.items():
            shown = "; ".join(what for what, _ in items[:LISTED])
            more = f"; and {len(items) - LISTED} more" if len(items) > LISTED else ""
            out.append(Problem(code, f"{anim_text(gltf, a)}: {shown}{more}", items[0][1],
                               count=len(items)))
    return out


def _structure(anim: dict, accessors: int, paths: set[str]):
    """(code, what, pointer parts below the animation) of each issue `structure_problems`
    reports for one animation."""
    for key in ("channels", "samplers"):
        if key not in anim:
            yield "anim-property-undefined", f"it has no {key}", ()
        elif anim[key] == []:
            yield "anim-structure-empty", f"its {key} array is empty", (key,)
    samplers = anim.get("samplers", [])
    for s, sampler in enumerate(samplers):
        if not isinstance(sampler, dict):  # only an animation the validator skips gets here
            continue
        for key in ("input", "output"):
            yield from _reference(anim, sampler, key, accessors, f"sampler {s}", ("samplers", s))
        interpolation = sampler.get("interpolation", "LINEAR")
        if isinstance(interpolation, str) and interpolation not in INTERPOLATIONS:
            yield "anim-interpolation-unknown", (f"sampler {s} has interpolation "
                                                 f"{show(interpolation)}, which glTF does not "
                                                 "define (LINEAR, STEP, CUBICSPLINE); skellod "
                                                 "cannot play it"), \
                ("samplers", s, "interpolation")
    for c, channel in enumerate(anim.get("channels", [])):
        if not isinstance(channel, dict):
            continue
        yield from _reference(anim, channel, "sampler", len(samplers), f"channel {c}",
                              ("channels", c))
        if "target" not in channel:
            yield "anim-property-undefined", f"channel {c} has no target", ("channels", c)
        elif not isinstance(channel["target"], dict):
            continue
        elif "path" not in channel["target"]:
            yield "anim-property-undefined", f"channel {c} has a target without path", \
                ("channels", c, "target")
        elif isinstance(channel["target"]["path"], str) and channel["target"]["path"] not in paths:
            yield "anim-path-unknown", (f"channel {c} targets path "
                                        f"{show(channel['target']['path'])}, which glTF does not "
                                        "define; skellod does not play it"), \
                ("channels", c, "target", "path")


def _reference(anim: dict, holder: dict, key: str, count: int, owner: str, at: tuple):
    """The issue of `holder[key]`, if any: a channel's "sampler" (an index into the animation's
    `count` samplers) or a sampler's "input" or "output" (into the file's `count` accessors)."""
    value = holder.get(key)
    kind, scope = ("sampler", "the animation") if key == "sampler" else ("accessor", "the file")
    label = owner if key == "sampler" else f"{owner} {key}"
    if key not in holder:
        yield "anim-property-undefined", f"{owner} has no {key}", at
    elif past(value, count):
        if linked(anim):  # the validator resolves nothing in an animation it skips
            yield "anim-reference-missing", (f"{label} refers to {kind} {value}, but {scope} "
                                             f"has {count}"), (*at, key)
    elif not is_index(value, count):
        yield not_index_code("anim-reference", value), (f"{label} refers to {kind} "
                                                        f"{show(value)}, {not_index(value)}"), \
            (*at, key)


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
    for a, anim in checked(gltf):
        for s, sampler in enumerate(anim["samplers"]):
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
    for a, anim in checked(gltf):
        for s, sampler in enumerate(anim["samplers"]):
            i = sampler.get("input")
            if is_index(i, len(accessors)) and ("min" not in accessors[i] or "max" not in accessors[i]):
                out.append((a, s))
    return out


def anim_input(gltf: dict, a: int, s: int) -> int:
    return gltf["animations"][a]["samplers"][s]["input"]


def _strided(gltf: dict, accessor) -> bool:
    accessors, views = gltf.get("accessors", []), gltf.get("bufferViews", [])
    if not is_index(accessor, len(accessors)):
        return False
    view = accessors[accessor].get("bufferView")
    return is_index(view, len(views)) and views[view].get("byteStride") is not None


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
    call for (glTF requires exactly one per key, three for CUBICSPLINE). Like the validator,
    the sampler checks skip a channel whose sampler, input or output names nothing, and the
    count one a path glTF does not define."""
    nodes, accessors = gltf.get("nodes", []), gltf.get("accessors", [])
    out = []
    for a, anim in checked(gltf):
        channels, samplers = anim["channels"], anim["samplers"]
        # the validator pairs a channel with each later one of the same target, but only where
        # the earlier names a sampler (even one past the end): per target, how many such do
        named: dict[tuple[int, str], int] = {}
        pairs = 0
        duplicates, matrix, counts, no_morphs, skinned, formats = [], [], [], [], [], []
        for c, channel in enumerate(channels):
            target = channel.get("target")
            if target is None or "node" not in target or not is_index(target["node"], len(nodes)):
                continue
            key = (target["node"], target.get("path"))
            if named.get(key):
                duplicates.append(c)
                pairs += named[key]
            if _names_sampler(channel):
                named[key] = named.get(key, 0) + 1
            node = nodes[target["node"]]
            if target.get("path") in ("translation", "rotation", "scale"):
                if "matrix" in node:
                    matrix.append(c)
                if "skin" in node and "mesh" in node:
                    skinned.append(c)
            elif weights_without_morphs(gltf, channel):
                no_morphs.append(c)
            sampler = sampler_of(anim, channel)
            output = accessor_of(gltf, sampler, "output")
            if output is None or target.get("path") not in PATH_TYPES:
                continue
            if not output_format_ok(accessors[output], target["path"]):
                formats.append(c)  # its count is still checked, as by the validator
            keys = accessor_of(gltf, sampler, "input")
            if keys is None:
                continue
            expected = accessors[keys]["count"]
            expected *= 3 if sampler.get("interpolation") == "CUBICSPLINE" else 1
            if target.get("path") == "weights":
                expected *= _morph_targets(gltf, node)
            if expected and accessors[output]["count"] != expected:  # more or fewer
                counts.append(c)
        name = anim_text(gltf, a)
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
               "CUBICSPLINE" and accessor_of(gltf, sampler, "input") is not None
               and accessors[sampler["input"]]["count"] < 2]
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
    return target.get("path") == "weights" and is_index(target.get("node"), len(nodes)) and \
        not _morph_targets(gltf, nodes[target["node"]])


def _morph_targets(gltf: dict, node: dict) -> int:
    mesh = node.get("mesh")
    prims = gltf["meshes"][mesh]["primitives"] if mesh is not None else []
    return len(prims[0].get("targets", [])) if prims else 0


def times_not_float(gltf: dict) -> list[tuple[int, int]]:
    """(animation, sampler) whose key times accessor is not float SCALAR, as glTF requires."""
    accessors = gltf.get("accessors", [])
    out = []
    for a, anim in checked(gltf):
        for s, sampler in enumerate(anim["samplers"]):
            i = sampler.get("input")
            if is_index(i, len(accessors)) and (
                    accessors[i].get("type") != "SCALAR" or accessors[i].get("componentType") != FLOAT
                    or accessors[i].get("normalized", False)):
                out.append((a, s))
    return out


def _names_sampler(channel: dict) -> bool:
    """Whether a channel's sampler is an index at all, if maybe past the samplers."""
    s = channel.get("sampler")
    return is_int(s) and s >= 0
