"""The command line: outputs, exit codes and one-line errors for build, inspect and init."""

from __future__ import annotations

import json
import os
import shutil

import pytest
from clitools import assert_clean_failure, digest, skellod
from conftest import SAMPLES, sample

FOX = sample("Fox.glb")
HUMANOID = SAMPLES / "humanoid" / "humanoid.glb"


def test_help_lists_commands_with_examples(capsys):
    run = skellod(capsys, "--help")
    assert run.code == 0
    for command in ("build", "inspect", "init"):
        assert command in run.out
        sub = skellod(capsys, command, "--help")
        assert sub.code == 0 and "Example:" in sub.out


def test_build_writes_lods_and_manifest(capsys, tmp_path):
    before = digest(HUMANOID)
    run = skellod(capsys, "build", HUMANOID, "-o", tmp_path)
    assert run.code == 0, run.err
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "humanoid.lod0.glb", "humanoid.lod1.glb", "humanoid.lod2.glb", "humanoid.skellod.json"]
    assert "LOD1:" in run.out and "30 bones" in run.out
    assert digest(HUMANOID) == before


def test_build_json_goes_to_stdout(capsys, tmp_path):
    run = skellod(capsys, "build", FOX, "-o", tmp_path, "--json")
    assert run.code == 0
    payload = json.loads(run.out)
    assert payload["lods"][0]["bones"] == 24
    assert "no sidecar" in run.err  # the note is a message, on stderr


def test_committed_example_is_what_make_run_reproduces(capsys, tmp_path):
    run = skellod(capsys, "build", HUMANOID, "-o", tmp_path)
    assert run.code == 0
    example = SAMPLES / "humanoid" / "out"
    for path in tmp_path.iterdir():
        assert path.read_bytes() == (example / path.name).read_bytes(), path.name


def test_inspect_text_and_json(capsys):
    run = skellod(capsys, "inspect", HUMANOID)
    assert run.code == 0
    assert "Hips" in run.out and "influences per vertex" in run.out and "Walk" in run.out
    data = json.loads(skellod(capsys, "inspect", HUMANOID, "--json").out)
    assert len(data["joints"]) == 62
    assert data["joints"][0]["name"] == "Hips" and data["joints"][0]["position"] == 0
    assert {a["name"] for a in data["animations"]} == {"Walk", "Wave"}


def test_init_writes_a_sidecar_that_builds(capsys, tmp_path):
    asset = tmp_path / "Fox.glb"
    shutil.copy(FOX, asset)
    run = skellod(capsys, "init", asset)
    assert run.code == 0, run.err
    sidecar = tmp_path / "Fox.skellod.yaml"
    assert sidecar.exists()
    text = sidecar.read_text()
    assert text.count('"b_') == 23 and '"_rootJoint"' in text
    again = skellod(capsys, "init", asset)
    assert_clean_failure(again, 2, "exists")
    assert "--force" in again.err
    assert skellod(capsys, "init", asset, "--force").code == 0
    built = skellod(capsys, "build", asset, "-o", tmp_path / "out")
    assert built.code == 0 and "no sidecar" not in built.err


# --- bad input: one line, the right exit code, no output, input untouched --------------------


@pytest.mark.parametrize("content, words", [
    (b"", "empty"),
    (b"PK\x03\x04 zip file", "bad magic"),
    (b"glTF\x02\x00\x00\x00\xff\xff\x00\x00", "truncated"),
    (b"{not json", "invalid JSON"),
    (b'{"asset": {"version": "1.0"}}', "version 1.0"),
    (b'{"asset": {"version": "2.0"}}', "has no skins"),
    (b'{"asset": {"version": "2.0"}, "extensionsUsed": ["KHR_draco_mesh_compression"]}',
     "Draco"),
    (b'{"asset": {"version": "2.0"}, "buffers": [{"uri": "../../etc/passwd", "byteLength": 4}]}',
     "outside the asset folder"),
    (b'{"asset": {"version": "2.0"}, "buffers": [{"uri": "http://example.com/x.bin", "byteLength": 4}]}',
     "http:"),
    (b'{"asset": {"version": "2.0"}, "buffers": [{"uri": "/etc/passwd", "byteLength": 4}]}',
     "absolute"),
])
def test_bad_files_fail_cleanly(capsys, tmp_path, content, words):
    suffix = ".gltf" if content.startswith(b"{") else ".glb"
    path = tmp_path / f"bad{suffix}"
    path.write_bytes(content)
    # a valid file without skins, or with compressed geometry, is still something to inspect
    readable = words in ("has no skins", "Draco")
    for command in ("build", "inspect", "init"):
        out = tmp_path / "out"
        args = [command, path] + (["-o", out] if command == "build" else [])
        run = skellod(capsys, *args)
        if readable and command == "inspect":
            assert run.code == 0, run.err
            continue
        assert_clean_failure(run, 2)
        if command == "build" or not readable:
            assert words.split()[0] in run.err or words in run.err, run.err
        assert not out.exists()
        assert path.read_bytes() == content
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


