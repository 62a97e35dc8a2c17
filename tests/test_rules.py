"""The shared rules: `build` and `validate` find the same problems, and `validate --strict`
finds every skeleton error the Khronos glTF-Validator finds, with the same counts."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import hostile_corpus as hc
import numpy as np
import pytest
from conftest import SAMPLE_FILES, SAMPLES, distinct_sidecar, error_codes, sample, validate_files

from skellod_cli import config as config_mod
from skellod_cli import pipeline, verify
from skellod_cli import validate as V
from skellod_cli.errors import ConfigError, SkellodError, UnreadableConfig, Unsupported
from skellod_cli.gltf_io import read
from skellod_cli.rules import animation, influences, matrices, repairs, views
from skellod_cli.validate.codes import BUILD_WARNS, STYLE_RULES

ALL_SAMPLES = [*SAMPLE_FILES, SAMPLES / "humanoid" / "humanoid.glb"]
# Khronos codes whose counts validate reproduces.
COUNTED = {kh for _, kh, _ in V.RULES.values() if kh} - {
    # validate checks these on mesh data only; the validator on every accessor
    "ACCESSOR_INVALID_FLOAT", "ACCESSOR_INDEX_OOB"}


# --- the rules on arrays ------------------------------------------------------------------------


def test_weight_sums_follow_the_validator():
    j = np.array([[0, 1, 0, 0], [0, 1, 2, 3], [0, 0, 1, 2], [5, 1, 0, 0], [0, 1, 0, 0]])
    w = np.array([[0.5, 0.5, 0, 0],          # exact
                  [0.25, 0.25, 0.25, 0.2],   # 0.95: off
                  [0.5, 0.5, 0, 0],          # joint 0 twice: counted once, sums 0.5
                  [0.5, 0.5, 0, 0],          # joint 5 is past a 4-joint skin: not summed
                  [1.5, -0.5, 0, 0]])        # a negative weight is not summed
    found = influences.check(j, w, 4)
    assert found.unnormalized.tolist() == [False, True, True, True, True]
    assert found.duplicate.tolist() == [False, False, True, False, False]
    assert found.out_of_range.tolist() == [False, False, False, True, False]
    assert found.negative.tolist() == [False, False, False, False, True]
    assert found.unnormalized_elements == 4 and found.out_of_range_elements == 1
    # float32 rounding: within 2e-7 per weight summed
    assert not influences.check([[0, 1, 2, 3]], [[0.1, 0.2, 0.3, 0.4 + 5e-7]], 4).unnormalized[0]
    assert influences.check([[0, 1, 2, 3]], [[0.1, 0.2, 0.3, 0.4 + 5e-6]], 4).unnormalized[0]


def test_two_sets_count_one_issue_per_set():
    j = np.tile(np.arange(8), (3, 1))
    w = np.full((3, 8), 0.125)
    w[1, 7] = 0.0
    found = influences.check(j, w, 8)
    assert found.unnormalized.tolist() == [False, True, False]
    assert found.unnormalized_elements == 2


def test_ibm_last_row_is_exact():
    ibm = np.tile(np.eye(4).ravel(), (3, 1))
    ibm[1, 3] = 1e-9  # column-major: element (3, 0)
    ibm[2, 15] = np.nan
    assert matrices.not_affine(ibm).tolist() == [False, True, True]
    fixed, changed = matrices.made_affine(ibm)
    assert changed == 2 and not matrices.not_affine(fixed).any()


def test_key_times_as_the_validator_reads_them():
    not_increasing, negative = animation.bad_times(np.array([0.0, 1.0, -1.0, 1.0, 2.0, 1.5, 3.0]))
    assert negative.tolist() == [False, False, True, False, False, False, False]
    # 1.0 after 1.0 (the negative key skipped), and 1.5 after 2.0
    assert not_increasing.tolist() == [False, False, False, True, False, True, False]


def test_rotation_tolerance():
    q = np.array([[0, 0, 0, 1.0], [0, 0, 0, 1.007], [0, 0, 0, 1.008]])
    assert animation.rotation_not_unit(q, cubic=False).tolist() == [False, False, True]


def test_buffer_view_uses_as_the_validator_counts_them():
    gltf = {
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 2, "type": "MAT4"},
                      {"bufferView": 1, "componentType": 5126, "count": 2, "type": "SCALAR"},
                      {"bufferView": 1, "componentType": 5126, "count": 2, "type": "VEC3"}],
        "bufferViews": [{"buffer": 0, "byteLength": 128, "target": 34962},
                        {"buffer": 0, "byteOffset": 128, "byteLength": 32}],
        "buffers": [{"byteLength": 160}],
        "skins": [{"joints": [0], "inverseBindMatrices": 0}],
        "animations": [{"channels": [{"sampler": 0, "target": {"node": 0, "path": "scale"}}],
                        "samplers": [{"input": 1, "output": 2}, {"input": 1, "output": 0}]}],
    }
    found = {(p.code, p.pointer): p.count for p in views.usage_problems(gltf)}
    assert found == {
        # the view's target claims it for vertex data first
        ("view-usage-conflict", "/skins/0/inverseBindMatrices"): 1,
        # the matrices' accessor, and their view twice over (an animation's values are met twice)
        ("accessor-usage-conflict", "/animations/0/samplers/1/output"): 1,
        ("view-usage-conflict", "/animations/0/samplers/1/output"): 2,
    }


def test_accessor_layout_as_the_validator_checks_it():
    gltf = {"accessors": [{"bufferView": 0, "byteOffset": 2, "componentType": 5126, "count": 2,
                           "type": "VEC4"},
                          {"bufferView": 1, "componentType": 5123, "count": 3, "type": "VEC4"},
                          {"bufferView": 0, "componentType": 5126, "count": 1, "type": "SCALAR",
                           "normalized": True}],
            "bufferViews": [{"buffer": 0, "byteLength": 32},
                            {"buffer": 0, "byteOffset": 34, "byteLength": 20}],
            "buffers": [{"byteLength": 50}]}
    found = sorted((p.code, p.pointer) for p in views.accessor_problems(gltf))
    assert found == [("accessor-normalized-invalid", "/accessors/2/normalized"),
                     ("accessor-offset-unaligned", "/accessors/0/byteOffset"),
                     ("accessor-too-long", "/accessors/0"),  # 2 + 32 > 32
                     ("accessor-too-long", "/accessors/1"),  # 24 > 20
                     ("accessor-total-offset-unaligned", "/accessors/0"),
                     ("view-too-long", "/bufferViews/1/byteLength")]  # 34 + 20 > 50
    # the validator reads none of the misplaced accessors' values
    assert views.misplaced(gltf, views.accessor_problems(gltf)) == {0, 1}


# --- build and validate agree -------------------------------------------------------------------


def _build_warnings(path: Path) -> list[tuple[str, str, int]]:
    return sorted((p.code, p.message, p.count) for p in repairs.input_problems(read(path)))


def _validate_findings(path: Path, **options) -> list[tuple[str, str, int]]:
    report = V.run([path], V.ValidateOptions(**options))
    return sorted((f.code, f.message, f.count) for f in report.findings if f.code in BUILD_WARNS)


@pytest.mark.parametrize("path", ALL_SAMPLES, ids=lambda p: p.name)
def test_build_and_validate_find_the_same_input_problems(path):
    assert _build_warnings(path) == _validate_findings(path)


def test_build_warns_once_per_problem(tmp_path):
    for name in ("CesiumMan.glb", "skin-multiple-sets.gltf"):
        path = sample(name)
        result = pipeline.build(path, pipeline.BuildOptions(out_dir=tmp_path / path.stem))
        assert result.problems == repairs.input_problems(read(path)) and result.problems
        for problem in result.problems:
            assert result.warnings.count(repairs.warning(problem)) == 1


def test_build_writes_misplaced_skeleton_data_where_it_belongs(tmp_path):
    gltf, blob = _load(sample("CesiumMan.glb"))
    skin, prim = gltf["skins"][0], gltf["meshes"][0]["primitives"][0]
    # inverse bind matrices in a view marked as vertex data
    gltf["bufferViews"][gltf["accessors"][skin["inverseBindMatrices"]]["bufferView"]]["target"] = 34962
    # JOINTS_0 moved 2 bytes into a view of its own: the same values, off 4-byte alignment
    joints = gltf["accessors"][prim["attributes"]["JOINTS_0"]]
    view = gltf["bufferViews"][joints["bufferView"]]
    start = view["byteOffset"] + joints.get("byteOffset", 0)
    size = joints["count"] * 4 * (1 if joints["componentType"] == 5121 else 2)
    blob.extend(b"\0" * (-len(blob) % 4))
    gltf["bufferViews"].append({"buffer": 0, "byteOffset": len(blob), "byteLength": size + 2})
    blob.extend(bytes(2) + bytes(blob[start:start + size]))
    joints.update(bufferView=len(gltf["bufferViews"]) - 1, byteOffset=2)
    path = _save(gltf, blob, tmp_path / "misplaced.glb")
    codes = {code for code, _, _ in _build_warnings(path)}
    assert {"view-usage-conflict", "skin-attributes-unaligned"} <= codes
    assert _build_warnings(path) == _validate_findings(path)
    before = pipeline.build(sample("CesiumMan.glb"), pipeline.BuildOptions(out_dir=tmp_path / "a"))
    after = pipeline.build(path, pipeline.BuildOptions(out_dir=tmp_path / "b"))
    written = [f for f in after.files if f.suffix == ".glb"]
    for r in validate_files(written):
        assert {"BUFFER_VIEW_TARGET_OVERRIDE", "MESH_PRIMITIVE_ACCESSOR_UNALIGNED"}.isdisjoint(
            error_codes(r)), r["file"]
    # the values were read where they sit: the outputs are those of the well-placed file
    for a, b in zip(sorted(f for f in before.files if f.suffix == ".glb"), sorted(written)):
        da, db = read(a), read(b)
        for i in range(len(da.json["accessors"])):
            assert np.array_equal(da.accessor(i), db.accessor(i))


def test_build_leaves_out_weights_channels_without_morph_targets(tmp_path):
    gltf, blob = _load(sample("CesiumMan.glb"))
    anim = gltf["animations"][0]
    sampler = anim["samplers"][anim["channels"][0]["sampler"]]
    times = read(sample("CesiumMan.glb")).floats(sampler["input"])[:, 0]
    # the only channel reaching the clip's last key animates weights of a joint: the clip
    # must keep its length without it
    blob.extend(b"\0" * (-len(blob) % 4))
    later = np.array([times[-1] + 1.0], np.float32)
    gltf["bufferViews"] += [{"buffer": 0, "byteOffset": len(blob), "byteLength": 4},
                            {"buffer": 0, "byteOffset": len(blob) + 4, "byteLength": 4}]
    blob.extend(later.tobytes() + np.zeros(1, np.float32).tobytes())
    views = len(gltf["bufferViews"])
    gltf["accessors"] += [{"bufferView": views - 2, "componentType": 5126, "count": 1,
                           "type": "SCALAR", "min": [float(later[0])], "max": [float(later[0])]},
                          {"bufferView": views - 1, "componentType": 5126, "count": 1,
                           "type": "SCALAR"}]
    anim["samplers"].append({"input": len(gltf["accessors"]) - 2,
                             "output": len(gltf["accessors"]) - 1})
    anim["channels"].append({"sampler": len(anim["samplers"]) - 1,
                             "target": {"node": gltf["skins"][0]["joints"][0], "path": "weights"}})
    path = _save(gltf, blob, tmp_path / "weights.glb")
    assert "anim-weights-no-morphs" in {code for code, _, _ in _build_warnings(path)}
    assert _build_warnings(path) == _validate_findings(path)
    sidecar = distinct_sidecar(path, tmp_path, lods=("50%",), influences=(4,))
    result = pipeline.build(path, pipeline.BuildOptions(out_dir=tmp_path / "out", chain=True,
                                                        importance=sidecar))
    written = [f for f in result.files if f.suffix == ".glb"]
    for r in validate_files(written):
        assert "ANIMATION_CHANNEL_TARGET_NODE_WEIGHTS_NO_MORPHS" not in error_codes(r), r["file"]
    for f in written:
        out = read(f)
        for a in out.json["animations"]:
            assert all(c["target"]["path"] != "weights" for c in a["channels"])
        ends = [out.floats(s["input"]).max() for s in out.json["animations"][0]["samplers"]]
        assert max(ends) == pytest.approx(float(later[0]))


def test_build_repairs_node_transforms_as_it_plays_them(tmp_path):
    gltf, blob = _load(sample("CesiumMan.glb"))
    joints = gltf["skins"][0]["joints"]
    with_rotation = [j for j in joints if "rotation" in gltf["nodes"][j]]
    gltf["nodes"][with_rotation[0]]["rotation"] = [v * 0.98 for v in
                                                   gltf["nodes"][with_rotation[0]]["rotation"]]
    gltf["nodes"][with_rotation[1]]["rotation"] = [v * 1.5 for v in
                                                   gltf["nodes"][with_rotation[1]]["rotation"]]
    # an animated joint given a matrix too: played over the matrix's TRS
    animated = {c["target"]["node"] for a in gltf["animations"] for c in a["channels"]}
    target = next(j for j in joints if j in animated and j not in with_rotation[:2])
    gltf["nodes"][target]["matrix"] = list(np.eye(4).reshape(-1))
    path = _save(gltf, blob, tmp_path / "broken.glb")
    codes = {code for code, _, _ in _build_warnings(path)}
    assert {"node-rotation-not-unit", "node-rotation-out-of-range", "node-matrix-and-trs",
            "anim-target-matrix"} <= codes
    assert _build_warnings(path) == _validate_findings(path)
    result = pipeline.build(path, pipeline.BuildOptions(out_dir=tmp_path / "out", chain=True))
    written = [f for f in result.files if f.suffix == ".glb"]
    reports = validate_files(written)
    for r in reports:
        assert {"ROTATION_NON_UNIT", "NODE_MATRIX_TRS", "VALUE_NOT_IN_RANGE",
                "ANIMATION_CHANNEL_TARGET_NODE_MATRIX"}.isdisjoint(
            error_codes(r)), r["file"]
    # played as before: the LODs verify, LOD0 exactly
    report = verify.run(path, next(f for f in result.files if f.suffix == ".json"))
    assert report["lods"][0]["error_rel"] <= verify.LOD0_TOLERANCE


BAD_SIDECARS = {
    "unknown key": "skellod: 1\nimportence:\n  Hips: 2\n",
    "unmatched name": "skellod: 1\nimportance:\n  Hipz: 2\n  \"*Tale*\": 1\n",
    "bones out of range": "skellod: 1\nlods:\n  - bones: 9999\n  - bones: 0\n",
    "threshold above every joint": "skellod: 1\nlods:\n  - importance: 50\n",
    "no default": "skellod: 1\ndefault_importance: null\nimportance:\n  \"#0\": 3\n",
    "unknown profile": "skellod: 1\nvalidate:\n  profile: mobil\n",
    "bad values": "skellod: 1\nimportance:\n  Hips: -1\nlods:\n  - bones: 3\n    max_influences: 12\n",
    "everything": "skellod: 1\nfoo: 1\nimportance:\n  Nope: 2\nlods:\n  - bones: 9999\n"
                  "validate:\n  profile: x\n",
}


def _build_sidecar_problems(path: Path, side: Path) -> list[tuple[int | None, str]]:
    try:
        pipeline.build(path, pipeline.BuildOptions(out_dir=side.parent / "out", importance=side))
    except ConfigError as exc:
        return sorted(exc.problems, key=str)
    return []


def _validate_sidecar_problems(path: Path, side: Path) -> list[tuple[int | None, str]]:
    report = V.run([path], V.ValidateOptions(importance=side))
    out = []
    for f in report.findings:
        if f.sidecar is not None and f.severity == "error":
            prefix = f"{side.name} line {f.line}: " if f.line is not None else f"{side.name}: "
            assert f.message.startswith(prefix), f.message
            out.append((f.line, f.message[len(prefix):]))
    return sorted(out, key=str)


@pytest.mark.parametrize("name", sorted(BAD_SIDECARS))
@pytest.mark.parametrize("asset", ["Fox.glb", "RiggedFigure.gltf"])
def test_build_and_validate_agree_on_bad_sidecars(name, asset, tmp_path):
    side = tmp_path / "side.skellod.yaml"
    side.write_text(BAD_SIDECARS[name])
    found = _build_sidecar_problems(sample(asset), side)
    assert found, "the sidecar is bad: build must refuse it"
    assert found == _validate_sidecar_problems(sample(asset), side)
    assert not (tmp_path / "out").exists()


# --- Khronos counts ---------------------------------------------------------------------------


def _load(path: Path) -> tuple[dict, bytearray]:
    """The glTF JSON and its one buffer, of a file with a single buffer."""
    doc = read(path)
    gltf = json.loads(json.dumps(doc.json))
    assert len(doc.buffers) == 1
    gltf["buffers"] = [{"byteLength": len(doc.buffers[0])}]
    return gltf, bytearray(doc.buffers[0])


def _save(gltf: dict, blob: bytearray, path: Path) -> Path:
    blob = bytes(blob) + b"\0" * (-len(blob) % 4)
    gltf["buffers"][0]["byteLength"] = len(blob)
    text = json.dumps(gltf).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(blob), 0x004E4942) + blob
    path.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(chunks)) + chunks)
    return path


def _values(gltf: dict, blob: bytearray, index: int) -> np.ndarray:
    """A writable float32 or integer view of a tightly packed accessor's data in `blob`."""
    acc = gltf["accessors"][index]
    view = gltf["bufferViews"][acc["bufferView"]]
    dtype = {5126: np.float32, 5121: np.uint8, 5123: np.uint16}[acc["componentType"]]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc["type"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    assert view.get("byteStride") in (None, width * np.dtype(dtype).itemsize)
    return np.frombuffer(memoryview(blob)[start:start + acc["count"] * width * np.dtype(dtype).itemsize],
                         dtype).reshape(acc["count"], width)


def _strided(gltf, blob):
    # a byteStride equal to the element size keeps the data where it is
    sizes = {}
    for acc in gltf["accessors"]:
        size = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}.get(acc["type"], 0) * 4
        sizes.setdefault(acc.get("bufferView"), set()).add(size)
    used = [s["input"] for a in gltf.get("animations", []) for s in a["samplers"]]
    used += [s["output"] for a in gltf.get("animations", []) for s in a["samplers"]]
    used += [s["inverseBindMatrices"] for s in gltf["skins"] if "inverseBindMatrices" in s]
    for i in used:
        acc = gltf["accessors"][i]
        view = acc["bufferView"]
        if acc["componentType"] == 5126 and len(sizes[view]) == 1:
            gltf["bufferViews"][view]["byteStride"] = sizes[view].pop() or 4
            sizes[view] = {gltf["bufferViews"][view]["byteStride"]}


