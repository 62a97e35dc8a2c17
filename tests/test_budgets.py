"""Error budgets: the chosen bones and triangles meet `max_error` and are minimal on each axis."""

from __future__ import annotations

import json

import pytest
from clitools import assert_clean_failure, skellod
from conftest import SAMPLES

from skellod_cli import budgets, config, mesh_budget, pipeline

HUMANOID = SAMPLES / "humanoid" / "humanoid.glb"
HEAD = "skellod: 1\ndefault_importance: 1\nimportance:\n  Hips: 100\n  \"*Upper*\": 50\n  Spine: 90\n"


def _sidecar(tmp_path, lods: str):
    path = tmp_path / "humanoid.skellod.yaml"
    path.write_text(HEAD + "lods:\n" + lods)
    return path


def test_config_reads_budgets(tmp_path):
    side = config.parse("skellod: 1\ndefault_importance: 1\nlods:\n  - max_error: 0.02\n"
                        "  - bones: auto\n    max_error: 0.05\n    triangles: 0.5\n"
                        "  - bones: 10\n    triangles: auto\n    max_error: 0.1\n")
    a, b, c = side.lods
    assert a.bones_auto and a.triangles_auto and a.max_error == 0.02
    assert b.bones_auto and not b.triangles_auto and b.triangles == 0.5
    assert c.bones == 10 and c.triangles_auto and not c.bones_auto
    with pytest.raises(config.ConfigError, match="needs `max_error:`"):
        config.parse("skellod: 1\nlods:\n  - bones: auto\n")
    with pytest.raises(config.ConfigError, match="needs `max_error:`"):
        config.parse("skellod: 1\nlods:\n  - bones: 4\n    triangles: auto\n")


@pytest.fixture(scope="module")
def bones_budget(tmp_path_factory):
    folder = tmp_path_factory.mktemp("budget")
    side = _sidecar(folder, "  - bones: auto\n    max_error: 0.05\n")
    result = pipeline.build(HUMANOID, pipeline.BuildOptions(out_dir=folder / "out",
                                                            importance=side))
    return folder, side, result


def test_a_bone_budget_is_met_and_one_pair_fewer_would_exceed_it(bones_budget, capsys):
    folder, side, result = bones_budget
    lod = result.manifest["lods"][1]
    budget = lod["budget"]
    assert (budget["max_error"], budget["bones"], budget["triangles"]) == (0.05, "auto", "given")
    assert lod["error_rel"] <= 0.05  # measured by the error model when the files were written
    run = skellod(capsys, "verify", HUMANOID, folder / "out" / "humanoid.skellod.json", "--json")
    measured = json.loads(run.out)["lods"][1]
    assert measured["passed"] and measured["error_rel"] == pytest.approx(budget["bound_rel"],
                                                                         rel=1e-3)
    # one cut fewer (a pair boundary) is over the budget, measured by verify on a real build
    ch = pipeline.load_character(HUMANOID, side)
    fewer = max(k for k in budgets.counts(ch.order) if k < lod["bones"])
    side.write_text(HEAD + f"lods:\n  - bones: {fewer}\n    max_error: 0.05\n")
    out = folder / "fewer"
    assert skellod(capsys, "build", HUMANOID, "-i", side, "-o", out).code == 0
    run = skellod(capsys, "verify", HUMANOID, out / "humanoid.skellod.json", "--json")
    assert run.code == 1 and json.loads(run.out)["lods"][1]["error_rel"] > 0.05


def test_a_budget_alone_chooses_bones_and_triangles(tmp_path):
    side = _sidecar(tmp_path, "  - max_error: 0.03\n")
    result = pipeline.build(HUMANOID, pipeline.BuildOptions(out_dir=tmp_path / "out",
                                                            importance=side))
    lod = result.manifest["lods"][1]
    assert lod["budget"]["bones"] == "auto" and lod["budget"]["triangles"] == "auto"
    assert lod["error_rel"] <= lod["budget"]["bound_rel"] + 1e-6 <= 0.03 + 1e-6
    assert lod["error_bones_rel"] <= lod["budget"]["bones_rel"] + 1e-6
    assert lod["bones"] < 62 and lod["triangle_fraction"] < 1
    # minimal on each axis: a rung fewer triangles, or a pair boundary fewer bones, exceeds it
    ch = pipeline.load_character(HUMANOID, side)
    measure = budgets._Measure(ch, budgets.SILENT)
    mesh = mesh_budget.MeshMeasure(ch, measure.size, measure.clips, budgets.FPS,
                                   pipeline.deformation_for(ch))
    f, k = lod["triangle_fraction"], lod["bones"]
    assert measure.bones(k, 4) + mesh(f) == pytest.approx(lod["budget"]["bound_rel"], rel=1e-6)
    rungs = mesh_budget.ladder()
    if rungs.index(f) + 1 < len(rungs):
        assert measure.bones(k, 4) + mesh(rungs[rungs.index(f) + 1]) > 0.03
    fewer = max(n for n in budgets.counts(ch.order) if n < k)
    assert measure.bones(fewer, 4) + mesh(f) > 0.03


def test_a_budget_even_lod0_cannot_meet_names_the_smallest_figure(tmp_path, capsys):
    side = _sidecar(tmp_path, "  - max_error: 0.0001\n    max_influences: 1\n")
    run = skellod(capsys, "build", HUMANOID, "-i", side, "-o", tmp_path / "out")
    assert_clean_failure(run, 2, "cannot be met", "max_influences 1")
    assert not (tmp_path / "out").exists()


def test_validate_accepts_budgets(tmp_path, capsys):
    side = _sidecar(tmp_path, "  - max_error: 0.02\n  - bones: auto\n    max_error: 0.05\n")
    run = skellod(capsys, "validate", HUMANOID, "-i", side, "--json")
    codes = {f["code"] for f in json.loads(run.out)["findings"]}
    assert run.code == 0
    assert not codes & {"sidecar-invalid", "lod-bones-out-of-range", "sidecar-unmatched-name"}
