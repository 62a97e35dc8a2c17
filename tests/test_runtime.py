"""The design note's runtime loop: counts, the full pose, and equality with the LOD skins."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import sample
from gltf_builder import Builder
from hypothesis import given, settings
from hypothesis import strategies as st

from skellod_cli import anim, pipeline
from skellod_cli.errors import UsageError
from skellod_cli.gltf_io import read
from skellod_cli.ops import runtime

# Hips
# ├── Spine ── Chest ──┬── Head
# │                    ├── ArmL ── HandL
# │                    └── ArmR ── HandR
# └── (TailMount, not a joint: offset and animated) ── Tail ── TailTip
TREE = {"Hips": {"Spine": {"Chest": {"Head": {}, "ArmL": {"HandL": {}}, "ArmR": {"HandR": {}}}}}}
IMPORTANCE = {"Hips": 100, "Spine": 90, "Chest": 80, "Head": 30, "ArmL": 60, "HandL": 10,
              "ArmR": 50, "HandR": 5, "Tail": 40, "TailTip": 20}


def _random_rotations(rng, n):
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    half = rng.uniform(-0.6, 0.6, size=(n, 1))
    return np.concatenate([axis * np.sin(half), np.cos(half)], axis=1)


def build_rig(path, seed=3):
    """The tree above, 60 vertices with 1-4 random influences, one clip turning every joint."""
    rng = np.random.default_rng(seed)
    b = Builder()
    j = b.tree(TREE)
    mount = b.node("TailMount", parent=j["Hips"], translation=[0.0, -0.5, -0.3],
                   rotation=[0.0, 0.0, 0.38268343, 0.92387953])
    j["Tail"] = b.node("Tail", parent=mount, translation=[0, -1, 0])
    j["TailTip"] = b.node("TailTip", parent=j["Tail"], translation=[0, -1, 0])
    names = list(IMPORTANCE)
    joints = [j[n] for n in names]
    skin = b.skin(joints)
    world = b.world_matrices()[joints]
    n_verts = 60
    home = rng.integers(0, len(joints), n_verts)
    positions = world[home, :3, 3] + rng.normal(scale=0.3, size=(n_verts, 3))
    influences = np.stack([home] + [rng.integers(0, len(joints), n_verts) for _ in range(3)], 1)
    weights = rng.uniform(0.05, 1.0, size=(n_verts, 4)) * (rng.uniform(size=(n_verts, 4)) < 0.7)
    weights[:, 0] += 0.5
    weights /= weights.sum(axis=1, keepdims=True)
    b.skinned_mesh(skin, positions, influences, weights, name="Body")
    times = np.array([0.0, 0.5, 1.0])
    channels = [(n, "rotation", times, _random_rotations(rng, 3), "LINEAR") for n in joints]
    channels.append((mount, "translation", times, [[0, -0.5, -0.3], [0.2, -0.5, 0], [0, -0.7, -0.3]],
                     "LINEAR"))
    channels.append((j["Hips"], "translation", times, [[0, 0, 0], [0.3, 0.1, 0], [0, 0.2, 0.1]],
                     "LINEAR"))
    b.channels(channels, name="Wiggle")
    return b.write(path), j


def sidecar(folder, importance, lods):
    lines = ["skellod: 1", "importance:"] + [f"  {k}: {v}" for k, v in importance.items()]
    lines += ["lods:"] + [f"  - bones: {k}" for k in lods]
    path = folder / "rig.skellod.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def loop_positions(ch, times, k):
    """Input mesh skinned with the runtime loop at k: {node: [(T, V, 3) per primitive]}."""
    doc = ch.doc
    r = runtime.rig(ch.skeleton, ch.order, anim.first_skin_ibms(doc, ch.skeleton))
    pose = anim.sample_locals(doc, 0, times)
    world = anim.world_matrices(doc, pose)
    local = runtime.joint_locals(world, r.nodes, r.parents)
    base = runtime.joint_bases(world, r.nodes, r.parents)
    played = world.copy()
    played[:, r.nodes] = runtime.update_count(local, r.parents, r.rest_relative, k, base, r.pinned)
    return {n: anim.skinned_positions(doc, n, pose, played) for n in anim.skinned_nodes(doc)}


def lod_positions(path, times):
    doc = read(path)
    pose = anim.sample_locals(doc, 0, times)
    return {n: anim.skinned_positions(doc, n, pose) for n in anim.skinned_nodes(doc)}


TIMES = np.linspace(0.0, 1.0, 7)


# -- counts ------------------------------------------------------------------------------------


@pytest.mark.parametrize("needed", [0.0, -1.0, float("nan")])
def test_importance_needed_must_be_positive(needed):
    eff = np.array([3.0, 2.0, 1.0])
    with pytest.raises(UsageError, match="greater than 0"):
        runtime.update(np.tile(np.eye(4), (3, 1, 1)), np.array([-1, 0, 1]), eff,
                       np.tile(np.eye(4), (3, 1, 1)), needed)


def note_loop(effective, needed):
    """The design note's loop, literally: root first, then while importance >= needed."""
    bones = list(effective) + [0.0]  # the terminating dummy joint
    i = 1
    while bones[i] >= needed:
        i += 1
    return i


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0.01, 100.0), min_size=1, max_size=30), st.floats(0.001, 150.0))
def test_update_count_is_the_number_of_joints_at_or_above_the_threshold(values, needed):
    eff = np.sort(np.array(values))[::-1]
    count = runtime.update_count_for(eff, needed)
    assert count == max(1, int(np.count_nonzero(eff >= needed)))
    assert count == note_loop(eff, needed)


