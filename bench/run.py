"""`make bench`: speed and quality of skellod on the sample characters, as plain-text tables.

    python bench/run.py                 # every section, a few minutes on two cores
    python bench/run.py --quick         # fewer repeats and poses
    python bench/run.py --json FILE     # also save every number

Sections: 1 reading (skellod against pygltflib), 2 build time and memory, 3 animation playback,
4 mesh simplification against gltfpack (npm, pinned in package.json): the deviation of each
simplified character from the original, both posed by skellod's player at several times,
5 bytes per LOD file against the input, 6 how build's memory and time grow with the size of a
synthetic character, verify: verify speed (vertex-frames per second of skinning and the error
model) and memory, analyze: sampling the clips, the greedy removal order and the deviation of LODs from analyze's
sidecar against init's at 50 % and 25 % of the bones, batch: `skellod
batch` over every sample character with one and two workers, and reruns, budgets: build with
a LOD given only `max_error`, against the same counts given.
The characters are read in place from sample_assets/; everything written goes to a
temporary folder.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import platform
import statistics
import struct
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import analyze_bench
import anim_bench
import batch_bench
import big_character
import budgets_bench
import numpy as np
import surface
import verify_bench
from paths import BENCH, REPO, SAMPLES

from skellod_cli import anim, pipeline, verify
from skellod_cli import skeleton as skeleton_mod
from skellod_cli.gltf_io import Document, read

GLTFPACK = REPO / "node_modules" / ".bin" / "gltfpack"

# Section 2: the LODs every character is built with (bones, triangle fraction, influences).
BUILD_LODS = (("50%", 0.5, 4), ("25%", 0.25, 2))

# Section 4: the animated characters with a few hundred triangles or more, and the fractions.
SIMPLIFY_CHARACTERS = (
    SAMPLES / "Khronos_CesiumMan_glb" / "CesiumMan.glb",
    SAMPLES / "Khronos_Fox_glb" / "Fox.glb",
    SAMPLES / "Khronos_RiggedFigure_gltf" / "RiggedFigure.gltf",
    SAMPLES / "ThreeJS_RobotExpressive" / "RobotExpressive.glb",
    SAMPLES / "Kenney_MiniCharacter_FemaleA" / "character-female-a.glb",
    SAMPLES / "Greenman_raylib" / "greenman.glb",
    SAMPLES / "SharpGLTF_InfiniteSkinnedTentacle" / "InfiniteSkinnedTentacle.glb",
    SAMPLES / "humanoid" / "humanoid.glb",
)
RATIOS = (0.5, 0.25)
BACKENDS = ("almeshopt", "meshoptimizer", "fast-simplification")  # the first sets the count
SHORT = {"almeshopt": "al", "meshoptimizer": "mo", "fast-simplification": "fs", "gltfpack": "gp"}
GOAL_WORST, GOAL_MEDIAN = 1.1, 0.8  # skellod max error / gltfpack's: on every character, median
# -noq keeps plain float attributes; -kn keeps named nodes; -ac keeps animations without motion
# (dropping them would shift the clip indices); -af 0 keeps the original key frames instead of
# resampling at 30 Hz, which would move the poses rather than the surface.
GLTFPACK_FLAGS = ("-noq", "-kn", "-ac", "-af", "0")
# gltfpack stops simplifying at its error cap (-se, default 0.01), often far above the triangle
# count asked for, while skellod's simplifier has no cap. To compare at the same count, the
# smallest cap that lets gltfpack reach the count is searched for: an uncapped gltfpack goes far
# below the count on some characters by deleting whole small primitives.
ERROR_CAPS = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)
COUNT_TOLERANCE = 0.02   # gltfpack's triangle count counts as matched within 2 % of skellod's
BISECTIONS = 4           # runs refining the cap between one that stops short and one past it

# Section 6: synthetic characters of these many triangles (bench/big_character.py), and goals:
# the largest one's peak resident set under PEAK_GOAL times its file size, its build time at
# most GROWTH_GOAL times the first one's.
SCALING_SIZES = (200_000, 1_000_000)
SCALING_REPEATS = 2  # warm builds after the first one (whose peak memory is measured)
PEAK_GOAL, GROWTH_GOAL = 10.0, 5.0


@dataclass(frozen=True)
class Settings:
    read_runs: int          # section 1: median of this many reads
    build_repeats: int      # section 2: median of this many warm builds
    frames: int             # section 3: frames played per character
    playback_repeats: int   # section 3: best of this many runs
    poses: int              # section 4: animation times compared per character
    scaling_sizes: tuple[int, ...] = SCALING_SIZES  # section 6: triangles of the synthetic ones


FULL = Settings(read_runs=7, build_repeats=3, frames=300, playback_repeats=3, poses=8)
QUICK = Settings(read_runs=3, build_repeats=1, frames=100, playback_repeats=1, poses=4)


# --- output ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Column:
    header: str
    cell: Callable[[dict], str]


def table(columns: list[Column], rows: list[dict]) -> str:
    """Aligned plain text: the first column left-aligned, the others right-aligned."""
    cells = [[c.header for c in columns]] + [[c.cell(r) for c in columns] for r in rows]
    widths = [max(len(line[i]) for line in cells) for i in range(len(columns))]
    lines = []
    for line in cells:
        parts = [line[0].ljust(widths[0])] + [v.rjust(w) for v, w in zip(line[1:], widths[1:])]
        lines.append("  ".join(parts).rstrip())
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def num(value, fmt: str) -> str:
    """A number formatted, or '-' when missing."""
    return "-" if value is None else format(value, fmt)


def heading(text: str) -> None:
    print(f"\n== {text} ==", flush=True)


def failure(exc: BaseException) -> str:
    """One line for a table note: the exception's type and first line."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"


