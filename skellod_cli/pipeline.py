"""`build` as a flat list of named stages: load, order, plan, then per LOD rebind, mesh, write."""

from __future__ import annotations

import dataclasses
import json
import time
import urllib.parse
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skellod_cli import anim, budgets, mesh_lods, verify
from skellod_cli import manifest as manifest_mod
from skellod_cli.animations import prune_animations
from skellod_cli.chain import chain_output
from skellod_cli.character import (  # noqa: F401  (re-exported: the shared first stages)
    Character,
    LodPlan,
    load_character,
    plan_lods,
)
from skellod_cli.errors import UsageError
from skellod_cli.gltf_io import read
from skellod_cli.gltf_io.atomic import Staging, write_files
from skellod_cli.gltf_io.writer import Output, glb_chunks, gltf_chunks, image_data
from skellod_cli.ops import simplify
from skellod_cli.outputs import repaired_output
from skellod_cli.progress import SILENT, Progress
from skellod_cli.rules import Problem, repairs
from skellod_cli.skins import rebind_skins


@dataclass(frozen=True)
class BuildOptions:
    out_dir: Path = Path(".")          # where the LOD files and the manifest go
    importance: Path | None = None     # sidecar YAML; default `<stem>.skellod.yaml` beside the input
    format: str = "glb"                # "glb", or "gltf" for .gltf + .bin; a .vrm input (a GLB
                                       # container) keeps .vrm with "glb"
    resource_root: Path | None = None  # folder URIs may resolve into; default the input's folder
    chain: bool = False                # also write <stem>.lods.glb: all LODs on one vertex buffer
    verify: bool = False               # play the written LODs and record their error
    simplifier: str = "auto"           # mesh simplifier: auto or one of ops.simplify.BACKENDS
    lock_borders: bool = False         # keep open mesh borders exactly (no cracks between pieces)
    keep_animations: bool = False      # keep every channel in every LOD, even those moving nothing
    textures: str = "embed"            # "embed" images in each file, or "reference" one copy beside
    profile_root: Path | None = None   # highest folder searched for a folder profile (skellod.yaml)


BUILD_DEFAULTS = BuildOptions()


# the stages `BuildResult.timings` reports, in the order they run
STAGES = ("read", "order", "budgets", "rebind", "reduce", "simplify", "write", "verify")


@dataclass
class BuildResult:
    manifest: dict
    files: list[Path]                  # every file written, the manifest among them
    warnings: list[str]
    # seconds per stage (keys of STAGES): read the input; order (sidecar, skeleton, sort);
    # budgets (measuring the LODs that give only max_error; 0 without them);
    # rebind (LOD0's skins in the new order); reduce (the reduced-bone skins of the other LODs);
    # simplify (mesh LODs); write (encode and commit the files); verify (0 without --verify)
    timings: dict[str, float] = field(default_factory=lambda: dict.fromkeys(STAGES, 0.0))
    problems: list[Problem] = field(default_factory=list)  # the input's, repaired or carried over

    @property
    def manifest_path(self) -> Path:
        return next(p for p in self.files if p.name.endswith(".skellod.json"))

    def to_json(self) -> dict:
        """What `skellod build --json` prints."""
        return {"manifest": str(self.manifest_path), "files": [str(p) for p in self.files],
                "warnings": self.warnings, "timings": self.timings, **self.manifest}


@contextmanager
def _timed(timings: dict[str, float], stage: str) -> Iterator[None]:
    start = time.perf_counter()
    try:
        yield
    finally:
        timings[stage] += time.perf_counter() - start


def output_suffix(input_path: Path, fmt: str) -> str:
    """The LOD files' extension: a GLB-container input (.glb, .vrm) keeps its own with "glb"."""
    suffix = Path(input_path).suffix.lower()
    return suffix[1:] if fmt == "glb" and suffix in (".glb", ".vrm") else fmt


# --- build ----------------------------------------------------------------------------------


