"""`build` on every real sample character: the invariants SPEC.md promises, checked independently."""

from __future__ import annotations

import heapq
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import SAMPLE_FILES, distinct_sidecar, error_codes, validate_files
from reference import Gltf, diagonal, skinned, turning_pose

from skellod_cli.pipeline import BuildOptions, build

# Validator errors only a new node hierarchy could repair: carried into the output (SPEC.md).
CARRIED = {"SKIN_NO_COMMON_ROOT"}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Each sample built once with distinct importances and LODs at 50 % (4) and 25 % (2)."""
    out = {}
    for asset in SAMPLE_FILES:
        folder = tmp_path_factory.mktemp(asset.stem)
        sidecar = distinct_sidecar(asset, folder)
        result = build(asset, BuildOptions(out_dir=folder / "out", importance=sidecar))
        out[asset.name] = (asset, sidecar, result)
    return out


def ids(files):
    return [p.name for p in files]


def reference_order(gltf: dict, importance_by_node: dict[int, float]) -> tuple[list[int], list[int]]:
    """SPEC.md's order computed from the JSON alone: (joint nodes in order, parent positions)."""
    joints = list(dict.fromkeys(j for s in gltf["skins"] for j in s["joints"]))
    node_parent = {c: i for i, n in enumerate(gltf["nodes"]) for c in n.get("children", [])}
    is_joint = set(joints)
    parent = {}
    for j in joints:
        p = node_parent.get(j)
        while p is not None and p not in is_joint:
            p = node_parent.get(p)
        parent[j] = p
    eff = {j: importance_by_node[j] for j in joints}
    changed = True
    while changed:  # fixed point of eff(p) = max(eff(p), eff(child))
        changed = False
        for j in joints:
            p = parent[j]
            if p is not None and eff[j] > eff[p]:
                eff[p], changed = eff[j], True
    # input position: parents-first order of first appearance (stable topological sort)
    children = {j: [c for c in joints if parent[c] == j] for j in joints}
    ready = [joints.index(j) for j in joints if parent[j] is None]
    heapq.heapify(ready)
    topo = []
    while ready:
        j = joints[heapq.heappop(ready)]
        topo.append(j)
        for c in children[j]:
            heapq.heappush(ready, joints.index(c))
    pos = {j: i for i, j in enumerate(topo)}
    ready = [(-eff[j], pos[j], j) for j in topo if parent[j] is None]
    heapq.heapify(ready)
    order = []
    while ready:
        _, _, j = heapq.heappop(ready)
        order.append(j)
        for c in children[j]:
            heapq.heappush(ready, (-eff[c], pos[c], c))
    where = {j: i for i, j in enumerate(order)}
    return order, [where[parent[j]] if parent[j] is not None else -1 for j in order]


def sidecar_values(sidecar: Path) -> dict[int, float]:
    values = {}
    for line in sidecar.read_text().splitlines():
        if line.strip().startswith('"#'):
            key, value = line.split(":")
            values[int(key.strip().strip('"#'))] = float(value)
    return values


@pytest.mark.parametrize("name", ids(SAMPLE_FILES))
def test_manifest_order_is_the_spec_order(built, name):
    asset, sidecar, result = built[name]
    gltf = Gltf(asset).json
    order, parents = reference_order(gltf, sidecar_values(sidecar))
    joints = result.manifest["joints"]
    assert [j["node"] for j in joints] == order
    assert [j["parent"] for j in joints] == parents
    assert all(j["parent"] < i for i, j in enumerate(joints))
    eff = [j["effective_importance"] for j in joints]
    assert eff == sorted(eff, reverse=True)


@pytest.mark.parametrize("name", ids(SAMPLE_FILES))
def test_outputs_pass_the_khronos_validator(built, name, input_validation):
    asset, _, result = built[name]
    reports = validate_files([p for p in result.files if p.suffix == ".glb"])
    allowed = {c for c in input_validation[asset.name] if c in CARRIED}
    for report in reports:
        errors = error_codes(report)
        assert set(errors) <= allowed, (report["file"], errors)


