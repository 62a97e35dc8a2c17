"""`build` as a flat list of named stages: load, order, plan, then per LOD rebind, mesh, write."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skellod_cli import budgets, mesh_lods
from skellod_cli import manifest as manifest_mod
from skellod_cli.chain import chain_output
from skellod_cli.character import (  # noqa: F401  (re-exported: the shared first stages)
    Character,
    LodPlan,
    load_character,
    load_config,
    plan_lods,
)
from skellod_cli.errors import UsageError
from skellod_cli.gltf_io.atomic import write_files
from skellod_cli.gltf_io.writer import Output, to_glb, to_gltf
from skellod_cli.ops import simplify
from skellod_cli.progress import SILENT, Progress
from skellod_cli.skins import common_root_warnings, rebind_skins


@dataclass(frozen=True)
class BuildOptions:
    out_dir: Path = Path(".")          # where the LOD files and the manifest go
    importance: Path | None = None     # sidecar YAML; default `<stem>.skellod.yaml` beside the input
    format: str = "glb"                # "glb", or "gltf" for .gltf + .bin
    resource_root: Path | None = None  # folder URIs may resolve into; default the input's folder
    chain: bool = False                # also write <stem>.lods.glb: all LODs on one vertex buffer
    verify: bool = False               # play the written LODs and record their error
    simplifier: str = "auto"           # mesh simplifier: auto, meshoptimizer, fast-simplification
    lock_borders: bool = False         # keep open mesh borders exactly (no cracks between pieces)


BUILD_DEFAULTS = BuildOptions()


@dataclass
class BuildResult:
    manifest: dict
    files: list[Path]
    warnings: list[str]


Log = Callable[[str], None]


def _quiet(_: str) -> None:
    pass


# --- build ----------------------------------------------------------------------------------


def build(input_path: Path, options: BuildOptions = BUILD_DEFAULTS, log: Log = _quiet,
          progress: Progress = SILENT) -> BuildResult:
    """Read, order, and write every LOD plus the manifest. Nothing is written if any step fails."""
    input_path = Path(input_path)
    if options.format not in ("glb", "gltf"):
        raise UsageError(f"unknown format '{options.format}'; use glb or gltf")
    ch = load_character(input_path, options.importance, options.resource_root)
    warnings = list(ch.notes) + ch.doc.warnings + common_root_warnings(ch)
    plans, choices = budgets.resolve(ch, plan_lods(ch), progress)
    fractions = [1.0] + [p.spec.triangles for p in plans[1:]]
    if any(f < 1.0 for f in fractions):
        log("simplifying meshes")
    mesh_options = mesh_lods.MeshOptions(simplifier=options.simplifier,
                                         lock_border=options.lock_borders)
    with _backend_notice(warnings):
        mesh_plan = mesh_lods.plan(ch.doc, fractions, mesh_options, deformation_for(ch))
    if list(mesh_plan.fractions) != fractions:
        warnings.append("LOD triangle fractions must not grow with the level (each LOD is "
                        f"simplified from the one before); using {list(mesh_plan.fractions)}")
    stem = input_path.stem
    files: list[tuple[Path, bytes]] = []
    lods, outputs = [], []
    for plan in plans:
        log(f"LOD{plan.level}: {plan.bones} of {len(ch.skeleton)} joints")
        out = Output(ch.doc)
        stats = rebind_skins(out, ch, plan, warnings if plan.level == 0 else [])
        if plan.level > 0:
            stats.update(mesh_lods.apply(out, mesh_plan, plan.level, stats["mesh_source"],
                                         mesh_options))
        outputs.append((out, stats))
        name = f"{stem}.lod{plan.level}.{options.format}"
        files += _encode(out, options.out_dir, name, options.format)
        if plan.level == 0:
            warnings.extend(out.warnings)
        lods.append(manifest_mod.lod_entry(ch, plan, name, out, stats))
        lods[-1].update(manifest_mod.budget_entry(plan, choices))
    manifest = manifest_mod.manifest(ch, input_path, lods)
    if mesh_plan.primitives:
        manifest["mesh_report"] = {"backend": _backend(mesh_plan), **mesh_plan.counts()}
    if options.chain:
        log("writing the LOD chain")
        chain_name = f"{stem}.lods.{options.format}"
        chain = chain_output(ch, plans, mesh_plan, outputs, mesh_options)
        files += _encode(chain, options.out_dir, chain_name, options.format)
        manifest["chain_file"] = chain_name
    manifest_path = options.out_dir / f"{stem}.skellod.json"
    files.append((manifest_path, (json.dumps(manifest, indent=2) + "\n").encode()))
    inputs = ch.doc.source_paths() + ([ch.config.path] if ch.config.path else [])
    write_files(files, inputs=inputs)
    if options.verify or choices:  # a budget's LODs always record the error they measure
        log("verifying")
        _record_errors(input_path, manifest_path, manifest, options, warnings, progress)
    return BuildResult(manifest=manifest, files=[p for p, _ in files], warnings=warnings)


def _record_errors(input_path: Path, manifest_path: Path, manifest: dict, options: BuildOptions,
                   warnings: list[str], progress: Progress = SILENT) -> None:
    """Play every clip on what was written and store each LOD's error in the manifest."""
    from skellod_cli import verify

    report = verify.run(input_path, manifest_path,
                        verify.VerifyOptions(resource_root=options.resource_root), progress)
    for lod, measured in zip(manifest["lods"], report["lods"]):
        for key in ("error", "error_rel", "error_bones_rel", "error_mesh_rel"):
            lod[key] = measured[key]
        if not measured["passed"]:
            warnings.append(f"LOD{lod['level']}: error {100 * measured['error_rel']:.3g}% of the "
                            f"size is over its bound {100 * measured['max_error']:.3g}%")
    manifest["verify"] = {"diagonal": report["diagonal"], "passed": report["passed"]}
    write_files([(manifest_path, (json.dumps(manifest, indent=2) + "\n").encode())])


