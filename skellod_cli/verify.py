"""`verify`: play every animation on the input and on each LOD and measure how far vertices move.

Per skinned node (node indices are the same in the input and every LOD file) each primitive of
the LOD is compared with the same primitive of the input, vertex by vertex: through the LOD's
`_SKELLOD_SOURCE` attribute (the input vertex of each LOD vertex) when a mesh was simplified,
else one to one. Distances are absolute, in the asset's units; the relative figures divide by
the diagonal of the input's skinned bind-pose bounding box. LOD0 must match within
`LOD0_TOLERANCE` of it (float32 storage); other LODs within their `max_error_allowed`.

`error_curve` runs the design note's runtime loop for every bone count k on the input mesh, so
an artist can see where removing bones starts to hurt.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skellod_cli import anim
from skellod_cli import skeleton as skeleton_mod
from skellod_cli.character import Character
from skellod_cli.errors import InputError, UsageError
from skellod_cli.gltf_io import Document, read, resources
from skellod_cli.gltf_io.atomic import write_files
from skellod_cli.ops import order as order_mod
from skellod_cli.ops import runtime

NAME = "verify"
MANIFEST_VERSION = 1
LOD0_TOLERANCE = 1e-5      # LOD0 is the input reordered: float32 rounding only, as a size fraction
SOURCE_ATTRIBUTE = "_SKELLOD_SOURCE"
CHUNK_FRAMES = 64          # frames skinned at once; bounds memory on long clips
REST_POSE = "(rest pose)"


@dataclass(frozen=True)
class VerifyOptions:
    clips: tuple[str, ...] = ()              # clip names or indices ("0"); empty = every clip
    fps: float = 30.0                        # samples per second, plus every key time
    times: tuple[float, ...] | None = None   # explicit sample times (seconds) instead of fps
    max_error: float | None = None           # allowed deviation as a fraction of the diagonal;
                                             # None: each LOD's `max_error_allowed`, if any
    resource_root: Path | None = None        # folder the input's URIs may resolve into


VERIFY_DEFAULTS = VerifyOptions()


# --- reading --------------------------------------------------------------------------------


def read_manifest(path: Path) -> dict:
    """The manifest JSON, shape-checked. Raises InputError naming what is wrong."""
    path = Path(path)
    name = path.name
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError("manifest not found", str(path)) from None
    except OSError as exc:
        raise InputError(f"cannot read manifest: {exc.strerror}", str(path)) from None
    try:
        manifest = json.loads(raw.decode("utf-8-sig"))
    except UnicodeDecodeError:
        raise InputError("manifest is not UTF-8 text", name) from None
    except json.JSONDecodeError as exc:
        raise InputError(f"manifest is not JSON (line {exc.lineno} column {exc.colno}: "
                         f"{exc.msg})", name, hint="pass the .skellod.json that `skellod build` "
                         "wrote") from None
    if not isinstance(manifest, dict) or "skellod" not in manifest:
        raise InputError("not a skellod manifest (no \"skellod\" version key)", name,
                         hint="pass the .skellod.json that `skellod build` wrote")
    if manifest["skellod"] != MANIFEST_VERSION:
        raise InputError(f"manifest version {manifest['skellod']!r} is not supported; "
                         f"expected {MANIFEST_VERSION}", name)
    problems = []
    if not isinstance(manifest.get("input"), dict):
        problems.append("missing \"input\"")
    if not isinstance(manifest.get("joints"), list):
        problems.append("missing \"joints\"")
    lods = manifest.get("lods")
    if not isinstance(lods, list) or not lods:
        problems.append("\"lods\" must be a non-empty list")
    else:
        for i, lod in enumerate(lods):
            if not (isinstance(lod, dict) and isinstance(lod.get("file"), str)
                    and _is_int(lod.get("level")) and _is_int(lod.get("bones"))):
                problems.append(f"lods[{i}] needs \"level\", \"bones\" and \"file\"")
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise InputError(f"manifest is inconsistent: {problems[0]}{more}", name)
    return manifest


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def check_input(manifest: dict, input_path: Path, manifest_name: str) -> None:
    """Refuse a manifest built from another file: its sha256 must be the input's."""
    expected = manifest["input"].get("sha256")
    digest = hashlib.sha256(Path(input_path).read_bytes()).hexdigest()
    if isinstance(expected, str) and expected.lower() != digest:
        raise InputError(f"was built from a different input: its sha256 {expected[:12]}... is not "
                         f"{Path(input_path).name}'s {digest[:12]}...", manifest_name,
                         hint="rebuild the LODs with `skellod build`, or pass the input they "
                              "were built from")


