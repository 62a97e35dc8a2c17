"""`skellod analyze`: sidecars from the animations that build accepts and that rank joints as
an animator would, on the sample humanoid and the real characters."""

from __future__ import annotations

import numpy as np
import pytest
from clitools import assert_clean_failure, digest, skellod
from conftest import SAMPLES, sample

from skellod_cli import analyze, config, pipeline
from skellod_cli.errors import UsageError

HUMANOID = SAMPLES / "humanoid" / "humanoid.glb"


@pytest.fixture(scope="module")
def humanoid(tmp_path_factory):
    folder = tmp_path_factory.mktemp("analyze")
    return analyze.analyze(HUMANOID, analyze.AnalyzeOptions(out=folder / "humanoid.yaml"))


def test_small_joints_rank_below_the_trunk_and_the_upper_limbs(humanoid):
    v = humanoid.importance
    small = [n for n in v if any(w in n for w in ("Thumb", "Index", "Middle", "Ring", "Pinky",
                                                  "Toe"))]
    big = ["Hips", "Spine", "Spine1", "Spine2", "Chest", "LeftUpperArm", "RightUpperArm",
           "LeftUpperLeg", "RightUpperLeg"]
    assert len(small) == 32
    assert max(v[n] for n in small) < min(v[n] for n in big)


def test_both_sides_of_each_pair_get_the_same_importance(humanoid):
    assert len(humanoid.pairs) == 23
    for left, right in humanoid.pairs:
        assert humanoid.importance[left] == humanoid.importance[right]


def test_the_sidecar_reproduces_the_removal_order(humanoid):
    ch = pipeline.load_character(HUMANOID, humanoid.path)
    assert ch.config.default_importance is None  # every joint is listed
    names = [ch.skeleton.names[j] for j in ch.order.new_to_old]
    # importance never grows from parent to child, and the order is by it, strictly per step
    eff = ch.order.effective
    assert np.all(np.diff(eff) <= 0)
    values = [humanoid.importance[n] for n in names]
    assert values == sorted(values, reverse=True)
    # the kept counts of the removal are exactly the order's prefixes at each importance
    for kept in humanoid.kept[1:]:
        assert kept == len(eff) or eff[kept - 1] > eff[kept]


def test_the_suggested_lods_meet_their_levels_and_build_accepts_them(humanoid, tmp_path, capsys):
    lods = config.load(humanoid.path).lods
    assert [spec.bones for spec in lods] == [b for b, _ in humanoid.lods]
    assert all(b < 62 for b, _ in humanoid.lods)
    out = tmp_path / "out"
    assert skellod(capsys, "build", HUMANOID, "-i", humanoid.path, "-o", out).code == 0
    run = skellod(capsys, "verify", HUMANOID, out / "humanoid.skellod.json", "--json")
    import json

    report = json.loads(run.out)
    for lod, (bones, level) in zip(report["lods"][1:], humanoid.lods):
        assert lod["bones"] == bones
        assert lod["error_rel"] <= level + 1e-6


def test_the_curve_falls_as_joints_are_kept(humanoid):
    assert humanoid.kept[0] == 62 and humanoid.error_rel[0] == 0
    assert np.all(np.diff(humanoid.kept) < 0)
    assert np.all(np.diff(humanoid.error_rel) >= 0)


@pytest.mark.parametrize("name", ["Fox.glb", "RobotExpressive.glb", "CesiumMan.glb",
                                  "greenman.glb", "InfiniteSkinnedTentacle.glb"])
def test_real_characters_give_sidecars_build_accepts(name, tmp_path, capsys):
    asset = sample(name)
    before = digest(asset)
    target = tmp_path / "a.skellod.yaml"
    run = skellod(capsys, "analyze", asset, "-o", target, "--fps", "10")
    assert run.code == 0, run.err
    assert digest(asset) == before
    text = target.read_text()
    side = config.load(target)
    assert side.default_importance is None
    assert "of the size once removed" in text
    assert skellod(capsys, "build", asset, "-i", target, "-o", tmp_path / "out").code == 0


def test_without_animations_it_falls_back_to_skin_weights(tmp_path, capsys):
    target = tmp_path / "s.yaml"
    run = skellod(capsys, "analyze", sample("skin-multiple-sets.gltf"), "-o", target)
    assert run.code == 0
    assert "no animations" in run.err and "skin weight" in run.err
    assert config.load(target).rules


