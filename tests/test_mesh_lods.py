"""Mesh LODs on real characters: triangle targets, VIPM prefixes, exact attributes, the chain."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import SAMPLE_FILES, distinct_sidecar, error_codes, sample, validate_files
from reference import Gltf

from skellod_cli.pipeline import BuildOptions, build

FRACTIONS = (0.5, 0.25)
SIMPLIFIED = [p for p in SAMPLE_FILES if p.stem in (
    "CesiumMan", "Fox", "RiggedFigure", "RobotExpressive", "character-female-a", "greenman",
    "InfiniteSkinnedTentacle")]


def sidecar_with_triangles(asset, folder):
    path = distinct_sidecar(asset, folder)
    text = path.read_text().replace('  - bones: "50%"\n', '  - bones: "50%"\n    triangles: 0.5\n')
    text = text.replace('  - bones: "25%"\n', '  - bones: "25%"\n    triangles: 0.25\n')
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def chained(tmp_path_factory):
    out = {}
    for asset in SIMPLIFIED:
        folder = tmp_path_factory.mktemp(asset.stem)
        sidecar = sidecar_with_triangles(asset, folder)
        result = build(asset, BuildOptions(out_dir=folder / "out", importance=sidecar, chain=True))
        out[asset.name] = (asset, result, folder / "out")
    return out


def simplified_pairs(src: Gltf, lod: Gltf):
    """(input primitive, LOD primitive, input vertex of each LOD vertex) of every simplified
    primitive, matched by node index."""
    for n, node in enumerate(src.json["nodes"]):
        if "mesh" not in node:
            continue
        prims_out = lod.json["meshes"][lod.json["nodes"][n]["mesh"]]["primitives"]
        for p_in, p_out in zip(src.json["meshes"][node["mesh"]]["primitives"], prims_out):
            if "indices" in p_out and _triangle_count(src, p_in) != _triangle_count(lod, p_out):
                yield p_in, p_out, source_vertices(src, p_in, lod, p_out)


def _triangle_count(g: Gltf, prim: dict) -> int:
    key = prim["indices"] if "indices" in prim else prim["attributes"]["POSITION"]
    return g.json["accessors"][key]["count"] // 3


def source_vertices(src: Gltf, p_in: dict, lod: Gltf, p_out: dict) -> np.ndarray:
    """(W,) input vertex of each LOD vertex, found by its bytes: a LOD vertex is a copy of an
    input vertex in every attribute but the skin's. Fails on a vertex that is no copy."""
    names = sorted(k for k in p_in["attributes"] if not k.startswith(("JOINTS_", "WEIGHTS_")))

    def rows(g, prim):
        columns = [np.ascontiguousarray(g.raw(prim["attributes"][k])).view(np.uint8)
                   .reshape(g.json["accessors"][prim["attributes"][k]]["count"], -1) for k in names]
        return np.concatenate(columns, axis=1)

    index = {}
    for i, row in enumerate(rows(src, p_in)):
        index.setdefault(row.tobytes(), i)
    return np.array([index[row.tobytes()] for row in rows(lod, p_out)], np.int64)


def names(files):
    return [p.name for p in files]


@pytest.mark.parametrize("name", names(SIMPLIFIED))
def test_triangle_targets_are_reached(chained, name):
    _, result, _ = chained[name]
    lods = result.manifest["lods"]
    for lod, fraction in zip(lods[1:], FRACTIONS):
        for prim in lod["primitives"]:
            base = next(p for p in lods[0].get("primitives", [])
                        if (p["mesh"], p["primitive"]) == (prim["mesh"], prim["primitive"])) \
                if lods[0].get("primitives") else None
            full = base["triangles"] if base else None
            if full is None:
                src = Gltf(chained[name][0])
                p = src.json["meshes"][prim["mesh"]]["primitives"][prim["primitive"]]
                full = (src.json["accessors"][p["indices"]]["count"] if "indices" in p
                        else src.json["accessors"][p["attributes"]["POSITION"]]["count"]) // 3
            if full >= 200:
                target = round(fraction * full)
                assert abs(prim["triangles"] - target) <= 0.05 * target, (prim, target)


@pytest.mark.parametrize("name", names(SIMPLIFIED))
def test_every_lod_vertex_is_an_input_vertex(chained, name):
    asset, result, folder = chained[name]
    src = Gltf(asset)
    for lod in result.manifest["lods"][1:]:
        g = Gltf(folder / lod["file"])
        for p_in, p_out, source in simplified_pairs(src, g):
            a_out = p_out["attributes"]
            assert "_SKELLOD_SOURCE" not in a_out  # a LOD file carries only what a game needs
            for name_, acc in p_in["attributes"].items():
                if name_.startswith(("JOINTS_", "WEIGHTS_")):
                    continue  # skin data is rebound, checked elsewhere
                np.testing.assert_array_equal(g.raw(a_out[name_]), src.raw(acc)[source],
                                              err_msg=name_)
            for t_in, t_out in zip(p_in.get("targets", []), p_out.get("targets", [])):
                for key in t_in:
                    np.testing.assert_array_equal(g.raw(t_out[key]), src.raw(t_in[key])[source])
            # indices use every vertex of the prefix
            idx = g.raw(p_out["indices"])[:, 0]
            assert idx.max() == len(source) - 1 and len(np.unique(idx)) == len(source)


