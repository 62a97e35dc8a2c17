"""Section 5 of `make bench`: `skellod batch` over a library made of every sample character.

Each sample folder becomes a rig-family folder of the library with a sidecar per character;
every run is a fresh `skellod batch` process, as a build system would start it.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path


def make_library(characters: list[Path], folder: Path, write_sidecar: Callable[[Path, Path], None]
                 ) -> Path:
    """Copies each character's sample folder (with its buffers and images) below `folder`."""
    lib = folder / "library"
    for path in characters:
        family = lib / path.parent.name
        if not family.exists():
            shutil.copytree(path.parent, family, ignore=shutil.ignore_patterns("out"))
        for stale in family.glob("*.skellod.yaml"):
            stale.unlink()
    for path in characters:
        copy = lib / path.parent.name / path.name
        write_sidecar(copy, copy.with_name(copy.stem + ".skellod.yaml"))
    return lib


def run_batch(lib: Path, out: Path, *args: str) -> dict:
    """One `skellod batch` process: wall seconds and the report's summary."""
    report = out.parent / f"{out.name}-report.json"
    started = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "skellod_cli", "batch", str(lib), "-o", str(out),
                           "--quiet", "--report", str(report), *args],
                          capture_output=True, text=True, timeout=1800)
    seconds = time.perf_counter() - started
    if proc.returncode not in (0, 1) or not report.exists():
        lines = proc.stderr.strip().splitlines()
        raise RuntimeError(lines[-1] if lines else f"exit code {proc.returncode}")
    return {**json.loads(report.read_text())["summary"], "seconds": seconds}


def bench_batch(characters: list[Path], tmp: Path,
                write_sidecar: Callable[[Path, Path], None]) -> list[dict]:
    lib = make_library(characters, tmp, write_sidecar)
    rows = [{"run": "-j 1, first build", **run_batch(lib, tmp / "out1", "-j", "1")},
            {"run": "-j 2, first build", **run_batch(lib, tmp / "out2", "-j", "2")},
            {"run": "-j 2, unchanged rerun", **run_batch(lib, tmp / "out2", "-j", "2")}]
    sidecar = next(lib.rglob("*.skellod.yaml"))
    sidecar.write_text(sidecar.read_text() + "# edited\n")
    rows.append({"run": "-j 2, one sidecar edited", **run_batch(lib, tmp / "out2", "-j", "2")})
    return rows
