"""Build's skin and mesh stages report what they wrote, and the report matches the output."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import sample
from test_mesh_lods import sidecar_with_triangles

from skellod_cli import mesh_lods
from skellod_cli.character import load_character, plan_lods
from skellod_cli.gltf_io.influences import influence_sets
from skellod_cli.gltf_io.writer import Output
from skellod_cli.skins import SkinResult, rebind_skins


@pytest.mark.parametrize("name", ["Fox.glb", "CesiumMan.glb"])
def test_stage_results_describe_the_lod_they_wrote(name, tmp_path):
    asset = sample(name)
    ch = load_character(asset, sidecar_with_triangles(asset, tmp_path))
    plans = plan_lods(ch)
    fractions = [1.0] + [p.spec.triangles for p in plans[1:]]
    mesh_plan = mesh_lods.plan(ch.doc, fractions)
    for plan in plans:
        out = Output(ch.doc)
        skinned = rebind_skins(out, ch, plan, [])
        assert isinstance(skinned, SkinResult)
        sets = [influence_sets(prim["attributes"]) for mesh in out.json["meshes"]
                for prim in mesh["primitives"]]
        limit = len(ch.skeleton) if plan.spec is None else plan.spec.max_influences
        assert 0 < skinned.max_influences <= min(limit, 4 * max(sets))
        # every rebound output mesh names an input mesh it was made from
        assert skinned.mesh_source and all(0 <= m < len(ch.doc.json["meshes"])
                                           for m in skinned.mesh_source.values())
        if plan.level == 0:
            continue
        meshed = mesh_lods.apply(out, mesh_plan, plan.level, skinned.mesh_source)
        assert meshed.primitives and meshed.simplifier_error >= 0
        # entries round to 8 digits
        assert np.isclose(meshed.simplifier_error, max(p["error"] for p in meshed.primitives),
                          atol=1e-8)
        for entry in meshed.primitives:
            prim = out.json["meshes"][entry["mesh"]]["primitives"][entry["primitive"]]
            assert len(out.values(prim["indices"])) == 3 * entry["triangles"]
            assert len(out.values(prim["attributes"]["POSITION"])) == entry["vertices"]
