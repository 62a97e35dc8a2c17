"""The mesh stage of `build`: VIPM layouts per primitive, applied to each LOD's output.

Layouts are computed once per input primitive for all LODs together (each LOD simplified from
the previous one), then each LOD file takes its prefix of the coarsest-first vertex order, and
the `--chain` file shares one vertex buffer between all LODs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from skellod_cli.components import FLOAT, UNSIGNED_INT, UNSIGNED_SHORT
from skellod_cli.gltf_io import Document
from skellod_cli.gltf_io.writer import Output
from skellod_cli.ops import simplify, surface
from skellod_cli.progress import SILENT, Progress

TRIANGLES = 4


@dataclass(frozen=True)
class MeshOptions:
    simplifier: str = "auto"      # "auto" or one of simplify.BACKENDS
    # Weights of the extra attributes in the simplifier's error, measured by `make bench` on
    # posed characters: the poses keep limbs bendable; normals much above 0.1 cost shape.
    normal_weight: float = 0.1    # normals (unit vectors)
    pose_weight: float = 2.0      # positions in sampled poses (in units of the mesh extent)
    lock_border: bool = False     # keep open borders (not seams) exactly, so separate pieces
                                  # meeting at a border cannot crack; costs triangle targets


MESH_DEFAULTS = MeshOptions()

# Other (normal, pose, regularize, merge copies first) settings tried for each primitive; the
# least deviating layout wins. Regularized simplification (almeshopt's core only) keeps triangles
# even in size: alone it loses on most characters, but it wins where a part would otherwise
# collapse early. Copies merged only after simplifying look like seams to the simplifier, which
# then keeps their edges: worse on the Fox, far better on character-female-a.
CANDIDATES = ((0.0, 0.0, False, True), (0.5, 1.0, False, True), (0.0, 4.0, False, True),
              (0.02, 1.0, False, True), (0.1, 2.0, True, True), (0.0, 4.0, True, True),
              (0.0, 8.0, False, True), (0.1, 2.0, False, False), (0.0, 0.0, False, False),
              (0.0, 4.0, False, False), (0.0, 8.0, False, False))
PROBES = 2048        # dropped vertices measured per LOD when choosing between weightings
MEAN_WEIGHT = 2.0    # the mean distance's share of that choice: the largest alone is one vertex
SCORED_FRAMES = 9    # the rest pose and the sampled poses
# The choice is also measured at poses the simplifier does not weigh (between the weighed ones),
# so a layout that fits only those does not win: about this many more.
EXTRA_POSES = 8
MAX_POSED_VERTICES = 200_000  # meshes larger than this are measured at the weighed poses only
# After the choice, the vertex that deviates most in each LOD is kept, one more per round, for
# as long as that lowers the deviation: a feature that collapses early (a tip, an ear) stays.
KEEP_ROUNDS = 8
MAX_SCORED_TRIANGLES = 25_000  # above this a primitive is simplified with the default weighting
BIG_POSES = 4        # and weighs at most this many of the sampled poses,
BIG_POSE_VALUES = 4_000_000  # and at most about this many pose coordinates (at least one pose):
                             # each attribute column costs the core ~23 bytes per vertex


@dataclass
class PrimitiveLayout:
    """How one input primitive is simplified: `layout` is None when it is kept as it is."""

    mesh: int
    primitive: int
    status: str                     # simplified, unskinned, too-small, not-triangles
    layout: simplify.VipmLayout | None = None


@dataclass
class MeshPlan:
    fractions: tuple[float, ...]    # per LOD, the fraction of triangles kept (nested: non-increasing)
    primitives: dict[tuple[int, int], PrimitiveLayout] = field(default_factory=dict)

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for p in self.primitives.values():
            out[p.status] = out.get(p.status, 0) + 1
        return dict(sorted(out.items()))


# A function giving extra per-vertex attributes (n, k) float32 for (mesh, primitive), or None.
Deformation = Callable[[int, int], "np.ndarray | None"]


def plan(doc: Document, fractions: list[float], options: MeshOptions = MESH_DEFAULTS,
         deformation: Deformation | None = None, progress: Progress = SILENT) -> MeshPlan:
    """Simplify every triangle primitive of the input for all LOD fractions at once.

    fractions[0] must be 1.0; later ones are clamped so each LOD is nested in the one before.
    `progress` counts the primitives, naming the one being simplified.
    """
    nested = [1.0]
    for f in fractions[1:]:
        nested.append(min(nested[-1], f))
    result = MeshPlan(fractions=tuple(nested))
    if all(f >= 1.0 for f in nested):
        return result
    skinned = {node["mesh"] for node in doc.json.get("nodes", []) if "mesh" in node and "skin" in node}
    sim = simplify.SimplifyOptions(backend=options.simplifier, lock_border=options.lock_border)
    # (1) The primitives that can be simplified.
    parts = []
    for m, mesh in enumerate(doc.json.get("meshes", [])):
        for p, prim in enumerate(mesh["primitives"]):
            key = (m, p)
            attrs = prim["attributes"]
            if prim.get("mode", TRIANGLES) != TRIANGLES or "POSITION" not in attrs:
                result.primitives[key] = PrimitiveLayout(m, p, "not-triangles")
                continue
            positions = _float32(doc, attrs["POSITION"])
            n = len(positions)
            # views of the stored values where they already are float32 / uint32
            indices = (doc.accessor(prim["indices"])[:, 0].astype(np.uint32, copy=False)
                       if "indices" in prim else np.arange(n - n % 3, dtype=np.uint32))
            if indices.size // 3 < simplify.MIN_TRIANGLES or (indices.size and indices.max() >= n):
                result.primitives[key] = PrimitiveLayout(m, p, "too-small")
                continue
            parts.append((m, p, prim, positions, indices))
    progress.task("simplifying meshes", len(parts))
    # (2) One error for the whole character decides each primitive's share of the triangles.
    scales = mesh_scales(doc)
    budgets = simplify.shared_budget(
        [(positions * np.float32(scales.get(m, 1.0)), indices)
         for m, _, _, positions, indices in parts], nested, sim)
    # (3) Each primitive's nested LODs.
    extra_poses = _ExtraPoses(doc)
    for (m, p, prim, positions, indices), budget in zip(parts, budgets):
        progress.advance(1, f"mesh {m} primitive {p}")
        identical = identical_vertices(doc, prim, len(positions))
        # the poses are not kept here: _best_layout lets go of a big primitive's early
        layout = _best_layout(doc, prim, positions, indices, list(budget),
                              deformation(m, p) if deformation and m in skinned else None,
                              options, sim, identical,
                              extra_poses.frames(m, p, len(positions)) if m in skinned else None,
                              scales.get(m, 1.0))
        status = "simplified" if m in skinned else "unskinned"
        result.primitives[(m, p)] = PrimitiveLayout(m, p, status, layout)
    result.primitives = dict(sorted(result.primitives.items()))
    progress.done()
    return result


def _float32(doc: Document, index: int) -> np.ndarray:
    """Accessor `index` as float32 (n, k): the stored values themselves (read-only) when they
    are floats, so no float64 copy of a big mesh is made or cached."""
    if doc.json["accessors"][index]["componentType"] == FLOAT:
        return doc.accessor(index)
    return doc.floats(index).astype(np.float32)


def mesh_scales(doc: Document) -> dict[int, float]:
    """Mesh index -> how many world units one unit of its positions spans at rest, for the
    first node drawing it: the node's world scale, or for a skinned node that of its first
    joint's world @ inverse bind matrix (skinning ignores the node's own transform)."""
    from skellod_cli import anim

    nodes = doc.json.get("nodes", [])
    if not nodes:
        return {}
    world = anim.world_matrices(doc, anim.rest_matrices(doc)[None])[0]
    out: dict[int, float] = {}
    for n, node in enumerate(nodes):
        m = node.get("mesh")
        if m is None or m in out:
            continue
        linear = world[n, :3, :3]
        skin = node.get("skin")
        if skin is not None and doc.json["skins"][skin].get("joints"):
            joint = doc.json["skins"][skin]["joints"][0]
            linear = (world[joint] @ anim.inverse_bind_matrices(doc, skin)[0])[:3, :3]
        scale = abs(float(np.linalg.det(linear))) ** (1.0 / 3.0)
        out[m] = scale if np.isfinite(scale) and scale > 0 else 1.0
    return out


def identical_vertices(doc: Document, prim: dict, n: int) -> np.ndarray | None:
    """(n,) int64 ids of the primitive's vertices: equal ids are bit-identical in every
    attribute and morph target (JOINTS_n and WEIGHTS_n included), so any one of them can stand
    for the others. None when an attribute does not have n values (nothing is welded)."""
    accessors = list(prim["attributes"].values())
    accessors += [a for target in prim.get("targets", []) for a in target.values()]
    columns = [doc.accessor(a) for a in accessors]
    if any(len(c) != n for c in columns):
        return None
    return simplify.weld_vertices(columns)[0]


def _best_layout(doc: Document, prim: dict, positions: np.ndarray, indices: np.ndarray,
                 fractions: list[float], posed: np.ndarray | None, options: MeshOptions,
                 sim: simplify.SimplifyOptions,
                 identical: np.ndarray | None = None,
                 more_frames: list[np.ndarray] | None = None,
                 scale: float = 1.0) -> simplify.VipmLayout:
    """Simplify with each weighting of `CANDIDATES`, keep the layout that deviates least, then
    keep in it the vertices that deviate most while that helps (KEEP_ROUNDS).

    The deviation is measured posed, as it will be seen: in the rest pose (`positions` times
    `scale`, in world units as the poses are), in the sampled poses and in `more_frames`
    ((n, 3) float64 world positions each), the largest distance of an
    input vertex from each LOD's surface, summed over LODs. Weighing normals and poses helps a
    bending limb and can cost a small feature elsewhere, so measuring beats trusting one
    weighting everywhere.
    """
    # a big primitive keeps the default weighting: measuring it would cost more than it gains
    others = CANDIDATES if len(indices) // 3 <= MAX_SCORED_TRIANGLES else ()
    # the rest pose in world units, as the posed frames are (`scale`: see mesh_scales)
    frames = [positions.astype(np.float64) * scale] if others else []
    if others and posed is not None and len(posed) == len(positions):
        frames += [posed[:, 3 * i:3 * i + 3].astype(np.float64) for i in range(posed.shape[1] // 3)]
    frames = frames[:SCORED_FRAMES] + (list(more_frames or []) if others else [])
    used = np.unique(indices) if others else None
    # vertices at one place in every frame (same position and skinning) are measured once
    place = simplify.weld_vertices([f + 0.0 for f in frames])[0] if others else None
    extent = (float(np.ptp(frames[0][used], axis=0).max()) or 1.0) if others else 1.0
    best, best_score = None, np.inf
    tried: set = set()
    scored: set = set()  # layouts measured: settings that give one layout again are not
    order = list(range(len(frames)))  # the best layout's most deviating frames first

    # the best layout's distances, to measure one that differs from it in a few triangles
    # (keeping one more vertex) on those alone; not where a frame is not finite
    reuse = bool(others) and all(np.isfinite(f).all() for f in frames) and len(place) < 2 ** 20
    measured = None

    def measure(layout: simplify.VipmLayout) -> tuple[float, list[int]]:
        nonlocal order, measured
        digest = _digest(layout)
        if digest in scored:  # measured already: it cannot beat the best
            return np.inf, []
        scored.add(digest)
        score, worst, share, found = _posed_deviation(layout, frames, used, place,
                                                      best_score * extent, order, measured)
        if score / extent < best_score - 1e-12:
            order = [int(f) for f in np.argsort(-np.nan_to_num(share), kind="stable")]
            measured = found if reuse else None
        return score, worst

    default = (options.normal_weight, options.pose_weight, sim.regularize, sim.merge_copies_first)
    copies = bool(others) and identical is not None and len(np.unique(identical[used])) < len(used)
    # (1) The candidates.
    for normal_weight, pose_weight, regularize, first in (default, *others):
        first = first or not copies  # without copies both ways are one
        weighting = dataclasses.replace(options, normal_weight=normal_weight, pose_weight=pose_weight)
        extra, weights = _attributes(doc, prim, positions, weighting, posed, not others)
        if not others:
            posed = None  # the only weighting: its attributes hold what the simplifier needs
        key = (None if extra is None else (normal_weight, pose_weight), regularize, first)
        if key in tried or (regularize and not simplify.can_regularize(sim)):
            continue
        tried.add(key)
        run = dataclasses.replace(sim, regularize=regularize, merge_copies_first=first)
        layout = simplify.vipm_lods(positions, indices, fractions, extra, weights, run, identical)
        if not others:
            return layout
        score, worst = measure(layout)
        if score / extent < best_score - 1e-12:
            best, best_score, best_worst = layout, score / extent, worst
            best_run = (extra, weights, run)
    if best is None:  # no layout measured finitely (non-finite poses): keep the last one
        return layout
    # (2) Keep each LOD's most deviating vertex, one more per round, while that helps
    # (fast-simplification cannot lock a vertex, and with nothing off the surface none helps).
    extra, weights, run = best_run
    keep = [np.zeros(0, np.int64) for _ in fractions]
    rounds = KEEP_ROUNDS if best.backend != "fast-simplification" else 0
    for _ in range(rounds if any(v >= 0 for v in best_worst) else 0):
        keep = [np.union1d(kept, [v]) if v >= 0 else kept for kept, v in zip(keep, best_worst)]
        layout = simplify.vipm_lods(positions, indices, fractions, extra, weights, run, identical,
                                    keep)
        score, worst = measure(layout)
        if score / extent >= best_score - 1e-12:
            break
        best, best_score, best_worst = layout, score / extent, worst
    return best


def _digest(layout: simplify.VipmLayout) -> bytes:
    """A fingerprint of a layout's vertex order and LOD triangles."""
    h = hashlib.blake2b(layout.order.tobytes())
    for lod in layout.indices:
        h.update(len(lod).to_bytes(8, "little"))
        h.update(lod.tobytes())
    return h.digest()


