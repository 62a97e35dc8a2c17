"""Mesh LODs on real characters: triangle targets, VIPM prefixes, exact attributes, the chain."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import SAMPLE_FILES, distinct_sidecar, error_codes, sample, validate_files
from reference import Gltf

from skellod_cli.errors import UsageError
from skellod_cli.ops import simplify as S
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


def input_triangles(src: Gltf, mesh: int, primitive: int) -> int:
    p = src.json["meshes"][mesh]["primitives"][primitive]
    return (src.json["accessors"][p["indices"]]["count"] if "indices" in p
            else src.json["accessors"][p["attributes"]["POSITION"]]["count"]) // 3


@pytest.mark.parametrize("name", names(SIMPLIFIED))
def test_triangle_targets_are_reached(chained, name):
    """The character's simplified primitives reach the LOD's fraction together; each one's
    share follows one common error, within the floor shared_budget guarantees."""
    asset, result, _ = chained[name]
    src = Gltf(asset)
    for lod, fraction in zip(result.manifest["lods"][1:], FRACTIONS):
        full = kept = 0
        for prim in lod["primitives"]:
            n = input_triangles(src, prim["mesh"], prim["primitive"])
            full, kept = full + n, kept + prim["triangles"]
            assert prim["triangles"] <= n
            assert prim["triangles"] >= math.floor(S.BUDGET_FLOOR * fraction * n * 0.9), prim
        if full >= 200:
            target = round(fraction * full)
            assert abs(kept - target) <= 0.05 * target, (lod["level"], kept, target)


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


def vertex_rows(g: Gltf, prim: dict, skip=("_SKELLOD_SOURCE",)) -> np.ndarray:
    """(n,) one opaque value per vertex: the bytes of every attribute and morph target."""
    accessors = [a for k, a in sorted(prim["attributes"].items()) if k not in skip]
    accessors += [a for t in prim.get("targets", []) for _, a in sorted(t.items())]
    n = g.json["accessors"][accessors[0]]["count"]
    cols = np.concatenate([np.ascontiguousarray(g.raw(a)).view(np.uint8).reshape(n, -1)
                           for a in accessors], axis=1)
    return np.ascontiguousarray(cols).view(np.dtype((np.void, cols.shape[1]))).reshape(n)


@pytest.mark.parametrize("name", names(SIMPLIFIED))
def test_simplified_lods_hold_no_vertex_twice(chained, name):
    """Copies of a vertex (every attribute alike) weld before simplifying: no LOD keeps two."""
    asset, result, folder = chained[name]
    src = Gltf(asset)
    for lod in result.manifest["lods"][1:]:
        g = Gltf(folder / lod["file"])
        for p_in, p_out, _ in simplified_pairs(src, g):
            rows = vertex_rows(g, p_out)
            assert len(np.unique(rows)) == len(rows)
            # and each is an input vertex, matched by content alone (skin data is rebound)
            plain = ("_SKELLOD_SOURCE",) + tuple(k for k in p_in["attributes"]
                                                 if k.startswith(("JOINTS_", "WEIGHTS_")))
            assert np.isin(vertex_rows(g, p_out, plain), vertex_rows(src, p_in, plain)).all()


def test_flat_shaded_fox_simplifies_to_its_real_vertex_count(chained):
    asset, result, folder = chained["Fox.glb"]
    src = Gltf(asset)
    prim = src.json["meshes"][0]["primitives"][0]
    distinct = len(np.unique(vertex_rows(src, prim)))
    assert (src.json["accessors"][prim["attributes"]["POSITION"]]["count"], distinct) == (1728, 434)
    lods = result.manifest["lods"]
    assert lods[0]["vertices"] == 1728  # LOD0 is the input as it is
    for lod in lods[1:]:
        # unwelded, each triangle would keep three vertices of its own
        assert lod["vertices"] < min(distinct, 1.1 * lod["triangles"]), lod
    assert lods[1]["vertices"] > lods[2]["vertices"]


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


def test_build_without_a_meshoptimizer_core_falls_back_with_one_notice(tmp_path, monkeypatch):
    def missing(name):
        raise ImportError(f"{name} is not installed")

    monkeypatch.setattr(S, "load_core", missing)
    asset = sample("CesiumMan.glb")
    result = build(asset, BuildOptions(out_dir=tmp_path / "out",
                                       importance=sidecar_with_triangles(asset, tmp_path)))
    notices = [w for w in result.warnings if "fast-simplification" in w]
    assert len(notices) == 1 and "skellod[simplify]" in notices[0] and "\n" not in notices[0]
    assert result.manifest["mesh_report"]["backend"] == "fast-simplification"
    assert [lod["triangles"] for lod in result.manifest["lods"]][1:] == [2336, 1168]
    with pytest.raises(UsageError, match="almeshopt"):
        build(asset, BuildOptions(out_dir=tmp_path / "again", simplifier="almeshopt",
                                  importance=sidecar_with_triangles(asset, tmp_path)))
    assert not (tmp_path / "again").exists()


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
