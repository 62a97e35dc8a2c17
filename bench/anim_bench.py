"""Playback speed of the animation player: frames per second of sampling, world matrices and
skinning every mesh of a character, batched over all frames at once.

    python bench/anim_bench.py            # a table, largest character first
"""

from __future__ import annotations

import time

import numpy as np
from paths import SAMPLES

from skellod_cli import anim
from skellod_cli.gltf_io import read

CHARACTERS = [
    "SharpGLTF_InfiniteSkinnedTentacle/InfiniteSkinnedTentacle.glb",  # 924 nodes, 84 skins
    "ThreeJS_RobotExpressive/RobotExpressive.glb",                    # 19 primitives, morphs
    "Khronos_CesiumMan_glb/CesiumMan.glb",
]
FRAMES = 300
REPEATS = 3


def play(doc, times: np.ndarray) -> int:
    """Sample clip 0 at `times`, compose world matrices, skin or place every mesh; vertex count."""
    pose = anim.sample_locals(doc, 0 if doc.json.get("animations") else None, times)
    world = anim.world_matrices(doc, pose)
    vertices = 0
    for n, node in enumerate(doc.json.get("nodes", [])):
        if "mesh" in node:
            vertices += sum(p.shape[1] for p in anim.skinned_positions(doc, n, pose, world))
    return vertices


def bench_playback(frames: int = FRAMES, repeats: int = REPEATS) -> list[dict]:
    """Rows {character, frames, vertices, seconds, fps}; seconds is the best of `repeats` runs."""
    rows = []
    for rel in CHARACTERS:
        path = SAMPLES / rel
        if not path.exists():
            continue
        doc = read(path)
        duration = anim.clip_duration(doc, 0) if doc.json.get("animations") else 0.0
        times = np.linspace(0.0, duration, frames)
        vertices = play(doc, times[:2])  # decodes and caches the accessors once
        best = float("inf")
        for _ in range(repeats):
            start = time.perf_counter()
            play(doc, times)
            best = min(best, time.perf_counter() - start)
        rows.append({"character": path.name, "frames": frames, "vertices": vertices,
                     "seconds": round(best, 4), "fps": round(frames / best, 1)})
    return rows


def main() -> None:
    rows = bench_playback()
    print(f"{'character':<32} {'frames':>6} {'vertices':>8} {'seconds':>8} {'fps':>9}")
    for r in rows:
        print(f"{r['character']:<32} {r['frames']:>6} {r['vertices']:>8} {r['seconds']:>8.3f} "
              f"{r['fps']:>9.1f}")


if __name__ == "__main__":
    main()
