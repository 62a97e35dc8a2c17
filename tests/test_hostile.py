"""Every command on every case of the hostile corpus (`hostile_corpus.py`).

For each (case, command) the command runs in-process, as a user would call it, and must:
exit with one of the case's codes (never 70), print no traceback, print a `skellod: error:`
line when it fails (with the case's words for inspect, build and batch), open no file outside
the asset folder (checked with an audit hook on every `open`), leave no `*.tmp` anywhere,
write no output when it fails and a complete one when it succeeds, and leave the asset
folder exactly as it was. A command that runs longer than TIMEOUT seconds fails the test.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
from pathlib import Path

import hostile_corpus as hc
import pytest
from hostile_harness import leftovers, run_cli, snapshot, watching

from skellod_cli.cli import main

CASES = hc.cases()
# Failures found by this corpus in code outside the reader, left visible until they are fixed.
KNOWN_BUGS: dict[tuple[str, str], str] = {}


def _help_commands() -> set[str]:
    """Commands `skellod --help` lists."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        main(["--help"])
    text = out.getvalue()
    return {c for c in hc.COMMANDS if f"  {c} " in text or f"  {c}\n" in text}


def test_every_command_of_the_matrix_is_a_command():
    # the matrix runs each of these on every case: a command missing here would go untested
    assert _help_commands() == set(hc.COMMANDS)


# --- materializing a case ----------------------------------------------------------------------


def materialize(case: hc.Case, tmp: Path) -> Path:
    """Write the case into tmp/root/asset, with decoys in tmp/root/outside and tmp/outside."""
    asset = tmp / "root" / "asset"
    asset.mkdir(parents=True)
    for outside in (tmp / "root" / "outside", tmp / "outside"):
        outside.mkdir()
        # the declared size, so a reader that followed a hostile URI would not notice
        (outside / hc.SECRET_NAME).write_bytes(b"S" * case.secret)
        (outside / hc.SECRET_IMAGE).write_bytes(b"\x89PNG\r\n\x1a\n" + b"S" * 56)
    for rel, data in case.files.items():
        path = asset / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(data, hc.Link):
            os.symlink(data.target, path)
        elif isinstance(data, hc.Fifo):
            os.mkfifo(path)
        elif isinstance(data, hc.Folder):
            path.mkdir()
        else:
            path.write_bytes(data)
    return asset


