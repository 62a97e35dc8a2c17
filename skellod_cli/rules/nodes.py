"""Node transform rules: every node's rest transform is read (world matrices, the rest pose)."""

from __future__ import annotations

import numpy as np

from skellod_cli.rules import Problem, pointer
from skellod_cli.rules import animation as animation_rules
from skellod_cli.transform import column_major, decompose, normalize

TRS = ("translation", "rotation", "scale")


def _numbers(values, n: int) -> bool:
    return (isinstance(values, list) and len(values) == n
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values))


def rotation_out_of_range(gltf: dict) -> dict[int, list[int]]:
    """Node -> the components of its rotation outside [-1, 1], which no unit quaternion has."""
    out = {}
    for n, node in enumerate(gltf.get("nodes", [])):
        r = node.get("rotation")
        if _numbers(r, 4):
            bad = [i for i, v in enumerate(r) if not -1.0 <= v <= 1.0]
            if bad:
                out[n] = bad
    return out


def rotation_not_unit(gltf: dict) -> list[int]:
    """Nodes whose rotation (within [-1, 1]) is off unit length: the rule of rotation keys."""
    nodes = [n for n, node in enumerate(gltf.get("nodes", []))
             if _numbers(node.get("rotation"), 4) and all(-1.0 <= v <= 1.0
                                                          for v in node["rotation"])]
    if not nodes:
        return []
    q = np.array([gltf["nodes"][n]["rotation"] for n in nodes], np.float64)
    return [n for n, off in zip(nodes, animation_rules.rotation_not_unit(q, False)) if off]


def matrix_and_trs(gltf: dict) -> list[int]:
    """Nodes with a `matrix` and any of translation, rotation or scale (glTF allows one way)."""
    return [n for n, node in enumerate(gltf.get("nodes", []))
            if "matrix" in node and any(k in node for k in TRS)]


def animated_matrices(gltf: dict) -> list[int]:
    """Nodes given by a `matrix` whose translation, rotation or scale a channel animates (which
    glTF forbids: skellod plays those paths over the matrix's own TRS)."""
    nodes = gltf.get("nodes", [])
    out = set()
    for anim in gltf.get("animations", []):
        for channel in anim.get("channels", []):
            target = channel.get("target", {})
            n = target.get("node")
            if isinstance(n, int) and 0 <= n < len(nodes) and "matrix" in nodes[n] \
                    and target.get("path") in TRS:
                out.add(n)
    return sorted(out)


def problems(gltf: dict) -> list[Problem]:
    """The node transform problems, counted as the validator counts them."""
    out = []
    ranged = rotation_out_of_range(gltf)
    if ranged:
        first = next(iter(ranged))
        out.append(Problem("node-rotation-out-of-range",
                           f"{len(ranged)} node(s) have rotation components outside [-1, 1] "
                           f"(first: node {first})",
                           pointer("nodes", first, "rotation", ranged[first][0]),
                           count=sum(len(v) for v in ranged.values())))
    off = rotation_not_unit(gltf)
    if off:
        out.append(Problem("node-rotation-not-unit",
                           f"{len(off)} node(s) have a rotation that is not a unit quaternion "
                           f"(first: node {off[0]})", pointer("nodes", off[0], "rotation"),
                           count=len(off)))
    both = matrix_and_trs(gltf)
    if both:
        out.append(Problem("node-matrix-and-trs",
                           f"{len(both)} node(s) have both a matrix and translation, rotation "
                           f"or scale (first: node {both[0]})",
                           pointer("nodes", both[0], "matrix"), count=len(both)))
    return out


def repaired(gltf: dict) -> None:
    """Make every node's transform valid in place, as skellod plays it: an animated matrix
    written as its TRS, rotations normalized (skellod normalizes them when it poses), TRS left
    out beside a matrix (the matrix wins)."""
    nodes = gltf.get("nodes", [])
    for n in animated_matrices(gltf):
        node = nodes[n]
        t, r, s = (a[0] for a in decompose(column_major([node.pop("matrix")])))
        node.update(translation=[float(v) for v in t], rotation=[float(v) for v in r],
                    scale=[float(v) for v in s])
    for n in list(rotation_out_of_range(gltf)) + rotation_not_unit(gltf):
        nodes[n]["rotation"] = [float(v) for v in normalize(np.array(nodes[n]["rotation"], float))]
    for n in matrix_and_trs(gltf):
        for key in TRS:
            nodes[n].pop(key, None)
