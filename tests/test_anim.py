"""The animation player against poses computed by hand, and against a plain per-node evaluator."""

from __future__ import annotations

import numpy as np
import pytest
import reference
from conftest import sample
from gltf_builder import Builder, rotation_z, translation
from hypothesis import given, settings
from hypothesis import strategies as st
from rig import quat_z

from skellod_cli import anim, transform
from skellod_cli.errors import UsageError
from skellod_cli.gltf_io import read

DEG = np.pi / 180


def arm(bend_keys=(0.0, 45.0, 90.0), interpolation="LINEAR", skinned_offset=None,
        weight_scale=1.0, ibm_last_row=None, morph=None):
    """Two-bone arm along +X, elbow bending about +Z at t = 0, 1, 2 s.

        Shoulder (0,0,0) -- Elbow (1,0,0)
    Vertices: (0.5,0,0) on the shoulder, (2,0,0) on the elbow, (1.5,0,0) half and half.
    weight_scale multiplies every weight; ibm_last_row replaces the IBMs' last row; morph is
    one (3, 3) POSITION target with default weight 1.
    """
    b = Builder()
    j = b.tree({"Shoulder": {"Elbow": {}}}, offset=(1.0, 0.0, 0.0))
    ibm = np.linalg.inv(b.world_matrices()[[j["Shoulder"], j["Elbow"]]])
    if ibm_last_row is not None:
        ibm[:, 3, :] = ibm_last_row
    skin = b.skin([j["Shoulder"], j["Elbow"]], inverse_bind_matrices=ibm)
    positions = [[0.5, 0, 0], [2.0, 0, 0], [1.5, 0, 0]]
    joints = [[0, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0]]
    weights = np.array([[1, 0, 0, 0], [1, 0, 0, 0], [0.5, 0.5, 0, 0]]) * weight_scale
    kw = dict(indices=[0, 1, 2], joints=joints, weights=weights)
    prim = b.morph_primitive(positions, [morph], **kw) if morph is not None else \
        b.primitive(positions, **kw)
    mesh = b.mesh([prim])
    if morph is not None:
        b.gltf["meshes"][mesh]["weights"] = [1.0]
    node = b.node("ArmMesh", mesh=mesh, skin=skin, translation=None if skinned_offset is None else list(skinned_offset))
    b.channels([(j["Elbow"], "rotation", [0, 1, 2], quat_z(np.array(bend_keys) * DEG),
                 interpolation)], name="Bend")
    return b.document("arm.glb"), node, j


def play(doc, node, times, clip=0):
    pose = anim.sample_locals(doc, clip, np.asarray(times, float))
    return anim.skinned_positions(doc, node, pose)[0]


def expected_arm(theta):
    """Hand-computed positions of the three arm vertices with the elbow bent by theta."""
    c, s = np.cos(theta), np.sin(theta)
    elbow_vertex = [1 + c, s, 0]
    shoulder_vertex = [0.5, 0, 0]
    half = 0.5 * np.array([1.5, 0, 0]) + 0.5 * np.array([1 + 0.5 * c, 0.5 * s, 0])
    return np.array([shoulder_vertex, elbow_vertex, half])


# -- the arm -----------------------------------------------------------------------------------


@pytest.mark.parametrize("degrees", [0.0, 45.0, 90.0])
def test_two_bone_arm_at_keys(degrees):
    doc, node, _ = arm()
    got = play(doc, node, [degrees / 45.0])
    assert np.allclose(got[0], expected_arm(degrees * DEG), atol=1e-6)


def test_arm_between_keys_slerps_at_constant_speed():
    doc, node, _ = arm()
    got = play(doc, node, [0.5, 1.25])
    assert np.allclose(got[0], expected_arm(22.5 * DEG), atol=1e-6)
    assert np.allclose(got[1], expected_arm(56.25 * DEG), atol=1e-6)


def test_arm_clamps_before_first_and_after_last_key():
    doc, node, _ = arm()
    got = play(doc, node, [-3.0, 0.0, 2.0, 10.0])
    assert np.allclose(got[0], expected_arm(0.0), atol=1e-6)
    assert np.allclose(got[1], expected_arm(0.0), atol=1e-6)
    assert np.allclose(got[2], expected_arm(90 * DEG), atol=1e-6)
    assert np.allclose(got[3], expected_arm(90 * DEG), atol=1e-6)


