"""Error budgets: the chosen bones and triangles meet `max_error`, as `verify` measures the
written files, and are minimal on each axis: one step fewer, built by hand, exceeds it."""

from __future__ import annotations

import json

import pytest
from clitools import assert_clean_failure, skellod
from conftest import SAMPLES

import skellod as api
from skellod_cli import budgets, config, mesh_budget, pipeline

HUMANOID = SAMPLES / "humanoid" / "humanoid.glb"
HEAD = "skellod: 1\ndefault_importance: 1\nimportance:\n  Hips: 100\n  \"*Upper*\": 50\n  Spine: 90\n"


def _sidecar(tmp_path, lods: str, head: str = HEAD):
    path = tmp_path / "budget.skellod.yaml"
    path.write_text(head + "lods:\n" + lods)
    return path


def _verified(capsys, character, side, out) -> dict:
    """Build with the sidecar, then `skellod verify --json` the files: LOD1's report."""
    assert skellod(capsys, "build", character, "-i", side, "-o", out).code == 0
    run = skellod(capsys, "verify", character, out / f"{character.stem}.skellod.json", "--json")
    assert run.code in (0, 1), run.err
    report = json.loads(run.out)["lods"][1]
    assert run.code == (0 if report["passed"] else 1)
    return report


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


def test_the_ladder_steps_about_ten_percent_and_nests():
    rungs = mesh_budget.ladder()
    assert rungs[0] == 1.0 and rungs[1] == 0.9 and rungs[-1] >= mesh_budget.SMALLEST
    assert all(0.89 < b / a < 0.91 for a, b in zip(rungs, rungs[1:]))
    assert mesh_budget.ladder(0.5)[:2] == [0.5, 0.45]
    assert mesh_budget.nested([1.0, 0.5, 0.7, 0.2]) == (1.0, 0.5, 0.5, 0.2)


def test_the_searches_find_the_smallest_that_holds_even_off_monotonic():
    assert budgets.fewest([1, 2, 4, 8], lambda k: k >= 4) == 4
    assert budgets.fewest([1, 2, 4, 8], lambda k: k > 8) is None
    # not monotonic: whatever is found holds, and the candidate below it does not
    for holds in ({2, 8}, {1, 4, 8}, {4, 8}, {1, 2, 8}):
        k = budgets.fewest([1, 2, 4, 8], holds.__contains__)
        assert k in holds and (k == 1 or [1, 2, 4, 8][[1, 2, 4, 8].index(k) - 1] not in holds)
    assert mesh_budget.fewest_triangles([1.0, 0.9, 0.81, 0.729], lambda f: f > 0.8) == 0.81


# (character, sidecar from `analyze` or the one here, budget): each tight enough that the mesh
# is simplified and, for CesiumMan and the humanoid, bones are cut too
CASES = [("Khronos_CesiumMan_glb/CesiumMan.glb", "analyze", 0.05),
         ("Khronos_Fox_glb/Fox.glb", "analyze", 0.02),
         ("humanoid/humanoid.glb", "humanoid", 0.02)]


@pytest.mark.parametrize("name,importances,budget", CASES, ids=["CesiumMan", "Fox", "humanoid"])
def test_a_budget_alone_verifies_within_and_one_step_fewer_by_hand_does_not(
        tmp_path, capsys, name, importances, budget):
    character = SAMPLES / name
    if importances == "analyze":
        found = api.analyze(character, api.AnalyzeOptions(out=tmp_path / "found.yaml"))
        head = found.text.split("\nlods:")[0] + "\n"
    else:
        head = HEAD
    side = _sidecar(tmp_path, f"  - max_error: {budget}\n", head)
    # (1) Only a budget: verify finds it met, and the manifest says what it measured.
    built = skellod(capsys, "build", character, "-i", side, "-o", tmp_path / "auto", "--json")
    assert built.code == 0, built.err
    lod = json.loads(built.out)["lods"][1]
    chosen = lod["budget"]
    assert (chosen["bones"], chosen["triangles"]) == ("auto", "auto")
    run = skellod(capsys, "verify", character, tmp_path / "auto" / f"{character.stem}.skellod.json",
                  "--json")
    report = json.loads(run.out)["lods"][1]
    assert run.code == 0 and report["passed"] and report["error_rel"] <= budget
    assert report["error_rel"] == pytest.approx(chosen["measured_rel"], abs=1e-6)
    assert lod["triangle_fraction"] < 1.0
    k, f = lod["bones"], lod["triangle_fraction"]
    # (2) One bone fewer (rounded down to a pair boundary, as any count is), same triangles.
    if "fewer_bones" in chosen:
        fewer = chosen["fewer_bones"]["bones"]
        assert fewer < k
        hand = _sidecar(tmp_path, f"  - bones: {k - 1}\n    triangles: {f}\n"
                                  f"    max_error: {budget}\n", head)
        report = _verified(capsys, character, hand, tmp_path / "fewer-bones")
        assert report["bones"] == fewer and report["error_rel"] > budget
        assert report["error_rel"] == pytest.approx(chosen["fewer_bones"]["error_rel"], abs=1e-6)
    else:  # no count below: every smaller cut splits the only pair of roots
        assert k == min(budgets.counts(pipeline.load_character(character, side).order))
    # (3) About 10 % fewer triangles (the next rung), same bones.
    fewer_f = chosen["fewer_triangles"]["triangle_fraction"]
    assert 0.89 * f < fewer_f < 0.91 * f
    hand = _sidecar(tmp_path, f"  - bones: {k}\n    triangles: {fewer_f}\n"
                              f"    max_error: {budget}\n", head)
    report = _verified(capsys, character, hand, tmp_path / "fewer-triangles")
    assert report["bones"] == k and report["error_rel"] > budget
    assert report["error_rel"] == pytest.approx(chosen["fewer_triangles"]["error_rel"], abs=1e-6)


