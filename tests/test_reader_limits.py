"""Limits of the reader and the sidecar loader, checked directly: budgets, sizes checked before
decoding, hostile YAML answered within seconds, and what inspect and init make of files that
are valid but not ordinary characters."""

from __future__ import annotations

import base64
import json
import time

import hostile_corpus as hc
import pytest
from hostile_harness import run_cli

from skellod_cli import config as config_mod
from skellod_cli.errors import ConfigError, InputError, UnreadableConfig
from skellod_cli.gltf_io import Document, read, reader, resources, structure


def _write(tmp_path, gltf, binary, name="a.glb"):
    path = tmp_path / name
    path.write_bytes(hc.glb(gltf, binary))
    return path


def test_decoding_has_a_budget_proportional_to_the_data(tmp_path, monkeypatch):
    # 500 accessors all reading the same buffer view: each small, together far beyond the data
    gltf, binary = hc.rig()
    gltf["accessors"] += [dict(gltf["accessors"][0]) for _ in range(500)]
    doc = read(_write(tmp_path, gltf, binary))
    monkeypatch.setattr(reader, "DECODE_BUDGET_BASE", 4096)
    with pytest.raises(InputError, match="MiB"):
        for a in range(len(gltf["accessors"])):
            doc.floats(a)


def test_data_uri_size_is_checked_before_decoding(monkeypatch):
    decoded = []
    monkeypatch.setattr(resources, "MAX_DATA_URI_BYTES", 1000)
    monkeypatch.setattr(resources.base64, "b64decode",
                        lambda *a, **k: decoded.append(1) or b"")
    uri = "data:application/octet-stream;base64," + base64.b64encode(bytes(3000)).decode()
    with pytest.raises(InputError, match="larger than"):
        resources.decode_data_uri(uri, "buffer 0", "a.gltf")
    assert decoded == []


def test_a_document_built_by_hand_still_checks_decoded_values(tmp_path):
    """Code that builds a Document itself (tests, validate) gets the same value checks."""
    gltf, binary = hc.rig()
    data = bytearray(binary)
    view = gltf["bufferViews"][gltf["accessors"][4]["bufferView"]]
    data[view["byteOffset"]:view["byteOffset"] + 2] = (60000).to_bytes(2, "little")
    structure.check_top(gltf, "x.glb")
    structure.check(gltf, [bytes(data)], "x.glb")
    doc = Document(path=tmp_path / "x.glb", json=gltf, buffers=[bytes(data)], root=tmp_path,
                   is_glb=True)
    with pytest.raises(InputError, match="past the 8 vertices"):
        doc.accessor(4)


@pytest.mark.parametrize("name", ["billion-laughs", "alias-lods", "nested-flow-5000",
                                  "nested-block-100", "python-object", "too-large"])
def test_hostile_yaml_is_refused_within_seconds(name, tmp_path):
    text = dict((n, t) for n, t, _ in hc.YAML_CASES)[name]
    path = tmp_path / "a.skellod.yaml"
    path.write_text(text)
    start = time.perf_counter()
    with pytest.raises(ConfigError):
        config_mod.load(path)
    assert time.perf_counter() - start < 3.0


@pytest.mark.parametrize("text", [
    "skellod: 1\nunknown: !!python/object/apply:os.system ['touch pwned']\n",
    "skellod: 1\nimportance: {Hips: !!python/name:os.system }\n",
    "skellod: 1\nlods: !!set {a, b}\n",
    "skellod: 1\n" + "[" * 30 + "]" * 30 + "\n",
    "skellod: 1\nimportance: [\n",
])
def test_hostile_yaml_refuses_the_whole_file(text):
    """A code-naming tag anywhere (even under a key never read), deep nesting or broken YAML:
    the sidecar is unreadable, not a list of findings."""
    with pytest.raises(UnreadableConfig):
        config_mod.parse(text, strict=False)


def test_yaml_keys_that_are_not_strings_are_reported_with_the_fix():
    with pytest.raises(ConfigError) as info:
        config_mod.parse("skellod: 1\nimportance:\n  No: 1\n  2024-01-01: 2\n  ~: 3\n  on: 4\n")
    text = "\n".join(info.value.lines())
    for line, kind in ((3, "boolean"), (4, "date"), (5, "null"), (6, "boolean")):
        assert f"line {line}: key" in text and kind in text
    assert text.count("quote it") == 4


def test_inspect_reads_files_without_skins(tmp_path, capsys):
    gltf, binary = hc.unskinned()
    path = _write(tmp_path, gltf, binary)
    code, out, err = run_cli(capsys, "inspect", path)
    assert code == 0, err
    assert "no skins" in out and "1 mesh(es)" in out and "3 vertices, 1 triangle" in out
    code, out, _ = run_cli(capsys, "inspect", path, "--json")
    report = json.loads(out)
    assert report["skins"] == [] and report["joints"] == [] and report["meshes"][0]["nodes"] == [0]


def test_inspect_reads_meshopt_files_without_decoding_them(tmp_path, capsys):
    case = next(c for c in hc.cases() if c.name == "valid-meshopt")
    path = tmp_path / case.input
    path.write_bytes(case.files[case.input])
    code, out, err = run_cli(capsys, "inspect", path, "--json")
    assert code == 0, err
    report = json.loads(out)
    assert report["compression"] == ["EXT_meshopt_compression"]
    assert [j["name"] for j in report["joints"]] == ["Hips", "Spine", "Head"]
    assert report["animations"][0]["duration"] is None  # its key times are compressed
    assert any("compressed" in w for w in report["warnings"])
    code, _, err = run_cli(capsys, "build", path, "-o", tmp_path / "out")
    assert code == 2 and "meshopt compression" in err and not (tmp_path / "out").exists()


def test_init_writes_names_yaml_reads_back(tmp_path, capsys):
    """Joint names with emoji, line separators, quotes and YAML syntax survive init -> build."""
    names = ("腰 Hips: #1", 'Spine "😀"', "Head\u2028Top")
    path = _write(tmp_path, *hc.rig(names=names))
    code, _, err = run_cli(capsys, "init", path)
    assert code == 0, err
    loaded = config_mod.load(tmp_path / "a.skellod.yaml")
    assert {r.key for r in loaded.rules} == set(names)
    code, _, err = run_cli(capsys, "build", path, "-o", tmp_path / "out")
    assert code == 0, err


def test_resource_root_widens_what_uris_may_reach(tmp_path, capsys):
    gltf, binary = hc.rig()
    (tmp_path / "common").mkdir()
    (tmp_path / "common" / "a.bin").write_bytes(binary)
    (tmp_path / "asset").mkdir()
    path = tmp_path / "asset" / "a.gltf"
    path.write_bytes(hc.external(gltf, "../common/a.bin"))
    code, _, err = run_cli(capsys, "inspect", path)
    assert code == 2 and "outside the asset folder" in err and "--resource-root" in err
    code, _, err = run_cli(capsys, "inspect", path, "--resource-root", tmp_path)
    assert code == 0, err
