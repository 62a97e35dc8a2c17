"""`skellod analyze`: the speed of the greedy removal order on the sample characters and on
the sample humanoid scaled to about 30,000 vertices and 1,500 frames, and its quality: the
deviation `verify` measures of LODs at 50 % and 25 % of the bones built from analyze's sidecar,
against those built from init's and against the best sub-skeletons of those sizes a beam
search finds.

    python bench/analyze_bench.py         # the tables
"""

from __future__ import annotations

import re
import tempfile
import time
from pathlib import Path

import numpy as np
from paths import SAMPLES

from skellod_cli import analyze, character, init, pipeline, verify
from skellod_cli import skeleton as skeleton_mod
from skellod_cli.gltf_io import read
from skellod_cli.ops import mirror, removal

CHARACTERS = [
    "humanoid/humanoid.glb",
    "ThreeJS_RobotExpressive/RobotExpressive.glb",
    "Khronos_Fox_glb/Fox.glb",
    "Khronos_CesiumMan_glb/CesiumMan.glb",
    "SharpGLTF_InfiniteSkinnedTentacle/InfiniteSkinnedTentacle.glb",
]
SCALED_VERTICES = 30_000
SCALED_FRAMES = 1_500
# Quality: the animated characters, and the cuts compared (bones, max_influences).
QUALITY_CHARACTERS = CHARACTERS[:4] + ["Kenney_MiniCharacter_FemaleA/character-female-a.glb"]
CUTS = (("50%", 4), ("25%", 4))
GOAL_RATIO = 0.7  # analyze's deviation at most this times init's, at every cut
# The characters whose cuts are also searched for the best sub-skeleton (up to a minute each).
BOUND_CHARACTERS = QUALITY_CHARACTERS
BEAM_WIDTH = 6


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
                               points=(surf.points[None] + jitter).reshape(-1, *surf.points.shape[1:]),
                               groups=np.tile(surf.groups, copies), fold_parents=surf.fold_parents)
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


def with_lods(text: str, cuts=CUTS) -> str:
    """A sidecar's text with its `lods:` replaced by one LOD per cut."""
    head = re.split(r"^lods:", text, flags=re.M)[0].rstrip("\n")
    return head + "\nlods:\n" + "".join(f"  - bones: \"{b}\"\n    max_influences: {m}\n"
                                         for b, m in cuts)


def lod_errors(path: Path, sidecar: Path, out: Path) -> list[tuple[int, float]]:
    """(bones, error_rel) of each LOD but LOD0 built from `sidecar`, as verify measures it."""
    pipeline.build(path, pipeline.BuildOptions(out_dir=out, importance=sidecar))
    report = verify.run(path, out / f"{path.stem}.skellod.json")
    return [(lod["bones"], lod["error_rel"]) for lod in report["lods"][1:]]


def quality(path: Path) -> dict:
    """analyze's and init's LOD deviations at each cut, and their ratio."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        row = {"character": path.name}
        for kind in ("init", "analyze"):
            sidecar = tmp / f"{kind}.yaml"
            start = time.perf_counter()
            if kind == "init":
                init.init(path, init.InitOptions(out=sidecar))
            else:
                analyze.analyze(path, analyze.AnalyzeOptions(out=sidecar))
            row[f"{kind}_s"] = round(time.perf_counter() - start, 3)
            sidecar.write_text(with_lods(sidecar.read_text()))
            row[kind] = lod_errors(path, sidecar, tmp / kind)
        row["ratio"] = [a / i if i > 0 else 1.0 for (_, a), (_, i) in zip(row["analyze"], row["init"])]
        return row


def search_bound(path: Path, sizes: list[int], width: int = BEAM_WIDTH) -> dict[int, float]:
    """The smallest LOD deviation (fraction of the size, max_influences 4) a beam search finds
    among sub-skeletons of each of `sizes` joints, any order aside: from the roots, the best
    `width` kept sets of each size are extended by one joint, or both sides of a pair, at a time.
    """
    doc = read(path)
    sk = skeleton_mod.from_gltf(doc.json, doc.name)
    pairs = character.mirror_pairs(doc, sk)
    partner = mirror.partners(pairs, len(sk))
    clips = list(range(len(doc.json.get("animations", []))))
    surf, size = analyze.surface(doc, sk, clips, 30.0)
    pinned = analyze.skin_roots(sk)

    def error(kept: np.ndarray) -> float:
        return float(removal.lod_deviation(surf, sk.parents, pinned, kept, 4).max(initial=0.0))

    def grown(kept: np.ndarray):
        for j in np.flatnonzero(~kept & (sk.parents >= 0)):
            if not kept[sk.parents[j]]:
                continue
            side = partner[j]
            if side < 0 or (j < side and kept[sk.parents[side]]):
                more = kept.copy()
                more[[j] if side < 0 else [j, side]] = True
                yield more

    best: dict[int, float] = {}
    frontier = [sk.parents < 0]
    while frontier:
        found = {m.tobytes(): m for kept in frontier for m in grown(kept)
                 if m.sum() <= max(sizes)}
        scored = sorted((error(m), key) for key, m in found.items())
        frontier, per_size = [], {}
        for e, key in scored:
            m = found[key]
            k = int(m.sum())
            best[k] = min(best.get(k, np.inf), e)
            per_size[k] = per_size.get(k, 0) + 1
            if per_size[k] <= width:
                frontier.append(m)
    return {k: best.get(k, np.inf) / (size or 1.0) for k in sizes}


def bench_quality(bound: bool = True) -> list[dict]:
    rows = [quality(SAMPLES / rel) for rel in QUALITY_CHARACTERS if (SAMPLES / rel).exists()]
    for row, rel in zip(rows, QUALITY_CHARACTERS):
        if bound and rel in BOUND_CHARACTERS:
            kept = [bones for bones, _ in row["analyze"]]
            found = search_bound(SAMPLES / rel, kept)
            row["search"] = [found[k] for k in kept]
    return rows


def print_quality(rows: list[dict]) -> None:
    cuts = "  ".join(f"{b + ' bones':>32}" for b, _ in CUTS)
    print(f"  {'character':<26} {cuts}")
    print(f"  {'':<26} " + "  ".join(f"{'kept':>8} {'init':>7} {'analyze':>7} {'ratio':>6}"
                                     for _ in CUTS) + f"   (goal: ratio <= {GOAL_RATIO}; search:"
          " the best sub-skeleton of analyze's sizes a beam search finds)")
    for r in rows:
        # bones kept by init's and analyze's cut: a cut rounds down to a mirror-pair boundary
        cells = [f"{f'{bi}/{ba}':>8} {100 * i:>6.2f}% {100 * a:>6.2f}% {ratio:>6.2f}"
                 for (bi, i), (ba, a), ratio in zip(r["init"], r["analyze"], r["ratio"])]
        bound = ("   search: " + ", ".join(f"{100 * b:.2f}%" for b in r["search"])
                 if "search" in r else "")
        print(f"  {r['character']:<26} " + "  ".join(cells) + bound)


def print_rows(rows: list[dict]) -> None:
    print(f"  {'character':<34} {'joints':>6} {'vertices':>8} {'frames':>6} {'steps':>5} "
          f"{'sample s':>8} {'remove s':>8}")
    for r in rows:
        print(f"  {r['character']:<34} {r['joints']:>6} {r['vertices']:>8} {r['frames']:>6} "
              f"{r['steps']:>5} {r['sample_s']:>8.2f} {r['remove_s']:>8.2f}")


if __name__ == "__main__":
    print_rows(bench_analyze())
    print_quality(bench_quality())
