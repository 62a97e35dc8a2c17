"""`skellod validate`: every rule on a tiny rig built in code, the renderers, and real exports."""

from __future__ import annotations

import json
import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import glb
import numpy as np
import pytest
import rig as R
from conftest import ROOT, SAMPLE_FILES, error_codes, sample, validate_files

from skellod_cli import validate as V
from skellod_cli.errors import UsageError

CESIUM = sample("CesiumMan.glb")
CESIUM_SEP = sample("CesiumMan.gltf")
FOX = sample("Fox.glb")
MAGNUM = sample("skin-multiple-sets.gltf")
ROBOT = sample("RobotExpressive.glb")
GREENMAN = sample("greenman.glb")
DOCS = ROOT / "README.md"

# The base rig, clean under every rule:
#
#   Root            node 0, joint 0
#   └── Hips        node 1, joint 1
#       ├── Spine   node 2, joint 2
#       │   └── Head    node 3, joint 3
#       └── Tail    node 4, joint 4
#   Body            node 5: a 10-vertex strip skinned to all five joints
#
# Vertex i gives 0.75 to joint i % 5 and 0.25 to joint (i + 1) % 5. One animation nods the head.
TREE = {"Root": {"Hips": {"Spine": {"Head": {}}, "Tail": {}}}}
NAMES = ["Root", "Hips", "Spine", "Head", "Tail"]
V_COUNT = 10

SIDECAR = """\
skellod: 1
default_importance: 1
importance:
  Root: 100
  Hips: 90
  Spine: 50
  Head: 40
  Tail: 10
"""


def influences(n: int = V_COUNT, joints: int = 5):
    """(n, 4) joints and weights of the base rig's strip."""
    i = np.arange(n)
    j = np.zeros((n, 4), np.int64)
    w = np.zeros((n, 4))
    j[:, 0], j[:, 1] = i % joints, (i + 1) % joints
    w[:, 0], w[:, 1] = 0.75, 0.25
    return j, w


def base(joints=None, weights=None, weights_type=R.FLOAT, skin_kw=None, extra=None):
    """The base rig; `extra(rig, nodes)` runs before the skin is made (to add joints)."""
    rig = R.Rig()
    nodes = rig.tree(TREE)
    if extra:
        extra(rig, nodes)
    skin = rig.skin([nodes[n] for n in nodes], **(skin_kw or {}))
    dj, dw = influences()  # joints added by `extra` get no weight
    positions = np.stack([np.zeros(V_COUNT), np.arange(V_COUNT) * 0.5, np.zeros(V_COUNT)], axis=1)
    rig.skinned_mesh(skin, positions, dj if joints is None else joints,
                     dw if weights is None else weights, name="Body", weights_type=weights_type)
    rig.animation([(nodes["Head"], "rotation", [0.0, 0.5, 1.0], R.quat_z([0.0, 0.3, 0.0]))],
                  name="Nod")
    return rig, nodes


def check(tmp_path: Path, rig: R.Rig, name: str = "rig.gltf", sidecar: str | None = None,
          **options) -> V.Report:
    path = rig.write(tmp_path / name)
    if sidecar is not None:
        (tmp_path / (path.stem + ".skellod.yaml")).write_text(sidecar)
    return V.run([path], V.ValidateOptions(**options))


def codes(report: V.Report) -> set[str]:
    return {f.code for f in report.findings}


def only(report: V.Report, code: str) -> V.Finding:
    found = [f for f in report.findings if f.code == code]
    assert len(found) == 1, [f.message for f in report.findings]
    return found[0]


def junit(report: V.Report) -> ET.Element:
    return ET.fromstring(V.render_junit(report))


# -- the base rig and the report shape ---------------------------------------------------------


def test_base_rig_is_clean(tmp_path):
    report = check(tmp_path, base()[0], sidecar=SIDECAR + "lods:\n  - bones: 4\n  - bones: 2\n",
                   profile="mobile")
    assert report.findings == []
    assert report.exit_code == 0
    assert report.files == [str(tmp_path / "rig.gltf")]
    ran = report.results[0].rules
    assert set(ran) == set(V.RULES) - {"no-files", "no-skins", "data-compressed"}


def test_json_shape(tmp_path):
    rig, nodes = base()
    rig.gltf["nodes"][nodes["Tail"]]["name"] = "Head"
    out = V.render_json(check(tmp_path, rig))
    assert set(out) == {"files", "findings", "summary"}
    assert out["files"] == [str(tmp_path / "rig.gltf")]
    for f in out["findings"]:
        assert set(f) == {"file", "code", "severity", "message", "pointer", "khronos", "count"}
        assert f["khronos"] == V.RULES[f["code"]][1] and f["count"] >= 1
        assert f["code"] in V.RULES and f["severity"] in V.SEVERITIES and f["message"]
    assert out["summary"]["errors"] == 1 and out["summary"]["exit_code"] == 1
    assert out["summary"]["files"] == 1 and out["summary"]["codes"] == {"joint-name-duplicate": 1}
    json.dumps(out)  # plain JSON types only


def test_every_rule_is_documented():
    text = DOCS.read_text()
    for code, (severity, khronos, _) in V.RULES.items():
        row = re.search(rf"^\|\s*`{re.escape(code)}`\s*\|\s*(\w+)\s*\|\s*([^|]*?)\s*\|", text, re.M)
        assert row, f"{code} is not in {DOCS.name}"
        assert row.group(1) == severity, code
        assert row.group(2) == (f"`{khronos}`" if khronos else ""), code
    for name, profile in V.PROFILES.items():
        row = re.search(rf"^\|\s*`{name}`\s*\|\s*(\d+)\s*\|\s*(\d+)\s*\|\s*(\d+)\s*\|", text, re.M)
        assert row, f"profile {name} is not in {DOCS.name}"
        assert tuple(map(int, row.groups())) == (profile.max_bones, profile.max_influences,
                                                 profile.max_depth)


# -- node graph and skins ----------------------------------------------------------------------


def test_hierarchy_cycle(tmp_path):
    # Head lists Hips as a child: Hips -> Spine -> Head -> Hips. Hips then has two parents too.
    rig, nodes = base()
    rig.gltf["nodes"][nodes["Head"]]["children"] = [nodes["Hips"]]
    report = check(tmp_path, rig)
    assert "hierarchy-two-parents" in codes(report)
    assert report.exit_code == 1
    # A pure cycle, with no second parent: Spine <-> Head, cut loose from Hips.
    rig, nodes = base()
    rig.gltf["nodes"][nodes["Hips"]]["children"] = [nodes["Tail"]]
    rig.gltf["nodes"][nodes["Head"]]["children"] = [nodes["Spine"]]
    rig.gltf["scenes"] = [{"nodes": [0, 5]}]
    report = check(tmp_path, rig)
    found = only(report, "hierarchy-cycle")
    assert found.severity == "error" and "'Spine'" in found.message and "'Head'" in found.message
    assert found.pointer.startswith("/nodes/") and "/children/" in found.pointer
    assert report.exit_code == 1


