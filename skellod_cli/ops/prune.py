"""Which animation channels a LOD needs: the pruning rule over node arrays.

A channel is needed unless it targets a joint that no LOD skin holds and that has nothing
needed below it: no kept joint and no attached node (a mesh, camera or light) among its
descendants. Such a joint moves no vertex of the LOD, so the runtime loop's rest transform can
stand in for its animation. Channels on other nodes (and those with no node) are always needed.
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


def kept_channels(targets: np.ndarray, is_joint: np.ndarray, needed: np.ndarray) -> np.ndarray:
    """(C,) bool: which channels a LOD keeps.

    targets (C,) int64 target node of each channel, -1 where a channel names no node;
    is_joint (N,) bool joints of any input skin; needed (N,) bool from `needed_nodes`.
    """
    targets = np.asarray(targets, np.int64)
    on_node = targets >= 0
    node = np.where(on_node, targets, 0)
    return ~on_node | ~is_joint[node] | needed[node]