def test_missing_input(capsys, tmp_path):
    assert_clean_failure(skellod(capsys, "build", tmp_path / "nope.glb"), 2, "not found")
    assert_clean_failure(skellod(capsys, "inspect", tmp_path), 2)


@pytest.mark.parametrize("yaml_text, words", [
    ("skellod: 1\nimportance:\n  b_Hipp_01: 3\n", ["line 3", "b_Hip_01"]),
    ("skellod: 1\nimportance:\n  No: 3\n", ["line 3", "boolean", 'quote']),
    ("skellod: 1\nimportance:\n  b_Hip_01: -2\n", ["line 3", "greater than 0"]),
    ("skellod: 1\nimportance:\n  b_Hip_01: abc\n", ["line 3", "number"]),
    ("skellod: 1\nlods:\n  - bones: 900\n", ["line 3", "out of range"]),
    ("skellod: 1\nimportance:\n  b_Hip_01: 3\n", ["no default_importance"]),
    ("skellod: 1\nfoo: 2\n", ["line 2", "unknown key"]),
    ("importance: {}\n", ["skellod: 1"]),
    ("skellod: 1\nimportance: !!python/object/apply:os.system ['echo hi']\n", ["line 2", "tag"]),
    ("skellod: 1\nimportance: [\n", ["invalid YAML"]),
])
def test_bad_sidecars_fail_with_their_line(capsys, tmp_path, yaml_text, words):
    sidecar = tmp_path / "fox.skellod.yaml"
    sidecar.write_text(yaml_text)
    run = skellod(capsys, "build", FOX, "-i", sidecar, "-o", tmp_path / "out")
    assert_clean_failure(run, 2, *words)
    assert "fox.skellod.yaml" in run.err
    assert not (tmp_path / "out").exists()


def test_every_sidecar_problem_is_reported(capsys, tmp_path):
    sidecar = tmp_path / "s.yaml"
    sidecar.write_text("skellod: 1\ndefault_importance: 1\nimportance:\n  b_Hipp_01: 3\n"
                       "  b_Heed_05: 2\nlods:\n  - bones: 0\n")
    run = skellod(capsys, "build", FOX, "-i", sidecar, "-o", tmp_path / "out")
    assert_clean_failure(run, 2, "line 4", "line 5", "line 7")


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_unwritable_output_exits_3(capsys, tmp_path):  # pragma: no cover - CI runs as root
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    assert_clean_failure(skellod(capsys, "build", FOX, "-o", locked), 3)


def test_output_folder_that_is_a_file_exits_3(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    run = skellod(capsys, "build", FOX, "-o", blocker / "sub")
    assert_clean_failure(run, 3, "cannot write")
    assert blocker.read_text() == "x"


def test_output_never_overwrites_the_input(capsys, tmp_path):
    asset = tmp_path / "x.lod0.glb"
    shutil.copy(FOX, asset)
    before = digest(asset)
    run = skellod(capsys, "build", asset, "-o", tmp_path)
    # the input's stem is "x.lod0", so outputs are x.lod0.lod0.glb...: never the input itself
    assert run.code == 0
    assert digest(asset) == before


def test_usage_errors_exit_2(capsys):
    run = skellod(capsys, "build")
    assert run.code == 2 and "Traceback" not in run.err
    run = skellod(capsys, "build", FOX, "--format", "fbx")
    assert run.code == 2


def test_debug_shows_a_traceback(capsys, tmp_path):
    bad = tmp_path / "bad.gltf"
    bad.write_text("{")
    run = skellod(capsys, "--debug", "inspect", bad)
    assert run.code == 2 and "Traceback" in run.err


def test_vrm_input_keeps_its_extension(capsys, tmp_path):
    """A .vrm is a GLB with a VRM extension: read as such, written as .vrm, extension kept."""
    import struct

    raw = FOX.read_bytes()
    n = struct.unpack_from("<I", raw, 12)[0]
    gltf = json.loads(raw[20:20 + n])
    rest = raw[20 + n:]
    gltf["extensionsUsed"] = ["VRMC_vrm"]
    gltf["extensions"] = {"VRMC_vrm": {"specVersion": "1.0", "humanoid": {"humanBones": {
        "hips": {"node": 4}, "head": {"node": 8}}}}}
    text = json.dumps(gltf).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<II", len(text), 0x4E4F534A) + text + rest
    vrm = tmp_path / "fox.vrm"
    vrm.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body)
    run = skellod(capsys, "build", vrm, "-o", tmp_path / "out")
    assert run.code == 0, run.err
    out = tmp_path / "out" / "fox.lod0.vrm"
    data = out.read_bytes()
    m = struct.unpack_from("<I", data, 12)[0]
    written = json.loads(data[20:20 + m])
    assert written["extensions"] == gltf["extensions"]
    assert written["extensionsUsed"] == ["VRMC_vrm"]
