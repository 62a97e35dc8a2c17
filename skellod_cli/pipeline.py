"""`build` as a flat list of named stages: load, order, plan, then per LOD rebind, mesh, write."""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skellod_cli import config as config_mod
from skellod_cli import mesh_lods
from skellod_cli import skeleton as skeleton_mod
from skellod_cli.config import Config, LodSpec
from skellod_cli.errors import ConfigError, InputError, UsageError
from skellod_cli.gltf_io import Document, read
from skellod_cli.gltf_io.accessors import DTYPES
from skellod_cli.gltf_io.atomic import write_files
from skellod_cli.gltf_io.writer import Output, to_glb, to_gltf
from skellod_cli.ops import importance as importance_mod
from skellod_cli.ops import order as order_mod
from skellod_cli.ops import reduce as reduce_mod
from skellod_cli.ops import simplify
from skellod_cli.ops.rebind import SkinLod, skin_lod
from skellod_cli.skeleton import Skeleton

MANIFEST_VERSION = 1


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
class Character:
    """What every command derives from an input: the file, its skeleton, and the order."""

    doc: Document
    config: Config
    skeleton: Skeleton
    importance: np.ndarray          # (J,) per input joint
    effective: np.ndarray           # (J,) per input joint
    order: order_mod.Order
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class LodPlan:
    level: int
    bones: int
    spec: LodSpec | None             # None for LOD0


@dataclass
class BuildResult:
    manifest: dict
    files: list[Path]
    warnings: list[str]


Log = Callable[[str], None]


def _quiet(_: str) -> None:
    pass


# --- stages shared by every command ---------------------------------------------------------


def load_config(input_path: Path, importance: Path | None, strict: bool = True) -> Config:
    """The sidecar given, or `<stem>.skellod.yaml` beside the input, or the built-in default."""
    if importance is not None:
        return config_mod.load(Path(importance), strict)
    candidate = config_mod.sidecar_for(Path(input_path))
    return config_mod.load(candidate, strict) if candidate.exists() else config_mod.DEFAULT


def load_character(input_path: Path, importance: Path | None = None,
                   resource_root: Path | None = None, config: Config | None = None) -> Character:
    """Read the asset and the sidecar, resolve importances, sort the joints."""
    doc = read(input_path, resource_root)
    config = config or load_config(Path(input_path), importance, strict=False)
    skeleton = skeleton_mod.from_gltf(doc.json, doc.name)
    values = resolve_sidecar(config, skeleton)
    effective = importance_mod.effective(values, skeleton.parents)
    order = order_mod.sort(effective, skeleton.parents)
    notes = []
    if config.path is None:
        notes.append(f"no sidecar ({config_mod.sidecar_for(Path(input_path)).name}) found: every "
                     "joint has importance 1, so the order is the input's parents-first order; "
                     "`skellod init` writes one")
    return Character(doc=doc, config=config, skeleton=skeleton, importance=values,
                     effective=effective, order=order, notes=notes)


def resolve_sidecar(config: Config, skeleton: Skeleton) -> np.ndarray:
    """Per-joint importance; every problem of the sidecar against this skeleton at once."""
    problems = list(config.problems)
    problems += [p for spec in config.lods
                 if (p := order_mod.bones_problem(spec, len(skeleton))) is not None]
    try:
        values = importance_mod.resolve(config, skeleton)
    except ConfigError as exc:
        problems = exc.problems + problems
        raise ConfigError(sorted(problems, key=lambda p: p[0] or 0), config.file, exc.hint) from None
    if problems:
        raise ConfigError(problems, config.file)
    return values


def plan_lods(ch: Character) -> list[LodPlan]:
    """LOD0 (every joint) and one plan per sidecar LOD, with its bone count resolved."""
    plans = [LodPlan(level=0, bones=len(ch.skeleton), spec=None)]
    for level, spec in enumerate(ch.config.lods, start=1):
        plans.append(LodPlan(level=level, bones=order_mod.bone_count(spec, ch.order, ch.config.file),
                             spec=spec))
    return plans


# --- per-LOD stages -------------------------------------------------------------------------


