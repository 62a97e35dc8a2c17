"""Linear blend skinning of many frames at once, as one small matrix product per block of vertices.

A skinned point is sum_j w_vj * M_j(t) [v, 1]. Laid out as X (V, 4J) with X[v, 4j + c] =
w_vj * [v, 1][c], every frame of every vertex is X @ M with M (4J, 3T) the skin matrices of all
T frames: one BLAS product, no per-vertex work in Python. A vertex has only a few joints, so the
vertices are sorted by their joints and cut into blocks, and each block multiplies only the
columns of the joints it uses; the cost then follows the influences per vertex, not the size of
the skeleton.

The same layout holds any fixed blend of skinned vertices (a point on a triangle, or the
difference of two such points posed by two skins): `point_rows` writes such points as sparse
rows over a table of matrix columns, and `prepare_rows` cuts them into the same blocks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BLOCK = 512  # vertices per product: large enough for BLAS, small enough to share few joints
BLOCK_COLUMNS = 16  # matrices one block of `prepare_rows` multiplies at most
STACK_VALUES = 131_072  # world matrix values `stack_nodes` gathers at once (1 MB)
BLOCK_COST = 100  # what one more product costs, as rows times matrices multiplied (`prepare_rows`)


@dataclass(frozen=True)
class Prepared:
    """Bind-pose points and influences laid out for `skin`.

    order  (V,) int64: vertex of each row of the blocks (vertices sorted by their joints)
    blocks: per block (start, stop, rows (4U,) int64 into M's rows, X (S, 4U)), S >= stop -
            start: `prepare_rows` pads X with zero rows to one of a few sizes (`padded`)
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
    m = stack(matrices, prepared.center, origin, dtype)
    out = np.empty((prepared.count, 3 * frames), dtype)
    for start, stop, rows, x in prepared.blocks:
        out[prepared.order[start:stop]] = x @ m[rows]
    return out.reshape(prepared.count, 3, frames)


def stack(matrices: np.ndarray, center: np.ndarray, origin: np.ndarray | None = None,
          dtype=np.float32) -> np.ndarray:
    """M (4J, 3T) of `dtype` for matrices (T, J, 3, 4): M[4j + c, T r + t] = matrices[t, j, r, c],
    with the translations moved for points stored relative to center (3,) and posed relative
    to origin (T, 3)."""
    frames = matrices.shape[0]
    shifted = np.array(matrices, np.float64)
    if np.any(center):  # the points are relative to the centre: move it into each translation
        shifted[..., 3] += shifted[..., :3] @ np.asarray(center, np.float64)
    if origin is not None:
        shifted[..., 3] -= np.asarray(origin, np.float64)[:, None]
    return np.ascontiguousarray(np.transpose(shifted, (1, 3, 2, 0)), dtype).reshape(-1, 3 * frames)


def stack_nodes(world: np.ndarray, nodes: np.ndarray, origin: np.ndarray | None = None,
                dtype=np.float32, out: np.ndarray | None = None) -> np.ndarray:
    """`stack`'s M (4C, 3T) of the world matrices world (T, N, 4, 4) of nodes (C,) int64 (the
    top rows), for absolute points posed relative to origin (T, 3); written into `out`
    (4C, 3T) when given."""
    frames = len(world)
    nodes = np.asarray(nodes, np.int64)
    planar = (np.empty((len(nodes), 4, 3, frames), dtype) if out is None
              else out.reshape(len(nodes), 4, 3, frames))
    # a few frames at a time: the gathered matrices stay small (new memory is slow to touch)
    step = max(1, STACK_VALUES // max(1, 16 * len(nodes)))
    for start in range(0, frames, step):
        t = slice(start, min(frames, start + step))
        chosen = np.take(world[t], nodes, axis=1)
        planar[:, :3, :, t] = chosen[:, :, :3, :3].transpose(1, 3, 2, 0)
        moved = chosen[:, :, :3, 3]
        if origin is not None:
            moved = moved - np.asarray(origin, np.float64)[t, None]
        planar[:, 3, :, t] = moved.transpose(1, 2, 0)
    return planar.reshape(-1, 3 * frames)


@dataclass(frozen=True)
class Side:
    """Vertices posed by one skin, their influences written as matrix columns.

    points  (V, 3) float64 bind-pose positions
    columns (V, I) int64   the matrix column (of a table shared by several sides) of each
                           influence; a vertex that is not skinned has one column, its node's
    weights (V, I) float64 (zero: unused)
    """

    points: np.ndarray
    columns: np.ndarray
    weights: np.ndarray


@dataclass(frozen=True)
class Rows:
    """Points as sparse rows over matrix columns: point row[e] is the sum, over its entries e,
    of matrix col[e] (3, 4) applied to value[e] (4,).

    row (E,) int64, col (E,) int64, value (E, 4) float64; count: the number of points
    """

    row: np.ndarray
    col: np.ndarray
    value: np.ndarray
    count: int


def point_rows(side: Side, corners: np.ndarray, weights: np.ndarray, center: np.ndarray) -> Rows:
    """Rows of the points sum_k weights[:, k] * vertex corners[:, k] of `side`, each posed by
    its own influences; corners (m, k) int64, weights (m, k) float64, positions stored relative
    to center (3,)."""
    corners = np.asarray(corners, np.int64)
    m, k = corners.shape
    cols = side.columns[corners]                                   # (m, k, I)
    w = np.asarray(weights, np.float64).reshape(m, k)[:, :, None] * side.weights[corners]
    homogeneous = np.concatenate([side.points[corners] - center, np.ones((m, k, 1))], axis=2)
    live = (w != 0) & (cols >= 0)
    point, corner, _ = np.nonzero(live)
    return _merged(point.astype(np.int64), cols[live],
                   w[live][:, None] * homogeneous[point, corner], m)


def difference(a: Rows, b: Rows) -> Rows:
    """a - b, point by point (the same count): entries that cancel exactly are left out, so a
    point posed alike on both sides has no entry at all."""
    if a.count != b.count:
        raise ValueError(f"{a.count} points against {b.count}")
    # each side has one entry per point and column, so equal sides cancel to exactly 0
    return _merged(np.concatenate([a.row, b.row]), np.concatenate([a.col, b.col]),
                   np.concatenate([a.value, -b.value]), a.count)


def _merged(row: np.ndarray, col: np.ndarray, value: np.ndarray, count: int) -> Rows:
    """Rows with the entries of one point and column summed (in a fixed order) and zero
    entries left out."""
    width = max(int(col.max(initial=-1)) + 1, 1)
    keys, inverse = np.unique(row * width + col, return_inverse=True)
    merged = np.stack([np.bincount(inverse.reshape(-1), value[:, c], minlength=len(keys))
                       for c in range(4)], axis=1).reshape(-1, 4)
    live = np.any(merged != 0, axis=1)
    keys = keys[live]
    return Rows(row=keys // width, col=keys % width, value=merged[live], count=count)


def folded(rows: Rows, matrices: np.ndarray, into: np.ndarray, center: np.ndarray) -> Rows:
    """The same points over fewer columns: column c of `rows` stands for the matrix of column
    into[c] (into (C,) int64) times matrices[c] (C, 4, 4) float64, as a joint's matrix is its
    node's world matrix times its inverse bind matrix. Values relative to center (3,) come
    back absolute, and entries that land in one column are summed."""
    if not len(rows.col):
        return Rows(row=rows.row, col=rows.col, value=rows.value, count=rows.count)
    value = np.array(rows.value, np.float64)
    value[:, :3] += value[:, 3:] * np.asarray(center, np.float64)
    # (W A)[:3] v = W[:3] (A v): the product moves into the values
    value = np.einsum("eij,ej->ei", np.asarray(matrices, np.float64)[rows.col], value)
    return _merged(rows.row, np.asarray(into, np.int64)[rows.col], value, rows.count)


def prepare_rows(rows: Rows, group: np.ndarray, dtype=np.float32, center=None,
                 near: np.ndarray | None = None) -> tuple[Prepared, np.ndarray]:
    """Lay out rows for products with `stack`'s M, as `prepare` does vertices; rows without an
    entry are left out. group (count,) int64: a block holds rows of one group only; near
    (count,) int64: rows sorted together first (as rows of one mesh, whose skin is its own).

    Returns the layout (its `order` names the rows kept) and the group of each block (B,).
    """
    center = np.zeros(3) if center is None else center
    group = np.asarray(group, np.int64)
    counts = np.bincount(rows.row, minlength=rows.count)
    live = np.flatnonzero(counts)
    if not len(live):
        return Prepared(order=np.zeros(0, np.int64), blocks=(), center=center, count=rows.count
                        ), np.zeros(0, np.int64)
    # (1) Sort rows by group, then by their columns, so neighbours in a block share columns.
    by_row = np.lexsort((rows.col, rows.row))
    row, col, value = rows.row[by_row], rows.col[by_row], rows.value[by_row]
    first = np.concatenate([[0], np.cumsum(counts)])[:-1]
    width = int(counts.max())
    table = np.full((rows.count, width), -1, np.int64)
    table[row, np.arange(len(row)) - first[row]] = col
    table = table[live]
    near = np.zeros(rows.count, np.int64) if near is None else np.asarray(near, np.int64)
    order = live[np.lexsort(tuple(table.T[::-1]) + (near[live], group[live]))]
    rank = np.empty(rows.count, np.int64)
    rank[order] = np.arange(len(order))
    by_rank = np.argsort(rank[row], kind="stable")
    row, col, value = rank[row][by_rank], col[by_rank], value[by_rank]
    # (2) Cut blocks of at most BLOCK rows and BLOCK_COLUMNS matrices, never across groups,
    # each as long as makes its cost per row least: a product of L rows by U matrices costs
    # about BLOCK_COST + L U, and rows of many small skins would otherwise multiply mostly zeros.
    g = group[order]
    ends = np.concatenate([np.flatnonzero(g[1:] != g[:-1]) + 1, [len(order)]])
    cuts = [0]
    while cuts[-1] < len(order):
        start = cuts[-1]
        stop = min(start + BLOCK, int(ends[np.searchsorted(ends, start, "right")]))
        e = slice(*np.searchsorted(row, [start, stop]))
        _, first = np.unique(col[e], return_index=True)
        distinct = np.cumsum(np.bincount(row[e][first] - start, minlength=stop - start))
        longest = max(1, int(np.searchsorted(distinct, BLOCK_COLUMNS, "right")))
        per_row = BLOCK_COST / np.arange(1, longest + 1) + distinct[:longest]
        cuts.append(start + longest - int(np.argmin(per_row[::-1])))  # the longest of equals
    cuts = np.asarray(cuts, np.int64)
    bounds = np.searchsorted(row, cuts)
    blocks = []
    for b in range(len(cuts) - 1):
        start, stop = int(cuts[b]), int(cuts[b + 1])
        e = slice(int(bounds[b]), int(bounds[b + 1]))
        used, local = np.unique(col[e], return_inverse=True)
        size = padded(stop - start)
        x = np.zeros((size, len(used), 4))
        x[row[e] - start, local.reshape(-1)] = value[e]
        m_rows = (4 * used[:, None] + np.arange(4)).ravel()
        blocks.append((start, stop, m_rows, x.reshape(size, -1).astype(dtype)))
    return (Prepared(order=order, blocks=tuple(blocks), center=center, count=rows.count),
            g[cuts[:-1]])


def padded(rows: int) -> int:
    """The rows a block of `rows` is padded to: a multiple of 8, and of an eighth of the largest
    power of two not above it, so blocks of nearly equal sizes are reduced together (beyond 64
    rows, at most 1/8 more)."""
    step = max(8, (1 << max(1, rows).bit_length() - 1) // 8)
    return -(-rows // step) * step