def test_whole_arm_turned_at_the_shoulder():
    doc, node, j = arm()
    doc.json["nodes"][j["Shoulder"]]["rotation"] = quat_z([90 * DEG])[0].tolist()
    got = play(doc, node, [2.0])[0]
    # Shoulder 90 deg, elbow 90 deg: the elbow vertex (one unit past the elbow) ends at (-1, 1).
    assert np.allclose(got[1], [-1, 1, 0], atol=1e-6)
    assert np.allclose(got[0], [0, 0.5, 0], atol=1e-6)


def test_skinned_node_transform_is_ignored():
    doc, node, _ = arm(skinned_offset=(100.0, 5.0, 0.0))
    assert np.allclose(play(doc, node, [1.0])[0], expected_arm(45 * DEG), atol=1e-6)


def test_rest_pose_is_the_bind_pose():
    doc, node, _ = arm()
    rest = anim.skinned_positions(doc, node, anim.sample_locals(doc, None))[0]
    assert rest.shape == (1, 3, 3)
    assert np.allclose(rest[0], [[0.5, 0, 0], [2, 0, 0], [1.5, 0, 0]], atol=1e-6)


def test_weights_that_do_not_sum_to_one_are_normalized():
    doc, node, _ = arm(weight_scale=3.0)
    assert np.allclose(play(doc, node, [1.0])[0], expected_arm(45 * DEG), atol=1e-6)


def test_non_affine_inverse_bind_matrices_are_read_as_affine():
    doc, node, _ = arm(ibm_last_row=[0.0, 0.0, 0.0, 0.0])  # as in Magnum's fixture
    assert np.allclose(play(doc, node, [2.0])[0], expected_arm(90 * DEG), atol=1e-6)


def test_joint_under_a_transformed_non_joint_node():
    """Armature (non-joint: at z=5, scale 2) -> Bone (joint, at x=1) bending 90 deg."""
    b = Builder()
    armature = b.node("Armature", translation=[0, 0, 5], scale=[2, 2, 2])
    bone = b.node("Bone", parent=armature, translation=[1, 0, 0])
    skin = b.skin([bone])
    # Bind pose: the bone sits at world (2, 0, 5); a vertex one world unit along +X from it.
    _, node = b.skinned_mesh(skin, [[3, 0, 5], [2, 0, 5], [2, 0, 5]], [[0, 0, 0, 0]] * 3,
                             [[1, 0, 0, 0]] * 3)
    b.channels([(bone, "rotation", [0, 1], quat_z([0, 90 * DEG]), "LINEAR")])
    got = play(b.document(), node, [0.0, 1.0])
    assert np.allclose(got[0, 0], [3, 0, 5], atol=1e-6)
    assert np.allclose(got[1, 0], [2, 1, 5], atol=1e-6)


def test_unskinned_mesh_follows_its_node():
    b = Builder()
    parent = b.node("Parent", translation=[0, 2, 0])
    mesh = b.mesh([b.primitive([[1, 0, 0], [0, 0, 0], [0, 1, 0]], [0, 1, 2])])
    node = b.node("Prop", parent=parent, mesh=mesh, rotation=quat_z([90 * DEG])[0].tolist())
    b.channels([(parent, "translation", [0, 1], [[0, 2, 0], [0, 4, 0]], "LINEAR")])
    got = play(b.document(), node, [0.5])[0]
    assert np.allclose(got, [[0, 4, 0], [0, 3, 0], [-1, 3, 0]], atol=1e-6)


def test_matrix_node_composes_in():
    b = Builder()
    root = b.node("Root", matrix=translation(0, 0, 3) @ rotation_z(90 * DEG))
    bone = b.node("Bone", parent=root, translation=[1, 0, 0])
    doc = b.document()
    world = anim.world_matrices(doc, anim.sample_locals(doc, None))
    assert np.allclose(world[0, bone] @ [0, 0, 0, 1], [0, 1, 3, 1], atol=1e-9)


# -- samplers ----------------------------------------------------------------------------------


KEYS = np.array([1.0, 2.0, 3.0])
VALUES = np.array([[10.0], [20.0], [30.0]])