def build(input_path: str | Path, options: BuildOptions = BUILD_DEFAULTS,
          progress: Progress = SILENT) -> BuildResult:
    """Read, order, and write every LOD plus the manifest. Nothing is written if any step fails.

    `progress` is told each stage, and each primitive while meshes are simplified.
    """
    input_path = Path(input_path)
    options = _resolved(options)
    if options.format not in ("glb", "gltf"):
        raise UsageError(f"unknown format '{options.format}'; use glb or gltf")
    if options.textures not in TEXTURES:
        raise UsageError(f"unknown textures mode '{options.textures}'; use embed or reference")
    timings = dict.fromkeys(STAGES, 0.0)
    progress.task("reading")
    with _timed(timings, "read"):
        doc = read(input_path, options.resource_root)
    progress.task("ordering joints")
    with _timed(timings, "order"):
        ch = load_character(input_path, options.importance, options.resource_root, doc=doc,
                            profile_root=options.profile_root)
        problems = repairs.input_problems(ch.doc)
    warnings = list(ch.notes) + ch.doc.warnings + [repairs.warning(p) for p in problems]
    poses = _sampled_once(deformation_for)
    mesh_options = mesh_lods.MeshOptions(simplifier=options.simplifier,
                                         lock_border=options.lock_borders)
    with _backend_notice(warnings), _simplifier_named(options.simplifier):
        with _timed(timings, "budgets"):
            resolved = budgets.resolve(ch, plan_lods(ch), mesh_options, progress, poses)
        plans, choices = resolved.plans, resolved.choices
        fractions = [1.0] + [p.spec.triangles for p in plans[1:]]
        with _timed(timings, "simplify"):
            if resolved.meshes is not None:  # simplified already while measuring the budgets
                mesh_plan = resolved.meshes.plan(fractions, progress)
            else:
                deformation = poses(ch) if any(f < 1.0 for f in fractions) else None
                ch.doc.forget_floats()  # the simplifier reads the stored float32 values
                # the last reader of the poses: each primitive's are freed once it is simplified
                mesh_plan = mesh_lods.plan(ch.doc, fractions, mesh_options,
                                           deformation.take if deformation else None, progress)
                del deformation  # what was not taken (primitives not simplified) goes too
    del poses, resolved  # and the budgets' meshes and poses
    if list(mesh_plan.fractions) != fractions:
        warnings.append("LOD triangle fractions must not grow with the level (each LOD is "
                        f"simplified from the one before); using {list(mesh_plan.fractions)}")
    stem, suffix = input_path.stem, output_suffix(input_path, options.format)
    inputs = ch.doc.source_paths() + list(ch.config.sources)
    # each file goes to its temporary file as soon as it is encoded, and all are renamed into
    # place at the end: nothing is left behind if a later step fails
    with Staging(inputs) as stage:
        files: list[tuple[Path, str]] = []  # (path, sha256) of every file written, in order

        def write(path: Path, chunks) -> int:
            with _timed(timings, "write"):
                size, digest = stage.write(path, chunks)
            files.append((path, digest))
            return size

        images, image_uris = (_image_files(ch, options.out_dir, stem)
                              if options.textures == "reference" else ([], None))
        image_bytes = [(path, write(path, [data])) for path, data in images]
        del images
        lods, outputs = [], []
        progress.task("building LODs", len(plans))
        for plan in plans:
            out = repaired_output(ch)
            with _timed(timings, "rebind" if plan.level == 0 else "reduce"):
                skinned = rebind_skins(out, ch, plan, warnings if plan.level == 0 else [])
            meshed = mesh_lods.MeshResult()
            if plan.level > 0:
                with _timed(timings, "simplify"):
                    meshed = mesh_lods.apply(out, mesh_plan, plan.level, skinned.mesh_source,
                                             mesh_options)
            if options.chain:
                outputs.append((out, skinned))
            if plan.level > 0 and not options.keep_animations:
                prune_animations(out, ch)
            name = f"{stem}.lod{plan.level}.{suffix}"
            with _timed(timings, "write"):
                encoded = _encode(out, options.out_dir, name, options.format, image_uris)
            size = sum(write(path, chunks) for path, chunks in encoded)
            del encoded
            if plan.level == 0:
                warnings.extend(out.warnings)
            lods.append(manifest_mod.lod_entry(ch, plan, name, out, skinned, meshed))
            lods[-1].update(manifest_mod.budget_entry(plan, choices))
            lods[-1]["bytes"] = size
            progress.advance(1, f"LOD{plan.level}: {plan.bones} of {len(ch.skeleton)} joints")
        manifest = manifest_mod.manifest(ch, input_path, lods)
        if image_bytes:
            manifest["images"] = [{"file": path.name, "bytes": size} for path, size in image_bytes]
        if mesh_plan.primitives:
            manifest["mesh_report"] = {"backend": _backend(mesh_plan), **mesh_plan.counts()}
        if options.chain:
            progress.task("writing the LOD chain")
            chain_name = f"{stem}.lods.{suffix}"
            with _timed(timings, "write"):
                chain = chain_output(ch, plans, mesh_plan, outputs, mesh_options)
                encoded = _encode(chain, options.out_dir, chain_name, options.format, image_uris)
            del outputs, chain
            manifest["chain_file"] = chain_name
            manifest["chain_bytes"] = sum(write(path, chunks) for path, chunks in encoded)
            del encoded
        manifest_path = options.out_dir / f"{stem}.skellod.json"
        manifest["build"] = manifest_mod.provenance(input_path, ch, recorded_options(options),
                                                    files)
        progress.task("writing files")
        write(manifest_path, [(json.dumps(manifest, indent=2) + "\n").encode()])
        with _timed(timings, "write"):
            stage.commit()
    if options.verify or choices:  # a budget's LODs always record the error they measure
        progress.task("verifying")
        with _timed(timings, "verify"):
            _record_errors(input_path, manifest_path, manifest, options, warnings, progress)
    progress.done()
    return BuildResult(manifest=manifest, files=[p for p, _ in files], warnings=warnings,
                       timings=timings, problems=problems)