def test_hierarchy_self_child(tmp_path):
    rig, nodes = base()
    rig.gltf["nodes"][nodes["Tail"]]["children"] = [nodes["Tail"]]
    report = check(tmp_path, rig)
    found = only(report, "hierarchy-cycle")
    assert "'Tail' (node 4) lists itself" in found.message
    assert found.pointer == "/nodes/4/children/0"
    # Tail already has Hips: listing itself is a second parent, as the glTF-Validator counts
    assert codes(report) == {"hierarchy-cycle", "hierarchy-two-parents"}
    assert only(report, "hierarchy-two-parents").pointer == "/nodes/4/children/0"


def test_hierarchy_two_parents(tmp_path):
    rig, nodes = base()
    rig.gltf["nodes"][nodes["Spine"]]["children"].append(nodes["Tail"])
    report = check(tmp_path, rig)
    found = only(report, "hierarchy-two-parents")
    assert "'Tail' (node 4) is a child of both 'Hips' (node 1) and 'Spine' (node 2)" in found.message
    assert found.pointer == "/nodes/2/children/1"
    assert codes(report) == {"hierarchy-two-parents"} and report.exit_code == 1


def test_child_listed_twice(tmp_path):
    rig, nodes = base()
    rig.gltf["nodes"][nodes["Hips"]]["children"].append(nodes["Tail"])
    report = check(tmp_path, rig)
    found = only(report, "child-duplicate")
    assert "'Hips' (node 1) lists 'Tail' (node 4) twice as a child" in found.message
    assert found.khronos == "DUPLICATE_ELEMENTS" and found.pointer == "/nodes/1/children/2"
    # the validator also counts the second entry as a second parent; Tail keeps its parent
    assert codes(report) == {"child-duplicate", "hierarchy-two-parents"}


def test_joint_listed_twice(tmp_path):
    rig, nodes = base(skin_kw={})
    rig.gltf["skins"][0]["joints"].append(nodes["Hips"])
    # one more inverse bind matrix so only the duplicate is wrong
    rig.gltf["skins"][0]["inverseBindMatrices"] = rig.accessor(
        np.tile(np.eye(4).reshape(16), (6, 1)), R.FLOAT, "MAT4")
    report = check(tmp_path, rig)
    found = only(report, "joint-duplicate")
    assert "skin 0 lists 'Hips' (node 1) twice" in found.message and "entries 1 and 5" in found.message
    assert found.pointer == "/skins/0/joints/5"
    assert codes(report) == {"joint-duplicate"} and report.exit_code == 1


def test_ibm_count(tmp_path):
    rig, _ = base()
    rig.gltf["skins"][0]["inverseBindMatrices"] = rig.accessor(
        np.tile(np.eye(4).reshape(16), (3, 1)), R.FLOAT, "MAT4")
    report = check(tmp_path, rig)
    found = only(report, "ibm-count")
    assert "3 inverse bind matrices" in found.message and "5 joints" in found.message
    assert found.pointer == "/skins/0/inverseBindMatrices"
    assert report.exit_code == 1  # reported as a finding, not as an unreadable file


def test_ibm_not_affine(tmp_path):
    ibm = np.tile(np.eye(4), (5, 1, 1))
    ibm[2, 3] = [0.0, 0.5, 0.0, 1.0]
    report = check(tmp_path, base(skin_kw={"inverse_bind_matrices": ibm})[0])
    found = only(report, "ibm-not-affine")
    assert "'Spine' (node 2)" in found.message and "(0, 0.5, 0, 1)" in found.message
    assert codes(report) == {"ibm-not-affine"} and report.exit_code == 1


def test_ibm_not_invertible(tmp_path):
    ibm = np.tile(np.eye(4), (5, 1, 1))
    ibm[3, :3, :3] = np.diag([1.0, 0.0, 1.0])  # flattened
    ibm[4, :3, :3] = np.diag([1.0, 1.0, 1e-9])  # as good as flat
    report = check(tmp_path, base(skin_kw={"inverse_bind_matrices": ibm})[0])
    found = only(report, "ibm-not-invertible")
    assert "2 inverse bind matrices" in found.message
    assert "'Head' (node 3)" in found.message and "'Tail' (node 4)" in found.message
    assert codes(report) == {"ibm-not-invertible"}
    # glTF does not forbid singular matrices: a warning, which only --strict makes fail
    assert found.severity == "warning" and report.exit_code == 0
    assert check(tmp_path, base(skin_kw={"inverse_bind_matrices": ibm})[0],
                 strict=True).exit_code == 1
    # NaN: refused by the reader when it decodes, counted in the stored values all the same
    ibm[:] = np.eye(4)
    ibm[1, 0, 0] = ibm[2, 1, 2] = np.nan
    report = check(tmp_path, base(skin_kw={"inverse_bind_matrices": ibm})[0])
    found = only(report, "ibm-not-finite")
    assert found.count == 2 and found.khronos == "ACCESSOR_INVALID_FLOAT"
    assert codes(report) == {"ibm-not-finite"} and report.exit_code == 1


def test_no_common_root(tmp_path):
    # A second root joint beside Root: Root and Prop share no ancestor.
    def prop(rig, nodes):
        nodes["Prop"] = rig.node("Prop")

    report = check(tmp_path, base(extra=prop)[0])
    found = only(report, "no-common-root")
    assert "2 separate root nodes" in found.message and "'Prop'" in found.message
    assert found.pointer == "/skins/0/joints"
    # Prop is unweighted too; nothing else.
    assert codes(report) == {"no-common-root", "joint-unweighted"} and report.exit_code == 1


def test_common_root_may_be_a_non_joint_node(tmp_path):
    # Armature (not a joint) holds both roots: there is a common root.
    rig = R.Rig()
    arm = rig.node("Armature")
    a, b = rig.node("A", parent=arm), rig.node("B", parent=arm)
    skin = rig.skin([a, b])
    j, w = influences(joints=2)
    rig.skinned_mesh(skin, np.zeros((V_COUNT, 3)), j, w)
    assert check(tmp_path, rig).findings == []


def test_skeleton_not_common_ancestor(tmp_path):
    rig, nodes = base()
    rig.gltf["skins"][0]["skeleton"] = nodes["Spine"]
    report = check(tmp_path, rig)
    found = only(report, "skeleton-not-common-ancestor")
    assert "skeleton 'Spine' (node 2) is not an ancestor of 3 of its joints" in found.message
    assert found.pointer == "/skins/0/skeleton"
    assert codes(report) == {"skeleton-not-common-ancestor"}
    rig.gltf["skins"][0]["skeleton"] = nodes["Root"]
    assert check(tmp_path, rig).findings == []


# -- names -------------------------------------------------------------------------------------


def test_joint_name_duplicate(tmp_path):
    rig, nodes = base()
    rig.gltf["nodes"][nodes["Tail"]]["name"] = "Head"
    report = check(tmp_path, rig)
    found = only(report, "joint-name-duplicate")
    assert found.severity == "error" and "2 joints are named 'Head': nodes 3, 4" in found.message
    assert found.pointer == "/nodes/4/name"
    assert report.exit_code == 1


def test_joint_unnamed(tmp_path):
    rig, nodes = base()
    del rig.gltf["nodes"][nodes["Tail"]]["name"]
    report = check(tmp_path, rig)
    found = only(report, "joint-unnamed")
    assert found.severity == "warning" and "node 4 (unnamed)" in found.message
    assert "'#<node>'" in found.message
    assert report.exit_code == 0