def test_bones_auto_with_given_triangles_is_minimal_as_verify_measures(tmp_path, capsys):
    side = _sidecar(tmp_path, "  - bones: auto\n    triangles: 0.5\n    max_error: 0.03\n")
    report = _verified(capsys, HUMANOID, side, tmp_path / "auto")
    manifest = json.loads((tmp_path / "auto" / "humanoid.skellod.json").read_text())
    lod = manifest["lods"][1]
    assert (lod["budget"]["bones"], lod["budget"]["triangles"]) == ("auto", "given")
    assert lod["triangle_fraction"] == 0.5 and "fewer_triangles" not in lod["budget"]
    assert report["passed"] and report["error_rel"] <= 0.03 and lod["bones"] < 62
    hand = _sidecar(tmp_path, f"  - bones: {lod['bones'] - 1}\n    triangles: 0.5\n"
                              "    max_error: 0.03\n")
    fewer = _verified(capsys, HUMANOID, hand, tmp_path / "fewer")
    assert fewer["bones"] == lod["budget"]["fewer_bones"]["bones"] < lod["bones"]
    assert fewer["error_rel"] > 0.03


def test_triangles_auto_with_given_bones_is_minimal_as_verify_measures(tmp_path, capsys):
    side = _sidecar(tmp_path, "  - bones: 50\n    triangles: auto\n    max_error: 0.03\n")
    report = _verified(capsys, HUMANOID, side, tmp_path / "auto")
    lod = json.loads((tmp_path / "auto" / "humanoid.skellod.json").read_text())["lods"][1]
    assert (lod["budget"]["bones"], lod["budget"]["triangles"]) == ("given", "auto")
    k = lod["bones"]
    assert 40 < k <= 50 and "fewer_bones" not in lod["budget"]
    assert report["passed"] and report["error_rel"] <= 0.03 and lod["triangle_fraction"] < 1
    fewer_f = lod["budget"]["fewer_triangles"]["triangle_fraction"]
    hand = _sidecar(tmp_path, f"  - bones: {k}\n    triangles: {fewer_f}\n    max_error: 0.03\n")
    assert _verified(capsys, HUMANOID, hand, tmp_path / "fewer")["error_rel"] > 0.03


def test_budgets_of_several_lods_hold_together_and_nest(tmp_path, capsys):
    fox = SAMPLES / "Khronos_Fox_glb" / "Fox.glb"
    side = _sidecar(tmp_path, "  - max_error: 0.02\n  - max_error: 0.05\n",
                    "skellod: 1\ndefault_importance: 1\n")
    assert skellod(capsys, "build", fox, "-i", side, "-o", tmp_path / "out").code == 0
    run = skellod(capsys, "verify", fox, tmp_path / "out" / "Fox.skellod.json", "--json")
    assert run.code == 0
    manifest = json.loads((tmp_path / "out" / "Fox.skellod.json").read_text())
    lod1, lod2 = manifest["lods"][1:]
    assert lod2["triangle_fraction"] <= lod1["triangle_fraction"] < 1
    for lod, report in zip((lod1, lod2), json.loads(run.out)["lods"][1:]):
        budget = lod["budget"]
        # measured with every LOD's fraction, as build simplifies them all together
        assert report["error_rel"] <= lod["max_error"]
        assert report["error_rel"] == pytest.approx(budget["measured_rel"], abs=1e-6)
        for fewer in ("fewer_bones", "fewer_triangles"):
            if fewer in budget:
                assert budget[fewer]["error_rel"] > lod["max_error"]


def test_a_budget_even_lod0_cannot_meet_names_the_smallest_figure(tmp_path, capsys):
    side = _sidecar(tmp_path, "  - max_error: 0.0001\n    max_influences: 1\n")
    run = skellod(capsys, "build", HUMANOID, "-i", side, "-o", tmp_path / "out")
    assert_clean_failure(run, 2, "cannot be met", "even every joint", "max_influences 1")
    assert not (tmp_path / "out").exists()
    # the figure named is what every joint measures, as verify would measure it
    figure = float(run.err.split("deviates ")[1].split(" ")[0])
    ch = pipeline.load_character(HUMANOID, side)
    play = budgets.Playback(ch)
    whole = mesh_budget.Meshes(ch.doc).lod([1.0, 1.0], 1)
    assert figure == pytest.approx(play.error(len(ch.skeleton), 1, whole)[0], rel=1e-3)
    assert figure > 0.0001


def test_given_bones_a_budget_cannot_meet_is_an_error_too(tmp_path, capsys):
    side = _sidecar(tmp_path, "  - bones: 3\n    triangles: auto\n    max_error: 0.001\n")
    run = skellod(capsys, "build", HUMANOID, "-i", side, "-o", tmp_path / "out")
    assert_clean_failure(run, 2, "cannot be met", "with its 2 bones", "deviates")
    assert not (tmp_path / "out").exists()


def test_validate_accepts_budgets(tmp_path, capsys):
    side = _sidecar(tmp_path, "  - max_error: 0.02\n  - bones: auto\n    max_error: 0.05\n")
    run = skellod(capsys, "validate", HUMANOID, "-i", side, "--json")
    codes = {f["code"] for f in json.loads(run.out)["findings"]}
    assert run.code == 0
    assert not codes & {"sidecar-invalid", "lod-bones-out-of-range", "sidecar-unmatched-name"}