def _first_weights(gltf):
    prim = next(p for m in gltf["meshes"] for p in m["primitives"] if "WEIGHTS_0" in p["attributes"])
    return prim["attributes"]["JOINTS_0"], prim["attributes"]["WEIGHTS_0"]


def _unnormalized(gltf, blob):
    w = _values(gltf, blob, _first_weights(gltf)[1])
    w[:40] *= 0.9 if w.dtype.kind == "f" else 1


def _negative_and_duplicate(gltf, blob):
    j = _values(gltf, blob, _first_weights(gltf)[0])
    w = _values(gltf, blob, _first_weights(gltf)[1])
    w[:5, 3] = -0.25
    j[5:9, 1] = j[5:9, 0]
    w[5:9, :2] = 0.5


def _joint_past_the_skin(gltf, blob):
    j = _values(gltf, blob, _first_weights(gltf)[0])
    j[:7, 2] = min(np.iinfo(j.dtype).max, 250)


def _ibm_last_row(gltf, blob):
    ibm = _values(gltf, blob, gltf["skins"][0]["inverseBindMatrices"])
    ibm[:3, 3] = 1e-4
    ibm[1, 15] = 0.5


def _bad_keys(gltf, blob):
    anim = gltf["animations"][0]
    t = _values(gltf, blob, anim["samplers"][0]["input"])
    t[2] = t[1]
    t[0] = -1.0
    rot = next(c["sampler"] for c in anim["channels"] if c["target"]["path"] == "rotation")
    q = _values(gltf, blob, anim["samplers"][rot]["output"])
    q[:4] *= 1.1