class _ExtraPoses:
    """More poses to measure layouts in: a skinned primitive's world positions (n, 3) float64
    at EXTRA_POSES or so times, at least two per clip at odd multiples of duration / (2 count)
    (the weighed poses sit at multiples of duration / (count + 1)), skinned by the first node
    that draws its mesh with a skin, one mesh at a time and only when asked for."""

    def __init__(self, doc: Document):
        from skellod_cli import anim

        self.doc, self.cache = doc, {}
        self.owner: dict[int, int] = {}
        for n in anim.skinned_nodes(doc):
            self.owner.setdefault(doc.json["nodes"][n]["mesh"], n)
        self.times = anim.spread_times(doc, EXTRA_POSES, least=2)

    def frames(self, mesh: int, prim: int, n: int) -> list[np.ndarray] | None:
        from skellod_cli import anim

        node = self.owner.get(mesh)
        if node is None or not self.times:
            return None
        if mesh not in self.cache:
            prims = self.doc.json["meshes"][mesh]["primitives"]
            total = sum(self.doc.json["accessors"][p["attributes"]["POSITION"]]["count"]
                        for p in prims if "POSITION" in p["attributes"])
            if total > MAX_POSED_VERTICES:
                self.cache[mesh] = None
            else:
                per_prim: list[list[np.ndarray]] = [[] for _ in prims]
                for c, times in self.times:
                    for p, points in enumerate(anim.skinned_positions(
                            self.doc, node, anim.sample_locals(self.doc, c, times))):
                        per_prim[p] += list(points)
                self.cache[mesh] = per_prim
        frames = self.cache[mesh]
        if frames is None or prim >= len(frames) or not frames[prim] or len(frames[prim][0]) != n:
            return None
        return frames[prim]


