"""Speed of `skellod analyze`: the greedy removal order on the sample characters, and on the
sample humanoid scaled to about 30,000 vertices and 1,500 frames.

    python bench/analyze_bench.py         # a table
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from skellod_cli import analyze, character
from skellod_cli import skeleton as skeleton_mod
from skellod_cli.gltf_io import read
from skellod_cli.ops import removal

SAMPLES = Path(__file__).resolve().parent.parent / "sample_assets"
CHARACTERS = [
    "humanoid/humanoid.glb",
    "ThreeJS_RobotExpressive/RobotExpressive.glb",
    "Khronos_Fox_glb/Fox.glb",
    "Khronos_CesiumMan_glb/CesiumMan.glb",
    "SharpGLTF_InfiniteSkinnedTentacle/InfiniteSkinnedTentacle.glb",
]
SCALED_VERTICES = 30_000
SCALED_FRAMES = 1_500


def run(path: Path, fps: float, copies: int = 1, frames: int | None = None) -> dict:
    """Sample and remove; `copies` repeats the vertices and `frames` resamples the clips so the
    one humanoid stands for a denser, longer one."""
    doc = read(path)
    sk = skeleton_mod.from_gltf(doc.json, doc.name)
    pairs = character.mirror_pairs(doc, sk)
    clips = list(range(len(doc.json.get("animations", []))))
    start = time.perf_counter()
    surf, size = analyze.surface(doc, sk, clips, fps)
    sampled = time.perf_counter() - start
    if copies > 1 or frames:
        rng = np.random.default_rng(0)
        pick = np.linspace(0, len(surf.skin) - 1, frames or len(surf.skin)).astype(np.int64)
        jitter = rng.normal(scale=1e-3 * size, size=(copies,) + surf.points.shape[:1] + (1, 3))
        surf = removal.Surface(skin=surf.skin[pick], joints=np.tile(surf.joints, (copies, 1)),
                               weights=np.tile(surf.weights, (copies, 1)),
                               points=(surf.points[None] + jitter).reshape(-1, *surf.points.shape[1:]))
    start = time.perf_counter()
    result = removal.greedy(sk.parents, analyze.skin_roots(sk), pairs, surf,
                            analyze.tie_rank(sk, pairs), quantum=size * 1e-6)
    removed = time.perf_counter() - start
    return {"character": path.name + (f" x{copies}" if copies > 1 else ""), "joints": len(sk),
            "vertices": len(surf.joints), "frames": len(surf.skin), "steps": len(result.steps),
            "sample_s": round(sampled, 3), "remove_s": round(removed, 3)}


def bench_analyze() -> list[dict]:
    rows = [run(SAMPLES / rel, 30.0) for rel in CHARACTERS if (SAMPLES / rel).exists()]
    humanoid = SAMPLES / CHARACTERS[0]
    base = read(humanoid)
    sk = skeleton_mod.from_gltf(base.json, base.name)
    surf, _ = analyze.surface(base, sk, [0], 1.0)
    copies = max(1, round(SCALED_VERTICES / len(surf.joints)))
    rows.append(run(humanoid, 30.0, copies=copies, frames=SCALED_FRAMES))
    return rows


def print_rows(rows: list[dict]) -> None:
    print(f"  {'character':<34} {'joints':>6} {'vertices':>8} {'frames':>6} {'steps':>5} "
          f"{'sample s':>8} {'remove s':>8}")
    for r in rows:
        print(f"  {r['character']:<34} {r['joints']:>6} {r['vertices']:>8} {r['frames']:>6} "
              f"{r['steps']:>5} {r['sample_s']:>8.2f} {r['remove_s']:>8.2f}")


if __name__ == "__main__":
    print_rows(bench_analyze())