def test_step():
    times = [0.5, 1.0, 1.5, 2.0, 2.99, 3.0, 4.0]
    got = anim.sample(KEYS, VALUES, "STEP", times)[:, 0]
    assert got.tolist() == [10, 10, 10, 20, 20, 30, 30]


def test_linear():
    got = anim.sample(KEYS, VALUES, "LINEAR", [0.0, 1.0, 1.5, 2.25, 3.0, 9.0])[:, 0]
    assert np.allclose(got, [10, 10, 15, 22.5, 30, 30])


def test_cubic_spline_uses_tangents_scaled_by_the_interval():
    # Keys at 0 and 2 (interval 2): v0 = 0 with out-tangent 1; v1 = 1 with in-tangent a1.
    keys = np.array([0.0, 2.0])
    for a1, expected in ((0.0, 0.75), (3.0, 0.0)):
        values = np.array([[[9.0], [0.0], [1.0]], [[a1], [1.0], [9.0]]])  # (k, in/value/out, c)
        got = anim.sample(keys, values, "CUBICSPLINE", [-1.0, 0.0, 1.0, 2.0, 5.0])[:, 0]
        # At s = 0.5: h10 * dt * b0 + h01 * v1 + h11 * dt * a1 = 0.125*2 + 0.5 - 0.125*2*a1.
        assert np.allclose(got, [0.0, 0.0, expected, 1.0, 1.0])


def test_cubic_spline_rotations_are_normalized():
    q = quat_z([0.0, 90 * DEG])
    values = np.stack([np.zeros_like(q), q, np.zeros_like(q)], axis=1)
    got = anim.sample([0.0, 1.0], values, "CUBICSPLINE", [0.5], rotation=True)
    assert np.isclose(np.linalg.norm(got[0]), 1.0)
    assert np.allclose(np.abs(got[0]), quat_z([45 * DEG])[0], atol=1e-9)


def test_slerp_takes_the_shortest_path():
    q0, q90 = quat_z([0.0, 90 * DEG])
    # -q90 is the same rotation; the short way from identity to it still passes 45 degrees.
    got = anim.sample([0.0, 1.0], np.stack([q0, -q90]), "LINEAR", [0.5], rotation=True)[0]
    want = quat_z([45 * DEG])[0]
    assert np.isclose(abs(np.dot(got, want)), 1.0)


def test_single_key_and_duplicate_key_times():
    assert np.allclose(anim.sample([1.0], [[5.0]], "LINEAR", [0.0, 7.0])[:, 0], [5, 5])
    got = anim.sample([0.0, 1.0, 1.0, 2.0], [[0.0], [1.0], [5.0], [6.0]], "LINEAR",
                      [0.5, 1.0, 1.5])[:, 0]
    assert np.allclose(got, [0.5, 5.0, 5.5])  # a jump at the duplicated time


def test_step_and_cubic_channels_in_a_document():
    b = Builder()
    n = b.node("N")
    tangents = np.zeros(3)
    cubic = np.array([tangents, [0, 0, 0], [2, 0, 0], [0, 0, 0], [4, 0, 0], tangents])
    b.channels([(n, "translation", [0, 2], cubic, "CUBICSPLINE"),
                (n, "scale", [0, 1], [[1, 1, 1], [3, 3, 3]], "STEP")])
    doc = b.document()
    pose = anim.sample_locals(doc, 0, np.array([0.0, 1.0, 3.0]))
    # Half way: h10 * dt * b0 + h01 * v1 = 0.125 * 2 * 2 + 0.5 * 4.
    assert np.allclose(pose.local[:, n, 0, 3], [0.0, 2.5, 4.0])
    assert np.allclose(pose.local[:, n, 0, 0], [1.0, 3.0, 3.0])  # STEP scale, clamped after


# -- morph targets -----------------------------------------------------------------------------