# -- vertices ----------------------------------------------------------------------------------


def test_joints_out_of_range(tmp_path):
    j, w = influences()
    j[3, 2], w[3] = 7, [0.5, 0.25, 0.25, 0.0]
    j[4, 3] = 9  # zero weight, still out of range
    report = check(tmp_path, base(joints=j, weights=w)[0])
    found = only(report, "joints-out-of-range")
    assert "mesh 0 ('Body') primitive 0: 2 vertices use JOINTS indices up to 9" in found.message
    assert "skin 0 has 5 joints (1 of these vertices give them weight)" in found.message
    assert found.pointer == "/meshes/0/primitives/0/attributes/JOINTS_0"
    assert found.khronos == "ACCESSOR_JOINTS_INDEX_OOB" and found.count == 2  # per component
    # like the glTF-Validator, a weight on an index past the skin is not summed
    assert codes(report) == {"joints-out-of-range", "weights-not-normalized"}
    assert report.exit_code == 1


def test_weights_negative(tmp_path):
    j, w = influences()
    w[2] = [1.25, -0.25, 0, 0]
    report = check(tmp_path, base(joints=j, weights=w)[0])
    found = only(report, "weights-negative")
    assert "1 of 10 vertices have negative weights (down to -0.25)" in found.message
    assert found.khronos == "ACCESSOR_WEIGHTS_NEGATIVE" and found.count == 1
    # a negative weight is not summed, so the vertex sums to 1.25
    assert codes(report) == {"weights-negative", "weights-not-normalized"}
    assert report.exit_code == 1
    w[4, 1] = np.nan
    found = only(check(tmp_path, base(joints=j, weights=w)[0]), "weights-negative")
    assert "2 of 10 vertices" in found.message and "1 with NaN or infinity" in found.message


def test_skin_attributes_invalid(tmp_path):
    rig, _ = base()
    attrs = rig.gltf["meshes"][0]["primitives"][0]["attributes"]
    rig.gltf["accessors"][attrs["WEIGHTS_0"]]["count"] = V_COUNT - 2
    rig.gltf["accessors"][attrs["JOINTS_0"]]["componentType"] = R.SHORT  # signed: not allowed
    report = check(tmp_path, rig)
    # the validator compares each attribute's count with the first one's, and names the one
    found = only(report, "skin-attributes-count")
    assert "WEIGHTS_0 8 vertices against 10 in POSITION" in found.message and found.count == 1
    assert found.pointer == "/meshes/0/primitives/0/attributes/WEIGHTS_0"
    assert found.khronos == "MESH_PRIMITIVE_UNEQUAL_ACCESSOR_COUNT"
    # the format is the validator's MESH_PRIMITIVE_ATTRIBUTES_ACCESSOR_INVALID_FORMAT, per attribute
    found = only(report, "skin-attributes-format")
    assert "JOINTS_0 is VEC4 of component type 5122" in found.message and found.count == 1
    assert found.pointer == "/meshes/0/primitives/0/attributes/JOINTS_0"
    assert found.khronos == "MESH_PRIMITIVE_ATTRIBUTES_ACCESSOR_INVALID_FORMAT"
    assert codes(report) == {"skin-attributes-count", "skin-attributes-format"}
    assert report.exit_code == 1
    # listed before POSITION, the influences are what the validator compares POSITION with
    prim = rig.gltf["meshes"][0]["primitives"][0]
    prim["attributes"] = {k: prim["attributes"][k] for k in ("JOINTS_0", "WEIGHTS_0", "POSITION")}
    rig.gltf["accessors"][attrs["JOINTS_0"]]["componentType"] = R.UNSIGNED_SHORT
    rig.gltf["accessors"][attrs["WEIGHTS_0"]]["count"] = V_COUNT
    rig.gltf["accessors"][attrs["POSITION"]]["count"] = V_COUNT - 2
    report = check(tmp_path, rig)
    assert not [f for f in report.findings if f.code == "skin-attributes-count"]
    found = only(report, "skin-attributes-invalid")
    assert "counts differ: JOINTS_0 10, WEIGHTS_0 10, POSITION 8" in found.message


def test_node_transforms_follow_the_validator(tmp_path):
    rig, nodes = base()
    gltf = rig.gltf
    gltf["nodes"][nodes["Spine"]]["rotation"] = [0.0, 0.0, 0.0, 0.99]  # off unit length
    gltf["nodes"][nodes["Tail"]]["rotation"] = [0.0, 0.0, 0.0, 0.995]  # within the tolerance
    gltf["nodes"][nodes["Head"]]["rotation"] = [0.0, 0.0, 1.5, -1.5]  # two components past 1
    gltf["nodes"][nodes["Root"]].update(matrix=list(np.eye(4).reshape(-1)), scale=[1, 1, 1])
    report = check(tmp_path, rig)
    found = only(report, "node-rotation-not-unit")
    assert found.khronos == "ROTATION_NON_UNIT" and found.count == 1
    assert found.pointer == f"/nodes/{nodes['Spine']}/rotation"
    found = only(report, "node-rotation-out-of-range")  # not also called not unit
    assert found.khronos == "VALUE_NOT_IN_RANGE" and found.count == 2
    assert found.pointer == f"/nodes/{nodes['Head']}/rotation/2"
    found = only(report, "node-matrix-and-trs")
    assert found.khronos == "NODE_MATRIX_TRS" and found.pointer == f"/nodes/{nodes['Root']}/matrix"
    assert report.exit_code == 1


def test_weights_not_normalized_float(tmp_path):
    j, w = influences()
    w[:3] *= 0.9
    w[5] = 0
    report = check(tmp_path, base(joints=j, weights=w)[0])
    found = only(report, "weights-not-normalized")
    assert found.severity == "error"  # a MUST of the glTF specification
    assert "4 of 10 vertices" in found.message and "1 have no weight at all" in found.message
    assert found.pointer == "/meshes/0/primitives/0/attributes/WEIGHTS_0"
    assert found.khronos == "ACCESSOR_WEIGHTS_NON_NORMALIZED" and found.count == 4
    assert report.exit_code == 1
    # a studio whose engine renormalizes relaxes the rule, unless --strict
    relaxed = check(tmp_path, base(joints=j, weights=w)[0], profile="renormalizing")
    assert only(relaxed, "weights-not-normalized").severity == "warning"
    assert relaxed.exit_code == 0
    assert check(tmp_path, base(joints=j, weights=w)[0], profile="renormalizing",
                 strict=True).exit_code == 1


def test_weights_not_normalized_bytes(tmp_path):
    # Normalized unsigned bytes must sum to exactly 255.
    j, _ = influences()
    w = np.zeros((V_COUNT, 4), np.uint8)
    w[:, 0], w[:, 1] = 191, 64
    assert check(tmp_path, base(joints=j, weights=w, weights_type=R.UNSIGNED_BYTE)[0]).findings == []
    w[7, 1] = 63
    report = check(tmp_path, base(joints=j, weights=w, weights_type=R.UNSIGNED_BYTE)[0])
    assert "1 of 10 vertices" in only(report, "weights-not-normalized").message


