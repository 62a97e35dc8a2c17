"""Posed whole-character surfaces and the distance between two of them, in plain numpy.

A character is compared as the union of every triangle of every mesh node in its scene, posed
by skellod's player, so files whose node and mesh structure differ (gltfpack merges and splits
meshes) are still compared surface to surface.

The nearest point on a surface is found with a uniform grid whose cells are as wide as a search
radius: each triangle is registered in every cell its bounding box, grown by the radius,
touches, so a point's own cell lists every triangle within the radius. A nearest hit within the
radius is exact; the few points without one are searched again with a radius four times larger.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skellod_cli import anim
from skellod_cli.gltf_io import Document
from skellod_cli.ops.simplify import _point_triangle_distance

TRIANGLES = 4
PAIR_CHUNK = 2_000_000   # point-triangle pairs evaluated at once (a few hundred MB of temporaries)
MAX_CELL_ENTRIES = 20_000_000  # (triangle, cell) registrations one grid may hold
REACH = 1.0              # first search radius (and grid cell), in typical triangle sizes
GRID_GROWTH = 4.0        # search radius factor between passes


@dataclass
class Surface:
    """One pose of a character: vertices (V, 3) float64 and triangles (T, 3) int64 into them."""

    vertices: np.ndarray
    triangles: np.ndarray

    @property
    def corners(self) -> np.ndarray:
        """(T, 3, 3) corner positions of every triangle."""
        return self.vertices[self.triangles]

    def used_vertices(self) -> np.ndarray:
        """Vertices that some triangle uses: unreferenced vertices are not part of the surface."""
        return self.vertices[np.unique(self.triangles)]


def drawn_nodes(doc: Document) -> list[int]:
    """Mesh nodes reachable from the default scene (every mesh node when there is no scene),
    with a skinned node dropped when an earlier one draws the same mesh with the same skin:
    skinning ignores the node's transform, so the two draw the very same surface (gltfpack
    writes such duplicates for InfiniteSkinnedTentacle)."""
    nodes = doc.json.get("nodes", [])
    scenes = doc.json.get("scenes", [])
    if scenes:
        stack, seen = list(scenes[doc.json.get("scene", 0)].get("nodes", [])), set()
        while stack:
            n = stack.pop()
            if n not in seen:
                seen.add(n)
                stack.extend(nodes[n].get("children", []))
        reachable = sorted(seen)
    else:
        reachable = list(range(len(nodes)))
    out, drawn = [], set()
    for n in reachable:
        if "mesh" not in nodes[n]:
            continue
        key = (nodes[n]["mesh"], nodes[n].get("skin", f"node {n}"))
        if key not in drawn:
            drawn.add(key)
            out.append(n)
    return out


def triangle_count(doc: Document) -> int:
    """Triangles drawn by the scene: a mesh used by several nodes counts once per drawn node."""
    total = 0
    for n in drawn_nodes(doc):
        for prim in doc.json["meshes"][doc.json["nodes"][n]["mesh"]]["primitives"]:
            if prim.get("mode", TRIANGLES) == TRIANGLES and "POSITION" in prim["attributes"]:
                total += len(_indices(doc, prim)) // 3
    return total


def _indices(doc: Document, prim: dict) -> np.ndarray:
    if "indices" in prim:
        return doc.accessor(prim["indices"])[:, 0].astype(np.int64)
    count = doc.json["accessors"][prim["attributes"]["POSITION"]]["count"]
    return np.arange(count - count % 3, dtype=np.int64)


def posed_surfaces(doc: Document, clip: int | None, times: np.ndarray) -> list[Surface]:
    """The character's whole triangle surface in world space at each of `times` of `clip`."""
    pose = anim.sample_locals(doc, clip, times)
    world = anim.world_matrices(doc, pose)
    parts: list[tuple[np.ndarray, np.ndarray]] = []
    for n in drawn_nodes(doc):
        prims = doc.json["meshes"][doc.json["nodes"][n]["mesh"]]["primitives"]
        for prim, points in zip(prims, anim.skinned_positions(doc, n, pose, world)):
            if prim.get("mode", TRIANGLES) == TRIANGLES and points.shape[1]:
                parts.append((np.broadcast_to(points, (len(times),) + points.shape[1:]),
                              _indices(doc, prim).reshape(-1, 3)))
    surfaces = []
    for t in range(len(times)):
        offset, verts, tris = 0, [], []
        for points, triangles in parts:
            verts.append(points[t])
            tris.append(triangles + offset)
            offset += points.shape[1]
        surfaces.append(Surface(np.concatenate(verts) if verts else np.zeros((0, 3)),
                                np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)))
    return surfaces


# --- nearest point on a surface -------------------------------------------------------------