def rebind_skins(out: Output, ch: Character, plan: LodPlan, warnings: list[str]) -> dict:
    """Rewrite every skin and the JOINTS_n/WEIGHTS_n of every primitive it deforms.

    Returns per-LOD statistics (largest influence count written).
    """
    gltf = out.json
    skins = [skin_lod(ch.skeleton, ch.order, s, plan.bones) for s in range(len(ch.skeleton.skins))]
    # (1) Skins: joints and inverse bind matrices in the output order.
    for s, (skin, lod) in enumerate(zip(gltf["skins"], skins)):
        in_joints = ch.skeleton.skins[s]
        skin["joints"] = [int(ch.skeleton.nodes[in_joints[e]]) for e in lod.entries]
        if "inverseBindMatrices" in ch.doc.json["skins"][s]:
            ibm, repaired = affine(ch.doc.accessor(ch.doc.json["skins"][s]["inverseBindMatrices"]))
            if repaired:
                warnings.append(f"skin {s}: {repaired} inverse bind matrices were not affine; "
                                "their last row is set to 0 0 0 1")
            skin["inverseBindMatrices"] = out.add_accessor(ibm[lod.entries], 5126, "MAT4")
        extras = skin.get("extras") if isinstance(skin.get("extras"), dict) else {}
        skin["extras"] = {**extras, "skellod": _skin_extras(ch, plan, lod)}
    # (2) Meshes: one copy per distinct remap, so a mesh shared by two skins is never corrupted.
    copies: dict[tuple[int, bytes], int] = {}
    used_meshes: set[int] = set()
    stats = {"max_influences": 0, "mesh_source": {}}
    for node in gltf.get("nodes", []):
        if "mesh" not in node or "skin" not in node:
            continue
        m, s = node["mesh"], node["skin"]
        key = (m, skins[s].remap.tobytes())
        if key not in copies:
            target = m if m not in used_meshes else _copy_mesh(gltf, ch.doc.json, m)
            used_meshes.add(m)
            copies[key] = target
            stats["mesh_source"][target] = m
            _rebind_mesh(out, ch, plan, target, s, skins[s], warnings, stats)
        node["mesh"] = copies[key]
    return stats


def affine(ibm: np.ndarray) -> tuple[np.ndarray, int]:
    """Inverse bind matrices (n, 16) column-major with the last row forced to 0 0 0 1.

    glTF requires affine matrices; exporters that write a zero last row mean the identity row.
    Returns the matrices and how many were changed.
    """
    last = ibm[:, [3, 7, 11, 15]]
    bad = ~np.all(np.abs(last - [0.0, 0.0, 0.0, 1.0]) <= 1e-6, axis=1)
    if not bad.any():
        return ibm, 0
    fixed = np.array(ibm, np.float32)
    fixed[np.ix_(bad, [3, 7, 11, 15])] = [0.0, 0.0, 0.0, 1.0]
    return fixed, int(bad.sum())


def common_root_warnings(ch: Character) -> list[str]:
    """Skins whose joints sit in separate node trees: only a new hierarchy could repair that."""
    out = []
    parents = ch.skeleton.node_parents
    for s, skin in enumerate(ch.doc.json["skins"]):
        tops = set()
        for n in skin["joints"]:
            while parents[n] != -1:
                n = parents[n]
            tops.add(int(n))
        if len(tops) > 1:
            out.append(f"skin {s}: its joints have no common root ({len(tops)} separate node "
                       "trees); carried into the output unchanged")
    return out


def _copy_mesh(gltf: dict, source: dict, m: int) -> int:
    """Append a copy of the input's mesh m (before any rebinding) and return its index."""
    import copy

    gltf["meshes"].append(copy.deepcopy(source["meshes"][m]))
    return len(gltf["meshes"]) - 1


