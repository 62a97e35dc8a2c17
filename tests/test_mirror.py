"""Mirror pairs: names, bind positions, the tie order, cuts that keep both sides, init, inspect,
validate."""

from __future__ import annotations

import json

import numpy as np
import pytest
from clitools import skellod
from conftest import SAMPLES, sample
from rig import Rig

from skellod_cli import character, pipeline
from skellod_cli import skeleton as skeleton_mod
from skellod_cli.config import LodSpec
from skellod_cli.gltf_io import read
from skellod_cli.ops import mirror
from skellod_cli.ops.order import pair_boundary, sort
from skellod_cli.sidecar import bone_count

HUMANOID = SAMPLES / "humanoid" / "humanoid.glb"


@pytest.mark.parametrize("left, right", [
    ("LeftArm", "RightArm"), ("mixamorig:LeftHand", "mixamorig:RightHand"),
    ("L_Arm", "R_Arm"), ("arm_l", "arm_r"), ("Arm.L", "Arm.R"), ("l_arm", "r_arm"),
    ("J_Bip_L_UpperArm", "J_Bip_R_UpperArm"), ("Bip01 L Thigh", "Bip01 R Thigh"),
    ("leg-left", "leg-right"), ("upperArmLeft", "upperArmRight"), ("LEFTEYE", "RIGHTEYE"),
    ("b_LeftLeg01_015", "b_RightLeg01_019"), ("lShldrBend", "rShldrBend"), ("HandL", "HandR"),
    ("Finger1L", "Finger1R"),
])
def test_side_markers_in_names(left, right):
    assert mirror.name_candidates([right, "Spine", left]) == [(2, 0)]


@pytest.mark.parametrize("names", [["Lid", "Rid"], ["Bright", "Bleft"], ["Upright", "Upleft"],
                                   ["Lower", "Rower"], ["lower", "rower"], ["ARML", "ARMR"]])
def test_words_that_only_look_like_sides_are_not_candidates(names):
    assert mirror.name_candidates(names) == []


def test_an_ambiguous_match_is_dropped():
    assert mirror.name_candidates(["Arm_L", "Arm_R", "arm_r"]) == []


def _figure(positions):
    """Root at the origin with four children named as two pairs; positions (4, 3)."""
    names = ["Root", "EyeL_socket", "Hand_L", "Hand_R", "Eye.L", "Eye.R"]
    parents = np.array([-1, 0, 0, 0, 0, 0])
    pos = np.vstack([[0, 0, 0], [0, 1, 0], positions])
    return names, parents, pos


def test_pairs_are_confirmed_by_mirrored_bind_positions():
    names, parents, pos = _figure([[1, 1, 0], [-1, 1, 0], [0.2, 2, 0.1], [-0.2, 2, 0.1]])
    assert mirror.pairs(names, parents, pos).tolist() == [[2, 3], [4, 5]]


def test_sides_that_are_not_mirrored_are_refused():
    # both "eyes" on the same side of the plane the hands define
    names, parents, pos = _figure([[1, 1, 0], [-1, 1, 0], [0.5, 2, 0.1], [0.9, 2, 0.1]])
    assert mirror.pairs(names, parents, pos).tolist() == [[2, 3]]


def test_pairs_need_mirrored_parents():
    names = ["Root", "Arm_L", "Arm_R", "Hand_L", "Hand_R"]
    pos = np.array([[0, 0, 0], [1, 0, 0], [-1, 0, 0], [2, 0, 0], [-2, 0, 0]], float)
    assert mirror.pairs(names, np.array([-1, 0, 0, 1, 2]), pos).tolist() == [[1, 2], [3, 4]]
    # Hand_R hangs from the root: not a mirror of Hand_L
    assert mirror.pairs(names, np.array([-1, 0, 0, 1, 0]), pos).tolist() == [[1, 2]]


def _skeleton_pairs(path):
    doc = read(path)
    sk = skeleton_mod.from_gltf(doc.json, doc.name)
    return sk, character.mirror_pairs(doc, sk)


@pytest.mark.parametrize("name, count", [("Fox.glb", 7), ("RobotExpressive.glb", 18),
                                         ("greenman.glb", 4), ("character-female-a.glb", 2),
                                         ("CesiumMan.glb", 0)])
def test_pairs_of_real_characters(name, count):
    sk, pairs = _skeleton_pairs(sample(name))
    assert len(pairs) == count
    for a, b in pairs:
        assert mirror.side_keys(sk.names[a])[0][1] == 0 and mirror.side_keys(sk.names[b])[0][1] == 1


def test_humanoid_pairs_every_limb_joint():
    sk, pairs = _skeleton_pairs(HUMANOID)
    assert len(pairs) == 23
    named = {sk.names[a]: sk.names[b] for a, b in pairs}
    assert named["LeftUpperArm"] == "RightUpperArm" and named["LeftToe"] == "RightToe"


# -- the order and the cuts ----------------------------------------------------------------------