@dataclass
class _Measured:
    """What measuring one layout found, for measuring the next one with less work: per LOD k
    its triangles (`triangles[k]`, sorted keys of corner triples in corner order), and per
    (k, frame) the probes (m,) int64 ascending, their distances (m,) float64 and the key of
    the triangle each is nearest to (m,) int64."""

    triangles: dict[int, np.ndarray] = field(default_factory=dict)
    nearest: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = field(
        default_factory=dict)


def _posed_deviation(layout: simplify.VipmLayout, frames: list[np.ndarray], used: np.ndarray,
                     place: np.ndarray, bound: float = np.inf, order: list[int] | None = None,
                     before: _Measured | None = None
                     ) -> tuple[float, list[int], np.ndarray, _Measured]:
    """Sum over LODs of the largest distance of an input vertex from that LOD's surface, plus
    MEAN_WEIGHT times the mean (kept vertices count as 0), each the worst over the frames (each
    (n, 3) vertex positions of one pose).

    Only vertices the LOD dropped can be off its surface; one per place (`place` (n,) ids:
    equal where vertices coincide in every frame), at most PROBES of them, evenly spread, are
    measured, so choosing a weighting costs about the same on any mesh size. Also returns per
    LOD the input vertex farthest off (-1 for LOD0 and where none is), per frame its share
    (F,) float64 (the sum over LODs of its own largest and MEAN_WEIGHT times mean distance),
    and what was found (for `before` of the next call: a layout that differs from that one in
    a few triangles is measured on those alone, with the same result).

    The frames are measured in `order` (default: as given), every LOD at each, and it stops
    with inf as soon as the sum of what is measured reaches `bound`: such a layout cannot win,
    and a frame that deviated most for another layout, measured first, tells that soonest.
    """
    lods = []  # per LOD: (LOD index, probes, triangles (t, 3) of input vertices, their keys)
    places = len(np.unique(place[used]))
    found = _Measured()
    n = len(place)
    for k in range(1, len(layout.indices)):
        tris = layout.order[layout.indices[k].astype(np.int64)].reshape(-1, 3)
        # one probe per place the LOD no longer has: a kept place is on its surface
        gone = ~np.isin(place[used], place[tris])
        _, first = np.unique(place[used[gone]], return_index=True)
        dropped = used[gone][np.sort(first)]
        if len(tris) and len(dropped):
            at = np.linspace(0, len(dropped) - 1, min(PROBES, len(dropped))).astype(np.int64)
            keys = (tris[:, 0] * n + tris[:, 1]) * n + tris[:, 2]
            found.triangles[k] = np.unique(keys)
            lods.append((k, np.unique(dropped[at]), tris, keys))
    worst_vertices = [-1] * len(layout.indices)
    worst, mean = np.zeros(len(layout.indices)), np.zeros(len(layout.indices))
    share = np.zeros(len(frames))
    for f in range(len(frames)) if order is None else order:
        for k, probes, tris, keys in lods:
            old = None
            if before is not None and k in before.triangles and (k, f) in before.nearest:
                old = (before.triangles[k], *before.nearest[(k, f)])
            d, near = _nearest(frames[f], probes, tris, keys, old)
            found.nearest[(k, f)] = (probes, d, near)
            at = int(np.argmax(d))
            if float(d[at]) > worst[k]:
                worst[k], worst_vertices[k] = float(d[at]), int(probes[at])
            mean[k] = max(mean[k], float(d.sum()) / places)
            share[f] += float(d[at]) + MEAN_WEIGHT * float(d.sum()) / places
            if (worst + MEAN_WEIGHT * mean).sum() >= bound:
                return np.inf, worst_vertices, share, found
    total = 0.0
    for k, *_ in lods:  # summed in LOD order, as the bound it is compared with
        total += worst[k] + MEAN_WEIGHT * mean[k]
    return total, worst_vertices, share, found


