"""Distance from points to a triangle surface, in plain numpy (a uniform grid, no scipy).

The nearest point on a surface is found with a uniform grid whose cells are as wide as a search
radius: each triangle is registered in every cell its bounding box, grown by the radius,
touches, so a point's own cell lists every triangle within the radius. A nearest hit within the
radius is exact; the few points without one are searched again with a radius four times larger.
"""

from __future__ import annotations

import numpy as np

PAIR_CHUNK = 2_000_000   # point-triangle pairs evaluated at once (a few hundred MB of temporaries)
MAX_CELL_ENTRIES = 20_000_000  # (triangle, cell) registrations one grid may hold
REACH = 0.5              # first search radius (and grid cell), in typical triangle sizes:
                         # most points are nearer their surface, and a small cell lists few
GRID_GROWTH = 4.0        # search radius factor between passes


def distance_to_surface(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(m,) distance from each point (m, 3) to the nearest of the triangles (T, 3, 3)."""
    return nearest_triangles(points, corners)[0]


def nearest_triangles(points: np.ndarray, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance (m,) float64 from each point (m, 3) to the nearest of the triangles (T, 3, 3),
    and that triangle (m,) int64 (-1 where there are no triangles)."""
    best = np.full(len(points), np.inf)
    which = np.full(len(points), -1, np.int64)
    if not len(corners) or not len(points):
        return best, which
    lo = np.minimum(points.min(axis=0), corners.reshape(-1, 3).min(axis=0))
    hi = np.maximum(points.max(axis=0), corners.reshape(-1, 3).max(axis=0))
    extent = float(np.linalg.norm(hi - lo)) or 1.0
    reach = _start_reach(corners, extent)
    todo = np.arange(len(points))
    while len(todo):
        while reach < extent and _registrations(corners, reach) > MAX_CELL_ENTRIES:
            reach *= GRID_GROWTH  # a few huge triangles would fill too many small cells
        if reach >= extent:
            # every triangle is within reach of every point: compare the rest with all of them
            best[todo], which[todo] = _brute_force(points[todo], corners)
            break
        found, tri = _grid_pass(points[todo], corners, lo, reach)
        exact = found <= reach
        best[todo[exact]], which[todo[exact]] = found[exact], tri[exact]
        todo = todo[~exact]
        reach *= GRID_GROWTH
    return best, which


def point_triangle_distance(q: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
                            ) -> np.ndarray:
    """(m,) float64 distance from points q (m, 3) to triangles (a, b, c), each (m, 3) float64."""
    w = closest_barycentric(q, a, b, c)
    closest = w[:, :1] * a + w[:, 1:2] * b + w[:, 2:] * c
    return np.linalg.norm(q - closest, axis=1)


def closest_barycentric(q: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(m, 3) float64 barycentric coordinates of the point of triangle (a, b, c) closest to q.

    q, a, b, c (m, 3) float64. Voronoi regions of the triangle (Ericson, Real-Time Collision
    Detection); a degenerate triangle gets its nearest corner.
    """
    ab, ac, aq = b - a, c - a, q - a
    bq, cq = q - b, q - c
    d1, d2 = np.einsum("ij,ij->i", ab, aq), np.einsum("ij,ij->i", ac, aq)
    d3, d4 = np.einsum("ij,ij->i", ab, bq), np.einsum("ij,ij->i", ac, bq)
    d5, d6 = np.einsum("ij,ij->i", ab, cq), np.einsum("ij,ij->i", ac, cq)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    out = np.empty((len(q), 3), d1.dtype)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / (va + vb + vc)
        out[:, 0], out[:, 1], out[:, 2] = 1.0 - (vb + vc) * inv, vb * inv, vc * inv  # the face
        # the other regions in reverse order of precedence: the first that holds is written last
        m = (va <= 0) & (d4 >= d3) & (d5 >= d6)  # edge bc
        t = (d4[m] - d3[m]) / ((d4[m] - d3[m]) + (d5[m] - d6[m]))
        out[m, 0], out[m, 1], out[m, 2] = 0.0, 1.0 - t, t
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)  # edge ac
        t = d2[m] / (d2[m] - d6[m])
        out[m, 0], out[m, 1], out[m, 2] = 1.0 - t, 0.0, t
        out[(d6 >= 0) & (d5 <= d6)] = (0.0, 0.0, 1.0)  # corner c
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)  # edge ab
        t = d1[m] / (d1[m] - d3[m])
        out[m, 0], out[m, 1], out[m, 2] = 1.0 - t, t, 0.0
        out[(d3 >= 0) & (d4 <= d3)] = (0.0, 1.0, 0.0)  # corner b
        out[(d1 <= 0) & (d2 <= 0)] = (1.0, 0.0, 0.0)  # corner a
    bad = ~np.all(np.isfinite(out), axis=1)
    if bad.any():
        corner = np.argmin(np.stack([np.einsum("ij,ij->i", d, d) for d in (aq, bq, cq)], 1)[bad],
                           axis=1)
        out[bad] = np.eye(3)[corner]
    return out


def _start_reach(corners: np.ndarray, extent: float) -> float:
    """First search radius: REACH typical triangle sizes, which most vertex errors are below."""
    sides = corners.max(axis=1) - corners.min(axis=1)
    return max(REACH * float(np.median(sides.max(axis=1))), extent * 1e-4)


def _registrations(corners: np.ndarray, reach: float) -> int:
    """How many cells `_grid_pass` registers the triangles in, for cells `reach` wide."""
    span = np.floor((np.ptp(corners, axis=1) + 2 * reach) / reach) + 2
    return int(span.prod(axis=1).sum())


def _grid_pass(points: np.ndarray, corners: np.ndarray, lo: np.ndarray, reach: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """(m,) distance to the nearest triangle within `reach` of each point (or a farther
    triangle's distance, or inf, where none is that close), and that triangle (m,) (or -1)."""
    return _nearest(points, corners, *_cell_lists(points, corners, lo, reach))


def _cell_lists(points: np.ndarray, corners: np.ndarray, lo: np.ndarray, reach: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Triangles listed in each point's cell, as consecutive candidates (E,) int64 and their
    count per point (m,) int64: every triangle within `reach` of the point, and some farther.

    The cells are `reach` wide. Each triangle is registered in every cell its bounding box grown
    by `reach` touches, so the cell of a point lists every triangle within `reach` of it, once.
    """
    cmin = np.floor((corners.min(axis=1) - reach - lo) / reach).astype(np.int64) + 1
    cmax = np.floor((corners.max(axis=1) + reach - lo) / reach).astype(np.int64) + 1
    home = np.floor((points - lo) / reach).astype(np.int64) + 1
    dims = np.maximum(cmax.max(axis=0), home.max(axis=0)) + 2
    span = cmax - cmin + 1
    # every cell of each triangle's box, triangle by triangle and x, y, z within: planes of
    # fixed x, then rows of fixed (x, y), then their cells (no division per entry)
    owner, x = _runs(span[:, 0])
    plane = _key(cmin, dims)[owner] + x * (dims[1] * dims[2])
    row_of, y = _runs(span[owner, 1])
    row = plane[row_of] + y * dims[2]
    owner = owner[row_of]
    cell_of, z = _runs(span[owner, 2])
    keys = row[cell_of] + z
    tri = owner[cell_of]
    # only the cells some point is in are looked up: sort just their entries
    wanted = _key(home, dims)
    cells = np.unique(wanted)
    hit = cells[np.searchsorted(cells, keys).clip(max=len(cells) - 1)] == keys
    keys, tri = keys[hit], tri[hit]
    order = np.argsort(keys, kind="stable")
    keys, tri = keys[order], tri[order]
    start = np.searchsorted(keys, wanted, "left")
    counts = np.searchsorted(keys, wanted, "right") - start
    first = np.repeat(start - (np.cumsum(counts) - counts), counts)
    return tri[first + np.arange(counts.sum())], counts


def near_triangles(points: np.ndarray, corners: np.ndarray, nearest: np.ndarray, margin: float,
                   most: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangles (T, 3, 3) nearly as close to each point (m, 3) as its nearest: within
    nearest (m,) + margin, at most `most` per point, the nearest first.

    Returns (E,) int64 point, (E,) int64 triangle and (E,) float64 distance, sorted by point and
    then distance. A point's nearest triangle is always among its own (ties in any order).
    """
    none = np.zeros(0, np.int64)
    if not len(points) or not len(corners):
        return none, none, np.zeros(0)
    lo = np.minimum(points.min(axis=0), corners.reshape(-1, 3).min(axis=0))
    hi = np.maximum(points.max(axis=0), corners.reshape(-1, 3).max(axis=0))
    extent = float(np.linalg.norm(hi - lo)) or 1.0
    wanted = np.asarray(nearest, np.float64) + margin
    reach = max(_start_reach(corners, extent), 2.0 * margin)
    todo = np.flatnonzero(np.isfinite(wanted) & np.all(np.isfinite(points), axis=1))
    found = [(none, none, np.zeros(0))]
    while len(todo):
        while reach < extent and _registrations(corners, reach) > MAX_CELL_ENTRIES:
            reach *= GRID_GROWTH
        here = todo if reach >= extent else todo[wanted[todo] <= reach]
        if len(here) and reach >= extent:
            # every triangle is a candidate of every point left, a block of points at a time
            block = max(1, PAIR_CHUNK // len(corners))
            for s in range(0, len(here), block):
                part = here[s:s + block]
                found.append(_within(points, corners, part, np.tile(np.arange(len(corners)),
                                                                    len(part)),
                                     np.full(len(part), len(corners)), wanted, most))
        elif len(here):
            tri, counts = _cell_lists(points[here], corners, lo, reach)
            found.append(_within(points, corners, here, tri, counts, wanted, most))
        todo = todo[wanted[todo] > reach] if reach < extent else todo[:0]
        reach *= GRID_GROWTH
    owner, tri, dist = (np.concatenate([f[k] for f in found]) for k in range(3))
    order = np.lexsort((dist, owner))
    return owner[order], tri[order], dist[order]


def _within(points: np.ndarray, corners: np.ndarray, here: np.ndarray, tri: np.ndarray,
            counts: np.ndarray, wanted: np.ndarray, most: int) -> tuple:
    """The candidates of points `here` closer than `wanted`, at most `most` per point."""
    owner = np.repeat(here, counts)
    out_owner, out_tri, out_dist = [owner[:0]], [tri[:0]], [np.zeros(0)]
    box_lo, box_hi = corners.min(axis=1), corners.max(axis=1)
    for s in range(0, len(owner), PAIR_CHUNK):
        q, t = owner[s:s + PAIR_CHUNK], tri[s:s + PAIR_CHUNK]
        p = points[q]
        gap = np.maximum(np.maximum(box_lo[t] - p, p - box_hi[t]), 0.0)
        keep = np.einsum("ij,ij->i", gap, gap) <= wanted[q] ** 2
        q, t = q[keep], t[keep]
        c = corners[t]
        d = point_triangle_distance(points[q], c[:, 0], c[:, 1], c[:, 2])
        keep = d <= wanted[q]
        out_owner.append(q[keep])
        out_tri.append(t[keep])
        out_dist.append(d[keep])
    owner, tri, dist = (np.concatenate(x) for x in (out_owner, out_tri, out_dist))
    order = np.lexsort((dist, owner))
    owner, tri, dist = owner[order], tri[order], dist[order]
    starts = np.flatnonzero(np.concatenate([[True], owner[1:] != owner[:-1]])) if len(owner) \
        else np.zeros(0, np.int64)
    rank = np.arange(len(owner)) - np.repeat(starts, np.diff(np.append(starts, len(owner))))
    keep = rank < most
    return owner[keep], tri[keep], dist[keep]


def _runs(lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For runs of the given lengths laid end to end: each element's run (E,) int64 and its
    position in it (E,) int64."""
    run = np.repeat(np.arange(len(lengths)), lengths)
    return run, np.arange(len(run)) - np.repeat(np.cumsum(lengths) - lengths, lengths)


def _key(ijk: np.ndarray, dims: np.ndarray) -> np.ndarray:
    return (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]


def _brute_force(points: np.ndarray, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m,) distance from each point to the nearest of all triangles, and that triangle (m,),
    a block of points at a time."""
    block = max(1, PAIR_CHUNK // len(corners))
    every = np.arange(len(corners))
    out = [_nearest(points[s:s + block], corners, np.tile(every, len(points[s:s + block])),
                    np.full(len(points[s:s + block]), len(corners)))
           for s in range(0, len(points), block)]
    return np.concatenate([d for d, _ in out]), np.concatenate([t for _, t in out])


def _nearest(points: np.ndarray, corners: np.ndarray, candidates: np.ndarray,
             counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m,) smallest distance from point i to its `counts[i]` consecutive `candidates`
    (inf for a point without candidates), and the candidate reaching it (m,) (-1 for none).

    Cheap bounds go first: the distance to a triangle's centroid bounds each point's answer
    from above, the distance to a triangle's bounding box bounds each pair from below, and only
    pairs that can still win get the exact point-triangle test.
    """
    m = len(points)
    owner = np.repeat(np.arange(m), counts)
    box_lo, box_hi = corners.min(axis=1), corners.max(axis=1)
    centroid = corners.mean(axis=1)
    best = np.full(m, np.inf)
    which = np.full(m, -1, np.int64)
    for s in range(0, len(owner), PAIR_CHUNK):
        q, t = owner[s:s + PAIR_CHUNK], candidates[s:s + PAIR_CHUNK]
        p = points[q]
        upper = np.full(m, np.inf)
        _group_min(upper, None, q, np.linalg.norm(p - centroid[t], axis=1), t)
        gap = np.maximum(np.maximum(box_lo[t] - p, p - box_hi[t]), 0.0)
        keep = np.einsum("ij,ij->i", gap, gap) <= np.minimum(upper, best)[q] ** 2
        q, t = q[keep], t[keep]
        c = corners[t]
        d = point_triangle_distance(points[q], c[:, 0], c[:, 1], c[:, 2])
        _group_min(best, which, q, d, t)
    return best, which


def _group_min(out: np.ndarray, which: np.ndarray | None, owner: np.ndarray, values: np.ndarray,
               labels: np.ndarray) -> None:
    """out[i] = min(out[i], values where owner == i), for `owner` sorted ascending; `which[i]`
    (when given) takes the label of the value that won."""
    if not len(owner):
        return
    starts = np.flatnonzero(np.concatenate([[True], owner[1:] != owner[:-1]]))
    ids = owner[starts]
    low = np.minimum.reduceat(values, starts)
    if which is not None:
        # first position in each run holding the run's minimum
        sizes = np.diff(np.append(starts, len(owner)))
        at = np.where(values == np.repeat(low, sizes), np.arange(len(owner)), len(owner))
        first = np.minimum.reduceat(at, starts)
        first = np.where(first < len(owner), first, starts)  # a run of NaN: any of it
        better = low < out[ids]
        which[ids[better]] = labels[first[better]]
    out[ids] = np.minimum(out[ids], low)
