"""`verify`: play every animation on the input and on each LOD and measure how far the LOD looks.

The measure is the error model of `ops.deviation`: at every sampled time, the largest distance
between the posed input surface and the posed LOD surface, through correspondences fixed in the
bind pose per skinned node (node indices are the same in the input and every LOD file). A LOD's
vertices are found in the input by their values (they are copies), so no bookkeeping has to
travel in the LOD files. Besides the total (the LOD's skin on the LOD's mesh), each LOD gets its
two causes measured apart: the bones alone (the LOD's skin on the input's mesh) and the mesh
alone (the input's skin on the LOD's mesh). Distances are in the asset's units; the relative
figures divide by the diagonal of the input's skinned bind-pose bounding box. LOD0 must match
within `LOD0_TOLERANCE` of it (float32 storage); other LODs within their `max_error` bound.
Every pair of corresponding points is measured as one fixed row over the joint matrices
(`_Linear`); meshes that morph are posed vertex by vertex and gathered (`_measure`).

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
from skellod_cli.components import FLOAT
from skellod_cli.errors import InputError, UsageError
from skellod_cli.gltf_io import Document, read, resources
from skellod_cli.gltf_io.atomic import write_files
from skellod_cli.gltf_io.influences import influence_sets
from skellod_cli.ops import deviation, runtime, skinning
from skellod_cli.ops import order as order_mod
from skellod_cli.ops import reduce as reduce_mod
from skellod_cli.progress import SILENT, Progress

MANIFEST_VERSION = 1
LOD0_TOLERANCE = 1e-5      # LOD0 is the input reordered: float32 rounding only, as a size fraction
SOURCE_ATTRIBUTE = "_SKELLOD_SOURCE"  # input vertex of each LOD vertex, in files of earlier versions
TRIANGLES = 4
CHUNK_FRAMES = 64          # frames skinned at once by the error curve; bounds memory
CHUNK_VALUES = 400_000     # verify poses this many coordinates (vertices x 3 x frames) of
                           # morphing meshes at once: few enough to stay in the processor's cache
REST_POSE = "(rest pose)"
LINEAR = True              # measure fixed rows over joint matrices (False: pose every vertex and
                           # gather, as morphing meshes always are)
LINEAR_FRAMES = 256        # frames played at once when no vertex is gathered
PROBE_POSES = 16           # poses (besides the rest pose) that settle near ties of the bind-pose
                           # correspondence (`deviation.correspond`), spread over the clips
PROBE_VALUES = 24_000_000  # at most about this many coordinates of them (fewer poses if larger)


@dataclass(frozen=True)
class VerifyOptions:
    clips: tuple[str, ...] = ()              # clip names or indices ("0"); empty = every clip
    fps: float = 30.0                        # samples per second, plus every key time
    times: tuple[float, ...] | None = None   # explicit sample times (seconds) instead of fps
    max_error: float | None = None           # allowed error as a fraction of the diagonal;
                                             # None: each LOD's `max_error` bound, if any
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


# --- matching a LOD to the input ------------------------------------------------------------


@dataclass(frozen=True)
class NodeMesh:
    """Every primitive of one node's mesh as one vertex array, in the bind pose.

    positions (V, 3) float64, triangles (F, 3) int64 (of the triangle primitives), offsets
    (P + 1,) int64: primitive p holds vertices offsets[p]:offsets[p + 1].
    """

    positions: np.ndarray
    triangles: np.ndarray
    offsets: np.ndarray


def node_mesh(doc: Document, node: int) -> NodeMesh:
    """The primitives of node `node`'s mesh concatenated: what one correspondence covers."""
    points, tris, offsets = [], [], [0]
    for prim in doc.json["meshes"][doc.json["nodes"][node]["mesh"]]["primitives"]:
        count = _vertex_count(doc, prim)
        if count:
            points.append(doc.floats(prim["attributes"]["POSITION"]))
            if prim.get("mode", TRIANGLES) == TRIANGLES:
                index = (doc.accessor(prim["indices"])[:, 0].astype(np.int64) if "indices" in prim
                         else np.arange(count, dtype=np.int64))
                tris.append(index[:len(index) - len(index) % 3].reshape(-1, 3) + offsets[-1])
        offsets.append(offsets[-1] + count)
    return NodeMesh(positions=np.concatenate(points) if points else np.zeros((0, 3)),
                    triangles=np.concatenate(tris) if tris else np.zeros((0, 3), np.int64),
                    offsets=np.asarray(offsets, np.int64))