def test_merge_keeps_hand_set_values(tmp_path, capsys):
    target = tmp_path / "fox.yaml"
    target.write_text("skellod: 1\nimportance:\n  b_Root_00: 500\n  \"*Tail*\": 0.5\n"
                      "lods:\n  - bones: 9\n    max_influences: 2\nvalidate:\n  max_bones: 30\n")
    assert skellod(capsys, "analyze", sample("Fox.glb"), "-o", target, "--merge").code == 0
    side = config.load(target)
    rules = {r.key: r.value for r in side.rules}
    assert rules["b_Root_00"] == 500 and rules["*Tail*"] == 0.5
    assert "b_Tail01_012" not in rules and "b_Hip_01" in rules
    assert [(spec.bones, spec.max_influences) for spec in side.lods] == [(9, 2)]
    assert side.validate.max_bones == 30


def test_refuses_to_overwrite_without_force(tmp_path, capsys):
    target = tmp_path / "fox.yaml"
    target.write_text("keep me\n")
    run = skellod(capsys, "analyze", sample("Fox.glb"), "-o", target)
    assert_clean_failure(run, 2, "exists", "--force")
    assert target.read_text() == "keep me\n"
    run = skellod(capsys, "analyze", sample("Fox.glb"), "-o", tmp_path / "none.yaml", "--merge")
    assert_clean_failure(run, 2, "does not exist")
    assert skellod(capsys, "analyze", sample("Fox.glb"), "-o", target, "--force").code == 0


def test_bad_options_are_refused_before_any_work(tmp_path, capsys):
    run = skellod(capsys, "analyze", sample("Fox.glb"), "-o", tmp_path / "f.yaml", "--clip", "Nope")
    assert_clean_failure(run, 2, "Nope")
    run = skellod(capsys, "analyze", sample("Fox.glb"), "-o", tmp_path / "f.yaml", "--curve",
                  tmp_path / "c.svg")
    assert_clean_failure(run, 2, "curve")
    assert not (tmp_path / "f.yaml").exists()
    with pytest.raises(UsageError):
        analyze.analyze(sample("Fox.glb"), analyze.AnalyzeOptions(out=tmp_path / "f.yaml", fps=0))


def test_clip_and_curve(tmp_path, capsys):
    target, curve = tmp_path / "fox.yaml", tmp_path / "fox.csv"
    run = skellod(capsys, "analyze", sample("Fox.glb"), "-o", target, "--clip", "Run",
                  "--curve", curve, "--json")
    assert run.code == 0
    import json

    report = json.loads(run.out)
    rows = curve.read_text().splitlines()
    assert rows[0] == "bones,error,error_rel"
    assert len(rows) - 1 == len(report["curve"]["bones"])
    assert report["frames"] < 200  # one clip, not all three


def _hostile_cases():
    import hostile_corpus as hc

    return hc.cases()


@pytest.mark.parametrize("case", _hostile_cases(), ids=lambda c: c.name)
def test_hostile_input_fails_cleanly_or_gives_a_sidecar(case, tmp_path, capsys):
    from hostile_harness import leftovers, run_cli, snapshot, watching
    from test_hostile import materialize

    asset = materialize(case, tmp_path)
    target = tmp_path / "out.yaml"
    before = snapshot(asset)
    with watching(tmp_path / "root" / "outside", tmp_path / "outside") as opened:
        code, _, err = run_cli(capsys, "analyze", asset / case.input, "-o", target, "--fps", "5")
    assert code in (0, 2, 3), (case.name, code, err[-500:])
    assert "Traceback" not in err
    assert snapshot(asset) == before and not opened and not leftovers(tmp_path)
    if code == 0:
        assert config.load(target).rules
    else:
        assert not target.exists() and err.startswith("skellod: error: ")


