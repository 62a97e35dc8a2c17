"""The Python API: every command as a call with options, defaults and a result object."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import subprocess
import sys

import pytest
from clitools import skellod as run_cli
from conftest import ROOT, SAMPLES, sample

import skellod
from skellod_cli import pipeline, progress

FOX = sample("Fox.glb")
HUMANOID = SAMPLES / "humanoid" / "humanoid.glb"
COMMANDS = ("build", "verify", "validate", "inspect", "init")


def _readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    (code,) = re.findall(r"```python\n(.*?)```", section, re.S)
    return code


def test_readme_example_runs(tmp_path, monkeypatch, capsys):
    shutil.copy(FOX, tmp_path / "Fox.glb")
    monkeypatch.chdir(tmp_path)
    exec(compile(_readme_example(), "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "Fox.glb: 24 joints" in out
    assert "Fox.lod2.glb 6 bones" in out
    assert "verify passed on 3 LODs" in out
    assert "Missing.glb" in out and "exit code 2" in out
    assert (tmp_path / "Fox.skellod.yaml").exists()
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "Fox.lod0.glb", "Fox.lod1.glb", "Fox.lod2.glb", "Fox.skellod.json"]


def test_import_is_light():
    """`import skellod` loads none of the heavy modules; they come with the first call."""
    code = ("import sys, skellod; heavy = [m for m in ('numpy', 'click', 'yaml', "
            "'skellod_cli.pipeline', 'skellod_cli.verify') if m in sys.modules]; print(heavy)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.strip() == "[]"


def test_every_public_name_resolves():
    for name in skellod.__all__:
        assert getattr(skellod, name) is not None, name
    for command in COMMANDS:
        assert callable(getattr(skellod, command)), command
        stem = command.capitalize()
        options = getattr(skellod, f"{stem}Options")
        assert dataclasses.is_dataclass(options)
        assert getattr(skellod, f"{command.upper()}_DEFAULTS") == options()
        assert dataclasses.is_dataclass(getattr(skellod, f"{stem}Result"))
    with pytest.raises(AttributeError):
        skellod.no_such_command  # noqa: B018


def test_analyze_joins_when_its_module_exists():
    folder = ROOT / "skellod_cli"
    present = (folder / "analyze.py").exists() or (folder / "analyze" / "__init__.py").exists()
    assert ("analyze" in skellod.__all__) == present
    assert hasattr(skellod, "analyze") == present
    assert hasattr(skellod, "AnalyzeOptions") == present


def test_errors_carry_exit_codes(tmp_path):
    with pytest.raises(skellod.InputError) as bad:
        skellod.build(tmp_path / "missing.glb", skellod.BuildOptions(out_dir=tmp_path))
    assert bad.value.exit_code == 2 and "missing.glb" in bad.value.line()
    with pytest.raises(skellod.UsageError) as usage:
        skellod.build(FOX, skellod.BuildOptions(out_dir=tmp_path, format="fbx"))
    assert usage.value.exit_code == 2
    (tmp_path / "taken").write_text("")
    with pytest.raises(skellod.WriteError) as write:
        skellod.build(FOX, skellod.BuildOptions(out_dir=tmp_path / "taken"))
    assert write.value.exit_code == 3
    assert issubclass(skellod.ConfigError, skellod.SkellodError)
    assert list(tmp_path.iterdir()) == [tmp_path / "taken"]


class Recorder(progress.Progress):
    def __init__(self):
        self.events = []

    def task(self, label, total=None):
        self.events.append(("task", label, total))

    def advance(self, units=1, detail=None):
        self.events.append(("advance", units, detail))

    def done(self):
        self.events.append(("done",))


def test_build_reports_stages_and_primitives(tmp_path):
    seen = Recorder()
    result = skellod.build(HUMANOID, skellod.BuildOptions(out_dir=tmp_path, verify=True),
                               progress=seen)
    tasks = [e[1] for e in seen.events if e[0] == "task"]
    assert tasks[:3] == ["reading", "ordering joints", "simplifying meshes"]
    assert tasks[-1] == "verifying" and "building LODs" in tasks
    primitives = sum(len(m["primitives"]) for m in skellod.inspect(HUMANOID).meshes)
    simplify_total = next(e[2] for e in seen.events if e[:2] == ("task", "simplifying meshes"))
    details = [e[2] for e in seen.events if e[0] == "advance" and e[2] and "primitive" in e[2]]
    assert simplify_total == len(details) == primitives >= 1
    lods_total = next(e[2] for e in seen.events if e[:2] == ("task", "building LODs"))
    assert lods_total == len(result.manifest["lods"])
    assert seen.events[-1] == ("done",)


def test_build_result_timings(tmp_path):
    result = skellod.build(str(HUMANOID), skellod.BuildOptions(out_dir=str(tmp_path)))
    assert list(result.timings) == list(pipeline.STAGES)
    assert all(t >= 0 for t in result.timings.values())
    assert result.timings["verify"] == 0.0  # not asked for
    assert result.timings["read"] > 0 and result.timings["simplify"] > 0
    assert result.manifest_path == tmp_path / "humanoid.skellod.json"
    assert json.loads(result.manifest_path.read_text()) == result.manifest
    checked = skellod.build(HUMANOID, skellod.BuildOptions(out_dir=tmp_path / "v",
                                                                   verify=True))
    assert checked.timings["verify"] > 0


def test_cli_prints_what_the_calls_return(tmp_path, capsys):
    """The command line is a layer over the same calls: its --json is the result's to_json()."""
    side = tmp_path / "Fox.skellod.yaml"
    run = run_cli(capsys, "init", FOX, "-o", side, "--json")
    assert run.code == 0 and json.loads(run.out) == {"file": str(side)}
    result = skellod.init(FOX, skellod.InitOptions(out=side, force=True))
    assert result.text == side.read_text() and result.lines == result.text.count("\n")

    run = run_cli(capsys, "inspect", FOX, "-i", side, "--json")
    inspected = skellod.inspect(FOX, skellod.InspectOptions(importance=side))
    assert json.loads(run.out) == json.loads(json.dumps(inspected.to_json()))
    assert run_cli(capsys, "inspect", FOX, "-i", side).out == inspected.text()

    run = run_cli(capsys, "build", FOX, "-i", side, "-o", tmp_path / "cli", "--json")
    built = skellod.build(FOX, skellod.BuildOptions(out_dir=tmp_path / "api",
                                                            importance=side))
    printed = json.loads(run.out)
    assert set(printed) == set(built.to_json())
    assert printed["lods"] == built.manifest["lods"] and printed["warnings"] == built.warnings
    assert list(printed["timings"]) == list(pipeline.STAGES)

    manifest = tmp_path / "cli" / "Fox.skellod.json"
    run = run_cli(capsys, "verify", FOX, manifest, "--json")
    checked = skellod.verify(FOX, manifest)
    assert json.loads(run.out) == json.loads(json.dumps(checked.to_json()))
    assert checked.passed and checked.exit_code == run.code == 0
    assert len(checked.lods) == len(built.manifest["lods"]) and checked.diagonal > 0

    run = run_cli(capsys, "validate", FOX, "--profile", "mobile", "--json")
    linted = skellod.validate(FOX, skellod.ValidateOptions(profile="mobile"))
    assert json.loads(run.out) == linted.to_json()
    assert linted.exit_code == run.code and linted.files == [str(FOX)]
    assert linted.summary == linted.to_json()["summary"]