def test_weights_duplicate_joint(tmp_path):
    j, w = influences()
    j[6, 1] = j[6, 0]
    j[7, 2], w[7, 2] = j[7, 0], 0.0  # a repeated joint without weight is harmless
    report = check(tmp_path, base(joints=j, weights=w)[0])
    found = only(report, "weights-duplicate-joint")
    assert "1 of 10 vertices name the same joint in two slots" in found.message
    assert found.khronos == "ACCESSOR_JOINTS_INDEX_DUPLICATE" and found.severity == "error"
    # the repeated joint's weight is not summed again, as in the glTF-Validator
    # ... but a zero-weight slot should name joint 0
    assert codes(report) == {"weights-duplicate-joint", "weights-not-normalized",
                             "joints-zero-weight"}
    assert only(report, "joints-zero-weight").count == 1
    assert report.exit_code == 1


def test_influences_over_target(tmp_path):
    # Eight influences per vertex in two sets: fine without a target, too many for mobile.
    j = np.tile(np.arange(8) % 5, (V_COUNT, 1))
    j[:, 5:] = [[0, 1, 2]]  # joints 0..4, then 0, 1, 2 again: 5 distinct
    w = np.full((V_COUNT, 8), 1 / 8)
    rig = base(joints=j, weights=w)[0]
    assert "influences-over-target" not in codes(check(tmp_path, rig))
    report = check(tmp_path, rig, max_influences=4)
    found = only(report, "influences-over-target")
    assert "10 of 10 vertices have more than 4 influences (up to 5" in found.message
    assert "--max-influences" in found.message and found.pointer == "/meshes/0/primitives/0"
    assert report.exit_code == 1
    assert "influences-over-target" not in codes(check(tmp_path, rig, max_influences=5))


def test_bones_over_target(tmp_path):
    report = check(tmp_path, base()[0], max_bones=4)
    found = only(report, "bones-over-target")
    assert "skin 0 has 5 joints, more than the target of 4 (--max-bones)" in found.message
    assert found.pointer == "/skins/0/joints" and report.exit_code == 1
    assert check(tmp_path, base()[0], max_bones=5).findings == []


def test_depth_over_target(tmp_path):
    report = check(tmp_path, base()[0], max_depth=3)
    found = only(report, "depth-over-target")
    assert "1 joint(s) are deeper than the target of 3" in found.message
    assert "'Head' (node 3), is at depth 4" in found.message and found.pointer == "/nodes/3"
    assert check(tmp_path, base()[0], max_depth=4).findings == []


def test_joint_unweighted(tmp_path):
    # A stray chain under Head, weighted by no vertex:
    #   Head
    #   └── Ear        (stray)
    #       └── EarTip (stray)
    def ears(rig, nodes):
        nodes["Ear"] = rig.node("Ear", parent=nodes["Head"])
        nodes["EarTip"] = rig.node("EarTip", parent=nodes["Ear"])

    report = check(tmp_path, base(extra=ears)[0])
    found = only(report, "joint-unweighted")
    assert found.severity == "warning"
    assert "joint 'Ear' (node 5) carries no skin weight" in found.message
    assert "its 1 descendant joints: 'EarTip' (node 6)" in found.message
    assert found.pointer == "/nodes/5"
    assert codes(report) == {"joint-unweighted"} and report.exit_code == 0


def test_joint_with_rigid_mesh_is_not_stray(tmp_path):
    #   Head
    #   └── Helmet (joint, no weight)
    #       └── HelmetMesh (an unskinned mesh node it carries)
    def helmet(rig, nodes):
        nodes["Helmet"] = rig.node("Helmet", parent=nodes["Head"])
        mesh = rig.mesh([rig.primitive(np.zeros((3, 3)), [0, 1, 2])])
        rig.node("HelmetMesh", parent=nodes["Helmet"], mesh=mesh)

    assert check(tmp_path, base(extra=helmet)[0]).findings == []


def test_joint_without_own_weight_but_weighted_child_is_fine(tmp_path):
    j, w = influences()
    j[j == 1] = 3  # Hips gets no weight of its own; Spine, below it, does
    assert check(tmp_path, base(joints=j, weights=w)[0]).findings == []


# -- sidecar -----------------------------------------------------------------------------------


def test_sidecar_invalid(tmp_path):
    text = SIDECAR + "lod:\n  - bones: 3\nvalidate:\n  max_bones: many\n"
    report = check(tmp_path, base()[0], sidecar=text)
    found = [f for f in report.findings if f.code == "sidecar-invalid"]
    assert [f.line for f in found] == [9, 12]
    assert "rig.skellod.yaml line 9: unknown key 'lod'; did you mean 'lods'?" in found[0].message
    assert found[0].sidecar == str(tmp_path / "rig.skellod.yaml") and found[0].pointer is None
    assert codes(report) == {"sidecar-invalid"} and report.exit_code == 1


def test_sidecar_that_is_not_yaml_makes_the_file_unreadable(tmp_path):
    # a sidecar that cannot be parsed at all is refused as a whole, as every command does
    report = check(tmp_path, base()[0], sidecar="skellod: 1\nimportance: [\n")
    assert "line 3" in only(report, "unreadable").message
    assert report.exit_code == 2


def test_sidecar_content_problem_is_a_finding(tmp_path):
    report = check(tmp_path, base()[0], sidecar="skellod: 1\nimportance:\n  No: 3\n")
    assert only(report, "sidecar-invalid").line == 3
    assert report.exit_code == 1


def test_sidecar_unmatched_name(tmp_path):
    report = check(tmp_path, base()[0], sidecar=SIDECAR.replace("Head:", "Haed:")
                   + '  "*Finger*": 3\n')
    found = [f for f in report.findings if f.code == "sidecar-unmatched-name"]
    assert len(found) == 2 and found[0].line == 7
    assert "'Haed' matches no joint; did you mean 'Head'?" in found[0].message
    assert "pattern '*Finger*' matches no joint" in found[1].message
    assert codes(report) == {"sidecar-unmatched-name"} and report.exit_code == 1


def test_sidecar_uncovered_joint(tmp_path):
    text = SIDECAR.replace("default_importance: 1\n", "").replace("  Tail: 10\n", "")
    report = check(tmp_path, base()[0], sidecar=text)
    found = only(report, "sidecar-uncovered-joint")
    assert "1 joint(s) have no importance and there is no default_importance: Tail" in found.message
    assert codes(report) == {"sidecar-uncovered-joint"} and report.exit_code == 1


def test_sidecar_given_with_option(tmp_path):
    side = tmp_path / "other.yaml"
    side.write_text(SIDECAR.replace("Head:", "Haed:"))
    path = base()[0].write(tmp_path / "rig.glb")
    report = V.run([path], V.ValidateOptions(importance=side))
    assert only(report, "sidecar-unmatched-name").sidecar == str(side)
    with pytest.raises(UsageError):
        V.run([path], V.ValidateOptions(importance=tmp_path / "missing.yaml"))


