"""Lean LOD files: channels only where a LOD needs them, shared data shared, images once."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from clitools import skellod
from conftest import ANIMATED, SAMPLES, distinct_sidecar, error_codes, sample, validate_files
from gltf_builder import Builder
from reference import Gltf
from test_runtime import IMPORTANCE, TIMES, build_rig, sidecar

from skellod_cli import anim, pipeline
from skellod_cli.gltf_io import read
from skellod_cli.ops import prune, runtime

HUMANOID = SAMPLES / "humanoid" / "humanoid.glb"


def channel_count(path: Path) -> int:
    return sum(len(a["channels"]) for a in Gltf(path).json.get("animations", []))


def bones_only_sidecar(asset: Path, folder: Path, bones=("50%", "25%")) -> Path:
    """`distinct_sidecar`'s importances with LODs that keep every triangle."""
    return distinct_sidecar(asset, folder, lods=bones, influences=(4,) * len(bones))


# -- the rule over arrays ----------------------------------------------------------------------

# 0 ── 1 ── 2 ── 3         joints 1, 2, 3; 4 a mesh below 2; 5 a helper (not a joint) below 3
#      │    └─ 4 (mesh)
#      └─ 6 ── 7           6 a non-joint offset node above joint 7
PARENTS = np.array([-1, 0, 1, 2, 2, 3, 1, 6])
JOINTS = np.array([False, True, True, True, False, False, False, True])


def test_needed_nodes_close_over_ancestors():
    seeds = np.zeros(8, bool)
    seeds[4] = True
    assert prune.needed_nodes(PARENTS, seeds).tolist() == [True, True, True, False, True, False,
                                                            False, False]


def test_channels_of_joints_moving_nothing_drawn_are_dropped():
    seeds = np.zeros(8, bool)
    seeds[[1, 4]] = True  # the LOD skin holds joint 1; node 4 draws a mesh
    needed = prune.needed_nodes(PARENTS, seeds)
    droppable = prune.droppable_nodes(PARENTS, JOINTS, needed)
    # joint 2 carries the mesh, joint 3 and the offset node 6 above joint 7 move nothing drawn
    assert np.flatnonzero(droppable).tolist() == [3, 6, 7]
    keep = prune.kept_channels(np.array([0, 1, 2, 3, 5, 6, 7, -1]), droppable)
    assert keep.tolist() == [True, True, True, False, True, False, False, True]


# -- animation pruning on built files ----------------------------------------------------------


