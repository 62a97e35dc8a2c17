"""The error model: how far a LOD's posed surface is from the original's, in both directions.

A correspondence between the two surfaces is fixed once, in the bind pose, and followed through
every pose:

- every original vertex (used by a triangle, or kept by the LOD) goes to a point of the LOD
  surface: the LOD vertex it was kept as, else the closest point of the LOD's triangles;
- sample points of the LOD's triangles (centroids and edge midpoints) go to the closest point of
  the original surface. Samples of a triangle or an edge whose corners the LOD kept as they were
  (an original triangle or edge) are left out: they can never be farther from their original
  point than the kept corners around them, which the vertices already measure.

Each point is stored as a triangle's corners and barycentric weights, so a posed point is the
same blend of the posed corners. The deviation at one time is the largest distance between
corresponding points. Skinning is linear in the joint matrices, so a pair of corresponding
points is also one fixed row over the matrices of both skins (`pair_rows`): its distance at
every frame of a chunk is the norm of one row of a matrix product (`maxima`), with no posed
vertex stored, and a pair that both skins move alike has no row at all. Because kept
vertices correspond to themselves, a LOD that only changes the skin measures exactly its vertex
displacement. Following a bind-pose correspondence can over-estimate where a pose folds the
surface (the closest point changes, the correspondence does not); it never under-estimates the
distance of an original vertex from the LOD surface.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skellod_cli.ops import skinning, surface

CHUNK_VALUES = 1_000_000  # posed coordinates gathered at once (points x 3 x frames): cache-sized
FRAMES = 64               # frames per product of `maxima`: a block's result stays in cache
BATCH_VALUES = 262_144    # products reduced at once by `maxima` (rows x 3 x frames): 1 MB
KEPT, DROPPED, SAMPLE = 0, 1, 2  # kinds of measured point, as reported in `Deviation.kind`
# Closest points nearly tied in the bind pose (within this many typical triangle sizes, at most
# this many triangles) are settled by the poses `correspond` is given: on a crease or where two
# parts touch, the closest triangle of the bind pose can belong to a part that moves away.
STEADY_MARGIN = 0.5
STEADY_CANDIDATES = 8
STEADY_CHUNK = 262_144  # candidate points posed at once (candidates x poses)


@dataclass(frozen=True)
class Correspondence:
    """Bind-pose correspondence between an original mesh (V vertices) and a LOD (W vertices).

    kept            (K,) int64    original vertices the LOD kept
    kept_lod        (K,) int64    the LOD vertex each of them is
    dropped         (D,) int64    original vertices the LOD dropped
    dropped_corners (D, 3) int64  LOD triangle (LOD vertex indices) holding each one's match
    dropped_weights (D, 3) float64 barycentric weights of the match on that triangle
    sample_lod      (S, 3) int64  LOD vertices of each sample point's triangle (or edge)
    sample_lod_weights (S, 3) float64
    sample_src      (S, 3) int64  original triangle holding each sample's match
    sample_src_weights (S, 3) float64
    bind_error      float         largest distance between corresponding points in the bind pose
    """

    kept: np.ndarray
    kept_lod: np.ndarray
    dropped: np.ndarray
    dropped_corners: np.ndarray
    dropped_weights: np.ndarray
    sample_lod: np.ndarray
    sample_lod_weights: np.ndarray
    sample_src: np.ndarray
    sample_src_weights: np.ndarray
    bind_error: float

    @property
    def points(self) -> int:
        """How many point pairs are measured per frame."""
        return len(self.kept) + len(self.dropped) + len(self.sample_lod)


@dataclass(frozen=True)
class Deviation:
    """Per frame, the largest distance between corresponding points and where it is.

    error     (T,) float64   the distance, in the positions' units
    kind      (T,) int8      KEPT or DROPPED (an original vertex) or SAMPLE (a LOD point)
    vertex    (T,) int64     the original vertex at (or nearest, for a sample) the worst point
    point     (T, 3) float64 the worst point on the posed original surface
    direction (T, 3) float64 unit vector from there to its LOD point (zero where error is 0)
    """

    error: np.ndarray
    kind: np.ndarray
    vertex: np.ndarray
    point: np.ndarray
    direction: np.ndarray


@dataclass
class Match:
    """What a correspondence takes from the bind pose alone: its points, their closest points
    and, looked up on first use, the triangles nearly as close (`near`). Skinned nodes that draw
    one mesh share it; `settle` gives each its correspondence in its own poses."""

    src: np.ndarray            # (V, 3) float64 original positions
    src_tris: np.ndarray       # (F, 3) int64
    lod: np.ndarray            # (W, 3) float64 LOD positions
    lod_tris: np.ndarray       # (G, 3) int64
    source: np.ndarray | None  # (W,) int64 original vertex of each LOD vertex, or None
    kept: np.ndarray           # kept, kept_lod, dropped, s_lod, s_lod_w: as in Correspondence
    kept_lod: np.ndarray
    dropped: np.ndarray
    d_closest: tuple           # corners (D, 3), weights (D, 3), distance (D,) on the LOD
    s_lod: np.ndarray
    s_lod_w: np.ndarray
    s_points: np.ndarray       # (S, 3) the LOD samples in the bind pose
    s_closest: tuple           # corners (S, 3), weights (S, 3), distance (S,) on the original
    kept_error: float
    near: dict | None = None   # "dropped" / "samples" -> `_near` of those points

    def nearly_closest(self, which: str) -> tuple | None:
        """`_near` of the dropped vertices ("dropped") or of the samples ("samples")."""
        if self.near is None:
            self.near = {}
        if which not in self.near:
            if which == "dropped":
                self.near[which] = _near(self.src[self.dropped], self.d_closest[2], self.lod,
                                         self.lod_tris)
            else:
                self.near[which] = _near(self.s_points, self.s_closest[2], self.src,
                                         self.src_tris)
        return self.near[which]


def correspond(src_positions: np.ndarray, src_triangles: np.ndarray, lod_positions: np.ndarray,
               lod_triangles: np.ndarray, lod_source: np.ndarray | None = None,
               poses: np.ndarray | None = None) -> Correspondence:
    """Fix the correspondence between an original mesh and its LOD in the bind pose.

    src_positions (V, 3) float, src_triangles (F, 3) int, lod_positions (W, 3) float,
    lod_triangles (G, 3) int; lod_source (W,) int64 gives the original vertex each LOD vertex is
    a copy of (None: nothing is known, every point is matched by distance alone).
    poses (P, V, 3) float: the original's vertices in a few poses (the LOD's posed as their
    sources). With them, a point whose closest point is nearly tied between triangles (within
    STEADY_MARGIN triangle sizes) takes the one that stays nearest through those poses: a
    triangle that only passes close in the bind pose would over-estimate every other pose.
    `match` and `settle` are the two halves, for meshes drawn by several nodes.
    """
    return settle(match(src_positions, src_triangles, lod_positions, lod_triangles, lod_source),
                  poses)


def match(src_positions: np.ndarray, src_triangles: np.ndarray, lod_positions: np.ndarray,
          lod_triangles: np.ndarray, lod_source: np.ndarray | None = None) -> Match:
    """The bind-pose half of `correspond` (same arguments but the poses)."""
    src = np.asarray(src_positions, np.float64).reshape(-1, 3)
    lod = np.asarray(lod_positions, np.float64).reshape(-1, 3)
    src_tris = np.asarray(src_triangles, np.int64).reshape(-1, 3)
    lod_tris = np.asarray(lod_triangles, np.int64).reshape(-1, 3)
    _check_indices(src_tris, len(src), "src_triangles")
    _check_indices(lod_tris, len(lod), "lod_triangles")
    # (1) Kept vertices are themselves; an original vertex kept twice takes either copy.
    source = None
    if lod_source is not None:
        source = np.asarray(lod_source, np.int64).reshape(-1)
        if len(source) != len(lod):
            raise ValueError(f"lod_source has {len(source)} entries for {len(lod)} LOD vertices")
        _check_indices(source, len(src), "lod_source")
    as_lod = np.full(len(src), -1, np.int64)
    if source is not None:
        as_lod[source[::-1]] = np.arange(len(source))[::-1]  # the first copy wins
    used = np.zeros(len(src), bool)
    used[src_tris.ravel()] = True
    used |= as_lod >= 0
    kept = np.flatnonzero(used & (as_lod >= 0))
    dropped = np.flatnonzero(used & (as_lod < 0))
    # (2) Dropped vertices: the closest point of the LOD surface.
    if len(dropped) and not len(lod_tris):
        raise ValueError("the LOD has no triangles for the original vertices it dropped")
    d_closest = _closest(src[dropped], lod, lod_tris)
    # (3) LOD samples that are not on an original triangle or edge: the closest original point.
    s_lod, s_lod_w = _samples(lod_tris, source, src_tris)
    s_points = np.einsum("sk,skj->sj", s_lod_w, lod[s_lod]) if len(s_lod) else np.zeros((0, 3))
    if len(s_lod) and not len(src_tris):
        raise ValueError("the original has no triangles to match the LOD's triangles on")
    s_closest = _closest(s_points, src, src_tris)
    kept_error = float(np.linalg.norm(src[kept] - lod[as_lod[kept]], axis=1).max(initial=0.0))
    return Match(src=src, src_tris=src_tris, lod=lod, lod_tris=lod_tris, source=source,
                 kept=kept, kept_lod=as_lod[kept], dropped=dropped, d_closest=d_closest,
                 s_lod=s_lod, s_lod_w=s_lod_w, s_points=s_points, s_closest=s_closest,
                 kept_error=kept_error)


def settle(m: Match, poses: np.ndarray | None = None) -> Correspondence:
    """The correspondence of `m` with its near ties settled in `poses` (see `correspond`)."""
    d_corners, d_weights, d_dist = m.d_closest
    s_src, s_src_w, s_dist = m.s_closest
    # (4) Near ties: the triangle that stays nearest in the given poses.
    if poses is not None and m.source is not None and len(poses):
        posed = np.asarray(poses)
        if posed.shape[1:] != (len(m.src), 3):
            raise ValueError(f"poses hold {posed.shape[1:]} positions for {len(m.src)} vertices")
        on_lod = posed[:, m.source]
        d_corners, d_weights, d_dist = _steadiest(
            m.nearly_closest("dropped"), d_dist, m.lod_tris, posed[:, m.dropped], on_lod,
            (d_corners, d_weights))
        s_posed = (np.einsum("sk,pskj->psj", m.s_lod_w, on_lod[:, m.s_lod]) if len(m.s_lod)
                   else np.zeros((len(posed), 0, 3)))
        s_src, s_src_w, s_dist = _steadiest(m.nearly_closest("samples"), s_dist, m.src_tris,
                                            s_posed, posed, (s_src, s_src_w))
    bind = max(float(d_dist.max(initial=0.0)), float(s_dist.max(initial=0.0)))
    return Correspondence(
        kept=m.kept, kept_lod=m.kept_lod, dropped=m.dropped, dropped_corners=d_corners,
        dropped_weights=d_weights, sample_lod=m.s_lod, sample_lod_weights=m.s_lod_w,
        sample_src=s_src, sample_src_weights=s_src_w, bind_error=max(bind, m.kept_error))


def _check_indices(index: np.ndarray, count: int, what: str) -> None:
    if index.size and (index.min() < 0 or index.max() >= count):
        raise ValueError(f"{what} indexes past the {count} vertices")


def _closest(points: np.ndarray, positions: np.ndarray, triangles: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest point of the surface (positions, triangles) to each point (m, 3): its triangle's
    corners (m, 3) int64, barycentric weights (m, 3) float64 and distance (m,) float64."""
    if not len(points):
        return np.zeros((0, 3), np.int64), np.zeros((0, 3)), np.zeros(0)
    corners = positions[triangles]
    dist, which = surface.nearest_triangles(points, corners)
    c = corners[which]
    weights = surface.closest_barycentric(points, c[:, 0], c[:, 1], c[:, 2])
    return triangles[which], weights, dist


