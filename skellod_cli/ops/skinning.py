"""Linear blend skinning of many frames at once, as one small matrix product per block of vertices.

A skinned point is sum_j w_vj * M_j(t) [v, 1]. Laid out as X (V, 4J) with X[v, 4j + c] =
w_vj * [v, 1][c], every frame of every vertex is X @ M with M (4J, 3T) the skin matrices of all
T frames: one BLAS product, no per-vertex work in Python. A vertex has only a few joints, so the
vertices are sorted by their joints and cut into blocks, and each block multiplies only the
columns of the joints it uses; the cost then follows the influences per vertex, not the size of
the skeleton.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NAME = "skinning"
BLOCK = 512  # vertices per product: large enough for BLAS, small enough to share few joints


@dataclass(frozen=True)
class Prepared:
    """Bind-pose points and influences laid out for `skin`.

    order  (V,) int64: vertex of each row of the blocks (vertices sorted by their joints)
    blocks: per block (start, stop, rows (4U,) int64 into M's rows, X (stop - start, 4U))
    center (3,) float64: the points are stored relative to it
    count: V
    """

    order: np.ndarray
    blocks: tuple[tuple[int, int, np.ndarray, np.ndarray], ...]
    center: np.ndarray
    count: int


def prepare(points: np.ndarray, joints: np.ndarray, weights: np.ndarray,
            dtype=np.float32) -> Prepared:
    """Lay out points (V, 3) float with joints (V, I) int and weights (V, I) float for `skin`.

    Weights are used as given (normalize them first); zero weights are left out.
    """
    points = np.asarray(points, np.float64).reshape(-1, 3)
    joints = np.asarray(joints, np.int64)
    weights = np.asarray(weights, np.float64)
    count = len(points)
    if not count:
        return Prepared(order=np.zeros(0, np.int64), blocks=(), center=np.zeros(3), count=0)
    center = (points.min(axis=0) + points.max(axis=0)) / 2
    # (1) Sort vertices by their joints, strongest first, so neighbours in a block share joints.
    strongest = np.argsort(-weights, axis=1, kind="stable")
    ranked = np.where(np.take_along_axis(weights, strongest, 1) > 0,
                      np.take_along_axis(joints, strongest, 1), -1)
    order = np.lexsort(ranked.T[::-1]).astype(np.int64)
    homogeneous = np.concatenate([points - center, np.ones((count, 1))], axis=1)
    blocks = []
    for start in range(0, count, BLOCK):
        rows = order[start:start + BLOCK]
        j, w = joints[rows], weights[rows]
        used = np.unique(j[w > 0])
        # (2) X of the block: weight times the homogeneous point, in the columns of each joint.
        local = np.searchsorted(used, j)
        x = np.zeros((len(rows), len(used), 4))
        r, s = np.nonzero(w > 0)
        np.add.at(x, (r, local[r, s]), w[r, s, None] * homogeneous[rows[r]])
        m_rows = (4 * used[:, None] + np.arange(4)).ravel()
        blocks.append((start, start + len(rows), m_rows, x.reshape(len(rows), -1).astype(dtype)))
    return Prepared(order=order, blocks=tuple(blocks), center=center, count=count)


def skin(prepared: Prepared, matrices: np.ndarray, origin: np.ndarray | None = None
         ) -> np.ndarray:
    """(V, 3, T) skinned points minus origin (T, 3) float64 (default zeros), for skin matrices
    (T, J, 3, 4) float (jointWorld @ inverseBind, top rows); the dtype is the blocks'."""
    frames = matrices.shape[0]
    dtype = prepared.blocks[0][3].dtype if prepared.blocks else np.float32
    shifted = np.array(matrices, np.float64)
    # the points are relative to the centre: move it into each joint's translation
    shifted[..., 3] += shifted[..., :3] @ prepared.center
    if origin is not None:
        shifted[..., 3] -= np.asarray(origin, np.float64)[:, None]
    # M[4j + c, T r + t] = shifted[t, j, r, c]
    m = np.ascontiguousarray(np.transpose(shifted, (1, 3, 2, 0)), dtype).reshape(-1, 3 * frames)
    out = np.empty((prepared.count, 3 * frames), dtype)
    for start, stop, rows, x in prepared.blocks:
        out[prepared.order[start:stop]] = x @ m[rows]
    return out.reshape(prepared.count, 3, frames)