def test_importance_inversion(tmp_path):
    # Head (70) outranks its parent Spine (50): Spine's effective importance becomes 70.
    # Order: Root 100, Hips 90, Spine 70, Head 70, Tail 10.
    # LOD1 keeps 4 (threshold 70): Spine is in only because of Head -> 1 extra joint.
    # LOD2 keeps 2 (threshold 90): Head is out on its own -> no extra joint.
    text = SIDECAR.replace("Head: 40", "Head: 70") + "lods:\n  - bones: 4\n  - bones: 2\n"
    report = check(tmp_path, base()[0], sidecar=text)
    found = only(report, "importance-inversion")
    assert found.severity == "warning" and found.line == 7 and found.pointer == "/nodes/3"
    assert ("'Head' (node 3, importance 70) is more important than its parent 'Spine' (node 2, "
            "importance 50)") in found.message
    assert "1 into LOD1 (4 bones), 0 into LOD2 (2 bones)" in found.message
    assert codes(report) == {"importance-inversion"} and report.exit_code == 0


def test_importance_inversion_counts_every_weaker_ancestor(tmp_path):
    # Head 95 outranks Spine 50 and Hips 90: a threshold-60 LOD gains Spine (1), a threshold-92
    # LOD gains Spine and Hips (2).
    text = SIDECAR.replace("Head: 40", "Head: 95") + ("lods:\n  - importance: 60\n"
                                                      "  - importance: 92\n")
    report = check(tmp_path, base()[0], sidecar=text)
    found = only(report, "importance-inversion")
    assert "1 into LOD1 (4 bones), 2 into LOD2 (4 bones)" in found.message
    assert "lod-not-decreasing" in codes(report)  # both thresholds keep the same 4 joints


def test_lod_bones_out_of_range(tmp_path):
    text = SIDECAR + "lods:\n  - bones: 9\n  - importance: 500\n  - bones: 2\n"
    report = check(tmp_path, base()[0], sidecar=text)
    found = [f for f in report.findings if f.code == "lod-bones-out-of-range"]
    assert [f.line for f in found] == [10, 11]
    assert "LOD1: bones: 9 is out of range; the skeleton has 5 joints" in found[0].message
    assert "importance: 500 is above every joint's effective importance" in found[1].message
    assert codes(report) == {"lod-bones-out-of-range"} and report.exit_code == 1


def test_lod_not_decreasing(tmp_path):
    text = SIDECAR + "lods:\n  - bones: 5\n  - bones: 3\n  - bones: 3\n"
    report = check(tmp_path, base()[0], sidecar=text)
    found = [f for f in report.findings if f.code == "lod-not-decreasing"]
    assert [f.line for f in found] == [10, 12]
    assert "LOD1 keeps 5 bones, no fewer than LOD0 (every joint) (5)" in found[0].message
    assert "LOD3 keeps 3 bones, no fewer than LOD2 (3)" in found[1].message
    assert codes(report) == {"lod-not-decreasing"} and report.exit_code == 0


def test_lod_threshold_tie(tmp_path):
    # Spine and Tail both 50: a 3-bone cut keeps Spine and drops Tail at the same importance.
    text = SIDECAR.replace("Tail: 10", "Tail: 50") + "lods:\n  - bones: 3\n  - \"50%\"\n"
    report = check(tmp_path, base()[0], sidecar=text.replace('  - "50%"\n', "  - bones: 2\n"))
    found = only(report, "lod-threshold-tie")
    assert "LOD1 (3 bones) cuts between joints of equal effective importance 50" in found.message
    assert "'Spine' (node 2) is kept and 'Tail' (node 4) is not" in found.message
    assert "animates 4 bones, not 3" in found.message and found.line == 10
    assert codes(report) == {"lod-threshold-tie"} and report.exit_code == 0


# -- animations --------------------------------------------------------------------------------


def test_anim_times_not_increasing(tmp_path):
    rig, nodes = base()
    rig.animation([(nodes["Tail"], "translation", [0.0, 0.5, 0.5, 0.25],
                    np.zeros((4, 3)))], name="Wag")
    report = check(tmp_path, rig)
    found = only(report, "anim-times-not-increasing")
    assert "animation 1 ('Wag') sampler 0 (drives 'Tail' (node 4) translation)" in found.message
    assert "at key 2 (0.5 then 0.5); 2 bad key(s)" in found.message
    assert found.pointer == "/animations/1/samplers/0/input"
    assert codes(report) == {"anim-times-not-increasing"} and report.exit_code == 1
    rig, nodes = base()
    rig.animation([(nodes["Tail"], "translation", [0.0, np.nan, 1.0], np.zeros((3, 3)))])
    report = check(tmp_path, rig)
    # JSON cannot hold NaN bounds, so the key times also lack min and max
    assert codes(report) == {"anim-times-not-increasing", "anim-times-no-bounds"}
    assert report.exit_code == 1


def test_anim_rotation_not_unit(tmp_path):
    rig, nodes = base()
    q = R.quat_z([0.0, 0.5, 1.0])
    q[1] *= 1.2
    rig.animation([(nodes["Tail"], "rotation", [0.0, 0.5, 1.0], q)], name="Wag")
    report = check(tmp_path, rig)
    found = only(report, "anim-rotation-not-unit")
    assert "1 of 3 rotation keys are not unit quaternions (lengths 1.2 to 1.2)" in found.message
    assert "'Tail' (node 4) rotation" in found.message
    assert codes(report) == {"anim-rotation-not-unit"} and report.exit_code == 1


def test_anim_rotation_cubicspline_checks_values_only(tmp_path):
    rig, nodes = base()
    q = np.repeat(R.quat_z([0.0, 0.5]), 3, axis=0)
    q[[0, 2, 3, 5]] *= 3.0  # tangents may have any length
    rig.animation([(nodes["Tail"], "rotation", [0.0, 1.0], q)], interpolation="CUBICSPLINE")
    assert check(tmp_path, rig).findings == []
    q[4] *= 0.5
    rig.gltf["animations"].pop()
    rig.animation([(nodes["Tail"], "rotation", [0.0, 1.0], q)], interpolation="CUBICSPLINE")
    assert "1 of 2 rotation keys" in only(check(tmp_path, rig), "anim-rotation-not-unit").message


def test_anim_target_missing(tmp_path):
    rig, _ = base()
    rig.gltf["animations"][0]["channels"][0]["target"]["node"] = 42
    report = check(tmp_path, rig)
    found = only(report, "anim-target-missing")
    assert "animation 0 ('Nod') channel 0 (rotation) targets node 42, but the file has 6 nodes" \
        in found.message
    assert found.pointer == "/animations/0/channels/0/target/node"
    assert codes(report) == {"anim-target-missing"} and report.exit_code == 1


# -- files, folders, exit codes ----------------------------------------------------------------


def test_unreadable_truncated_and_missing(tmp_path):
    good = base()[0].write(tmp_path / "good.glb")
    cut = tmp_path / "cut.glb"
    cut.write_bytes(good.read_bytes()[:200])
    broken = tmp_path / "broken.gltf"
    broken.write_text('{"asset": {"version": "2.0"}, "nodes": [')
    report = V.run([good, cut, broken, tmp_path / "missing.glb"])
    assert report.exit_code == 2
    assert report.files == [str(good), str(cut), str(broken), str(tmp_path / "missing.glb")]
    bad = [f for f in report.findings if f.code == "unreadable"]
    assert [f.file for f in bad] == report.files[1:]
    assert "truncated" in bad[0].message and "invalid JSON" in bad[1].message
    assert "not found" in bad[2].message
    assert report.summary["unreadable"] == 3


