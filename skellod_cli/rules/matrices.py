"""Inverse bind matrix rules over (n, 16) column-major float arrays."""

from __future__ import annotations

import numpy as np

from skellod_cli.rules import IBM_LAST_ROW, SINGULAR_RATIO

LAST_ROW = [3, 7, 11, 15]  # column-major positions of the last row


def last_row_off(ibm: np.ndarray) -> np.ndarray:
    """(n, 4) bool: which last-row elements of each matrix are not (0, 0, 0, 1) exactly."""
    last = np.asarray(ibm, np.float64)[:, LAST_ROW]
    return ~(last == IBM_LAST_ROW)


def not_affine(ibm: np.ndarray) -> np.ndarray:
    """(n,) bool: matrices whose last row is not (0, 0, 0, 1); NaN counts as off."""
    return last_row_off(ibm).any(axis=1)


def singular(ibm: np.ndarray) -> np.ndarray:
    """(n,) bool: matrices holding NaN or infinity, or whose 3x3 part is singular (a finite
    matrix whose smallest / largest singular value is at most SINGULAR_RATIO)."""
    m = np.asarray(ibm, np.float64).reshape(-1, 4, 4).transpose(0, 2, 1)
    finite = np.isfinite(m).all(axis=(1, 2))
    linear = np.where(finite[:, None, None], m[:, :3, :3], np.eye(3))
    sv = np.linalg.svd(linear, compute_uv=False)
    return ~finite | (sv[:, 0] == 0) | (sv[:, -1] <= SINGULAR_RATIO * sv[:, 0])


def made_affine(ibm: np.ndarray) -> tuple[np.ndarray, int]:
    """The matrices (n, 16) with every last row set to (0, 0, 0, 1), and how many changed."""
    bad = not_affine(ibm)
    if not bad.any():
        return ibm, 0
    fixed = np.array(ibm, np.float32)
    fixed[np.ix_(bad, LAST_ROW)] = IBM_LAST_ROW
    return fixed, int(bad.sum())