def fake_manifest(input_path: Path, folder: Path) -> Path:
    """A well-formed manifest for `input_path` whose LOD file does not exist."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "a.skellod.json"
    # only a regular file is hashed: reading a named pipe here would block the test itself
    digest = (hashlib.sha256(input_path.read_bytes()).hexdigest() if input_path.is_file()
              and not input_path.is_symlink() else "0" * 64)
    path.write_text(json.dumps({"skellod": 1, "input": {"file": input_path.name, "sha256": digest},
                                "joints": [], "skins": [],
                                "lods": [{"level": 0, "file": "a.lod0.glb", "bones": 1}]}))
    return path


# --- the matrix --------------------------------------------------------------------------------

PARAMS = [pytest.param(case, command, id=f"{case.name}-{command}",
                       # a known hang is not run: it would cost the whole timeout every time
                       marks=[pytest.mark.xfail(reason=KNOWN_BUGS[case.name, command],
                                                strict=False,
                                                run=not KNOWN_BUGS[case.name, command].startswith(
                                                    "hangs"))]
                       if (case.name, command) in KNOWN_BUGS else [])
          for case in CASES for command in hc.COMMANDS if command in case.expect]


@pytest.mark.parametrize("case, command", PARAMS)
def test_command_on_hostile_input(case: hc.Case, command: str, tmp_path: Path, capsys):
    asset = materialize(case, tmp_path)
    input_path = asset / case.input
    out = tmp_path / "out"
    extra = [a.replace("{asset}", str(asset)) for a in case.args.get(command, [])]
    if command == "build":
        args = ["build", input_path, *(extra or ["-o", out])]
    elif command == "batch":
        args = ["batch", input_path, "-o", out, "-j", "1"]
    elif command == "validate":
        args = ["validate", input_path, "--format", "json"]
    elif command == "verify":
        if case.expect["verify"] & {0, 1} and case.expect.get("build") == {0}:
            built = run_cli(capsys, "build", input_path, "-o", tmp_path / "built")
            assert built[0] == 0, built[2]
            manifest = tmp_path / "built" / f"{input_path.stem}.skellod.json"
        else:
            manifest = fake_manifest(input_path, tmp_path / "m")
        args = ["verify", input_path, manifest]
    else:
        args = [command, input_path, *extra]
    before = snapshot(asset)
    with watching(tmp_path / "root" / "outside", tmp_path / "outside", Path("/etc/passwd"),
                  Path("/proc/self/environ")) as opened:
        code, stdout, stderr = run_cli(capsys, *args)
    where = f"{case.name}: skellod {' '.join(map(str, args[:1]))} exit {code}\n{stderr[-2000:]}"

    # (1) The exit code, and a clean message.
    assert code != 70, where
    assert "Traceback" not in stderr, where
    assert code in case.expect[command], where
    if code != 0 and command != "validate":
        assert "skellod: error: " in stderr, where
        # batch shows the first problem of each file only; init refuses an existing sidecar
        words_apply = command in ("inspect", "build") or (
            command in ("init", "batch") and case.category != "yaml")
        if words_apply and code == min(case.expect[command] - {0}, default=code):
            for word in case.words:
                assert word in stderr, f"{where}\nmissing word: {word!r}"
    if command == "validate":
        json.loads(stdout)  # the report is JSON even for unreadable input

    # (2) Nothing read outside the asset folder, nothing left behind, the input untouched.
    assert not opened, f"{where}\nopened outside the asset folder: {opened[:3]}"
    assert not leftovers(tmp_path), where
    after = snapshot(asset)
    if command == "init" and code == 0:
        target = extra[extra.index("-o") + 1] if "-o" in extra else str(input_path.with_name(
            input_path.stem + ".skellod.yaml"))
        after.pop(str(Path(target).relative_to(asset)), None)
    assert after == before, f"{where}\nthe asset folder changed"

    # (3) A failed build writes nothing; a successful one writes the whole set.
    if command in ("build", "batch") and not extra:
        written = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()) \
            if out.exists() else []
        if code == 0:
            stem = input_path.stem
            suffix = ".vrm" if input_path.suffix.lower() == ".vrm" else ".glb"  # keeps a .vrm
            assert f"{stem}.skellod.json" in written and f"{stem}.lod0{suffix}" in written, where
        else:
            assert written == [], f"{where}\nfailed but wrote {written}"


@pytest.mark.parametrize("case", [c for c in CASES if c.valid], ids=lambda c: c.name)
def test_valid_files_are_inspected(case: hc.Case, tmp_path: Path, capsys):
    """Refusing everything is not robustness: every valid file is read, text and JSON."""
    input_path = materialize(case, tmp_path) / case.input
    code, stdout, stderr = run_cli(capsys, "inspect", input_path)
    assert code == 0, stderr
    code, stdout, stderr = run_cli(capsys, "inspect", input_path, "--json")
    assert code == 0, stderr
    report = json.loads(stdout)
    assert report["file"] == input_path.name
    if "skins" not in json.dumps(report) or not report["skins"]:
        text = run_cli(capsys, "inspect", input_path)[1]
        assert "no skins" in text


def test_valid_cases_are_valid_for_khronos(tmp_path):
    """The corpus's claim: what it marks valid, the Khronos glTF-Validator accepts."""
    from conftest import validate_files

    paths = []
    for case in CASES:
        if case.valid and not any(isinstance(v, hc.Fifo) for v in case.files.values()):
            paths.append(materialize(case, tmp_path / case.name) / case.input)
    errors = {Path(r["file"]).parent.parent.parent.name: r.get("errors")
              for r in validate_files(paths)}
    assert all(n == 0 for n in errors.values()), {k: v for k, v in errors.items() if v}


def test_the_corpus_is_large_and_covers_every_category():
    categories = {c.category for c in CASES}
    assert {"glb", "json", "top", "index", "accessor", "data", "semantics", "graph", "uri", "yaml",
            "output", "input", "valid"} <= categories
    assert len(CASES) > 300