def test_folders_are_searched_recursively_and_sorted(tmp_path):
    (tmp_path / "b" / "deep").mkdir(parents=True)
    (tmp_path / "a").mkdir()
    rig = base()[0]
    rig.write(tmp_path / "b" / "deep" / "z.glb")
    rig.write(tmp_path / "b" / "y.gltf", external_bin=True)
    rig.write(tmp_path / "a" / "x.GLB")
    (tmp_path / "a" / "notes.txt").write_text("not a model")
    report = V.run([tmp_path, tmp_path / "a" / "x.GLB"])  # the file given twice is checked once
    assert report.files == [str(tmp_path / "a" / "x.GLB"), str(tmp_path / "b" / "deep" / "z.glb"),
                            str(tmp_path / "b" / "y.gltf")]
    assert report.exit_code == 0
    assert V.render_json(report) == V.render_json(V.run([tmp_path]))


def test_empty_folder(tmp_path):
    report = V.run([tmp_path])
    found = only(report, "no-files")
    assert found.severity == "error" and report.exit_code == 1 and report.files == []


def test_no_skins(tmp_path):
    rig = R.Rig()
    rig.node("Prop", mesh=rig.mesh([rig.primitive(np.zeros((3, 3)), [0, 1, 2])]))
    report = check(tmp_path, rig)
    assert only(report, "no-skins").severity == "info" and report.exit_code == 0
    assert "joint-unnamed" not in report.results[0].rules
    # The node graph is still checked, and its findings reach JUnit.
    rig.gltf["nodes"][0]["children"] = [0]
    report = check(tmp_path, rig)
    assert codes(report) == {"no-skins", "hierarchy-cycle"} and report.exit_code == 1
    assert junit(report).find(".//testcase[@name='hierarchy-cycle']/failure") is not None


def _flat_tail(tmp_path: Path) -> Path:
    """The base rig with an unnamed joint and one singular inverse bind matrix."""
    ibm = np.tile(np.eye(4), (5, 1, 1))
    ibm[4, :3, :3] = np.diag([1.0, 0.0, 1.0])
    rig, nodes = base(skin_kw={"inverse_bind_matrices": ibm})
    del rig.gltf["nodes"][nodes["Tail"]]["name"]
    return rig.write(tmp_path / "rig.glb")


def test_strict_and_ignore(tmp_path):
    path = _flat_tail(tmp_path)
    assert V.run([path]).exit_code == 0
    strict = V.run([path], V.ValidateOptions(strict=True))
    assert strict.exit_code == 1 and only(strict, "ibm-not-invertible").severity == "error"
    # advice on names stays advice: glTF allows unnamed joints
    assert only(strict, "joint-unnamed").severity == "warning"
    quiet = V.run([path], V.ValidateOptions(strict=True, ignore=("ibm-not-invertible",)))
    assert codes(quiet) == {"joint-unnamed"} and quiet.exit_code == 0
    quiet = V.run([path], V.ValidateOptions(strict=True, ignore=("ibm-not-invertible",
                                                                 "joint-unnamed")))
    assert quiet.findings == [] and quiet.exit_code == 0
    case = junit(quiet).find(".//testcase[@name='joint-unnamed']")
    assert case.find("skipped") is not None
    assert V.split_codes(" joint-unnamed, ibm-count,,") == ("joint-unnamed", "ibm-count")
    with pytest.raises(UsageError, match="did you mean 'joint-unnamed'"):
        V.run([path], V.ValidateOptions(ignore=("joint-unamed",)))
    with pytest.raises(UsageError):
        V.run([path], V.ValidateOptions(ignore=("unreadable",)))


def test_targets_precedence(tmp_path):
    rig = base()[0]
    # The sidecar's validate: beats its profile; options beat both.
    side = SIDECAR + "validate:\n  profile: mobile\n  max_bones: 4\n"
    found = only(check(tmp_path, rig, sidecar=side), "bones-over-target")
    assert "rig.skellod.yaml validate.max_bones" in found.message
    assert check(tmp_path, rig, sidecar=side, max_bones=5).findings == []
    found = only(check(tmp_path, rig, sidecar=SIDECAR, max_depth=None, profile="mobile",
                       max_bones=2), "bones-over-target")
    assert "(--max-bones)" in found.message
    # A profile alone: the webgl budget holds 5 bones, a tiny depth limit does not hold Head.
    report = check(tmp_path, rig, sidecar=SIDECAR + "validate:\n  profile: webgl\n  max_depth: 2\n")
    assert codes(report) == {"depth-over-target"}
    with pytest.raises(UsageError, match="did you mean 'mobile'"):
        check(tmp_path, rig, profile="mobil")
    with pytest.raises(UsageError):
        check(tmp_path, rig, max_bones=0)


def test_unknown_sidecar_profile(tmp_path):
    report = check(tmp_path, base()[0], sidecar=SIDECAR + "validate:\n  profile: mobil\n")
    found = only(report, "sidecar-invalid")
    assert found.line == 10 and "unknown profile 'mobil'; choose one of" in found.message


# -- renderers ---------------------------------------------------------------------------------


def _reports(tmp_path):
    """(report, expected exit code) for a clean, a warning-only, an error, a strict and an
    unreadable run."""
    clean = base()[0].write(tmp_path / "clean.glb")
    warn = _flat_tail(tmp_path).rename(tmp_path / "warn.glb")
    rig, nodes = base()
    rig.gltf["nodes"][nodes["Tail"]]["name"] = "Head"
    err = rig.write(tmp_path / "err.glb")
    cut = tmp_path / "cut.glb"
    cut.write_bytes(clean.read_bytes()[:-40])
    return [(V.run([clean]), 0), (V.run([clean, warn]), 0), (V.run([warn, err]), 1),
            (V.run([warn], V.ValidateOptions(strict=True)), 1), (V.run([cut]), 2)]


def test_junit_fails_exactly_when_exit_code_is_1(tmp_path):
    for report, expected in _reports(tmp_path):
        assert report.exit_code == expected
        root = junit(report)
        assert root.tag == "testsuites"
        failures = root.findall(".//failure")
        assert bool(failures) == (expected == 1)
        assert int(root.get("failures")) == len(failures)
        assert bool(root.findall(".//error")) == (expected == 2)
        suites = root.findall("testsuite")
        assert [s.get("name") for s in suites] == report.files
        for suite in suites:
            names = [c.get("name") for c in suite.findall("testcase")]
            assert len(names) == len(set(names)) and int(suite.get("tests")) == len(names)


