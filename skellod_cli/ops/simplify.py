"""Nested mesh LODs of one triangle mesh, laid out VIPM-style (pure arrays, no glTF).

Each LOD k > 0 is simplified from LOD k-1 by edge collapses onto existing vertices, so LOD k uses
a subset of LOD k-1's vertices and every per-vertex attribute (UVs, normals, skin weights, morph
targets) carries over exactly. The vertices are then ordered coarsest-first, so LOD k uses the
prefix ``[0, prefix[k])`` of one shared vertex buffer.

Copies. An exporter may store one vertex several times (unindexed or flat-shaded meshes); given
which vertices are copies in every attribute (`identical`, from weld_vertices), each simplified
LOD uses one of them, so its vertex prefix holds no copies while LOD0 keeps the input as it is.
The copies are merged before simplifying, or (merge_copies_first=False) only in the output: kept
apart they look like seams to the seam-following pass below, which then keeps their edges.

Seams. glTF splits a vertex wherever its UV or normal differs, so one position appears as
several vertices. Positions are welded (bit-identical after -0.0 -> 0.0) to find them.

Cores. "meshoptimizer" below means either core: the almeshopt package (prebuilt wheels,
meshoptimizer 0.25) or the meshoptimizer package (an sdist, 0.22), behind MeshoptCore.

- meshoptimizer simplifies the split index buffer first. It welds by position itself, treats the
  split vertices of one position as a seam (not a border) and collapses both sides of a seam
  together, so the seam stays closed and each side keeps its own UVs. Where that stops short of
  the target (a mesh split at nearly every vertex, such as an unindexed or flat-shaded export,
  whose seams are too tangled to follow), the welded topology is simplified to finish the LOD.
- fast-simplification always simplifies the welded topology.

After a welded simplification every corner is mapped back to one of the split vertices at its
position (``_unweld``): a triangle that is also an input triangle keeps that triangle's vertices;
any other corner takes the split vertex whose fan of input triangles points the way the new
triangle does (the wedge it lies in). All split vertices of a position share that position, so
the mesh is watertight whichever one is taken; the choice only decides which side's UV and normal
the corner uses. A triangle that a collapse stretched across a UV seam has no right answer, and
its texture stretches: that is the price of the welded path.

The fast-simplification backend (used when meshoptimizer cannot be imported) costs quality:

- no attribute awareness: normals and skinning descriptors are ignored, so deformation is not
  weighed, and no seam-following collapses (only the welded path above);
- it moves each surviving vertex to a quadric-optimal point; the vertex is snapped back to the
  input vertex its collapse history names, so the shape it optimized is not the shape returned
  (larger error, now and then a flipped triangle);
- it reports no error: the error given is computed here, the largest distance from a removed
  vertex to the triangles around the vertex it collapsed into (a bound of its distance to the
  simplified surface), which is not meshoptimizer's quadric error.
"""

from __future__ import annotations

import ctypes
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from skellod_cli.ops.surface import point_triangle_distance

BACKENDS = ("auto", "almeshopt", "meshoptimizer", "fast-simplification")
# the cores "auto" tries, best first (see the README's simplifier table)
PREFERRED = ("almeshopt", "meshoptimizer")
MIN_TRIANGLES = 8  # a LOD below this many triangles is kept as it is: nothing worth removing
MAX_ATTRIBUTES = 32  # meshoptimizer's kMaxAttributes; its asserts are compiled out, so check here

_FLT_MAX = float(np.finfo(np.float32).max)  # "no error limit" (meshoptimizer's documented way)
_SLACK = 0.01  # seam-following simplification this close to the target needs no welded pass
_UNDERSHOOT = 0.04  # seam-following output this far under the target is kept as it is
BUDGET_FLOOR = 0.25  # shared_budget: a part keeps at least this times the LOD's fraction
BUDGET_STEPS = 16  # bisection steps for the common error of shared_budget
_RETRIES = 3  # seam-following attempts at the target (zero-area triangles make it undershoot)
_LOCK_BORDER = 1 << 0  # meshopt_SimplifyLockBorder
_ERROR_ABSOLUTE = 1 << 2  # meshopt_SimplifyErrorAbsolute

_U32P = ctypes.POINTER(ctypes.c_uint)
_F32P = ctypes.POINTER(ctypes.c_float)
_U8P = ctypes.POINTER(ctypes.c_ubyte)
# size_t meshopt_simplifyWithAttributes(unsigned int* destination, const unsigned int* indices,
#   size_t index_count, const float* vertex_positions, size_t vertex_count,
#   size_t vertex_positions_stride, const float* vertex_attributes, size_t vertex_attributes_stride,
#   const float* attribute_weights, size_t attribute_count, const unsigned char* vertex_lock,
#   size_t target_index_count, float target_error, unsigned int options, float* result_error)
SIMPLIFY_WITH_ATTRIBUTES_ARGTYPES = (
    _U32P, _U32P, ctypes.c_size_t, _F32P, ctypes.c_size_t, ctypes.c_size_t, _F32P,
    ctypes.c_size_t, _F32P, ctypes.c_size_t, _U8P, ctypes.c_size_t, ctypes.c_float,
    ctypes.c_uint, _F32P,
)
# size_t meshopt_simplify(unsigned int* destination, const unsigned int* indices,
#   size_t index_count, const float* vertex_positions, size_t vertex_count,
#   size_t vertex_positions_stride, size_t target_index_count, float target_error,
#   unsigned int options, float* result_error)
SIMPLIFY_ARGTYPES = (
    _U32P, _U32P, ctypes.c_size_t, _F32P, ctypes.c_size_t, ctypes.c_size_t, ctypes.c_size_t,
    ctypes.c_float, ctypes.c_uint, _F32P,
)
# void meshopt_optimizeVertexCache(unsigned int* destination, const unsigned int* indices,
#   size_t index_count, size_t vertex_count)
OPTIMIZE_VERTEX_CACHE_ARGTYPES = (_U32P, _U32P, ctypes.c_size_t, ctypes.c_size_t)


