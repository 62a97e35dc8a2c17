"""The error model on its own: tiny meshes drawn in code, and real characters posed by anim.

Exact point-to-surface distances in these tests come from trimesh, an implementation
independent of skellod's grid search.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from conftest import sample

from skellod_cli import anim
from skellod_cli.gltf_io import read
from skellod_cli.ops import deviation, simplify


def grid(n: int) -> tuple[np.ndarray, np.ndarray]:
    """An n x n vertex grid on the unit square in z = 0, two triangles per cell.

        (0,1) +--+--+ (1,1)
              | /| /|
              +--+--+
              | /| /|
        (0,0) +--+--+ (1,0)
    """
    u = np.linspace(0.0, 1.0, n)
    x, y = np.meshgrid(u, u, indexing="xy")
    pos = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], axis=1)
    i = np.arange(n * n).reshape(n, n)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel()
    tris = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return pos, tris


def exact_distance(points: np.ndarray, positions: np.ndarray, triangles: np.ndarray,
                   upper: float) -> np.ndarray:
    """(m,) exact distance from each point to the surface, by trimesh, over the triangles whose
    bounding box is within `upper` of the point (every nearer triangle qualifies)."""
    corners = positions[triangles]
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    out = np.full(len(points), np.inf)
    for s in range(0, len(points), 256):
        p = points[s:s + 256]
        gap = np.maximum(np.maximum(lo[None] - p[:, None], p[:, None] - hi[None]), 0.0)
        near = np.einsum("ptk,ptk->pt", gap, gap) <= (upper * (1 + 1e-9) + 1e-12) ** 2
        q, t = np.nonzero(near)
        closest = trimesh.triangles.closest_point(corners[t], p[q])
        d = np.linalg.norm(closest - p[q], axis=1)
        np.minimum.at(out, s + q, d)
    return out


def test_a_bones_only_lod_measures_exactly_the_vertex_displacement():
    pos, tris = grid(6)
    rng = np.random.default_rng(3)
    perm = rng.permutation(len(pos))  # the LOD stores the same vertices in another order
    corr = deviation.correspond(pos, tris, pos[perm], np.argsort(perm)[tris], perm)
    assert len(corr.dropped) == 0 and len(corr.sample_lod) == 0  # all kept: nothing else to test
    src = rng.normal(size=(5, len(pos), 3))
    moved = src + rng.normal(scale=0.01, size=src.shape)
    dev = deviation.deviation(corr, src, moved[:, perm])
    expected = np.linalg.norm(moved - src, axis=2)
    assert np.array_equal(dev.error, expected.max(axis=1))
    assert np.array_equal(dev.vertex, expected.argmax(axis=1))
    assert (dev.kind == deviation.KEPT).all()
    assert np.allclose(np.linalg.norm(dev.direction, axis=1), 1.0)
    assert np.array_equal(dev.point, src[np.arange(5), dev.vertex])


def test_a_coarser_grid_counts_the_vertices_it_dropped():
    pos, tris = grid(5)
    keep = np.array([0, 4, 20, 24])  # the square's corners, two triangles
    lod_tris = np.array([[0, 1, 3], [0, 3, 2]])
    corr = deviation.correspond(pos, tris, pos[keep], lod_tris, keep)
    assert corr.bind_error < 1e-12
    assert sorted(corr.kept.tolist()) == keep.tolist() and len(corr.dropped) == 21
    # a bend z = x^2 the coarse square cannot follow: the middle column is 0.25 off its chord
    posed = pos.copy()
    posed[:, 2] = pos[:, 0] ** 2
    dev = deviation.deviation(corr, posed[None], posed[None][:, keep])
    assert dev.kind[0] == deviation.DROPPED
    assert np.isclose(dev.error[0], 0.25)
    assert np.isclose(pos[dev.vertex[0], 0], 0.5)
    assert np.allclose(np.abs(dev.direction[0]), [0, 0, 1])


def test_lod_samples_see_a_lod_triangle_bulging_off_the_original():
    # the LOD is the original's square with its middle vertex dropped; posed, the LOD's
    # triangles stay flat while the original bulges: both directions see 0.5
    pos, tris = grid(3)
    keep = np.array([0, 2, 6, 8])
    corr = deviation.correspond(pos, tris, pos[keep], np.array([[0, 1, 3], [0, 3, 2]]), keep)
    assert len(corr.sample_lod) > 0
    posed = pos.copy()
    posed[4, 2] = 0.5
    dev = deviation.deviation(corr, posed[None], posed[None][:, keep])
    assert np.isclose(dev.error[0], 0.5) and dev.vertex[0] == 4
    # without bookkeeping every point is matched by distance, with the same result
    blind = deviation.correspond(pos, tris, pos[keep], np.array([[0, 1, 3], [0, 3, 2]]), None)
    assert np.isclose(deviation.deviation(blind, posed[None], posed[None][:, keep]).error[0], 0.5)


def test_a_lod_that_moves_off_the_original_is_seen_from_its_side():
    # original: a small square; LOD: the same square plus a far flap on new vertices. The
    # original's vertices all sit on the LOD; only the LOD's samples see the flap.
    pos, tris = grid(2)
    lod = np.concatenate([pos, [[3.0, 0.0, 0.0], [3.0, 1.0, 0.0]]])
    lod_tris = np.concatenate([tris, [[1, 4, 5], [1, 5, 3]]])
    corr = deviation.correspond(pos, tris, lod, lod_tris, None)
    assert corr.bind_error == 2.0  # the midpoint (3, 0.5) of the flap's outer edge
    dev = deviation.deviation(corr, pos[None], lod[None])
    assert dev.kind[0] == deviation.SAMPLE and dev.error[0] == 2.0
    assert np.allclose(dev.direction[0], [1, 0, 0])


def _touching_parts():
    """A dropped vertex 0.01 above triangle A and 0.012 below triangle B, a pose in which A
    moves away, and the LOD keeping A, B and two far vertices."""
    src = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0],               # A
                    [0, 0, 0.022], [1, 0, 0.022], [0, 1, 0.022],   # B
                    [0.2, 0.2, 0.01],                              # the dropped vertex
                    [5, 0, 0], [5, 1, 0]], float)
    src_tris = np.array([[0, 1, 2], [3, 4, 5], [6, 7, 8]])
    source = np.array([0, 1, 2, 3, 4, 5, 7, 8])
    moved = src.copy()
    moved[:3, 2] -= 1.0
    return src, src_tris, source, np.stack([src, moved])


def test_near_triangles_are_every_triangle_within_the_margin_nearest_first():
    from skellod_cli.ops import surface

    rng = np.random.default_rng(5)
    corners = rng.normal(size=(300, 3, 3)) * [1.0, 1.0, 0.05] + rng.normal(size=(300, 1, 3)) * 3
    points = np.concatenate([rng.normal(size=(200, 3)) * 3, [[60.0, 0, 0]]])  # one far away
    nearest, _ = surface.nearest_triangles(points, corners)
    owner, tri, dist = surface.near_triangles(points, corners, nearest, 0.4, 5)
    every = np.stack([surface.point_triangle_distance(
        points, *(np.repeat(corners[t:t + 1, k], len(points), 0) for k in range(3)))
        for t in range(len(corners))], axis=1)
    for i in range(len(points)):
        mine = owner == i
        expected = np.sort(every[i][every[i] <= nearest[i] + 0.4])[:5]
        assert np.allclose(dist[mine], expected) and np.all(np.diff(dist[mine]) >= 0)
        assert np.allclose(every[i, tri[mine]], dist[mine])


def test_a_near_tie_goes_to_the_triangle_that_stays_close_in_the_poses():
    src, src_tris, source, poses = _touching_parts()
    lod_tris = np.array([[0, 1, 2], [3, 4, 5]])
    plain = deviation.correspond(src, src_tris, src[source], lod_tris, source)
    settled = deviation.correspond(src, src_tris, src[source], lod_tris, source, poses)
    assert list(plain.dropped) == list(settled.dropped) == [6]
    assert sorted(plain.dropped_corners[0]) == [0, 1, 2]     # the closest in the bind pose
    assert sorted(settled.dropped_corners[0]) == [3, 4, 5]   # the one that stays
    assert settled.bind_error == pytest.approx(0.012)
    # still a point of the LOD surface: never closer than the exact distance in any pose
    for pose in poses:
        point = settled.dropped_weights[0] @ pose[source][settled.dropped_corners[0]]
        assert np.linalg.norm(pose[6] - point) >= exact_distance(
            pose[6:7], pose[source], lod_tris, 2.0)[0] - 1e-12
    # poses in which nothing moves apart keep the closest triangle
    still = deviation.correspond(src, src_tris, src[source], lod_tris, source, poses[:1])
    assert sorted(still.dropped_corners[0]) == [0, 1, 2]
    with pytest.raises(ValueError, match="poses hold"):
        deviation.correspond(src, src_tris, src[source], lod_tris, source, poses[:, :4])


def test_bad_arguments_are_refused():
    pos, tris = grid(3)
    with pytest.raises(ValueError, match="lod_source"):
        deviation.correspond(pos, tris, pos, tris, np.arange(4))
    with pytest.raises(ValueError, match="indexes past"):
        deviation.correspond(pos, tris + 20, pos, tris)
    corr = deviation.correspond(pos, tris, pos, tris, np.arange(9))
    with pytest.raises(ValueError, match="same T"):
        deviation.deviation(corr, np.zeros((2, 9, 3)), np.zeros((3, 9, 3)))


def test_long_clips_are_measured_in_chunks(monkeypatch):
    pos, tris = grid(4)
    corr = deviation.correspond(pos, tris, pos[:8], tris[tris.max(1) < 8], np.arange(8))
    rng = np.random.default_rng(5)
    src = rng.normal(size=(50, len(pos), 3))
    lod = src[:, :8] + rng.normal(scale=0.1, size=(50, 8, 3))
    whole = deviation.deviation(corr, src, lod)
    monkeypatch.setattr(deviation, "CHUNK_VALUES", 3 * corr.points * 7)
    chunked = deviation.deviation(corr, src, lod)
    assert np.array_equal(whole.error, chunked.error)
    assert np.array_equal(whole.vertex, chunked.vertex)


# -- real characters -------------------------------------------------------------------------


def posed_mesh(name: str, times: np.ndarray):
    """The first skinned primitive of a sample: bind positions (V, 3), triangles (F, 3) and the
    vertices posed by its first clip at `times` (T, V, 3)."""
    doc = read(sample(name))
    node = anim.skinned_nodes(doc)[0]
    prim = doc.json["meshes"][doc.json["nodes"][node]["mesh"]]["primitives"][0]
    pos = doc.floats(prim["attributes"]["POSITION"])
    tris = (doc.accessor(prim["indices"])[:, 0].astype(np.int64) if "indices" in prim
            else np.arange(len(pos) - len(pos) % 3)).reshape(-1, 3)
    posed = anim.skinned_positions(doc, node, anim.sample_locals(doc, 0, times))[0]
    return pos, tris, posed


@pytest.mark.parametrize("name", ["CesiumMan.glb", "Fox.glb"])
def test_simplified_error_bounds_the_exact_distance_and_grows_as_triangles_go(name):
    times = np.array([0.3, 0.7, 1.1])
    pos, tris, posed = posed_mesh(name, times)
    layout = simplify.vipm_lods(pos.astype(np.float32), tris.ravel(), [1.0, 0.5, 0.25])
    errors = []
    for level in (1, 2):
        source = layout.order[:layout.prefix[level]]
        lod_tris = layout.indices[level].astype(np.int64).reshape(-1, 3)
        corr = deviation.correspond(pos, tris, pos[source], lod_tris, source)
        dev = deviation.deviation(corr, posed, posed[:, source])
        used = np.unique(tris)
        for f in range(len(times)):
            exact = exact_distance(posed[f, used], posed[f, source], lod_tris, dev.error[f])
            assert dev.error[f] >= exact.max() - 1e-9
            assert dev.error[f] <= 3 * max(exact.max(), 1e-12), (dev.error[f], exact.max())
        errors.append(dev.error.max())
    assert 0 < errors[0] < errors[1]