def test_update_returns_that_count():
    parents = np.array([-1, 0, 1, 1])
    eff = np.array([9.0, 5.0, 5.0, 1.0])
    eye = np.tile(np.eye(4), (4, 1, 1))
    assert runtime.update(eye, parents, eff, eye, 5.0)[1] == 3
    assert runtime.update(eye, parents, eff, eye, 0.5)[1] == 4
    assert runtime.update(eye, parents, eff, eye, 50.0)[1] == 1  # the root is always updated
    world, _ = runtime.update(eye[None].repeat(2, 0), parents, eff, eye, 1.0)
    assert world.shape == (2, 4, 4, 4)


# -- poses -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rig_character(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rig")
    path, nodes = build_rig(folder / "rig.glb")
    side = sidecar(folder, IMPORTANCE, [7, 5, 3, 1])
    pipeline.build(path, pipeline.BuildOptions(out_dir=folder / "out", importance=side))
    return path, side, folder, nodes


def test_all_joints_updated_is_the_full_pose(rig_character):
    path, side, _, _ = rig_character
    ch = pipeline.load_character(path, side)
    r = runtime.rig(ch.skeleton, ch.order, anim.first_skin_ibms(ch.doc, ch.skeleton))
    pose = anim.sample_locals(ch.doc, 0, TIMES)
    world = anim.world_matrices(ch.doc, pose)
    local = runtime.joint_locals(world, r.nodes, r.parents)
    got, count = runtime.update(local, r.parents, r.effective, r.rest_relative,
                                float(r.effective.min()))
    assert count == len(r)
    assert np.allclose(got, world[:, r.nodes], atol=1e-9)


def test_all_joints_updated_is_the_full_pose_on_fox():
    ch = pipeline.load_character(sample("Fox.glb"))
    r = runtime.rig(ch.skeleton, ch.order, anim.first_skin_ibms(ch.doc, ch.skeleton))
    pose = anim.sample_locals(ch.doc, 2)
    world = anim.world_matrices(ch.doc, pose)
    local = runtime.joint_locals(world, r.nodes, r.parents)
    got, count = runtime.update(local, r.parents, r.effective, r.rest_relative, 1e-9)
    assert count == len(r)
    assert np.allclose(got, world[:, r.nodes], atol=1e-6)


def test_local_to_parent_joint_includes_the_non_joint_node(rig_character):
    path, side, _, nodes = rig_character
    ch = pipeline.load_character(path, side)
    r = runtime.rig(ch.skeleton, ch.order, anim.first_skin_ibms(ch.doc, ch.skeleton))
    pose = anim.sample_locals(ch.doc, 0, TIMES)
    local = runtime.joint_locals(anim.world_matrices(ch.doc, pose), r.nodes, r.parents)
    tail = int(np.flatnonzero(r.nodes == nodes["Tail"])[0])
    mount = [i for i, n in enumerate(ch.doc.json["nodes"]) if n.get("name") == "TailMount"][0]
    assert np.allclose(local[:, tail], pose.local[:, mount] @ pose.local[:, nodes["Tail"]])