def _near(points: np.ndarray, nearest: np.ndarray, positions: np.ndarray, triangles: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """The triangles within STEADY_MARGIN triangle sizes of each point's closest one (at most
    STEADY_CANDIDATES), points (m, 3) and nearest (m,) in the bind pose: (E,) point, (E,)
    triangle, (E,) distance and (E, 3) weights of the closest point on it, sorted by point and
    distance; None where there is nothing to settle."""
    if not len(points) or not len(triangles):
        return None
    corners = positions[triangles]
    sides = corners.max(axis=1) - corners.min(axis=1)
    margin = STEADY_MARGIN * float(np.median(sides.max(axis=1)))
    owner, tri, dist = surface.near_triangles(points, corners, nearest, margin,
                                              STEADY_CANDIDATES)
    if not len(owner):
        return None
    c = corners[tri]
    return owner, tri, dist, surface.closest_barycentric(points[owner], c[:, 0], c[:, 1], c[:, 2])


def _steadiest(near: tuple | None, nearest: np.ndarray, triangles: np.ndarray,
               posed_points: np.ndarray, posed_positions: np.ndarray,
               closest: tuple[np.ndarray, np.ndarray]
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Among the bind pose's near triangles of each point (`_near`), the one whose closest point
    (fixed in the bind pose) stays nearest to the point on average over the poses: corners
    (m, 3) int64, weights (m, 3) float64 and bind distance (m,) float64, as `_closest` gives
    them. nearest (m,) the bind distances; posed_points (P, m, 3) and posed_positions (P, n, 3)
    the poses; `closest` the corners and weights of the closest points, kept where nothing is
    steadier."""
    corners_at, weights_at = closest
    if near is None:
        return corners_at, weights_at, nearest
    owner, tri, dist, weights = near
    starts = np.flatnonzero(np.concatenate([[True], owner[1:] != owner[:-1]]))
    sizes = np.diff(np.append(starts, len(owner)))
    # the mean distance over the poses, not the largest: a triangle that is a little off in
    # every pose would raise the floor of every frame
    mean = np.zeros(len(owner))
    poses = len(posed_points)
    step = max(1, STEADY_CHUNK // max(1, poses))
    for s in range(0, len(owner), step):
        e = slice(s, s + step)
        at, w, q = triangles[tri[e]], weights[e], owner[e]
        corner = posed_positions[:, at].astype(np.float64)  # (P, e, 3, 3)
        here = (w[None, :, 0, None] * corner[:, :, 0] + w[None, :, 1, None] * corner[:, :, 1]
                + w[None, :, 2, None] * corner[:, :, 2])
        d = np.linalg.norm(posed_points[:, q].astype(np.float64) - here, axis=2)
        mean[e] = (np.where(np.isnan(d), np.inf, d) / poses).sum(axis=0)
    low = np.minimum.reduceat(mean, starts)
    pick = np.minimum.reduceat(np.where(mean == np.repeat(low, sizes), np.arange(len(owner)),
                                        len(owner)), starts)
    found = np.isfinite(low) & (pick < len(owner))
    ids, pick = owner[starts[found]], pick[found]
    corners_at, weights_at, nearest = corners_at.copy(), weights_at.copy(), nearest.copy()
    corners_at[ids], weights_at[ids], nearest[ids] = triangles[tri[pick]], weights[pick], dist[pick]
    return corners_at, weights_at, nearest


def _samples(lod_tris: np.ndarray, source: np.ndarray | None, src_tris: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """Centroids and edge midpoints of the LOD's triangles, as corners (S, 3) and weights (S, 3),
    leaving out those of triangles and edges the original has too (same source vertices)."""
    if not len(lod_tris):
        return np.zeros((0, 3), np.int64), np.zeros((0, 3))
    edges = np.unique(np.sort(lod_tris[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    tris = lod_tris
    if source is not None:
        tris = tris[~_rows_in(np.sort(source[tris], axis=1), np.sort(src_tris, axis=1))]
        src_edges = np.sort(src_tris[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        edges = edges[~_rows_in(np.sort(source[edges], axis=1), src_edges)]
    corners = np.concatenate([tris, np.concatenate([edges, edges[:, :1]], axis=1)])
    weights = np.concatenate([np.full((len(tris), 3), 1.0 / 3.0),
                              np.tile([0.5, 0.5, 0.0], (len(edges), 1))])
    return corners.astype(np.int64), weights


def _rows_in(rows: np.ndarray, table: np.ndarray) -> np.ndarray:
    """(n,) bool: whether each row of `rows` (n, k) int is a row of `table` (m, k)."""
    if not len(rows) or not len(table):
        return np.zeros(len(rows), bool)
    _, inverse = np.unique(np.concatenate([rows, table]), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    return np.isin(inverse[:len(rows)], inverse[len(rows):])


def on_source(corr: Correspondence, lod_source: np.ndarray) -> Correspondence:
    """The same correspondence with each LOD vertex replaced by the original vertex it copies.

    Posed on both sides by the original's skin it measures the mesh alone; kept vertices are
    left out, as they would measure zero.
    """
    source = np.asarray(lod_source, np.int64)
    none = np.zeros(0, np.int64)
    return Correspondence(
        kept=none, kept_lod=none, dropped=corr.dropped,
        dropped_corners=source[corr.dropped_corners], dropped_weights=corr.dropped_weights,
        sample_lod=source[corr.sample_lod], sample_lod_weights=corr.sample_lod_weights,
        sample_src=corr.sample_src, sample_src_weights=corr.sample_src_weights,
        bind_error=corr.bind_error)


def identity(vertices: np.ndarray) -> Correspondence:
    """Each of `vertices` (K,) int64 kept as itself: the displacement of those vertices."""
    vertices = np.asarray(vertices, np.int64)
    none, no_corners, no_weights = np.zeros(0, np.int64), np.zeros((0, 3), np.int64), np.zeros((0, 3))
    return Correspondence(kept=vertices, kept_lod=vertices, dropped=none,
                          dropped_corners=no_corners, dropped_weights=no_weights,
                          sample_lod=no_corners, sample_lod_weights=no_weights,
                          sample_src=no_corners, sample_src_weights=no_weights, bind_error=0.0)


def deviation(corr: Correspondence, src_posed: np.ndarray, lod_posed: np.ndarray) -> Deviation:
    """The largest distance between corresponding points at each frame, and where it is.

    src_posed (T, V, 3) and lod_posed (T, W, 3) float: the original and the LOD vertices posed
    at the same T times. See `deviation_planar` for arrays laid out (V, 3, T), as verify does.
    """
    src_posed, lod_posed = np.asarray(src_posed), np.asarray(lod_posed)
    if src_posed.ndim != 3 or lod_posed.ndim != 3 or len(src_posed) != len(lod_posed):
        raise ValueError("src_posed and lod_posed must be (T, V, 3) and (T, W, 3) at the same T")
    return deviation_planar(corr, np.ascontiguousarray(src_posed.transpose(1, 2, 0)),
                            np.ascontiguousarray(lod_posed.transpose(1, 2, 0)))


def deviation_planar(corr: Correspondence, src_posed: np.ndarray, lod_posed: np.ndarray
                     ) -> Deviation:
    """`deviation` for src_posed (V, 3, T) and lod_posed (W, 3, T) float (float32 halves the
    memory traffic): a vertex's frames are contiguous per coordinate, so following a
    correspondence gathers whole rows and distances are plain vector arithmetic. Frames are
    measured a few at a time, so the temporaries stay in the processor's cache."""
    return deviations_planar(corr, src_posed, [lod_posed])[0]


def deviations_planar(corr: Correspondence, src_posed: np.ndarray, lods: list[np.ndarray]
                      ) -> list[Deviation]:
    """`deviation_planar` of one original against several posings of the same LOD vertices
    (each (W, 3, T)): the original's side of every correspondence is gathered once."""
    frames = src_posed.shape[2] if src_posed.ndim == 3 else -1
    for lod in lods:
        if (src_posed.ndim != 3 or lod.ndim != 3 or src_posed.shape[1:] != lod.shape[1:]
                or src_posed.shape[1] != 3):
            raise ValueError("src_posed and lod_posed must be (V, 3, T) and (W, 3, T) at the "
                             "same T")
    worst = [_Worst(frames) for _ in lods]
    sample_vertex = (corr.sample_src[np.arange(len(corr.sample_src)),
                                     np.argmax(corr.sample_src_weights, axis=1)]
                     if len(corr.sample_src) else np.zeros(0, np.int64))
    step = max(1, CHUNK_VALUES // max(1, 3 * corr.points))
    for start in range(0, frames, step):
        t = slice(start, min(frames, start + step))
        # gathering rows of a contiguous array copies whole rows; of a strided view, element-wise
        src = np.ascontiguousarray(src_posed[:, :, t])
        chunk = [np.ascontiguousarray(lod[:, :, t]) for lod in lods]
        for k, names in ((KEPT, corr.kept), (DROPPED, corr.dropped), (SAMPLE, sample_vertex)):
            if not len(names):
                continue
            a = _original_side(k, corr, src)
            for lod, into in zip(chunk, worst):
                into.fold(k, names, a, _lod_side(k, corr, lod) - a, t.start)
    return [w.result() for w in worst]


def displacements_planar(src_posed: np.ndarray, moved: np.ndarray, groups: list[np.ndarray]
                         ) -> list[Deviation]:
    """For each group of vertices (K,) int64, the largest distance between src_posed and moved
    (both (V, 3, T), the same vertices posed twice) at each frame: one pass over every vertex."""
    if src_posed.shape != moved.shape or src_posed.ndim != 3:
        raise ValueError("src_posed and moved must both be (V, 3, T)")
    frames = src_posed.shape[2]
    worst = [_Worst(frames) for _ in groups]
    diff = moved - src_posed
    d2 = diff[:, 0] * diff[:, 0]
    d2 += diff[:, 1] * diff[:, 1]
    d2 += diff[:, 2] * diff[:, 2]
    for rows, into in zip(groups, worst):
        if len(rows):
            into.fold_distances(KEPT, rows, _take(d2, rows), src_posed, diff, 0)
    return [w.result() for w in worst]


class _Worst:
    """The per-frame maxima of a Deviation, folded in a part at a time."""

    def __init__(self, frames: int):
        self.error = np.zeros(frames)
        self.kind = np.zeros(frames, np.int8)
        self.vertex = np.zeros(frames, np.int64)
        self.point = np.zeros((frames, 3))
        self.direction = np.zeros((frames, 3))

    def fold(self, k: int, names: np.ndarray, a: np.ndarray, diff: np.ndarray, first: int):
        """Points a (m, 3, t) of kind k named `names` (m,), off by diff (m, 3, t) from their
        LOD points, at frames first .. first + t."""
        d2 = diff[:, 0] * diff[:, 0]
        d2 += diff[:, 1] * diff[:, 1]
        d2 += diff[:, 2] * diff[:, 2]
        self.fold_distances(k, np.arange(len(names)), d2, a, diff, first, names)

    def fold_distances(self, k: int, rows: np.ndarray, d2: np.ndarray, a: np.ndarray,
                       diff: np.ndarray, first: int, names: np.ndarray | None = None):
        """d2 (m, t): squared distances of a[rows] (a (n, 3, t), diff the same shape)."""
        top = d2.max(axis=0).astype(np.float64)
        frame = np.arange(first, first + d2.shape[1])
        better = (np.sqrt(top) > self.error[frame]) | np.isnan(top)
        if not better.any():
            return
        cols = np.flatnonzero(better)
        sub = d2[:, cols]
        w = rows[np.argmax(np.where(np.isnan(sub), np.inf, sub), axis=0)]
        f = frame[cols]
        worst = np.sqrt(top[cols])
        self.error[f] = np.where(np.isnan(worst), np.inf, worst)
        self.kind[f] = k
        self.vertex[f] = w if names is None else names[w]
        self.point[f] = a[w, :, cols]
        step = diff[w, :, cols].astype(np.float64)
        length = np.linalg.norm(step, axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            self.direction[f] = np.where(length > 0, step / length, 0.0)

    def result(self) -> Deviation:
        return Deviation(error=self.error, kind=self.kind, vertex=self.vertex, point=self.point,
                         direction=self.direction)


def _original_side(kind: int, corr: Correspondence, src: np.ndarray) -> np.ndarray:
    """The posed original points (m, 3, T) of one kind of correspondence."""
    if kind == KEPT:
        return _take(src, corr.kept)
    if kind == DROPPED:
        return _take(src, corr.dropped)
    return _blend(src, corr.sample_src, corr.sample_src_weights)


def _lod_side(kind: int, corr: Correspondence, lod: np.ndarray) -> np.ndarray:
    """The posed LOD points (m, 3, T) the original points of one kind correspond to."""
    if kind == KEPT:
        return _take(lod, corr.kept_lod)
    if kind == DROPPED:
        return _blend(lod, corr.dropped_corners, corr.dropped_weights)
    return _blend(lod, corr.sample_lod, corr.sample_lod_weights)


def _take(posed: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """posed[rows], without a copy when rows are all of them in order."""
    if len(rows) == len(posed) and (not len(rows) or (rows[0] == 0 and rows[-1] == len(rows) - 1
                                                      and np.all(np.diff(rows) == 1))):
        return posed
    return posed[rows]


def _blend(posed: np.ndarray, corners: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(m, 3, T): posed (n, 3, T) points blended at corners (m, 3) with weights (m, 3).

    Corners of weight 0 are skipped: edge midpoints have one, closest points on an edge too.
    """
    w = weights.astype(posed.dtype)[:, :, None, None]
    out = np.take(posed, corners[:, 0], axis=0)
    out *= w[:, 0]
    part = np.empty_like(out)
    for k in (1, 2):
        live = np.flatnonzero(weights[:, k] != 0)
        if not len(live):
            continue
        if live[-1] - live[0] + 1 == len(live):  # a run, as the edge midpoints after centroids
            rows = slice(int(live[0]), int(live[-1]) + 1)
            np.take(posed, corners[rows, k], axis=0, out=part[:len(live)])
            part[:len(live)] *= w[rows, k]
            out[rows] += part[:len(live)]
        else:
            chosen = np.take(posed, corners[live, k], axis=0)
            chosen *= w[live, k]
            out[live] += chosen
    return out


# --- pairs as fixed rows over the joint matrices ----------------------------------------------


@dataclass(frozen=True)
class PairRows:
    """Point pairs as difference rows (original side minus LOD side, see `skinning.Rows`).

    rows: the (R) differences; kind (R,) int8, vertex (R,) int64 as in `Deviation`; corners
    (R, 3) int64 and weights (R, 3) float64: the original-side point of each pair, a blend of
    original vertices.
    """

    rows: skinning.Rows
    kind: np.ndarray
    vertex: np.ndarray
    corners: np.ndarray
    weights: np.ndarray


def pair_rows(corr: Correspondence, original: skinning.Side, lod: skinning.Side,
              center: np.ndarray) -> PairRows:
    """Every pair of `corr` (kept, dropped, sample) as a row: the original point posed by
    `original` minus its LOD point posed by `lod` (a Side over the LOD's vertices, or over the
    original's for a correspondence of `on_source`); positions relative to center (3,)."""
    sample_vertex = (corr.sample_src[np.arange(len(corr.sample_src)),
                                     np.argmax(corr.sample_src_weights, axis=1)]
                     if len(corr.sample_src) else np.zeros(0, np.int64))
    one = np.zeros((0, 3))
    kept = _pad(corr.kept[:, None], np.ones((len(corr.kept), 1)))
    dropped = _pad(corr.dropped[:, None], np.ones((len(corr.dropped), 1)))
    src_corners = np.concatenate([kept[0], dropped[0], corr.sample_src.reshape(-1, 3)])
    src_weights = np.concatenate([kept[1], dropped[1], corr.sample_src_weights.reshape(-1, 3)
                                  if len(corr.sample_src) else one])
    lod_kept = _pad(corr.kept_lod[:, None], np.ones((len(corr.kept), 1)))
    lod_corners = np.concatenate([lod_kept[0], corr.dropped_corners.reshape(-1, 3),
                                  corr.sample_lod.reshape(-1, 3)])
    lod_weights = np.concatenate([lod_kept[1], corr.dropped_weights.reshape(-1, 3),
                                  corr.sample_lod_weights.reshape(-1, 3)])
    rows = skinning.difference(skinning.point_rows(original, src_corners, src_weights, center),
                               skinning.point_rows(lod, lod_corners, lod_weights, center))
    kind = np.repeat(np.array([KEPT, DROPPED, SAMPLE], np.int8),
                     [len(corr.kept), len(corr.dropped), len(corr.sample_lod)])
    return PairRows(rows=rows, kind=kind,
                    vertex=np.concatenate([corr.kept, corr.dropped, sample_vertex]),
                    corners=src_corners, weights=src_weights)


def displacement_rows(vertices: np.ndarray, original: skinning.Side, moved: skinning.Side,
                      center: np.ndarray) -> PairRows:
    """Each of `vertices` (K,) int64 posed by `original` minus the same vertex posed by
    `moved` (the same vertices, another skin), as rows; positions relative to center (3,)."""
    corners, weights = _pad(np.asarray(vertices, np.int64)[:, None], np.ones((len(vertices), 1)))
    rows = skinning.difference(skinning.point_rows(original, corners, weights, center),
                               skinning.point_rows(moved, corners, weights, center))
    return PairRows(rows=rows, kind=np.full(len(vertices), KEPT, np.int8),
                    vertex=np.asarray(vertices, np.int64), corners=corners, weights=weights)


def _pad(corners: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m, 1) corners and weights widened to (m, 3) with corners of weight 0."""
    m = len(corners)
    return (np.concatenate([corners, np.repeat(corners, 2, axis=1)], axis=1).reshape(m, 3),
            np.concatenate([weights, np.zeros((m, 2))], axis=1))


def maxima(layout: skinning.Prepared, block_group: np.ndarray, groups: int, m: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """Per group and frame, the largest norm of a laid-out row times M, and the block holding it.

    layout and block_group (B,) from `skinning.prepare_rows`; m (4C, 3T) from `skinning.stack`.
    Returns distances (groups, T) float64 (NaN counts as infinite) and blocks (groups, T) int64
    (-1 where no row is larger than 0). Frames are measured FRAMES at a time, and the products
    of consecutive blocks (BATCH_VALUES at most) are reduced together, so they stay in cache
    and nothing of the size of rows x frames is kept.
    """
    frames = m.shape[1] // 3
    top = block_maxima(layout, m)
    best = np.zeros((groups, frames), np.float32)
    block = np.full((groups, frames), -1, np.int64)
    every = np.arange(frames)
    for g in range(groups):
        mine = np.flatnonzero(np.asarray(block_group) == g)
        if not len(mine):
            continue
        tops = top[mine]
        k = np.argmax(tops, axis=0)  # the first of equal blocks
        best[g] = tops[k, every]
        block[g] = np.where(best[g] > 0, mine[k], -1)
    return np.sqrt(best.astype(np.float64)), block


def block_maxima(layout: skinning.Prepared, m: np.ndarray) -> np.ndarray:
    """(B, T) float32: per block of `layout` and frame, the largest squared norm of a row times
    M (4C, 3T) (NaN as infinite).

    Blocks padded to the same rows are multiplied into one buffer (BATCH_VALUES at most) and
    reduced together, so the cost per block is one product.
    """
    frames = m.shape[1] // 3
    blocks = layout.blocks
    top = np.zeros((len(blocks), frames), np.float32)
    if not blocks:
        return top
    size = np.array([len(b[3]) for b in blocks], np.int64)
    by_size = np.argsort(size, kind="stable")
    runs = np.flatnonzero(np.diff(size[by_size])) + 1
    planes = m.reshape(len(m), 3, frames)
    buffer = np.empty(max(BATCH_VALUES, int(size.max()) * 3 * min(frames, FRAMES)), np.float32)
    norms = np.empty(len(buffer) // 3, np.float32)
    for start in range(0, frames, FRAMES):
        t = slice(start, min(frames, start + FRAMES))
        n = t.stop - t.start
        sub = np.ascontiguousarray(planes[:, :, t]).reshape(len(m), 3 * n)
        for same in np.split(by_size, runs):
            rows = int(size[same[0]])
            step = max(1, BATCH_VALUES // (rows * 3 * n))
            for first in range(0, len(same), step):
                batch = same[first:first + step]
                p = buffer[:len(batch) * rows * 3 * n].reshape(len(batch), rows, 3 * n)
                for into, b in zip(p, batch):
                    _, _, columns, x = blocks[b]
                    np.dot(x, sub.take(columns, axis=0), out=into)  # the calls cheapest per block
                np.square(p, out=p)
                d2 = norms[:len(batch) * rows * n].reshape(len(batch), rows, n)
                np.add(p[:, :, :n], p[:, :, n:2 * n], out=d2)
                d2 += p[:, :, 2 * n:]
                top[batch, t] = d2.max(axis=1)
    return np.where(np.isnan(top), np.float32(np.inf), top)


def worst_row(layout: skinning.Prepared, block: int, m: np.ndarray, frame: int
              ) -> tuple[int, np.ndarray]:
    """The row of `block` farthest at `frame` (its index in the rows laid out) and its
    difference (3,) float64 there; m (4C, 3T) from `skinning.stack`."""
    start, stop, rows, x = layout.blocks[block]
    frames = m.shape[1] // 3
    diff = (x[:stop - start].astype(np.float64) @ m[rows][:, frame::frames].astype(np.float64))
    d2 = np.einsum("ij,ij->i", diff, diff)
    w = int(np.argmax(np.where(np.isnan(d2), np.inf, d2)))
    return int(layout.order[start + w]), diff[w]
