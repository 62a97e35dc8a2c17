"""How build holds its data: views instead of copies, files streamed as they are encoded, and
row-wise steps done a block at a time, each giving exactly what the whole-array form gives."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
from conftest import sample
from test_mesh_lods import sidecar_with_triangles

from skellod_cli import pipeline, skins
from skellod_cli.errors import UsageError
from skellod_cli.gltf_io import atomic, read
from skellod_cli.gltf_io.writer import Output, glb_chunks, to_glb
from skellod_cli.ops import reduce as reduce_mod
from skellod_cli.ops import simplify as S

# -- the reader: tightly packed accessors are views of the buffer --------------------------------


def test_packed_accessors_are_read_only_views_of_the_buffer():
    doc = read(sample("Fox.glb"))
    prim = doc.json["meshes"][0]["primitives"][0]
    for index in prim["attributes"].values():
        values = doc.accessor(index)
        assert not values.flags.writeable
        assert np.shares_memory(values, np.frombuffer(doc.buffers[0], np.uint8))
        with pytest.raises(ValueError):
            values[0] = 0


def test_strided_accessors_are_copies():
    from skellod_cli.gltf_io.accessors import element_size

    doc = read(sample("InfiniteSkinnedTentacle.glb"))  # interleaved vertex attributes
    views = doc.json["bufferViews"]
    strided = [i for i, a in enumerate(doc.json["accessors"]) if "bufferView" in a
               and views[a["bufferView"]].get("byteStride", 0)
               not in (0, element_size(a["componentType"], a["type"]))]
    assert strided
    buffer = np.frombuffer(doc.buffers[0], np.uint8)
    for index in strided:
        values = doc.accessor(index)
        assert not np.shares_memory(values, buffer) and values.flags.c_contiguous


def test_forgotten_floats_are_made_again_equal():
    doc = read(sample("Fox.glb"))
    index = doc.json["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
    before = doc.floats(index).copy()
    doc.forget_floats()
    assert not any(key[0] == "float" for key in doc._cache)
    assert np.array_equal(doc.floats(index), before)


# -- the simplifier's bookkeeping -----------------------------------------------------------------


def _reference_weld(columns):
    """weld_vertices as it was written first: one sort of whole rows."""
    n = len(columns[0])
    key = np.concatenate([np.ascontiguousarray(c).reshape(n, -1).view(np.uint8).reshape(n, -1)
                          for c in columns], axis=1)
    packed = np.ascontiguousarray(key).view(np.dtype((np.void, key.shape[1]))).reshape(n)
    _, first, inverse = np.unique(packed, return_index=True, return_inverse=True)
    rank = np.argsort(first, kind="stable")
    renumber = np.zeros(len(first), np.int64)
    renumber[rank] = np.arange(len(first))
    return renumber[inverse.reshape(-1)], first[rank]


@pytest.mark.parametrize("seed", range(4))
def test_weld_by_hash_equals_a_sort_of_rows(seed):
    rng = np.random.default_rng(seed)
    n = 2000
    pos = rng.integers(0, 6, (n, 3)).astype(np.float32)  # few distinct values: many copies
    uv = rng.integers(0, 2, (n, 2)).astype(np.float32)
    joints = rng.integers(0, 3, (n, 4)).astype(np.uint8)  # 4 bytes: rows are not whole words
    ids, first = S.weld_vertices([pos, uv, joints])
    want_ids, want_first = _reference_weld([pos, uv, joints])
    assert np.array_equal(ids, want_ids) and np.array_equal(first, want_first)
    assert len(first) < n  # the case is not trivial


def test_a_hash_collision_falls_back_to_sorting_rows(monkeypatch):
    rows = np.array([[1, 2, 3], [4, 5, 6], [1, 2, 3], [7, 8, 9], [4, 5, 6]], np.float32)
    monkeypatch.setattr(S, "_HASH_MIX", np.uint64(0))  # every row hashes alike
    assert S._equal_rows(np.zeros((5, 2), np.uint64)) is not None  # equal rows: no collision
    ids, first = S.weld_vertices([rows])
    assert ids.tolist() == [0, 1, 0, 2, 1] and first.tolist() == [0, 1, 3]


def test_used_vertices_equal_unique():
    idx = np.random.default_rng(3).integers(0, 500, 3000).astype(np.uint32)
    assert np.array_equal(S._used_vertices(idx, 700), np.unique(idx))
    assert S._used_vertices(np.zeros(0, np.uint32), 5).size == 0


# -- the skin stage: cleaning a block at a time ---------------------------------------------------


def test_influences_cleaned_in_blocks_equal_one_pass(monkeypatch):
    rng = np.random.default_rng(5)
    joints = rng.integers(0, 20, (1000, 8)).astype(np.int64)
    weights = rng.random((1000, 8)) * (rng.random((1000, 8)) > 0.3)
    for w_type in reduce_mod.UNITS:
        whole = reduce_mod.clean(joints, weights, 3, reduce_mod.UNITS[w_type])
        monkeypatch.setattr(skins, "CLEAN_BLOCK", 97)  # blocks that do not divide the rows
        j, w = skins._cleaned(joints, weights, 3, w_type, np.dtype(np.uint16))
        assert np.array_equal(j, whole.joints.astype(np.uint16))
        assert np.array_equal(w, reduce_mod.stored_weights(whole, w_type))


# -- the writer: pieces that are views, joined only on request ------------------------------------


def test_glb_pieces_join_to_the_file_and_view_the_values():
    doc = read(sample("CesiumMan.glb"))
    out = Output(doc)
    pieces = glb_chunks(out)
    assert b"".join(pieces) == to_glb(out)
    buffer = np.frombuffer(doc.buffers[0], np.uint8)
    # the input's vertex data is written from the input's buffer, not from a copy of it
    assert any(isinstance(p, np.ndarray) and np.shares_memory(p, buffer) for p in pieces)


# -- all-or-nothing writes, file by file ----------------------------------------------------------


def test_staging_writes_each_file_at_once_and_renames_them_together(tmp_path):
    target = tmp_path / "out"
    with atomic.Staging() as stage:
        size, digest = stage.write(target / "a.glb", [b"ab", np.arange(3, dtype=np.uint8)])
        assert (size, digest) == (5, hashlib.sha256(b"ab\0\1\2").hexdigest())
        # on disk already, under a temporary name only
        assert [p.name.endswith(".tmp") for p in target.iterdir()] == [True]
        stage.write(target / "b.json", [b"{}"])
        stage.commit()
    assert sorted(p.name for p in target.iterdir()) == ["a.glb", "b.json"]
    assert (target / "a.glb").read_bytes() == b"ab\0\1\2"


def test_staging_left_without_commit_leaves_nothing(tmp_path):
    (tmp_path / "a.glb").write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic.Staging() as stage:
        stage.write(tmp_path / "a.glb", [b"new"])
        stage.write(tmp_path / "b.glb", [b"b"])
        raise RuntimeError("a later step failed")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.glb"]
    assert (tmp_path / "a.glb").read_bytes() == b"old"


def test_staging_refuses_an_input_before_writing_it(tmp_path):
    asset = tmp_path / "a.glb"
    asset.write_bytes(b"input")
    with pytest.raises(UsageError, match="overwrite an input"), atomic.Staging([asset]) as stage:
        stage.write(tmp_path / "b.glb", [b"b"])
        stage.write(asset, [b"x"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.glb"]
    assert asset.read_bytes() == b"input"


def test_a_build_failing_after_its_first_file_leaves_nothing(tmp_path, monkeypatch):
    asset = sample("Fox.glb")
    side = sidecar_with_triangles(asset, tmp_path)
    out = tmp_path / "out"

    def failing_chain(*args, **kwargs):
        assert any(out.iterdir())  # the LOD files are already on disk, as temporary files
        raise UsageError("the chain cannot be made")

    monkeypatch.setattr(pipeline, "chain_output", failing_chain)
    with pytest.raises(UsageError):
        pipeline.build(asset, pipeline.BuildOptions(out_dir=out, importance=side, chain=True))
    assert list(out.iterdir()) == []


def test_manifest_records_what_the_streamed_files_hold(tmp_path):
    asset = sample("CesiumMan.glb")
    side = sidecar_with_triangles(asset, tmp_path)
    for fmt in ("glb", "gltf"):
        out = tmp_path / fmt
        result = pipeline.build(asset, pipeline.BuildOptions(out_dir=out, importance=side,
                                                             chain=True, format=fmt))
        manifest = json.loads(result.manifest_path.read_text())
        for entry in manifest["build"]["outputs"]:
            data = (out / entry["file"]).read_bytes()
            assert entry["sha256"] == hashlib.sha256(data).hexdigest()
        for lod in manifest["lods"]:
            names = [lod["file"]] + ([lod["file"].rsplit(".", 1)[0] + ".bin"]
                                     if fmt == "gltf" else [])
            assert lod["bytes"] == sum((out / n).stat().st_size for n in names)
        assert manifest["chain_bytes"] == sum(
            (out / n).stat().st_size for n in [manifest["chain_file"]] +
            ([manifest["chain_file"].rsplit(".", 1)[0] + ".bin"] if fmt == "gltf" else []))


# -- the poses: stored once, handed to the simplifier, then freed ---------------------------------


def test_poses_are_stored_once_and_taken_by_the_last_reader():
    from skellod_cli.character import load_character

    asset = sample("CesiumMan.glb")
    ch = load_character(asset)
    poses = pipeline.deformation_for(ch)
    key = next(iter(poses.arrays))
    first = poses(*key)
    assert first is poses(*key) and not first.flags.writeable  # shared, never copied
    assert first.shape[1] == 3 * pipeline.POSE_SAMPLES
    assert poses.take(*key) is first and poses(*key) is None
