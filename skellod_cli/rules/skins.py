"""Skin rules: inverse bind matrices, and joints without a common root."""

from __future__ import annotations

import numpy as np

from skellod_cli.rules import Problem, pointer, stored
from skellod_cli.rules import matrices as matrices_rules
from skellod_cli.rules.animation import strided_ibm
from skellod_cli.rules.names import chain_of, list_nodes, node_text, skin_text


def ibm_count(gltf: dict, s: int) -> Problem | None:
    """A skin whose inverse bind matrices are not exactly one per joint."""
    skin = gltf["skins"][s]
    acc = skin.get("inverseBindMatrices")
    if acc is None:
        return None
    count, joints = gltf["accessors"][acc]["count"], len(skin["joints"])
    if count == joints:
        return None
    return Problem("ibm-count", f"{skin_text(gltf, s)} has {count} inverse bind matrices "
                   f"(accessor {acc}) for {joints} joints", pointer("skins", s, "inverseBindMatrices"))


def ibm_strided(gltf: dict) -> list[Problem]:
    return [Problem("ibm-strided", f"{skin_text(gltf, s)}: its inverse bind matrices (accessor "
                    f"{gltf['skins'][s]['inverseBindMatrices']}) sit in a buffer view with a "
                    "byteStride, which glTF forbids for them",
                    pointer("skins", s, "inverseBindMatrices")) for s in strided_ibm(gltf)]


def ibm_values(gltf: dict, s: int, ibm: np.ndarray) -> list[Problem]:
    """Last rows that are not (0, 0, 0, 1), and singular matrices, of skin s's matrices (n, 16)."""
    joints = gltf["skins"][s]["joints"]
    ibm = np.asarray(ibm, np.float64)[:len(joints)]
    where = f"{skin_text(gltf, s)} (accessor {gltf['skins'][s]['inverseBindMatrices']})"
    at = pointer("skins", s, "inverseBindMatrices")
    out = []
    off = matrices_rules.last_row_off(ibm)
    if not stored(gltf, gltf["skins"][s]["inverseBindMatrices"]):
        off[:] = False  # zeros by definition; only their singularity is worth saying
    bad = np.flatnonzero(off.any(axis=1))
    if len(bad):
        row = ", ".join(f"{x:g}" for x in ibm[bad[0]][matrices_rules.LAST_ROW])
        out.append(Problem("ibm-not-affine", f"{where}: {len(bad)} inverse bind matrices are not "
                           f"affine, for {list_nodes(gltf, [joints[i] for i in bad])}; the last "
                           f"row of the first is ({row}), not (0, 0, 0, 1)", at, count=int(off.sum())))
    singular = np.flatnonzero(matrices_rules.singular(ibm))
    if len(singular):
        out.append(Problem("ibm-not-invertible", f"{where}: {len(singular)} inverse bind matrices "
                           f"are singular or not finite, for "
                           f"{list_nodes(gltf, [joints[i] for i in singular])}", at))
    return out


def roots(gltf: dict, s: int, joints: list[int], parents: np.ndarray) -> list[Problem]:
    """A skin's joints without a common root, and a `skeleton` that is not a common root.

    joints: the skin's distinct joint nodes; parents (N,) the parent of every node (acyclic).
    """
    skin = gltf["skins"][s]
    chains = {j: chain_of(j, parents) for j in joints}  # self first, scene root last
    tops = sorted({chain[-1] for chain in chains.values()})
    out = []
    if len(tops) > 1:
        out.append(Problem("no-common-root", f"{skin_text(gltf, s)}: its {len(joints)} joints have "
                           f"no common root; they hang under {len(tops)} separate root nodes: "
                           f"{list_nodes(gltf, tops)}; only a change of the hierarchy can repair "
                           "this", pointer("skins", s, "joints")))
    if "skeleton" in skin:
        root = skin["skeleton"]
        outside = [j for j in joints if root not in chains[j]]
        if outside:
            out.append(Problem("skeleton-not-common-ancestor", f"{skin_text(gltf, s)}: skeleton "
                               f"{node_text(gltf, root)} is not an ancestor of {len(outside)} of "
                               f"its joints: {list_nodes(gltf, outside)}",
                               pointer("skins", s, "skeleton")))
    return out


def meshes_without_joints(gltf: dict) -> list[Problem]:
    """Nodes with a skin whose mesh has no JOINTS_n in any primitive: the skin moves nothing."""
    nodes = [n for n, node in enumerate(gltf.get("nodes", [])) if "skin" in node and "mesh" in node
             and not any(any(a.startswith("JOINTS_") for a in p.get("attributes", {}))
                         for p in gltf["meshes"][node["mesh"]]["primitives"])]
    if not nodes:
        return []
    return [Problem("skin-mesh-not-skinned", f"{len(nodes)} node(s) have a skin but a mesh "
                    f"without JOINTS_n: {list_nodes(gltf, nodes)}", pointer("nodes", nodes[0],
                                                                           "skin"),
                    count=len(nodes))]