@pytest.mark.parametrize("name", ids(SAMPLE_FILES))
def test_lod_skins_hold_their_prefix_plus_roots(built, name):
    asset, _, result = built[name]
    manifest = result.manifest
    node_pos = {j["node"]: i for i, j in enumerate(manifest["joints"])}
    parents = [j["parent"] for j in manifest["joints"]]
    src = Gltf(asset).json
    for lod in manifest["lods"]:
        out = Gltf(result.files[0].parent / lod["file"]).json
        assert len(out["skins"]) == len(src["skins"])
        for s, (skin_in, skin_out) in enumerate(zip(src["skins"], out["skins"])):
            positions = sorted(node_pos[n] for n in skin_in["joints"])
            members = set(positions)
            roots = []
            for p in positions:
                a = parents[p]
                while a != -1 and a not in members:
                    a = parents[a]
                if a == -1:
                    roots.append(p)
            prefix = [p for p in positions if p < lod["bones"]]
            expected = prefix + [r for r in roots if r >= lod["bones"]]
            assert [node_pos[n] for n in skin_out["joints"]] == expected
            assert skin_out.get("skeleton") == skin_in.get("skeleton")
            assert manifest["skins"][s]["joints"] == positions
            # IBMs of the LOD skin are the LOD0 ones of the same joints
            if "inverseBindMatrices" in skin_in:
                g = Gltf(result.files[0].parent / lod["file"])
                g0 = Gltf(result.files[0].parent / manifest["lods"][0]["file"])
                ibm = g.floats(skin_out["inverseBindMatrices"])
                ibm0 = g0.floats(g0.json["skins"][s]["inverseBindMatrices"])
                lod0_pos = [node_pos[n] for n in g0.json["skins"][s]["joints"]]
                rows = [lod0_pos.index(node_pos[n]) for n in skin_out["joints"]]
                np.testing.assert_array_equal(ibm, ibm0[rows])