def test_the_sidecar_and_the_curve_are_written_together_or_not_at_all(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    target = tmp_path / "fox.yaml"
    run = skellod(capsys, "analyze", sample("Fox.glb"), "-o", target, "--curve",
                  blocker / "fox.csv")
    assert_clean_failure(run, 3)
    assert not target.exists()


def test_the_python_api_runs_analyze(tmp_path):
    import skellod

    result = skellod.analyze(str(sample("Fox.glb")),
                             skellod.AnalyzeOptions(out=str(tmp_path / "fox.yaml")))
    assert isinstance(result, skellod.AnalyzeResult)
    assert result.path == tmp_path / "fox.yaml" and result.path.exists()


def test_quiet_prints_nothing_and_json_prints_the_result(tmp_path, capsys):
    run = skellod(capsys, "analyze", sample("skin-multiple-sets.gltf"), "-o", tmp_path / "a.yaml",
                  "-q")
    assert run.code == 0 and run.out == "" and run.err == ""
    run = skellod(capsys, "analyze", sample("Fox.glb"), "-o", tmp_path / "b.yaml", "--json")
    import json

    report = json.loads(run.out)
    assert report["file"] == str(tmp_path / "b.yaml") and len(report["mirror_pairs"]) == 7


# --- the sample humanoid as Mixamo, VRM and Blender name it, eyes on a skin of their own ---------

@pytest.fixture(scope="module")
def named_rigs(tmp_path_factory):
    import humanoids

    folder = tmp_path_factory.mktemp("named")
    out = {}
    for convention in humanoids.CONVENTIONS:
        path = humanoids.write(convention, folder)
        out[convention] = (path, analyze.analyze(path, analyze.AnalyzeOptions(
            out=folder / f"{convention}.skellod.yaml", fps=15)))
    return out


@pytest.mark.parametrize("convention", ["mixamo", "vrm", "blender"])
def test_named_rigs_pair_every_side_and_give_both_the_same_importance(named_rigs, convention):
    _, result = named_rigs[convention]
    assert len(result.pairs) == 24  # the humanoid's 23 and the eyes
    for left, right in result.pairs:
        assert result.importance[left] == result.importance[right]


@pytest.mark.parametrize("convention", ["mixamo", "vrm", "blender"])
def test_named_rigs_rank_fingers_toes_and_eyes_below_the_trunk_and_upper_limbs(named_rigs,
                                                                               convention):
    import humanoids

    _, result = named_rigs[convention]
    by_role: dict[str, list[float]] = {}
    for name, value in result.importance.items():
        by_role.setdefault(humanoids.role(name), []).append(value)
    small = by_role["finger"] + by_role["toe"] + by_role["eye"]
    assert len(small) == 30 + 2 + 2
    assert max(small) < min(by_role["trunk"] + by_role["upper limb"])


@pytest.mark.parametrize("convention", ["mixamo", "vrm", "blender"])
def test_named_rigs_tied_at_half_keep_both_arms_and_both_legs(named_rigs, convention, tmp_path):
    import humanoids

    from skellod_cli import sidecar

    path, _ = named_rigs[convention]
    tied = tmp_path / "tied.yaml"
    tied.write_text('skellod: 1\ndefault_importance: 1\nlods:\n  - bones: "50%"\n')
    ch = pipeline.load_character(path, tied)
    k = sidecar.bone_count(ch.config.lods[0], ch.order, None)
    kept = [ch.skeleton.names[j] for j in ch.order.new_to_old[:k]]
    limbs = [n for n in kept if humanoids.role(n) in ("upper limb", "lower limb")]
    assert len(limbs) == 8  # upper and lower, arm and leg, both sides


def test_lods_from_analyze_deviate_less_than_those_from_init(named_rigs, tmp_path):
    import re

    from skellod_cli import init, verify

    path, result = named_rigs["vrm"]
    errors = {}
    for kind in ("init", "analyze"):
        side = tmp_path / f"{kind}.yaml"
        if kind == "init":
            init.init(path, init.InitOptions(out=side))
        else:
            side.write_text(result.text)
        head = re.split(r"^lods:", side.read_text(), flags=re.M)[0]
        side.write_text(head + 'lods:\n  - bones: "50%"\n  - bones: "25%"\n')
        pipeline.build(path, pipeline.BuildOptions(out_dir=tmp_path / kind, importance=side))
        report = verify.run(path, tmp_path / kind / "vrm.skellod.json")
        errors[kind] = [lod["error_rel"] for lod in report["lods"][1:]]
    assert len(errors["init"]) == 2
    for from_init, from_analyze in zip(errors["init"], errors["analyze"]):
        assert from_analyze < from_init
