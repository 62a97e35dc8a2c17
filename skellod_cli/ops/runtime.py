"""The continuous skeleton-LOD loop of the design note, as a reference over the manifest's arrays.

Joints are in the importance order (parents first, effective importance non-increasing). A
runtime animates joints while `effective >= importance_needed` and stops at the first that is
not; a terminating dummy joint of importance 0 guarantees the stop, which is why
`importance_needed` must stay above 0. Joint 0 is always animated (the note updates the root
before the loop). Every joint past the cut is not sampled: its world matrix is its parent's
world times a stored rest-relative transform, built from the inverse bind matrices so that its
vertices move exactly as if its weights were folded onto its parent, which is what the LOD
skins do:

    skin(j) = world(j) @ IBM_j = world(p) @ IBM_p @ inverse(IBM_j) @ IBM_j = skin(p)

Every LOD skin also keeps its skin's own root joints, whatever their importance, and they
move with their full animation. So `pinned` joints (by default the roots, parent -1;
`skin_roots` gives every skin's roots) are animated past the cut too, each as the root of a
sub-skeleton: world = base @ local, where base is the world matrix its parent has in the full
pose (for a skeleton root, the scene-graph transform above it). A skin root deeper in another
skin's tree (a chain of skins, as in a tentacle made of 84 skins) therefore keeps its real
motion even where its parent joint is cut, exactly as in the LOD file, while the parent's own
vertices fold as that LOD's skin folds them. With `pinned = skin_roots(...)` and such a base
the loop at k reproduces the LOD skins of k bones.

Matrices are row-major numpy (4, 4) float64 (`M @ p`); the stored rest-relative transforms are
column-major 16-element rows like glTF's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skellod_cli.errors import UsageError
from skellod_cli.ops.order import Order
from skellod_cli.skeleton import NO_PARENT, Skeleton, over_subtrees
from skellod_cli.transform import affine_inverse, column_major


@dataclass(frozen=True)
class Rig:
    """What a runtime stores per joint, in the new order.

    nodes          (J,) int64        node index of each joint
    parents        (J,) int64        parent position, -1 for roots; parents[i] < i
    effective      (J,) float64      effective importance, non-increasing
    rest_relative  (J, 4, 4) float64 bind-pose transform relative to the parent joint
    pinned         (J,) bool         joints every LOD keeps: the roots of every skin
    """

    nodes: np.ndarray
    parents: np.ndarray
    effective: np.ndarray
    rest_relative: np.ndarray
    pinned: np.ndarray

    def __len__(self) -> int:
        return len(self.nodes)


def rest_relative(ibms: np.ndarray, order: Order) -> np.ndarray:
    """(J, 16) float64 column-major rest-relative transform of each joint in the new order.

    ibms (J, 4, 4) float64 affine inverse bind matrix of each input joint (`anim.first_skin_ibms`).
    bind_world(j) = inverse(IBM_j); rest_relative(j) = IBM_parent @ bind_world(j) for a joint
    with a parent, bind_world(j) itself for a root.
    """
    ibm = ibms[order.new_to_old]
    bind_world = affine_inverse(ibm)
    has_parent = order.parents >= 0
    rel = bind_world.copy()
    rel[has_parent] = ibm[order.parents[has_parent]] @ bind_world[has_parent]
    return np.swapaxes(rel, -1, -2).reshape(len(rel), 16)


def skin_roots(skeleton: Skeleton, order: Order) -> np.ndarray:
    """(J,) bool in the new order: joints that are a root of some skin (no ancestor in that skin)."""
    out = np.zeros(len(skeleton), bool)
    for s, joints in enumerate(skeleton.skins):
        out[order.old_to_new[joints[skeleton.skin_parents(s) < 0]]] = True
    return out


def rig(skeleton: Skeleton, order: Order, ibms: np.ndarray) -> Rig:
    """The runtime arrays of a character; ibms (J, 4, 4) as for `rest_relative`."""
    return Rig(nodes=skeleton.nodes[order.new_to_old], parents=order.parents,
               effective=order.effective,
               rest_relative=column_major(rest_relative(ibms, order)),
               pinned=skin_roots(skeleton, order))


def joint_locals(world: np.ndarray, nodes: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(T, J, 4, 4) float64 each joint's transform relative to its parent joint.

    world (T, N, 4, 4) node world matrices (from `anim.world_matrices`); nodes (J,) and parents
    (J,) in the new order. inverse(world(parent joint)) @ world(joint) composes in every
    non-joint node between them. A root's is its world matrix, so its base is the identity.
    """
    joint_world = world[:, nodes]
    out = joint_world.copy()
    has_parent = parents >= 0
    out[:, has_parent] = affine_inverse(joint_world[:, parents[has_parent]]) @ \
        joint_world[:, has_parent]
    return out