def test_morph_targets_with_animated_and_default_weights():
    b = Builder()
    base = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    d0 = np.array([[0, 0, 1], [0, 0, 1], [0, 0, 1]], float)
    d1 = np.array([[1, 0, 0], [0, 0, 0], [0, 0, 0]], float)
    mesh = b.morph_mesh(base, [d0, d1], weights=[0.5, 0.0])
    animated = b.node("Animated", mesh=mesh, translation=[0, 0, 10])
    by_mesh = b.node("MeshDefault", mesh=mesh)
    by_node = b.node("NodeDefault", mesh=mesh, weights=[0.0, 1.0])
    b.channels([(animated, "weights", [0, 1], [[0.0, 0.0], [1.0, 0.5]], "LINEAR")])
    doc = b.document()
    pose = anim.sample_locals(doc, 0, np.array([0.5]))
    got = anim.skinned_positions(doc, animated, pose)[0][0]
    assert np.allclose(got, base + 0.5 * d0 + 0.25 * d1 + [0, 0, 10])
    assert np.allclose(anim.skinned_positions(doc, by_mesh, pose)[0][0], base + 0.5 * d0)
    assert np.allclose(anim.skinned_positions(doc, by_node, pose)[0][0], base + d1)


def test_skinned_morph_target_moves_before_skinning():
    doc, node, _ = arm(morph=[[0, 0, 0], [0, 0, 0], [0, 0, 1]])
    got = play(doc, node, [2.0])[0]
    assert np.allclose(got[2], expected_arm(90 * DEG)[2] + [0, 0, 1], atol=1e-6)


# -- clips, times, composition -----------------------------------------------------------------


def test_clip_times_cover_fps_samples_and_every_key():
    b = Builder()
    n = b.node("N")
    b.channels([(n, "translation", [0.0, 0.05, 0.7], np.zeros((3, 3)), "LINEAR")], name="Walk")
    doc = b.document()
    times = anim.clip_times(doc, "Walk", fps=10)
    assert np.allclose(times, [0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7], atol=1e-7)
    assert anim.clip_times(doc, None).tolist() == [0.0]
    assert anim.clip_index(doc, "0") == 0
    with pytest.raises(UsageError, match="no animation named"):
        anim.clip_index(doc, "Run")
    with pytest.raises(UsageError):
        anim.clip_times(doc, 0, fps=0)


def test_world_matrices_match_a_per_node_walk_on_cesium_man():
    doc = read(sample("CesiumMan.glb"))
    pose = anim.sample_locals(doc, 0, np.array([0.0, 0.37, 1.5]))
    world = anim.world_matrices(doc, pose)
    nodes = doc.json["nodes"]
    parent = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    for t in range(3):
        for i in range(len(nodes)):
            want = pose.local[t, i]
            p = i
            while p in parent:
                p = parent[p]
                want = pose.local[t, p] @ want
            assert np.allclose(world[t, i], want, atol=1e-12)


def test_skinning_matches_the_plain_reference_evaluator():
    """Skin a sampled frame of Fox with skellod and with tests/reference.py (per-vertex loop)."""
    path = sample("Fox.glb")
    doc = read(path)
    t = 0.61
    pose = anim.sample_locals(doc, 1, np.array([t]))
    t_rest, r_rest, s_rest = anim.rest_trs(doc)
    overrides = {}
    for i, node in enumerate(doc.json["nodes"]):
        if "matrix" in node:
            continue
        tr, rot, sc = transform.decompose(pose.local[0, i][None])
        overrides[i] = {"translation": tr[0].tolist(), "rotation": rot[0].tolist(),
                        "scale": sc[0].tolist()}
    want = reference.skinned(reference.Gltf(path), overrides)
    for (n, p), points in want.items():
        got = anim.skinned_positions(doc, n, pose)[p][0]
        assert np.allclose(got, points, atol=1e-4 * reference.diagonal([points]))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3)), min_size=1,
                max_size=6),
       st.floats(-np.pi, np.pi), st.floats(0.2, 3.0))
def test_decompose_round_trips_trs(translations, angle, scale):
    t = np.array(translations)
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    q = np.tile(np.r_[axis * np.sin(angle / 2), np.cos(angle / 2)], (len(t), 1))
    s = np.full((len(t), 3), scale) * [1.0, 0.5, 2.0]
    m = transform.trs_matrices(t, q, s)
    assert np.allclose(transform.trs_matrices(*transform.decompose(m)), m, atol=1e-9)


def test_affine_inverse_handles_singular_scale():
    m = transform.trs_matrices(np.array([[1.0, 2, 3], [0, 0, 1]]), quat_z([0.3, 1.0]),
                          np.array([[1.0, 2, 3], [0, 1, 1]]))
    inv = transform.affine_inverse(m)
    assert np.allclose(inv[0] @ m[0], np.eye(4), atol=1e-12)
    assert np.all(np.isfinite(inv[1]))