def _resolved(options: BuildOptions) -> BuildOptions:
    """Paths given as strings (as scripts do) become Paths."""
    fixes = {name: Path(value) for name in ("out_dir", "importance", "resource_root",
                                            "profile_root")
             if isinstance(value := getattr(options, name), str)}
    return dataclasses.replace(options, **fixes) if fixes else options


# where outputs go and where inputs are found do not change what is written
UNRECORDED = ("out_dir", "importance", "resource_root", "profile_root")


def recorded_options(options: BuildOptions) -> dict:
    """The options that shape the outputs and differ from the defaults, as JSON values."""
    out = {}
    for f in dataclasses.fields(BuildOptions):
        value = getattr(options, f.name)
        if f.name not in UNRECORDED and value != getattr(BUILD_DEFAULTS, f.name):
            out[f.name] = str(value) if isinstance(value, Path) else value
    return out


def _record_errors(input_path: Path, manifest_path: Path, manifest: dict, options: BuildOptions,
                   warnings: list[str], progress: Progress = SILENT) -> None:
    """Play every clip on what was written and store each LOD's error in the manifest."""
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


def _encode(out: Output, folder: Path, name: str, fmt: str,
            image_uris: dict[int, str] | None = None) -> list[tuple[Path, list]]:
    """The files of one output, each as the bytes-like pieces to write."""
    if fmt == "glb":
        return [(folder / name, glb_chunks(out, image_uris))]
    bin_name = name.rsplit(".", 1)[0] + ".bin"
    text, pieces = gltf_chunks(out, bin_name, image_uris)
    return [(folder / name, [text]), (folder / bin_name, pieces)]


TEXTURES = ("embed", "reference")
EXTENSIONS = {"image/png": "png", "image/jpeg": "jpg", "image/webp": "webp", "image/ktx2": "ktx2"}


def _image_files(ch: Character, folder: Path, stem: str
                 ) -> tuple[list[tuple[Path, bytes]], dict[int, str]]:
    """`--textures reference`: each distinct input image once, as `<stem>.image<i>.<ext>`.

    Returns the files and, per image index, the URI every output refers to it by. Images that
    cannot be read are left out (the writer keeps their reference and warns).
    """
    files: list[tuple[Path, bytes]] = []
    uris: dict[int, str] = {}
    by_content: dict[bytes, str] = {}
    for i in range(len(ch.doc.json.get("images", []))):
        try:
            data, mime = image_data(ch.doc, i)
        except Exception:  # noqa: BLE001  (the writer reports it, once per file)
            continue
        if data not in by_content:
            name = f"{stem}.image{i}.{EXTENSIONS.get(mime, 'bin')}"
            files.append((folder / name, data))
            by_content[data] = urllib.parse.quote(name)
        uris[i] = by_content[data]
    return files, uris


def _backend(mesh_plan: mesh_lods.MeshPlan) -> str | None:
    return next((p.layout.backend for p in mesh_plan.primitives.values() if p.layout), None)


@contextmanager
def _simplifier_named(name: str) -> Iterator[None]:
    """A simplifier asked for by name that is not installed is a usage error."""
    try:
        yield
    except ImportError as exc:
        raise UsageError(f"--simplifier {name}: {exc}",
                         hint="install it, or use --simplifier auto") from exc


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


