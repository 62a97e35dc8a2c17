"""Effective importance: each joint at least as important as anything in its subtree."""

from __future__ import annotations

import numpy as np

from skellod_cli.skeleton import NO_PARENT


def effective(importance: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(J,) eff(j) = max(importance(j), eff(child) for every child); never grows towards the leaves.

    `parents` must be parents-first, so one backward pass carries each maximum up to the root.
    """
    eff = importance.astype(np.float64).copy()
    for i in range(len(parents) - 1, 0, -1):
        p = parents[i]
        if p != NO_PARENT and eff[i] > eff[p]:
            eff[p] = eff[i]
    return eff