def _encode(out: Output, folder: Path, name: str, fmt: str) -> list[tuple[Path, bytes]]:
    if fmt == "glb":
        return [(folder / name, to_glb(out))]
    bin_name = name.rsplit(".", 1)[0] + ".bin"
    text, binary = to_gltf(out, bin_name)
    return [(folder / name, text), (folder / bin_name, binary)]


def _backend(mesh_plan: mesh_lods.MeshPlan) -> str | None:
    return next((p.layout.backend for p in mesh_plan.primitives.values() if p.layout), None)


class _backend_notice:
    """Turns the simplifier's fallback warning into one build warning."""

    def __init__(self, sink: list[str]):
        self.sink = sink

    def __enter__(self):
        import warnings as warnings_mod

        self._catch = warnings_mod.catch_warnings(record=True)
        self.caught = self._catch.__enter__()
        warnings_mod.simplefilter("always", simplify.BackendFallbackWarning)
        return self

    def __exit__(self, *exc):
        self._catch.__exit__(*exc)
        notes = {str(w.message) for w in self.caught
                 if issubclass(w.category, simplify.BackendFallbackWarning)}
        self.sink.extend(sorted(notes))
        return False


POSE_SAMPLES = 4  # poses of the animations the simplifier weighs: enough to see every limb bend


def deformation_for(ch: Character) -> mesh_lods.Deformation | None:
    """Positions of each skinned primitive's vertices in a few poses sampled from the animations.

    Returns a function (mesh, primitive) -> (V, 3 * poses) float32, or None without animations.
    """
    from skellod_cli import anim

    doc = ch.doc
    clips = doc.json.get("animations", [])
    if not clips:
        return None
    # spread the poses over the clips, each at evenly spaced inner times
    per_clip = max(1, POSE_SAMPLES // len(clips))
    picks: list[tuple[int, float]] = []
    for c in range(len(clips)):
        duration = anim.clip_duration(doc, c)
        picks += [(c, duration * (i + 1) / (per_clip + 1)) for i in range(per_clip)]
        if len(picks) >= POSE_SAMPLES:
            break
    posed: dict[tuple[int, int], list[np.ndarray]] = {}
    owner: dict[int, int] = {}
    for n in anim.skinned_nodes(doc):
        owner.setdefault(doc.json["nodes"][n]["mesh"], n)
    for c in sorted({c for c, _ in picks}):
        times = np.array([t for cc, t in picks if cc == c])
        pose = anim.sample_locals(doc, c, times)
        world = anim.world_matrices(doc, pose)
        for m, n in owner.items():
            for p, points in enumerate(anim.skinned_positions(doc, n, pose, world)):
                posed.setdefault((m, p), []).extend(points)

    def attributes(mesh: int, prim: int) -> np.ndarray | None:
        frames = posed.get((mesh, prim))
        if not frames:
            return None
        return np.concatenate(frames, axis=1).astype(np.float32)

    return attributes