def median_ms(run: Callable[[], object], runs: int) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return 1000.0 * statistics.median(times)


def environment() -> dict:
    def version(name: str) -> str:
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            return "missing"

    gltfpack = json.loads((REPO / "node_modules" / "gltfpack" / "package.json").read_text()
                          )["version"] if GLTFPACK.exists() else "missing"
    return {"python": platform.python_version(), "numpy": np.__version__,
            "cpus": os.cpu_count(), "machine": platform.machine(),
            "pygltflib": version("pygltflib"), "meshoptimizer": version("meshoptimizer"),
            "almeshopt": version("almeshopt"),
            "fast-simplification": version("fast-simplification"), "gltfpack": gltfpack}


# --- 1. reading -----------------------------------------------------------------------------


def sample_characters() -> list[Path]:
    """Every .glb and .gltf in the shared sample folder."""
    return sorted(p for p in SAMPLES.glob("*/*") if p.suffix in (".glb", ".gltf"))


def json_bytes(path: Path) -> int:
    """Size of the glTF JSON: the whole .gltf file, or a .glb's first chunk."""
    if path.suffix == ".gltf":
        return path.stat().st_size
    with open(path, "rb") as f:
        return struct.unpack("<I", f.read(16)[12:16])[0]


def read_and_decode(path: Path) -> Document:
    """What skellod does before any work: read the file and decode every accessor."""
    doc = read(path)
    for i in range(len(doc.json.get("accessors", []))):
        if doc.has_data(i):
            doc.accessor(i)
    return doc


def pygltflib_load(path: Path) -> None:
    import pygltflib

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pygltflib.GLTF2().load(str(path))


def bench_read(settings: Settings) -> list[dict]:
    rows = []
    for path in sample_characters():
        row: dict = {"character": path.name, "json_kb": json_bytes(path) / 1024}
        for key, run in (("skellod_ms", read_and_decode), ("pygltflib_ms", pygltflib_load)):
            try:
                row[key] = median_ms(lambda run=run, path=path: run(path), settings.read_runs)
            except Exception as exc:  # noqa: BLE001 - a reader failing is a result
                row.setdefault("notes", []).append(f"{key[:-3]}: {failure(exc)}")
        if "skellod_ms" in row and "pygltflib_ms" in row:
            row["slowdown"] = row["pygltflib_ms"] / row["skellod_ms"]
        rows.append(row)
    return rows


def print_read(rows: list[dict], settings: Settings) -> None:
    heading(f"1. Read (ms, median of {settings.read_runs}): skellod read + decode every "
            "accessor, pygltflib GLTF2().load (JSON objects only)")
    print(table([
        Column("character", lambda r: r["character"]),
        Column("JSON KB", lambda r: num(r["json_kb"], ".0f")),
        Column("skellod", lambda r: num(r.get("skellod_ms"), ".2f")),
        Column("pygltflib", lambda r: num(r.get("pygltflib_ms"), ".2f")),
        Column("pygltflib/skellod", lambda r: num(r.get("slowdown"), ".1f") + "x"
               if "slowdown" in r else "-"),
    ], rows))
    print_notes(rows)


def print_notes(rows: list[dict]) -> None:
    for r in rows:
        for note in r.get("notes", []):
            label = r["character"] + (f" R={r['ratio']}" if r.get("ratio") else "")
            print(f"  ! {label}: {note}")


# --- 2. build -------------------------------------------------------------------------------


def write_sidecar(path: Path, doc: Document, lods, distinct: bool) -> None:
    """A sidecar with the given LODs: every joint its own importance (by its parents-first
    position, so the order is deterministic and every cut is exact), or all equal."""
    lines = ["skellod: 1"]
    if distinct:
        nodes = skeleton_mod.from_gltf(doc.json, doc.name).nodes
        lines.append("importance:")
        lines += [f'  "#{int(n)}": {len(nodes) - i}' for i, n in enumerate(nodes)]
    else:
        lines.append("default_importance: 1")
    lines.append("lods:")
    for bones, triangles, influences in lods:
        lines += [f'  - bones: "{bones}"', f"    triangles: {triangles}"]
        if influences is not None:
            lines.append(f"    max_influences: {influences}")
    path.write_text("\n".join(lines) + "\n")


