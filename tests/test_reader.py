"""The reader against two independent readers (trimesh, and the plain one in reference.py)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from conftest import SAMPLE_FILES
from reference import Gltf

from skellod_cli.gltf_io import read


@pytest.mark.parametrize("asset", SAMPLE_FILES, ids=lambda p: p.name)
def test_every_accessor_decodes_like_a_plain_reader(asset):
    doc, ref = read(asset), Gltf(asset)
    for i, acc in enumerate(doc.json.get("accessors", [])):
        if "bufferView" not in acc or acc["count"] > 20000:
            continue
        np.testing.assert_array_equal(doc.accessor(i), ref.raw(i), err_msg=f"accessor {i}")
        np.testing.assert_allclose(doc.floats(i), ref.floats(i), err_msg=f"accessor {i}")


@pytest.mark.parametrize("asset", [p for p in SAMPLE_FILES if p.stem != "skin-multiple-sets"],
                         ids=lambda p: p.name)
def test_positions_and_triangles_match_trimesh(asset):
    doc = read(asset)
    ours = []
    for mesh in doc.json.get("meshes", []):
        for prim in mesh["primitives"]:
            if prim.get("mode", 4) != 4:
                continue
            pos = doc.floats(prim["attributes"]["POSITION"]).astype(np.float32)
            tri = (doc.accessor(prim["indices"])[:, 0] if "indices" in prim
                   else np.arange(len(pos))).reshape(-1, 3)
            ours.append((pos, tri))
    scene = trimesh.load(str(asset), process=False, force="scene")
    for geometry in scene.geometry.values():
        match = [o for o in ours if o[0].shape == geometry.vertices.shape
                 and np.allclose(o[0], geometry.vertices, atol=1e-6)]
        assert match, f"no primitive with trimesh's {geometry.vertices.shape} vertices"
        assert any(np.array_equal(t, geometry.faces) for _, t in match)