def _rebind_mesh(out: Output, ch: Character, plan: LodPlan, m: int, s: int, lod: SkinLod,
                 warnings: list[str], stats: dict) -> None:
    doc = ch.doc
    skin_size = len(ch.skeleton.skins[s])
    for p, prim in enumerate(out.json["meshes"][m]["primitives"]):
        attrs = prim["attributes"]
        sets = _influence_sets(attrs)
        if not sets:
            continue
        where = f"mesh {m} primitive {p}"
        joints = np.concatenate([doc.accessor(attrs[f"JOINTS_{i}"]) for i in sets], axis=1)
        weights = np.concatenate([doc.floats(attrs[f"WEIGHTS_{i}"]) for i in sets], axis=1)
        w_acc = doc.json["accessors"][attrs[f"WEIGHTS_{sets[0]}"]]
        j_acc = doc.json["accessors"][attrs[f"JOINTS_{sets[0]}"]]
        bad = (joints >= skin_size) & (weights > 0)
        if bad.any():
            raise InputError(f"{where}: JOINTS index {int(joints[bad].max())} is past the "
                             f"{skin_size} joints of skin {s}", doc.name)
        capacity = joints.shape[1]
        limit = capacity if plan.spec is None else min(plan.spec.max_influences, capacity)
        # a vertex with no weight follows the input skin's joint 0, as players do; fold that
        empty = ~(np.where(np.isfinite(weights), weights, 0.0) > 0).any(axis=1)
        if empty.any():
            joints, weights = joints.copy(), weights.copy()
            joints[empty, 0], weights[empty, 0] = 0, 1.0
        folded = lod.remap[np.minimum(joints, skin_size - 1)]
        if plan.level == 0:
            raw = np.concatenate([doc.accessor(attrs[f"WEIGHTS_{i}"]) for i in sets], axis=1)
            off = reduce_mod.not_normalized(raw, w_acc["componentType"])
            if off:
                warnings.append(f"{where}: {off} vertices' weights do not sum to 1; renormalized")
        w_type = w_acc["componentType"] if w_acc["componentType"] in reduce_mod.UNITS else 5126
        cleaned = reduce_mod.clean(folded, weights, limit, reduce_mod.UNITS[w_type])
        if plan.level == 0 and empty.any():
            warnings.append(f"{where}: {int(empty.sum())} vertices have no weight; bound to the "
                            "skin's joint 0, as players do")
        stats["max_influences"] = max(stats["max_influences"], limit)
        j_type = j_acc["componentType"] if len(lod.entries) <= 256 or j_acc["componentType"] != 5121 else 5123
        stored = reduce_mod.stored_weights(cleaned, w_type)
        for i in sets:
            attrs.pop(f"JOINTS_{i}")
            attrs.pop(f"WEIGHTS_{i}")
        for i in range(cleaned.joints.shape[1] // 4):
            cols = slice(4 * i, 4 * i + 4)
            attrs[f"JOINTS_{i}"] = out.add_accessor(
                cleaned.joints[:, cols].astype(DTYPES[j_type]), j_type, "VEC4")
            attrs[f"WEIGHTS_{i}"] = out.add_accessor(stored[:, cols], w_type, "VEC4",
                                                     normalized=w_type != 5126)


def _influence_sets(attrs: dict) -> list[int]:
    sets = []
    while f"JOINTS_{len(sets)}" in attrs and f"WEIGHTS_{len(sets)}" in attrs:
        sets.append(len(sets))
    return sets


def _skin_extras(ch: Character, plan: LodPlan, lod: SkinLod) -> dict:
    old = ch.order.new_to_old[lod.positions]
    return {
        "version": MANIFEST_VERSION,
        "lod": plan.level,
        "bones": plan.bones,
        "order": [int(x) for x in lod.positions],
        "importance": [_num(ch.importance[j]) for j in old],
        "effective_importance": [_num(ch.effective[j]) for j in old],
    }


# --- build ----------------------------------------------------------------------------------


def build(input_path: Path, options: BuildOptions = BUILD_DEFAULTS, log: Log = _quiet) -> BuildResult:
    """Read, order, and write every LOD plus the manifest. Nothing is written if any step fails."""
    input_path = Path(input_path)
    if options.format not in ("glb", "gltf"):
        raise UsageError(f"unknown format '{options.format}'; use glb or gltf")
    ch = load_character(input_path, options.importance, options.resource_root)
    warnings = list(ch.notes) + common_root_warnings(ch)
    plans = plan_lods(ch)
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
        lods.append(_lod_entry(ch, plan, name, out, stats))
    manifest = _manifest(ch, input_path, lods)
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
    _refuse_overwriting_inputs(ch, input_path, [p for p, _ in files])
    write_files(files)
    if options.verify:
        log("verifying")
        _record_errors(input_path, manifest_path, manifest, options, warnings)
    return BuildResult(manifest=manifest, files=[p for p, _ in files], warnings=warnings)


def _record_errors(input_path: Path, manifest_path: Path, manifest: dict, options: BuildOptions,
                   warnings: list[str]) -> None:
    """Play every clip on what was written and store each LOD's error in the manifest."""
    from skellod_cli import verify

    report = verify.run(input_path, manifest_path,
                        verify.VerifyOptions(resource_root=options.resource_root))
    for lod, measured in zip(manifest["lods"], report["lods"]):
        lod["max_error"] = measured["max_error"]
        lod["max_error_rel"] = measured["max_error_rel"]
        if not measured["passed"]:
            warnings.append(f"LOD{lod['level']}: deviation {measured['max_error_rel']:.3g} of the "
                            f"size is over its bound {measured.get('allowed')}")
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


def chain_output(ch: Character, plans: list[LodPlan], mesh_plan: mesh_lods.MeshPlan,
                 outputs: list[tuple[Output, dict]], mesh_options: mesh_lods.MeshOptions) -> Output:
    """One document holding every LOD: LOD0's nodes as in the input, and for each mesh node one
    node per coarser LOD (linked with MSFT_lod), whose primitives read prefixes of LOD0's
    vertex buffers and use that LOD's reduced skin."""
    chain = Output(ch.doc)
    stats0 = rebind_skins(chain, ch, plans[0], [])
    mesh_lods.apply(chain, mesh_plan, 0, stats0["mesh_source"],
                    dataclasses.replace(mesh_options, source_attribute=False))
    gltf = chain.json
    skin_copies: dict[tuple[int, int], int] = {}
    for n in range(len(gltf.get("nodes", []))):
        node = gltf["nodes"][n]
        if "mesh" not in node:
            continue
        ids = []
        for plan, (out_k, stats_k) in zip(plans[1:], outputs[1:]):
            k = plan.level
            node_k = out_k.json["nodes"][n]
            mesh_k = out_k.json["meshes"][node_k["mesh"]]
            m_in = stats_k["mesh_source"].get(node_k["mesh"], node_k["mesh"])
            base = gltf["meshes"][node["mesh"]]
            new_mesh = {key: copy.deepcopy(v) for key, v in mesh_k.items() if key != "primitives"}
            new_mesh["primitives"] = [
                _chain_primitive(chain, out_k, prim_k, base["primitives"][p],
                                 mesh_plan.primitives.get((m_in, p)), k)
                for p, prim_k in enumerate(mesh_k["primitives"])]
            gltf["meshes"].append(new_mesh)
            lod_node = {"name": f"{node.get('name', f'node{n}')}_LOD{k}",
                        "mesh": len(gltf["meshes"]) - 1}
            if "skin" in node_k:
                key = (k, node_k["skin"])
                if key not in skin_copies:
                    skin = copy.deepcopy(out_k.json["skins"][node_k["skin"]])
                    if "inverseBindMatrices" in skin:
                        skin["inverseBindMatrices"] = chain.add_accessor(
                            out_k.values(skin["inverseBindMatrices"]), 5126, "MAT4")
                    gltf["skins"].append(skin)
                    skin_copies[key] = len(gltf["skins"]) - 1
                lod_node["skin"] = skin_copies[key]
            gltf["nodes"].append(lod_node)
            ids.append(len(gltf["nodes"]) - 1)
        if ids:
            node.setdefault("extensions", {})["MSFT_lod"] = {"ids": ids}
            extras = node.get("extras") if isinstance(node.get("extras"), dict) else {}
            node["extras"] = {**extras, "MSFT_screencoverage": _coverage(plans)}
    if any("MSFT_lod" in nd.get("extensions", {}) for nd in gltf.get("nodes", [])):
        used = gltf.setdefault("extensionsUsed", [])
        if "MSFT_lod" not in used:
            used.append("MSFT_lod")
    return chain


def _chain_primitive(chain: Output, out_k: Output, prim_k: dict, base: dict,
                     entry: mesh_lods.PrimitiveLayout | None, level: int) -> dict:
    """LOD `level`'s primitive in the chain: skin data of its own, the rest prefixes of LOD0's."""
    prim = {key: copy.deepcopy(v) for key, v in prim_k.items()
            if key not in ("attributes", "indices", "targets")}
    lay = entry.layout if entry else None
    n_k = lay.prefix[level] if lay else None
    attrs = {}
    for name, index in prim_k["attributes"].items():
        if name.startswith(("JOINTS_", "WEIGHTS_")):
            # the LOD file's own skin data, already in the coarsest-first order and cut to n_k
            attrs[name] = chain.like_from(out_k, index, out_k.values(index))
        elif name in base["attributes"]:
            attrs[name] = (chain.add_prefix(base["attributes"][name], n_k) if lay
                           else base["attributes"][name])
    prim["attributes"] = attrs
    if "targets" in base:
        prim["targets"] = [{name: chain.add_prefix(a, n_k) if lay else a for name, a in t.items()}
                           for t in base["targets"]]
    if lay:
        prim["indices"] = mesh_lods._indices(chain, lay.indices[level], n_k)
    elif "indices" in base:
        prim["indices"] = base["indices"]
    return prim


def _coverage(plans: list[LodPlan]) -> list[float]:
    """Screen coverage below which each LOD gives way: the sidecar's, else halving per level."""
    out = [0.5]
    for plan in plans[1:]:
        given = plan.spec.screen_coverage if plan.spec else None
        out.append(given if given is not None else round(out[-1] / 2, 6))
    return out


def _refuse_overwriting_inputs(ch: Character, input_path: Path, outputs: list[Path]) -> None:
    inputs = {input_path.resolve()}
    if ch.config.path:
        inputs.add(ch.config.path.resolve())
    for buf in ch.doc.json.get("buffers", []):
        uri = buf.get("uri")
        if isinstance(uri, str) and not uri.startswith("data:"):
            inputs.add((input_path.parent / uri).resolve())
    for path in outputs:
        if path.resolve() in inputs:
            raise UsageError(f"output {path} would overwrite an input file",
                             hint="choose another output folder with -o")


def _lod_entry(ch: Character, plan: LodPlan, name: str, out: Output, stats: dict) -> dict:
    triangles, vertices = _mesh_counts(out)
    k = plan.bones
    entry = {
        "level": plan.level,
        "file": name,
        "bones": k,
        "importance_threshold": _num(ch.order.effective[k - 1]),
        "threshold_exact": order_mod.threshold_exact(ch.order, k),
        "triangles": triangles,
        "vertices": vertices,
        "max_influences": stats["max_influences"],
    }
    if stats.get("primitives"):
        entry["simplifier_error"] = round(stats["simplifier_error"], 8)
        entry["primitives"] = stats["primitives"]
    if plan.spec is not None:
        entry["triangle_fraction"] = plan.spec.triangles
        if plan.spec.max_error is not None:
            entry["max_error_allowed"] = plan.spec.max_error
        if plan.spec.screen_coverage is not None:
            entry["screen_coverage"] = plan.spec.screen_coverage
    return entry


def _mesh_counts(out: Output) -> tuple[int, int]:
    """Triangles and vertices of every mesh primitive (each mesh counted once)."""
    triangles = vertices = 0
    seen_positions: set[int] = set()
    for mesh in out.json.get("meshes", []):
        for prim in mesh["primitives"]:
            pos = prim["attributes"].get("POSITION")
            if pos is None:
                continue
            n = len(out.values(pos))
            if pos not in seen_positions:
                vertices += n
                seen_positions.add(pos)
            if prim.get("mode", 4) == 4:
                count = len(out.values(prim["indices"])) if "indices" in prim else n
                triangles += count // 3
    return triangles, vertices


def _manifest(ch: Character, input_path: Path, lods: list[dict]) -> dict:
    order, sk = ch.order, ch.skeleton
    joints = []
    from skellod_cli.ops import runtime

    rest = runtime.rest_relative(ch.doc, sk, order)
    for pos, j in enumerate(order.new_to_old):
        joints.append({
            "name": sk.names[j],
            "node": int(sk.nodes[j]),
            "parent": int(order.parents[pos]),
            "importance": _num(ch.importance[j]),
            "effective_importance": _num(ch.effective[j]),
            "rest_relative": [_num(float(f"{x:.9g}")) for x in rest[pos]],
        })
    skins = [{"skin": s, "joints": [int(x) for x in np.sort(order.old_to_new[sk.skins[s]])]}
             for s in range(len(sk.skins))]
    digest = hashlib.sha256(input_path.read_bytes()).hexdigest()
    return {
        "skellod": MANIFEST_VERSION,
        "input": {"file": input_path.name, "sha256": digest},
        "joints": joints,
        "skins": skins,
        "lods": lods,
    }


def _num(x: float) -> float | int:
    """JSON number: integers stay integers so manifests read as the sidecar was written."""
    x = float(x)
    return int(x) if x.is_integer() and abs(x) < 2**53 else x
