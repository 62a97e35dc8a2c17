"""Per-joint skin weight sums over the joint tree."""

from __future__ import annotations

import numpy as np

from skellod_cli.skeleton import over_subtrees


def subtree_totals(per_joint: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(J,) per-joint values summed over each joint's subtree; `parents` parents-first."""
    return over_subtrees(per_joint.astype(np.float64), parents, np.add)