def test_ties_go_shallower_first_then_pairs_side_by_side():
    #   0 root
    #   ├── 1 ArmL ── 2 HandL
    #   ├── 3 Tail
    #   └── 4 ArmR ── 5 HandR
    parents = np.array([-1, 0, 1, 0, 0, 4])
    pairs = np.array([[1, 4], [2, 5]])
    order = sort(np.ones(6), parents, pairs)
    assert list(order.new_to_old) == [0, 1, 4, 3, 2, 5]
    assert list(order.partner) == [-1, 2, 1, -1, 5, 4]
    # without pairs the input order decides within a depth
    assert list(sort(np.ones(6), parents).new_to_old) == [0, 1, 3, 4, 2, 5]


def test_a_cut_never_keeps_one_side_of_a_pair():
    parents = np.array([-1, 0, 1, 0, 0, 4])
    order = sort(np.ones(6), parents, np.array([[1, 4], [2, 5]]))
    assert [pair_boundary(order, k) for k in range(1, 7)] == [1, 1, 3, 4, 4, 6]
    assert bone_count(LodSpec(line=1, bones=2), order, None) == 1
    assert bone_count(LodSpec(line=1, percent=50.0), order, None) == 3


def test_every_joint_tied_at_half_keeps_both_arms_and_both_legs(tmp_path):
    side = tmp_path / "tied.yaml"
    for bones in ('"50%"', '"25%"', "20", "6"):
        side.write_text(f"skellod: 1\ndefault_importance: 1\nlods:\n  - bones: {bones}\n")
        ch = pipeline.load_character(HUMANOID, side)
        kept = {ch.skeleton.names[j] for j in ch.order.new_to_old[:pipeline.plan_lods(ch)[1].bones]}
        for a, b in ch.pairs:
            assert (ch.skeleton.names[a] in kept) == (ch.skeleton.names[b] in kept), bones
        if bones == '"50%"':
            assert {"LeftUpperArm", "RightUpperArm", "LeftUpperLeg", "RightUpperLeg"} <= kept


def test_a_tie_cut_rounds_down_and_the_manifest_records_what_is_kept(tmp_path):
    side = tmp_path / "humanoid.skellod.yaml"
    # the spine first; then shoulders (a pair) tie at depth 5 with the neck
    side.write_text("skellod: 1\ndefault_importance: 1\nimportance:\n  Hips: 9\n  Spine: 9\n"
                    "  Spine1: 9\n  Spine2: 9\n  Chest: 9\nlods:\n  - bones: 6\n")
    result = pipeline.build(HUMANOID, pipeline.BuildOptions(out_dir=tmp_path / "out",
                                                            importance=side))
    lod = result.manifest["lods"][1]
    kept = [j["name"] for j in result.manifest["joints"][:lod["bones"]]]
    # the sixth joint would be LeftUpperLeg without RightUpperLeg
    assert lod["bones"] == 5
    assert "LeftUpperLeg" not in kept and "RightUpperLeg" not in kept


# -- init, inspect, validate ---------------------------------------------------------------------


def test_init_gives_both_sides_the_same_importance(tmp_path, capsys):
    out = tmp_path / "fox.yaml"
    assert skellod(capsys, "init", sample("Fox.glb"), "-o", out).code == 0
    from skellod_cli import config

    values = {r.key: r.value for r in config.load(out).rules}
    sk, pairs = _skeleton_pairs(sample("Fox.glb"))
    for a, b in pairs:
        assert values[sk.names[a]] == values[sk.names[b]]


def test_inspect_lists_the_pairs(capsys):
    run = skellod(capsys, "inspect", sample("Fox.glb"), "--json")
    pairs = json.loads(run.out)["mirror_pairs"]
    assert {"left": "b_LeftHand_011", "right": "b_RightHand_08"} in pairs
    text = skellod(capsys, "inspect", sample("Fox.glb")).out
    assert "mirror pairs (7)" in text and "b_LeftHand_011" in text.split("mirror pairs")[1]


def test_validate_warns_when_importances_split_a_pair(tmp_path, capsys):
    side = tmp_path / "split.yaml"
    side.write_text("skellod: 1\ndefault_importance: 1\nimportance:\n  b_LeftUpperArm_09: 5\n"
                    "  b_RightUpperArm_06: 5\n  b_LeftHand_011: 3\n")
    run = skellod(capsys, "validate", sample("Fox.glb"), "-i", side, "--json")
    found = [f for f in json.loads(run.out)["findings"] if f["code"] == "mirror-split"]
    # the hand, and the forearm whose effective importance the hand raises
    assert len(found) == 2 and "b_LeftHand_011" in found[1]["message"] + found[0]["message"]
    assert {f["severity"] for f in found} == {"warning"}
    side.write_text("skellod: 1\ndefault_importance: 1\nimportance:\n  \"*Hand*\": 3\n")
    run = skellod(capsys, "validate", sample("Fox.glb"), "-i", side, "--json")
    assert not [f for f in json.loads(run.out)["findings"] if f["code"] == "mirror-split"]


def test_a_rig_with_unnamed_sides_has_no_pairs():
    rig = Rig()
    j = rig.tree({"Root": {"_a": {}, "_b": {}}})
    rig.skin(list(j.values()))
    sk = skeleton_mod.from_gltf(rig.to_json(), "rig.gltf")
    assert mirror.name_candidates(sk.names) == []
