"""The skeleton of a glTF file as flat, parents-first numpy arrays.

The skeleton is the union of every skin's joints. A joint's parent is its nearest ancestor node
that is also a joint; non-joint nodes in between belong to the parent chain, and joints with no
joint ancestor are roots (a forest is fine). Joints are stored in the input's parents-first order:
a stable topological sort of the skins' joint lists, so `parents[i] < i` for every joint.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from skellod_cli.errors import InputError

NO_PARENT = -1


@dataclass(frozen=True)
class Skeleton:
    """Joints of every skin.

    nodes    (J,) int64   node index of each joint
    names    tuple[str]   node name, or "#<node>" for an unnamed node
    parents  (J,) int64   parent joint index or NO_PARENT; parents[i] < i
    skins    tuple of (J_s,) int64: for skin s, the joint index of each entry of its `joints`
    node_parents (N,) int64  parent node of every node, NO_PARENT for scene roots
    """

    nodes: np.ndarray
    names: tuple[str, ...]
    parents: np.ndarray
    skins: tuple[np.ndarray, ...]
    node_parents: np.ndarray

    def __len__(self) -> int:
        return len(self.nodes)

    @property
    def depth(self) -> np.ndarray:
        """(J,) int64 number of joint ancestors of each joint."""
        return depths(self.parents)

    def skin_parents(self, skin: int) -> np.ndarray:
        """(J_s,) parent of each entry of skin `skin` among that skin's own joints, or -1.

        The nearest joint ancestor that belongs to the same skin: where a dropped joint's weight
        goes, and what makes a joint one of the skin's roots.
        """
        joints = self.skins[skin]
        local = inverse_permutation(joints, len(self))
        out = np.full(len(joints), -1, np.int64)
        for k, j in enumerate(joints):
            p = self.parents[j]
            while p != NO_PARENT and local[p] < 0:
                p = self.parents[p]
            out[k] = local[p] if p != NO_PARENT else -1
        return out


def depths(parents: np.ndarray) -> np.ndarray:
    """(J,) int64 number of ancestors of each joint; parents (J,) parents-first, so one forward
    pass suffices."""
    depth = np.zeros(len(parents), np.int64)
    for i, p in enumerate(parents):
        if p != NO_PARENT:
            depth[i] = depth[p] + 1
    return depth


def over_subtrees(values: np.ndarray, parents: np.ndarray, combine) -> np.ndarray:
    """(J,) each joint's value combined with its whole subtree's, e.g. `combine=np.add` sums it.

    values (J,); parents (J,) int64 parents-first, so one backward pass carries every child's
    result into its parent before the parent passes it on.
    """
    out = np.array(values, copy=True)
    for i in range(len(parents) - 1, 0, -1):
        p = parents[i]
        if p != NO_PARENT:
            out[p] = combine(out[p], out[i])
    return out


def inverse_permutation(new_to_old: np.ndarray, size: int | None = None) -> np.ndarray:
    """(size,) int64 position of each index in `new_to_old` (k,), -1 for indices it leaves out.

    `size` defaults to k, where the result is the inverse permutation (old_to_new).
    """
    out = np.full(len(new_to_old) if size is None else size, -1, np.int64)
    out[new_to_old] = np.arange(len(new_to_old))
    return out


def permuted_parents(parents: np.ndarray, new_to_old: np.ndarray,
                     old_to_new: np.ndarray) -> np.ndarray:
    """(J,) int64 parent position of each joint taken in `new_to_old` order; roots stay roots."""
    old_parent = parents[new_to_old]
    return np.where(old_parent >= 0, old_to_new[np.maximum(old_parent, 0)], NO_PARENT)


def joint_name(node: dict, index: int) -> str:
    name = node.get("name")
    return name if isinstance(name, str) and name else f"#{index}"


def node_parents(gltf: dict) -> np.ndarray:
    """(N,) parent of every node; the structure check has ruled out cycles and double parents."""
    nodes = gltf.get("nodes", [])
    parent = np.full(len(nodes), NO_PARENT, np.int64)
    for i, node in enumerate(nodes):
        for c in node.get("children", []):
            parent[c] = i
    return parent


def from_gltf(gltf: dict, file: str) -> Skeleton:
    """Build the skeleton of a checked glTF tree. Raises InputError when there are no skins."""
    skins = gltf.get("skins", [])
    if not skins:
        raise InputError("has no skins; nothing to reorder", file,
                         hint="skellod works on skinned characters (glTF skins)")
    nodes = gltf["nodes"]
    parents_of_node = node_parents(gltf)

    # (1) Union of the skins' joints, in order of first appearance.
    union: list[int] = []
    seen: dict[int, int] = {}
    for s, skin in enumerate(skins):
        if len(set(skin["joints"])) != len(skin["joints"]):
            listed: set[int] = set()
            dup = next(j for j in skin["joints"] if j in listed or listed.add(j))
            raise InputError(f"skin {s} lists node {dup} twice in its joints", file,
                             hint="run `skellod validate` for every problem of the skeleton")
        for j in skin["joints"]:
            if j not in seen:
                seen[j] = len(union)
                union.append(j)

    # (2) Nearest joint ancestor of each joint, walking up through non-joint nodes.
    is_joint = np.zeros(len(nodes), bool)
    is_joint[union] = True
    union_parent = np.full(len(union), NO_PARENT, np.int64)
    for u, n in enumerate(union):
        p, steps = parents_of_node[n], 0
        while p != NO_PARENT and not is_joint[p]:
            p, steps = parents_of_node[p], steps + 1
            if steps > len(nodes):
                raise InputError(f"node hierarchy above node {n} has a cycle", file)
        union_parent[u] = seen[p] if p != NO_PARENT else NO_PARENT

    # (3) Stable parents-first order: a joint comes as soon as its parent has, in union order.
    order = _stable_topological(union_parent)
    if len(order) != len(union):
        raise InputError("joint hierarchy has a cycle", file)
    parents = permuted_parents(union_parent, order, inverse_permutation(order))
    assert np.all(parents < np.arange(len(order))), "skeleton is not parents-first"
    node_of = np.asarray(union, np.int64)[order]
    joint_of_node = {int(n): i for i, n in enumerate(node_of)}
    skin_arrays = tuple(np.array([joint_of_node[j] for j in skin["joints"]], np.int64)
                        for skin in skins)
    names = tuple(joint_name(nodes[n], int(n)) for n in node_of)
    return Skeleton(nodes=node_of, names=names, parents=parents, skins=skin_arrays,
                    node_parents=parents_of_node)


def _stable_topological(parent: np.ndarray) -> np.ndarray:
    """Order of a forest given by `parent`, parents first, otherwise keeping index order."""
    children: list[list[int]] = [[] for _ in range(len(parent))]
    ready = []
    for i, p in enumerate(parent):
        if p == NO_PARENT:
            ready.append(i)
        else:
            children[p].append(i)
    heapq.heapify(ready)
    out = []
    while ready:
        i = heapq.heappop(ready)
        out.append(i)
        for c in children[i]:
            heapq.heappush(ready, c)
    return np.asarray(out, np.int64)
