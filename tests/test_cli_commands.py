"""verify, validate and batch from the command line: outputs and exit codes."""

from __future__ import annotations

import json
import shutil
import xml.etree.ElementTree as ET

from clitools import assert_clean_failure, skellod
from conftest import SAMPLES, sample

HUMANOID = SAMPLES / "humanoid" / "humanoid.glb"
MANIFEST = SAMPLES / "humanoid" / "out" / "humanoid.skellod.json"


def test_verify_passes_on_the_committed_example(capsys):
    run = skellod(capsys, "verify", HUMANOID, MANIFEST, "--json")
    assert run.code == 0, run.err
    assert run.err == ""  # no progress when the output is machine-readable (or piped)
    report = json.loads(run.out)
    assert [lod["level"] for lod in report["lods"]] == [0, 1, 2]
    assert report["lods"][0]["error_rel"] <= 1e-5
    assert report["lods"][1]["error"] <= report["lods"][2]["error"]
    for lod in report["lods"]:
        assert {"error", "error_rel", "error_bones_rel", "error_mesh_rel", "max_error"} <= set(lod)
    assert {c["clip"] for c in report["lods"][1]["clips"]} == {"Walk", "Wave"}


def test_verify_fails_over_a_bound_with_exit_1(capsys):
    run = skellod(capsys, "verify", HUMANOID, MANIFEST, "--max-error", "1e-9", "--clip", "Walk")
    assert run.code == 1
    assert "Walk" in run.out and "Wave" not in run.out


def test_verify_curve_csv(capsys, tmp_path):
    curve = tmp_path / "curve.csv"
    run = skellod(capsys, "verify", HUMANOID, MANIFEST, "--curve", curve, "--times", "0.25,0.5")
    assert run.code == 0, run.err
    rows = curve.read_text().splitlines()
    assert rows[0].startswith("bones") and len(rows) == 1 + 62


def test_verify_bad_input(capsys, tmp_path):
    assert_clean_failure(skellod(capsys, "verify", HUMANOID, tmp_path / "none.json"), 2)
    assert_clean_failure(skellod(capsys, "verify", sample("Fox.glb"), MANIFEST), 2, "sha256")
    assert skellod(capsys, "verify", HUMANOID, MANIFEST, "--times", "a,b").code == 2


def test_build_verify_records_errors(capsys, tmp_path):
    run = skellod(capsys, "build", HUMANOID, "-o", tmp_path, "--verify", "--json")
    assert run.code == 0, run.err
    manifest = json.loads((tmp_path / "humanoid.skellod.json").read_text())
    assert manifest["verify"]["passed"]
    for lod in manifest["lods"]:
        assert {"error", "error_rel", "error_bones_rel", "error_mesh_rel"} <= set(lod)
    assert manifest["lods"][0]["error_rel"] <= 1e-5
    assert "_SKELLOD_SOURCE" not in (tmp_path / "humanoid.lod2.glb").read_bytes().decode("latin-1")


def test_validate_formats_and_exit_codes(capsys, tmp_path):
    clean = skellod(capsys, "validate", HUMANOID)
    assert clean.code == 0, clean.out
    data = json.loads(skellod(capsys, "validate", sample("skin-multiple-sets.gltf"), "--json").out)
    assert data["summary"]["errors"] >= 1
    assert all({"file", "code", "severity", "message"} <= set(f) for f in data["findings"])
    junit = skellod(capsys, "validate", sample("skin-multiple-sets.gltf"), "--format", "junit")
    assert junit.code == 1
    failures = ET.fromstring(junit.out).findall(".//failure")
    assert {f.get("type") for f in failures} == {"ibm-not-affine", "no-common-root"}
    assert all("[Khronos " in f.text for f in failures)
    strict = skellod(capsys, "validate", sample("CesiumMan.glb"), "--strict")
    assert strict.code == 1 and "weights-not-normalized" in strict.out
    truncated = tmp_path / "cut.glb"
    truncated.write_bytes(sample("Fox.glb").read_bytes()[:1000])
    assert skellod(capsys, "validate", truncated).code == 2


def test_batch_builds_every_character_and_reports_failures(capsys, tmp_path):
    src = tmp_path / "in"
    (src / "a").mkdir(parents=True)
    shutil.copy(sample("Fox.glb"), src / "a" / "Fox.glb")
    shutil.copy(sample("RiggedSimple.glb"), src / "RiggedSimple.glb")
    (src / "broken.glb").write_bytes(b"glTF\x02\x00\x00\x00")
    out = tmp_path / "out"
    run = skellod(capsys, "batch", src, "-o", out, "-j", "2", "--json")
    assert run.code == 1
    report = json.loads(run.out)
    summary = {k: report["summary"][k] for k in ("files", "ok", "failed", "skipped")}
    assert summary == {"files": 3, "ok": 2, "failed": 1, "skipped": 0}
    assert (out / "a" / "Fox.lod0.glb").exists() and (out / "RiggedSimple.skellod.json").exists()
    assert not list(out.glob("broken*"))
    failed = next(f for f in report["files"] if f["status"] == "failed")
    assert failed["error"].startswith("skellod: error: broken.glb:")
    ok = skellod(capsys, "batch", src / "a", "-o", out / "again")
    assert ok.code == 0 and "1 of 1" in ok.out


def test_progress_shows_only_on_a_terminal_without_json(monkeypatch):
    import sys

    from skellod_cli import cli, progress

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    assert isinstance(cli._progress(False, False), progress.StderrProgress)
    assert cli._progress(False, True) is progress.SILENT
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    assert cli._progress(False, False) is progress.SILENT
