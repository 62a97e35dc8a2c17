"""Skin rules: inverse bind matrices, and joints without a common root."""

from __future__ import annotations

import numpy as np

from skellod_cli.components import FLOAT
from skellod_cli.gltf_io.influences import mesh_has_joints
from skellod_cli.rules import Problem, pointer, stored
from skellod_cli.rules import matrices as matrices_rules
from skellod_cli.rules.animation import strided_ibm
from skellod_cli.rules.names import chain_of, is_index, list_nodes, node_text, skin_text


def ibm_count(gltf: dict, s: int) -> Problem | None:
    """A skin with fewer inverse bind matrices than joints (glTF allows more)."""
    skin = gltf["skins"][s]
    acc = skin.get("inverseBindMatrices")
    if acc is None:
        return None
    count, joints = gltf["accessors"][acc]["count"], len(skin["joints"])
    if count >= joints:
        return None
    return Problem("ibm-count", f"{skin_text(gltf, s)} has {count} inverse bind matrices "
                   f"(accessor {acc}) for {joints} joints; the joints past them are checked with "
                   "identity matrices", pointer("skins", s, "inverseBindMatrices"))


def ibm_format_ok(acc: dict) -> bool:
    """Whether an inverse bind matrix accessor is float MAT4, as glTF requires."""
    return (acc.get("type"), acc.get("componentType"), bool(acc.get("normalized", False))) == \
        ("MAT4", FLOAT, False)


def ibm_format(gltf: dict, s: int) -> Problem | None:
    """A skin whose inverse bind matrices are not float MAT4."""
    i = gltf["skins"][s]["inverseBindMatrices"]
    acc = gltf["accessors"][i]
    if ibm_format_ok(acc):
        return None
    normalized = " (normalized)" if acc.get("normalized") else ""
    return Problem("ibm-format", f"{skin_text(gltf, s)}: its inverse bind matrices (accessor {i}) "
                   f"are {acc.get('type')} of component type {acc.get('componentType')}"
                   f"{normalized}, not float MAT4; the other checks use identity matrices",
                   pointer("skins", s, "inverseBindMatrices"))


def ibm_strided(gltf: dict) -> list[Problem]:
    return [Problem("ibm-strided", f"{skin_text(gltf, s)}: its inverse bind matrices (accessor "
                    f"{gltf['skins'][s]['inverseBindMatrices']}) sit in a buffer view with a "
                    "byteStride, which glTF forbids for them",
                    pointer("skins", s, "inverseBindMatrices")) for s in strided_ibm(gltf)]


def ibm_values(gltf: dict, s: int, ibm: np.ndarray) -> list[Problem]:
    """Last rows that are not (0, 0, 0, 1) and values that are not finite, of every matrix of
    skin s (n, 16), as the validator checks them; singular matrices among the joints' own."""
    joints = gltf["skins"][s]["joints"]
    ibm = np.asarray(ibm, np.float64)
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
                           f"affine{_for_joints(gltf, joints, bad)}; the last row of the first is "
                           f"({row}), not (0, 0, 0, 1)", at, count=int(off.sum())))
    finite = np.isfinite(ibm)
    broken = np.flatnonzero(~finite.all(axis=1))
    if len(broken):
        out.append(Problem("ibm-not-finite", f"{where}: {len(broken)} inverse bind matrices hold "
                           f"NaN or infinity{_for_joints(gltf, joints, broken)}",
                           at, count=int((~finite).sum())))
    ibm, finite = ibm[:len(joints)], finite[:len(joints)]
    singular = np.flatnonzero(matrices_rules.singular(ibm) & finite.all(axis=1))
    if len(singular):
        out.append(Problem("ibm-not-invertible", f"{where}: {len(singular)} inverse bind matrices "
                           f"are singular, so their joints collapse the vertices they move, for "
                           f"{list_nodes(gltf, [joints[i] for i in singular])}", at))
    return out


def _for_joints(gltf: dict, joints: list[int], rows: np.ndarray) -> str:
    """", for <the joints of those matrices>", or "" when none of the matrices is a joint's."""
    named = [joints[i] for i in rows if i < len(joints)]
    return f", for {list_nodes(gltf, named)}" if named else ""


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


def no_joint_placed(gltf: dict, s: int) -> list[Problem]:
    """A skin none of whose joints is a node of the file: they have no root at all, so none in
    common, and a `skeleton` is the ancestor of none of them (the glTF-Validator reports
    both)."""
    skin = gltf["skins"][s]
    out = [Problem("no-common-root", f"{skin_text(gltf, s)}: none of its {len(skin['joints'])} "
                   "joints is a node of the file, so they have no common root",
                   pointer("skins", s, "joints"))]
    if "skeleton" in skin:
        out.append(Problem("skeleton-not-common-ancestor", f"{skin_text(gltf, s)}: skeleton "
                           f"{node_text(gltf, skin['skeleton'])} is an ancestor of none of its "
                           "joints, as none of them is a node of the file",
                           pointer("skins", s, "skeleton")))
    return out


