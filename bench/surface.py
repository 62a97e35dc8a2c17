"""Posed whole-character surfaces and the distance between two of them, in plain numpy.

A character is compared as the union of every triangle of every mesh node in its scene, posed
by skellod's player, so files whose node and mesh structure differ (gltfpack merges and splits
meshes) are still compared surface to surface.

The distances come from `skellod_cli.ops.surface`, the search build uses to choose between
simplifier candidates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skellod_cli import anim
from skellod_cli.gltf_io import Document
from skellod_cli.ops.surface import distance_to_surface

TRIANGLES = 4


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


def deviation(a: Surface, b: Surface) -> tuple[float, float]:
    """Symmetric (max, mean) distance between surfaces a and b, sampled at their vertices.

    Each direction measures every used vertex of one surface against the other's triangles;
    both numbers are the larger of the two directions.
    """
    ab = distance_to_surface(a.used_vertices(), b.corners)
    ba = distance_to_surface(b.used_vertices(), a.corners)
    return (float(max(ab.max(initial=0.0), ba.max(initial=0.0))),
            float(max(ab.mean() if len(ab) else 0.0, ba.mean() if len(ba) else 0.0)))
