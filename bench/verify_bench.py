"""The verify section of `make bench`: how fast `verify` plays and measures LODs, and its memory.

Each character is built with LODs (all bones, half the triangles), (all bones, a quarter),
(half the bones, half the triangles), then verified over every clip at 30 frames per second in
a fresh process (verify_probe.py).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from paths import BENCH, SAMPLES

from skellod_cli import pipeline

CHARACTERS = (
    SAMPLES / "Khronos_CesiumMan_glb" / "CesiumMan.glb",
    SAMPLES / "ThreeJS_RobotExpressive" / "RobotExpressive.glb",
    SAMPLES / "SharpGLTF_InfiniteSkinnedTentacle" / "InfiniteSkinnedTentacle.glb",
    SAMPLES / "Khronos_Fox_glb" / "Fox.glb",
    SAMPLES / "humanoid" / "humanoid.glb",
)
LODS = (("100%", 0.5), ("100%", 0.25), ("50%", 0.5))
GOAL = 50e6  # vertex-frames per second on one core


def bench_verify(tmp: Path) -> list[dict]:
    """One row per character: its verify run's size, time, throughput and memory."""
    rows = []
    for path in CHARACTERS:
        row: dict = {"character": path.name}
        try:
            out = tmp / path.stem
            out.mkdir(parents=True, exist_ok=True)
            sidecar = out / f"{path.stem}.skellod.yaml"
            sidecar.write_text("skellod: 1\ndefault_importance: 1\nlods:\n" + "".join(
                f'  - bones: "{b}"\n    triangles: {t}\n' for b, t in LODS))
            pipeline.build(path, pipeline.BuildOptions(out_dir=out, importance=sidecar))
            proc = subprocess.run([sys.executable, str(BENCH / "verify_probe.py"), str(path),
                                   str(out / f"{path.stem}.skellod.json")],
                                  capture_output=True, text=True, timeout=900)
            if proc.returncode != 0:
                lines = (proc.stderr or proc.stdout).strip().splitlines()
                raise RuntimeError(lines[-1] if lines else f"exit code {proc.returncode}")
            row.update(json.loads(proc.stdout.strip().splitlines()[-1]))
        except Exception as exc:  # noqa: BLE001 - one character failing is a row, not a crash
            row["notes"] = [f"{type(exc).__name__}: {exc}"]
        rows.append(row)
    return rows


def print_verify(rows: list[dict]) -> None:
    from run import Column, heading, num, print_notes, table
    from verify_probe import RUNS

    heading("verify (every clip at 30 fps, LOD0 plus LODs "
            + ", ".join(f"{b} bones/{t} triangles" for b, t in LODS)
            + "; each character in its own process, one BLAS thread)")
    print(table([
        Column("character", lambda r: r["character"]),
        Column("vertices", lambda r: str(r.get("vertices", "-"))),
        Column("frames", lambda r: str(r.get("frames", "-"))),
        Column("LODs", lambda r: str(r.get("lods", "-"))),
        Column("seconds", lambda r: num(r.get("seconds"), ".2f")),
        Column("cpu s", lambda r: num(r.get("cpu_seconds"), ".2f")),
        Column("M vertex-frames/s", lambda r: num(_m(r.get("vertex_frames_per_s")), ".1f")),
        Column("per cpu s", lambda r: num(_m(r.get("vertex_frames_per_cpu_s")), ".1f")),
        Column("matching cpu s", lambda r: num(r.get("matching_cpu_seconds"), ".2f")),
        Column("playing: per cpu s", lambda r: num(_m(r.get("play_vertex_frames_per_cpu_s")),
                                                   ".1f")),
        Column("measuring: per cpu s",
               lambda r: num(_m(r.get("measure_vertex_frames_per_cpu_s")), ".1f")),
        Column("peak RSS +MB", lambda r: num(r.get("peak_rss_growth_mb"), ".1f")),
    ], rows))
    print(f"  vertex-frames: skinned input vertices x frames x LODs (goal {GOAL / 1e6:.0f} M/s "
          "on one core for skinning plus deviation), in millions; seconds include matching\n"
          "  every LOD to the input (its bind-pose correspondences), which 'playing' leaves out;"
          " 'measuring' is skinning plus\n  deviation alone (the products over joint matrices, "
          "and posing morphing meshes), without reading files or sampling clips;\n"
          f"  each time is the best of {RUNS} runs of verify (measuring takes tens of ms on "
          "these samples).")
    print_notes(rows)


def _m(value):
    return None if value is None else value / 1e6
