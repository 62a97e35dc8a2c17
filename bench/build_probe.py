"""Time and measure one `skellod build` in a fresh process, so memory numbers are its own.

    python bench/build_probe.py INPUT SIDECAR OUT_DIR REPEATS [notrace]   # prints one JSON object

Time is reported as wall seconds and as the process's CPU seconds (all threads), which a
machine shared with other work disturbs less. Memory is reported two ways. Peak RSS growth: the process's peak resident set during the first
build minus its resident set just before it, which counts everything the build touches,
native libraries included (Linux: the peak is reset through /proc/self/clear_refs and read as
VmHWM; elsewhere it falls back to ru_maxrss, whose peak may predate the build). Traced peak:
tracemalloc's peak during a separate build (Python objects and numpy arrays, not native
allocations); `notrace` skips it (tracemalloc slows a big build several times over).
"""

from __future__ import annotations

import gc
import json
import resource
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

from skellod_cli import pipeline
from skellod_cli.ops import simplify

STATUS = Path("/proc/self/status")


def status_mb(field: str) -> float | None:
    """A memory line of /proc/self/status (VmRSS, VmHWM) in MiB, or None where there is none."""
    try:
        for line in STATUS.read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def reset_peak() -> bool:
    """Set the peak resident set (VmHWM) to the current one; False where Linux does not allow it."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def ru_maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: kilobytes


def cpu_seconds() -> float:
    """CPU time of this process so far (all its threads, user and system)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def build_once(options: pipeline.BuildOptions, source: Path, cpu: list | None = None) -> float:
    """Wall seconds of one build; its CPU seconds are appended to `cpu` when given."""
    start, start_cpu = time.perf_counter(), cpu_seconds()
    pipeline.build(source, options)
    if cpu is not None:
        cpu.append(cpu_seconds() - start_cpu)
    return time.perf_counter() - start


def first_build(options: pipeline.BuildOptions, source: Path) -> dict:
    """The first build's time and how far it raised the resident set."""
    gc.collect()
    before = status_mb("VmRSS")
    exact = before is not None and reset_peak()
    base = before if exact else ru_maxrss_mb()
    cpu: list[float] = []
    seconds = build_once(options, source, cpu)
    peak = status_mb("VmHWM") if exact else ru_maxrss_mb()
    return {"first_seconds": seconds, "first_cpu_seconds": cpu[0], "rss_before_mb": base,
            "peak_rss_mb": peak, "peak_rss_growth_mb": peak - base,
            "rss_method": "VmHWM" if exact else "ru_maxrss"}


def main(argv: list[str]) -> None:
    source, sidecar, out_dir, repeats = Path(argv[0]), Path(argv[1]), Path(argv[2]), int(argv[3])
    options = pipeline.BuildOptions(out_dir=out_dir, importance=sidecar, chain=True)
    try:
        simplify.load_meshoptimizer()  # load the native library before measuring
    except ImportError:
        pass  # the build falls back to fast-simplification and says so itself
    result = first_build(options, source)
    # later runs are warm (caches, page faults): their median is the steady build time
    cpu: list[float] = []
    seconds = [build_once(options, source, cpu) for _ in range(repeats)]
    result["seconds"] = statistics.median(seconds) if seconds else result["first_seconds"]
    result["all_seconds"] = [result["first_seconds"], *seconds]
    result["all_cpu_seconds"] = [result["first_cpu_seconds"], *cpu]
    if "notrace" not in argv[4:]:
        tracemalloc.start()
        build_once(options, source)
        result["traced_peak_mb"] = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    print(json.dumps(result))


if __name__ == "__main__":
    main(sys.argv[1:])