@pytest.mark.parametrize("name", names(SIMPLIFIED))
def test_chain_lods_read_shrinking_prefixes_of_one_vertex_buffer(chained, name):
    _, result, folder = chained[name]
    chain_file = folder / result.manifest["chain_file"]
    g = Gltf(chain_file)
    gltf = g.json
    lod_nodes = [(n, node) for n, node in enumerate(gltf["nodes"])
                 if "MSFT_lod" in node.get("extensions", {})]
    assert lod_nodes
    assert "MSFT_lod" in gltf["extensionsUsed"]
    for _, node in lod_nodes:
        ids = node["extensions"]["MSFT_lod"]["ids"]
        assert len(ids) == len(result.manifest["lods"]) - 1
        assert len(node["extras"]["MSFT_screencoverage"]) == len(ids) + 1
        base = gltf["meshes"][node["mesh"]]["primitives"]
        previous = [gltf["accessors"][p["attributes"]["POSITION"]]["count"] for p in base]
        for lod_id in ids:
            lod_prims = gltf["meshes"][gltf["nodes"][lod_id]["mesh"]]["primitives"]
            counts = []
            for p_base, p_lod in zip(base, lod_prims):
                for attr, acc in p_lod["attributes"].items():
                    if attr.startswith(("JOINTS_", "WEIGHTS_")):
                        continue
                    a_lod = gltf["accessors"][acc]
                    a_base = gltf["accessors"][p_base["attributes"][attr]]
                    assert a_lod["bufferView"] == a_base["bufferView"], attr
                    assert a_lod.get("byteOffset", 0) == a_base.get("byteOffset", 0)
                count = gltf["accessors"][p_lod["attributes"]["POSITION"]]["count"]
                assert g.raw(p_lod["indices"]).max() < count
                counts.append(count)
            assert all(c <= p for c, p in zip(counts, previous)), "prefixes shrink with the level"
            previous = counts
            if "skin" in node:
                assert gltf["nodes"][lod_id]["skin"] != node["skin"]


@pytest.mark.parametrize("name", names(SIMPLIFIED))
def test_simplified_outputs_pass_the_validator(chained, name):
    _, result, folder = chained[name]
    files = [folder / lod["file"] for lod in result.manifest["lods"]] + [folder / result.manifest["chain_file"]]
    for report in validate_files(files):
        assert error_codes(report) == {}, report["file"]


def test_mesh_report_and_manifest_fields(chained):
    _, result, _ = chained["CesiumMan.glb"]
    m = result.manifest
    assert m["mesh_report"]["simplified"] == 1
    lod1 = m["lods"][1]
    assert lod1["triangles"] == 2336 and lod1["simplifier_error"] > 0
    assert lod1["primitives"][0]["vertices"] == lod1["vertices"]
    assert m["lods"][2]["vertices"] < lod1["vertices"] < m["lods"][0]["vertices"]


def test_fast_simplification_backend_keeps_the_invariants(tmp_path):
    asset = sample("Fox.glb")
    sidecar = sidecar_with_triangles(asset, tmp_path)
    result = build(asset, BuildOptions(out_dir=tmp_path / "out", importance=sidecar,
                                       simplifier="fast-simplification"))
    assert result.manifest["mesh_report"]["backend"] == "fast-simplification"
    assert [lod["triangles"] for lod in result.manifest["lods"]] == [576, 288, 144]
    for report in validate_files(tmp_path / "out" / lod["file"] for lod in result.manifest["lods"]):
        assert error_codes(report) == {}


def test_no_simplification_keeps_lod_vertex_buffers_whole(tmp_path):
    asset = sample("Fox.glb")
    result = build(asset, BuildOptions(out_dir=tmp_path, importance=distinct_sidecar(asset, tmp_path)))
    assert "mesh_report" not in result.manifest
    assert {lod["vertices"] for lod in result.manifest["lods"]} == {1728}
    manifest = json.loads((tmp_path / "Fox.skellod.json").read_text())
    assert all("primitives" not in lod for lod in manifest["lods"])


@pytest.mark.parametrize("name", names(SIMPLIFIED))
def test_seams_stay_closed(chained, name):
    """Welded by position, every open edge of a LOD runs between the input's border vertices."""
    check_seams(*chained[name], locked=False)


def test_locked_borders_add_no_open_edge(tmp_path):
    """With --lock-borders, a LOD has no open edge at all that the input did not have."""
    asset = sample("RobotExpressive.glb")
    sidecar = sidecar_with_triangles(asset, tmp_path)
    result = build(asset, BuildOptions(out_dir=tmp_path / "out", importance=sidecar,
                                       lock_borders=True))
    check_seams(asset, result, tmp_path / "out", locked=True)


def check_seams(asset, result, folder, locked):
    from skellod_cli.ops.simplify import boundary_edges, weld_positions

    src = Gltf(asset)
    for lod in result.manifest["lods"][1:]:
        g = Gltf(folder / lod["file"])
        for p_in, p_out, source in simplified_pairs(src, g):
            pos = src.floats(p_in["attributes"]["POSITION"]).astype(np.float32)
            wid, _ = weld_positions(pos)
            idx_in = (src.raw(p_in["indices"])[:, 0] if "indices" in p_in
                      else np.arange(len(pos)))
            idx_out = source[g.raw(p_out["indices"])[:, 0].astype(np.int64)]
            before = boundary_edges(idx_in.astype(np.uint32), wid)
            after = boundary_edges(idx_out.astype(np.uint32), wid)
            if locked:
                assert {tuple(e) for e in after.tolist()} <= {tuple(e) for e in before.tolist()}
            else:
                # a torn seam would open edges inside the surface; borders may only shorten
                assert np.isin(after, before).all(), (lod["level"], asset.name)
