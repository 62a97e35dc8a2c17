"""`verify` on the real characters, against a second implementation, and its failure modes."""

from __future__ import annotations

import bisect
import hashlib
import json
import sys

import numpy as np
import pytest
import reference
from conftest import SAMPLES, distinct_sidecar, sample
from gltf_builder import Builder

from skellod_cli import anim, pipeline, verify
from skellod_cli import progress as progress_mod
from skellod_cli import skeleton as skeleton_mod
from skellod_cli.errors import InputError, UsageError
from skellod_cli.gltf_io import read

ASSETS = ["CesiumMan.glb", "Fox.glb", "RiggedFigure.gltf", "RobotExpressive.glb",
          "InfiniteSkinnedTentacle.glb"]
HUMANOID = SAMPLES / "humanoid" / "humanoid.glb"


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """asset name -> (input path, manifest path), LODs at 75 %, 50 %, 25 % of the bones."""
    cache = {}

    def get(name):
        if name not in cache:
            folder = tmp_path_factory.mktemp(name.split(".")[0])
            asset = sample(name)
            side = distinct_sidecar(asset, folder, lods=("75%", "50%", "25%"), influences=(4, 4, 4))
            result = pipeline.build(asset, pipeline.BuildOptions(out_dir=folder / "out",
                                                                 importance=side))
            cache[name] = (asset, result.files[-1])
        return cache[name]

    return get


# -- real assets -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ASSETS)
def test_real_assets_lod0_exact_and_errors_grow_as_bones_go(built, name):
    asset, manifest = built(name)
    report = verify.run(asset, manifest)
    lods = report["lods"]
    assert [lod["level"] for lod in lods] == [0, 1, 2, 3]
    assert report["diagonal"] > 0
    assert lods[0]["error_rel"] <= verify.LOD0_TOLERANCE
    assert lods[0]["passed"] and lods[0]["max_error"] == verify.LOD0_TOLERANCE
    errors = [lod["error"] for lod in lods]
    assert errors[1] <= errors[2] <= errors[3], errors
    assert errors[3] > 0
    assert len(lods[0]["clips"]) == len(read(asset).json["animations"])
    for lod in lods:
        assert lod["error"] == max(c["error"] for c in lod["clips"])
        # only bones were removed: the bones alone are the whole error, the mesh adds nothing
        assert lod["error_mesh_rel"] == 0.0
        assert lod["error_bones_rel"] == pytest.approx(lod["error_rel"], abs=1e-6)
        assert lod["worst"]["clip"] in {c["clip"] for c in lod["clips"]}
    assert report["passed"]  # no bounds were set beyond LOD0's


def test_a_bones_only_lod_measures_the_vertex_displacement(built):
    asset, manifest = built("CesiumMan.glb")
    options = verify.VerifyOptions(clips=("0",), fps=10)
    report = verify.run(asset, manifest, options)
    doc = read(asset)
    nodes = anim.skinned_nodes(doc)
    times = verify.sample_times(doc, 0, options)
    ref = verify.positions(doc, nodes, anim.sample_locals(doc, 0, times))
    for lod in report["lods"]:
        out = read(manifest.parent / lod["file"])
        got = verify.positions(out, nodes, anim.sample_locals(out, 0, times))
        moved = max(float(np.linalg.norm(got[k] - ref[k], axis=-1).max()) for k in ref)
        assert lod["error"] == pytest.approx(moved, abs=1e-6 * report["diagonal"])


def _plain_sample(doc_json, floats, clip, t):
    """TRS overrides of every animated node at time t: linear keys, slerp, a loop per channel."""
    anim = doc_json["animations"][clip]
    out: dict[int, dict] = {}
    for ch in anim["channels"]:
        s = anim["samplers"][ch["sampler"]]
        assert s.get("interpolation", "LINEAR") == "LINEAR"
        keys = floats(s["input"])[:, 0]
        vals = floats(s["output"])
        path = ch["target"]["path"]
        if t <= keys[0]:
            v = vals[0]
        elif t >= keys[-1]:
            v = vals[len(keys) - 1]
        else:
            i = bisect.bisect_right(list(keys), t) - 1
            u = (t - keys[i]) / (keys[i + 1] - keys[i])
            a, b = vals[i], vals[i + 1]
            if path == "rotation":
                a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
                if np.dot(a, b) < 0:
                    b = -b
                angle = np.arccos(min(1.0, float(np.dot(a, b))))
                if angle < 1e-9:
                    v = a + u * (b - a)
                else:
                    v = (np.sin((1 - u) * angle) * a + np.sin(u * angle) * b) / np.sin(angle)
                v = v / np.linalg.norm(v)
            else:
                v = a + u * (b - a)
        out.setdefault(ch["target"]["node"], {})[path] = [float(x) for x in v]
    return out