def bench_build(settings: Settings, tmp: Path) -> list[dict]:
    rows = []
    for path in [*sample_characters(), SAMPLES / "humanoid" / "humanoid.glb"]:
        row: dict = {"character": path.name}
        try:
            row.update(build_in_subprocess(path, tmp / path.stem, settings.build_repeats))
        except Exception as exc:  # noqa: BLE001 - one character failing is a row, not a crash
            row["notes"] = [failure(exc)]
        rows.append(row)
    return rows


def build_in_subprocess(path: Path, out: Path, repeats: int) -> dict:
    """Build `path` with BUILD_LODS and --chain in a fresh process; its timings and memory."""
    out.mkdir(parents=True, exist_ok=True)
    doc = read(path)
    sidecar = out / f"{path.stem}.skellod.yaml"
    write_sidecar(sidecar, doc, BUILD_LODS, distinct=True)
    proc = subprocess.run([sys.executable, str(BENCH / "build_probe.py"), str(path),
                           str(sidecar), str(out), str(repeats)],
                          capture_output=True, text=True, timeout=300)
    if proc.returncode != 0:
        lines = (proc.stderr or proc.stdout).strip().splitlines()
        raise RuntimeError(lines[-1] if lines else f"exit code {proc.returncode}")
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    manifest = json.loads((out / f"{path.stem}.skellod.json").read_text())
    result["joints"] = len(manifest["joints"])
    result["lod_bones"] = [lod["bones"] for lod in manifest["lods"]]
    # drawn triangles (the manifest counts each mesh once, however many nodes draw it)
    result["lod_triangles"] = [surface.triangle_count(read(out / lod["file"]))
                               for lod in manifest["lods"]]
    return result


def print_build(rows: list[dict], settings: Settings) -> None:
    heading(f"2. Build (pipeline.build, LODs {fmt_lods()}, chain=True; seconds: median of "
            f"{settings.build_repeats} warm runs after a first one; each character in its own "
            "process)")
    print(table([
        Column("character", lambda r: r["character"]),
        Column("bones per LOD", lambda r: "/".join(map(str, r.get("lod_bones", []))) or "-"),
        Column("triangles drawn per LOD", lambda r: "/".join(map(str, r.get("lod_triangles", [])))
               or "-"),
        Column("first s", lambda r: num(r.get("first_seconds"), ".3f")),
        Column("median s", lambda r: num(r.get("seconds"), ".3f")),
        Column("peak RSS +MB", lambda r: num(r.get("peak_rss_growth_mb"), ".1f")),
        Column("traced peak MB", lambda r: num(r.get("traced_peak_mb"), ".1f")),
    ], rows))
    methods = {r.get("rss_method") for r in rows} - {None}
    print("  peak RSS +MB: the process's peak resident set during the first build minus its "
          f"resident set just before ({'/'.join(sorted(methods)) or '-'});\n  traced peak MB: "
          "tracemalloc's peak (Python objects and numpy arrays, not native buffers) during a "
          "separate build.")
    print_notes(rows)


def fmt_lods() -> str:
    return ", ".join(f"{b} bones/{t} triangles/{i} influences" for b, t, i in BUILD_LODS)


# --- 3. playback ----------------------------------------------------------------------------


def print_playback(rows: list[dict], settings: Settings) -> None:
    heading(f"3. Playback (clip 0, {settings.frames} frames batched: sampling, world matrices, "
            f"skinning every vertex; best of {settings.playback_repeats})")
    print(table([
        Column("character", lambda r: r["character"]),
        Column("frames", lambda r: str(r["frames"])),
        Column("vertices", lambda r: str(r["vertices"])),
        Column("seconds", lambda r: num(r["seconds"], ".3f")),
        Column("fps", lambda r: num(r["fps"], ".1f")),
        Column("vertices/s", lambda r: f"{r['vertices'] * r['fps'] / 1e6:.1f}M"),
    ], rows))


# --- 4. simplification against gltfpack -----------------------------------------------------


@dataclass
class Reference:
    """The original character, posed at the times every simplified version is compared at."""

    path: Path
    doc: Document
    diagonal: float                                  # of the skinned bind-pose bounding box
    triangles: int
    poses: list[tuple[int, str | None, np.ndarray]]  # (clip, clip name, times)
    surfaces: list[surface.Surface] = field(default_factory=list)