# probe-triangle pairs per probe tested at most instead of a full search (which costs about
# as much as this many per probe)
INCREMENTAL_PAIRS = 256
LOOSE = 1.0 + 1e-9  # bounds are loosened by this, so rounding cannot exclude the nearest
CLOSER_BLOCK = 100_000  # probe-triangle pairs compared at once (a few MB of temporaries)


def _nearest(points: np.ndarray, probes: np.ndarray, tris: np.ndarray, keys: np.ndarray,
             old: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None
             ) -> tuple[np.ndarray, np.ndarray]:
    """Distance (m,) float64 from each probe's point (`points` (n, 3), `probes` (m,) int64
    ascending) to the nearest of the triangles `tris` (t, 3), and that triangle's key (m,).

    old: (sorted keys of another LOD's triangles, its probes, distances and nearest keys).
    A probe measured there whose nearest triangle is still here is nearer to none of the
    triangles both have, so only the triangles new here are tested against it. Any other
    probe is tested against every triangle within a bound of its distance: that to a corner
    of its old nearest triangle that is still here, else to the nearest centroid. Where that
    makes many pairs, a full search is made instead.
    """
    if old is not None:
        old_keys, old_probes, old_d, old_near = old
        n = len(points)
        added = np.flatnonzero(~_sorted_has(old_keys, keys))
        at = np.searchsorted(old_probes, probes).clip(max=max(len(old_probes) - 1, 0))
        seen = (old_probes[at] == probes) if len(old_probes) else np.zeros(len(probes), bool)
        known = seen.copy()
        known[seen] = _sorted_has(np.unique(keys), old_near[at[seen]])
        d = np.where(known, old_d[at], np.inf)
        near = np.where(known, old_near[at], -1)
        moved = np.flatnonzero(seen & ~known)
        if len(moved):
            here = np.zeros(n, bool)
            here[tris.reshape(-1)] = True
            k = old_near[at[moved]]
            corners = np.stack([k // (n * n), (k // n) % n, k % n], axis=1)
            gap = points[corners] - points[probes[moved]][:, None]
            d[moved] = np.where(here[corners], np.sqrt(np.einsum("wcj,wcj->wc", gap, gap)),
                                np.inf).min(axis=1) * LOOSE
        known = np.flatnonzero(known)
        rest = np.flatnonzero(~np.isin(np.arange(len(probes)), known))
        unbounded = rest[~np.isfinite(d[rest])]
        slabs = (_Slabs(points, tris[added], keys[added]), _Slabs(points, tris, keys))
        pairs = 2 * len(unbounded) * len(tris) + slabs[0].count(points[probes[known]], d[known])
        if pairs <= INCREMENTAL_PAIRS * len(probes):
            bounded = rest[np.isfinite(d[rest])]
            pairs += slabs[1].count(points[probes[bounded]], d[bounded])
        if pairs <= INCREMENTAL_PAIRS * len(probes):
            if len(unbounded):  # the nearest centroid bounds the distance from above
                centroids = points[tris].mean(axis=1)
                step = max(1, CLOSER_BLOCK // len(tris))
                for s in range(0, len(unbounded), step):
                    r = unbounded[s:s + step]
                    gap = points[probes[r]][:, None] - centroids[None]
                    d[r] = np.sqrt(np.einsum("wtj,wtj->wt", gap, gap).min(axis=1)) * LOOSE
            slabs[0].closer(points, probes, known, d, near)
            slabs[1].closer(points, probes, rest, d, near)
            missing = near < 0  # none within the bound (it cannot be, but rounding)
            if missing.any():
                dist, which = surface.nearest_triangles(points[probes[missing]], points[tris])
                d[missing], near[missing] = dist, keys[which]
            return d, near
    d, which = surface.nearest_triangles(points[probes], points[tris])
    return d, keys[which]


def _sorted_has(table: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(v,) bool: whether each of `values` is in `table` (sorted ascending)."""
    if not len(table):
        return np.zeros(len(values), bool)
    at = np.searchsorted(table, values).clip(max=len(table) - 1)
    return table[at] == values


class _Slabs:
    """Triangles (a, 3) sorted along the longest axis of their points, so the ones that can be
    within a distance of a point are found as one run of them: those starting within that
    distance (plus the widest triangle's width) below the point and above it."""

    def __init__(self, points: np.ndarray, tris: np.ndarray, keys: np.ndarray):
        self.corners = points[tris]
        self.lo, self.hi = self.corners.min(axis=1), self.corners.max(axis=1)
        self.keys = keys
        self.axis = int(np.argmax(np.ptp(points, axis=0)))
        starts = self.lo[:, self.axis]
        self.order = np.argsort(starts, kind="stable")
        self.starts = starts[self.order]
        self.width = float((self.hi - self.lo)[:, self.axis].max(initial=0.0))

    def runs(self, at: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First position (w,) and length (w,) of the run of each point (w, 3) within d (w,)."""
        x = at[:, self.axis]
        first = np.searchsorted(self.starts, x - d - self.width, "left")
        return first, np.searchsorted(self.starts, x + d, "right") - first

    def count(self, at: np.ndarray, d: np.ndarray) -> int:
        """Pairs `closer` would test for these points (w, 3) and distances (w,)."""
        return int(self.runs(at, d)[1].sum()) if len(self.keys) and len(at) else 0

    def closer(self, points: np.ndarray, probes: np.ndarray, which: np.ndarray, d: np.ndarray,
               near: np.ndarray) -> None:
        """Lower d[which] (and set near[which]) where a triangle is as near to the probe or
        nearer; only pairs whose bounding-box distance is within d are measured exactly."""
        if not len(which) or not len(self.keys):
            return
        first, count = self.runs(points[probes[which]], d[which])
        ends = np.cumsum(count)
        s = 0
        while s < len(which):  # blocks of probes holding about CLOSER_BLOCK pairs
            e = max(s + 1, int(np.searchsorted(ends, ends[s] - count[s] + CLOSER_BLOCK, "right")))
            w, c = which[s:e], count[s:e]
            q = np.repeat(np.arange(len(w)), c)
            offset = np.arange(len(q)) - np.repeat(np.cumsum(c) - c, c)
            t = self.order[np.repeat(first[s:e], c) + offset]
            p = points[probes[w[q]]]
            gap = np.maximum(np.maximum(self.lo[t] - p, p - self.hi[t]), 0.0)
            keep = np.einsum("ij,ij->i", gap, gap) <= d[w[q]] ** 2
            q, t, p = q[keep], t[keep], p[keep]
            s = e
            if not len(q):
                continue
            c3 = self.corners[t]
            dist = surface.point_triangle_distance(p, c3[:, 0], c3[:, 1], c3[:, 2])
            # per probe (q ascending), its nearest pair: the first holding the run's minimum
            starts = np.flatnonzero(np.r_[True, q[1:] != q[:-1]])
            low = np.fmin.reduceat(dist, starts)  # NaN only where a run holds nothing else
            at = np.where(dist == np.repeat(low, np.diff(np.r_[starts, len(q)])),
                          np.arange(len(q)), len(q))
            heads = np.minimum.reduceat(at, starts)
            heads = heads[heads < len(q)]
            better = dist[heads] <= d[w[q[heads]]]
            d[w[q[heads]][better]] = dist[heads][better]
            near[w[q[heads]][better]] = self.keys[t[heads][better]]


def _attributes(doc: Document, prim: dict, positions: np.ndarray, options: MeshOptions,
                posed: np.ndarray | None, big: bool = False
                ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Normals and posed positions, scaled so the simplifier weighs them against the extent.

    A big primitive weighs at most BIG_POSES of the poses, fewer where they would hold more
    than BIG_POSE_VALUES coordinates: meshoptimizer's memory grows by about 23 bytes per vertex
    for each attribute column (11 MB per column at 500,000 vertices, its peak with 15 columns
    is seven times the file of such a character).
    """
    attrs = prim["attributes"]
    normals = _float32(doc, attrs["NORMAL"]) if "NORMAL" in attrs else None
    if normals is not None and len(normals) != len(positions):
        normals = None
    poses = []
    if posed is not None and len(posed) == len(positions):
        poses = list(range(posed.shape[1] // 3))
        cap = max(1, min(BIG_POSES, BIG_POSE_VALUES // (3 * len(positions) or 1)))
        if big and len(poses) > cap:
            poses = poses[::math.ceil(len(poses) / cap)]
    width = (3 if normals is not None else 0) + 3 * len(poses)
    if not width:
        return None, None
    # filled column by column: no temporary of the whole (n, width) block
    out = np.empty((len(positions), width), np.float32)
    weights: list[float] = []
    if normals is not None:
        out[:, :3] = normals
        weights += [options.normal_weight] * 3
    if poses:
        # meshoptimizer compares attributes in their own units: bring poses to the extent's scale
        extent = float(np.ptp(positions, axis=0).max()) or 1.0
        for c, i in enumerate(poses, start=len(weights) // 3):
            np.divide(posed[:, 3 * i:3 * i + 3], np.float32(extent), out=out[:, 3 * c:3 * c + 3])
        weights += [options.pose_weight] * (3 * len(poses))
    return out, np.asarray(weights, np.float32)


@dataclass
class MeshResult:
    """What the mesh stage wrote into one LOD's output."""

    simplifier_error: float = 0.0    # the largest simplifier error of any primitive
    # per simplified input primitive: mesh, primitive, triangles, vertices, error (the manifest's)
    primitives: list[dict] = field(default_factory=list)


def apply(out: Output, mesh_plan: MeshPlan, level: int, mesh_source: dict[int, int],
          options: MeshOptions = MESH_DEFAULTS) -> MeshResult:
    """Give every simplified primitive of `out` its LOD `level` prefix.

    mesh_source maps each output mesh to the input mesh it was copied from.
    """
    result = MeshResult()
    if mesh_plan.fractions[level] >= 1.0 and level > 0:
        return result
    cache: dict[tuple, int] = {}
    for m_out, mesh in enumerate(out.json.get("meshes", [])):
        m_in = mesh_source.get(m_out, m_out)
        for p, prim in enumerate(mesh["primitives"]):
            entry = mesh_plan.primitives.get((m_in, p))
            if entry is None or entry.layout is None:
                continue
            lay = entry.layout
            n_k = lay.prefix[level] if level else _used_prefix(lay)
            select = lay.order[:n_k]

            def take(index: int, lay=lay, select=select) -> int:
                key = (index, id(lay), level)
                if key not in cache:
                    cache[key] = out.like(index, out.values(index)[select])
                return cache[key]

            for name in list(prim["attributes"]):
                prim["attributes"][name] = take(prim["attributes"][name])
            for target in prim.get("targets", []):
                for name in list(target):
                    target[name] = take(target[name])
            prim["indices"] = _indices(out, lay.indices[level], n_k)
            result.simplifier_error = max(result.simplifier_error, float(lay.errors[level]))
            if m_out == m_in:
                result.primitives.append({"mesh": m_in, "primitive": p,
                                            "triangles": int(lay.indices[level].size // 3),
                                            "vertices": int(n_k),
                                            "error": round(float(lay.errors[level]), 8)})
    return result


def _used_prefix(lay: simplify.VipmLayout) -> int:
    """Vertices LOD0's triangles use: the order puts unused ones last, so primitives that share
    one vertex buffer do not each carry a copy of all of it (the chain file's LOD0)."""
    return int(lay.indices[0].max()) + 1 if lay.indices[0].size else 0


def _indices(out: Output, indices: np.ndarray, vertex_count: int) -> int:
    if vertex_count <= 65535:
        return out.add_accessor(indices.astype(np.uint16), UNSIGNED_SHORT, "SCALAR")
    return out.add_accessor(indices.astype(np.uint32), UNSIGNED_INT, "SCALAR")