def test_lod2_deviation_matches_an_independent_implementation(built):
    asset, manifest = built("Fox.glb")
    report = verify.run(asset, manifest, verify.VerifyOptions(clips=("Walk",)))
    ours = report["lods"][2]["error"]
    lod2 = manifest.parent / report["lods"][2]["file"]
    original, reduced = reference.Gltf(asset), reference.Gltf(lod2)
    clip = [a.get("name") for a in original.json["animations"]].index("Walk")
    keys = sorted({float(x) for s in original.json["animations"][clip]["samplers"]
                   for x in original.floats(s["input"])[:, 0]})
    worst = 0.0
    for t in list(np.arange(0.0, keys[-1], 1 / 30)) + keys:  # one frame at a time
        pose = _plain_sample(original.json, original.floats, clip, t)
        a = reference.skinned(original, pose)
        b = reference.skinned(reduced, pose)
        for key in a:
            worst = max(worst, float(np.linalg.norm(a[key] - b[key], axis=1).max()))
    assert worst > 0
    assert abs(ours - worst) <= 0.02 * worst


# -- the error curve ---------------------------------------------------------------------------


def test_error_curve_meets_each_lod_at_its_bone_count(built, tmp_path):
    asset, manifest = built("Fox.glb")
    options = verify.VerifyOptions(clips=("Walk", "Run"))
    report = verify.run(asset, manifest, options)
    ks, errors = verify.error_curve(asset, manifest, options)
    assert ks.tolist() == list(range(1, 25)) and errors.shape == (24,)
    assert errors[-1] == 0.0
    for lod in report["lods"][1:]:
        assert np.isclose(errors[lod["bones"] - 1], lod["error"], rtol=1e-4,
                          atol=1e-6 * report["diagonal"])
    side = distinct_sidecar(asset, tmp_path, lods=("75%", "50%", "25%"), influences=(4, 4, 4))
    ch = pipeline.load_character(asset, side)
    assert np.allclose(verify.error_curve(asset, ch, options)[1], errors)

    csv = tmp_path / "curve.csv"
    verify.write_curve(csv, ks, errors, [lod["bones"] for lod in report["lods"]], report["diagonal"])
    rows = csv.read_text().splitlines()
    assert rows[0] == "bones,error,error_rel" and len(rows) == 25
    bones, err, rel = rows[6].split(",")
    assert int(bones) == 6 and np.isclose(float(rel), float(err) / report["diagonal"])
    png = tmp_path / "curve.png"
    verify.write_curve(png, ks, errors, [24, 18, 12, 6], report["diagonal"])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(UsageError, match="use .csv or .png"):
        verify.write_curve(tmp_path / "curve.txt", ks, errors, [], 1.0)