def lod_paths(manifest: dict, manifest_path: Path) -> list[Path]:
    """Path of each LOD file, relative to the manifest's folder and never outside it."""
    folder = Path(manifest_path).parent
    out = []
    for lod in manifest["lods"]:
        where = f"LOD{lod['level']}"
        path = resources.resolve_uri(lod["file"], folder, folder, where, Path(manifest_path).name)
        if not path.is_file():
            raise InputError(f"{where} file '{lod['file']}' not found beside the manifest",
                             Path(manifest_path).name, hint="rebuild with `skellod build`")
        out.append(path)
    return out


# --- clips ----------------------------------------------------------------------------------


def select_clips(doc: Document, options: VerifyOptions) -> list[int | None]:
    """Animation indices to play: the requested ones, or all; [None] (the rest pose) if none."""
    if options.clips:
        return list(dict.fromkeys(anim.clip_index(doc, c) for c in options.clips))
    count = len(doc.json.get("animations", []))
    return list(range(count)) if count else [None]


def sample_times(doc: Document, clip: int | None, options: VerifyOptions) -> np.ndarray:
    """(T,) float64 times at which clip `clip` is compared."""
    if clip is None:
        return np.zeros(1)
    if options.times is not None:
        times = np.asarray(options.times, np.float64).reshape(-1)
        if not len(times) or not np.all(np.isfinite(times)):
            raise UsageError("times must be one or more finite numbers (seconds)")
        return np.unique(times)
    return anim.clip_times(doc, clip, options.fps)


def clip_label(doc: Document, clip: int | None) -> str:
    if clip is None:
        return REST_POSE
    name = doc.json["animations"][clip].get("name")
    return name if isinstance(name, str) and name else f"#{clip}"


def _check_options(options: VerifyOptions) -> None:
    if not options.fps > 0:
        raise UsageError(f"fps must be greater than 0, not {options.fps}")
    if options.max_error is not None and not options.max_error >= 0:
        raise UsageError(f"max error must be 0 or more, not {options.max_error}")


# --- positions ------------------------------------------------------------------------------


def positions(doc: Document, nodes: list[int], pose: anim.Pose,
              world: np.ndarray | None = None) -> dict[tuple[int, int], np.ndarray]:
    """(node, primitive) -> world positions (T, V, 3) float64 of each primitive of `nodes`."""
    if world is None:
        world = anim.world_matrices(doc, pose)
    out = {}
    for n in nodes:
        for p, points in enumerate(anim.skinned_positions(doc, n, pose, world)):
            out[(n, p)] = points
    return out


def bind_diagonal(doc: Document, nodes: list[int] | None = None) -> float:
    """Diagonal of the bounding box of every skinned vertex in the rest pose (skinned)."""
    nodes = anim.skinned_nodes(doc) if nodes is None else nodes
    points = [p.reshape(-1, 3) for p in positions(doc, nodes, anim.sample_locals(doc, None)).values()]
    if not points:
        return 0.0
    allp = np.concatenate(points)
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    return float(np.linalg.norm(allp.max(axis=0) - allp.min(axis=0))) if len(allp) else 0.0


def vertex_maps(doc: Document, lod: Document, nodes: list[int], lod_name: str
                ) -> dict[tuple[int, int], np.ndarray | None]:
    """(node, primitive) -> input vertex index (V_lod,) int64 of each LOD vertex, None for 1:1.

    Raises InputError when the LOD's nodes, meshes or vertices do not line up with the input's.
    """
    in_nodes, lod_nodes = doc.json.get("nodes", []), lod.json.get("nodes", [])
    if len(in_nodes) != len(lod_nodes):
        raise InputError(f"has {len(lod_nodes)} nodes, the input {len(in_nodes)}; node indices "
                         "must be the input's", lod_name, hint="rebuild with `skellod build`")
    out = {}
    for n in nodes:
        entry = lod_nodes[n]
        if "mesh" not in entry or "skin" not in entry:
            raise InputError(f"node {n} is skinned in the input but not in this LOD", lod_name)
        in_prims = doc.json["meshes"][in_nodes[n]["mesh"]]["primitives"]
        lod_prims = lod.json["meshes"][entry["mesh"]]["primitives"]
        if len(in_prims) != len(lod_prims):
            raise InputError(f"node {n}'s mesh has {len(lod_prims)} primitives, the input's "
                             f"{len(in_prims)}", lod_name)
        for p, (a, b) in enumerate(zip(in_prims, lod_prims)):
            n_in, n_lod = _vertex_count(doc, a), _vertex_count(lod, b)
            source = b["attributes"].get(SOURCE_ATTRIBUTE)
            if source is not None:
                index = lod.accessor(source)[:, 0].astype(np.int64)
                if len(index) != n_lod or (len(index) and (index.min() < 0 or index.max() >= n_in)):
                    raise InputError(f"node {n} primitive {p}: {SOURCE_ATTRIBUTE} does not map "
                                     f"its {n_lod} vertices into the input's {n_in}", lod_name)
                out[(n, p)] = index
            elif n_lod == n_in:
                out[(n, p)] = None
            else:
                raise InputError(f"node {n} primitive {p} has {n_lod} vertices, the input's "
                                 f"{n_in}, and no {SOURCE_ATTRIBUTE} attribute mapping them",
                                 lod_name)
    return out


