"""How build chooses between simplified layouts: the posed deviation it measures them by, and
the shortcuts that measure less without changing any result."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import sample

from skellod_cli import mesh_lods
from skellod_cli.gltf_io import read
from skellod_cli.ops import simplify, surface

FRACTIONS = [1.0, 0.5, 0.25]


@pytest.fixture(scope="module")
def cesium():
    """CesiumMan's mesh, frames (its rest pose and four bends of it), its places, two layouts
    (the second keeps the first's most deviating vertices) and the first one's measure."""
    doc = read(sample("CesiumMan.glb"))
    prim = doc.json["meshes"][0]["primitives"][0]
    positions = doc.accessor(prim["attributes"]["POSITION"]).astype(np.float32)
    indices = doc.accessor(prim["indices"])[:, 0].astype(np.uint32)
    rest = positions.astype(np.float64)
    lo, size = rest.min(axis=0), np.ptp(rest, axis=0).max()
    frames = [rest]
    for amount in (0.1, 0.2, -0.15, 0.3):  # bend about one axis, more with height
        height = (rest[:, 2] - lo[2]) / size
        angle = amount * height
        bent = rest.copy()
        bent[:, 0] = rest[:, 0] * np.cos(angle) - rest[:, 1] * np.sin(angle)
        bent[:, 1] = rest[:, 0] * np.sin(angle) + rest[:, 1] * np.cos(angle)
        frames.append(bent)
    used = np.unique(indices)
    place = simplify.weld_vertices([f + 0.0 for f in frames])[0]
    first = simplify.vipm_lods(positions, indices, FRACTIONS)
    score, worst, _, found = mesh_lods._posed_deviation(first, frames, used, place)
    keep = [np.asarray([v] if v >= 0 else [], np.int64) for v in worst]
    second = simplify.vipm_lods(positions, indices, FRACTIONS, keep=keep)
    return frames, used, place, first, second, score, found


def test_a_layout_measured_after_another_gets_the_same_score(cesium):
    frames, used, place, first, second, _, found = cesium
    assert mesh_lods._digest(first) != mesh_lods._digest(second)
    alone = mesh_lods._posed_deviation(second, frames, used, place)
    after = mesh_lods._posed_deviation(second, frames, used, place, before=found)
    assert alone[0] == after[0] and 0 < alone[0] < np.inf
    assert alone[1] == after[1]
    np.testing.assert_array_equal(alone[2], after[2])


def test_reused_distances_are_those_of_a_full_search(cesium):
    frames, used, place, first, second, _, found = cesium
    n = len(place)
    _, _, _, again = mesh_lods._posed_deviation(second, frames, used, place, before=found)
    for (k, f), (probes, d, near) in again.nearest.items():
        tris = second.order[second.indices[k].astype(np.int64)].reshape(-1, 3)
        full = surface.distance_to_surface(frames[f][probes], frames[f][tris])
        np.testing.assert_array_equal(d, full)
        # each probe's nearest triangle is one of the LOD's, at that distance
        keys = (tris[:, 0] * n + tris[:, 1]) * n + tris[:, 2]
        at = np.searchsorted(np.sort(keys), near)
        assert (np.sort(keys)[at] == near).all()
        corners = np.stack([near // (n * n), (near // n) % n, near % n], axis=1)
        c = frames[f][corners]
        np.testing.assert_allclose(
            surface.point_triangle_distance(frames[f][probes], c[:, 0], c[:, 1], c[:, 2]), d)


def test_frame_order_does_not_change_the_score_and_the_bound_stops_early(cesium):
    frames, used, place, first, _, score, _ = cesium
    backwards = list(range(len(frames)))[::-1]
    assert mesh_lods._posed_deviation(first, frames, used, place, order=backwards)[0] == score
    assert mesh_lods._posed_deviation(first, frames, used, place, bound=score * 1.001)[0] == score
    calls = []
    search = surface.distance_to_surface

    def counted(points, corners):
        calls.append(1)
        return search(points, corners)

    surface.distance_to_surface = counted
    try:
        stopped = mesh_lods._posed_deviation(first, frames, used, place, bound=score * 0.5)
    finally:
        surface.distance_to_surface = search
    assert stopped[0] == np.inf
    assert len(calls) < 2 * len(frames)  # two LODs in every frame would be all of them


def test_each_distinct_layout_is_measured_once(monkeypatch):
    doc = read(sample("CesiumMan.glb"))
    made, measured = [], []
    vipm = simplify.vipm_lods
    deviation = mesh_lods._posed_deviation

    def making(*args, **kwargs):
        made.append(vipm(*args, **kwargs))
        return made[-1]

    def measuring(layout, *args, **kwargs):
        measured.append(mesh_lods._digest(layout))
        return deviation(layout, *args, **kwargs)

    monkeypatch.setattr(simplify, "vipm_lods", making)
    monkeypatch.setattr(mesh_lods, "_posed_deviation", measuring)
    result = mesh_lods.plan(doc, FRACTIONS)
    assert result.counts() == {"simplified": 1}
    distinct = {mesh_lods._digest(layout) for layout in made}
    assert len(measured) == len(set(measured)) == len(distinct)
    assert len(made) > len(distinct)  # some settings gave one layout again


def test_the_rest_pose_is_measured_in_the_units_of_the_poses(monkeypatch):
    # RobotExpressive's meshes are in units a hundredth of the world's: its skins scale them
    doc = read(sample("RobotExpressive.glb"))
    assert max(mesh_lods.mesh_scales(doc).values()) > 50
    seen = []
    measure = mesh_lods._posed_deviation

    def spy(layout, frames, *args, **kwargs):
        seen.append([float(np.ptp(f, axis=0).max()) for f in frames])
        return measure(layout, frames, *args, **kwargs)

    monkeypatch.setattr(mesh_lods, "_posed_deviation", spy)
    mesh_lods.plan(doc, FRACTIONS)
    posed = [extents for extents in seen if len(extents) > 1]  # skinned primitives
    assert posed
    for extents in posed:  # the rest pose, then the posed frames: one size, give or take a pose
        assert max(extents) < 2 * min(extents), extents