def test_png_without_matplotlib_says_how_to_install_it(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    monkeypatch.setitem(sys.modules, "matplotlib.backends.backend_agg", None)
    with pytest.raises(UsageError, match="matplotlib is not installed") as info:
        verify.write_curve(tmp_path / "c.png", np.arange(1, 3), np.zeros(2), [2], 1.0)
    assert info.value.hint == "pip install skellod[plot]"
    assert not (tmp_path / "c.png").exists()


# -- bounds, options, report -------------------------------------------------------------------


def test_bounds_from_options_and_from_the_manifest(built, tmp_path):
    asset, manifest = built("RiggedFigure.gltf")
    strict = verify.run(asset, manifest, verify.VerifyOptions(max_error=1e-9, clips=("0",)))
    assert not strict["passed"]
    assert [lod["passed"] for lod in strict["lods"]][0] is True
    assert any(not lod["passed"] for lod in strict["lods"][1:])
    assert "FAILED" in verify.render(strict)

    data = json.loads(manifest.read_text())
    data["lods"][1]["max_error"] = 10.0
    data["lods"][3]["max_error_allowed"] = 1e-9  # the bound's name in earlier manifests
    edited = manifest.parent / "edited.skellod.json"
    edited.write_text(json.dumps(data))
    report = verify.run(asset, edited, verify.VerifyOptions(clips=("0",)))
    assert [lod["max_error"] for lod in report["lods"]] == [verify.LOD0_TOLERANCE, 10.0, None, 1e-9]
    assert [lod["passed"] for lod in report["lods"]] == [True, True, True, False]
    # a manifest of an earlier `build --verify` held measurements under max_error
    data["lods"][2].update(max_error=1e-12, max_error_rel=1e-12)
    edited.write_text(json.dumps(data))
    report = verify.run(asset, edited, verify.VerifyOptions(clips=("0",)))
    assert report["lods"][2]["max_error"] is None and report["lods"][2]["passed"]


def test_explicit_times_and_render(built):
    asset, manifest = built("Fox.glb")
    report = verify.run(asset, manifest, verify.VerifyOptions(clips=("Run", "0"), times=(0.0, 0.3)))
    clips = report["lods"][1]["clips"]
    assert [(c["clip"], c["index"], c["frames"]) for c in clips] == [("Run", 2, 2), ("Survey", 0, 2)]
    text = verify.render(report)
    assert "LOD1" in text and "Survey" in text and "bones alone" in text and "near joint" in text
    assert text.rstrip().endswith("passed")


def test_a_file_without_animations_is_checked_in_its_rest_pose(tmp_path):
    asset = sample("skin-multiple-sets.gltf")
    side = distinct_sidecar(asset, tmp_path, lods=("50%",), influences=(4,))
    result = pipeline.build(asset, pipeline.BuildOptions(out_dir=tmp_path / "out", importance=side))
    report = verify.run(asset, result.files[-1])
    assert report["lods"][0]["clips"][0]["clip"] == verify.REST_POSE
    assert report["lods"][0]["clips"][0]["index"] is None
    assert report["passed"]


# -- inconsistent inputs -----------------------------------------------------------------------


def test_manifest_that_is_not_json(built, tmp_path):
    asset, _ = built("Fox.glb")
    bad = tmp_path / "bad.skellod.json"
    bad.write_text("{not json")
    with pytest.raises(InputError, match="not JSON"):
        verify.run(asset, bad)
    bad.write_text("[1, 2]")
    with pytest.raises(InputError, match="not a skellod manifest"):
        verify.run(asset, bad)
    with pytest.raises(InputError, match="manifest not found"):
        verify.run(asset, tmp_path / "missing.skellod.json")


def test_missing_lod_file_and_wrong_input(built, tmp_path):
    asset, manifest = built("Fox.glb")
    data = json.loads(manifest.read_text())
    data["lods"][2]["file"] = "gone.glb"
    edited = manifest.parent / "gone.skellod.json"
    edited.write_text(json.dumps(data))
    with pytest.raises(InputError, match="gone.glb"):
        verify.run(asset, edited)
    other, _ = built("CesiumMan.glb")
    with pytest.raises(InputError, match="sha256") as info:
        verify.run(other, manifest)
    assert "skellod build" in info.value.hint
    with pytest.raises(UsageError, match="no animation named"):
        verify.run(asset, manifest, verify.VerifyOptions(clips=("Dance",)))
    with pytest.raises(UsageError, match="fps"):
        verify.run(asset, manifest, verify.VerifyOptions(fps=0))


# -- simplified LODs: vertices found by their values ---------------------------------------------


def _bar(b, keep=None, lod_rows=None, legacy_source=None, nudge=False):
    r"""A flat two-joint bar, 9 rows of 2 vertices up y, bending at its middle:

        16 +--+ 17     row 8 (y = 2), all Mid
           |\ |
         .  ..         rows 1-7 blend Root into Mid
           | \|
         0 +--+ 1      row 0 (y = 0), all Root

    `keep` picks (and orders) the vertices of a LOD drawing the strip between `lod_rows`
    (rows of the kept vertices); `legacy_source` adds an earlier version's _SKELLOD_SOURCE.
    """
    j = b.tree({"Root": {"Mid": {}}}, offset=(0.0, 1.0, 0.0))
    skin = b.skin([j["Root"], j["Mid"]])
    y = np.repeat(np.linspace(0.0, 2.0, 9), 2)
    pos = np.stack([np.tile([-0.2, 0.2], 9), y, np.zeros(18)], 1)
    w_mid = np.clip(y - 0.5, 0, 1)
    joints = np.tile([0, 1, 0, 0], (18, 1))
    weights = np.stack([1 - w_mid, w_mid, np.zeros(18), np.zeros(18)], 1)
    rows = np.arange(9) if lod_rows is None else np.asarray(lod_rows)
    quads = [(2 * a, 2 * a + 1, 2 * c + 1, 2 * c) for a, c in zip(rows[:-1], rows[1:])]
    tris = np.array([[a, b_, c] for a, b_, c, d in quads] + [[a, c, d] for a, b_, c, d in quads])
    if keep is not None:
        where = np.full(18, -1)
        where[keep] = np.arange(len(keep))
        pos, joints, weights, tris = pos[keep], joints[keep], weights[keep], where[tris]
        if nudge:
            pos = pos.copy()
            pos[0, 2] += 0.01  # no longer a copy of an input vertex
    prim = b.primitive(pos, tris.reshape(-1), joints, weights)
    if legacy_source is not None:
        prim["attributes"]["_SKELLOD_SOURCE"] = b.accessor(
            np.asarray(legacy_source, np.float32), 5126, "SCALAR")
    b.node("Bar", mesh=b.mesh([prim]), skin=skin)
    b.channels([(j["Mid"], "rotation", [0, 1], [[0, 0, 0, 1], [0, 0, 0.7071068, 0.7071068]],
                 "LINEAR")])


def _manifest_for(folder, input_path, lod_files):
    digest = hashlib.sha256(input_path.read_bytes()).hexdigest()
    data = {"skellod": 1, "input": {"file": input_path.name, "sha256": digest},
            "joints": [{"name": "Root", "node": 0, "parent": -1, "importance": 1,
                        "effective_importance": 1},
                       {"name": "Mid", "node": 1, "parent": 0, "importance": 1,
                        "effective_importance": 1}],
            "skins": [{"skin": 0, "joints": [0, 1]}],
            "lods": [{"level": i, "file": f, "bones": 2} for i, f in enumerate(lod_files)]}
    path = folder / "bar.skellod.json"
    path.write_text(json.dumps(data))
    return path


SHUFFLED = np.random.default_rng(2).permutation(18)
ENDS = np.array([17, 0, 8, 9, 16, 1])  # rows 0, 4 and 8, in another order


def _bar_files(tmp_path, **lod1):
    source = Builder()
    _bar(source)
    input_path = source.write(tmp_path / "bar.glb")
    lod0 = Builder()
    _bar(lod0, keep=SHUFFLED)
    lod0.write(tmp_path / "bar.lod0.glb")
    coarse = Builder()
    _bar(coarse, keep=ENDS, lod_rows=[0, 4, 8], **lod1)
    coarse.write(tmp_path / "bar.lod1.glb")
    return input_path, _manifest_for(tmp_path, input_path, ["bar.lod0.glb", "bar.lod1.glb"])


def test_simplified_lod_vertices_are_found_by_their_values(tmp_path):
    input_path, manifest = _bar_files(tmp_path)
    rest = verify.run(input_path, manifest, verify.VerifyOptions(times=(0.0,)))
    assert rest["lods"][0]["error"] < 1e-6 and rest["lods"][1]["error"] < 1e-6
    bent = verify.run(input_path, manifest, verify.VerifyOptions(times=(1.0,)))
    lod0, lod1 = bent["lods"]
    assert lod0["error"] < 1e-6 and lod0["passed"]
    # bent 90 degrees, rows 1-3 and 5-7 leave the coarse strip's straight segments
    assert lod1["error"] > 0.05
    assert lod1["error_mesh_rel"] == pytest.approx(lod1["error_rel"], abs=1e-6)
    assert lod1["error_bones_rel"] < 1e-6
    assert lod1["worst"]["node"] == "Bar" and lod1["worst"]["time"] == 1.0


def test_a_lod_vertex_that_is_no_copy_fails_clearly_unless_an_earlier_file_maps_it(tmp_path):
    input_path, manifest = _bar_files(tmp_path, nudge=True)
    with pytest.raises(InputError, match="1 of its 6 vertices match no vertex of the input"):
        verify.run(input_path, manifest)
    # files of the earlier version carry each vertex's input vertex: they still verify
    input_path, manifest = _bar_files(tmp_path, nudge=True, legacy_source=ENDS)
    report = verify.run(input_path, manifest, verify.VerifyOptions(times=(0.0,)))
    assert report["lods"][1]["error"] == pytest.approx(0.01, rel=1e-3)


# -- simplified LODs on real characters ----------------------------------------------------------


@pytest.fixture(scope="module")
def simplified(tmp_path_factory):
    """asset name -> (input, verify report at three times of clip 0, LOD folder) for LODs
    (bones, triangles): (50 %, 1), (100 %, 0.5), (50 %, 0.5), (100 %, 0.25)."""
    cache = {}

    def get(name):
        if name not in cache:
            folder = tmp_path_factory.mktemp(name.split(".")[0] + "-simplified")
            asset = HUMANOID if name == HUMANOID.name else sample(name)
            side = folder / f"{asset.stem}.skellod.yaml"
            side.write_text("skellod: 1\ndefault_importance: 1\nlods:\n"
                            + "".join(f"  - bones: \"{b}\"\n    triangles: {t}\n" for b, t in
                                      (("50%", 1.0), ("100%", 0.5), ("50%", 0.5), ("100%", 0.25))))
            result = pipeline.build(asset, pipeline.BuildOptions(out_dir=folder / "out",
                                                                 importance=side))
            times = (0.25, 0.5, 0.75)
            report = verify.run(asset, result.files[-1],
                                verify.VerifyOptions(clips=("0",), times=times))
            cache[name] = (asset, report, folder / "out", np.array(times))
        return cache[name]

    return get


def _posed_surface(doc, times):
    """Every skinned vertex (T, V, 3) and triangle (F, 3) of a document, posed by clip 0."""
    nodes = anim.skinned_nodes(doc)
    posed = verify.positions(doc, nodes, anim.sample_locals(doc, 0, times))
    points, tris, offset = [], [], 0
    for n in nodes:
        mesh = verify.node_mesh(doc, n)
        points.append(np.concatenate([posed[(n, p)] for p in range(len(mesh.offsets) - 1)], 1))
        tris.append(mesh.triangles + offset)
        offset += len(mesh.positions)
    return np.concatenate(points, 1), np.concatenate(tris)


@pytest.mark.parametrize("name", ["CesiumMan.glb", "Fox.glb", "RiggedFigure.gltf",
                                  "RobotExpressive.glb", "humanoid.glb"])
def test_a_simplified_lod_error_bounds_the_exact_distance_and_grows_as_triangles_go(
        simplified, name):
    from test_deviation import exact_distance

    asset, report, folder, times = simplified(name)
    src, src_tris = _posed_surface(read(asset), times)
    used = np.unique(src_tris)
    lods = report["lods"]
    # every bone and half or a quarter of the triangles; half the bones and half the triangles
    for lod in (lods[2], lods[3], lods[4]):
        out, out_tris = _posed_surface(read(folder / lod["file"]), times)
        exact = 0.0
        for f in range(len(times)):
            # original vertices to the LOD surface, and LOD vertices to the original surface
            to_lod = exact_distance(src[f, used], out[f], out_tris, lod["error"]).max()
            to_src = exact_distance(out[f, np.unique(out_tris)], src[f], src_tris,
                                    3 * lod["error"]).max()
            assert to_lod <= lod["error"] * (1 + 1e-6) + 1e-9, (lod["level"], f)
            exact = max(exact, to_lod, to_src)
        # float32 products: the error may round below an exact distance it equals
        assert exact * (1 - 1e-6) <= lod["error"] <= 3 * exact, (lod["level"],
                                                                 lod["error"] / exact)
    # never shrinks with the triangles; it may stay when the feature that deviates most
    # already went at the finer rung (a prefix LOD keeps every collapse of the one before)
    assert 0 < lods[2]["error"] <= lods[4]["error"]
    assert lods[0]["error_rel"] <= verify.LOD0_TOLERANCE


@pytest.mark.parametrize("name", ["CesiumMan.glb", "Fox.glb"])
def test_the_two_causes_are_measured_apart(simplified, name):
    _, report, _, _ = simplified(name)
    bones_only, mesh_only, both = report["lods"][1:4]
    assert bones_only["error_mesh_rel"] == 0.0 and bones_only["error_bones_rel"] > 0
    assert mesh_only["error_bones_rel"] <= verify.LOD0_TOLERANCE
    assert mesh_only["error_mesh_rel"] == pytest.approx(mesh_only["error_rel"], abs=1e-6)
    # the same bones and the same triangles as those two LODs: the same two parts
    assert both["error_bones_rel"] == pytest.approx(bones_only["error_rel"], abs=1e-6)
    assert both["error_mesh_rel"] == pytest.approx(mesh_only["error_mesh_rel"], abs=1e-6)


def test_nodes_drawing_one_mesh_share_its_match_and_settle_it_in_their_own_poses(tmp_path):
    # the tentacle's 84 skinned nodes draw one mesh, each with a skin of its own
    asset = sample("InfiniteSkinnedTentacle.glb")
    side = tmp_path / "t.skellod.yaml"
    side.write_text('skellod: 1\ndefault_importance: 1\nlods:\n  - bones: "100%"\n'
                    "    triangles: 0.25\n")
    result = pipeline.build(asset, pipeline.BuildOptions(out_dir=tmp_path / "out", importance=side))
    last = json.loads(result.files[-1].read_text())["lods"][-1]["file"]
    doc, lod = read(asset), read(tmp_path / "out" / last)
    nodes = anim.skinned_nodes(doc)[:12]
    assert len({doc.json["nodes"][n]["mesh"] for n in nodes}) == 1
    skeleton = skeleton_mod.from_gltf(doc.json, doc.name)
    probes = verify.probe_poses(doc, nodes)
    shared: dict = {}
    fields = ("dropped_corners", "dropped_weights", "sample_src", "sample_src_weights")
    settled = []
    for n in nodes:
        alone = verify.pair_node(doc, lod, n, skeleton, None, "lod", poses=probes[n])
        pair = verify.pair_node(doc, lod, n, skeleton, None, "lod", poses=probes[n],
                                matches=shared)
        for f in fields:
            assert np.array_equal(getattr(pair.correspondence, f),
                                  getattr(alone.correspondence, f)), (n, f)
        settled.append(pair.correspondence.dropped_corners)
    assert len(shared) == 1
    # the poses differ from node to node, and so do some of the settled matches
    assert any(not np.array_equal(s, settled[0]) for s in settled[1:])


class Recorder(progress_mod.Progress):
    def __init__(self):
        self.tasks: list[list] = []

    def task(self, label, total=None):
        self.tasks.append([label, total, 0, set()])

    def advance(self, units=1, detail=None):
        self.tasks[-1][2] += units
        self.tasks[-1][3].add(detail)


def test_verify_and_the_curve_report_progress_per_lod_and_clip(built):
    asset, manifest = built("Fox.glb")
    options = verify.VerifyOptions(clips=("Walk", "Run"), fps=10)
    shown = Recorder()
    report = verify.run(asset, manifest, options, shown)
    frames = sum(c["frames"] for c in report["lods"][0]["clips"])
    label, total, done, details = shown.tasks[-1]
    assert label == "verifying" and total == done == frames * len(report["lods"])
    assert {"Walk: LOD0", "Run: LOD3"} <= details
    shown = Recorder()
    verify.error_curve(asset, manifest, options, shown)
    assert shown.tasks[-1][:3] == ["error curve", frames, frames]