def _channels(gltf, blob):
    anim = gltf["animations"][0]
    anim["channels"] += [dict(anim["channels"][0]), dict(anim["channels"][0])]
    node = anim["channels"][-1]["target"]["node"]
    for key in ("translation", "rotation", "scale"):
        gltf["nodes"][node].pop(key, None)
    gltf["nodes"][node]["matrix"] = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
    # a skinned node whose mesh has no influences
    position = gltf["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
    gltf["meshes"].append({"primitives": [{"attributes": {"POSITION": position}}]})
    gltf["nodes"].append({"mesh": len(gltf["meshes"]) - 1, "skin": 0})
    gltf["scenes"][0]["nodes"].append(len(gltf["nodes"]) - 1)
    keys = gltf["accessors"][anim["samplers"][-1]["input"]]
    keys["count"] -= 1
    keys.pop("min"), keys.pop("max")


def _references(gltf, blob):
    skin = gltf["skins"][0]
    skin["joints"] = skin["joints"] + skin["joints"][1:3]
    gltf["animations"][0]["channels"][0]["target"]["node"] = len(gltf["nodes"]) + 5


def _two_parents(gltf, blob):
    gltf["nodes"].append({"name": "SecondParent", "children": [gltf["skins"][0]["joints"][-1]]})


BROKEN = {"two-parents": _two_parents, "references": _references, "channels": _channels, "strided": _strided, "unnormalized": _unnormalized,
          "negative-duplicate": _negative_and_duplicate, "joint-past-skin": _joint_past_the_skin,
          "ibm-last-row": _ibm_last_row, "bad-keys": _bad_keys}


def _counts(messages) -> dict[str, int]:
    out: dict[str, int] = {}
    for code, n in messages:
        if code in COUNTED:
            out[code] = out.get(code, 0) + n
    return out


def test_strict_finds_every_skeleton_error_khronos_finds(tmp_path):
    files = list(ALL_SAMPLES)
    for base in ("RiggedSimple.glb", "CesiumMan.glb", "Fox.glb"):
        for name, breaks in BROKEN.items():
            gltf, blob = _load(sample(base))
            breaks(gltf, blob)
            files.append(_save(gltf, blob, tmp_path / f"{Path(base).stem}-{name}.glb"))
    reports = {Path(r["file"]).name: r for r in validate_files(files)}
    for path in files:
        report = V.run([path], V.ValidateOptions(strict=True))
        assert report.summary["unreadable"] == 0, path.name
        # the errors: what skellod reports as an error without --strict, as the validator does
        ours = _counts((f.khronos, f.count) for f in report.findings
                       if f.severity == "error" and V.RULES[f.code][0] == "error")
        theirs = _counts((m["code"], 1) for m in reports[path.name]["messages"]
                         if m["severity"] == 0)
        assert ours == theirs, path.name
    # the variants do break what they say
    names = {p.name for p in files}
    assert "RiggedSimple-strided.glb" in names
    strided = _counts((m["code"], 1) for m in reports["RiggedSimple-strided.glb"]["messages"])
    assert strided.get("ANIMATION_SAMPLER_ACCESSOR_WITH_BYTESTRIDE") and \
        strided.get("SKIN_IBM_ACCESSOR_WITH_BYTESTRIDE")


# --- the hostile corpus -------------------------------------------------------------------------

# every case whose input is a plain file (pipes and links have tests of their own)
HOSTILE = [c for c in hc.cases() if "build" in c.expect and "validate" in c.expect
           and isinstance(c.files.get(c.input), bytes)
           and not any(isinstance(v, (hc.Fifo, hc.Link)) for v in c.files.values())]


@pytest.mark.parametrize("case", HOSTILE, ids=lambda c: c.name)
def test_build_and_validate_agree_on_the_hostile_corpus(case, tmp_path):
    from test_hostile import materialize

    path = materialize(case, tmp_path) / case.input
    report = V.run([path])
    try:
        result = pipeline.build(path, pipeline.BuildOptions(out_dir=tmp_path / "out"))
    except UnreadableConfig:
        assert report.exit_code == 2
        return
    except ConfigError as exc:
        side = config_mod.sidecar_for(path)
        assert sorted(exc.problems, key=str) == _validate_sidecar_problems(path, side)
        return
    except SkellodError as exc:
        codes = {f.code for f in report.findings}
        if "has no skins" in exc.message:  # nothing for build to do; validate says so
            assert "no-skins" in codes
        elif isinstance(exc, Unsupported) or "has no uri" in exc.message:
            # build cannot decode it (compressed, or no data: valid glTF); validate checks the rest
            assert "data-compressed" in codes or report.exit_code >= 1
        else:
            assert report.exit_code >= 1, f"build refuses what validate passes: {exc.message}"
        return
    found = sorted((f.code, f.message, f.count) for f in report.findings if f.code in BUILD_WARNS)
    assert sorted((p.code, p.message, p.count) for p in result.problems) == found


# --- broken variants of a real export, through the command line ---------------------------------


def _fox_variant(name: str, tmp_path: Path) -> tuple[Path, list[str]]:
    """Fox.glb broken one way; returns the file and extra validate arguments."""
    gltf, blob = _load(sample("Fox.glb"))
    joints = gltf["skins"][0]["joints"]
    args: list[str] = []
    if name == "duplicate-names":
        gltf["nodes"][joints[3]]["name"] = gltf["nodes"][joints[4]]["name"]
    elif name == "unused-joint":
        gltf["nodes"].append({"name": "Socket"})
        gltf["nodes"][joints[0]].setdefault("children", []).append(len(gltf["nodes"]) - 1)
        joints.append(len(gltf["nodes"]) - 1)
        gltf["skins"][0].pop("inverseBindMatrices")  # identity matrices fit any joint count
    elif name in ("too-many-bones", "too-many-influences"):
        args = ["--max-bones", "10"] if name == "too-many-bones" else ["--max-influences", "1"]
    elif name == "missing-joint-in-sidecar":
        (tmp_path / "fox.skellod.yaml").write_text("skellod: 1\nimportance:\n  NoSuchBone: 3\n")
    elif name == "unnormalized":
        _unnormalized(gltf, blob)
    path = _save(gltf, blob, tmp_path / "fox.glb")
    if name == "truncated":
        path.write_bytes(path.read_bytes()[:5000])
    return path, args


VARIANTS = {"duplicate-names": ("joint-name-duplicate", 1),
            "unused-joint": ("joint-unweighted", 0),
            "too-many-bones": ("bones-over-target", 1),
            "too-many-influences": ("influences-over-target", 1),
            "missing-joint-in-sidecar": ("sidecar-unmatched-name", 1),
            "truncated": ("unreadable", 2),
            "unnormalized": ("weights-not-normalized", 1)}


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_broken_exports_give_their_exit_code_and_finding(name, tmp_path, capsys):
    import xml.etree.ElementTree as ET

    from clitools import skellod

    code, exit_code = VARIANTS[name]
    path, args = _fox_variant(name, tmp_path)
    run = skellod(capsys, "validate", path, *args, "--format", "json")
    assert run.code == exit_code, run.out
    findings = json.loads(run.out)["findings"]
    assert code in {f["code"] for f in findings}
    junit = ET.fromstring(skellod(capsys, "validate", path, *args, "--format", "junit").out)
    case = junit.find(f".//testcase[@name='{code}']")
    assert case is not None
    kind = {0: "system-out", 1: "failure", 2: "error"}[exit_code]
    assert case.find(kind) is not None and case.find(kind).text
    if exit_code == 0:  # a warning: --strict makes it fail CI, unless it is advice on style
        strict = skellod(capsys, "validate", path, *args, "--strict").code
        assert strict == (0 if code in STYLE_RULES else 1)


def test_build_never_imports_the_linter():
    import subprocess
    import sys

    probe = "import sys, skellod_cli.pipeline; print(any('validate' in m for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_build_and_validate_agree_on_broken_exports(name, tmp_path):
    gltf, blob = _load(sample("RiggedSimple.glb"))
    BROKEN[name](gltf, blob)
    path = _save(gltf, blob, tmp_path / "broken.glb")
    try:
        found = _build_warnings(path)
    except SkellodError:  # a problem build cannot repair: validate reports it as an error
        assert V.run([path]).exit_code == 1
        return
    assert found == _validate_findings(path)


def test_one_ibm_tolerance_for_build_and_validate(tmp_path):
    # off by 5e-6: an error for the glTF-Validator, so for validate, and repaired by build
    gltf, blob = _load(sample("RiggedSimple.glb"))
    _values(gltf, blob, gltf["skins"][0]["inverseBindMatrices"])[0, 3] = 5e-6
    path = _save(gltf, blob, tmp_path / "off.glb")
    assert [c for c, _, _ in _validate_findings(path)] == ["ibm-not-affine"]
    result = pipeline.build(path, pipeline.BuildOptions(out_dir=tmp_path / "out"))
    assert [p.code for p in result.problems] == ["ibm-not-affine"]
    assert validate_files([tmp_path / "out" / "off.lod0.glb"])[0]["errors"] == 0
