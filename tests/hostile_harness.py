"""Running `skellod` in-process on hostile input: a timeout, an audit of every file opened,
and snapshots of folders to show that nothing was written or left behind."""

from __future__ import annotations

import contextlib
import hashlib
import os
import signal
import sys
from pathlib import Path

import pytest

from skellod_cli import cli as cli_mod
from skellod_cli.cli import main

TIMEOUT = 20  # seconds a command may take before the test calls it a hang

# --- watching what is opened -------------------------------------------------------------------

_WATCH: dict = {"roots": (), "hits": []}


def _audit(event: str, args: tuple) -> None:
    if event != "open" or not _WATCH["roots"] or isinstance(args[0], int):
        return
    try:
        path = os.path.abspath(os.fsdecode(args[0]))
    except (TypeError, ValueError):
        return
    for root in _WATCH["roots"]:
        if path == root or path.startswith(root + os.sep):
            _WATCH["hits"].append(path)


sys.addaudithook(_audit)  # cannot be removed; costs nothing while no roots are watched


@contextlib.contextmanager
def watching(*roots: Path):
    """Record every open() of a path under `roots` while the block runs."""
    _WATCH["roots"] = tuple(os.path.abspath(r) for r in roots)
    _WATCH["hits"] = []
    try:
        yield _WATCH["hits"]
    finally:
        _WATCH["roots"] = ()


class Hang(BaseException):
    """Raised by the alarm: a BaseException, so the CLI's catch-all cannot swallow it."""


def _alarm(signum, frame):
    raise Hang(f"no result after {TIMEOUT} s")


def run_cli(capsys, *args) -> tuple[int, str, str]:
    """Run `skellod ARGS` in-process: (exit code, stdout, stderr)."""
    cli_mod._State.debug = False  # an earlier --debug run in this process must not leak in
    capsys.readouterr()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, TIMEOUT)
    try:
        with pytest.raises(SystemExit) as exit_info:
            main([str(a) for a in args])
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    captured = capsys.readouterr()
    return int(exit_info.value.code or 0), captured.out, captured.err


def snapshot(folder: Path) -> dict:
    """Every entry below `folder`: file digests, link targets, pipes and folders."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in dirnames + filenames:
            path = Path(dirpath) / name
            rel = str(path.relative_to(folder))
            st = path.lstat()
            if path.is_symlink():
                out[rel] = ("link", os.readlink(path))
            elif path.is_dir():
                out[rel] = ("dir",)
            elif path.is_fifo():
                out[rel] = ("fifo",)
            else:
                out[rel] = ("file", hashlib.sha256(path.read_bytes()).hexdigest(), st.st_size)
    return out


def leftovers(tmp: Path) -> list[str]:
    return [str(p) for p in tmp.rglob("*.tmp")]


