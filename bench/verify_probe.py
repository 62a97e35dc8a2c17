"""Time and measure one `skellod verify` in a fresh process, so memory numbers are its own.

    python bench/verify_probe.py INPUT MANIFEST        # prints one JSON object

Vertex-frames are the input's skinned vertices times the frames played times the LODs measured:
each one is a vertex skinned for every LOD, its bones-alone and mesh-alone figures, and its
share of the surface correspondences followed. Peak RSS growth is measured as in
build_probe.py. The CPU time of matching each LOD to the input (the bind-pose correspondences)
is reported apart from that of playing, and so is that of skinning and measuring each chunk
of frames (what the speed goal is about), without reading, matching and sampling clips.
Measuring takes tens of milliseconds on the small samples, so verify runs RUNS times and each
time is the best of the runs (memory is that of all of them).
"""

from __future__ import annotations

import gc
import json
import sys
import time
from pathlib import Path

import build_probe

from skellod_cli import anim, verify
from skellod_cli.gltf_io import read

RUNS = 3


def timed_matching() -> list[float]:
    """Wrap verify's matching of LOD nodes so its CPU time can be told from playing's."""
    spent = [0.0]
    pair_node = verify.pair_node

    def timed(*args, **kwargs):
        start = time.process_time()
        try:
            return pair_node(*args, **kwargs)
        finally:
            spent[0] += time.process_time() - start

    verify.pair_node = timed
    return spent


def timed_measuring() -> list[float]:
    """Wrap verify's skinning and measuring of each chunk (rows and gathered vertices alike)."""
    spent, depth = [0.0], [0]

    def timed(function):
        def run(*args, **kwargs):
            start = time.process_time()
            depth[0] += 1
            try:
                return function(*args, **kwargs)
            finally:
                depth[0] -= 1
                if not depth[0]:  # posing inside a measure counts once
                    spent[0] += time.process_time() - start
        return run

    verify._Linear.measure = timed(verify._Linear.measure)
    verify._measure = timed(verify._measure)
    verify.NodePoser.pose = timed(verify.NodePoser.pose)
    return spent


def main(argv: list[str]) -> None:
    source, manifest = Path(argv[0]), Path(argv[1])
    matching = timed_matching()
    measuring = timed_measuring()
    doc = read(source)
    nodes = anim.skinned_nodes(doc)
    vertices = sum(int(verify.node_mesh_offsets(doc, n)[-1]) for n in nodes)
    gc.collect()
    before = build_probe.status_mb("VmRSS")
    exact = before is not None and build_probe.reset_peak()
    base = before if exact else build_probe.ru_maxrss_mb()
    best, runs = {}, []
    for _ in range(RUNS):
        matching[0] = measuring[0] = 0.0
        start, cpu = time.perf_counter(), time.process_time()
        report = verify.run(source, manifest)
        seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
        for key, value in (("seconds", seconds), ("cpu", cpu), ("matching", matching[0]),
                           ("playing", cpu - matching[0]), ("measuring", measuring[0])):
            best[key] = min(best.get(key, value), value)
        runs.append(measuring[0])
    peak = build_probe.status_mb("VmHWM") if exact else build_probe.ru_maxrss_mb()
    frames = sum(c["frames"] for c in report["lods"][0]["clips"])
    work = vertices * frames * len(report["lods"])
    print(json.dumps({
        "vertices": vertices, "frames": frames, "lods": len(report["lods"]), "runs": RUNS,
        "seconds": best["seconds"], "cpu_seconds": best["cpu"],
        "matching_cpu_seconds": best["matching"],
        "vertex_frames_per_s": work / best["seconds"],
        "vertex_frames_per_cpu_s": work / best["cpu"],
        "play_vertex_frames_per_cpu_s": work / max(best["playing"], 1e-9),
        "measure_cpu_seconds": best["measuring"], "measure_cpu_seconds_per_run": runs,
        "measure_vertex_frames_per_cpu_s": work / max(best["measuring"], 1e-9),
        "peak_rss_growth_mb": peak - base, "rss_method": "VmHWM" if exact else "ru_maxrss",
        "errors_rel": [lod["error_rel"] for lod in report["lods"]],
    }))


if __name__ == "__main__":
    main(sys.argv[1:])