def source_vertices(doc: Document, prim: dict, lod: Document, lod_prim: dict, where: str
                    ) -> np.ndarray:
    """(W,) int64: the input vertex each vertex of the LOD's primitive is a copy of.

    LOD vertices are copies of input vertices, so they are found by their values: every
    attribute both primitives have (and their morph targets) except the skin's, which a LOD
    rewrites. Identical input vertices may match either. Files of earlier versions that carry
    `_SKELLOD_SOURCE` fall back on it. Raises InputError when a LOD vertex matches nothing.
    """
    names = [a for a in lod_prim["attributes"] if a in prim["attributes"]
             and not a.startswith(("JOINTS_", "WEIGHTS_")) and a != SOURCE_ATTRIBUTE]
    targets = list(zip(prim.get("targets", []), lod_prim.get("targets", [])))
    mine = _vertex_rows(doc, prim["attributes"], names, [t for t, _ in targets])
    theirs = _vertex_rows(lod, lod_prim["attributes"], names, [t for _, t in targets])
    if mine.shape == theirs.shape and np.array_equal(mine, theirs):
        return np.arange(len(mine), dtype=np.int64)
    _, inverse = np.unique(np.concatenate([mine, theirs]), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    first = np.full(inverse.max(initial=-1) + 1, -1, np.int64)
    first[inverse[:len(mine)][::-1]] = np.arange(len(mine))[::-1]
    source = first[inverse[len(mine):]]
    missing = int(np.count_nonzero(source < 0))
    if not missing:
        return source
    legacy = lod_prim["attributes"].get(SOURCE_ATTRIBUTE)
    if legacy is not None:
        index = lod.floats(legacy)[:, 0]
        if (len(index) == len(theirs) and np.all(index == np.round(index))
                and (not len(index) or (index.min() >= 0 and index.max() < len(mine)))):
            return index.astype(np.int64)
    raise InputError(f"{where}: {missing} of its {len(theirs)} vertices match no vertex of the "
                     "input (a LOD's vertices are copies of the input's)", lod.name,
                     hint="verify the LODs against the input they were built from, or rebuild "
                          "them with `skellod build`")


def _vertex_rows(doc: Document, attributes: dict, names: list[str], targets: list[dict]
                 ) -> np.ndarray:
    """(V, C) float64: the values of `names` (and the targets' same attributes) side by side."""
    columns = [doc.floats(attributes[n]).reshape(len(doc.floats(attributes["POSITION"])), -1)
               for n in names]
    for target in targets:
        columns += [doc.floats(target[n]) for n in sorted(target) if n in attributes]
    return np.concatenate(columns, axis=1) + 0.0  # -0.0 and 0.0 are the same value


def check_lod(doc: Document, lod: Document, nodes: list[int], lod_name: str) -> None:
    """Raise InputError when the LOD's nodes, meshes or animations do not line up with the input's."""
    in_nodes, lod_nodes = doc.json.get("nodes", []), lod.json.get("nodes", [])
    if len(in_nodes) != len(lod_nodes):
        raise InputError(f"has {len(lod_nodes)} nodes, the input {len(in_nodes)}; node indices "
                         "must be the input's", lod_name, hint="rebuild with `skellod build`")
    if len(lod.json.get("animations", [])) != len(doc.json.get("animations", [])):
        raise InputError("does not have the input's animations", lod_name,
                         hint="rebuild with `skellod build`")
    for n in nodes:
        entry = lod_nodes[n]
        if "mesh" not in entry or "skin" not in entry:
            raise InputError(f"node {n} is skinned in the input but not in this LOD", lod_name)
        in_prims = doc.json["meshes"][in_nodes[n]["mesh"]]["primitives"]
        lod_prims = lod.json["meshes"][entry["mesh"]]["primitives"]
        if len(in_prims) != len(lod_prims):
            raise InputError(f"node {n}'s mesh has {len(lod_prims)} primitives, the input's "
                             f"{len(in_prims)}", lod_name)


@dataclass
class NodePair:
    """One skinned node of the input and of one LOD, matched in the bind pose."""

    node: int
    source: np.ndarray                  # (W,) input vertex (in the node's mesh) of each LOD vertex
    correspondence: deviation.Correspondence
    mesh_alone: deviation.Correspondence  # the same, on the input's vertices (see on_source)
    lod: NodePoser | None               # the LOD's skin on the LOD's vertices; None when its
                                        # influences are the bones' at the source vertices
    bones: NodePoser | None             # the LOD's skin on the input's vertices; None when
                                        # it is the input's own skin (the bones alone are 0)


def probe_poses(doc: Document, nodes: list[int]) -> dict[int, np.ndarray]:
    """node -> (P, V, 3) float32 world positions of its mesh's vertices (as `node_mesh` orders
    them) in the rest pose and at up to PROBE_POSES times spread over the clips, at odd
    multiples of duration / (2 count): the poses a correspondence is settled in."""
    if not nodes:
        return {}
    vertices = sum(int(node_mesh_offsets(doc, n)[-1]) for n in nodes)
    poses = int(np.clip(PROBE_VALUES // max(1, 3 * vertices) - 1, 0, PROBE_POSES))
    samples = [(None, np.zeros(1))] + (anim.spread_times(doc, poses) if poses else [])
    out: dict[int, list] = {n: [] for n in nodes}
    for clip, times in samples:
        posed = positions(doc, nodes, anim.sample_locals(doc, clip, times))
        for n in nodes:
            parts = [posed[(n, p)] for p in range(len(node_mesh_offsets(doc, n)) - 1)]
            out[n].append(np.concatenate(parts, axis=1).astype(np.float32) if parts
                          else np.zeros((len(times), 0, 3), np.float32))
    return {n: np.concatenate(v) for n, v in out.items()}


def pair_node(doc: Document, lod: Document, node: int, skeleton: skeleton_mod.Skeleton,
              max_influences: int | None, lod_name: str, same_motion: bool = False,
              poses: np.ndarray | None = None, matches: dict | None = None) -> NodePair:
    """Match node `node` of the LOD with the input's: vertices, surfaces and skins.

    same_motion: the LOD's nodes and animations are the input's (see `same_motion_as`);
    poses: the node's vertices in a few poses (`probe_poses`), which settle near ties;
    matches: the bind-pose matches of this LOD found so far, by (input mesh, LOD mesh): nodes
    that draw one mesh share its match and settle it in their own poses.
    """
    key = (doc.json["nodes"][node]["mesh"], lod.json["nodes"][node]["mesh"])
    found = matches.get(key) if matches is not None else None
    if found is None:
        found = _match_meshes(doc, lod, node, lod_name)
        if matches is not None:
            matches[key] = found
    mine, theirs, source, bind = found
    try:
        corr = deviation.settle(bind, poses)
    except ValueError as exc:
        raise InputError(f"node {node}: {exc}", lod_name) from None
    lod_prims = lod.json["meshes"][key[1]]["primitives"]
    bones = lod_skin_on_input(doc, lod, node, skeleton, max_influences, lod_name)
    # A LOD built from this input holds, at each vertex, the influences the bones alone give its
    # source vertex: with the input's motion its posed vertices are those, and need no skinning
    # of their own.
    same = all(_same_influences(lod, node, p, b, bones[p], source[theirs.offsets[p]:
                                                                 theirs.offsets[p + 1]]
                                - mine.offsets[p])
               for p, b in enumerate(lod_prims) if _vertex_count(lod, b))
    return NodePair(node=node, source=source, correspondence=corr,
                    mesh_alone=deviation.on_source(corr, source),
                    lod=None if same and same_motion else NodePoser(lod, node),
                    bones=None if _skin_unchanged(doc, lod, node, bones)
                    else NodePoser(doc, node, bones, skin_doc=lod))


def _match_meshes(doc: Document, lod: Document, node: int, lod_name: str
                  ) -> tuple[NodeMesh, NodeMesh, np.ndarray, deviation.Match]:
    """Node `node`'s mesh in the input and in the LOD, the input vertex of each LOD vertex and
    the bind-pose match of the two surfaces."""
    in_prims = doc.json["meshes"][doc.json["nodes"][node]["mesh"]]["primitives"]
    lod_prims = lod.json["meshes"][lod.json["nodes"][node]["mesh"]]["primitives"]
    mine, theirs = node_mesh(doc, node), node_mesh(lod, node)
    source = []
    for p, (a, b) in enumerate(zip(in_prims, lod_prims)):
        if _vertex_count(lod, b):
            if not _vertex_count(doc, a):
                raise InputError(f"node {node} primitive {p} has vertices the input's has not",
                                 lod_name)
            source.append(source_vertices(doc, a, lod, b, f"node {node} primitive {p}")
                          + mine.offsets[p])
    source = np.concatenate(source) if source else np.zeros(0, np.int64)
    try:
        bind = deviation.match(mine.positions, mine.triangles, theirs.positions,
                               theirs.triangles, source)
    except ValueError as exc:
        raise InputError(f"node {node}: {exc}", lod_name) from None
    return mine, theirs, source, bind


def _skin_unchanged(doc: Document, lod: Document, node: int, bones: list) -> bool:
    """Whether the LOD's skin on the input's vertices (`bones`, per primitive) is the input's
    own: the same joints with the same inverse bind matrices, and at every vertex the same
    weight on each joint to float32 precision (LOD skins store weights re-quantized)."""
    s_in, s_lod = doc.json["nodes"][node]["skin"], lod.json["nodes"][node]["skin"]
    in_joints, lod_joints = doc.json["skins"][s_in]["joints"], lod.json["skins"][s_lod]["joints"]
    if sorted(in_joints) != sorted(lod_joints):
        return False
    entry = {j: e for e, j in enumerate(in_joints)}
    to_input = np.array([entry[j] for j in lod_joints], np.int64)
    if not np.array_equal(anim.inverse_bind_matrices(lod, s_lod),
                          anim.inverse_bind_matrices(doc, s_in)[to_input]):
        return False
    prims = doc.json["meshes"][doc.json["nodes"][node]["mesh"]]["primitives"]
    for p, influence in enumerate(bones):
        if influence is None:
            continue
        joints, weights = anim.influences(doc, prims[p], len(in_joints), f"node {node} primitive {p}")
        if not _same_weights(joints, weights, to_input[influence[0]], influence[1]):
            return False
    return True


def _same_weights(ja: np.ndarray, wa: np.ndarray, jb: np.ndarray, wb: np.ndarray) -> bool:
    """Whether two influence sets (V, I) give every vertex the same weight on each joint."""
    width = max(ja.shape[1], jb.shape[1])

    def canonical(j, w):
        j = np.pad(np.where(w > 0, j, -1), ((0, 0), (0, width - j.shape[1])), constant_values=-1)
        w = np.pad(w, ((0, 0), (0, width - w.shape[1])))
        order = np.argsort(j, axis=1, kind="stable")
        return np.take_along_axis(j, order, 1), np.take_along_axis(w, order, 1)

    (ja, wa), (jb, wb) = canonical(ja, wa), canonical(jb, wb)
    return bool(np.array_equal(ja, jb) and np.all(np.abs(wa - wb) <= 2.0 ** -24))


def _same_influences(lod: Document, node: int, p: int, prim: dict, bones, source: np.ndarray
                     ) -> bool:
    """Whether primitive p of the LOD's node has, vertex by vertex, the influences `bones`
    (joints, weights) gives its source vertices (to rounding: weights are stored quantized)."""
    if bones is None or not influence_sets(prim["attributes"]):
        return bones is None and not influence_sets(prim["attributes"])
    size = len(lod.json["skins"][lod.json["nodes"][node]["skin"]]["joints"])
    joints, weights = anim.influences(lod, prim, size, f"node {node} primitive {p}")
    b_joints, b_weights = bones[0][source], bones[1][source]
    return (joints.shape == b_joints.shape and np.array_equal(np.where(weights > 0, joints, 0),
                                                             np.where(b_weights > 0, b_joints, 0))
            and bool(np.all(np.abs(weights - b_weights) <= 1e-12)))


def lod_skin_on_input(doc: Document, lod: Document, node: int, skeleton: skeleton_mod.Skeleton,
                      max_influences: int | None, lod_name: str) -> list:
    """The LOD's skin applied to every input vertex of node `node`: per input primitive the
    influences (joints (V, I) int64 into the LOD skin, weights (V, I) float64), or None.

    As build does: a joint the LOD skin lacks gives its weight to its nearest kept ancestor, the
    strongest `max_influences` stay, and weights are quantized in the LOD's stored type.
    """
    s_in, s_lod = doc.json["nodes"][node]["skin"], lod.json["nodes"][node]["skin"]
    in_joints = doc.json["skins"][s_in]["joints"]
    lod_joints = {j: e for e, j in enumerate(lod.json["skins"][s_lod]["joints"])}
    kept = np.array([j in lod_joints for j in in_joints], bool)
    try:
        target = reduce_mod.fold_targets(kept, skeleton.skin_parents(s_in))
    except ValueError:
        raise InputError(f"node {node}: the LOD's skin has lost a root joint of the input's "
                         "skin", lod_name, hint="rebuild with `skellod build`") from None
    remap = np.array([lod_joints[in_joints[t]] for t in target], np.int64)
    lod_prims = lod.json["meshes"][lod.json["nodes"][node]["mesh"]]["primitives"]
    out = []
    for p, prim in enumerate(doc.json["meshes"][doc.json["nodes"][node]["mesh"]]["primitives"]):
        if not _vertex_count(doc, prim) or not influence_sets(prim["attributes"]):
            out.append(None)
            continue
        joints, weights = anim.influences(doc, prim, len(in_joints), f"node {node} primitive {p}")
        stored = lod_prims[p]["attributes"].get("WEIGHTS_0") if p < len(lod_prims) else None
        ctype = lod.json["accessors"][stored]["componentType"] if stored is not None else FLOAT
        units = reduce_mod.UNITS.get(ctype, reduce_mod.FLOAT_UNITS)
        limit = joints.shape[1] if max_influences is None else min(max_influences, joints.shape[1])
        cleaned = reduce_mod.clean(remap[joints], weights, limit, units)
        out.append((cleaned.joints, cleaned.weights / units))
    return out


def _vertex_count(doc: Document, prim: dict) -> int:
    position = prim["attributes"].get("POSITION")
    return 0 if position is None else doc.json["accessors"][position]["count"]


def _chunks(n: int, size: int = CHUNK_FRAMES):
    for start in range(0, n, size):
        yield slice(start, min(n, start + size))


# --- posing ---------------------------------------------------------------------------------


class NodePoser:
    """Poses every vertex of one node's mesh, planar (V, 3, T) float32 (see `ops.skinning`).

    The bind-pose points and influences are laid out once (`ops.skinning`); `influences` (per
    primitive (joints, weights), or None) replaces the primitives' own, and `skin_doc` gives the
    skin and its matrices: the LOD's skin on the input's vertices is the bones alone.
    """

    def __init__(self, doc: Document, node: int, influences: list | None = None,
                 skin_doc: Document | None = None):
        self.doc, self.node = doc, node
        self.skin_doc = skin_doc if skin_doc is not None else doc
        self.offsets = node_mesh_offsets(doc, node)
        skin_size = len(self.skin_doc.json["skins"][self.skin_doc.json["nodes"][node]["skin"]]
                        ["joints"])
        self.parts = []
        for p, prim in enumerate(self.mesh_primitives):
            if not _vertex_count(doc, prim):
                self.parts.append(None)
                continue
            base = doc.floats(prim["attributes"]["POSITION"])
            if influences is not None:
                given = influences[p]
            elif influence_sets(prim["attributes"]):
                given = anim.influences(doc, prim, skin_size, f"node {node} primitive {p}")
            else:
                given = None
            self.parts.append((prim, base, given))
        self.prepared: list | None = None  # laid out on the first `pose`, which the rows skip

    def side(self, columns: _Columns, motion: int) -> skinning.Side:
        """Every vertex of the node with its influences as columns of `columns`, moved by the
        world matrices of `motion` (see `_Columns`); a primitive without a skin follows the
        node."""
        skin = self.skin_doc.json["nodes"][self.node]["skin"]
        joints = columns.add(motion, self.skin_doc.json["skins"][skin]["joints"],
                             anim.inverse_bind_matrices(self.skin_doc, skin))
        rigid = columns.add(motion, [self.node], np.eye(4)[None])
        width = max([1] + [part[2][0].shape[1] for part in self.parts
                           if part is not None and part[2] is not None])
        count = int(self.offsets[-1])
        points = np.zeros((count, 3))
        cols = np.full((count, width), -1, np.int64)
        weights = np.zeros((count, width))
        for p, part in enumerate(self.parts):
            if part is None:
                continue
            rows = slice(self.offsets[p], self.offsets[p + 1])
            points[rows] = part[1]
            if part[2] is None:
                cols[rows, 0], weights[rows, 0] = rigid[0], 1.0
            else:
                j, w = part[2]
                cols[rows, :j.shape[1]] = np.where(w > 0, joints[j], -1)
                weights[rows, :j.shape[1]] = w
        return skinning.Side(points=points, columns=cols, weights=weights)

    @property
    def mesh_primitives(self) -> list[dict]:
        return self.doc.json["meshes"][self.doc.json["nodes"][self.node]["mesh"]]["primitives"]

    def pose(self, pose: anim.Pose, world: np.ndarray, origin: np.ndarray,
             skin_world: np.ndarray | None = None) -> np.ndarray:
        """(V, 3, T) float32 positions at the pose, minus origin (T, 3); `skin_world`
        (T, N, 4, 4) are `skin_doc`'s world matrices (default `world`)."""
        skin_world = world if skin_world is None else skin_world
        frames = len(world)
        out = np.zeros((int(self.offsets[-1]), 3, frames), np.float32)
        matrices = anim.skin_matrices(self.skin_doc, self.skin_doc.json["nodes"][self.node]["skin"],
                                      skin_world)
        morph = anim.morph_weights(self.doc, self.node, pose)
        if self.prepared is None:
            self.prepared = [None if part is None or part[2] is None
                             else skinning.prepare(part[1], *part[2]) for part in self.parts]
        for p, part in enumerate(self.parts):
            if part is None:
                continue
            prim, base, given = part
            prepared = self.prepared[p]
            rows = slice(self.offsets[p], self.offsets[p + 1])
            morphed = morph is not None and prim.get("targets") and np.any(morph)
            if prepared is not None and not morphed:
                out[rows] = skinning.skin(prepared, matrices, origin)
                continue
            points = anim.primitive_points(self.doc, prim, morph) if morphed else base[None]
            if given is not None:
                posed = anim.skin_points(points, *given, matrices)
            else:  # not skinned: the node's own transform
                m = world[:, self.node]
                posed = np.einsum("tij,tvj->tvi", m[:, :3, :3], np.broadcast_to(
                    points, (frames,) + points.shape[1:])) + m[:, None, :3, 3]
            out[rows] = (posed - origin[:, None]).transpose(1, 2, 0)
        return out


def node_mesh_offsets(doc: Document, node: int) -> np.ndarray:
    """(P + 1,) int64 first vertex of each primitive of the node's mesh, and the total."""
    counts = [_vertex_count(doc, prim)
              for prim in doc.json["meshes"][doc.json["nodes"][node]["mesh"]]["primitives"]]
    return np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)


# --- run ------------------------------------------------------------------------------------


@dataclass
class _Worst:
    """The largest total error of one LOD over one clip, the two parts, and where it was."""

    error: float = 0.0
    bones: float = 0.0
    mesh: float = 0.0
    time: float | None = None
    node: int | None = None
    vertex: int | None = None
    point: np.ndarray | None = None
    nodes: np.ndarray | None = None  # (N, 3) every node's world position at `time`


def run(input_path: Path, manifest_path: Path, options: VerifyOptions = VERIFY_DEFAULTS,
        progress: Progress = SILENT) -> dict:
    """Play the clips on the input and every LOD of the manifest; the error report.

    {"input", "manifest", "diagonal", "lods": [{"level", "file", "bones", "triangles", "error",
    "error_rel", "error_bones_rel", "error_mesh_rel", "max_error", "passed", "worst",
    "clips": [{"clip", "index", "frames", "error", "error_rel", "error_bones_rel",
    "error_mesh_rel", "worst"}]}], "passed"}. `error` is in the asset's units, `*_rel` and the
    bound `max_error` are fractions of the diagonal; `worst` names the clip, time, node and the
    joint nearest the worst point.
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
    for lod, path in zip(lods, paths):
        check_lod(doc, lod, nodes, path.name)
    clips = select_clips(doc, options)
    times = [sample_times(doc, clip, options) for clip in clips]
    skeleton = skeleton_mod.from_gltf(doc.json, doc.name) if nodes else None
    # (2) Fix each LOD's correspondence with the input in the bind pose.
    progress.task("matching LODs to the input", len(lods))
    same_motion = [same_motion_as(doc, lod) for lod in lods]
    probes = probe_poses(doc, nodes)
    pairs = []
    for entry, lod, path, same in zip(manifest["lods"], lods, paths, same_motion):
        limit = entry.get("max_influences")
        limit = limit if _is_int(limit) and limit > 0 else None
        matches: dict = {}
        pairs.append([pair_node(doc, lod, n, skeleton, limit, path.name, same, probes[n],
                                matches) for n in nodes])
        progress.advance(1, path.name)
    diagonal = bind_diagonal(doc, nodes)
    # (3) Play each clip once per document, chunk by chunk, and measure every LOD.
    worst = [[_Worst() for _ in clips] for _ in lods]
    posers = {n: NodePoser(doc, n) for n in nodes}
    progress.task("verifying", sum(len(t) for t in times) * len(lods))
    with _one_blas_thread():
        _play(doc, lods, manifest, clips, times, nodes, posers, pairs, same_motion, worst,
              progress)
    progress.done()
    # (4) Report against each LOD's bound.
    entries = []
    for i, lod in enumerate(manifest["lods"]):
        rows = [_clip_entry(doc, clip, len(times[c]), worst[i][c], diagonal, nodes)
                for c, clip in enumerate(clips)]
        top = max(range(len(rows)), key=lambda r: rows[r]["error"]) if rows else None
        error = rows[top]["error"] if rows else 0.0
        bound = _bound(lod, options)
        rel = _relative(error, diagonal)
        entries.append({
            "level": lod["level"],
            "file": lod["file"],
            "bones": lod["bones"],
            "triangles": lod.get("triangles"),
            "error": error,
            "error_rel": rel,
            "error_bones_rel": max((r["error_bones_rel"] for r in rows), default=0.0),
            "error_mesh_rel": max((r["error_mesh_rel"] for r in rows), default=0.0),
            "max_error": bound,
            "passed": bool(bound is None or rel <= bound),
            "worst": rows[top]["worst"] if rows else None,
            "clips": rows,
        })
    return {"input": input_path.name, "manifest": manifest_path.name, "diagonal": diagonal,
            "lods": entries, "passed": all(e["passed"] for e in entries)}


def _play(doc: Document, lods: list[Document], manifest: dict, clips: list, times: list,
          nodes: list[int], posers: dict, pairs: list, same_motion: list[bool],
          worst: list, progress: Progress) -> None:
    """Play each clip once per document, a chunk of frames at a time, and measure every LOD."""
    if not nodes:  # skins that deform no mesh: no vertex moves, nothing to measure
        return
    joints = np.unique(np.concatenate([[]] + [doc.json["skins"][doc.json["nodes"][n]["skin"]]
                                              ["joints"] for n in nodes])).astype(np.int64)
    # morphing vertices are posed one by one and gathered; the others are fixed rows
    gathered = [n for n in nodes if not LINEAR or _morphing([doc] + lods, n)]
    linear = _Linear([n for n in nodes if n not in gathered], posers, pairs, same_motion)
    size = (_chunk_frames(sum(int(posers[n].offsets[-1]) for n in gathered)) if gathered
            else LINEAR_FRAMES)
    for c, clip in enumerate(clips):
        for chunk in _chunks(len(times[c]), size):
            t = times[c][chunk]
            pose = anim.sample_locals(doc, clip, t)
            world = anim.world_matrices(doc, pose)
            # every posed point is relative to the joints' centre, where float32 is precise
            origin = (world[:, joints][:, :, :3, 3].mean(axis=1) if len(joints)
                      else np.zeros((len(t), 3)))
            full = {n: posers[n].pose(pose, world, origin) for n in gathered}
            motions = [(pose, world) if same else None for same in same_motion]
            for i, lod in enumerate(lods):
                if motions[i] is None:
                    lod_pose = anim.sample_locals(lod, clip, t)
                    motions[i] = (lod_pose, anim.world_matrices(lod, lod_pose))
            measured = linear.measure(world, [w for _, w in motions], origin)
            for i in range(len(lods)):
                lod_pose, lod_world = motions[i]
                part = [p for p in pairs[i] if p.node in gathered]
                _fold(worst[i][c], t, world, origin, measured[i],
                      _measure(part, pose, world, lod_pose, lod_world, origin, full, t)
                      if part else None, nodes[0])
                progress.advance(len(t), f"{clip_label(doc, clip)}: "
                                         f"LOD{manifest['lods'][i]['level']}")


def _morphing(docs: list[Document], node: int) -> bool:
    """Whether node `node`'s mesh can morph in any of `docs`: it has targets, and weights that
    are not all zero or that an animation moves."""
    for doc in docs:
        entry = doc.json["nodes"][node]
        mesh = doc.json["meshes"][entry["mesh"]]
        if not any(p.get("targets") for p in mesh["primitives"]):
            continue
        if any(entry.get("weights", [])) or any(mesh.get("weights", [])):
            return True
        if any(ch.get("target", {}).get("node") == node and ch["target"].get("path") == "weights"
               for a in doc.json.get("animations", []) for ch in a.get("channels", [])):
            return True
    return False


def same_motion_as(doc: Document, lod: Document) -> bool:
    """Whether the LOD's nodes and animations are the input's, value for value, so that the
    input's poses are the LOD's too (LOD files keep both as they were)."""
    keys = ("children", "matrix", "translation", "rotation", "scale", "weights")
    nodes = [[node.get(k) for k in keys] for node in doc.json.get("nodes", [])]
    if nodes != [[node.get(k) for k in keys] for node in lod.json.get("nodes", [])]:
        return False
    for a, b in zip(doc.json.get("animations", []), lod.json.get("animations", [])):
        if [c["target"] for c in a["channels"]] != [c["target"] for c in b["channels"]]:
            return False
        if [c["sampler"] for c in a["channels"]] != [c["sampler"] for c in b["channels"]]:
            return False
        for x, y in zip(a["samplers"], b["samplers"]):
            if x.get("interpolation", "LINEAR") != y.get("interpolation", "LINEAR"):
                return False
            for key in ("input", "output"):
                if not np.array_equal(doc.floats(x[key]), lod.floats(y[key])):
                    return False
    return len(doc.json.get("animations", [])) == len(lod.json.get("animations", []))


def _chunk_frames(vertices: int) -> int:
    """Frames posed at once: cache-sized arrays, but not so few frames that Python steps dominate."""
    return int(np.clip(CHUNK_VALUES // max(1, 3 * vertices), 8, 256))


TOTAL, BONES, MESH = 1, 2, 4  # the measures a group of rows counts in (`_Linear`)


class _Columns:
    """The table of matrices that rows are written over: one column per (motion, node, inverse
    bind matrix), so the same joint of two skins is one column when its matrices are the same.
    Motion 0 is the input's world matrices, motion i + 1 those of LOD i when it moves apart.
    Rows are then folded (`fold`) onto one column per (motion, node), its world matrix: the
    inverse bind matrices move into the rows, so each chunk of frames only gathers matrices."""

    def __init__(self):
        self.index: dict[tuple, int] = {}
        self.ibm: list[np.ndarray] = []
        self.ibms = np.zeros((0, 4, 4))        # `ibm` as one array, once rows are folded
        self.world: list[int] = []             # the (motion, node) column of each column
        self.worlds: dict[tuple, int] = {}     # (motion, node) -> its column
        self.by_motion: np.ndarray | None = None  # (C, 2) int64: (motion, node) per column

    def add(self, motion: int, nodes, ibms: np.ndarray) -> np.ndarray:
        """(n,) int64 columns of nodes (n,) with inverse bind matrices (n, 4, 4)."""
        self.by_motion = None
        out = np.empty(len(nodes), np.int64)
        for k, (node, ibm) in enumerate(zip(nodes, np.asarray(ibms, np.float64))):
            key = (motion, int(node), ibm.tobytes())
            if key not in self.index:
                self.index[key] = len(self.ibm)
                self.ibm.append(ibm)
                self.world.append(self.worlds.setdefault((motion, int(node)), len(self.worlds)))
            out[k] = self.index[key]
        return out

    def fold(self, rows: skinning.Rows, center: np.ndarray) -> skinning.Rows:
        """Rows over these columns (values relative to center (3,)) as rows over the world
        matrices that `matrices` gathers, with absolute values."""
        if len(self.ibms) != len(self.ibm):
            self.ibms = np.array(self.ibm).reshape(-1, 4, 4)
        return skinning.folded(rows, self.ibms, np.array(self.world, np.int64), center)

    def stacked(self, worlds: list[np.ndarray], origin: np.ndarray, used: np.ndarray
                ) -> np.ndarray:
        """`skinning.stack`'s M (4C, 3T) float32 of the (motion, node) columns `used` (C,),
        posed relative to origin (T, 3); worlds[k] (T, N, 4, 4) are motion k's world
        matrices."""
        motion, node = self._keys(used)
        frames = len(worlds[0])
        out = np.empty((4 * len(used), 3 * frames), np.float32)
        for k in np.unique(motion):
            cols = np.flatnonzero(motion == k)
            if cols[-1] - cols[0] + 1 == len(cols):  # a run (`used` sorted by motion)
                skinning.stack_nodes(worlds[int(k)], node[cols], origin,
                                     out=out[4 * cols[0]:4 * cols[-1] + 4])
            else:
                out.reshape(len(used), -1)[cols] = skinning.stack_nodes(
                    worlds[int(k)], node[cols], origin).reshape(len(cols), -1)
        return out

    def at(self, worlds: list[np.ndarray], frame: int, columns: np.ndarray) -> np.ndarray:
        """(E, 4, 3) float64: the world matrices (transposed top rows) of (motion, node)
        columns (E,) at one frame."""
        motion, node = self._keys(columns)
        out = np.empty((len(columns), 3, 4))
        for k in np.unique(motion):
            mine = motion == k
            out[mine] = worlds[int(k)][frame, node[mine], :3, :]
        return out.transpose(0, 2, 1)

    def _keys(self, columns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(motion, node) (C,) int64 of world columns (C,)."""
        if self.by_motion is None or len(self.by_motion) != len(self.worlds):
            keys = sorted(self.worlds.items(), key=lambda item: item[1])
            self.by_motion = np.array([k for k, _ in keys], np.int64).reshape(-1, 2)
        chosen = self.by_motion[np.asarray(columns, np.int64)]
        return chosen[:, 0], chosen[:, 1]


class _Linear:
    """Every LOD's point pairs on the given nodes as fixed rows over joint matrices.

    Skinning is linear in the joint matrices, so each pair (an input point against its LOD
    point, both fixed blends of skinned vertices) is one row over the columns of both skins;
    its distance at every frame is the norm of one row of a product (`deviation.maxima`). The
    rows of a LOD fall into groups by the measures they count in (TOTAL, BONES, MESH), as
    `_measure` counts them.
    """

    def __init__(self, nodes: list[int], posers: dict, pairs: list, same_motion: list[bool]):
        self.columns = _Columns()
        self.lods = len(pairs)
        self.groups: list[tuple] = []  # per group, the (LOD, measures) its rows count in
        if not nodes:
            self.layout = None
            return
        points = np.concatenate([np.zeros((0, 3))] + [
            posers[n].parts[p][1] for n in nodes
            for p in range(len(posers[n].parts)) if posers[n].parts[p]])
        center = (points.min(axis=0) + points.max(axis=0)) / 2 if len(points) else np.zeros(3)
        self.center = center
        self.sides = {n: posers[n].side(self.columns, 0) for n in nodes}
        parts = []  # [(LOD, measures) counted, node, PairRows]
        alike: dict[tuple, list] = {}  # parts by node and size, to find repeated ones
        for i, (lod_pairs, same) in enumerate(zip(pairs, same_motion)):
            for pair in lod_pairs:
                if pair.node not in self.sides:
                    continue
                mine = self.sides[pair.node]
                corr, alone = pair.correspondence, pair.mesh_alone

                def add(measures, rows, node=pair.node, lod=i):
                    # rows that repeat (two LODs with the same mesh alone) are measured once
                    key = (node, rows.rows.count, len(rows.rows.row))
                    for part in alike.get(key, []):
                        if _same_rows(part[2], rows):
                            part[0].append((lod, measures))
                            return
                    parts.append([[(lod, measures)], node, rows])
                    alike.setdefault(key, []).append(parts[-1])

                own = None if pair.lod is None else pair.lod.side(self.columns,
                                                                  0 if same else i + 1)
                if pair.bones is None:
                    if own is None:
                        add(TOTAL | MESH, deviation.pair_rows(alone, mine, mine, center))
                        continue
                    add(TOTAL, deviation.pair_rows(corr, mine, own, center))
                else:
                    moved = pair.bones.side(self.columns, 0)
                    if own is None:
                        add(TOTAL | BONES, deviation.displacement_rows(corr.kept, mine, moved,
                                                                       center))
                        add(BONES, deviation.displacement_rows(corr.dropped, mine, moved,
                                                               center))
                        add(TOTAL, deviation.pair_rows(alone, mine, moved, center))
                    else:
                        add(BONES, deviation.displacement_rows(
                            np.concatenate([corr.kept, corr.dropped]), mine, moved, center))
                        add(TOTAL, deviation.pair_rows(corr, mine, own, center))
                add(MESH, deviation.pair_rows(alone, mine, mine, center))
        self.groups = sorted({tuple(sorted(set(counted))) for counted, _, _ in parts})
        counts = np.array([rows.rows.count for _, _, rows in parts], np.int64)
        first = np.concatenate([[0], np.cumsum(counts)])
        rows = skinning.Rows(
            row=np.concatenate([r.rows.row + first[k] for k, (_, _, r) in enumerate(parts)]),
            col=np.concatenate([r.rows.col for _, _, r in parts]).astype(np.int64),
            value=np.concatenate([r.rows.value for _, _, r in parts]).reshape(-1, 4),
            count=int(first[-1]))
        rows = self.columns.fold(rows, center)
        # only the world matrices some row uses are gathered at every chunk, motion by motion
        used = np.unique(rows.col)
        motion, node = self.columns._keys(used)
        self.used = used[np.lexsort((node, motion))]
        rank = np.empty(int(used.max(initial=-1)) + 1, np.int64)
        rank[self.used] = np.arange(len(self.used))
        rows = skinning.Rows(row=rows.row, col=rank[rows.col], value=rows.value,
                             count=rows.count)
        self.node = np.repeat([n for _, n, _ in parts], counts).astype(np.int64)
        self.vertex = np.concatenate([r.vertex for _, _, r in parts]).astype(np.int64)
        self.corners = np.concatenate([r.corners for _, _, r in parts]).reshape(-1, 3)
        self.weights = np.concatenate([r.weights for _, _, r in parts]).reshape(-1, 3)
        group = np.repeat([self.groups.index(tuple(sorted(set(counted))))
                           for counted, _, _ in parts], counts).astype(np.int64)
        self.layout, self.block_group = skinning.prepare_rows(rows, group, near=self.node)

    def measure(self, world: np.ndarray, lod_worlds: list[np.ndarray], origin: np.ndarray
                ) -> list[tuple]:
        """Per LOD, as `_measure` gives: per frame the total, the bones alone and the mesh
        alone (T,) float64, and where(f) -> (node, vertex, point) of the worst total at frame f.
        world (T, N, 4, 4) the input's world matrices, lod_worlds those of each LOD, origin
        (T, 3) what positions are relative to."""
        frames = len(world)
        zero = np.zeros(frames)
        if self.layout is None or not self.layout.blocks:
            return [(zero, zero, zero, None) for _ in range(self.lods)]
        worlds = [world] + list(lod_worlds)
        m = self.columns.stacked(worlds, origin, self.used)
        dist, block = deviation.maxima(self.layout, self.block_group, len(self.groups), m)
        out = []
        for i in range(self.lods):
            parts = {k: [g for g, counted in enumerate(self.groups)
                         if any(lod == i and measures & k for lod, measures in counted)]
                     for k in (TOTAL, BONES, MESH)}
            total, bones, mesh = (dist[parts[k]].max(axis=0) if parts[k] else zero
                                  for k in (TOTAL, BONES, MESH))
            out.append((total, bones, mesh, self._where(parts[TOTAL], dist, block, m, worlds)))
        return out

    def _where(self, groups: list[int], dist: np.ndarray, block: np.ndarray, m: np.ndarray,
               worlds: list[np.ndarray]):
        def at(f: int) -> tuple:
            g = groups[int(np.argmax(dist[groups, f]))]
            row, _ = deviation.worst_row(self.layout, int(block[g, f]), m, f)
            node = int(self.node[row])
            blend = self.columns.fold(skinning.point_rows(
                self.sides[node], self.corners[row:row + 1], self.weights[row:row + 1],
                self.center), self.center)
            point = np.einsum("ec,ecr->r", blend.value, self.columns.at(worlds, f, blend.col))
            return node, int(self.vertex[row]), point
        return at


def _same_rows(a: deviation.PairRows, b: deviation.PairRows) -> bool:
    """Whether two parts are the same pairs (the same rows, at the same points)."""
    return all(np.array_equal(x, y) for x, y in (
        (a.rows.row, b.rows.row), (a.rows.col, b.rows.col), (a.rows.value, b.rows.value),
        (a.kind, b.kind), (a.vertex, b.vertex), (a.corners, b.corners),
        (a.weights, b.weights)))


class _one_blas_thread:
    """Limits BLAS to one thread: many small products gain nothing from threads, which only
    contend with each other (and with `batch`'s workers) for the cores."""

    def __enter__(self):
        try:
            from threadpoolctl import threadpool_limits
        except ImportError:  # without it, BLAS keeps its own setting
            self.limits = None
            return self
        self.limits = threadpool_limits(1, user_api="blas")
        return self

    def __exit__(self, *exc):
        if self.limits is not None:
            self.limits.restore_original_limits()
        return False


def _measure(pairs: list[NodePair], pose: anim.Pose, world: np.ndarray, lod_pose: anim.Pose,
             lod_world: np.ndarray, origin: np.ndarray, full: dict[int, np.ndarray],
             times: np.ndarray) -> tuple:
    """One chunk of frames of one LOD, measured on posed vertices: per frame the total error
    (the LOD's skin on its mesh), the bones alone (its skin on the input's mesh), the mesh alone
    (the input's skin on its mesh), each against the input's skin on the input's mesh, and
    where the total is worst ((node, vertex, point) per frame). `full` (V, 3, T) per node,
    relative to origin (T, 3)."""
    frames = len(times)
    total, bones, mesh = np.zeros(frames), np.zeros(frames), np.zeros(frames)
    where: list[tuple | None] = [None] * frames
    unset = np.ones(frames, bool)
    for pair in pairs:
        original = full[pair.node]
        corr = pair.correspondence
        if pair.bones is None:
            # the input's own skin: the bones alone move nothing, the mesh is the whole error
            alone = deviation.deviation_planar(pair.mesh_alone, original, original)
            parts = [alone if pair.lod is None else deviation.deviation_planar(
                corr, original, pair.lod.pose(lod_pose, lod_world, origin))]
        else:
            # the skin alone: the LOD's joints and weights, moved as the input's clips move them
            moved = pair.bones.pose(pose, world, origin)
            kept, dropped = deviation.displacements_planar(original, moved,
                                                           [corr.kept, corr.dropped])
            bones = np.maximum(bones, np.maximum(kept.error, dropped.error))
            if pair.lod is None:
                # the LOD's vertices are `moved` at their sources: its kept vertices measured
                # the same as the bones alone, and the rest follows the correspondence on the
                # input's vertices, posed by the LOD's skin (the total) and by the input's (the
                # mesh alone)
                moving, alone = deviation.deviations_planar(pair.mesh_alone, original,
                                                            [moved, original])
                parts = [kept, moving]
            else:
                parts = [deviation.deviation_planar(corr, original,
                                                    pair.lod.pose(lod_pose, lod_world, origin))]
                alone = deviation.deviation_planar(pair.mesh_alone, original, original)
        for dev in parts:
            for f in np.flatnonzero((dev.error > total) | unset):
                where[f] = (pair.node, int(dev.vertex[f]), dev.point[f] + origin[f])
            unset[:] = False
            total = np.maximum(total, dev.error)
        mesh = np.maximum(mesh, alone.error)
    return total, bones, mesh, where


def _fold(worst: _Worst, times: np.ndarray, world: np.ndarray, origin: np.ndarray,
          linear: tuple, gathered: tuple | None, first_node: int) -> None:
    """Fold one chunk of one LOD into `worst`: `linear` from `_Linear.measure` and `gathered`
    from `_measure` (or None), per frame (total, bones, mesh, where); world (T, N, 4, 4) the
    input's world matrices."""
    total, bones, mesh, where = linear
    if gathered is not None:
        total, bones, mesh = (np.maximum(a, b) for a, b in zip(linear[:3], gathered[:3]))
    frames = len(times)
    f = int(np.argmax(total)) if frames else 0
    if frames and (total[f] > worst.error or worst.time is None):
        worst.error = float(total[f])
        worst.time = float(times[f])
        if gathered is not None and gathered[0][f] > linear[0][f]:
            at = gathered[3][f]
        else:
            at = where(f) if linear[0][f] > 0 else None
        # nothing moved: the first node's first vertex, as the gathered measure names it
        worst.node, worst.vertex, worst.point = (
            at if at is not None else (first_node, 0, origin[f]))
        worst.nodes = world[f, :, :3, 3].copy()
    worst.bones = max(worst.bones, float(bones.max(initial=0.0)))
    worst.mesh = max(worst.mesh, float(mesh.max(initial=0.0)))


def _clip_entry(doc: Document, clip: int | None, frames: int, worst: _Worst, diagonal: float,
                nodes: list[int]) -> dict:
    return {"clip": clip_label(doc, clip), "index": clip, "frames": frames,
            "error": worst.error, "error_rel": _relative(worst.error, diagonal),
            "error_bones_rel": _relative(worst.bones, diagonal),
            "error_mesh_rel": _relative(worst.mesh, diagonal),
            "worst": _where(doc, clip, worst)}


def _where(doc: Document, clip: int | None, worst: _Worst) -> dict | None:
    """Clip, time, node and primitive of the worst point, and the skin joint nearest to it then."""
    if worst.time is None or worst.node is None:
        return None
    node = worst.node
    offsets = node_mesh_offsets(doc, node)
    prim = int(np.searchsorted(offsets, worst.vertex, "right") - 1)
    at = worst.nodes
    if at is None:
        at = anim.world_matrices(doc, anim.sample_locals(doc, clip, np.array([worst.time])))[0,
                                                                                          :, :3, 3]
    joints = np.asarray(doc.json["skins"][doc.json["nodes"][node]["skin"]]["joints"], np.int64)
    nearest = int(joints[np.argmin(np.linalg.norm(at[joints] - worst.point, axis=1))])
    return {"clip": clip_label(doc, clip), "time": round(worst.time, 6),
            "node": skeleton_mod.joint_name(doc.json["nodes"][node], node),
            "primitive": prim, "vertex": int(worst.vertex - offsets[prim]),
            "joint": skeleton_mod.joint_name(doc.json["nodes"][nearest], nearest)}


def _bound(lod: dict, options: VerifyOptions) -> float | None:
    """The allowed error of a manifest LOD: LOD0's fixed tolerance, the option, or the sidecar's."""
    if lod["level"] == 0:
        return LOD0_TOLERANCE
    if options.max_error is not None:
        return float(options.max_error)
    keys = ("max_error", "max_error_allowed")
    if "max_error_rel" in lod:  # earlier versions measured into `max_error`; their bound is this
        keys = ("max_error_allowed",)
    for key in keys:
        value = lod.get(key)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    return None


def _relative(error: float, diagonal: float) -> float:
    if diagonal > 0:
        return error / diagonal
    return 0.0 if error == 0 else float("inf")


def render(report: dict) -> str:
    """The report as text: per LOD its error, its two causes, where it is worst, a row per clip."""
    lines = [f"{report['input']} against {report['manifest']}: {len(report['lods'])} LOD(s), "
             f"size (bind-pose diagonal) {report['diagonal']:.6g}"]
    failed = []
    for lod in report["lods"]:
        bound = "no bound" if lod["max_error"] is None else f"bound {_pct(lod['max_error'])}"
        verdict = "ok" if lod["passed"] else "OVER"
        triangles = "" if lod.get("triangles") is None else f"  {lod['triangles']} triangles"
        lines.append("")
        lines.append(f"LOD{lod['level']}  {lod['bones']} bones{triangles}  {lod['file']}: error "
                     f"{lod['error']:.6g} ({_pct(lod['error_rel'])}), {bound}  {verdict}")
        at = _at(lod["worst"])
        lines.append(f"  bones alone {_pct(lod['error_bones_rel'])}, mesh alone "
                     f"{_pct(lod['error_mesh_rel'])}" + (f"; worst {at}" if at else ""))
        width = max([len("clip")] + [len(c["clip"]) for c in lod["clips"]])
        lines.append(f"  {'clip':<{width}}  {'frames':>6}  {'error':>12}  {'error %':>8}  "
                     f"{'bones %':>8}  {'mesh %':>8}  worst")
        for c in lod["clips"]:
            lines.append(f"  {c['clip']:<{width}}  {c['frames']:>6}  {c['error']:>12.6g}  "
                         f"{_pct(c['error_rel']):>8}  {_pct(c['error_bones_rel']):>8}  "
                         f"{_pct(c['error_mesh_rel']):>8}  " + _at(c["worst"], clip=False))
        if not lod["passed"]:
            failed.append(f"LOD{lod['level']} deviates {_pct(lod['error_rel'])} of the size, "
                          f"bound {_pct(lod['max_error'])}")
    lines.append("")
    lines.append("passed" if report["passed"] else "FAILED: " + "; ".join(failed))
    return "\n".join(lines) + "\n"


def _at(worst: dict | None, clip: bool = True) -> str:
    if not worst:
        return ""
    where = f"{worst['clip']} at " if clip else "at "
    return f"{where}{worst['time']:.4g} s near joint {worst['joint']}"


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


def error_curve(input_path: Path, manifest, options: VerifyOptions = VERIFY_DEFAULTS,
                progress: Progress = SILENT) -> tuple[np.ndarray, np.ndarray]:
    """Largest vertex deviation of the runtime loop at every bone count.

    `manifest` is a manifest path, a manifest dict, or the input's `character.Character`.
    For k = 1..J the input mesh is skinned with `runtime.update_count(k)` world matrices (skin
    roots pinned, as the LOD skins keep them) and compared with the full pose over the clips.
    Returns ks (J,) int64 and the largest vertex deviation (J,) float64 in the asset's units.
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
    clips = select_clips(doc, options)
    times_of = [sample_times(doc, clip, options) for clip in clips]
    progress.task("error curve", sum(len(t) for t in times_of))
    for clip, times in zip(clips, times_of):
        for chunk in _chunks(len(times)):
            progress.advance(chunk.stop - chunk.start, clip_label(doc, clip))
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
    progress.done()
    return np.arange(1, n + 1, dtype=np.int64), worst


def write_curve(path: Path, ks: np.ndarray, errors: np.ndarray, lod_bones, diagonal: float) -> None:
    """Write the error curve (see `curve_bytes`)."""
    write_files([(Path(path), curve_bytes(path, ks, errors, lod_bones, diagonal))])


def curve_bytes(path: Path, ks: np.ndarray, errors: np.ndarray, lod_bones, diagonal: float) -> bytes:
    """The error curve as .csv (bones,error,error_rel) or a .png plot, by `path`'s suffix.

    ks (J,) int, errors (J,) float64 absolute; lod_bones: bone count of each LOD, marked on the
    plot; diagonal: the size that relative errors divide by.
    """
    path = Path(path)
    ks = np.asarray(ks)
    errors = np.asarray(errors, np.float64)
    rel = np.array([_relative(float(e), diagonal) for e in errors])
    suffix = path.suffix.lower()
    if suffix == ".csv":
        rows = ["bones,error,error_rel"]
        rows += [f"{int(k)},{e:.9g},{r:.9g}" for k, e, r in zip(ks, errors, rel)]
        return ("\n".join(rows) + "\n").encode()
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
    return buffer.getvalue()
