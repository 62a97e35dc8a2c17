"""batch over a small studio library of real characters: rig families, a folder profile, a
sidecar over the profile, a corrupt file; the report, reruns, shards and a Dask cluster."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import click
import pytest
from clitools import digest, skellod
from conftest import error_codes, sample, validate_files

from skellod_cli import batch, config
from skellod_cli.cli import cli
from skellod_cli.pipeline import BuildOptions
from skellod_cli.progress import Progress

# the Cesium family shares node indices (its joints are unnamed); "Spare*" stands for a joint
# only some rigs of a family have, which a profile may name without failing the others
PROFILE = """\
skellod: 1
default_importance: 1
importance:
  "#20": 50
  "#12": 40
  "#1?": 5
  "Spare*": 3
lods:
  - bones: 8
    triangles: 0.5
validate:
  max_bones: 10
"""
OWN_OVER_PROFILE = """\
skellod: 1
importance:
  "#12": 45
lods:
  - bones: 4
"""
FOX = """\
skellod: 1
default_importance: 1
importance:
  b_Hip_01: 30
lods:
  - bones: 12
"""


def make_library(root: Path) -> Path:
    """
    lib/
      cesium/skellod.yaml              the family's profile
      cesium/glb/CesiumMan.glb         profile only
      cesium/gltf/CesiumMan.gltf       own sidecar over the profile (+ .bin, .jpg)
      fox/Fox.glb + Fox.skellod.yaml   own sidecar, no profile
      misc/RiggedSimple.glb, misc/greenman.glb   no sidecar
      misc/broken.glb                  corrupt
    """
    lib = root / "lib"
    for folder in ("cesium/glb", "cesium/gltf", "fox", "misc"):
        (lib / folder).mkdir(parents=True)
    (lib / "cesium" / config.PROFILE).write_text(PROFILE)
    shutil.copy(sample("CesiumMan.glb"), lib / "cesium" / "glb")
    gltf = sample("CesiumMan.gltf")
    for name in ("CesiumMan.gltf", "CesiumMan0.bin", "CesiumMan.jpg"):
        shutil.copy(gltf.parent / name, lib / "cesium" / "gltf")
    (lib / "cesium" / "gltf" / "CesiumMan.skellod.yaml").write_text(OWN_OVER_PROFILE)
    shutil.copy(sample("Fox.glb"), lib / "fox")
    (lib / "fox" / "Fox.skellod.yaml").write_text(FOX)
    shutil.copy(sample("RiggedSimple.glb"), lib / "misc")
    shutil.copy(sample("greenman.glb"), lib / "misc")
    (lib / "misc" / "broken.glb").write_bytes(b"glTF\x02\x00\x00\x00" + b"\x00" * 12)
    return lib


GOOD = ["cesium/glb/CesiumMan.glb", "cesium/gltf/CesiumMan.gltf", "fox/Fox.glb",
        "misc/RiggedSimple.glb", "misc/greenman.glb"]


def tree(folder: Path) -> dict[str, str]:
    """Every file below `folder` by relative path, with its sha256."""
    return {p.relative_to(folder).as_posix(): digest(p) for p in sorted(folder.rglob("*"))
            if p.is_file()}


class Recorder(Progress):
    def __init__(self):
        self.tasks, self.units, self.details = [], 0, []

    def task(self, label, total=None):
        self.tasks.append((label, total))

    def advance(self, units=1, detail=None):
        self.units += units
        self.details.append(detail)


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """The library and one unsharded local build of it with two workers."""
    root = tmp_path_factory.mktemp("studio")
    lib = make_library(root)
    out = root / "out"
    progress = Recorder()
    result = batch.run([lib], batch.BatchOptions(build=BuildOptions(out_dir=out), jobs=2,
                                                 report=root / "report.json"), progress)
    return lib, out, result, progress, json.loads((root / "report.json").read_text())


def test_library_builds_every_good_character_and_names_the_corrupt_one(library):
    lib, out, result, _, report = library
    assert result.exit_code == 1
    status = {Path(f["file"]).relative_to(lib).as_posix(): f["status"] for f in report["files"]}
    assert status == {**{g: "ok" for g in GOOD}, "misc/broken.glb": "failed"}
    broken = next(f for f in report["files"] if f["status"] == "failed")
    assert broken["error"].startswith("skellod: error: broken.glb: ") and broken["exit_code"] == 2
    assert broken["outputs"] == [] and not list(out.rglob("broken*"))
    summary = report["summary"]
    assert (summary["files"], summary["ok"], summary["failed"], summary["skipped"]) == (6, 5, 1, 0)
    for f in report["files"]:
        if f["status"] == "ok":
            assert f["timings"]["build"] > 0 and f["lods"][0]["level"] == 0
            assert all(Path(p).is_file() for p in f["outputs"])
    assert summary["lods"] == sum(len(f["lods"]) for f in report["files"])
    # each character into the same relative folder below OUT, and every output valid
    glbs = sorted(out.rglob("*.glb"))
    assert {p.parent.relative_to(out).as_posix() for p in glbs} == {
        "cesium/glb", "cesium/gltf", "fox", "misc"}
    for r in validate_files(glbs):
        assert error_codes(r) == {}, (r["file"], error_codes(r))


def test_profile_applies_to_its_family_and_a_sidecar_wins_key_by_key(library):
    _, out, _, _, _ = library
    glb = json.loads((out / "cesium/glb/CesiumMan.skellod.json").read_text())
    gltf = json.loads((out / "cesium/gltf/CesiumMan.skellod.json").read_text())
    by_node = [{j["node"]: j["importance"] for j in m["joints"]} for m in (glb, gltf)]
    # profile only: its rules, its default and its LOD
    assert (by_node[0][20], by_node[0][12], by_node[0][13], by_node[0][2]) == (50, 40, 5, 1)
    assert [lod["bones"] for lod in glb["lods"]] == [19, 8]
    assert glb["lods"][1]["triangles"] < 0.6 * glb["lods"][0]["triangles"]
    # own sidecar over it: its own `#12` and `lods`, the profile's other rules and default
    assert (by_node[1][20], by_node[1][12], by_node[1][13], by_node[1][2]) == (50, 45, 5, 1)
    assert [lod["bones"] for lod in gltf["lods"]] == [19, 4]
    assert gltf["lods"][1]["triangles"] == gltf["lods"][0]["triangles"]
    # the files each was made from are recorded, relative to the input
    assert [s["file"] for s in glb["build"]["sources"]] == ["../skellod.yaml"]
    assert [s["file"] for s in gltf["build"]["sources"]] == [
        "CesiumMan0.bin", "CesiumMan.jpg", "CesiumMan.skellod.yaml", "../skellod.yaml"]
    fox = json.loads((out / "fox/Fox.skellod.json").read_text())
    assert [lod["bones"] for lod in fox["lods"]] == [24, 12]


def test_progress_counts_every_character_and_the_failures(library):
    _, _, _, progress, _ = library
    assert progress.tasks == [("building", 6)] and progress.units == 6
    assert any(d and d.startswith("1 failed") for d in progress.details)


def built(result: batch.BatchResult, lib: Path) -> list[str]:
    """The characters a run built or tried to build, by path below `lib`."""
    return sorted(Path(f.file).relative_to(lib).as_posix() for f in result.files
                  if f.status in ("ok", "failed"))


def test_rerun_skips_everything_up_to_date_and_rebuilds_what_changed(library, tmp_path):
    lib, out, _, _, _ = library
    work, dest = tmp_path / "lib", tmp_path / "out"
    shutil.copytree(lib, work)
    shutil.copytree(out, dest)
    before = {p: p.stat().st_mtime_ns for p in dest.rglob("*")}
    options = batch.BatchOptions(build=BuildOptions(out_dir=dest), jobs=2)
    # outputs copied as they are: everything but the corrupt file is up to date, and only
    # the corrupt file is tried again (a failure is never up to date)
    rerun = batch.run([work], options)
    assert built(rerun, work) == ["misc/broken.glb"] and rerun.count("skipped") == 5
    assert {p: p.stat().st_mtime_ns for p in dest.rglob("*")} == before
    skipped = next(f for f in rerun.files if f.file.endswith("Fox.glb"))
    assert [lod["bones"] for lod in skipped.lods] == [24, 12] and skipped.timings["check"] >= 0
    assert all(Path(p).is_file() for p in skipped.outputs)
    # a changed profile rebuilds its family only; a damaged output rebuilds its character
    (work / "misc" / "broken.glb").unlink()
    profile = work / "cesium" / config.PROFILE
    profile.write_text(profile.read_text().replace('"#12": 40', '"#12": 41'))
    (dest / "misc" / "greenman.lod0.glb").write_bytes(b"damaged")
    changed = batch.run([work], options)
    assert built(changed, work) == ["cesium/glb/CesiumMan.glb", "cesium/gltf/CesiumMan.gltf",
                                    "misc/greenman.glb"]
    assert changed.exit_code == 0 and changed.count("skipped") == 2
    # a sidecar that appears is read; an edited resource is noticed
    (work / "misc" / "RiggedSimple.skellod.yaml").write_text("skellod: 1\ndefault_importance: 2\n")
    with open(work / "cesium" / "gltf" / "CesiumMan.jpg", "ab") as f:
        f.write(b"\0")
    assert built(batch.run([work], options), work) == ["cesium/gltf/CesiumMan.gltf",
                                                        "misc/RiggedSimple.glb"]
    # other build options rebuild everything, and so does --force
    other = batch.BatchOptions(build=BuildOptions(out_dir=dest, lock_borders=True), jobs=2)
    assert len(built(batch.run([work], other), work)) == 5
    assert batch.run([work], other).count("skipped") == 5
    forced = dataclasses.replace(other, force=True)
    assert len(built(batch.run([work], forced), work)) == 5


def test_another_installed_simplifier_rebuilds_what_auto_simplified(tmp_path, monkeypatch):
    from skellod_cli.ops import simplify

    work, dest = tmp_path / "lib", tmp_path / "out"
    work.mkdir()
    shutil.copy(sample("RiggedSimple.glb"), work / "RiggedSimple.glb")
    (work / "RiggedSimple.skellod.yaml").write_text(
        "skellod: 1\ndefault_importance: 1\nlods:\n  - bones: 2\n    triangles: 0.5\n")
    options = batch.BatchOptions(build=BuildOptions(out_dir=dest), jobs=1)
    assert built(batch.run([work], options), work) == ["RiggedSimple.glb"]
    manifest = json.loads((dest / "RiggedSimple.skellod.json").read_text())
    assert manifest["mesh_report"]["backend"] == simplify.auto_backend()
    assert batch.run([work], options).count("skipped") == 1
    monkeypatch.setattr(simplify, "auto_backend", lambda: "another-core")
    assert built(batch.run([work], options), work) == ["RiggedSimple.glb"]
    # a simplifier named on the command line is recorded in the options: that is enough
    named = batch.BatchOptions(build=BuildOptions(out_dir=dest, simplifier="fast-simplification"),
                               jobs=1)
    assert built(batch.run([work], named), work) == ["RiggedSimple.glb"]
    assert batch.run([work], named).count("skipped") == 1


def test_shards_together_write_exactly_the_files_of_one_run(library, tmp_path):
    lib, out, _, _, _ = library
    shared = tmp_path / "out"
    counts = []
    for i in (1, 2, 3):
        result = batch.run([lib], batch.BatchOptions(build=BuildOptions(out_dir=shared), jobs=1,
                                                     shard=(i, 3)))
        counts.append(len(result.files))
    assert sum(counts) == 6 and all(counts)
    assert tree(shared) == tree(out)


def test_shards_are_stable_when_characters_are_added(tmp_path):
    lib = make_library(tmp_path)
    before = {t.rel: batch.in_shard(t.rel, (1, 3)) for t in batch.find_tasks([lib], tmp_path)}
    shutil.copy(sample("Fox.glb"), lib / "fox" / "Fox2.glb")
    after = {t.rel: batch.in_shard(t.rel, (1, 3)) for t in batch.find_tasks([lib], tmp_path)}
    assert {k: after[k] for k in before} == before and len(after) == len(before) + 1
    for n in (1, 2, 3, 5):  # every character in exactly one shard
        for rel in after:
            assert sum(batch.in_shard(rel, (i, n)) for i in range(1, n + 1)) == 1


def test_fail_fast_stops_at_the_first_failure(tmp_path):
    lib = make_library(tmp_path)
    out = tmp_path / "out"
    result = batch.run([lib / "misc"], batch.BatchOptions(build=BuildOptions(out_dir=out),
                                                          jobs=1, fail_fast=True))
    # in path order: RiggedSimple, broken, greenman
    assert [f.status for f in result.files] == ["ok", "failed", "cancelled"]
    assert result.exit_code == 1 and not list(out.glob("greenman*"))


def test_scheduler_run_writes_the_files_of_a_local_run(library, tmp_path):
    distributed = pytest.importorskip("distributed")
    lib, out, _, _, _ = library
    dest = tmp_path / "out"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  protocol="tcp", host="127.0.0.1", scheduler_port=0,
                                  dashboard_address=None,
                                  local_directory=str(tmp_path / "dask")) as cluster:
        progress = Recorder()
        result = batch.run([lib], batch.BatchOptions(build=BuildOptions(out_dir=dest),
                                                     scheduler=cluster.scheduler_address),
                           progress)
    assert result.exit_code == 1 and result.count("ok") == 5 and progress.units == 6
    assert next(f for f in result.files if f.status == "failed").error.startswith(
        "skellod: error: broken.glb: ")
    assert tree(dest) == tree(out)


def test_unreachable_scheduler_is_a_usage_error(tmp_path):
    pytest.importorskip("distributed")
    shutil.copy(sample("RiggedSimple.glb"), tmp_path)
    with pytest.raises(batch.UsageError, match="cannot reach the Dask scheduler"):
        batch.run([tmp_path / "RiggedSimple.glb"], batch.BatchOptions(
            build=BuildOptions(out_dir=tmp_path / "out"), scheduler="tcp://127.0.0.1:9"))


def test_cli_batch_summary_report_and_exit_codes(capsys, tmp_path):
    lib = make_library(tmp_path)
    shutil.rmtree(lib / "cesium")  # the slow family has its own tests
    out, report = tmp_path / "out", tmp_path / "report.json"
    run = skellod(capsys, "batch", lib, "-o", out, "-j", "1", "--report", report)
    assert run.code == 1
    assert "skellod: error: broken.glb:" in run.err and "Traceback" not in run.err
    assert "3 of 4 character(s) built" in run.out and "1 failed" in run.out
    assert json.loads(report.read_text())["summary"]["ok"] == 3
    (lib / "misc" / "broken.glb").unlink()
    again = skellod(capsys, "batch", lib, "-o", out, "--json")
    data = json.loads(again.out)
    assert again.code == 0 and data["summary"]["skipped"] == 3 and data["summary"]["ok"] == 0
    text = skellod(capsys, "batch", lib, "-o", out)
    assert "3 up to date" in text.out
    assert skellod(capsys, "batch", lib, "-o", out, "--quiet").out == ""
    forced = skellod(capsys, "batch", lib, "-o", out, "--force", "--json")
    assert json.loads(forced.out)["summary"]["ok"] == 3
    assert skellod(capsys, "batch", lib, "-o", out, "--shard", "3/2").code == 2
    assert skellod(capsys, "batch", lib, "-o", out, "--shard", "x").code == 2


def test_batch_takes_every_build_option_and_every_option_has_help():
    commands = cli.commands
    # every field of BuildOptions is an option of both commands (the output folder as -o)
    fields = {f.name for f in dataclasses.fields(BuildOptions)} - {"profile_root"}
    for name in ("build", "batch"):
        assert fields <= {p.name for p in commands[name].params}, name
    for name, command in commands.items():
        for p in command.params:
            if isinstance(p, click.Option):
                assert p.help, (name, p.name)
    jobs = next(p for p in commands["batch"].params if p.name == "jobs")
    assert "0" in jobs.help and "per CPU" in jobs.help


def test_batch_passes_build_options_to_every_character(capsys, tmp_path):
    src = tmp_path / "in"
    src.mkdir()
    shutil.copy(sample("RiggedSimple.glb"), src)
    out = tmp_path / "out"
    run = skellod(capsys, "batch", src, "-o", out, "--format", "gltf", "--lock-borders")
    assert run.code == 0
    manifest = json.loads((out / "RiggedSimple.skellod.json").read_text())
    assert manifest["build"]["options"] == {"format": "gltf", "lock_borders": True}
    assert (out / "RiggedSimple.lod0.gltf").exists() and (out / "RiggedSimple.lod0.bin").exists()


def test_inspect_and_validate_find_the_folder_profile(capsys, tmp_path):
    lib = make_library(tmp_path)
    asset = lib / "cesium" / "glb" / "CesiumMan.glb"
    rep = json.loads(skellod(capsys, "inspect", asset, "--json").out)
    assert Path(rep["sidecar"]).name == config.PROFILE
    assert {j["node"]: j["importance"] for j in rep["joints"]}[20] == 50
    own = lib / "cesium" / "gltf" / "CesiumMan.gltf"
    text = skellod(capsys, "inspect", own).out
    assert "sidecar: " in text and f"over folder profile {lib / 'cesium' / config.PROFILE}" in text
    # the profile's target (10 bones) holds for the family
    found = json.loads(skellod(capsys, "validate", asset, "--json").out)
    assert "bones-over-target" in {f["code"] for f in found["findings"]}
    # -i replaces both
    given = tmp_path / "own.yaml"
    given.write_text("skellod: 1\ndefault_importance: 1\n")
    found = json.loads(skellod(capsys, "validate", asset, "-i", given, "--json").out)
    assert "bones-over-target" not in {f["code"] for f in found["findings"]}


def test_a_broken_profile_fails_its_family_with_its_path(tmp_path, capsys):
    lib = make_library(tmp_path)
    profile = lib / "cesium" / config.PROFILE
    profile.write_text("skellod: 1\nimportanse: {}\n")
    result = batch.run([lib / "cesium"], batch.BatchOptions(
        build=BuildOptions(out_dir=tmp_path / "out"), jobs=1))
    assert [f.status for f in result.files] == ["failed", "failed"]
    assert all("skellod.yaml: line 2: unknown key 'importanse'" in f.error for f in result.files)
    # validate reports it as a finding on the profile, with its line
    run = skellod(capsys, "validate", lib / "cesium" / "glb" / "CesiumMan.glb", "--json")
    found = [f for f in json.loads(run.out)["findings"] if f["code"] == "sidecar-invalid"]
    assert run.code == 1 and found and "importanse" in found[0]["message"]
    assert found[0]["message"].startswith("skellod.yaml line 2")


def test_profile_search_stops_at_the_given_root(tmp_path):
    (tmp_path / config.PROFILE).write_text("skellod: 1\n")
    asset = tmp_path / "a" / "b" / "x.glb"
    asset.parent.mkdir(parents=True)
    assert config.find_profile(asset) == tmp_path / config.PROFILE
    assert config.find_profile(asset, root=tmp_path / "a") is None
    (tmp_path / "a" / config.PROFILE).write_text("skellod: 1\n")
    assert config.find_profile(asset, root=tmp_path / "a") == tmp_path / "a" / config.PROFILE


def test_combine_takes_the_sidecar_key_by_key(tmp_path):
    profile = config.parse(PROFILE, tmp_path / config.PROFILE)
    own = config.parse("skellod: 1\nimportance:\n  '#12': 45\nvalidate:\n  max_depth: 3\n",
                       tmp_path / "x.skellod.yaml")
    both = config.combine(own, profile)
    assert [(r.key, r.value, r.inherited) for r in both.rules] == [
        ("#12", 45.0, False), ("#20", 50.0, True), ("#1?", 5.0, True), ("Spare*", 3.0, True)]
    assert both.default_importance == 1 and len(both.lods) == 1
    assert (both.validate.max_bones, both.validate.max_depth) == (10, 3)
    assert both.sources == (tmp_path / "x.skellod.yaml", tmp_path / config.PROFILE)
    no_lods = config.combine(config.parse("skellod: 1\nlods: []\n"), profile)
    assert no_lods.lods == ()


def test_characters_that_would_write_the_same_files_fail_without_building(tmp_path):
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        shutil.copy(sample("RiggedSimple.glb"), tmp_path / folder)
    out = tmp_path / "out"
    result = batch.run([tmp_path / "a", tmp_path / "b"],
                       batch.BatchOptions(build=BuildOptions(out_dir=out), jobs=1))
    # both go to OUT/RiggedSimple.*: the first is built, the second refused
    assert [f.status for f in result.files] == ["ok", "failed"]
    assert "would replace those of" in result.files[1].error and result.exit_code == 1


def test_progress_bar_names_the_character_being_built_and_the_failures(tmp_path):
    import io

    from skellod_cli.progress import StderrProgress

    lib = make_library(tmp_path)
    stream = io.StringIO()
    batch.run([lib / "misc"], batch.BatchOptions(build=BuildOptions(out_dir=tmp_path / "out"),
                                                 jobs=1), StderrProgress(stream))
    shown = stream.getvalue()
    # in path order RiggedSimple, broken, greenman: greenman starts after the failure
    assert "building" in shown and "0/3  0:00  RiggedSimple.glb" in shown
    assert "2/3  ETA" in shown and "1 failed  greenman.glb" in shown
    assert shown.endswith("\r\x1b[K")  # the bar is gone before the summary is printed


def test_fail_fast_with_workers_keeps_what_finished_and_cancels_the_rest(tmp_path):
    lib = make_library(tmp_path)
    out = tmp_path / "out"
    result = batch.run([lib], batch.BatchOptions(build=BuildOptions(out_dir=out), jobs=2,
                                                 fail_fast=True))
    status = {f.file: f.status for f in result.files}
    assert result.exit_code == 1 and status[str(lib / "misc" / "broken.glb")] == "failed"
    assert set(status.values()) <= {"ok", "failed", "cancelled"}
    for f in result.files:
        stem = Path(f.file).stem
        written = list(Path(f.out_dir).glob(f"{stem}.*")) if Path(f.out_dir).exists() else []
        assert bool(written) == (f.status == "ok"), (f.file, f.status)


def test_a_build_process_that_dies_fails_its_character_only(tmp_path, monkeypatch):
    import multiprocessing
    import os

    from skellod_cli import pipeline

    if multiprocessing.get_start_method() != "fork":
        pytest.skip("the patched build reaches the build processes only when they are forked")
    real = pipeline.build

    def crashing(path, options):
        if Path(path).name == "greenman.glb":
            os._exit(9)  # as a fault in native code or the out-of-memory killer would
        return real(path, options)

    monkeypatch.setattr(pipeline, "build", crashing)  # forked build processes inherit it
    lib = make_library(tmp_path)
    result = batch.run([lib / "misc"], batch.BatchOptions(
        build=BuildOptions(out_dir=tmp_path / "out"), jobs=2))
    assert [f.status for f in result.files] == ["ok", "failed", "failed"]
    assert "its build process ended" in result.files[2].error


def test_a_file_given_by_name_finds_its_profile_as_build_does(tmp_path):
    lib = make_library(tmp_path)
    asset = lib / "cesium" / "glb" / "CesiumMan.glb"
    (task,) = batch.find_tasks([asset], tmp_path / "out")
    assert task.root is None and task.rel == "CesiumMan.glb" and task.out_dir == tmp_path / "out"
    from_folder = batch.find_tasks([lib / "cesium" / "glb"], tmp_path / "out")[0]
    assert from_folder.root == lib / "cesium" / "glb"
    # the folder given bounds the search: the family's profile is above it
    assert config.find_profile(asset, from_folder.root) is None
    assert config.find_profile(asset, task.root) == lib / "cesium" / config.PROFILE