def test_rest_relative_folds_every_dropped_joint_onto_the_root(rig_character):
    path, side, _, _ = rig_character
    ch = pipeline.load_character(path, side)
    r = runtime.rig(ch.skeleton, ch.order, anim.first_skin_ibms(ch.doc, ch.skeleton))
    ibms = anim.first_skin_ibms(ch.doc, ch.skeleton)
    raw = runtime.rest_relative(ibms, ch.order)
    assert raw.shape == (len(r), 16) and raw.dtype == np.float64
    ibm = ibms[ch.order.new_to_old]
    assert np.allclose(r.rest_relative[0] @ ibm[0], np.eye(4))  # a root's is its bind world
    pose = anim.sample_locals(ch.doc, 0, TIMES)
    world = anim.world_matrices(ch.doc, pose)
    local = runtime.joint_locals(world, r.nodes, r.parents)
    only_root = runtime.update_count(local, r.parents, r.rest_relative, 1)
    skin = only_root @ ibm
    assert np.allclose(skin, skin[:, :1], atol=1e-9)


@pytest.mark.parametrize("level,k", [(1, 7), (2, 5), (3, 3), (4, 1)])
def test_loop_at_k_matches_the_lod_skin_build_writes(rig_character, level, k):
    path, side, folder, _ = rig_character
    out = folder / "out"
    ch = pipeline.load_character(path, side)
    got = loop_positions(ch, TIMES, k)
    want = lod_positions(out / f"rig.lod{level}.glb", TIMES)
    moved = 0.0
    for n in want:
        for g, w, full in zip(got[n], want[n], lod_positions(path, TIMES)[n]):
            assert np.allclose(g, w, atol=1e-5)
            moved = max(moved, float(np.abs(full - w).max()))
    assert moved > 1e-2 or k == len(ch.skeleton)  # the LOD really differs from the full pose


def test_chained_skins_keep_their_roots_animated(tmp_path):
    """Two skins on one chain (j0-j2 and j3-j5): at 2 bones j2 folds onto j1, while j3, skin B's
    root, keeps its full motion as the LOD file plays it, and j4, j5 fold onto j3."""
    b = Builder()
    chain = b.tree({"j0": {"j1": {"j2": {"j3": {"j4": {"j5": {}}}}}}})
    names = [f"j{i}" for i in range(6)]
    nodes = [chain[n] for n in names]
    world = b.world_matrices()[nodes]
    rng = np.random.default_rng(11)
    for skin_joints in (nodes[:3], nodes[3:]):
        skin = b.skin(skin_joints)
        home = rng.integers(0, 3, 30)
        pos = world[[nodes.index(skin_joints[h]) for h in home], :3, 3] + rng.normal(0, 0.2, (30, 3))
        other = rng.integers(0, 3, 30)
        w = np.stack([np.full(30, 0.7), np.full(30, 0.3)], 1)
        b.skinned_mesh(skin, pos, np.stack([home, other], 1), w)
    times = np.array([0.0, 1.0])
    b.channels([(n, "rotation", times, _random_rotations(rng, 2), "LINEAR") for n in nodes])
    path = b.write(tmp_path / "chain.glb")
    side = sidecar(tmp_path, {n: 60 - 10 * i for i, n in enumerate(names)}, [2])
    pipeline.build(path, pipeline.BuildOptions(out_dir=tmp_path / "out", importance=side))
    ch = pipeline.load_character(path, side)
    r = runtime.rig(ch.skeleton, ch.order, anim.first_skin_ibms(ch.doc, ch.skeleton))
    assert r.pinned.tolist() == [True, False, False, True, False, False]
    got = loop_positions(ch, TIMES, 2)
    want = lod_positions(tmp_path / "out" / "chain.lod1.glb", TIMES)
    for n in want:
        for g, w in zip(got[n], want[n]):
            assert np.allclose(g, w, atol=1e-5)
