"""Folding the influences of dropped joints onto kept ancestors, and influence hygiene.

Weights are quantized so that they sum to exactly 1 in the stored type: 255 or 65535 units for
normalized integers, and 2**24 units for floats (every multiple of 2**-24 in [0, 1] is a float32,
and so is every partial sum of them, so the float32 sum is exactly 1.0 in any order).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skellod_cli.components import FLOAT, UNSIGNED_BYTE, UNSIGNED_SHORT

FLOAT_UNITS = 1 << 24
UNITS = {UNSIGNED_BYTE: 255, UNSIGNED_SHORT: 65535, FLOAT: FLOAT_UNITS}


@dataclass(frozen=True)
class Influences:
    """Cleaned influences: joints (v, m) int64 and weights (v, m) int64 in `units`, rows sorted
    by weight descending, rows summing to exactly `units`, zero-weight slots on joint 0."""

    joints: np.ndarray
    weights: np.ndarray
    units: int
    unweighted: int  # vertices that had no positive weight at all (given fully to joint 0)


def fold_targets(kept: np.ndarray, skin_parents: np.ndarray) -> np.ndarray:
    """(J_s,) the joint each joint's weight goes to: itself if kept, else its nearest kept ancestor.

    kept (J_s,) bool, skin_parents (J_s,) int64 (-1 for the skin's roots, which are always kept).
    """
    target = np.arange(len(kept), dtype=np.int64)
    for j in range(len(kept)):
        if not kept[j]:
            p, steps = skin_parents[j], 0
            while p >= 0 and not kept[p]:
                p, steps = skin_parents[p], steps + 1
                if steps > len(kept):
                    raise ValueError("skin parent chain has a cycle")
            if p < 0:
                raise ValueError(f"joint {j} has no kept ancestor; a skin's roots must be kept")
            target[j] = p
    return target


def clean(joints: np.ndarray, weights: np.ndarray, max_influences: int, units: int) -> Influences:
    """Merge duplicate joints, keep the strongest `max_influences`, renormalize and quantize.

    joints (v, m) integer, weights (v, m) float (unnormalized is fine). Returns (v, M) arrays with
    M = max_influences rounded up to a multiple of 4 (glTF stores influences in sets of 4).
    """
    joints = np.asarray(joints, np.int64)
    w = np.where(np.isfinite(weights), weights, 0.0).astype(np.float64)
    # (1) Negative weights have no meaning for a skinning blend; they count as zero.
    np.maximum(w, 0.0, out=w)
    # (2) Merge duplicates: sort each row by joint, then sum runs of the same joint into their last slot.
    by_joint = np.argsort(joints, axis=1, kind="stable")
    j = np.take_along_axis(joints, by_joint, axis=1)
    w = np.take_along_axis(w, by_joint, axis=1)
    for c in range(1, j.shape[1]):
        same = j[:, c] == j[:, c - 1]
        w[:, c] += np.where(same, w[:, c - 1], 0.0)
        w[:, c - 1] = np.where(same, 0.0, w[:, c - 1])
    # (3) Strongest first, ties by joint index so the result is deterministic.
    by_weight = np.lexsort((j, -w), axis=-1) if j.size else np.zeros_like(j)
    j = np.take_along_axis(j, by_weight, axis=1)
    w = np.take_along_axis(w, by_weight, axis=1)
    # (4) Keep what the runtime's slots hold.
    slots = -(-max_influences // 4) * 4
    if j.shape[1] < slots:
        pad = slots - j.shape[1]
        j = np.pad(j, ((0, 0), (0, pad)))
        w = np.pad(w, ((0, 0), (0, pad)))
    j, w = j[:, :slots].copy(), w[:, :slots].copy()
    w[:, max_influences:] = 0.0
    # (5) A vertex with no weight left cannot be skinned; it follows joint 0 (the skin's first root).
    total = w.sum(axis=1)
    empty = total <= 0
    w[empty, 0], j[empty, 0], total[empty] = 1.0, 0, 1.0
    # (6) Quantize with the largest-remainder method so each row sums to exactly `units`.
    scaled = w / total[:, None] * units
    q = np.floor(scaled).astype(np.int64)
    short = units - q.sum(axis=1)
    rank = np.argsort(np.argsort(-(scaled - q), axis=1, kind="stable"), axis=1, kind="stable")
    q += rank < short[:, None]
    # (7) Quantizing can reorder near-equal weights; sort again and park zero slots on joint 0.
    again = np.lexsort((j, -q), axis=-1)
    j = np.take_along_axis(j, again, axis=1)
    q = np.take_along_axis(q, again, axis=1)
    j[q == 0] = 0
    return Influences(joints=j, weights=q, units=units, unweighted=int(empty.sum()))


def stored_weights(influences: Influences, ctype: int) -> np.ndarray:
    """Weights in the stored component type: u1/u2 units, or float32 exact multiples of 2**-24."""
    if ctype == FLOAT:
        return (influences.weights / FLOAT_UNITS).astype(np.float32)
    return influences.weights.astype(np.uint8 if ctype == UNSIGNED_BYTE else np.uint16)