def distance_to_surface(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(m,) distance from each point (m, 3) to the nearest of the triangles (T, 3, 3)."""
    best = np.full(len(points), np.inf)
    if not len(corners) or not len(points):
        return best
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
            best[todo] = _brute_force(points[todo], corners)
            break
        found = _grid_pass(points[todo], corners, lo, reach)
        exact = found <= reach
        best[todo[exact]] = found[exact]
        todo = todo[~exact]
        reach *= GRID_GROWTH
    return best


def _start_reach(corners: np.ndarray, extent: float) -> float:
    """First search radius: the typical triangle size, which most vertex errors are below."""
    sides = corners.max(axis=1) - corners.min(axis=1)
    return max(REACH * float(np.median(sides.max(axis=1))), extent * 1e-4)


def _registrations(corners: np.ndarray, reach: float) -> int:
    """How many cells `_grid_pass` registers the triangles in, for cells `reach` wide."""
    span = np.floor((np.ptp(corners, axis=1) + 2 * reach) / reach) + 2
    return int(span.prod(axis=1).sum())


def _grid_pass(points: np.ndarray, corners: np.ndarray, lo: np.ndarray, reach: float) -> np.ndarray:
    """(m,) distance to the nearest triangle within `reach` of each point (or a farther
    triangle's distance, or inf, where none is that close).

    The cells are `reach` wide. Each triangle is registered in every cell its bounding box grown
    by `reach` touches, so the cell of a point lists every triangle within `reach` of it, once.
    """
    cmin = np.floor((corners.min(axis=1) - reach - lo) / reach).astype(np.int64) + 1
    cmax = np.floor((corners.max(axis=1) + reach - lo) / reach).astype(np.int64) + 1
    home = np.floor((points - lo) / reach).astype(np.int64) + 1
    dims = np.maximum(cmax.max(axis=0), home.max(axis=0)) + 2
    span = cmax - cmin + 1
    per_tri = span.prod(axis=1)
    tri = np.repeat(np.arange(len(corners)), per_tri)
    # position of each entry inside its triangle's box of cells, unravelled to (dx, dy, dz)
    local = np.arange(len(tri)) - np.repeat(np.cumsum(per_tri) - per_tri, per_tri)
    sy, sz = span[tri, 1], span[tri, 2]
    ijk = cmin[tri] + np.stack([local // (sy * sz), (local // sz) % sy, local % sz], axis=1)
    keys = _key(ijk, dims)
    order = np.argsort(keys, kind="stable")
    keys, tri = keys[order], tri[order]
    wanted = _key(home, dims)
    start = np.searchsorted(keys, wanted, "left")
    counts = np.searchsorted(keys, wanted, "right") - start
    first = np.repeat(start - (np.cumsum(counts) - counts), counts)
    return _nearest(points, corners, tri[first + np.arange(counts.sum())], counts)


def _key(ijk: np.ndarray, dims: np.ndarray) -> np.ndarray:
    return (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]


def _brute_force(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(m,) distance from each point to the nearest of all triangles, a block of points at a time."""
    block = max(1, PAIR_CHUNK // len(corners))
    every = np.arange(len(corners))
    out = [_nearest(points[s:s + block], corners, np.tile(every, len(points[s:s + block])),
                    np.full(len(points[s:s + block]), len(corners)))
           for s in range(0, len(points), block)]
    return np.concatenate(out)


def _nearest(points: np.ndarray, corners: np.ndarray, candidates: np.ndarray,
             counts: np.ndarray) -> np.ndarray:
    """(m,) smallest distance from point i to its `counts[i]` consecutive `candidates`
    (inf for a point without candidates).

    Cheap bounds go first: the distance to a triangle's centroid bounds each point's answer
    from above, the distance to a triangle's bounding box bounds each pair from below, and only
    pairs that can still win get the exact point-triangle test.
    """
    m = len(points)
    owner = np.repeat(np.arange(m), counts)
    box_lo, box_hi = corners.min(axis=1), corners.max(axis=1)
    centroid = corners.mean(axis=1)
    best = np.full(m, np.inf)
    for s in range(0, len(owner), PAIR_CHUNK):
        q, t = owner[s:s + PAIR_CHUNK], candidates[s:s + PAIR_CHUNK]
        p = points[q]
        upper = np.full(m, np.inf)
        _group_min(upper, q, np.linalg.norm(p - centroid[t], axis=1))
        gap = np.maximum(np.maximum(box_lo[t] - p, p - box_hi[t]), 0.0)
        keep = np.einsum("ij,ij->i", gap, gap) <= np.minimum(upper, best)[q] ** 2
        q, t = q[keep], t[keep]
        c = corners[t]
        d = _point_triangle_distance(points[q], c[:, 0], c[:, 1], c[:, 2])
        _group_min(best, q, d)
    return best


def _group_min(out: np.ndarray, owner: np.ndarray, values: np.ndarray) -> None:
    """out[i] = min(out[i], values where owner == i), for `owner` sorted ascending."""
    if not len(owner):
        return
    starts = np.flatnonzero(np.concatenate([[True], owner[1:] != owner[:-1]]))
    ids = owner[starts]
    out[ids] = np.minimum(out[ids], np.minimum.reduceat(values, starts))


def deviation(a: Surface, b: Surface) -> tuple[float, float]:
    """Symmetric (max, mean) distance between surfaces a and b, sampled at their vertices.

    Each direction measures every used vertex of one surface against the other's triangles;
    both numbers are the larger of the two directions.
    """
    ab = distance_to_surface(a.used_vertices(), b.corners)
    ba = distance_to_surface(b.used_vertices(), a.corners)
    return (float(max(ab.max(initial=0.0), ba.max(initial=0.0))),
            float(max(ab.mean() if len(ab) else 0.0, ba.mean() if len(ba) else 0.0)))
