"""Per-joint skin weight sums over the joint tree."""

from __future__ import annotations

import numpy as np


def subtree_totals(per_joint: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(J,) per-joint values summed over each joint's subtree; `parents` parents-first."""
    out = per_joint.astype(np.float64).copy()
    for i in range(len(parents) - 1, 0, -1):
        if parents[i] >= 0:
            out[parents[i]] += out[i]
    return out
