"""`verify`'s fixed rows over joint matrices measure what posing every vertex measures."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SAMPLE_FILES, SAMPLES
from gltf_builder import Builder

from skellod_cli import pipeline, verify
from skellod_cli.gltf_io import read
from skellod_cli.ops import deviation, skinning

CHARACTERS = SAMPLE_FILES + [SAMPLES / "humanoid" / "humanoid.glb"]
LODS = (("50%", 1.0, 4), ("100%", 0.5, 4), ("50%", 0.25, 2))
TOLERANCE = 2e-6  # of the diagonal: both paths pose in float32 relative to the joints' centre


def _build(asset, folder):
    """LODs of fewer bones, fewer triangles and both, with importances that differ per joint."""
    from skellod_cli import skeleton

    doc = read(asset)
    sk = skeleton.from_gltf(doc.json, doc.name)
    values = np.random.default_rng(3).permutation(len(sk)) + 1
    lines = ["skellod: 1", "importance:"]
    lines += [f'  "#{int(n)}": {int(v)}' for n, v in zip(sk.nodes, values)]
    lines.append("lods:")
    for bones, triangles, influences in LODS:
        lines += [f'  - bones: "{bones}"', f"    triangles: {triangles}",
                  f"    max_influences: {influences}"]
    side = folder / f"{asset.stem}.skellod.yaml"
    side.write_text("\n".join(lines) + "\n")
    result = pipeline.build(asset, pipeline.BuildOptions(out_dir=folder / "out", importance=side))
    return result.files[-1]


def _gathered(monkeypatch, asset, manifest, options):
    with monkeypatch.context() as m:
        m.setattr(verify, "LINEAR", False)
        return verify.run(asset, manifest, options)


def _assert_same(monkeypatch, asset, manifest, options, fast, slow):
    tol = TOLERANCE * slow["diagonal"]
    assert fast["diagonal"] == slow["diagonal"]
    for a, b in zip(fast["lods"], slow["lods"]):
        assert a["passed"] == b["passed"]
        assert abs(a["error"] - b["error"]) <= tol, (a["level"], a["error"], b["error"])
        for part in ("error_bones_rel", "error_mesh_rel"):
            assert abs(a[part] - b[part]) <= TOLERANCE, (a["level"], part, a[part], b[part])
        for ca, cb in zip(a["clips"], b["clips"]):
            assert abs(ca["error"] - cb["error"]) <= tol, (a["level"], ca["clip"])
        if a["level"] == 0:
            assert a["error"] == b["error"] == 0.0
        wa, wb = a["worst"], b["worst"]
        if wa == wb:
            continue
        # a tie (a rigid part deviates alike at every time, or in several clips; seam vertices
        # are duplicates; repeated segments move alike): the clip and time the rows name are a
        # worst time too
        index = a["clips"][[c["clip"] for c in a["clips"]].index(wa["clip"])]["index"]
        again = _gathered(monkeypatch, asset, manifest, verify.VerifyOptions(
            clips=() if index is None else (str(index),), times=(wa["time"],)))
        assert abs(again["lods"][a["level"]]["error"] - b["error"]) <= tol, (wa, wb)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    cache = {}

    def get(asset):
        if asset not in cache:
            cache[asset] = _build(asset, tmp_path_factory.mktemp(asset.stem))
        return cache[asset]

    return get


@pytest.mark.parametrize("asset", CHARACTERS, ids=lambda p: p.name)
def test_rows_measure_what_posed_vertices_measure_on_every_sample(built, monkeypatch, asset):
    manifest = built(asset)
    options = verify.VerifyOptions(fps=10)
    fast = verify.run(asset, manifest, options)
    slow = _gathered(monkeypatch, asset, manifest, options)
    _assert_same(monkeypatch, asset, manifest, options, fast, slow)
    assert fast["lods"][-1]["error"] > 0


def test_many_frames_are_measured_in_chunks_alike(built, monkeypatch):
    asset = SAMPLES / "Khronos_CesiumMan_glb" / "CesiumMan.glb"
    manifest = built(asset)
    # more frames than one product and one chunk hold
    options = verify.VerifyOptions(clips=("0",), fps=200)
    fast = verify.run(asset, manifest, options)
    assert fast["lods"][0]["clips"][0]["frames"] > verify.LINEAR_FRAMES > deviation.FRAMES
    _assert_same(monkeypatch, asset, manifest, options, fast,
                 _gathered(monkeypatch, asset, manifest, options))


def test_a_morphing_mesh_is_posed_and_gathered_beside_rows(tmp_path, monkeypatch):
    #   Shoulder ── Elbow      two meshes on one skin: a strip that morphs, a strip that does not
    b = Builder()
    j = b.tree({"Shoulder": {"Elbow": {}}}, offset=(1.0, 0.0, 0.0))
    skin = b.skin([j["Shoulder"], j["Elbow"]])
    x = np.linspace(0, 2, 12)
    strip = np.concatenate([np.stack([x, np.zeros(12), np.zeros(12)], 1),
                            np.stack([x, 0.2 * np.ones(12), np.zeros(12)], 1)])
    indices = np.concatenate([[i, i + 1, i + 12, i + 1, i + 13, i + 12] for i in range(11)])
    joints = np.zeros((24, 4), np.int64)
    joints[:, 1] = 1
    share = np.clip(strip[:, 0] - 0.5, 0, 1)
    weights = np.zeros((24, 4))
    weights[:, 0], weights[:, 1] = 1 - share, share
    kw = dict(indices=indices.tolist(), joints=joints.tolist(), weights=weights)
    morph = b.mesh([b.morph_primitive(strip, [np.tile([0, 0, 0.1], (24, 1))], **kw)])
    b.gltf["meshes"][morph]["weights"] = [1.0]
    plain = b.mesh([b.primitive(strip + [0, 0, 1], **kw)])
    b.node("Morphing", mesh=morph, skin=skin)
    b.node("Plain", mesh=plain, skin=skin)
    angles = np.radians([0.0, 45.0, 90.0])
    b.channels([(j["Elbow"], "rotation", [0, 1, 2], np.stack(
        [np.zeros(3), np.zeros(3), np.sin(angles / 2), np.cos(angles / 2)], 1), "LINEAR")],
        name="Bend")
    asset = b.write(tmp_path / "arms.glb")
    doc = read(asset)
    morphing = [n for n in verify.anim.skinned_nodes(doc) if verify._morphing([doc], n)]
    assert [doc.json["nodes"][n]["name"] for n in morphing] == ["Morphing"]
    side = tmp_path / "arms.skellod.yaml"
    side.write_text("skellod: 1\ndefault_importance: 1\nlods:\n  - bones: 1\n"
                    "  - bones: 2\n    triangles: 0.5\n")
    manifest = pipeline.build(asset, pipeline.BuildOptions(out_dir=tmp_path / "out",
                                                           importance=side)).files[-1]
    options = verify.VerifyOptions(fps=10)
    fast = verify.run(asset, manifest, options)
    _assert_same(monkeypatch, asset, manifest, options, fast,
                 _gathered(monkeypatch, asset, manifest, options))
    assert fast["lods"][1]["error"] > 0 and fast["lods"][2]["error"] > 0


# -- the rows on a tiny rig -----------------------------------------------------------------------
#
#   joint 0 ── joint 1 ── joint 2      a strip of 8 vertices along x, weights blending
#                                      neighbouring joints; a LOD drops vertices 2 and 5


def _strip():
    rng = np.random.default_rng(5)
    x = np.linspace(0, 3, 8)
    points = np.stack([x, np.zeros(8), rng.normal(0, 0.05, 8)], axis=1)
    top = np.stack([x, np.ones(8), np.zeros(8)], axis=1)
    points = np.concatenate([points, top])
    tris = np.array([[i, i + 1, i + 8] for i in range(7)] + [[i + 1, i + 9, i + 8]
                                                              for i in range(7)])
    near = np.clip(np.round(points[:, 0]).astype(np.int64), 0, 2)
    joints = np.stack([near, np.clip(near + 1, 0, 2)], axis=1)
    w = rng.uniform(0.5, 1.0, len(points))
    weights = np.stack([w, 1 - w], axis=1)
    return points, tris, joints, weights


def _matrices(frames, joints, seed):
    rng = np.random.default_rng(seed)
    out = np.zeros((frames, joints, 3, 4))
    for j in range(joints):
        angle = rng.uniform(-1, 1, frames)
        c, s = np.cos(angle), np.sin(angle)
        out[:, j, 0, 0], out[:, j, 0, 1], out[:, j, 1, 0], out[:, j, 1, 1] = c, -s, s, c
        out[:, j, 2, 2] = 1
        out[:, j, :, 3] = rng.normal(0, 0.3, (frames, 3))
    return out


def test_pair_rows_equal_the_gathered_deviation_and_kept_vertices_cancel():
    points, tris, joints, weights = _strip()
    keep = np.setdiff1d(np.arange(len(points)), [2, 5])
    remap = np.full(len(points), -1)
    remap[keep] = np.arange(len(keep))
    lod_tris = np.array([[0, 1, 8], [1, 3, 9], [3, 4, 11], [4, 6, 12], [6, 7, 14], [1, 9, 8],
                         [3, 11, 9], [4, 12, 11], [6, 14, 12], [7, 15, 14]])
    lod_tris = remap[lod_tris]  # as LOD vertex indices
    corr = deviation.correspond(points, tris, points[keep], lod_tris, keep)
    assert len(corr.dropped) == 2
    frames = 70  # more than one product's frames
    mats = _matrices(frames, 3, 1)
    lod_weights = weights.copy()
    lod_weights[9:12] = [[1.0, 0.0]] * 3  # the LOD skin differs at a few kept vertices
    columns = np.arange(3)
    original = skinning.Side(points=points, columns=columns[joints], weights=weights)
    lod = skinning.Side(points=points[keep], columns=columns[joints[keep]],
                        weights=lod_weights[keep])
    center = np.array([1.5, 0.5, 0.0])
    pairs = deviation.pair_rows(corr, original, lod, center)
    # kept vertices posed alike by both skins have no row at all
    rows_of_kept = np.unique(pairs.rows.row[pairs.rows.row < len(corr.kept)])
    assert set(corr.kept[rows_of_kept]) == {9, 10, 11}
    layout, groups = skinning.prepare_rows(pairs.rows, np.zeros(pairs.rows.count, np.int64),
                                           center=center)
    m = skinning.stack(mats, center)
    got, block = deviation.maxima(layout, groups, 1, m)

    def posed(p, j, w):
        return np.stack([verify.anim.skin_points(p[None], j, w, mats[t:t + 1])[0]
                         for t in range(frames)])

    want = deviation.deviation(corr, posed(points, joints, weights),
                               posed(points[keep], joints[keep], lod_weights[keep]))
    np.testing.assert_allclose(got[0], want.error, rtol=1e-5, atol=1e-6)
    f = int(np.argmax(want.error))
    row, diff = deviation.worst_row(layout, int(block[0, f]), m, f)
    assert pairs.kind[row] == want.kind[f] and pairs.vertex[row] == want.vertex[f]
    assert np.isclose(np.linalg.norm(diff), want.error[f], rtol=1e-5)


def test_identical_skins_give_no_rows():
    points, tris, joints, weights = _strip()
    side = skinning.Side(points=points, columns=joints, weights=weights)
    pairs = deviation.displacement_rows(np.arange(len(points)), side, side, np.zeros(3))
    assert pairs.rows.count == len(points) and len(pairs.rows.row) == 0
    layout, groups = skinning.prepare_rows(pairs.rows, np.zeros(len(points), np.int64))
    assert not layout.blocks and not len(groups)


def test_a_lod_that_moves_apart_is_measured_with_its_own_motion(tmp_path, monkeypatch):
    from test_verify import ENDS, SHUFFLED, _bar, _manifest_for

    source = Builder()
    _bar(source)
    input_path = source.write(tmp_path / "bar.glb")
    lod0 = Builder()
    _bar(lod0, keep=SHUFFLED)
    lod0.write(tmp_path / "bar.lod0.glb")
    coarse = Builder()
    _bar(coarse, keep=ENDS, lod_rows=[0, 4, 8])
    coarse.gltf["nodes"][0]["translation"] = [0.1, 0.0, 0.0]  # its skeleton moved aside
    coarse.write(tmp_path / "bar.lod1.glb")
    manifest = _manifest_for(tmp_path, input_path, ["bar.lod0.glb", "bar.lod1.glb"])
    lod = read(tmp_path / "bar.lod1.glb")
    assert not verify.same_motion_as(read(input_path), lod)
    options = verify.VerifyOptions(times=(0.0, 0.5, 1.0))
    fast = verify.run(input_path, manifest, options)
    _assert_same(monkeypatch, input_path, manifest, options, fast,
                 _gathered(monkeypatch, input_path, manifest, options))
    assert fast["lods"][0]["error"] == 0.0
    assert fast["lods"][1]["error"] >= 0.1 - 1e-6


def test_folding_inverse_binds_into_rows_poses_the_same_points():
    points, tris, joints, weights = _strip()
    rng = np.random.default_rng(7)
    # columns 0-2 are joints 0-2; column 3 is joint 1 again with another inverse bind matrix
    ibms = np.tile(np.eye(4), (4, 1, 1))
    ibms[:, :3, 3] = rng.normal(0, 0.5, (4, 3))
    ibms[:, :3, :3] += rng.normal(0, 0.1, (4, 3, 3))
    into = np.array([0, 1, 2, 1])
    columns = np.where(np.arange(len(points))[:, None] % 2, np.where(joints == 1, 3, joints),
                       joints)
    side = skinning.Side(points=points, columns=columns, weights=weights)
    center = np.array([1.5, 0.5, 0.0])
    corners = np.array([[0, 1, 8], [3, 4, 11], [5, 5, 5]])
    blend = np.array([[0.2, 0.3, 0.5], [1 / 3, 1 / 3, 1 / 3], [1.0, 0.0, 0.0]])
    rows = skinning.point_rows(side, corners, blend, center)
    folded = skinning.folded(rows, ibms, into, center)
    # entries of one point on joint 1 through both columns are one entry now
    assert len(np.unique(folded.row * 3 + folded.col)) == len(folded.row)
    assert folded.col.max() == 2 and len(folded.row) < len(rows.row)
    world = _matrices(5, 3, 2)
    full = np.zeros((5, 3, 4, 4))
    full[:, :, :3], full[:, :, 3, 3] = world, 1.0
    skin = np.einsum("tcij,cjk->tcik", full[:, into], ibms)[:, :, :3]   # joint matrices (T, 4, 3, 4)
    origin = rng.normal(0, 1, (5, 3))
    want = np.zeros((3, 3, 5))
    got = np.zeros((3, 3, 5))
    np.add.at(want, rows.row, (skinning.stack(skin, center, origin).reshape(-1, 4, 3, 5)
                               [rows.col] * rows.value[:, :, None, None]).sum(axis=1))
    np.add.at(got, folded.row, (skinning.stack_nodes(full, np.arange(3), origin)
                                .reshape(-1, 4, 3, 5)[folded.col]
                                * folded.value[:, :, None, None]).sum(axis=1))
    np.testing.assert_allclose(got, want, atol=1e-5)


def _reference_maxima(layout, block_group, groups, m):
    """Per group and frame the largest row norm, one row at a time in float64."""
    frames = m.shape[1] // 3
    best = np.zeros((groups, frames))
    for b, (start, stop, rows, x) in enumerate(layout.blocks):
        p = x[:stop - start].astype(np.float64) @ m[rows].astype(np.float64)
        d = np.sqrt((p.reshape(len(p), 3, frames) ** 2).sum(axis=1)).max(axis=0)
        best[block_group[b]] = np.maximum(best[block_group[b]], d)
    return best


def test_maxima_of_many_small_blocks_equal_a_row_by_row_reference():
    # rows over 40 matrices, each on 1 to 4 of them: blocks of many sizes, padded and batched
    rng = np.random.default_rng(11)
    count, columns, frames = 900, 40, deviation.FRAMES + 9
    width = rng.integers(1, 5, count)
    row = np.repeat(np.arange(count), width)
    col = (np.repeat(rng.integers(0, columns - 4, count), width)
           + np.concatenate([np.arange(w) for w in width]))
    rows = skinning.Rows(row=row, col=col, value=rng.normal(0, 1, (len(row), 4)), count=count)
    group = rng.integers(0, 3, count)
    layout, block_group = skinning.prepare_rows(rows, group)
    sizes = [stop - start for start, stop, _, _ in layout.blocks]
    assert len(set(sizes)) > 3 and len(layout.blocks) > 20
    for start, stop, _, x in layout.blocks:  # padding rows are zeros
        assert len(x) == skinning.padded(stop - start) and not x[stop - start:].any()
    m = rng.normal(0, 1, (4 * columns, 3 * frames)).astype(np.float32)
    got, block = deviation.maxima(layout, block_group, 3, m)
    want = _reference_maxima(layout, block_group, 3, m)
    np.testing.assert_allclose(got, want, rtol=1e-5)
    for g in range(3):
        for f in (0, frames - 1):
            row, diff = deviation.worst_row(layout, int(block[g, f]), m, f)
            assert group[row] == g and np.isclose(np.linalg.norm(diff), want[g, f], rtol=1e-5)
    # a row that is not a number counts as infinitely far
    m[0, 5] = np.nan
    got, _ = deviation.maxima(layout, block_group, 3, m)
    touched = {int(block_group[b]) for b, (_, _, r, _) in enumerate(layout.blocks) if 0 in r}
    assert all(np.isinf(got[g, 5]) for g in touched)


def test_padded_sizes_waste_at_most_an_eighth():
    sizes = np.array([skinning.padded(n) for n in range(1, 2000)])
    assert (sizes >= np.arange(1, 2000)).all() and (sizes % 8 == 0).all()
    assert (sizes[63:] <= np.arange(64, 2000) * 9 / 8).all()
    assert len(np.unique(sizes[:skinning.BLOCK])) < 40


def test_a_lod_listed_twice_is_measured_once(built):
    asset = SAMPLES / "Khronos_CesiumMan_glb" / "CesiumMan.glb"
    manifest = built(asset)
    doc = read(asset)
    # a LOD that moves as the input does (one that moves apart has columns of its own)
    lods = [read(manifest.parent / e["file"]) for e in verify.read_manifest(manifest)["lods"]]
    lod = next(d for d in lods[1:] if verify.same_motion_as(doc, d))
    nodes = verify.anim.skinned_nodes(doc)
    from skellod_cli import skeleton
    sk = skeleton.from_gltf(doc.json, doc.name)
    same = True
    pairs = [verify.pair_node(doc, lod, n, sk, 2, "lod", same) for n in nodes]
    posers = {n: verify.NodePoser(doc, n) for n in nodes}
    once = verify._Linear(nodes, posers, [pairs], [same])
    twice = verify._Linear(nodes, posers, [pairs, pairs], [same, same])
    assert len(twice.layout.order) == len(once.layout.order)
    assert len(twice.groups) == len(once.groups)
    times = np.linspace(0.1, 1.0, 7)
    world = verify.anim.world_matrices(doc, verify.anim.sample_locals(doc, 0, times))
    origin = world[:, :, :3, 3].mean(axis=1)
    [a] = once.measure(world, [world], origin)
    b, c = twice.measure(world, [world, world], origin)
    for x, y, z in zip(a[:3], b[:3], c[:3]):
        np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(x, z)
    assert a[0].max() > 0
    f = int(np.argmax(a[0]))
    assert a[3](f)[:2] == b[3](f)[:2] == c[3](f)[:2]