def joint_bases(world: np.ndarray, nodes: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(T, J, 4, 4) float64 base matching `joint_locals`: the full-pose world of each joint's
    parent joint, identity for roots (whose local is already their world)."""
    out = np.broadcast_to(np.eye(4), (len(world), len(nodes), 4, 4)).copy()
    has_parent = parents >= 0
    out[:, has_parent] = world[:, nodes[parents[has_parent]]]
    return out


def update_count_for(effective: np.ndarray, importance_needed: float) -> int:
    """How many leading joints the loop animates: up to the first with effective < needed.

    The dummy joint of importance 0 appended at the end stops the scan; joint 0 always counts.
    """
    if not importance_needed > 0:
        raise UsageError(f"importance_needed must be greater than 0, not {importance_needed}: "
                         "the terminating dummy joint has importance 0")
    bones = np.append(np.asarray(effective, np.float64), 0.0)
    return max(1, int(np.argmax(bones < importance_needed)))


def update(local: np.ndarray, parents: np.ndarray, effective: np.ndarray,
           rest_relative: np.ndarray, importance_needed: float,
           base: np.ndarray | None = None, pinned: np.ndarray | None = None
           ) -> tuple[np.ndarray, int]:
    """World matrices of the joints at `importance_needed`, and how many joints the loop updated.

    local (..., J, 4, 4) joint local-to-parent-joint transforms in the new order (e.g. (T, J, 4, 4)
    or (J, 4, 4)); parents (J,) int64; effective (J,) float64 non-increasing; rest_relative
    (J, 4, 4); base (4, 4), (J, 4, 4) or (..., J, 4, 4): for each root, and each pinned joint past
    the cut, the world matrix its parent has in the full pose (default identity); pinned (J,) bool
    joints animated past the cut (default the roots). Returns world (..., J, 4, 4) float64 and the
    updated count (joints before the cut; pinned joints past it are not counted).
    """
    count = update_count_for(effective, importance_needed)
    return update_count(local, parents, rest_relative, count, base, pinned), count


def update_count(local: np.ndarray, parents: np.ndarray, rest_relative: np.ndarray, k: int,
                 base: np.ndarray | None = None, pinned: np.ndarray | None = None) -> np.ndarray:
    """(..., J, 4, 4) float64 joint world matrices with exactly the first `k` joints updated.

    Same arrays as `update`. Joint j < k: world(parent) @ local(j). Roots, and pinned joints past
    k: base(j) @ local(j), the root of a sub-skeleton. Every other joint: world(parent) @
    rest_relative(j).
    """
    local = np.asarray(local, np.float64)
    parents = np.asarray(parents, np.int64)
    n = len(parents)
    if not 1 <= k <= n:
        raise UsageError(f"bone count {k} is out of range 1..{n}")
    animated, based = states(parents, k, pinned)
    lead = local.shape[:-3]
    # (1) What each joint multiplies onto: its animation, or its rest-relative transform.
    step = np.where(animated[:, None, None], local, np.asarray(rest_relative, np.float64))
    base = np.eye(4) if base is None else np.asarray(base, np.float64)
    base = np.broadcast_to(base, lead + (n, 4, 4))
    # (2) Parents-first depth levels: one batched product per level.
    world = np.empty(lead + (n, 4, 4))
    for level in _levels(parents, based):
        above = np.where(based[level, None, None], base[..., level, :, :],
                         world[..., np.maximum(parents[level], 0), :, :])
        world[..., level, :, :] = above @ step[..., level, :, :]
    return world


def states(parents: np.ndarray, k: int, pinned: np.ndarray | None = None
           ) -> tuple[np.ndarray, np.ndarray]:
    """(animated (J,) bool, based (J,) bool) of `update_count` at k.

    animated: the first k joints and the pinned ones; based: joints that start from `base`
    instead of their parent's world (roots, and pinned joints past the cut).
    """
    parents = np.asarray(parents, np.int64)
    pinned = parents == NO_PARENT if pinned is None else np.asarray(pinned, bool)
    prefix = np.arange(len(parents)) < k
    based = (parents == NO_PARENT) | (pinned & ~prefix)
    return prefix | based, based


def with_ancestors(mask: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(J,) bool mask closed over ancestors (parents-first)."""
    return over_subtrees(np.asarray(mask, bool), parents, np.logical_or)


def _levels(parents: np.ndarray, based: np.ndarray) -> list[np.ndarray]:
    """Joints grouped so each group only needs groups before it: depth below the nearest based
    joint, which is depth 0 (parents-first, so one forward pass)."""
    depth = np.zeros(len(parents), np.int64)
    for i, p in enumerate(parents):
        if not based[i]:
            depth[i] = depth[p] + 1
    return [np.flatnonzero(depth == d) for d in range(int(depth.max(initial=0)) + 1)]