def _vertex_count(doc: Document, prim: dict) -> int:
    position = prim["attributes"].get("POSITION")
    return 0 if position is None else doc.json["accessors"][position]["count"]


def _chunks(n: int, size: int = CHUNK_FRAMES):
    for start in range(0, n, size):
        yield slice(start, min(n, start + size))


# --- run ------------------------------------------------------------------------------------


def run(input_path: Path, manifest_path: Path, options: VerifyOptions = VERIFY_DEFAULTS) -> dict:
    """Play the clips on the input and every LOD of the manifest; the deviation report.

    {"input", "manifest", "diagonal", "lods": [{"level", "file", "bones", "max_error",
    "max_error_rel", "allowed", "passed", "clips": [{"clip", "index", "frames", "max_error",
    "mean_error"}]}], "passed"}; errors in the asset's units, `*_rel` and `allowed` as
    fractions of the diagonal.
    """
    input_path, manifest_path = Path(input_path), Path(manifest_path)
    _check_options(options)
    # (1) Read and cross-check everything before playing anything.
    manifest = read_manifest(manifest_path)
    doc = read(input_path, options.resource_root)
    check_input(manifest, input_path, manifest_path.name)
    paths = lod_paths(manifest, manifest_path)
    lods = [read(p, manifest_path.parent) for p in paths]
    nodes = anim.skinned_nodes(doc)
    maps = [vertex_maps(doc, lod, nodes, p.name) for lod, p in zip(lods, paths)]
    clips = select_clips(doc, options)
    for lod, path in zip(lods, paths):
        if len(lod.json.get("animations", [])) != len(doc.json.get("animations", [])):
            raise InputError("does not have the input's animations", path.name,
                             hint="rebuild with `skellod build`")
    diagonal = bind_diagonal(doc, nodes)
    # (2) Play each clip once per document, chunk by chunk, and compare vertex by vertex.
    stats = np.zeros((len(lods), len(clips), 3))  # max, sum, count
    frames = []
    for c, clip in enumerate(clips):
        times = sample_times(doc, clip, options)
        frames.append(len(times))
        for chunk in _chunks(len(times)):
            t = times[chunk]
            ref = positions(doc, nodes, anim.sample_locals(doc, clip, t))
            for i, lod in enumerate(lods):
                got = positions(lod, nodes, anim.sample_locals(lod, clip, t))
                for key, points in got.items():
                    mapped = ref[key] if maps[i][key] is None else ref[key][:, maps[i][key]]
                    d = np.linalg.norm(points - mapped, axis=-1)
                    if d.size:
                        stats[i, c, 0] = max(stats[i, c, 0], float(np.nan_to_num(d, nan=np.inf).max()))
                        stats[i, c, 1] += float(d.sum())
                        stats[i, c, 2] += d.size
    # (3) Report against each LOD's bound.
    entries = []
    for i, lod in enumerate(manifest["lods"]):
        worst = float(stats[i, :, 0].max()) if len(clips) else 0.0
        rel = _relative(worst, diagonal)
        if lod["level"] == 0:
            allowed = LOD0_TOLERANCE
        elif options.max_error is not None:
            allowed = float(options.max_error)
        else:
            allowed = lod.get("max_error_allowed")
        entries.append({
            "level": lod["level"],
            "file": lod["file"],
            "bones": lod["bones"],
            "max_error": worst,
            "max_error_rel": rel,
            "allowed": allowed,
            "passed": bool(allowed is None or rel <= allowed),
            "clips": [{"clip": clip_label(doc, clip), "index": clip, "frames": frames[c],
                       "max_error": float(stats[i, c, 0]),
                       "mean_error": float(stats[i, c, 1] / stats[i, c, 2]) if stats[i, c, 2] else 0.0}
                      for c, clip in enumerate(clips)],
        })
    return {"input": input_path.name, "manifest": manifest_path.name, "diagonal": diagonal,
            "lods": entries, "passed": all(e["passed"] for e in entries)}


