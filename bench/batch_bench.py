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


# runs the command line in this process, then reports its own and its workers' peak memory
PROBE = """
import json, resource, sys
from skellod_cli.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
usage = {"self": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
         "workers": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}
print(json.dumps(usage), file=sys.stderr)
"""


def run_probe(*args: str) -> tuple[float, dict]:
    """One fresh process running `skellod ARGS`: wall seconds and peak RSS in MB, of the
    process itself and of its largest worker process (0 without workers)."""
    started = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True, text=True,
                          timeout=1800)
    seconds = time.perf_counter() - started
    lines = proc.stderr.strip().splitlines()
    try:
        usage = json.loads(lines[-1])
    except (IndexError, ValueError):
        raise RuntimeError(lines[-1] if lines else f"exit code {proc.returncode}") from None
    return seconds, {k: v / 1024 for k, v in usage.items()}  # ru_maxrss is in KiB on Linux


def run_batch(lib: Path, out: Path, *args: str) -> dict:
    """One `skellod batch` process: wall seconds, the report's summary, and the peak memory
    of the largest build process (the batch process's own when it built in-process)."""
    report = out.parent / f"{out.name}-report.json"
    seconds, rss = run_probe("batch", str(lib), "-o", str(out), "--quiet", "--report",
                             str(report), *args)
    if not report.exists():
        raise RuntimeError("no report written")
    summary = json.loads(report.read_text())["summary"]
    return {**summary, "seconds": seconds, "peak_rss_mb": rss["workers"] or rss["self"]}


def bench_batch(characters: list[Path], tmp: Path,
                write_sidecar: Callable[[Path, Path], None]) -> tuple[list[dict], float]:
    """The batch runs, and the largest peak RSS of a single `skellod build` of one character
    in its own process (the bound a batch worker should stay within)."""
    lib = make_library(characters, tmp, write_sidecar)
    rows = [{"run": "-j 1, first build", **run_batch(lib, tmp / "out1", "-j", "1")},
            {"run": "-j 2, first build", **run_batch(lib, tmp / "out2", "-j", "2")},
            {"run": "-j 2, unchanged rerun", **run_batch(lib, tmp / "out2", "-j", "2")}]
    sidecar = next(lib.rglob("*.skellod.yaml"))
    sidecar.write_text(sidecar.read_text() + "# edited\n")
    rows.append({"run": "-j 2, one sidecar edited", **run_batch(lib, tmp / "out2", "-j", "2")})
    single = max(run_probe("build", str(p), "-o", str(tmp / "single"))[1]["self"]
                 for p in sorted(lib.rglob("*")) if p.suffix in (".glb", ".gltf"))
    return rows, single