class BackendFallbackWarning(UserWarning):
    """No meshoptimizer core could be loaded, so fast-simplification ran instead."""


@dataclass(frozen=True)
class SimplifyOptions:
    # "auto" | "almeshopt" | "meshoptimizer" | "fast-simplification"; "auto" takes the first of
    # PREFERRED that loads, else fast-simplification with a one-line BackendFallbackWarning
    backend: str = "auto"
    # multiplies every attribute weight; with weight w, a change of 1/w in an attribute over a
    # distance d costs about as much as moving a vertex by d (meshoptimizer only)
    attribute_weight: float = 1.0
    # keep open borders (edges with one triangle after welding by position) in place; a UV seam
    # is not a border here
    lock_border: bool = False
    # ask the core for evenly sized triangles (meshopt_SimplifyRegularize); only almeshopt's
    # core has it, the others ignore it
    regularize: bool = False
    # merge the copies of `identical` before simplifying (True), or simplify with every copy
    # apart and merge them in the output only (False): copies look like seams to the
    # seam-following pass, which then keeps their edges, for better or worse
    merge_copies_first: bool = True
    # reorder each simplified LOD's triangles for the post-transform vertex cache, with a
    # meshoptimizer core whenever one loads; LOD0 always keeps the input triangle order
    optimize_cache: bool = True

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, not {self.backend!r}")
        if not (math.isfinite(self.attribute_weight) and self.attribute_weight >= 0):
            raise ValueError(f"attribute_weight must be finite and >= 0, not {self.attribute_weight}")


SIMPLIFY_DEFAULTS = SimplifyOptions()