@pytest.fixture(scope="module")
def rig_build(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rig")
    path, _ = build_rig(folder / "rig.glb")
    side = sidecar(folder, IMPORTANCE, [7, 5, 3, 1])
    pipeline.build(path, pipeline.BuildOptions(out_dir=folder / "out", importance=side))
    pipeline.build(path, pipeline.BuildOptions(out_dir=folder / "keep", importance=side,
                                               keep_animations=True))
    return path, side, folder


@pytest.mark.parametrize("level,k", [(1, 7), (2, 5), (3, 3), (4, 1)])
def test_pruned_lod_poses_every_joint_as_the_runtime_loop(rig_build, level, k):
    """Joint by joint, the LOD file's world matrices are the loop's at k: kept joints animated,
    dropped ones at their rest transform relative to the parent joint."""
    path, side, folder = rig_build
    ch = pipeline.load_character(path, side)
    r = runtime.rig(ch.skeleton, ch.order, anim.first_skin_ibms(ch.doc, ch.skeleton))
    pose = anim.sample_locals(ch.doc, 0, TIMES)
    world = anim.world_matrices(ch.doc, pose)
    local = runtime.joint_locals(world, r.nodes, r.parents)
    base = runtime.joint_bases(world, r.nodes, r.parents)
    want = runtime.update_count(local, r.parents, r.rest_relative, k, base, r.pinned)
    lod = read(folder / "out" / f"rig.lod{level}.glb")
    got = anim.world_matrices(lod, anim.sample_locals(lod, 0, TIMES))[:, r.nodes]
    assert np.allclose(got, want, atol=1e-5)
    assert channel_count(folder / "out" / f"rig.lod{level}.glb") < channel_count(path)


def test_keep_animations_keeps_every_channel(rig_build):
    path, _, folder = rig_build
    src = Gltf(path)
    for level in range(1, 5):
        g = Gltf(folder / "keep" / f"rig.lod{level}.glb")
        assert g.json["animations"][0]["channels"] == src.json["animations"][0]["channels"]
        assert g.json["nodes"] == src.json["nodes"] or level == 0


def test_a_clip_left_with_nothing_to_move_keeps_its_length(tmp_path):
    """A clip that only turns a finger: at a LOD without the finger it still lasts 2 s, with
    one channel holding the finger still, and the file stays valid."""
    b = Builder()
    j = b.tree({"Root": {"Arm": {"Finger": {}}}})
    skin = b.skin([j["Root"], j["Arm"], j["Finger"]])
    rng = np.random.default_rng(5)
    pos = rng.normal(size=(12, 3))
    b.skinned_mesh(skin, pos, rng.integers(0, 3, (12, 1)), np.ones((12, 1)))
    turn = [[0, 0, 0, 1], [0, 0, 0.38268343, 0.92387953], [0, 0, 0, 1]]
    b.channels([(j["Arm"], "rotation", [0.0, 1.0, 2.0], turn, "LINEAR")], name="Arm")
    b.channels([(j["Finger"], "rotation", [0.5, 1.0, 2.0], turn, "STEP")], name="Finger")
    path = b.write(tmp_path / "hand.glb")
    side = sidecar(tmp_path, {"Root": 3, "Arm": 2, "Finger": 1}, [2, 1])
    result = pipeline.build(path, pipeline.BuildOptions(out_dir=tmp_path / "out", importance=side))
    for level in (1, 2):
        g = Gltf(tmp_path / "out" / f"hand.lod{level}.glb")
        anims = g.json["animations"]
        assert [a.get("name") for a in anims] == ["Arm", "Finger"]
        # at LOD2 the arm too moves nothing: both clips hold a still joint for their length
        still = anims if level == 2 else anims[1:]
        for clip, span in zip(still, ([0.0, 2.0], [0.5, 2.0])[-len(still):]):
            assert len(clip["channels"]) == 1
            assert g.floats(clip["samplers"][0]["input"])[:, 0].tolist() == span
            values = g.floats(clip["samplers"][0]["output"])
            assert np.allclose(values, values[0])
        if level == 1:
            assert anims[0]["channels"][0]["target"]["node"] == j["Arm"]
    reports = validate_files(result.files[:-1])
    assert all(not error_codes(r) for r in reports), [error_codes(r) for r in reports]


@pytest.mark.parametrize("asset", [HUMANOID, sample("Fox.glb")], ids=lambda p: p.name)
def test_bones_reduced_lod_is_clearly_smaller_than_lod0(asset, tmp_path):
    side = bones_only_sidecar(asset, tmp_path)
    result = pipeline.build(asset, pipeline.BuildOptions(out_dir=tmp_path / "out", importance=side))
    lods = result.manifest["lods"]
    assert lods[-1]["triangles"] == lods[0]["triangles"]
    assert lods[-1]["bytes"] < 0.85 * lods[0]["bytes"], [lod["bytes"] for lod in lods]
    kept = pipeline.build(asset, pipeline.BuildOptions(out_dir=tmp_path / "keep", importance=side,
                                                       keep_animations=True))
    assert kept.manifest["lods"][-1]["bytes"] > lods[-1]["bytes"]
    for lod in lods:
        assert lod["bytes"] == (tmp_path / "out" / lod["file"]).stat().st_size


# -- shared data -------------------------------------------------------------------------------


def shared_character(path: Path) -> Path:
    """Three primitives (different materials' index ranges) over one POSITION, NORMAL and
    JOINTS_0/WEIGHTS_0, as VRM exporters write them."""
    b = Builder()
    j = b.tree({"Hips": {"Spine": {"Head": {}}, "Leg": {}}})
    joints = [j["Hips"], j["Spine"], j["Head"], j["Leg"]]
    skin = b.skin(joints)
    rng = np.random.default_rng(2)
    n = 90
    home = rng.integers(0, 4, n)
    pos = b.world_matrices()[joints][home, :3, 3] + rng.normal(scale=0.3, size=(n, 3))
    influences = np.stack([home, rng.integers(0, 4, n)], 1)
    weights = np.stack([np.full(n, 0.75), np.full(n, 0.25)], 1)
    first = b.primitive(pos, np.arange(30), influences, weights, NORMAL=np.tile([0, 0, 1.0], (n, 1)))
    prims = [first] + [{"attributes": dict(first["attributes"]),
                        "indices": b.accessor(np.arange(s, s + 30, dtype=np.uint16), None, "SCALAR",
                                              target=34963)} for s in (30, 60)]
    for m, prim in enumerate(prims):
        prim["material"] = m
    b.gltf["materials"] = [{"name": f"m{m}"} for m in range(3)]
    mesh = b.mesh(prims, "Body")
    b.node("Body", mesh=mesh, skin=skin)
    times = [0.0, 1.0]
    b.channels([(x, "rotation", times, [[0, 0, 0, 1], [0, 0, 0.38268343, 0.92387953]], "LINEAR")
                for x in joints])
    return b.write(path)


def shared_attributes(path: Path) -> set[tuple]:
    mesh = Gltf(path).json["meshes"][0]
    return {tuple(sorted(p["attributes"].items())) for p in mesh["primitives"]}


def test_shared_skin_data_stays_shared_in_every_lod(tmp_path):
    path = shared_character(tmp_path / "vrmlike.glb")
    side = sidecar(tmp_path, {"Hips": 4, "Spine": 3, "Head": 2, "Leg": 1}, [3, 1])
    result = pipeline.build(path, pipeline.BuildOptions(out_dir=tmp_path / "out", importance=side))
    for lod in result.manifest["lods"]:
        assert len(shared_attributes(tmp_path / "out" / lod["file"])) == 1, lod["file"]
    lod0 = Gltf(tmp_path / "out" / "vrmlike.lod0.glb")
    extras = len(json.dumps(lod0.json["skins"][0]["extras"], separators=(",", ":")))
    assert result.manifest["lods"][0]["bytes"] <= path.stat().st_size + extras
    reports = validate_files(result.files[:-1])
    assert all(not error_codes(r) for r in reports)


# -- images ------------------------------------------------------------------------------------


def image_digests(path: Path) -> list[str]:
    """sha256 of every image stored in a GLB's buffer."""
    g = Gltf(path)
    out = []
    for image in g.json.get("images", []):
        if "bufferView" in image:
            view = g.json["bufferViews"][image["bufferView"]]
            start = view.get("byteOffset", 0)
            out.append(hashlib.sha256(g.bin[start:start + view["byteLength"]]).hexdigest())
    return out


def stored_views(path: Path) -> list[tuple[int, int]]:
    g = Gltf(path)
    views = {i["bufferView"] for i in g.json.get("images", []) if "bufferView" in i}
    return [(g.json["bufferViews"][v].get("byteOffset", 0), g.json["bufferViews"][v]["byteLength"])
            for v in views]


@pytest.fixture
def twice_textured(tmp_path):
    """CesiumMan (.gltf, external .jpg) with a second image entry naming the same file."""
    folder = tmp_path / "in"
    shutil.copytree(sample("CesiumMan.gltf").parent, folder)
    path = folder / "CesiumMan.gltf"
    gltf = json.loads(path.read_text())
    gltf["images"].append(dict(gltf["images"][0]))
    gltf["textures"].append({"source": len(gltf["images"]) - 1})
    path.write_text(json.dumps(gltf))
    return path, distinct_sidecar(path, tmp_path)


def test_no_image_is_stored_twice_in_a_chain_file(twice_textured, tmp_path):
    path, side = twice_textured
    result = pipeline.build(path, pipeline.BuildOptions(out_dir=tmp_path / "out", importance=side,
                                                        chain=True))
    chain = tmp_path / "out" / result.manifest["chain_file"]
    digests = image_digests(chain)
    assert len(digests) == 2 and len(stored_views(chain)) == 1
    assert result.manifest["chain_bytes"] == chain.stat().st_size
    for lod in result.manifest["lods"]:
        assert len(stored_views(tmp_path / "out" / lod["file"])) == 1


@pytest.mark.parametrize("fmt", ["glb", "gltf"])
def test_textures_reference_writes_each_image_once_beside_the_lods(twice_textured, tmp_path, fmt):
    path, side = twice_textured
    out = tmp_path / "out"
    embedded = pipeline.build(path, pipeline.BuildOptions(out_dir=tmp_path / "embedded",
                                                          importance=side, format=fmt))
    result = pipeline.build(path, pipeline.BuildOptions(out_dir=out, importance=side, chain=True,
                                                        textures="reference", format=fmt))
    images = result.manifest["images"]
    assert [i["file"] for i in images] == ["CesiumMan.image0.jpg"]
    assert (out / "CesiumMan.image0.jpg").read_bytes() == (path.parent / "CesiumMan.jpg").read_bytes()
    outputs = [lod["file"] for lod in result.manifest["lods"]] + [result.manifest["chain_file"]]
    for name in outputs:
        g = Gltf(out / name)
        assert [i.get("uri") for i in g.json["images"]] == ["CesiumMan.image0.jpg"] * 2
        assert not stored_views(out / name) if fmt == "glb" else True
    for ref, emb in zip(result.manifest["lods"], embedded.manifest["lods"]):
        assert ref["bytes"] < emb["bytes"] - images[0]["bytes"] // 2
    reports = validate_files(out / name for name in outputs)
    assert all(not error_codes(r) for r in reports), [error_codes(r) for r in reports]


def test_cli_takes_keep_animations_and_textures(capsys, tmp_path):
    asset = sample("Fox.glb")
    side = bones_only_sidecar(asset, tmp_path)
    out = tmp_path / "out"
    run = skellod(capsys, "build", str(asset), "-i", str(side), "-o", str(out), "--keep-animations",
                  "--textures", "reference", "--json")
    assert run.code == 0, run.err
    manifest = json.loads((out / "Fox.skellod.json").read_text())
    assert [i["file"] for i in manifest["images"]] == ["Fox.image0.png"]
    assert channel_count(out / "Fox.lod2.glb") == channel_count(asset)
    bad = skellod(capsys, "build", str(asset), "-o", str(tmp_path / "x"), "--textures", "inline")
    assert bad.code == 2 and not (tmp_path / "x").exists()


def test_chain_of_primitives_sharing_one_vertex_buffer_holds_it_once(tmp_path):
    """Simplified primitives each reorder their own vertices; the chain's LOD0 keeps only the
    vertices each primitive draws, so it is not three copies of the shared buffer."""
    path = shared_character(tmp_path / "vrmlike.glb")
    side = tmp_path / "vrmlike.skellod.yaml"
    side.write_text("skellod: 1\nimportance: {Hips: 4, Spine: 3, Head: 2, Leg: 1}\n"
                    "lods:\n  - bones: 3\n    triangles: 0.5\n")
    result = pipeline.build(path, pipeline.BuildOptions(out_dir=tmp_path / "out", importance=side,
                                                        chain=True))
    lods = result.manifest["lods"]
    assert result.manifest["chain_bytes"] < sum(lod["bytes"] for lod in lods)
    chain = Gltf(tmp_path / "out" / result.manifest["chain_file"])
    base = chain.json["meshes"][0]["primitives"]
    assert sum(chain.json["accessors"][p["attributes"]["POSITION"]]["count"] for p in base) == 90


@pytest.mark.parametrize("asset", [p for p in ANIMATED if p.suffix == ".glb"], ids=lambda p: p.name)
def test_pruning_moves_no_vertex_of_a_real_character(asset, tmp_path):
    """Every clip, sampled at its keys and between them, skins each LOD's vertices where the
    same LOD with every channel kept puts them."""
    side = bones_only_sidecar(asset, tmp_path, bones=("25%",))
    pruned, kept = (pipeline.build(asset, pipeline.BuildOptions(
        out_dir=tmp_path / name, importance=side, keep_animations=name == "keep"))
        for name in ("pruned", "keep"))
    file = pruned.manifest["lods"][1]["file"]
    assert channel_count(tmp_path / "pruned" / file) < channel_count(tmp_path / "keep" / file)
    a, b = read(tmp_path / "pruned" / file), read(tmp_path / "keep" / file)
    for clip in range(min(3, len(a.json["animations"]))):
        times = anim.clip_times(b, clip, fps=10)
        assert anim.clip_duration(a, clip) == anim.clip_duration(b, clip)
        pose_a, pose_b = anim.sample_locals(a, clip, times), anim.sample_locals(b, clip, times)
        for n in anim.skinned_nodes(b):
            for got, want in zip(anim.skinned_positions(a, n, pose_a),
                                 anim.skinned_positions(b, n, pose_b)):
                assert np.allclose(got, want, atol=1e-5 * max(1.0, float(np.abs(want).max())))
