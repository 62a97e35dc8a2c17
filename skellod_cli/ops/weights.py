"""Per-joint skin weight totals and influence counts over every skinned primitive."""

from __future__ import annotations

import numpy as np

from skellod_cli.gltf_io import Document
from skellod_cli.skeleton import Skeleton


def influence_sets(attrs: dict) -> int:
    """Number of consecutive JOINTS_n/WEIGHTS_n pairs among a primitive's attributes."""
    n = 0
    while f"JOINTS_{n}" in attrs and f"WEIGHTS_{n}" in attrs:
        n += 1
    return n


def skinned_primitives(gltf: dict):
    """(mesh, primitive index, skin, number of influence sets) of each skinned primitive, once per
    distinct (mesh, skin) pair."""
    seen = set()
    for node in gltf.get("nodes", []):
        if "mesh" not in node or "skin" not in node or (node["mesh"], node["skin"]) in seen:
            continue
        seen.add((node["mesh"], node["skin"]))
        for p, prim in enumerate(gltf["meshes"][node["mesh"]]["primitives"]):
            sets = influence_sets(prim.get("attributes", {}))
            if sets:
                yield node["mesh"], p, node["skin"], sets


def influences(doc: Document, mesh: int, prim: int, sets: int) -> tuple[np.ndarray, np.ndarray]:
    """joints (v, 4*sets) int64 and weights (v, 4*sets) float64 of one primitive, as stored."""
    attrs = doc.json["meshes"][mesh]["primitives"][prim]["attributes"]
    joints = np.concatenate([doc.accessor(attrs[f"JOINTS_{i}"]) for i in range(sets)], axis=1)
    weights = np.concatenate([doc.floats(attrs[f"WEIGHTS_{i}"]) for i in range(sets)], axis=1)
    return joints.astype(np.int64), weights


def joint_totals(doc: Document, skeleton: Skeleton) -> np.ndarray:
    """(J,) float64 sum over all skinned vertices of the weight each joint carries."""
    total = np.zeros(len(skeleton))
    for mesh, prim, skin, sets in skinned_primitives(doc.json):
        joints, weights = influences(doc, mesh, prim, sets)
        skin_joints = skeleton.skins[skin]
        ok = (joints < len(skin_joints)) & (weights > 0)
        total += np.bincount(skin_joints[joints[ok]], weights[ok], minlength=len(skeleton))
    return total


def subtree_totals(per_joint: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(J,) per-joint values summed over each joint's subtree; `parents` parents-first."""
    out = per_joint.astype(np.float64).copy()
    for i in range(len(parents) - 1, 0, -1):
        if parents[i] >= 0:
            out[parents[i]] += out[i]
    return out


def influence_histogram(doc: Document) -> dict[int, int]:
    """Number of vertices by count of non-zero influences, over every skinned primitive."""
    counts: dict[int, int] = {}
    for mesh, prim, _, sets in skinned_primitives(doc.json):
        _, weights = influences(doc, mesh, prim, sets)
        per_vertex = np.count_nonzero(weights > 0, axis=1)
        for n, c in zip(*np.unique(per_vertex, return_counts=True)):
            counts[int(n)] = counts.get(int(n), 0) + int(c)
    return dict(sorted(counts.items()))