def test_junit_cases_per_rule(tmp_path):
    rig, nodes = base()
    rig.gltf["nodes"][nodes["Tail"]]["name"] = "Head"
    del rig.gltf["nodes"][nodes["Spine"]]["name"]
    root = junit(check(tmp_path, rig))
    suite = root.find("testsuite")
    dup = suite.find("testcase[@name='joint-name-duplicate']/failure")
    assert dup is not None and "named 'Head'" in dup.get("message")
    unnamed = suite.find("testcase[@name='joint-unnamed']")
    assert unnamed.find("failure") is None and "warning:" in unnamed.find("system-out").text
    assert suite.find("testcase[@name='weights-negative']").find("failure") is None
    # Rules without a target or sidecar did not run, so they are no test cases.
    assert suite.find("testcase[@name='bones-over-target']") is None
    assert suite.find("testcase[@name='sidecar-invalid']") is None


def test_github_annotations(tmp_path):
    rig, nodes = base()
    rig.gltf["nodes"][nodes["Tail"]]["name"] = "Head"
    report = check(tmp_path, rig, sidecar=SIDECAR.replace("Spine:", "Spien:"))
    lines = V.render_github(report).splitlines()
    path = tmp_path / "rig.gltf"
    assert f"::error file={path},title=joint-name-duplicate::2 joints are named 'Head'" in lines[0]
    side = tmp_path / "rig.skellod.yaml"
    assert lines[1].startswith(f"::error file={side},line=6,title=sidecar-unmatched-name::")
    # Tail renamed is no longer matched either, and Spine falls to the default below Head.
    assert lines[-1] == "skellod validate: 1 file(s), 3 error(s), 1 warning(s)"
    assert V.render(report, "github") == V.render_github(report)


def test_text_grouped_by_file_and_colored(tmp_path):
    clean = base()[0].write(tmp_path / "clean.glb")
    rig, nodes = base()
    rig.gltf["nodes"][nodes["Tail"]]["name"] = "Head"
    err = rig.write(tmp_path / "err.glb")
    report = V.run([clean, err])
    text = V.render_text(report)
    assert "\x1b[" not in text
    lines = text.splitlines()
    assert lines[0] == f"{clean}: ok"
    assert lines[1] == f"{err}: 1 error"
    assert lines[2].startswith("  error   joint-name-duplicate: 2 joints are named 'Head'")
    assert lines[-1] == "2 file(s) checked: 1 error(s), 0 warning(s), 0 info"
    assert "\x1b[31;1merror  \x1b[0m" in V.render_text(report, color=True)
    assert json.loads(V.render(report, "json")) == V.render_json(report)


# -- real exports ------------------------------------------------------------------------------


def _glb_parts(path: Path) -> tuple[dict, bytes]:
    gltf, binary = glb.unpack(path.read_bytes())
    return gltf, binary or b""


def _glb(gltf: dict, binary: bytes, path: Path) -> Path:
    path.write_bytes(glb.pack(json.dumps(gltf).encode(), binary))
    return path


def test_real_assets_as_exported():
    report = V.run(sorted({p.parent for p in SAMPLE_FILES}))
    by_file: dict[str, dict[str, int]] = {}
    for f in report.findings:
        counts = by_file.setdefault(Path(f.file).name, {})
        counts[f.code] = counts.get(f.code, 0) + 1
    assert by_file["CesiumMan.glb"] == {"joint-unnamed": 1, "weights-not-normalized": 1,
                                        "skinned-node-not-root": 1}
    assert by_file["skin-multiple-sets.gltf"] == {"ibm-not-affine": 1, "no-common-root": 1}
    assert by_file["RobotExpressive.glb"] == {"weights-not-normalized": 4, "joint-unweighted": 2,
                                              "skinned-node-not-root": 1,
                                              "skinned-node-transform": 1}
    assert by_file["greenman.glb"] == {"joint-unweighted": 3, "skinned-node-not-root": 1}
    assert by_file["SimpleSkin.gltf"] == {"joint-unnamed": 1, "joints-zero-weight": 1}
    assert "Fox.glb" not in by_file  # its 2 weightless joints have weighted descendants
    assert report.exit_code == 1 and report.summary["files"] == 11


def test_cesium_man_unnormalized_weights():
    for path in (CESIUM, CESIUM_SEP):
        report = V.run([path])
        found = only(report, "weights-not-normalized")
        assert found.message.startswith("mesh 0 ('Cesium_Man') primitive 0: 210 of 3273 vertices")
        assert found.severity == "error" and found.count == 210  # as the glTF-Validator counts
        assert report.exit_code == 1
        relaxed = V.run([path], V.ValidateOptions(profile="renormalizing"))
        assert relaxed.exit_code == 0


def test_magnum_non_affine_and_no_common_root():
    report = V.run([MAGNUM])
    assert "8 inverse bind matrices are not affine" in only(report, "ibm-not-affine").message
    assert "8 separate root nodes" in only(report, "no-common-root").message
    assert report.exit_code == 1
    # 8 influences per vertex: fine for desktop, over the mobile budget.
    assert "influences-over-target" not in codes(V.run([MAGNUM], V.ValidateOptions(profile="desktop")))
    assert "influences-over-target" in codes(V.run([MAGNUM], V.ValidateOptions(profile="mobile")))


def test_robot_and_greenman_stray_joints():
    robot = [f.message for f in V.run([ROBOT]).findings if f.code == "joint-unweighted"]
    assert ["'PoleTarget.L'" in robot[0], "'PoleTarget.R'" in robot[1]] == [True, True]
    green = [f.message for f in V.run([GREENMAN]).findings if f.code == "joint-unweighted"]
    assert all("socket" in m for m in green) and len(green) == 3


