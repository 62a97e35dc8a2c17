"""Command-line options: help on every option, -q/-v, progress on a terminal, .vrm outputs,
the triangle counts `inspect` prints."""

from __future__ import annotations

import json
import shutil
import sys

import click
import pytest
from clitools import assert_clean_failure, skellod
from conftest import SAMPLES, sample, validate_files

from skellod_cli import cli, progress

FOX = sample("Fox.glb")
HUMANOID = SAMPLES / "humanoid" / "humanoid.glb"


def _commands(group: click.Group, ctx: click.Context):
    yield group.name, group
    for name in group.list_commands(ctx):
        command = group.get_command(ctx, name)
        if isinstance(command, click.Group):
            yield from _commands(command, ctx)
        else:
            yield name, command


def test_every_option_has_help():
    ctx = click.Context(cli.cli)
    missing = [f"{name} {'/'.join(param.opts)}"
               for name, command in _commands(cli.cli, ctx)
               for param in command.get_params(ctx)
               if isinstance(param, click.Option) and not (param.help or "").strip()]
    assert not missing
    undocumented = [name for name, command in _commands(cli.cli, ctx) if not command.help]
    assert not undocumented


def test_help_lists_build_verbosity(capsys):
    run = skellod(capsys, "build", "--help")
    assert run.code == 0
    assert "-q, --quiet" in run.out and "-v, --verbose" in run.out


def test_inspect_prints_triangle_counts(capsys):
    text = skellod(capsys, "inspect", FOX).out
    report = json.loads(skellod(capsys, "inspect", FOX, "--json").out)
    prims = [p for m in report["meshes"] for p in m["primitives"]]
    assert prims and all(p["mode"] == "triangles" for p in prims)
    for p in prims:
        assert f"{p['vertices']} vertices, {p['triangles']} triangles" in text
    assert "vertices triangles" not in text


def _fox_vrm(folder):
    vrm = folder / "Fox.vrm"
    shutil.copy(FOX, vrm)  # a .vrm is a GLB container
    (folder / "Fox.skellod.yaml").write_text(
        "skellod: 1\ndefault_importance: 1\nlods:\n  - bones: 12\n    triangles: 0.5\n")
    return vrm


def test_vrm_input_gives_vrm_outputs(capsys, tmp_path):
    vrm = _fox_vrm(tmp_path)
    run = skellod(capsys, "build", vrm, "-o", tmp_path / "out", "--chain", "--json")
    assert run.code == 0, run.err
    report = json.loads(run.out)
    assert [lod["file"] for lod in report["lods"]] == ["Fox.lod0.vrm", "Fox.lod1.vrm"]
    assert report["chain_file"] == "Fox.lods.vrm"
    written = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert written == ["Fox.lod0.vrm", "Fox.lod1.vrm", "Fox.lods.vrm", "Fox.skellod.json"]
    assert all((tmp_path / "out" / n).read_bytes()[:4] == b"glTF" for n in written[:3])
    assert all(r["errors"] == 0 for r in validate_files(tmp_path / "out" / n for n in written[:3]))
    check = skellod(capsys, "verify", vrm, tmp_path / "out" / "Fox.skellod.json")
    assert check.code == 0, check.err


def test_format_gltf_on_vrm_writes_gltf(capsys, tmp_path):
    vrm = _fox_vrm(tmp_path)
    run = skellod(capsys, "build", vrm, "-o", tmp_path / "out", "--format", "gltf", "--json")
    assert run.code == 0, run.err
    assert [lod["file"] for lod in json.loads(run.out)["lods"]] == ["Fox.lod0.gltf", "Fox.lod1.gltf"]
    assert sorted(p.suffix for p in (tmp_path / "out").iterdir()) == [
        ".bin", ".bin", ".gltf", ".gltf", ".json"]


def test_gltf_input_gives_glb(capsys, tmp_path):
    run = skellod(capsys, "build", sample("RiggedFigure.gltf"), "-o", tmp_path, "--json")
    assert run.code == 0, run.err
    assert json.loads(run.out)["lods"][0]["file"] == "RiggedFigure.lod0.glb"


def test_quiet_prints_nothing_but_errors(capsys, tmp_path):
    loud = skellod(capsys, "build", FOX, "-o", tmp_path / "a")
    assert loud.code == 0 and "warning: no sidecar" in loud.err and "LOD0" in loud.out
    quiet = skellod(capsys, "build", FOX, "-o", tmp_path / "b", "-q")
    assert (quiet.code, quiet.out, quiet.err) == (0, "", "")
    assert (tmp_path / "b" / "Fox.skellod.json").exists()
    as_json = skellod(capsys, "build", FOX, "-o", tmp_path / "c", "--quiet", "--json")
    assert as_json.err == "" and json.loads(as_json.out)["lods"]
    failed = skellod(capsys, "build", tmp_path / "missing.glb", "-o", tmp_path / "d", "-q")
    assert_clean_failure(failed, 2, "missing.glb")


def test_verbose_prints_stage_timings(capsys, tmp_path):
    run = skellod(capsys, "build", HUMANOID, "-o", tmp_path, "-v", "--verify")
    assert run.code == 0, run.err
    lines = [ln.split() for ln in run.err.splitlines() if ln.endswith(" s")]
    stages = [parts[1] for parts in lines]
    assert stages == ["read", "order", "budgets", "rebind", "reduce", "simplify", "write", "verify",
                      "total"]
    seconds = [float(parts[2]) for parts in lines]
    assert all(s >= 0 for s in seconds) and seconds[-1] == pytest.approx(sum(seconds[:-1]), abs=0.01)
    assert seconds[stages.index("verify")] > 0


def test_quiet_and_verbose_contradict(capsys, tmp_path):
    run = skellod(capsys, "build", FOX, "-o", tmp_path / "out", "-q", "-v")
    assert_clean_failure(run, 2, "--quiet", "--verbose")
    assert not (tmp_path / "out").exists()


class _Terminal:
    def isatty(self):
        return True


def test_progress_helper(monkeypatch):
    monkeypatch.setattr(sys, "stderr", _Terminal())
    assert isinstance(cli._progress(quiet=False, as_json=False), progress.StderrProgress)
    assert cli._progress(quiet=True, as_json=False) is progress.SILENT
    assert cli._progress(quiet=False, as_json=True) is progress.SILENT


def test_progress_not_shown_when_piped(monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    assert cli._progress(quiet=False, as_json=False) is progress.SILENT


def test_build_shows_progress_on_a_terminal_only(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(progress.StderrProgress, "INTERVAL", 0.0)
    piped = skellod(capsys, "build", HUMANOID, "-o", tmp_path / "a")
    assert "\r" not in piped.err
    monkeypatch.setattr(type(sys.stderr), "isatty", lambda self: True, raising=False)
    shown = skellod(capsys, "build", HUMANOID, "-o", tmp_path / "b")
    assert shown.code == 0, shown.err
    for label in ("reading", "ordering joints", "simplifying meshes", "building LODs"):
        assert f"\r\x1b[K{label}" in shown.err, label
    assert "mesh 0 primitive 0" in shown.err
    assert shown.out == piped.out.replace(str(tmp_path / "a"), str(tmp_path / "b"))
    for flag in ("--json", "--quiet"):
        silent = skellod(capsys, "build", HUMANOID, "-o", tmp_path / flag[2:], flag)
        assert "\r" not in silent.err, flag
