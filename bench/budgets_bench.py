"""Cost of error budgets in `skellod build`: a LOD given only `max_error`, against the same LOD
with the counts it chose given.

    python bench/budgets_bench.py         # a table
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from paths import SAMPLES

from skellod_cli import budgets, pipeline

CHARACTERS = [
    "Khronos_Fox_glb/Fox.glb",
    "Khronos_CesiumMan_glb/CesiumMan.glb",
    "Khronos_RiggedFigure_gltf/RiggedFigure.gltf",
    "humanoid/humanoid.glb",
]
BUDGET = 0.02
HEAD = "skellod: 1\ndefault_importance: 1\n"


def _build(path: Path, folder: Path, lods: str) -> tuple[pipeline.BuildResult, float, float]:
    side = folder / "bench.skellod.yaml"
    side.write_text(HEAD + "lods:\n" + lods)
    wall, cpu = time.perf_counter(), time.process_time()
    result = pipeline.build(path, pipeline.BuildOptions(out_dir=folder / "out", importance=side))
    return result, time.perf_counter() - wall, time.process_time() - cpu


def run(path: Path, folder: Path) -> dict:
    simplified = {}
    resolve = budgets.resolve

    def counting(*args, **kwargs):
        resolved = resolve(*args, **kwargs)
        simplified["plans"] = resolved.meshes.simplified if resolved.meshes else 0
        return resolved

    budgets.resolve = counting
    try:
        result, wall, cpu = _build(path, folder, f"  - max_error: {BUDGET}\n")
    finally:
        budgets.resolve = resolve
    lod = result.manifest["lods"][1]
    _, given_wall, given_cpu = _build(path, folder, f"  - bones: {lod['bones']}\n"
                                      f"    triangles: {lod['triangle_fraction']}\n")
    return {"character": path.name, "bones": f"{lod['bones']}/{result.manifest['lods'][0]['bones']}",
            "triangles": lod["triangle_fraction"], "error_rel": lod["error_rel"],
            "plans": simplified["plans"], "budget_cpu_s": round(cpu, 2),
            "budget_wall_s": round(wall, 2), "budgets_stage_s": round(result.timings["budgets"], 2),
            "given_cpu_s": round(given_cpu, 2), "given_wall_s": round(given_wall, 2)}


def bench_budgets() -> list[dict]:
    with tempfile.TemporaryDirectory(prefix="skellod-budgets-") as folder:
        return [run(SAMPLES / rel, Path(folder)) for rel in CHARACTERS if (SAMPLES / rel).exists()]


def print_rows(rows: list[dict]) -> None:
    header = ("character", "bones", "triangles", "error %", "rungs simplified", "CPU s",
              "wall s", "given: CPU s", "wall s")
    cells = [(r["character"], r["bones"], f"{r['triangles']:.3g}", f"{100 * r['error_rel']:.2f}",
              str(r["plans"]), f"{r['budget_cpu_s']:.1f}", f"{r['budget_wall_s']:.1f}",
              f"{r['given_cpu_s']:.1f}", f"{r['given_wall_s']:.1f}") for r in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(header)]
    for line in [header, *cells]:
        print("  " + "  ".join(v.ljust(w) for v, w in zip(line, widths)))
    print(f"  one LOD given only max_error: {BUDGET} (every joint importance 1), against the same "
          "LOD with the bones and\n  triangles it chose given; seconds of the whole build, "
          "measured in one process.")


if __name__ == "__main__":
    print_rows(bench_budgets())
