"""validate's graph checks: the node hierarchy, skins (the shared skin rules) and joint names."""

from __future__ import annotations

from skellod_cli.errors import InputError, Unsupported
from skellod_cli.gltf_io import structure
from skellod_cli.gltf_io.accessors import decode_accessor
from skellod_cli.rules import skins as skin_rules
from skellod_cli.rules.names import list_nodes, node_text, ptr, skin_text
from skellod_cli.skeleton import node_parents


def hierarchy(fc) -> dict:
    """Cycles and double parents; returns the glTF with them cut out, so the rest can run."""
    nodes = fc.gltf.get("nodes", [])
    parent = [-1] * len(nodes)
    dropped: set[tuple[int, int]] = set()  # (node, slot in its children) left out of the copy
    kept: dict[int, tuple[int, int]] = {}  # child -> the (node, slot) that is its parent
    own_child: set[int] = set()  # nodes that list themselves: a parent, as the validator counts
    for i, node in enumerate(nodes):
        for k, c in enumerate(node.get("children", [])):
            if c == i or parent[c] == i:
                what = "itself" if c == i else f"{node_text(fc.gltf, c)} twice"
                if parent[c] != -1 or (c != i and c in own_child):
                    fc.add("hierarchy-two-parents", f"{node_text(fc.gltf, c)} has two parents: "
                           f"{node_text(fc.gltf, i)} lists {what} as a child",
                           ptr("nodes", i, "children", k))
                if c == i:
                    fc.add("hierarchy-cycle", f"{node_text(fc.gltf, i)} lists itself as a child",
                           ptr("nodes", i, "children", k))
                    own_child.add(c)
                else:
                    fc.add("child-duplicate", f"{node_text(fc.gltf, i)} lists "
                           f"{node_text(fc.gltf, c)} twice as a child",
                           ptr("nodes", i, "children", k))
                dropped.add((i, k))
            elif parent[c] != -1 or c in own_child:
                if parent[c] == -1:  # its own child before: one parent more
                    fc.add("hierarchy-two-parents", f"{node_text(fc.gltf, c)} is a child of both "
                           f"itself and {node_text(fc.gltf, i)}", ptr("nodes", i, "children", k))
                    parent[c], kept[c] = i, (i, k)
                    continue
                fc.add("hierarchy-two-parents", f"{node_text(fc.gltf, c)} is a child of both "
                       f"{node_text(fc.gltf, parent[c])} and {node_text(fc.gltf, i)}",
                       ptr("nodes", i, "children", k))
                dropped.add(kept[c])  # the last parent listed wins, as in the glTF-Validator
                parent[c], kept[c] = i, (i, k)
            else:
                parent[c], kept[c] = i, (i, k)
    for loop in structure.cycles(parent):
        n = loop[0]  # the parent of loop[-1]: its `children` entry closes the loop
        shown = " -> ".join(node_text(fc.gltf, x) for x in [*reversed(loop), loop[-1]])
        k = next(k for k, c in enumerate(nodes[n]["children"])
                 if c == loop[-1] and (n, k) not in dropped)
        fc.add("hierarchy-cycle", f"nodes form a cycle: {shown}",
               ptr("nodes", n, "children", k), count=len(loop))  # one issue per node in it
        dropped.add((n, k))
    if not dropped:
        return fc.gltf
    fixed = dict(fc.gltf)
    fixed["nodes"] = [dict(node, children=[c for k, c in enumerate(node.get("children", []))
                                           if (i, k) not in dropped])
                      for i, node in enumerate(nodes)]
    return fixed


def skins(fc, fixed: dict) -> dict:
    """Joint lists, inverse bind matrices, roots; returns `fixed` with each skin's joints once."""
    gltf = fc.gltf
    parents = node_parents(fixed)
    deduped = []
    for s, skin in enumerate(gltf["skins"]):
        joints = skin["joints"]
        first: dict[int, int] = {}
        for k, j in enumerate(joints):
            if j in first:
                fc.add("joint-duplicate", f"{skin_text(gltf, s)} lists {node_text(gltf, j)} twice "
                       f"in its joints (entries {first[j]} and {k})",
                       ptr("skins", s, "joints", k))
            else:
                first[j] = k
        deduped.append(dict(skin, joints=list(first)))
        if skin.get("inverseBindMatrices") is not None:  # null counts as absent, as in the reader
            problems = [skin_rules.ibm_count(gltf, s), skin_rules.ibm_format(gltf, s)]
            fc.report([p for p in problems if p])
            if problems[1] is None:
                inverse_bind_matrices(fc, s, skin)
        if not joints:
            fc.report(skin_rules.no_joints(gltf, s))
        elif s not in fc.missing_joints:  # as the validator, which cannot place such a joint
            fc.report(skin_rules.roots(gltf, s, list(first), parents))
        elif fc.missing_joints[s] == len(joints):
            fc.report(skin_rules.no_joint_placed(gltf, s))
    fc.report(skin_rules.ibm_strided(gltf))
    fc.report(skin_rules.meshes_without_joints(gltf))
    unplaced = frozenset(s for s, n in fc.missing_joints.items() if n == len(gltf["skins"][s]["joints"]))
    fc.report(skin_rules.skinned_nodes(gltf, parents, unplaced))
    return dict(fixed, skins=deduped)


def inverse_bind_matrices(fc, s: int, skin: dict) -> None:
    gltf = fc.gltf
    acc = skin["inverseBindMatrices"]
    where, at = f"{skin_text(gltf, s)} (accessor {acc})", ptr("skins", s, "inverseBindMatrices")
    try:
        values = fc.doc.floats(acc)
    except Unsupported:
        fc.compressed.add(acc)
        return
    except InputError:  # the reader refuses NaN or infinity: count them in the stored values
        if not fc.doc.has_data(acc):  # a buffer without data: nothing to check
            return
        try:
            values = decode_accessor(fc.doc.json, fc.doc.buffers, acc, fc.doc.name)
        except InputError as exc:
            fc.add("ibm-not-finite", f"{where}: {exc.message}", at)
            return
    fc.report(skin_rules.ibm_values(gltf, s, values))


def names(fc, sk) -> None:
    gltf = fc.gltf
    by_name: dict[str, list[int]] = {}
    unnamed = []
    for node in sk.nodes:
        name = gltf["nodes"][int(node)].get("name")
        if isinstance(name, str) and name:
            by_name.setdefault(name, []).append(int(node))
        else:
            unnamed.append(int(node))
    for name, nodes in by_name.items():
        if len(nodes) > 1:
            fc.add("joint-name-duplicate", f"{len(nodes)} joints are named '{name}': nodes "
                   f"{', '.join(map(str, nodes))}; retargeting by name and sidecar rules "
                   "cannot tell them apart", ptr("nodes", nodes[1], "name"))
    if unnamed:
        fc.add("joint-unnamed", f"{len(unnamed)} joint(s) have no name: "
               f"{list_nodes(gltf, unnamed)}; sidecars must address them as '#<node>' and "
               "retargeting by name cannot find them", ptr("nodes", unnamed[0]))