@dataclass(frozen=True, eq=False)
class VipmLayout:
    """Nested LODs over one reordered vertex buffer; arrays are read-only.

    order (n,) int64: new vertex i is input vertex order[i]; coarsest-first, every input vertex
    once, vertices no LOD uses last (in input order), so LOD0 can keep all of them.
    prefix: per LOD, how many leading vertices of `order` it uses; non-increasing, prefix[0] == n.
    indices: per LOD, (3 t_k,) uint32 triangle list into the new order, all < prefix[k].
    errors: per LOD, the simplifier's error accumulated along the chain, relative to the mesh
    extent (largest side of the bounding box of LOD0's vertices); 0 for LOD0.
    backend: the backend that ran.
    """

    order: np.ndarray
    prefix: tuple[int, ...]
    indices: tuple[np.ndarray, ...]
    errors: tuple[float, ...]
    backend: str

    @property
    def triangle_counts(self) -> tuple[int, ...]:
        """Triangles per LOD."""
        return tuple(int(i.size) // 3 for i in self.indices)


def vipm_lods(
    positions: np.ndarray,
    indices: np.ndarray,
    fractions: Sequence[float],
    attributes: np.ndarray | None = None,
    attribute_weights: np.ndarray | None = None,
    options: SimplifyOptions = SIMPLIFY_DEFAULTS,
    identical: np.ndarray | None = None,
    keep: Sequence[np.ndarray] | None = None,
) -> VipmLayout:
    """Nested LODs of one triangle mesh with a VIPM vertex order.

    positions (n, 3) float32; indices (3t,) integer triangle list, every index < n; fractions:
    per LOD the fraction of LOD0's triangles to keep, fractions[0] == 1.0 (LOD0 is the input
    triangles in input order), non-increasing, each in (0, 1]; LOD k aims at
    round(fractions[k] * t) triangles (halves up, at least 1). attributes (n, k) float32 extra
    per-vertex data weighed by the simplifier (normals, skinning descriptors), with
    attribute_weights (k,) float (default 1 each, times options.attribute_weight); the
    fast-simplification backend ignores them. identical (n,) integer, e.g. the ids of
    weld_vertices: vertices with one id are copies of each other in every attribute, and each
    simplified LOD uses one of them (the lowest LOD0 uses), so split copies of a flat-shaded or
    unindexed export weld before simplifying and the LOD's vertex prefix holds no copies.
    keep: per LOD, integer ids of input vertices whose positions that LOD and every LOD before
    it keep (a meshoptimizer core locks them; fast-simplification ignores it); keep[0] is not
    read.

    A LOD with fraction 1.0, or whose predecessor has fewer than MIN_TRIANGLES triangles, repeats
    the previous LOD. Seams stay closed (see the module docstring). Data that
    cannot reach its target (locked borders, tangled topology) is not an error: the LOD keeps
    what the simplifier reached, and `errors` says how far it deviates.
    """
    pos, idx, fracs, attrs, weights = _check(positions, indices, fractions, attributes,
                                             attribute_weights, options.attribute_weight)
    backend, core = _resolve_backend(options.backend)
    cache_core = core if core is not None else _try_load_core()
    n, t0 = len(pos), idx.size // 3
    # -0.0 and 0.0 must weld: both our weld and meshoptimizer's compare position bits
    pos = pos + np.float32(0.0)
    wid, first = weld_positions(pos)
    used = _used_vertices(idx, n)
    scale = float((pos[used].max(axis=0) - pos[used].min(axis=0)).max()) if used.size else 0.0
    mesh = _Mesh(pos, wid, pos[first], attrs, weights, core, options.lock_border,
                 options.regularize, scale)
    step = _step_fast if backend == "fast-simplification" else _step_meshoptimizer
    copy_of = _representatives(identical, used, n)

    lods, errors = [idx.astype(np.uint32, copy=False)], [0.0]
    cur = lods[0]  # what the next step simplifies: the last LOD, copies apart or merged
    for k, fraction in enumerate(fracs[1:], start=1):
        target = max(1, math.floor(fraction * t0 + 0.5))
        if fraction >= 1.0 or cur.size < 3 * MIN_TRIANGLES or 3 * target >= cur.size:
            lods.append(lods[-1])
            errors.append(errors[-1])
            continue
        first = options.merge_copies_first
        lock = None
        held = (np.concatenate([np.asarray(h, np.int64).reshape(-1) for h in keep[k:]])
                if keep is not None and keep[k:] else np.zeros(0, np.int64))
        if held.size:  # a LOD can only hold what the one before it still has
            lock = np.zeros(n, bool)
            lock[held] = True
            if copy_of is not None:
                lock[copy_of[held]] = True
        if copy_of is None:  # every vertex stands for itself
            new, error = step(mesh, cur, target, lock)
            raw = new
        else:
            raw, error = step(mesh, copy_of[cur] if first else cur, target, lock)
            new = copy_of[raw]
        if options.optimize_cache and cache_core is not None and new.size:
            new = cache_core.optimize_vertex_cache(new, n)
        lods.append(new)
        cur = new if first else raw
        errors.append(errors[-1] + (error / scale if scale > 0 else 0.0))

    order, prefix, remapped = _vipm_order(lods, n)
    for a in (order, *remapped):
        a.flags.writeable = False
    return VipmLayout(order, prefix, tuple(remapped), tuple(errors), backend)


def shared_budget(
    parts: Sequence[tuple[np.ndarray, np.ndarray]],
    fractions: Sequence[float],
    options: SimplifyOptions = SIMPLIFY_DEFAULTS,
) -> list[tuple[float, ...]]:
    """Per part, per LOD, the fraction of its triangles to keep so that the parts of one
    character give up detail at one geometric error, not each the same share.

    parts: per part (positions (n, 3) float32 in units common to all parts, indices (3t,)
    integer). fractions as in vipm_lods, for the parts' triangles together. A part with little
    detail (a box, a visor) then keeps its triangles while a dense part gives more: with a share
    each, the simple part would collapse long before the dense one loses anything visible.
    Each part keeps at least BUDGET_FLOOR times the LOD's fraction, and never more than all.
    With one part, or when fast-simplification is the backend (it reports no error), every part
    gets `fractions`. Returns per part a tuple of fractions for vipm_lods.
    """
    fracs = tuple(float(f) for f in fractions)
    core = None if options.backend == "fast-simplification" or len(parts) < 2 else _try_load_core()
    if core is None:
        return [fracs] * len(parts)
    flags = _ERROR_ABSOLUTE | (_LOCK_BORDER if options.lock_border else 0)
    welded, totals = [], []
    for positions, indices in parts:
        pos = np.ascontiguousarray(positions, np.float32).reshape(-1, 3) + np.float32(0.0)
        wid, first = weld_positions(pos)
        tri = wid[np.asarray(indices, np.int64).reshape(-1, 3)]
        tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 2] != tri[:, 0])]
        welded.append((tri.reshape(-1).astype(np.uint32), pos[first]))
        totals.append(max(1, np.asarray(indices).size // 3))
    totals_arr = np.asarray(totals, np.float64)
    extent = max(float(np.ptp(w, axis=0).max()) for _, w in welded) or 1.0

    def kept(error: float) -> np.ndarray:
        """Triangles each part keeps when simplified down to `error`, as fractions."""
        counts = [core.simplify(tri, wpos, 0, target_error=error, options=flags)[0].size // 3
                  if tri.size else 0 for tri, wpos in welded]
        return np.asarray(counts, np.float64) / totals_arr

    out = np.ones((len(parts), len(fracs)))
    for k, fraction in enumerate(fracs[1:], start=1):
        if fraction >= 1.0:
            out[:, k] = out[:, k - 1]
            continue
        goal = fraction * totals_arr.sum()
        lo, hi = math.log(extent * 1e-7), math.log(extent)
        share = kept(math.exp(hi))
        for _ in range(BUDGET_STEPS):  # bisect the common error on a log scale
            mid = 0.5 * (lo + hi)
            trial = kept(math.exp(mid))
            if (trial * totals_arr).sum() > goal:
                lo = mid
            else:
                hi, share = mid, trial
        share = np.clip(share, BUDGET_FLOOR * fraction, 1.0)
        for _ in range(4):  # rescale what is not clipped so the sum meets the goal
            free = (share > BUDGET_FLOOR * fraction) & (share < 1.0)
            fixed = (share[~free] * totals_arr[~free]).sum()
            room = (share[free] * totals_arr[free]).sum()
            if not free.any() or room <= 0:
                break
            share[free] *= max(goal - fixed, 0.0) / room
            share = np.clip(share, BUDGET_FLOOR * fraction, 1.0)
        out[:, k] = np.minimum(share, out[:, k - 1])
    return [tuple(float(f) for f in row) for row in out]


def weld_vertices(columns: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Ids of vertices that are bit-identical in every column.

    columns: per attribute an (n, ...) array of any dtype (positions, normals, UVs, JOINTS_n,
    WEIGHTS_n, morph target displacements). Returns ids (n,) int64 in [0, w), numbered by
    first occurrence, and first (w,) int64, the lowest vertex of each id.
    """
    n = len(columns[0]) if columns else 0
    if not n:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    rows = [np.ascontiguousarray(c).reshape(n, -1).view(np.uint8).reshape(n, -1) for c in columns]
    width = sum(r.shape[1] for r in rows)
    # each row as whole 64-bit words (zero padded), so rows compare and hash word by word
    key = np.zeros((n, -(-width // 8) * 8), np.uint8)
    at = 0
    for r in rows:
        key[:, at:at + r.shape[1]] = r
        at += r.shape[1]
    words = key.view(np.uint64)
    found = _equal_rows(words)
    if found is None:  # two different rows share a hash: sort the rows themselves
        packed = key.view(np.dtype((np.void, key.shape[1]))).reshape(n)
        found = np.unique(packed, return_index=True, return_inverse=True)[1:]
    first, inverse = found
    rank = np.argsort(first, kind="stable")
    renumber = np.zeros(len(first), np.int64)
    renumber[rank] = np.arange(len(first))
    return renumber[inverse.reshape(-1)], first[rank].astype(np.int64)


_HASH_MIX = np.uint64(0x9E3779B97F4A7C15)  # odd, bits spread: 2^64 / golden ratio


def _equal_rows(words: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Groups of equal rows of (n, w) uint64 words, found by sorting one 64-bit hash per row
    (a sort of n integers, where sorting whole rows costs seconds on a million vertices).

    Returns (first (g,) int64, the lowest row of each group in hash order; group (n,) int64 of
    each row), or None when two different rows share a hash (then nothing is decided here).
    """
    h = np.zeros(len(words), np.uint64)
    for c in range(words.shape[1]):  # a loop over words, not rows
        h ^= words[:, c]
        h *= _HASH_MIX
        h ^= h >> np.uint64(29)
    order = np.argsort(h, kind="stable")  # stable: each group starts with its lowest row
    sorted_h = h[order]
    starts = np.ones(len(order), bool)
    starts[1:] = sorted_h[1:] != sorted_h[:-1]
    # rows of one hash are all equal exactly when each equals the one before it
    tied = np.flatnonzero(~starts)
    if tied.size and (words[order[tied]] != words[order[tied - 1]]).any():
        return None
    group = np.empty(len(order), np.int64)
    group[order] = np.cumsum(starts) - 1
    return order[starts].astype(np.int64), group


def _used_vertices(indices: np.ndarray, n: int) -> np.ndarray:
    """(u,) int64 sorted distinct values of an index array whose values lie in [0, n): what
    np.unique gives, counted instead of sorted or hashed (seconds on millions of indices)."""
    return np.flatnonzero(np.bincount(np.asarray(indices).reshape(-1), minlength=n))


def weld_positions(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Welded vertex ids: vertices with bit-identical float32 positions (-0.0 as 0.0) share one.

    positions (n, 3) float. Returns ids (n,) int64 in [0, w), numbered by first occurrence, and
    first (w,) int64, the lowest input vertex of each welded vertex.
    """
    return weld_vertices([np.asarray(positions, np.float32).reshape(-1, 3) + np.float32(0.0)])


def boundary_edges(indices: np.ndarray, remap: np.ndarray | None = None) -> np.ndarray:
    """Edges used by exactly one triangle, after mapping vertices through `remap`.

    indices (3t,) integer triangle list; remap (n,) integer, e.g. the ids of weld_positions so
    that UV seams do not count as borders. Returns (e, 2) int64 rows (a < b), sorted; edges of
    zero length (a triangle with two corners at one welded vertex) are skipped.
    """
    tri = np.asarray(indices, np.int64).reshape(-1, 3)
    if remap is not None:
        tri = np.asarray(remap, np.int64)[tri]
    edges = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    edges = np.sort(edges[edges[:, 0] != edges[:, 1]], axis=1)
    if not len(edges):
        return np.zeros((0, 2), np.int64)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    return unique[counts == 1]


def load_meshoptimizer() -> ctypes.CDLL:
    """meshoptimizer's ctypes library with the signatures this module calls set.

    The meshoptimizer package (0.2.30a0) declares argtypes for most functions but not for
    meshopt_simplifyWithAttributes, so ctypes would pass target_error as a double and the
    size_t arguments as C ints. Raises ImportError when the package or its library is unusable.
    """
    try:
        from meshoptimizer._loader import lib
    except Exception as exc:  # its loader raises several kinds; each means "not usable"
        raise ImportError(f"meshoptimizer cannot be loaded: {exc}") from exc
    try:
        signatures = (
            (lib.meshopt_simplifyWithAttributes, SIMPLIFY_WITH_ATTRIBUTES_ARGTYPES),
            (lib.meshopt_simplify, SIMPLIFY_ARGTYPES),
        )
        for function, argtypes in signatures:
            function.argtypes = list(argtypes)
            function.restype = ctypes.c_size_t
        lib.meshopt_optimizeVertexCache.argtypes = list(OPTIMIZE_VERTEX_CACHE_ARGTYPES)
        lib.meshopt_optimizeVertexCache.restype = None
    except AttributeError as exc:
        raise ImportError(f"meshoptimizer lacks a function this tool needs: {exc}") from exc
    return lib


def meshopt_simplify(
    lib: ctypes.CDLL,
    indices: np.ndarray,
    positions: np.ndarray,
    target_index_count: int,
    attributes: np.ndarray | None = None,
    attribute_weights: np.ndarray | None = None,
    vertex_lock: np.ndarray | None = None,
    target_error: float = _FLT_MAX,
    options: int = 0,
) -> tuple[np.ndarray, float]:
    """One call of meshopt_simplify, or meshopt_simplifyWithAttributes when attributes are given.

    lib from load_meshoptimizer(); indices (3t,) integer, each < n; positions (n, 3) float32;
    attributes (n, k) float32 with attribute_weights (k,) float32, k <= MAX_ATTRIBUTES;
    vertex_lock (n,) bool, vertices that must not move (attributes variant only). target_error
    is relative to the extent of the vertices, or absolute with meshopt_SimplifyErrorAbsolute
    in `options`. Returns (indices (3t',) uint32 into the same vertices, the error it reached in
    the same units).
    """
    idx = np.ascontiguousarray(indices, np.uint32).reshape(-1)
    pos = np.ascontiguousarray(positions, np.float32).reshape(-1, 3)
    dst = np.zeros(idx.size, np.uint32)  # the simplifier may write up to index_count indices
    error = ctypes.c_float(0.0)
    if attributes is None:
        count = lib.meshopt_simplify(
            dst.ctypes.data_as(_U32P), idx.ctypes.data_as(_U32P), idx.size,
            pos.ctypes.data_as(_F32P), len(pos), 12, int(target_index_count),
            float(target_error), int(options), ctypes.byref(error),
        )
    else:
        att = np.ascontiguousarray(attributes, np.float32).reshape(len(pos), -1)
        wts = np.ascontiguousarray(attribute_weights, np.float32).reshape(-1)
        if wts.size != att.shape[1] or wts.size > MAX_ATTRIBUTES:
            raise ValueError(f"need one weight per attribute and at most {MAX_ATTRIBUTES} "
                             f"attributes, got {att.shape[1]} attributes and {wts.size} weights")
        lock = None
        if vertex_lock is not None:
            lock = np.ascontiguousarray(vertex_lock, np.uint8).reshape(len(pos))
        count = lib.meshopt_simplifyWithAttributes(
            dst.ctypes.data_as(_U32P), idx.ctypes.data_as(_U32P), idx.size,
            pos.ctypes.data_as(_F32P), len(pos), 12,
            att.ctypes.data_as(_F32P), 4 * att.shape[1], wts.ctypes.data_as(_F32P), wts.size,
            lock.ctypes.data_as(_U8P) if lock is not None else None,
            int(target_index_count), float(target_error), int(options), ctypes.byref(error),
        )
    return dst[:count].copy(), float(error.value)


class MeshoptCore:
    """The meshoptimizer calls this module makes, on one of the cores that can be installed.

    `name` is the backend name. Both methods take and return plain arrays: simplify as
    meshopt_simplify (this module's function), optimize_vertex_cache (3t,) uint32 -> (3t,) uint32.
    """

    name = "meshoptimizer"
    regularize = 0  # meshopt_SimplifyRegularize where the core has it (0.24 and later)

    def __init__(self, lib: ctypes.CDLL):
        self.lib = lib

    def simplify(self, indices, positions, target_index_count, attributes=None,
                 attribute_weights=None, vertex_lock=None, target_error=_FLT_MAX, options=0):
        if attributes is None and vertex_lock is not None:
            attributes, attribute_weights = _no_attribute(len(positions))
        return meshopt_simplify(self.lib, indices, positions, target_index_count, attributes,
                                attribute_weights, vertex_lock, target_error, options)

    def optimize_vertex_cache(self, indices: np.ndarray, n: int) -> np.ndarray:
        src = np.ascontiguousarray(indices, np.uint32)
        dst = np.zeros_like(src)
        self.lib.meshopt_optimizeVertexCache(dst.ctypes.data_as(_U32P), src.ctypes.data_as(_U32P),
                                             src.size, n)
        return dst


class AlmeshoptCore(MeshoptCore):
    """The almeshopt package: prebuilt wheels with a newer meshoptimizer core (0.25)."""

    name = "almeshopt"
    regularize = 1 << 4

    def __init__(self, module):
        self.module = module

    def simplify(self, indices, positions, target_index_count, attributes=None,
                 attribute_weights=None, vertex_lock=None, target_error=_FLT_MAX, options=0):
        idx = np.ascontiguousarray(indices, np.uint32).reshape(-1)
        pos = np.ascontiguousarray(positions, np.float32).reshape(-1, 3)
        if not idx.size:  # its wrapper indexes element 0 of every array
            return idx.copy(), 0.0
        if attributes is None and vertex_lock is None:
            out, error = self.module.simplify(idx, pos, int(target_index_count),
                                              float(target_error), False, None, int(options))
            return np.asarray(out, np.uint32), float(error)
        if attributes is None:
            attributes, attribute_weights = _no_attribute(len(pos))
        att = np.ascontiguousarray(attributes, np.float32).reshape(len(pos), -1)
        wts = np.ascontiguousarray(attribute_weights, np.float32).reshape(-1)
        if wts.size != att.shape[1] or wts.size > MAX_ATTRIBUTES:
            raise ValueError(f"need one weight per attribute and at most {MAX_ATTRIBUTES} "
                             f"attributes, got {att.shape[1]} attributes and {wts.size} weights")
        lock = (None if vertex_lock is None
                else np.ascontiguousarray(vertex_lock, np.uint8).reshape(len(pos)))
        out, error = self.module.simplify_with_attributes(
            idx, pos, att, wts, int(target_index_count), float(target_error), lock, int(options))
        return np.asarray(out, np.uint32), float(error)

    def optimize_vertex_cache(self, indices: np.ndarray, n: int) -> np.ndarray:
        src = np.ascontiguousarray(indices, np.uint32)
        return np.asarray(self.module.optimize_vertex_cache(src, int(n)), np.uint32)


def can_regularize(options: SimplifyOptions) -> bool:
    """Whether the backend `options` resolves to has regularized simplification."""
    if options.backend == "fast-simplification":
        return False
    try:
        core = load_core(options.backend) if options.backend in PREFERRED else _try_load_core()
    except ImportError:
        return False
    return bool(core is not None and core.regularize)


def _no_attribute(n: int) -> tuple[np.ndarray, np.ndarray]:
    """One weightless attribute: only the attributes variant reads a vertex lock."""
    return np.zeros((n, 1), np.float32), np.zeros(1, np.float32)


def load_core(name: str) -> MeshoptCore:
    """The meshoptimizer core of backend `name` ("almeshopt" or "meshoptimizer").

    Raises ImportError when its package is missing or cannot run here (almeshopt's wheels are
    built for CPUs with AVX2 only).
    """
    if name == "meshoptimizer":
        return MeshoptCore(load_meshoptimizer())
    if name != "almeshopt":
        raise ValueError(f"{name!r} is not a meshoptimizer core")
    if _lacks_avx2():
        raise ImportError("almeshopt needs a CPU with AVX2")
    try:
        import almeshopt
    except Exception as exc:  # a missing or broken extension module alike
        raise ImportError(f"almeshopt cannot be loaded: {exc}") from exc
    if not all(hasattr(almeshopt, f) for f in ("simplify", "simplify_with_attributes",
                                               "optimize_vertex_cache")):
        raise ImportError("almeshopt lacks a function this tool needs")
    return AlmeshoptCore(almeshopt)


def _lacks_avx2() -> bool:
    """True where the CPU is known to lack AVX2 (Linux x86 only; elsewhere unknown, False)."""
    import platform

    if platform.machine().lower() not in ("x86_64", "amd64", "i686", "x86"):
        return False
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("flags"):
                    return "avx2" not in line.split()
    except OSError:
        pass
    return False


# -- internals ---------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Mesh:
    positions: np.ndarray  # (n, 3) float32, -0.0 folded into 0.0
    wid: np.ndarray  # (n,) int64 welded id per vertex
    wpositions: np.ndarray  # (w, 3) float32 position per welded vertex
    attributes: np.ndarray | None  # (n, k) float32, only attributes with a weight > 0
    weights: np.ndarray | None  # (k,) float32 effective weights
    core: MeshoptCore | None  # the meshoptimizer core, unless fast-simplification runs
    lock_border: bool
    regularize: bool
    scale: float  # extent of LOD0, for relative errors


def _check(positions, indices, fractions, attributes, attribute_weights, attribute_weight):
    pos = np.ascontiguousarray(positions, np.float32)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"positions must be (n, 3), got shape {pos.shape}")
    if not np.isfinite(pos).all():
        raise ValueError("positions must be finite")
    raw = np.asarray(indices)
    if raw.size and not np.issubdtype(raw.dtype, np.integer):
        raise ValueError(f"indices must be integers, got {raw.dtype}")
    # uint32 is what the cores take: kept as it is, a big index buffer is not copied
    idx = raw.reshape(-1) if raw.dtype == np.uint32 else raw.astype(np.int64).reshape(-1)
    if idx.size % 3:
        raise ValueError(f"a triangle list needs a multiple of 3 indices, got {idx.size}")
    if idx.size and (idx.min() < 0 or idx.max() >= len(pos)):
        raise ValueError(f"indices must lie in [0, {len(pos)}), got [{idx.min()}, {idx.max()}]")
    fracs = [float(f) for f in fractions]
    if not fracs or fracs[0] != 1.0:
        raise ValueError("fractions[0] must be 1.0: LOD0 keeps every triangle")
    if any(not (0.0 < f <= 1.0) for f in fracs) or any(b > a for a, b in pairwise(fracs)):
        raise ValueError(f"fractions must lie in (0, 1] and not increase, got {fracs}")
    if attributes is None:
        return pos, idx, fracs, None, None
    att = np.asarray(attributes, np.float32)
    if att.ndim == 1:
        att = att[:, None]
    if att.ndim != 2 or len(att) != len(pos):
        raise ValueError(f"attributes must be (n, k) with n = {len(pos)}, got shape {att.shape}")
    if not np.isfinite(att).all():
        raise ValueError("attributes must be finite")
    wts = np.ones(att.shape[1]) if attribute_weights is None else np.asarray(attribute_weights, float)
    if wts.shape != (att.shape[1],) or not (np.isfinite(wts).all() and (wts >= 0).all()):
        raise ValueError(f"attribute_weights must be ({att.shape[1]},) finite and >= 0")
    wts = wts * attribute_weight
    keep = wts > 0  # a weightless attribute only costs time
    if not keep.any():
        return pos, idx, fracs, None, None
    if keep.sum() > MAX_ATTRIBUTES:
        raise ValueError(f"at most {MAX_ATTRIBUTES} weighted attributes, got {int(keep.sum())}")
    if not keep.all():
        att = att[:, keep]
    return pos, idx, fracs, np.ascontiguousarray(att), wts[keep].astype(np.float32)


def auto_backend() -> str:
    """The backend "auto" takes on this machine now."""
    core = _try_load_core()
    return core.name if core is not None else "fast-simplification"


def _try_load_core() -> MeshoptCore | None:
    for name in PREFERRED:
        try:
            return load_core(name)
        except ImportError:
            continue
    return None


def _resolve_backend(name: str) -> tuple[str, MeshoptCore | None]:
    if name in PREFERRED:
        core = load_core(name)  # asked for by name: its ImportError says what to install
        return core.name, core
    if name == "auto":
        core = _try_load_core()
        if core is not None:
            return core.name, core
        warnings.warn("no meshoptimizer core is installed (pip install 'skellod[simplify]'); "
                      "simplifying with fast-simplification, which ignores normals and "
                      "skinning", BackendFallbackWarning, stacklevel=3)
    try:
        import fast_simplification  # noqa: F401
    except ImportError as exc:
        raise ImportError("no simplification backend: install almeshopt, meshoptimizer or "
                          "fast-simplification") from exc
    return "fast-simplification", None


def _representatives(identical: np.ndarray | None, used: np.ndarray, n: int
                     ) -> np.ndarray | None:
    """(n,) uint32: each vertex's stand-in, the lowest used vertex with its id in `identical`;
    None when every vertex stands for itself (no copy of the index buffer is needed then)."""
    if identical is None or not used.size:
        return None
    copy_of = np.arange(n, dtype=np.uint32)
    ids = np.asarray(identical, np.int64).reshape(-1)
    if ids.shape != (n,):
        raise ValueError(f"identical must be ({n},), got shape {ids.shape}")
    # `used` is sorted, so the first used vertex of each id is its lowest
    present, first = np.unique(ids[used], return_index=True)
    lowest = np.zeros(int(ids.max()) + 1, np.uint32)
    lowest[present] = used[first]
    copy_of[used] = lowest[ids[used]]
    return None if len(present) == len(used) else copy_of


def _welded_triangles(mesh: _Mesh, cur: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Welded vertices of `cur` (w',) and its triangles (t', 3) in local numbering, without the
    triangles that welding collapses to zero area."""
    tri = mesh.wid[cur].reshape(-1, 3)
    tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 2] != tri[:, 0])]
    wused = _used_vertices(tri, len(mesh.wpositions))
    local = np.zeros(len(mesh.wpositions), np.int64)
    local[wused] = np.arange(len(wused))
    return wused, local[tri]


def _seam_pass(mesh: _Mesh, cur: np.ndarray, target: int, options: int,
               lock: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Simplify the split vertices of `cur` towards `target` triangles (compacted: cheaper
    than Sparse); returns the result nearest the target over a few requests and its error."""
    used = _used_vertices(cur, len(mesh.positions))
    if len(used) == len(mesh.positions):  # every vertex is used: no compacted copies
        local, positions, attrs = cur, mesh.positions, mesh.attributes
    else:
        lookup = np.zeros(len(mesh.positions), np.uint32)
        lookup[used] = np.arange(len(used), dtype=np.uint32)
        local = lookup[cur]
        positions = mesh.positions[used]
        attrs = mesh.attributes[used] if mesh.attributes is not None else None
        lock = lock[used] if lock is not None else None
    if len(positions) >= TRIM_VERTICES:
        _trim_heap()
    best, ask = None, target
    for _ in range(_RETRIES):
        out, error = mesh.core.simplify(local, positions, 3 * ask, attrs, mesh.weights,
                                        vertex_lock=lock, options=options)
        # where split vertices of one position meet (a pole, a corner of three UV charts) it can
        # leave triangles with two corners at one position: zero area, so dropped and not counted
        out = _drop_zero_area(mesh, used[out])
        if best is None or abs(out.size - 3 * target) < abs(best[0].size - 3 * target):
            best = (out, error)
        if out.size >= 3 * math.floor(target * (1 - _SLACK)):
            break
        ask += target - out.size // 3  # undershot by the dropped triangles: ask for that many more
    return best


TRIM_VERTICES = 65536  # meshes from this size hand freed memory back before the core runs


def _trim_heap() -> None:
    """Give the memory that earlier steps freed back to the system before the core makes its
    big allocations: glibc keeps freed blocks of big arrays in its heap (tens of MB on a
    million-triangle mesh). Does nothing where the C library is not glibc."""
    try:
        ctypes.CDLL(None).malloc_trim(0)
    except (AttributeError, OSError, TypeError):  # no such function, or no C library handle
        pass


def _step_meshoptimizer(mesh: _Mesh, cur: np.ndarray, target: int,
                        lock: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """LOD from `cur` (3t,) uint32 with about `target` triangles; returns it and its absolute error.

    lock (n,) bool or None: input vertices whose positions stay.
    """
    options = _ERROR_ABSOLUTE | (_LOCK_BORDER if mesh.lock_border else 0)
    options |= mesh.core.regularize if mesh.regularize else 0
    # (1) Seam-following simplification of the split vertices.
    out, error = _seam_pass(mesh, cur, target, options, lock)
    if abs(out.size // 3 - target) <= target * _SLACK:
        return out, error
    if out.size < 3 * target:
        if out.size // 3 >= target * (1 - _UNDERSHOOT):
            return out, error  # a little short keeps the seams: better than stretched UVs
        # dropped slivers left it far under the target: redo the step on the welded topology
        out, error = cur, 0.0
    # (2) Seams stopped it short of the target: finish on the welded topology.
    wused, tri = _welded_triangles(mesh, out)
    wattrs = None
    if mesh.attributes is not None:
        # one value per welded vertex: the mean over the split vertices that LOD still uses
        split = _used_vertices(out, len(mesh.positions))
        slot = np.searchsorted(wused, mesh.wid[split])
        sums = np.zeros((len(wused), mesh.attributes.shape[1]))
        np.add.at(sums, slot, mesh.attributes[split])
        wattrs = sums / np.bincount(slot, minlength=len(wused))[:, None]
    wlock = None
    if lock is not None:  # by position: a locked vertex's own triangles may be gone by now
        wlock = np.isin(wused, mesh.wid[lock])
    if len(wused) >= TRIM_VERTICES:
        _trim_heap()
    best, ask = None, target
    for _ in range(2 * _RETRIES):
        wout, werror = mesh.core.simplify(tri, mesh.wpositions[wused], 3 * ask, wattrs,
                                          mesh.weights, vertex_lock=wlock, options=options)
        got = _unweld(mesh, out, wused[wout])
        if best is None or abs(got.size - 3 * target) < abs(best[0].size - 3 * target):
            best = (got, werror)
        miss = target - got.size // 3
        if abs(miss) <= target * _SLACK:
            break
        # a collapse removes two or more triangles at once, and unwelding can drop slivers:
        # step the request towards the target, by halves when overshooting so it cannot oscillate
        ask = int(min(len(tri), max(1, ask + (miss if miss > 0 else math.floor(miss / 2)))))
    return best[0], error + best[1]


def _drop_zero_area(mesh: _Mesh, tris: np.ndarray) -> np.ndarray:
    """(3t,) triangle list without the triangles that have two corners at one position."""
    w = mesh.wid[tris].reshape(-1, 3)
    keep = (w[:, 0] != w[:, 1]) & (w[:, 1] != w[:, 2]) & (w[:, 2] != w[:, 0])
    return np.ascontiguousarray(tris.reshape(-1, 3)[keep].reshape(-1), np.uint32)


def _step_fast(mesh: _Mesh, cur: np.ndarray, target: int,
               lock: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Like _step_meshoptimizer with fast-simplification on the welded topology (it cannot lock
    vertices, so `lock` is not read)."""
    import fast_simplification

    wused, tri = _welded_triangles(mesh, cur)
    if len(tri) <= target:
        return _unweld(mesh, cur, wused[tri].reshape(-1)), 0.0
    p = mesh.wpositions[wused].astype(np.float64)
    # its collapse thresholds are absolute, so hand it a unit-sized mesh
    lo, extent = p.min(axis=0), float((p.max(axis=0) - p.min(axis=0)).max())
    unit = (p - lo) / extent if extent > 0 else p - lo
    _, faces, collapses = fast_simplification.simplify(
        unit, tri.astype(np.int32), target_count=int(target), return_collapses=True,
        preserve_border=mesh.lock_border)
    # (1) Replay the collapse history: collapses[i] = [kept, removed], so follow parents to roots.
    root = np.arange(len(p))
    collapses = np.asarray(collapses, np.int64).reshape(-1, 2)
    root[collapses[:, 1]] = collapses[:, 0]
    while True:
        nxt = root[root]
        if np.array_equal(nxt, root):
            break
        root = nxt
    # (2) Its triangles are the input triangles relabelled by the collapses, minus degenerate ones;
    # relabelling keeps every vertex an input vertex (the snap to the input position).
    out = root[tri]
    out = out[(out[:, 0] != out[:, 1]) & (out[:, 1] != out[:, 2]) & (out[:, 2] != out[:, 0])]
    if len(out) != len(faces):
        raise RuntimeError(f"fast-simplification's collapse history gives {len(out)} triangles "
                           f"but it returned {len(faces)}")
    error = _collapse_error(p, root, out)
    return _unweld(mesh, cur, wused[out].reshape(-1)), error


def _collapse_error(p: np.ndarray, root: np.ndarray, tris: np.ndarray) -> float:
    """Largest distance from a removed vertex to the triangles around the vertex it collapsed into.

    An upper bound of its distance to the simplified surface (those triangles are part of it).
    p (w, 3) float64, root (w,) int64 surviving vertex per vertex, tris (t, 3) int64 result.
    """
    moved = np.flatnonzero(root != np.arange(len(root)))
    if not moved.size:
        return 0.0
    r = root[moved]
    best = np.linalg.norm(p[moved] - p[r], axis=1)  # a root left without triangles: its distance
    corners = tris.reshape(-1)
    by_vertex = np.argsort(corners, kind="stable")
    start = np.searchsorted(corners[by_vertex], r, side="left")
    count = np.searchsorted(corners[by_vertex], r, side="right") - start
    pair = np.repeat(np.arange(moved.size), count)
    offset = np.arange(pair.size) - np.repeat(np.cumsum(count) - count, count)
    tri = tris[by_vertex[np.repeat(start, count) + offset] // 3]
    d = point_triangle_distance(p[moved[pair]], p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]])
    np.minimum.at(best, pair, d)
    return float(best.max())


def _unweld(mesh: _Mesh, cur: np.ndarray, wout: np.ndarray) -> np.ndarray:
    """Split vertices for a triangle list over welded vertices.

    cur (3t,) the split triangle list that was simplified; wout (3t',) welded ids of the result,
    each a welded vertex of `cur`. Returns (3t',) uint32 vertices of `cur`, corner by corner.
    """
    src = cur.astype(np.int64).reshape(-1, 3)
    out_w = wout.astype(np.int64).reshape(-1, 3)
    result = np.full(out_w.shape, -1, np.int64)
    if not out_w.size:
        return result.reshape(-1).astype(np.uint32)
    # (1) A triangle that is an input triangle (same welded corners, same winding) keeps its vertices.
    src_w = mesh.wid[src]
    src_rot, out_rot = np.argmin(src_w, axis=1), np.argmin(out_w, axis=1)
    turn = np.arange(3)
    src_key = np.take_along_axis(src_w, (src_rot[:, None] + turn) % 3, axis=1)
    out_key = np.take_along_axis(out_w, (out_rot[:, None] + turn) % 3, axis=1)
    _, key_id = np.unique(np.concatenate([src_key, out_key]), axis=0, return_inverse=True)
    key_id = key_id.reshape(-1)
    first_src = np.full(key_id.max() + 1, len(src), np.int64)
    np.minimum.at(first_src, key_id[: len(src)], np.arange(len(src)))
    match = first_src[key_id[len(src):]]
    hit = match < len(src)
    src_rotated = np.take_along_axis(src, (src_rot[:, None] + turn) % 3, axis=1)
    back = (turn[None, :] - out_rot[hit, None]) % 3
    result[hit] = np.take_along_axis(src_rotated[match[hit]], back, axis=1)
    # (2) Other corners: the split vertex whose fan of input triangles points where this triangle lies.
    miss = np.flatnonzero(~hit)
    if not miss.size:
        return result.reshape(-1).astype(np.uint32)
    p = mesh.positions[src].astype(np.float64)
    to_centroid = p.mean(axis=1, keepdims=True) - p
    to_centroid /= np.maximum(np.linalg.norm(to_centroid, axis=2, keepdims=True), 1e-30)
    fan = np.stack([np.bincount(src.reshape(-1), weights=to_centroid[..., c].reshape(-1),
                                minlength=len(mesh.positions)) for c in range(3)], axis=1)
    fan /= np.maximum(np.linalg.norm(fan, axis=1, keepdims=True), 1e-30)
    used = _used_vertices(src, len(mesh.positions))
    candidates = used[np.lexsort((used, mesh.wid[used]))]  # grouped by welded vertex
    cand_w = mesh.wid[candidates]
    corners_w = out_w[miss].reshape(-1)
    start = np.searchsorted(cand_w, corners_w, side="left")
    count = np.searchsorted(cand_w, corners_w, side="right") - start
    q = mesh.wpositions[out_w[miss]].astype(np.float64)
    toward = ((q.sum(axis=1, keepdims=True) - q) / 2 - q).reshape(-1, 3)  # corner -> opposite edge
    corner = np.repeat(np.arange(corners_w.size), count)
    offset = np.arange(corner.size) - np.repeat(np.cumsum(count) - count, count)
    pick = candidates[np.repeat(start, count) + offset]
    score = np.einsum("ij,ij->i", fan[pick], toward[corner])
    best = np.lexsort((pick, -score, corner))
    heads = best[np.concatenate([[0], np.flatnonzero(np.diff(corner[best])) + 1])]
    result[miss] = pick[heads].reshape(-1, 3)
    return result.reshape(-1).astype(np.uint32)


def _vipm_order(
    lods: list[np.ndarray], n: int
) -> tuple[np.ndarray, tuple[int, ...], list[np.ndarray]]:
    """Coarsest-first vertex order for nested LODs over n vertices.

    lods: per LOD (3t_k,) uint32 into the input vertices, each using a subset of the previous
    one's vertices. Returns order (n,) int64, prefix per LOD, and the LODs in the new numbering.
    """
    count = len(lods)
    # (1) The coarsest LOD that uses each vertex (-1: none); LODs are nested, so the last one wins.
    level = np.full(n, -1, np.int64)
    for k, lod in enumerate(lods):
        level[lod] = k
    # (2) Within a level, the order of first use in that LOD's (cache-optimized) index buffer.
    first_use = np.arange(n, dtype=np.int64)
    for k, lod in enumerate(lods):
        if lod.size:
            vertices, at = np.unique(lod, return_index=True)
            own = level[vertices] == k
            first_use[vertices[own]] = at[own]
    group = np.where(level < 0, count, count - 1 - level)  # coarsest first, unused last
    order = np.lexsort((np.arange(n), first_use, group)).astype(np.int64)
    new_of_old = np.zeros(n, np.int64)
    new_of_old[order] = np.arange(n)
    prefix = (n, *(int((level >= k).sum()) for k in range(1, count)))
    return order, prefix, [new_of_old[lod].astype(np.uint32) for lod in lods]
