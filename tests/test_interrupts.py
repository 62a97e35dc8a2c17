"""Interrupted and failing writes leave nothing behind: no `*.tmp`, no half set of outputs.

In-process tests drive the writer's commit step precisely (a signal arriving between two
renames, a rename failing, an exception while data is written); subprocess tests send SIGINT
and SIGTERM to a real `skellod build` of a large generated character, at several moments and
at the moment its first output file appears.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import hostile_corpus as hc
import pytest

from skellod_cli.errors import UsageError, WriteError
from skellod_cli.gltf_io import atomic

SKELLOD = Path(sys.executable).with_name("skellod")


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir()} if folder.exists() else {}


# --- the writer, in-process ----------------------------------------------------------------------


def test_interrupt_between_renames_restores_every_target(tmp_path, monkeypatch):
    (tmp_path / "a.glb").write_bytes(b"old a")
    (tmp_path / "b.glb").write_bytes(b"old b")
    real_replace = os.replace
    calls = []

    def replace_then_interrupt(src, dst):
        real_replace(src, dst)
        calls.append(dst)
        if len(calls) == 1 and not str(src).endswith(".bak.tmp"):
            os.kill(os.getpid(), signal.SIGINT)  # held back until the commit step ends

    monkeypatch.setattr(atomic.os, "replace", replace_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        atomic.write_files([(tmp_path / "a.glb", b"new a"), (tmp_path / "b.glb", b"new b"),
                            (tmp_path / "c.json", b"new c")])
    assert _files(tmp_path) == {"a.glb": b"old a", "b.glb": b"old b"}


def test_sigterm_between_renames_leaves_no_new_file(tmp_path, monkeypatch):
    def as_interrupt(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, as_interrupt)
    real_replace = os.replace

    def replace_then_terminate(src, dst):
        real_replace(src, dst)
        os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(atomic.os, "replace", replace_then_terminate)
    try:
        with pytest.raises(KeyboardInterrupt):
            atomic.write_files([(tmp_path / "x.lod0.glb", b"0"), (tmp_path / "x.lod1.glb", b"1")])
    finally:
        signal.signal(signal.SIGTERM, old)
    assert _files(tmp_path) == {}


def test_a_failed_rename_undoes_the_earlier_ones(tmp_path, monkeypatch):
    (tmp_path / "a.glb").write_bytes(b"old a")
    real_replace = os.replace

    def fail_on_second(src, dst):
        if Path(dst).name == "b.glb":
            raise OSError(28, "No space left on device")
        real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "replace", fail_on_second)
    with pytest.raises(WriteError, match="No space left"):
        atomic.write_files([(tmp_path / "a.glb", b"new a"), (tmp_path / "b.glb", b"new b")])
    assert _files(tmp_path) == {"a.glb": b"old a"}


def test_an_interrupt_while_writing_data_removes_the_temporary_files(tmp_path, monkeypatch):
    class Exploding(bytes):
        """Bytes whose write is interrupted, as a Ctrl-C during a large write would be."""

    real_fdopen = os.fdopen
    written = []

    def fdopen(fd, mode):
        handle = real_fdopen(fd, mode)
        original = handle.write

        def write(data):
            written.append(len(data))
            if isinstance(data, Exploding):
                raise KeyboardInterrupt
            return original(data)

        handle.write = write
        return handle

    monkeypatch.setattr(atomic.os, "fdopen", fdopen)
    with pytest.raises(KeyboardInterrupt):
        atomic.write_files([(tmp_path / "a.glb", b"a"), (tmp_path / "b.glb", Exploding(b"b"))])
    assert written and _files(tmp_path) == {}


def test_existing_outputs_are_replaced_and_backups_removed(tmp_path):
    (tmp_path / "a.glb").write_bytes(b"old")
    atomic.write_files([(tmp_path / "a.glb", b"new"), (tmp_path / "m.json", b"{}")])
    assert _files(tmp_path) == {"a.glb": b"new", "m.json": b"{}"}


def test_an_input_is_never_an_output(tmp_path):
    asset = tmp_path / "a.bin"
    asset.write_bytes(b"input")
    (tmp_path / "link.bin").symlink_to("a.bin")
    for target in (asset, tmp_path / "link.bin", tmp_path / "." / "a.bin"):
        with pytest.raises(UsageError, match="overwrite an input"):
            atomic.write_files([(target, b"x")], inputs=[asset])
    assert asset.read_bytes() == b"input" and (tmp_path / "link.bin").is_symlink()


def test_a_folder_in_the_way_fails_before_anything_is_written(tmp_path):
    (tmp_path / "b.glb").mkdir()
    with pytest.raises(WriteError, match="folder"):
        atomic.write_files([(tmp_path / "a.glb", b"a"), (tmp_path / "b.glb", b"b")])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.glb"]


# --- a real build, interrupted -------------------------------------------------------------------


@pytest.fixture(scope="module")
def large_asset(tmp_path_factory) -> Path:
    """A 90 000-vertex character with two simplified LODs: a build of about a second."""
    folder = tmp_path_factory.mktemp("large")
    gltf, binary = hc.large_character(300)
    path = folder / "big.glb"
    path.write_bytes(hc.glb(gltf, binary))
    (folder / "big.skellod.yaml").write_text(
        "skellod: 1\nimportance:\n  Hips: 3\n  Spine: 2\n  Head: 1\nlods:\n"
        "  - bones: 2\n    triangles: 0.5\n  - bones: 1\n    triangles: 0.25\n")
    return path


def _check_outcome(out: Path, code: int, signum: int) -> str:
    """No temporary file and never a partial set: all outputs, or none.

    A handled interrupt (exit 130) must leave nothing. A complete set comes with exit 0, or
    with death by the signal's default action (-signum): Python restores the default handlers
    while the interpreter shuts down, so that only happens after the command has finished.
    """
    names = sorted(p.name for p in out.iterdir()) if out.exists() else []
    assert not [n for n in names if n.endswith(".tmp")], names
    if not names:
        assert code != 0, "exit 0 without outputs"
        assert code in (130, -signum), code
        return "interrupted"
    manifest = json.loads((out / "big.skellod.json").read_text())
    expected = {lod["file"] for lod in manifest["lods"]} | {manifest["chain_file"],
                                                              "big.skellod.json"}
    assert set(names) == expected, f"partial outputs {names} (exit {code})"
    assert code in (0, -signum), f"exit {code} after writing every output"
    return "finished"


def _timed(command: list[str]) -> float:
    began = time.monotonic()
    subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True,
                   timeout=120)
    return time.monotonic() - began


def _build(asset: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen([str(SKELLOD), "build", str(asset), "-o", str(out), "--chain"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_interrupted_build_leaves_nothing(large_asset, tmp_path, signum):
    # aim inside the build on this machine, whatever its load: after start-up, before the end
    start = _timed([str(SKELLOD), "--version"])
    whole = _timed([str(SKELLOD), "build", str(large_asset), "-o", str(tmp_path / "whole"),
                    "--chain"])
    span = max(whole - start, 0.05)
    outcomes = []
    for k, delay in enumerate(start * 1.5 + f * span for f in (0.2, 0.45, 0.7)):
        out = tmp_path / f"out{k}"
        proc = _build(large_asset, out)
        time.sleep(delay)
        proc.send_signal(signum)
        proc.communicate(timeout=60)
        outcomes.append(_check_outcome(out, proc.returncode, signum))
    # aimed at the write itself: the signal goes as soon as the first output file appears
    out = tmp_path / "out-write"
    proc = _build(large_asset, out)
    deadline = time.monotonic() + 30
    while proc.poll() is None and time.monotonic() < deadline:
        if out.exists() and any(out.iterdir()):
            proc.send_signal(signum)
            break
        time.sleep(0.0005)
    proc.communicate(timeout=60)
    outcomes.append(_check_outcome(out, proc.returncode, signum))
    assert "interrupted" in outcomes, outcomes  # the timing really did hit a running build