def pose_plan(doc: Document, count: int) -> list[tuple[int, str | None, np.ndarray]]:
    """About `count` times spread over the first clips: all of them over the only clip, else
    two or more per clip over up to count // 2 clips.

    Times sit at odd multiples of duration / (2 * per_clip), never at the times build weighs
    when it simplifies (multiples of duration / (n + 1)), so the error is measured on poses the
    simplifier has not seen.
    """
    clips = [c for c in range(len(doc.json.get("animations", [])))
             if anim.clip_duration(doc, c) > 0]
    if not clips:
        raise ValueError("no animation with a duration to pose")
    clips = clips[:max(1, count // 2)]
    per_clip = max(2, count // len(clips)) if len(clips) > 1 else count
    plan = []
    for c in clips:
        duration = anim.clip_duration(doc, c)
        times = duration * (2 * np.arange(per_clip) + 1) / (2 * per_clip)
        plan.append((c, doc.json["animations"][c].get("name"), times))
    return plan


def load_reference(path: Path, poses: int) -> Reference:
    doc = read(path)
    ref = Reference(path=path, doc=doc, diagonal=verify.bind_diagonal(doc),
                    triangles=surface.triangle_count(doc), poses=pose_plan(doc, poses))
    for clip, _, times in ref.poses:
        ref.surfaces += surface.posed_surfaces(doc, clip, times)
    return ref


def matching_clip(doc: Document, name: str | None, index: int) -> int:
    """The clip of `doc` that is the reference's clip: same name if unique, else same index."""
    anims = doc.json.get("animations", [])
    named = [i for i, a in enumerate(anims) if name is not None and a.get("name") == name]
    if len(named) == 1:
        return named[0]
    if index < len(anims):
        return index
    raise ValueError(f"has no animation matching clip {index} ({name})")


def measure(ref: Reference, path: Path) -> dict:
    """Triangles of the file at `path` and its deviation from the reference at every pose.

    max: the largest symmetric vertex-to-surface distance over all poses; mean: the largest
    per-pose mean (each the larger of the two directions); both relative to the diagonal.
    """
    doc = read(path)
    worst_max = worst_mean = 0.0
    k = 0
    for clip, name, times in ref.poses:
        posed = surface.posed_surfaces(doc, matching_clip(doc, name, clip), times)
        for other in posed:
            dmax, dmean = surface.deviation(ref.surfaces[k], other)
            worst_max, worst_mean = max(worst_max, dmax), max(worst_mean, dmean)
            k += 1
    scale = ref.diagonal or 1.0
    return {"triangles": surface.triangle_count(doc), "max": worst_max / scale,
            "mean": worst_mean / scale}


def skellod_lod(ref: Reference, ratio: float, backend: str, tmp: Path) -> tuple[Path, float]:
    """Build LOD1 with every bone and `ratio` of the triangles; (LOD1 file, build seconds)."""
    out = tmp / f"{ref.path.stem}-{backend}-{ratio}"
    out.mkdir(parents=True, exist_ok=True)
    sidecar = out / "lod.skellod.yaml"
    write_sidecar(sidecar, ref.doc, [("100%", ratio, None)], distinct=False)
    options = pipeline.BuildOptions(out_dir=out, importance=sidecar, simplifier=backend)
    start = time.perf_counter()
    result = pipeline.build(ref.path, options)
    seconds = time.perf_counter() - start
    return out / result.manifest["lods"][1]["file"], seconds


def run_gltfpack(source: Path, out: Path, si: float, se: float | None = None) -> float:
    """gltfpack -si si [-se se] with GLTFPACK_FLAGS; its wall time in seconds (node start-up
    included)."""
    if not GLTFPACK.exists():
        raise FileNotFoundError(f"{GLTFPACK} is missing; run `npm ci`")
    command = [str(GLTFPACK), "-i", str(source), "-o", str(out), "-si", f"{si:.6f}",
               *GLTFPACK_FLAGS, *(["-se", f"{se:g}"] if se is not None else [])]
    start = time.perf_counter()
    proc = subprocess.run(command, capture_output=True, text=True, timeout=300)
    seconds = time.perf_counter() - start
    if proc.returncode != 0 or not out.exists():
        lines = (proc.stderr or proc.stdout).strip().splitlines()
        raise RuntimeError(f"gltfpack refused the file: {lines[-1] if lines else proc.returncode}")
    return seconds


@dataclass
class Trial:
    """One gltfpack run: its output, wall time, flags and the triangles it reached."""

    path: Path
    seconds: float
    si: float
    se: float
    triangles: int


def gltfpack_lod(ref: Reference, target: int, tmp: Path) -> tuple[Trial, bool, list[Trial]]:
    """The gltfpack run nearest to `target` triangles, whether it is within the tolerance, and
    every run tried.

    -si is target / input triangles; the error caps are tried from the default up until
    gltfpack gets down to the target, and where one cap stops short and the next goes past it,
    the cap is bisected (geometrically) between the two.
    """
    si = min(1.0, target / max(ref.triangles, 1))
    trials: list[Trial] = []

    def attempt(se: float) -> Trial:
        out = tmp / f"{ref.path.stem}-gltfpack-{target}-{len(trials)}.glb"
        seconds = run_gltfpack(ref.path, out, si, se)
        trials.append(Trial(out, seconds, si, se, surface.triangle_count(read(out))))
        return trials[-1]

    def matched(t: Trial) -> bool:
        return abs(t.triangles - target) <= COUNT_TOLERANCE * target

    low = None  # the largest cap known to stop above the target
    for se in ERROR_CAPS:
        trial = attempt(se)
        if matched(trial):
            return trial, True, trials
        if trial.triangles > target:
            low = se
            continue
        high = se
        for _ in range(BISECTIONS if low is not None else 0):
            trial = attempt(float(np.sqrt(low * high)))
            if matched(trial):
                return trial, True, trials
            low, high = (trial.se, high) if trial.triangles > target else (low, trial.se)
        break
    best = min(trials, key=lambda t: abs(t.triangles - target))
    return best, False, trials


def compare(ref: Reference, ratio: float, tmp: Path) -> dict:
    """One row of section 4: both skellod backends and gltfpack at `ratio`, each measured."""
    row: dict = {"character": ref.path.name, "ratio": ratio, "triangles_in": ref.triangles}
    for backend in BACKENDS:
        try:
            lod, seconds = skellod_lod(ref, ratio, backend, tmp)
            row[backend] = {**measure(ref, lod), "seconds": seconds}
        except Exception as exc:  # noqa: BLE001 - one failure is a cell, not a crash
            row[backend] = {"failed": failure(exc)}
            row.setdefault("notes", []).append(f"skellod {backend}: {failure(exc)}")
    target = row[BACKENDS[0]].get("triangles") or max(1, round(ratio * ref.triangles))
    try:
        trial, matched, trials = gltfpack_lod(ref, target, tmp)
        row["gltfpack"] = {**measure(ref, trial.path), "seconds": trial.seconds,
                           "si": trial.si, "se": trial.se, "matched": matched,
                           "runs": [{"si": t.si, "se": t.se, "triangles": t.triangles}
                                    for t in trials]}
    except Exception as exc:  # noqa: BLE001
        row["gltfpack"] = {"failed": failure(exc)}
        row.setdefault("notes", []).append(f"gltfpack: {failure(exc)}")
    return row


def gltfpack_round_trip(ref: Reference, tmp: Path) -> dict:
    """gltfpack with the same flags and no simplification: what its rewrite alone changes."""
    row: dict = {"character": ref.path.name}
    try:
        out = tmp / f"{ref.path.stem}-gltfpack-1.glb"
        run_gltfpack(ref.path, out, 1.0)
        row.update(measure(ref, out))
    except Exception as exc:  # noqa: BLE001
        row["notes"] = [failure(exc)]
    return row


def bench_simplify(settings: Settings, tmp: Path) -> tuple[list[dict], list[dict]]:
    """Section 4 rows (character x ratio) and the gltfpack round-trip rows."""
    rows, trips = [], []
    tmp.mkdir(parents=True, exist_ok=True)
    for path in SIMPLIFY_CHARACTERS:
        try:
            ref = load_reference(path, settings.poses)
        except Exception as exc:  # noqa: BLE001
            rows.append({"character": path.name, "ratio": None, "notes": [failure(exc)]})
            continue
        trips.append(gltfpack_round_trip(ref, tmp))
        for ratio in RATIOS:
            rows.append(compare(ref, ratio, tmp))
    return rows, trips


def cell(row: dict, tool: str, key: str, fmt: str, scale: float = 1.0) -> str:
    entry = row.get(tool) or {}
    if "failed" in entry:
        return "fail"
    value = entry.get(key)
    return num(value * scale if value is not None and scale != 1.0 else value, fmt)


def triangles_cell(row: dict) -> str:
    if not any(tool in row for tool in (*BACKENDS, "gltfpack")):
        return "failed"
    counts = [cell(row, tool, "triangles", "d") for tool in (*BACKENDS, "gltfpack")]
    mark = "" if (row.get("gltfpack") or {}).get("matched", True) else " (!)"
    return f"{row.get('triangles_in', '-')} -> " + "/".join(counts) + mark


def summary(rows: list[dict]) -> list[dict]:
    """Per ratio, backend and error: the median over characters of skellod error / gltfpack
    error, over every character and over those where the triangle counts matched."""
    out = []
    for ratio in RATIOS:
        for backend in BACKENDS:
            for key in ("max", "mean"):
                every, matched = [], []
                for r in rows:
                    mine, theirs = r.get(backend) or {}, r.get("gltfpack") or {}
                    if r.get("ratio") != ratio or key not in mine or not theirs.get(key):
                        continue
                    every.append(mine[key] / theirs[key])
                    if theirs.get("matched"):
                        matched.append(every[-1])
                median = statistics.median(every) if every else None
                out.append({"ratio": ratio, "backend": backend, "error": key, "median": median,
                            "worst": max(every) if every else None, "characters": len(every),
                            "median_matched": statistics.median(matched) if matched else None,
                            "matched_counts": len(matched),
                            "no_worse": median is not None and median <= 1.0})
    return out


def ratio_cell(row: dict, key: str) -> str:
    mine, theirs = row.get(BACKENDS[0]) or {}, row.get("gltfpack") or {}
    if key not in mine or not theirs.get(key):
        return "-"
    return num(mine[key] / theirs[key], ".2f")


def print_simplify(rows: list[dict], trips: list[dict], summ: list[dict],
                   settings: Settings) -> None:
    heading("4. Simplification vs gltfpack (LOD1 with every bone and R of the triangles; "
            f"gltfpack {' '.join(GLTFPACK_FLAGS)} -si/-se tuned to reach skellod's count)")
    names = ", ".join(f"{SHORT[b]} = skellod {b}" for b in BACKENDS)
    first = SHORT[BACKENDS[0]]
    print("  error: vertex-to-surface distance between the posed original and the posed "
          "simplified character (whole scene, world space),\n  both directions, the larger "
          f"one; % of the bind-pose diagonal; max and per-pose mean, each the worst of "
          f"~{settings.poses} times\n  spread over the first clips.\n"
          f"  {names}, gp = gltfpack;\n  {first}/gp = ratio of the max errors; times: "
          "skellod pipeline.build (read, simplify, write LOD0 and LOD1), gltfpack process wall\n"
          f"  time (node start-up included). (!) = gltfpack not within 2 % of {first}'s count.")
    pct = 100.0
    tools = (*BACKENDS, "gltfpack")

    def per_tool(header: str, key: str, fmt: str, scale: float = 1.0) -> list[Column]:
        return [Column(f"{header}{SHORT[t]}" if i == 0 else SHORT[t],
                       lambda r, t=t: cell(r, t, key, fmt, scale)) for i, t in enumerate(tools)]

    print(table([
        Column("character", lambda r: r["character"]),
        Column("R", lambda r: num(r.get("ratio"), "g")),
        Column("triangles in -> " + "/".join(SHORT[t] for t in tools), triangles_cell),
        Column("gp -si/-se", lambda r: cell(r, "gltfpack", "si", ".3f") + "/"
               + cell(r, "gltfpack", "se", ".3g")),
        *per_tool("max% ", "max", ".3f", pct),
        Column(f"{first}/gp", lambda r: ratio_cell(r, "max")),
        *per_tool("mean% ", "mean", ".4f", pct),
        *per_tool("s ", "seconds", ".2f"),
    ], rows))
    print_notes(rows)
    print("\n  gltfpack round trip without simplification (-si 1, same flags): error its "
          "rewrite alone adds")
    print(table([
        Column("character", lambda r: r["character"]),
        Column("triangles", lambda r: num(r.get("triangles"), "d")),
        Column("max%", lambda r: num(r["max"] * pct, ".5f") if "max" in r else "fail"),
        Column("mean%", lambda r: num(r["mean"] * pct, ".6f") if "mean" in r else "fail"),
    ], trips))
    print_notes(trips)
    print("\n  median and worst over characters of (skellod error / gltfpack error); <= 1 means "
          f"skellod is no worse; goal for {BACKENDS[0]}'s max: worst <= {GOAL_WORST}, "
          f"median <= {GOAL_MEDIAN}")
    for s in summ:
        verdict = "no worse" if s["no_worse"] else "WORSE" if s["median"] is not None else "n/a"
        print(f"  R={s['ratio']:<5} {s['backend']:<20} {s['error']:<4} "
              f"{num(s['median'], '.3f'):>6} (worst {num(s['worst'], '.3f'):>6}) over "
              f"{s['characters']} characters: {verdict:<8}  (at matched counts only: "
              f"{num(s['median_matched'], '.3f')} over {s['matched_counts']})")


# --- 6. scaling -----------------------------------------------------------------------------


def bench_scaling(settings: Settings, tmp: Path) -> list[dict]:
    """Per size, one build (and one warm repeat) of a synthetic character in a fresh process."""
    rows = []
    for triangles in settings.scaling_sizes:
        path = tmp / f"tube{triangles}.glb"
        row: dict = {"triangles": triangles}
        try:
            sidecar = big_character.write_glb(path, triangles)
            row["file_mb"] = path.stat().st_size / 2**20
            out = tmp / f"tube{triangles}-out"
            out.mkdir(parents=True, exist_ok=True)
            proc = subprocess.run([sys.executable, str(BENCH / "build_probe.py"), str(path),
                                   str(sidecar), str(out), str(SCALING_REPEATS), "notrace"],
                                  capture_output=True, text=True, timeout=1200)
            if proc.returncode != 0:
                lines = (proc.stderr or proc.stdout).strip().splitlines()
                raise RuntimeError(lines[-1] if lines else f"exit code {proc.returncode}")
            row.update(json.loads(proc.stdout.strip().splitlines()[-1]))
            # the fastest build: the machine is shared, so the slower ones say less
            row["best_seconds"] = min(row["all_seconds"])
            row["best_cpu_seconds"] = min(row["all_cpu_seconds"])
        except Exception as exc:  # noqa: BLE001
            row["notes"] = [failure(exc)]
        rows.append(row)
    return rows


def print_scaling(rows: list[dict]) -> None:
    heading("6. Build scaling (synthetic skinned tube, bench/big_character.py: normals, UVs, 4 "
            "influences, one clip; LODs 50%/0.5 and 25%/0.25, chain=True; a fresh process each)")
    first = next((r for r in rows if "best_seconds" in r), None)

    def growth(r: dict, key: str) -> str:
        if first is None or key not in r:
            return "-"
        return num(r[key] / first[key], ".2f")

    print(table([
        Column("triangles", lambda r: f"{r['triangles']:,}"),
        Column("file MB", lambda r: num(r.get("file_mb"), ".1f")),
        Column("build s", lambda r: num(r.get("best_seconds"), ".2f")),
        Column("x first", lambda r: growth(r, "best_seconds")),
        Column("CPU s", lambda r: num(r.get("best_cpu_seconds"), ".2f")),
        Column("x first CPU", lambda r: growth(r, "best_cpu_seconds")),
        Column("peak RSS MB", lambda r: num(r.get("peak_rss_mb"), ".1f")),
        Column("+MB", lambda r: num(r.get("peak_rss_growth_mb"), ".1f")),
        Column("peak / file", lambda r: num(r["peak_rss_mb"] / r["file_mb"], ".1f")
               if "peak_rss_mb" in r else "-"),
        Column("+ / file", lambda r: num(r["peak_rss_growth_mb"] / r["file_mb"], ".1f")
               if "peak_rss_growth_mb" in r else "-"),
    ], rows))
    print(f"  build s: the fastest of a first and {SCALING_REPEATS} warm builds (CPU s: the "
          f"least CPU time, every thread, which other work on the machine disturbs less);\n  "
          f"peak RSS: the process's peak resident set during the first build (+MB: above its "
          f"resident set before it).\n  "
          f"goals: the largest peaks below {PEAK_GOAL:g} x its file, and builds in at most "
          f"{GROWTH_GOAL:g} x the first one's time.")
    print_notes(rows)


# --- 5. file sizes --------------------------------------------------------------------------


def bench_sizes(tmp: Path) -> list[dict]:
    """Bytes of each output of a BUILD_LODS build with --chain, against the input's files;
    and the coarsest LOD again with --keep-animations, and with --textures reference."""
    from skellod_cli.pipeline import BuildOptions, build

    rows = []
    for path in sample_characters():
        row: dict = {"character": path.name}
        try:
            doc = read(path)
            row["input"] = sum(p.stat().st_size for p in set(doc.source_paths()))
            folder = tmp / path.name
            folder.mkdir(parents=True, exist_ok=True)
            sidecar = folder / f"{path.stem}.skellod.yaml"
            write_sidecar(sidecar, doc, BUILD_LODS, distinct=True)
            runs = {}
            for key, extra in (("default", {}), ("keep", {"keep_animations": True}),
                               ("reference", {"textures": "reference"})):
                options = BuildOptions(out_dir=folder / key, importance=sidecar, chain=True,
                                       **extra)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    runs[key] = build(path, options).manifest
            row["lods"] = [lod["bytes"] for lod in runs["default"]["lods"]]
            row["last"] = row["lods"][-1]
            row["chain"] = runs["default"]["chain_bytes"]
            row["keep_last"] = runs["keep"]["lods"][-1]["bytes"]
            row["reference_lods"] = [lod["bytes"] for lod in runs["reference"]["lods"]]
            row["reference_images"] = sum(i["bytes"] for i in runs["reference"].get("images", []))
        except Exception as exc:  # noqa: BLE001 - one character failing is a row, not a crash
            row["notes"] = [failure(exc)]
        rows.append(row)
    return rows


def print_sizes(rows: list[dict]) -> None:
    heading(f"5. File sizes (KB; LODs {fmt_lods()}, chain=True)")

    def kb(values) -> str:
        return "/".join(f"{v / 1024:.0f}" for v in values) if values else "-"

    def share(r: dict, key: str) -> str:
        return f"{100 * r[key] / r['input']:.0f} %" if r.get(key) and r.get("input") else "-"

    print(table([
        Column("character", lambda r: r["character"]),
        Column("input", lambda r: kb([r["input"]]) if "input" in r else "-"),
        Column("LOD0/1/2", lambda r: kb(r.get("lods"))),
        Column("LOD2 of input", lambda r: share(r, "last")),
        Column("LOD2 keep-anim", lambda r: kb([r["keep_last"]]) if "keep_last" in r else "-"),
        Column("chain", lambda r: kb([r["chain"]]) if "chain" in r else "-"),
        Column("reference LODs + images", lambda r: f"{kb(r.get('reference_lods'))} + "
               f"{kb([r.get('reference_images', 0)])}" if r.get("reference_lods") else "-"),
    ], rows))
    print("  input: the asset and every file it refers to; LOD2 keep-anim: the coarsest LOD with "
          "every channel kept;\n  reference: --textures reference, each image once beside the "
          "LOD files.")
    print_notes(rows)


# --- main -----------------------------------------------------------------------------------


def run_read(settings: Settings, tmp: Path, results: dict) -> None:
    results["read"] = bench_read(settings)
    print_read(results["read"], settings)


def run_build(settings: Settings, tmp: Path, results: dict) -> None:
    results["build"] = bench_build(settings, tmp / "build")
    print_build(results["build"], settings)


def run_playback(settings: Settings, tmp: Path, results: dict) -> None:
    results["playback"] = anim_bench.bench_playback(settings.frames, settings.playback_repeats)
    print_playback(results["playback"], settings)


def run_scaling(settings: Settings, tmp: Path, results: dict) -> None:
    results["scaling"] = bench_scaling(settings, tmp / "scaling")
    print_scaling(results["scaling"])


def run_simplify(settings: Settings, tmp: Path, results: dict) -> None:
    rows, trips = bench_simplify(settings, tmp / "simplify")
    results["simplify"], results["gltfpack_round_trip"] = rows, trips
    results["simplify_summary"] = summary(rows)
    print_simplify(rows, trips, results["simplify_summary"], settings)


def run_sizes(settings: Settings, tmp: Path, results: dict) -> None:
    results["sizes"] = bench_sizes(tmp / "sizes")
    print_sizes(results["sizes"])


def run_verify(settings: Settings, tmp: Path, results: dict) -> None:
    results["verify"] = verify_bench.bench_verify(tmp / "verify")
    verify_bench.print_verify(results["verify"])


def run_analyze(settings: Settings, tmp: Path, results: dict) -> None:
    heading("analyze: sampling the clips and the greedy removal order")
    results["analyze"] = analyze_bench.bench_analyze()
    analyze_bench.print_rows(results["analyze"])
    print("  LODs from analyze's sidecar against init's: error_rel under verify")
    results["analyze_quality"] = analyze_bench.bench_quality(bound=settings is not QUICK)
    analyze_bench.print_quality(results["analyze_quality"])


def run_batch(settings: Settings, tmp: Path, results: dict) -> None:
    def sidecar(asset: Path, path: Path) -> None:
        write_sidecar(path, read(asset), BUILD_LODS, distinct=True)

    rows, single = batch_bench.bench_batch(sample_characters(), tmp / "batch", sidecar)
    results["batch"], results["batch_single_build_peak_rss_mb"] = rows, single
    print_batch(rows, single)


def print_batch(rows: list[dict], single: float) -> None:
    heading(f"batch (skellod batch over {rows[0]['files']} sample characters, LODs {fmt_lods()}; "
            "wall seconds of one process each)")
    first = rows[0]["seconds"]
    print(table([
        Column("run", lambda r: r["run"]),
        Column("built", lambda r: str(r["ok"])),
        Column("up to date", lambda r: str(r["skipped"])),
        Column("failed", lambda r: str(r["failed"])),
        Column("seconds", lambda r: num(r["seconds"], ".2f")),
        Column("of -j 1", lambda r: num(r["seconds"] / first, ".2f")),
        Column("peak RSS MB", lambda r: num(r["peak_rss_mb"], ".0f")),
    ], rows))
    print(f"  peak RSS MB: of the largest build process (of the batch process itself when it "
          f"had one character or none\n  to build); the largest single `skellod build` of one "
          f"of them in its own process peaks at {single:.0f} MB.")


def run_budgets(settings: Settings, tmp: Path, results: dict) -> None:
    heading("budgets: build with one LOD given only max_error")
    results["budgets"] = budgets_bench.bench_budgets()
    budgets_bench.print_rows(results["budgets"])


SECTIONS = {"1": run_read, "2": run_build, "3": run_playback, "4": run_simplify, "5": run_sizes,
            "6": run_scaling, "verify": run_verify, "analyze": run_analyze, "batch": run_batch,
            "budgets": run_budgets}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and poses")
    parser.add_argument("--json", type=Path, metavar="FILE", help="also save the numbers here")
    parser.add_argument("--sections", default=",".join(SECTIONS),
                        help=f"which sections, e.g. 1,4 (of {', '.join(SECTIONS)})")
    args = parser.parse_args(argv)
    chosen = [s.strip() for s in args.sections.split(",") if s.strip()]
    if unknown := [s for s in chosen if s not in SECTIONS]:
        parser.error(f"unknown section {', '.join(unknown)}; choose from {', '.join(SECTIONS)}")
    settings = QUICK if args.quick else FULL
    started = time.perf_counter()
    env = environment()
    print(f"python {env['python']}, numpy {env['numpy']}, {env['cpus']} CPUs ({env['machine']}); "
          f"almeshopt {env['almeshopt']}, meshoptimizer {env['meshoptimizer']}, fast-simplification "
          f"{env['fast-simplification']}, pygltflib {env['pygltflib']}, gltfpack {env['gltfpack']}"
          f"{' (quick)' if args.quick else ''}", flush=True)
    results: dict = {"environment": env, "settings": settings.__dict__, "section_seconds": {}}
    with tempfile.TemporaryDirectory(prefix="skellod-bench-") as folder:
        for key in chosen:
            start = time.perf_counter()
            try:
                SECTIONS[key](settings, Path(folder), results)
            except Exception as exc:  # noqa: BLE001 - report it and go on with the next section
                print(f"  ! section {key} failed: {failure(exc)}", flush=True)
                results.setdefault("failed_sections", {})[key] = failure(exc)
            results["section_seconds"][key] = time.perf_counter() - start
            print(f"  (section {key}: {results['section_seconds'][key]:.1f} s)", flush=True)
    results["total_seconds"] = time.perf_counter() - started
    print(f"\ntotal {results['total_seconds']:.1f} s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2, default=_plain) + "\n")
    return 0


def _plain(value):
    """json.dumps fallback for numpy scalars and arrays."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(type(value).__name__)


if __name__ == "__main__":
    sys.exit(main())
