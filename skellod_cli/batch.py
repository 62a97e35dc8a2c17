"""`batch`: build every character under some folders, in parallel, one report at the end."""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from skellod_cli.errors import SkellodError, UsageError
from skellod_cli.gltf_io.reader import SUFFIXES


@dataclass(frozen=True)
class BatchOptions:
    out_dir: Path = Path("out")         # outputs go to OUT/<path of the input below its folder>/
    jobs: int = 0                       # worker processes; 0 = one per CPU
    format: str = "glb"
    chain: bool = False
    verify: bool = False
    simplifier: str = "auto"


BATCH_DEFAULTS = BatchOptions()


def find_inputs(paths: list[Path]) -> list[tuple[Path, Path]]:
    """(asset, folder it was found under) for every .gltf/.glb/.vrm, sorted, each once."""
    found: dict[Path, Path] = {}
    for root in paths:
        root = Path(root)
        if root.is_file():
            found.setdefault(root.resolve(), root.parent)
        elif root.is_dir():
            for p in sorted(root.rglob("*")):
                if p.suffix.lower() in SUFFIXES and p.is_file() and ".lod" not in p.stem:
                    found.setdefault(p.resolve(), root)
        else:
            raise UsageError(f"{root}: no such file or folder")
    return sorted(((p, r) for p, r in found.items()), key=lambda x: str(x[0]))


def _one(asset: Path, out_dir: Path, options: BatchOptions) -> dict:
    from skellod_cli.pipeline import BuildOptions, build

    try:
        result = build(asset, BuildOptions(out_dir=out_dir, format=options.format,
                                           chain=options.chain, verify=options.verify,
                                           simplifier=options.simplifier))
    except SkellodError as exc:
        return {"file": str(asset), "ok": False, "exit_code": exc.exit_code, "error": exc.line(),
                "hint": exc.hint}
    except Exception as exc:  # a bug on one file must not lose the rest of the batch
        return {"file": str(asset), "ok": False, "exit_code": 70,
                "error": f"skellod: internal error: {type(exc).__name__}: {exc}", "hint": None}
    return {"file": str(asset), "ok": True, "exit_code": 0, "out_dir": str(out_dir),
            "lods": [{k: lod[k] for k in ("level", "file", "bones", "triangles")}
                     for lod in result.manifest["lods"]],
            "warnings": result.warnings}


def run(paths: list[Path], options: BatchOptions = BATCH_DEFAULTS, progress=None) -> dict:
    """Build every input found; returns {"files": [...], "summary": {...}} in input order."""
    inputs = find_inputs(paths)
    if not inputs:
        raise UsageError("no .gltf, .glb or .vrm files found")
    jobs = options.jobs or os.cpu_count() or 1
    targets = []
    for asset, root in inputs:
        try:
            rel = asset.parent.relative_to(Path(root).resolve())
        except ValueError:
            rel = Path()
        targets.append((asset, options.out_dir / rel))
    results: dict[Path, dict] = {}
    if jobs == 1 or len(targets) == 1:
        for i, (asset, out) in enumerate(targets, 1):
            results[asset] = _one(asset, out, options)
            if progress:
                progress(i, len(targets), results[asset])
    else:
        with ProcessPoolExecutor(max_workers=min(jobs, len(targets))) as pool:
            futures = {pool.submit(_one, a, o, options): a for a, o in targets}
            for i, future in enumerate(as_completed(futures), 1):
                results[futures[future]] = future.result()
                if progress:
                    progress(i, len(targets), results[futures[future]])
    files = [results[a] for a, _ in targets]
    failed = sum(1 for f in files if not f["ok"])
    return {"files": files, "summary": {"files": len(files), "ok": len(files) - failed,
                                        "failed": failed}}