def _relative(error: float, diagonal: float) -> float:
    if diagonal > 0:
        return error / diagonal
    return 0.0 if error == 0 else float("inf")


def render(report: dict) -> str:
    """The report as text: one table per LOD with a row per clip, then the verdict."""
    lines = [f"{report['input']} against {report['manifest']}: {len(report['lods'])} LOD(s), "
             f"size (bind-pose diagonal) {report['diagonal']:.6g}"]
    failed = []
    for lod in report["lods"]:
        allowed = "no bound" if lod["allowed"] is None else f"allowed {_pct(lod['allowed'])}"
        verdict = "ok" if lod["passed"] else "OVER"
        lines.append("")
        lines.append(f"LOD{lod['level']}  {lod['bones']} bones  {lod['file']}: max "
                     f"{lod['max_error']:.6g} ({_pct(lod['max_error_rel'])}), {allowed}  {verdict}")
        width = max([len("clip")] + [len(c["clip"]) for c in lod["clips"]])
        lines.append(f"  {'clip':<{width}}  {'frames':>6}  {'max error':>12}  {'mean error':>12}")
        for c in lod["clips"]:
            lines.append(f"  {c['clip']:<{width}}  {c['frames']:>6}  {c['max_error']:>12.6g}  "
                         f"{c['mean_error']:>12.6g}")
        if not lod["passed"]:
            failed.append(f"LOD{lod['level']} deviates {_pct(lod['max_error_rel'])} of the size, "
                          f"allowed {_pct(lod['allowed'])}")
    lines.append("")
    lines.append("passed" if report["passed"] else "FAILED: " + "; ".join(failed))
    return "\n".join(lines) + "\n"


def _pct(fraction: float) -> str:
    return f"{100 * fraction:.4g}%"


# --- error curve ----------------------------------------------------------------------------


def _order_from_manifest(manifest: dict, skeleton: skeleton_mod.Skeleton, name: str
                         ) -> order_mod.Order:
    """The manifest's joint order as an Order over `skeleton`, checked against it."""
    index = {int(n): j for j, n in enumerate(skeleton.nodes)}
    try:
        nodes = [int(j["node"]) for j in manifest["joints"]]
        parents = np.array([int(j["parent"]) for j in manifest["joints"]], np.int64)
        effective = np.array([float(j["effective_importance"]) for j in manifest["joints"]])
    except (KeyError, TypeError, ValueError):
        raise InputError("manifest joints need \"node\", \"parent\" and "
                         "\"effective_importance\"", name) from None
    if sorted(nodes) != sorted(index):
        raise InputError("manifest joints are not the input's skeleton", name,
                         hint="rebuild with `skellod build`")
    new_to_old = np.array([index[n] for n in nodes], np.int64)
    old_to_new = np.empty_like(new_to_old)
    old_to_new[new_to_old] = np.arange(len(new_to_old))
    old_parent = skeleton.parents[new_to_old]
    expected = np.where(old_parent >= 0, old_to_new[np.maximum(old_parent, 0)], -1)
    if not np.array_equal(expected, parents):
        raise InputError("manifest joint parents do not match the input's hierarchy", name)
    return order_mod.Order(new_to_old=new_to_old, old_to_new=old_to_new, parents=parents,
                           effective=effective)