POSE_SAMPLES = 8  # poses of the animations the simplifier weighs: enough to see every limb bend
SKIN_BLOCK = 32768  # vertices skinned at once: the blend matrices of a block stay a few MB


def _skin_into(doc, node: int, pose, world: np.ndarray, frames: list[np.ndarray]) -> None:
    """anim.skinned_positions of each primitive p of `node`'s mesh, written as float32 into
    frames[p] (V, 3 * T) (pose t in columns 3t..3t+2); a block of vertices at a time where the
    primitive is skinned, so a big mesh never holds a (V, T * 12) float64 blend at once."""
    from skellod_cli import anim
    from skellod_cli.gltf_io.influences import influence_sets

    entry = doc.json["nodes"][node]
    prims = doc.json["meshes"][entry["mesh"]]["primitives"]
    dests = [_as_poses(f) for f in frames]
    if not all("POSITION" in p["attributes"] and influence_sets(p["attributes"]) for p in prims):
        for dest, points in zip(dests, anim.skinned_positions(doc, node, pose, world)):
            dest[:] = np.moveaxis(points, 0, 1)
        return
    matrices = anim.skin_matrices(doc, entry["skin"], world)
    morph = anim.morph_weights(doc, node, pose)
    for p, (prim, dest) in enumerate(zip(prims, dests)):
        points = anim.primitive_points(doc, prim, morph)
        joints, weights = anim.influences(doc, prim, matrices.shape[1],
                                          f"mesh {entry['mesh']} primitive {p}")
        for start in range(0, points.shape[1], SKIN_BLOCK):
            block = slice(start, start + SKIN_BLOCK)
            dest[block] = np.moveaxis(anim.skin_points(points[:, block], joints[block],
                                                       weights[block], matrices), 0, 1)


def _as_poses(columns: np.ndarray) -> np.ndarray:
    """(V, 3 * T) columns viewed as (V, T, 3); never a copy, so writes land in `columns`."""
    view = columns.view()
    view.shape = (len(columns), columns.shape[1] // 3, 3)
    return view


class Poses:
    """Positions of each skinned primitive's vertices in the sampled poses: (mesh, primitive)
    -> (V, 3 * poses) float32, read-only and stored once (callers share it, never copy it)."""

    def __init__(self, arrays: dict[tuple[int, int], np.ndarray]):
        self.arrays = arrays

    def __call__(self, mesh: int, prim: int) -> np.ndarray | None:
        return self.arrays.get((mesh, prim))

    def take(self, mesh: int, prim: int) -> np.ndarray | None:
        """The poses of (mesh, prim), forgotten here: for the last reader, so a big mesh's
        poses are freed as soon as it is simplified."""
        return self.arrays.pop((mesh, prim), None)


def _sampled_once(sample: Callable[[Character], mesh_lods.Deformation | None]):
    """`sample`, run at most once: budgets and the simplifier weigh the same poses."""
    done: dict[str, mesh_lods.Deformation | None] = {}

    def once(ch: Character) -> mesh_lods.Deformation | None:
        if "poses" not in done:
            done["poses"] = sample(ch)
        return done["poses"]

    return once


def deformation_for(ch: Character) -> mesh_lods.Deformation | None:
    """Positions of each skinned primitive's vertices in a few poses sampled from the animations.

    Returns Poses, a function (mesh, primitive) -> (V, 3 * poses) float32, or None without
    animations.
    """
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
    owner: dict[int, int] = {}
    for n in anim.skinned_nodes(doc):
        owner.setdefault(doc.json["nodes"][n]["mesh"], n)
    posed: dict[tuple[int, int], np.ndarray] = {}
    for m in owner:
        for p, prim in enumerate(doc.json["meshes"][m]["primitives"]):
            count = (doc.json["accessors"][prim["attributes"]["POSITION"]]["count"]
                     if "POSITION" in prim["attributes"] else 0)
            posed[(m, p)] = np.empty((count, 3 * len(picks)), np.float32)
    done = 0
    for c in sorted({c for c, _ in picks}):
        times = np.array([t for cc, t in picks if cc == c])
        pose = anim.sample_locals(doc, c, times)
        world = anim.world_matrices(doc, pose)
        for m, n in owner.items():
            count = len(doc.json["meshes"][m]["primitives"])
            _skin_into(doc, n, pose, world, [posed[(m, p)][:, 3 * done:3 * (done + len(times))]
                                            for p in range(count)])
        done += len(times)
    for a in posed.values():
        a.flags.writeable = False
    return Poses(posed)