@pytest.mark.parametrize("name", ids(SAMPLE_FILES))
def test_influences_fold_onto_nearest_kept_ancestors(built, name):
    asset, _, result = built[name]
    manifest = result.manifest
    node_pos = {j["node"]: i for i, j in enumerate(manifest["joints"])}
    parents = [j["parent"] for j in manifest["joints"]]
    src = Gltf(asset)
    for lod in manifest["lods"][1:]:
        g = Gltf(result.files[0].parent / lod["file"])
        for n, node in enumerate(src.json["nodes"]):
            if "skin" not in node or "mesh" not in node:
                continue
            skin_in = src.json["skins"][node["skin"]]
            skin_out = g.json["skins"][node["skin"]]
            kept = {node_pos[j] for j in skin_out["joints"]}
            members = {node_pos[j] for j in skin_in["joints"]}

            def target(p, kept=kept, members=members):
                while p not in kept:
                    p = parents[p]
                    while p not in members:
                        p = parents[p]
                return p

            out_mesh = g.json["meshes"][g.json["nodes"][n]["mesh"]]
            for prim_in, prim_out in zip(src.json["meshes"][node["mesh"]]["primitives"],
                                         out_mesh["primitives"]):
                a_in, a_out = prim_in["attributes"], prim_out["attributes"]
                if "JOINTS_0" not in a_in:
                    continue
                j_in = np.concatenate([src.raw(a_in[k]) for k in sorted(a_in) if k.startswith("JOINTS_")], 1)
                w_in = np.concatenate([src.floats(a_in[k]) for k in sorted(a_in) if k.startswith("WEIGHTS_")], 1)
                j_out = np.concatenate([g.raw(a_out[k]) for k in sorted(a_out) if k.startswith("JOINTS_")], 1)
                w_out = np.concatenate([g.raw(a_out[k]) for k in sorted(a_out) if k.startswith("WEIGHTS_")], 1)
                w_acc = g.json["accessors"][a_out["WEIGHTS_0"]]
                assert (np.count_nonzero(w_out, axis=1) <= lod["max_influences"]).all()
                units = {5121: 255, 5123: 65535}.get(w_acc["componentType"])
                if units:
                    assert (w_out.astype(np.int64).sum(1) == units).all()
                else:
                    assert (w_out.astype(np.float32).sum(1, dtype=np.float32) == 1.0).all()
                    assert (w_out.astype(np.float64).sum(1) == 1.0).all()
                assert (np.diff(w_out.astype(np.float64), axis=1) <= 0).all(), "sorted by weight"
                assert (j_out[w_out == 0] == 0).all(), "zero slots point at joint 0"
                in_pos = np.array([node_pos[j] for j in skin_in["joints"]])
                out_pos = np.array([node_pos[j] for j in skin_out["joints"]])
                for v in range(0, len(j_in), max(1, len(j_in) // 300)):
                    allowed = {target(in_pos[j]) for j, w in zip(j_in[v], w_in[v]) if w > 0}
                    got = {out_pos[j] for j, w in zip(j_out[v], w_out[v]) if w > 0}
                    assert got <= allowed, (v, got, allowed)


def unneeded_nodes(gltf: dict, source: dict) -> tuple[set[int], set[int]]:
    """(joints, nodes): the joints of the input's skins (`source`) that a LOD's skins (`gltf`)
    do not hold, with no held joint, mesh, camera or light below them; and with them the
    non-joint nodes above such joints with nothing needed below: whose channels a LOD drops."""
    nodes = gltf["nodes"]
    parent = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    needed = set()
    for i, node in enumerate(nodes):
        held = any(i in s["joints"] for s in gltf.get("skins", []))
        attached = "mesh" in node or "camera" in node or \
            "KHR_lights_punctual" in node.get("extensions", {})
        while (held or attached) and i is not None and i not in needed:
            needed.add(i)
            i = parent.get(i)
    joints = {j for s in source.get("skins", []) for j in s["joints"]}
    above = set()
    for j in joints:
        while j is not None:
            above.add(j)
            j = parent.get(j)
    return joints - needed, above - needed


def clip_span(g: Gltf, animation: dict) -> tuple[float, float]:
    times = [g.floats(animation["samplers"][c["sampler"]]["input"]) for c in animation["channels"]]
    return min(float(t.min()) for t in times), max(float(t.max()) for t in times)


@pytest.mark.parametrize("name", ids(SAMPLE_FILES))
def test_nodes_and_animations_are_the_inputs(built, name):
    """LOD0 keeps every node and channel; a LOD k file keeps every channel but those of joints
    that move nothing it draws, whose nodes alone may change (to their rest transform)."""
    asset, _, result = built[name]
    src = Gltf(asset)
    src_anims = src.json.get("animations", [])
    for lod in result.manifest["lods"]:
        g = Gltf(result.files[0].parent / lod["file"])
        moved, dropped = unneeded_nodes(g.json, src.json) if lod["level"] else (set(), set())
        assert len(g.json["nodes"]) == len(src.json["nodes"])
        for n, (a, b) in enumerate(zip(src.json["nodes"], g.json["nodes"])):
            ignored = {"mesh"} | ({"translation", "rotation", "scale", "matrix"} if n in moved
                                 else set())
            assert {k: v for k, v in a.items() if k not in ignored} == \
                {k: v for k, v in b.items() if k not in ignored}
        assert len(g.json.get("animations", [])) == len(src_anims)
        channels = 0
        for anim_in, anim_out in zip(src_anims, g.json.get("animations", [])):
            kept = [c for c in anim_in["channels"] if c["target"].get("node") not in dropped]
            out = anim_out["channels"]
            assert out[:len(kept)] == [{**c, "sampler": out[i]["sampler"]} for i, c in enumerate(kept)]
            for c_in, c_out in zip(kept, out):
                s_in = anim_in["samplers"][c_in["sampler"]]
                s_out = anim_out["samplers"][c_out["sampler"]]
                assert s_in["interpolation"] == s_out["interpolation"] if "interpolation" in s_in else True
                np.testing.assert_array_equal(src.raw(s_in["input"]), g.raw(s_out["input"]))
                np.testing.assert_array_equal(src.raw(s_in["output"]), g.raw(s_out["output"]))
            for extra in out[len(kept):]:  # at most one channel holding the clip's length, still
                assert len(out) == len(kept) + 1 and extra["target"]["node"] in moved
                values = g.floats(anim_out["samplers"][extra["sampler"]]["output"])
                assert np.all(values == values[0])
            assert out and clip_span(g, anim_out) == clip_span(src, anim_in)
            channels += len(kept)
        if lod["level"] and any(c["target"].get("node") in dropped
                                for a in src_anims for c in a["channels"]):
            assert channels < sum(len(a["channels"]) for a in src_anims)
        assert len(g.json.get("materials", [])) == len(src.json.get("materials", []))
        assert g.json.get("extensionsUsed") == src.json.get("extensionsUsed")


@pytest.mark.parametrize("name", ids(SAMPLE_FILES))
def test_lod0_skins_like_the_input_in_a_pose_that_turns_every_joint(built, name):
    asset, _, result = built[name]
    src = Gltf(asset)
    lod0 = Gltf(result.files[0].parent / result.manifest["lods"][0]["file"])
    for seed in (1, 2):
        pose = turning_pose(src.json, seed=seed)
        a, b = skinned(src, pose), skinned(lod0, pose)
        assert a.keys() == b.keys()
        size = diagonal(a.values())
        for key in a:
            dev = np.linalg.norm(a[key] - b[key], axis=1).max()
            assert dev <= 1e-5 * size, (key, dev, size)


def test_reduced_lods_deviate_when_a_joint_turns(built):
    """A test that could fail: dropping bones must change the posed mesh of an animated rig."""
    asset, _, result = built["Fox.glb"]
    src = Gltf(asset)
    lod = Gltf(result.files[0].parent / result.manifest["lods"][2]["file"])
    pose = turning_pose(src.json, seed=1)
    a, b = skinned(src, pose), skinned(lod, pose)
    key = next(iter(a))
    assert np.linalg.norm(a[key] - b[key], axis=1).max() > 1e-3 * diagonal(a.values())


def test_rebuild_is_byte_identical(built, tmp_path):
    asset, sidecar, result = built["RobotExpressive.glb"]
    again = build(asset, BuildOptions(out_dir=tmp_path, importance=sidecar))
    for a, b in zip(result.files, again.files):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_manifest_matches_spec_shape(built):
    _, _, result = built["CesiumMan.glb"]
    m = json.loads(result.files[-1].read_text())
    assert m["skellod"] == 1
    assert m["input"]["file"] == "CesiumMan.glb" and len(m["input"]["sha256"]) == 64
    assert set(m["joints"][0]) >= {"name", "node", "parent", "importance", "effective_importance"}
    lod = m["lods"][0]
    assert set(lod) >= {"level", "file", "bones", "importance_threshold", "triangles", "vertices",
                        "max_influences"}
    assert (lod["bones"], lod["triangles"], lod["vertices"]) == (19, 4672, 3273)
    for entry in m["lods"]:
        k = entry["bones"]
        assert entry["importance_threshold"] == m["joints"][k - 1]["effective_importance"]
    extras = Gltf(result.files[0]).json["skins"][0]["extras"]["skellod"]
    assert extras["order"] == m["skins"][0]["joints"]


def test_gltf_format_writes_gltf_and_bin(tmp_path):
    asset = next(p for p in SAMPLE_FILES if p.name == "CesiumMan.gltf")
    result = build(asset, BuildOptions(out_dir=tmp_path, format="gltf"))
    names = sorted(p.name for p in result.files)
    assert "CesiumMan.lod0.gltf" in names and "CesiumMan.lod0.bin" in names
    report = validate_files([tmp_path / "CesiumMan.lod0.gltf"])[0]
    assert report["errors"] == 0
    # the texture is embedded, so the output folder needs nothing from the input's
    g = json.loads((tmp_path / "CesiumMan.lod0.gltf").read_text())
    assert all("uri" not in im for im in g.get("images", []))
