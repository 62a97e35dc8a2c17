"""JOINTS_n/WEIGHTS_n of skinned primitives, read as one pair of (V, 4 * sets) arrays."""

from __future__ import annotations

import numpy as np

from skellod_cli.gltf_io.reader import Document
from skellod_cli.gltf_io.structure import set_gaps


def influence_sets(attrs: dict) -> int:
    """Number of consecutive JOINTS_n/WEIGHTS_n pairs among a primitive's attributes; 0 where
    the sets of either kind are numbered with a gap, which glTF then ignores."""
    if set_gaps(attrs):
        return 0
    n = 0
    while f"JOINTS_{n}" in attrs and f"WEIGHTS_{n}" in attrs:
        n += 1
    return n


def set_counts(attrs: dict) -> tuple[int, int]:
    """(JOINTS_n, WEIGHTS_n) sets as the glTF-Validator counts them: none of a kind whose sets
    are numbered with a gap."""
    names = [a.partition("_")[0] for a in attrs]
    gaps = set_gaps(attrs)
    return tuple(0 if kind in gaps else names.count(kind) for kind in ("JOINTS", "WEIGHTS"))


def has_joints(prim: dict) -> bool:
    """Whether a primitive has influences: JOINTS_n and WEIGHTS_n sets, as many of each."""
    joints, weights = set_counts(prim.get("attributes", {}))
    return 0 < joints == weights


def mesh_has_joints(mesh: dict) -> bool:
    """Whether any primitive of a mesh has influences, as the mesh of a skinned node must."""
    return any(has_joints(prim) for prim in mesh.get("primitives", []))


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


def read_joints(doc: Document, attrs: dict, sets: int) -> np.ndarray:
    """(V, 4 * sets) int64 joint indices of JOINTS_0 .. JOINTS_{sets-1}, as stored."""
    return np.concatenate([doc.accessor(attrs[f"JOINTS_{i}"]) for i in range(sets)],
                          axis=1).astype(np.int64)


def read_weights(doc: Document, attrs: dict, sets: int, stored: bool = False) -> np.ndarray:
    """(V, 4 * sets) float64 weights of WEIGHTS_0 .. WEIGHTS_{sets-1}; with `stored`, the stored
    values (normalized integers as integers)."""
    read = doc.accessor if stored else doc.floats
    return np.concatenate([read(attrs[f"WEIGHTS_{i}"]) for i in range(sets)], axis=1)
