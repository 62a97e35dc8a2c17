"""Which animation channels a LOD needs: the pruning rule over node arrays.

A channel is needed unless it targets a joint that no LOD skin holds and that has nothing
needed below it: no kept joint and no attached node (a mesh, camera or light) among its
descendants. Such a joint moves no vertex of the LOD, so the runtime loop's rest transform can
stand in for its animation. The same holds for a non-joint node between such joints (an offset
node above a dropped tail), whose motion the loop ignores too. Channels on any other node (a
helper with no joint below it) and channels naming no node are always needed.
"""

from __future__ import annotations

import numpy as np


def needed_nodes(node_parents: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """(N,) bool: `seeds` (N,) bool closed over ancestors in the node tree.

    node_parents (N,) int64, -1 for scene roots; the reader has ruled out cycles, so the walk up
    ends after at most the tree's depth steps.
    """
    needed = np.asarray(seeds, bool).copy()
    frontier = np.flatnonzero(needed)
    while len(frontier):
        up = node_parents[frontier]
        up = up[up >= 0]
        frontier = up[~needed[up]]
        needed[frontier] = True
    return needed


def droppable_nodes(node_parents: np.ndarray, is_joint: np.ndarray, needed: np.ndarray) -> np.ndarray:
    """(N,) bool: nodes whose channels a LOD may drop, the joints (is_joint (N,) bool, any input
    skin's) and their ancestors, less the `needed` ones (N,) bool from `needed_nodes`."""
    return needed_nodes(node_parents, is_joint) & ~needed


def kept_channels(targets: np.ndarray, droppable: np.ndarray) -> np.ndarray:
    """(C,) bool: which channels a LOD keeps.

    targets (C,) int64 target node of each channel, -1 where a channel names no node;
    droppable (N,) bool from `droppable_nodes`.
    """
    targets = np.asarray(targets, np.int64)
    on_node = targets >= 0
    return ~on_node | ~droppable[np.where(on_node, targets, 0)]