def test_fox_variants(tmp_path):
    assert V.run([FOX]).findings == []
    # Truncated: cannot be read at all.
    cut = tmp_path / "cut.glb"
    cut.write_bytes(FOX.read_bytes()[: FOX.stat().st_size // 2])
    report = V.run([cut])
    assert report.exit_code == 2 and "truncated" in only(report, "unreadable").message
    # Too many bones and influences for a target.
    assert V.run([FOX], V.ValidateOptions(max_bones=20)).exit_code == 1
    report = V.run([FOX], V.ValidateOptions(max_influences=2))
    assert "39 of 1728 vertices have more than 2 influences" in only(report, "influences-over-target").message
    # Duplicate joint names.
    gltf, binary = _glb_parts(FOX)
    gltf["nodes"][11]["name"] = "b_LeftHand_011"
    report = V.run([_glb(gltf, binary, tmp_path / "dup.glb")])
    assert "2 joints are named 'b_LeftHand_011'" in only(report, "joint-name-duplicate").message
    assert report.exit_code == 1
    # A stray joint with no weight, under the head, with its inverse bind matrix appended.
    gltf, binary = _glb_parts(FOX)
    gltf["nodes"].append({"name": "b_Stray", "translation": [0, 0.1, 0]})
    gltf["nodes"][8].setdefault("children", []).append(len(gltf["nodes"]) - 1)
    skin = gltf["skins"][0]
    skin["joints"].append(len(gltf["nodes"]) - 1)
    ibm = gltf["accessors"][skin["inverseBindMatrices"]]
    view = gltf["bufferViews"][ibm["bufferView"]]
    start = view.get("byteOffset", 0) + ibm.get("byteOffset", 0)
    old = binary[start:start + 64 * ibm["count"]]
    binary += b"\0" * (-len(binary) % 4)
    gltf["bufferViews"].append({"buffer": 0, "byteOffset": len(binary), "byteLength": len(old) + 64})
    binary += old + np.eye(4, dtype="<f4").tobytes()
    gltf["accessors"].append({"bufferView": len(gltf["bufferViews"]) - 1, "componentType": 5126,
                              "count": ibm["count"] + 1, "type": "MAT4"})
    skin["inverseBindMatrices"] = len(gltf["accessors"]) - 1
    gltf["buffers"][0]["byteLength"] = len(binary)
    report = V.run([_glb(gltf, binary, tmp_path / "stray.glb")])
    assert "'b_Stray'" in only(report, "joint-unweighted").message
    assert report.exit_code == 0 and codes(report) == {"joint-unweighted"}
    # A sidecar with a typo'd joint name.
    shutil.copy(FOX, tmp_path / "Fox.glb")
    (tmp_path / "Fox.skellod.yaml").write_text("skellod: 1\ndefault_importance: 1\n"
                                               "importance:\n  b_Haed_05: 50\n")
    report = V.run([tmp_path / "Fox.glb"])
    found = only(report, "sidecar-unmatched-name")
    assert "'b_Haed_05' matches no joint; did you mean 'b_Head_05'" in found.message
    assert found.line == 4 and report.exit_code == 1


def test_truncated_external_buffer(tmp_path):
    for name in ("CesiumMan.gltf", "CesiumMan.jpg"):
        shutil.copy(CESIUM_SEP.parent / name, tmp_path / name)
    data = (CESIUM_SEP.parent / "CesiumMan0.bin").read_bytes()
    (tmp_path / "CesiumMan0.bin").write_bytes(data[: len(data) // 3])
    report = V.run([tmp_path / "CesiumMan.gltf"])
    assert report.exit_code == 2 and only(report, "unreadable").file.endswith("CesiumMan.gltf")


# -- agreement with the Khronos glTF-Validator -------------------------------------------------

def _khronos(paths: list[Path]) -> dict[str, set[str]]:
    """Khronos error codes per file name."""
    return {Path(r["file"]).name: set(error_codes(r)) for r in validate_files(paths)}


def test_rules_agree_with_khronos_validator(tmp_path):
    # Each variant breaks one rule; the Khronos validator must flag it with the matching code,
    # and the base rig must pass both.
    variants: dict[str, tuple[R.Rig, str | None, str | None]] = {}
    variants["base"] = (base()[0], None, None)
    j, w = influences()
    w[:3] *= 0.9
    variants["unnormalized"] = (base(joints=j, weights=w)[0], "weights-not-normalized",
                                "ACCESSOR_WEIGHTS_NON_NORMALIZED")
    j, w = influences()
    w[2] = [1.25, -0.25, 0, 0]
    variants["negative"] = (base(joints=j, weights=w)[0], "weights-negative",
                            "ACCESSOR_WEIGHTS_NEGATIVE")
    j, w = influences()
    j[6, 1] = j[6, 0]
    variants["dupjoint"] = (base(joints=j, weights=w)[0], "weights-duplicate-joint",
                            "ACCESSOR_JOINTS_INDEX_DUPLICATE")
    j, w = influences()
    j[3, 2], w[3] = 7, [0.5, 0.25, 0.25, 0.0]
    variants["oor"] = (base(joints=j, weights=w)[0], "joints-out-of-range", "ACCESSOR_JOINTS_INDEX_OOB")
    ibm = np.tile(np.eye(4), (5, 1, 1))
    ibm[2, 3] = [0.0, 0.5, 0.0, 1.0]
    variants["affine"] = (base(skin_kw={"inverse_bind_matrices": ibm})[0], "ibm-not-affine",
                          "ACCESSOR_INVALID_IBM")
    rig, nodes = base()
    rig.gltf["skins"][0]["skeleton"] = nodes["Spine"]
    variants["skeleton"] = (rig, "skeleton-not-common-ancestor", "SKIN_SKELETON_INVALID")
    variants["noroot"] = (base(extra=lambda r, n: n.update(Prop=r.node("Prop")))[0],
                          "no-common-root", "SKIN_NO_COMMON_ROOT")
    rig, nodes = base()
    q = R.quat_z([0.0, 0.5, 1.0])
    q[1] *= 1.2
    rig.animation([(nodes["Tail"], "rotation", [0.0, 0.5, 1.0], q)])
    variants["rotation"] = (rig, "anim-rotation-not-unit",
                            "ACCESSOR_ANIMATION_SAMPLER_OUTPUT_NON_NORMALIZED_QUATERNION")
    rig, nodes = base()
    rig.animation([(nodes["Tail"], "translation", [0.0, 0.5, 0.5], np.zeros((3, 3)))])
    variants["times"] = (rig, "anim-times-not-increasing", "ACCESSOR_ANIMATION_INPUT_NON_INCREASING")
    paths = {name: rig.write(tmp_path / f"{name}.glb") for name, (rig, _, _) in variants.items()}
    khronos = _khronos(list(paths.values()))
    for name, (_, ours, theirs) in variants.items():
        report = V.run([paths[name]])
        if ours is None:
            assert report.findings == [] and khronos[f"{name}.glb"] == set()
        else:
            assert ours in codes(report), name
            assert theirs in khronos[f"{name}.glb"], (name, khronos[f"{name}.glb"])


def test_other_attribute_faults_leave_skin_attributes_checked(tmp_path):
    # A normal of the wrong type and a colour of another count are the validator's mesh
    # findings; skellod reads neither, and still reports the WEIGHTS_0 that has no JOINTS_0,
    # even though the file's buffer cannot be read.
    gltf = {"asset": {"version": "2.0"}, "buffers": [{"uri": "", "byteLength": 64}],
            "bufferViews": [{"buffer": 0, "byteLength": 64}],
            "accessors": [{"bufferView": 0, "componentType": 5126, "count": 2, "type": "VEC3",
                           "min": [0, 0, 0], "max": [1, 1, 1]},
                          {"bufferView": 0, "componentType": 5126, "count": 2, "type": "VEC2"},
                          {"bufferView": 0, "componentType": 5126, "count": 1, "type": "VEC4"},
                          {"bufferView": 0, "componentType": 5126, "count": 2, "type": "VEC4"}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1,
                                                       "COLOR_0": 2, "WEIGHTS_0": 3}}]}],
            "nodes": [{"mesh": 0}]}
    path = tmp_path / "faults.gltf"
    path.write_text(json.dumps(gltf))
    report = V.run([path])
    assert {"unreadable", "skin-attributes-unpaired"} <= codes(report)
    assert only(report, "skin-attributes-unpaired").khronos == "MESH_PRIMITIVE_JOINTS_WEIGHTS_MISMATCH"


@pytest.mark.parametrize("skin, code", [({"joints": []}, "skin-joints-empty"),
                                        ({}, "skin-joints-undefined")])
def test_a_file_of_one_skin_without_joints_is_named(tmp_path, skin, code):
    # as in the validator's own test files: no nodes at all, so no placeholder joint to stand in
    path = tmp_path / "skin.gltf"
    path.write_text(json.dumps({"asset": {"version": "2.0"}, "skins": [skin]}))
    report = V.run([path])
    assert codes(report) == {code} and report.exit_code == 1