def no_joints(gltf: dict, s: int) -> list[Problem]:
    """A skin without joints has no roots to compare, and its `skeleton` is the ancestor of none
    of them (the glTF-Validator says so)."""
    skin = gltf["skins"][s]
    if "skeleton" not in skin:
        return []
    return [Problem("skeleton-not-common-ancestor", f"{skin_text(gltf, s)}: skeleton "
                    f"{node_text(gltf, skin['skeleton'])} is an ancestor of no joint, as the skin "
                    "has none", pointer("skins", s, "skeleton"))]


def meshes_without_joints(gltf: dict) -> list[Problem]:
    """Nodes with a skin but no mesh, or whose mesh has no influences in any primitive: the skin
    moves nothing; and nodes whose mesh has influences but that have no skin."""
    def skinned(node: dict) -> bool:
        return mesh_has_joints(gltf["meshes"][node["mesh"]])

    nodes = gltf.get("nodes", [])
    meshless = [n for n, node in enumerate(nodes) if "skin" in node and "mesh" not in node]
    unskinned = [n for n, node in enumerate(nodes) if "skin" in node and "mesh" in node
                 and not skinned(node)]
    no_skin = [n for n, node in enumerate(nodes) if "skin" not in node and "mesh" in node
               and skinned(node)]
    out = []
    if meshless:  # glTF: a node's skin needs its mesh
        out.append(Problem("skin-node-without-mesh", f"{len(meshless)} node(s) have a skin but no "
                           f"mesh: {list_nodes(gltf, meshless)}", pointer("nodes", meshless[0], "skin"),
                           count=len(meshless)))
    if unskinned:
        out.append(Problem("skin-mesh-not-skinned", f"{len(unskinned)} node(s) have a skin but a "
                           f"mesh without JOINTS_n: {list_nodes(gltf, unskinned)}",
                           pointer("nodes", unskinned[0], "skin"), count=len(unskinned)))
    if no_skin:
        out.append(Problem("mesh-skinned-without-skin", f"{len(no_skin)} node(s) use a mesh with "
                           f"JOINTS_n but have no skin, so it is drawn unskinned: "
                           f"{list_nodes(gltf, no_skin)}", pointer("nodes", no_skin[0]),
                           count=len(no_skin)))
    return out


def skinned_nodes(gltf: dict, parents: np.ndarray, unplaced: frozenset = frozenset()) -> list[Problem]:
    """Skinned nodes with a parent or a transform of their own (glTF ignores both for a
    skinned mesh), and skinned nodes in a scene that does not hold their skin's joints.

    parents (N,) the parent of every node (acyclic); unplaced: skins none of whose joints is a
    node of the file, which no scene can hold (the validator does not say so)."""
    nodes, skins = gltf.get("nodes", []), gltf.get("skins", [])
    roots = [set(scene.get("nodes", [])) for scene in gltf.get("scenes", [])]

    def scenes(n: int) -> set[int]:
        top = chain_of(n, parents)[-1]
        return {i for i, r in enumerate(roots) if top in r}

    not_root, moved, elsewhere = [], [], []
    for n, node in enumerate(nodes):
        if "skin" not in node or "mesh" not in node or not is_index(node["skin"], len(skins)):
            continue
        if parents[n] != -1:
            not_root.append(n)
        if _has_transform(node):
            moved.append(n)
        joints = [j for j in skins[node["skin"]]["joints"] if is_index(j, len(nodes))]
        tops = {chain_of(j, parents)[-1] for j in joints}
        if len(tops) == 1 and node["skin"] not in unplaced and not scenes(n) <= scenes(tops.pop()):
            elsewhere.append(n)
    out = []
    if elsewhere:
        out.append(Problem("skin-not-in-scene", f"{len(elsewhere)} skinned node(s) are in a "
                           f"scene that does not hold their skin's joints: "
                           f"{list_nodes(gltf, elsewhere)}", pointer("nodes", elsewhere[0]),
                           count=len(elsewhere)))
    if not_root:
        out.append(Problem("skinned-node-not-root", f"{len(not_root)} skinned node(s) have a "
                           f"parent, whose transform does not move a skinned mesh: "
                           f"{list_nodes(gltf, not_root)}", pointer("nodes", not_root[0]),
                           count=len(not_root)))
    if moved:
        out.append(Problem("skinned-node-transform", f"{len(moved)} skinned node(s) have a "
                           f"transform of their own, which does not move a skinned mesh: "
                           f"{list_nodes(gltf, moved)}", pointer("nodes", moved[0]),
                           count=len(moved)))
    return out


def _has_transform(node: dict) -> bool:
    return (node.get("matrix", IDENTITY) != IDENTITY
            or any(x != 0 for x in node.get("translation", (0, 0, 0)))
            or list(node.get("rotation", (0, 0, 0, 1))) != [0, 0, 0, 1]
            or any(x != 1 for x in node.get("scale", (1, 1, 1))))


IDENTITY = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