def error_curve(input_path: Path, manifest, options: VerifyOptions = VERIFY_DEFAULTS
                ) -> tuple[np.ndarray, np.ndarray]:
    """Largest vertex deviation of the runtime loop at every bone count.

    `manifest` is a manifest path, a manifest dict, or the input's `character.Character`.
    For k = 1..J the input mesh is skinned with `runtime.update_count(k)` world matrices (skin
    roots pinned, as the LOD skins keep them) and compared with the full pose over the clips.
    Returns ks (J,) int64 and max_error (J,) float64 in the asset's units.
    """
    _check_options(options)
    if isinstance(manifest, Character):
        doc, skeleton, order = manifest.doc, manifest.skeleton, manifest.order
    else:
        name = "manifest"
        if not isinstance(manifest, dict):
            name = Path(manifest).name
            manifest = read_manifest(Path(manifest))
            check_input(manifest, input_path, name)
        doc = read(Path(input_path), options.resource_root)
        skeleton = skeleton_mod.from_gltf(doc.json, doc.name)
        order = _order_from_manifest(manifest, skeleton, name)
    r = runtime.rig(skeleton, order, anim.first_skin_ibms(doc, skeleton))
    n = len(r)
    nodes = anim.skinned_nodes(doc)
    # Each skin's vertices depend only on which of its joints and their ancestors are animated.
    position = {int(node): j for j, node in enumerate(r.nodes)}
    depends = {}
    for node in nodes:
        joints = np.array([position[j] for j in doc.json["skins"][doc.json["nodes"][node]["skin"]]
                           ["joints"]], np.int64)
        mask = np.zeros(n, bool)
        mask[joints] = True
        depends[node] = np.flatnonzero(runtime.with_ancestors(mask, r.parents))
    states = []
    for k in range(1, n + 1):
        animated, based = runtime.states(r.parents, k, r.pinned)
        states.append(animated.astype(np.int8) + based)  # 0 rest, 1 animated, 2 sub-skeleton root
    worst = np.zeros(n)
    for clip in select_clips(doc, options):
        times = sample_times(doc, clip, options)
        for chunk in _chunks(len(times)):
            pose = anim.sample_locals(doc, clip, times[chunk])
            world = anim.world_matrices(doc, pose)
            ref = positions(doc, nodes, pose, world)
            local = runtime.joint_locals(world, r.nodes, r.parents)
            base = runtime.joint_bases(world, r.nodes, r.parents)
            cache: dict[tuple[int, bytes], float] = {}
            for k in range(1, n + 1):
                played = None
                for node in nodes:
                    state = states[k - 1][depends[node]]
                    key = (node, state.tobytes())
                    if key not in cache:
                        if state.all():  # every joint it depends on moves as in the full pose
                            cache[key] = 0.0
                        else:
                            if played is None:
                                played = world.copy()
                                played[:, r.nodes] = runtime.update_count(
                                    local, r.parents, r.rest_relative, k, base, r.pinned)
                            got = anim.skinned_positions(doc, node, pose, played)
                            cache[key] = max((float(np.linalg.norm(g - ref[(node, p)], axis=-1)
                                                    .max(initial=0.0)) for p, g in enumerate(got)),
                                             default=0.0)
                    worst[k - 1] = max(worst[k - 1], cache[key])
    return np.arange(1, n + 1, dtype=np.int64), worst


def write_curve(path: Path, ks: np.ndarray, errors: np.ndarray, lod_bones, diagonal: float) -> None:
    """Write the error curve as .csv (bones,max_error,max_error_rel) or a .png plot.

    ks (J,) int, errors (J,) float64 absolute; lod_bones: bone count of each LOD, marked on the
    plot; diagonal: the size that relative errors divide by.
    """
    path = Path(path)
    ks = np.asarray(ks)
    errors = np.asarray(errors, np.float64)
    rel = np.array([_relative(float(e), diagonal) for e in errors])
    suffix = path.suffix.lower()
    if suffix == ".csv":
        rows = ["bones,max_error,max_error_rel"]
        rows += [f"{int(k)},{e:.9g},{r:.9g}" for k, e, r in zip(ks, errors, rel)]
        write_files([(path, ("\n".join(rows) + "\n").encode())])
        return
    if suffix != ".png":
        raise UsageError(f"unknown curve format '{path.suffix}'; use .csv or .png")
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise UsageError("matplotlib is not installed", hint="pip install skellod[plot]") from None
    figure = Figure(figsize=(7, 4), dpi=100)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    axes.plot(ks, 100 * rel, marker=".", linewidth=1)
    for level, bones in enumerate(lod_bones):
        axes.axvline(bones, color="grey", linestyle="--", linewidth=0.8)
        axes.annotate(f"LOD{level}", (bones, 0), xytext=(2, 2), textcoords="offset points",
                      fontsize=8, color="grey")
    axes.set_xlabel("bones animated")
    axes.set_ylabel("max vertex deviation (% of size)")
    axes.grid(True, alpha=0.3)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    write_files([(path, buffer.getvalue())])
