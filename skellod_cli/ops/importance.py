"""Effective importance: each joint at least as important as anything in its subtree."""

from __future__ import annotations

import numpy as np

from skellod_cli.skeleton import over_subtrees


def effective(importance: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(J,) eff(j) = max(importance(j), eff(child) for every child); never grows towards the leaves.

    `parents` must be parents-first, so one backward pass carries each maximum up to the root.
    """
    return over_subtrees(importance.astype(np.float64), parents, max)
