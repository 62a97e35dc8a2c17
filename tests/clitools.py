"""Running the `skellod` command in-process, as a user would, capturing what it prints."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import pytest

from skellod_cli.cli import main


@dataclass
class Run:
    code: int
    out: str
    err: str


def skellod(capsys, *args) -> Run:
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main([str(a) for a in args])
    captured = capsys.readouterr()
    return Run(int(exit_info.value.code or 0), captured.out, captured.err)


def digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def assert_clean_failure(run: Run, code: int, *words: str) -> None:
    """One `skellod: error:` line (plus an optional hint), the exit code, no traceback."""
    assert run.code == code, (run.code, run.err)
    assert "Traceback" not in run.err
    lines = [ln for ln in run.err.splitlines() if ln and not ln.startswith(("hint:", "skellod: warning:"))]
    assert lines and all(ln.startswith("skellod: error: ") for ln in lines), run.err
    for w in words:
        assert w in run.err, (w, run.err)
