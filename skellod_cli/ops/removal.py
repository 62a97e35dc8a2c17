"""Progressive joint removal: the order in which folding joints away hurts the surface least.

Like a VIPM collapse order: repeatedly remove the leaf (of the joints still kept) whose removal,
given those already removed, moves the skinned surface least over every sampled frame. A removed
joint keeps its rest transform relative to its parent, so its vertices follow the nearest kept
ancestor, as the LOD skins fold them: every joint a removed joint "owns" (itself and the
removed joints below it) then skins with that ancestor's matrix,

    skin(j) = world(p) @ rest_relative(j) @ IBM_j = world(p) @ IBM_p = skin(p).

Each skin folds on its own: a removed joint's vertices go to its nearest kept ancestor among
that skin's joints, and a skin's roots, which its LOD skins keep animated, move with their own
animation even once removed, so their vertices in that skin stay with them. A joint that roots
one skin (a hat's skin rooted at the head) still folds away in the others (the body's).

Removing a joint changes only the vertices weighted to what it owns, so only their deviation
is recomputed, batched over frames, and only candidates that share those vertices are
re-measured: the work per step is proportional to the vertices that move, not the mesh.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skellod_cli.skeleton import NO_PARENT

CHUNK_BYTES = 32 << 20  # scratch memory per batched evaluation


@dataclass(frozen=True)
class Surface:
    """Skinned vertices and the joints' skin matrices over the sampled frames.

    skin     (T, J, 3, 4) float32  world(j) @ IBM_j at each frame (top rows), IBM of one skin
    joints   (V, I) int64          skeleton joint of each influence slot
    weights  (V, I) float64        influence weights, each row summing to 1 (0 for empty slots)
    points   (V, I, 3) float64     each influence's point in the bind space of `skin`: the
                                   vertex itself when its skin's inverse bind matrices are the
                                   ones in `skin`
    groups   (V,) int64            fold table of each vertex (its skin), or None: one table
    fold_parents (G, J) int64      per table, where a removed joint's vertices go: its nearest
                                   ancestor in that skin, -1 where it stays animated (the skin's
                                   roots); None: the skeleton's parents, -1 for `pinned` joints
    """

    skin: np.ndarray
    joints: np.ndarray
    weights: np.ndarray
    points: np.ndarray
    groups: np.ndarray | None = None
    fold_parents: np.ndarray | None = None


@dataclass(frozen=True)
class Removal:
    """A removal sequence.

    steps   list of (k,) int64 arrays: the joints removed together at each step (a mirror pair
            is one step); roots, which cannot be removed, are in no step
    error   (S,) float64 largest deviation of the surface over all frames after each step, in
            the units of the points, made non-decreasing (a running maximum)
    """

    steps: list[np.ndarray]
    error: np.ndarray


def max_motion(skin: np.ndarray, rows: np.ndarray, joints: np.ndarray, weights: np.ndarray,
               points: np.ndarray, n_rows: int) -> np.ndarray:
    """(n_rows,) float64 largest length over all frames of each row's sum of weighted skinned
    points, sum over entries e of row r of weights[e] * skin[t, joints[e]] @ (points[e], 1).

    skin (T, J, 3, 4) float32; rows, joints (E,) int64; weights (E,) float64 (negative ones
    subtract: old and new influences of a vertex give its displacement); points (E, 3).
    """
    out = np.zeros(n_rows)
    if not len(rows):
        return out
    # (1) Per row and joint, the weighted sum of its homogeneous points.
    groups, column = np.unique(joints, return_inverse=True)
    hit, row = np.unique(rows, return_inverse=True)
    cell = row * len(groups) + column
    size = len(hit) * len(groups)
    summed = np.stack([np.bincount(cell, weights * points[:, c], minlength=size) for c in range(3)]
                      + [np.bincount(cell, weights, minlength=size)], axis=1)
    summed = summed.reshape(len(hit), len(groups) * 4).astype(np.float32)
    # (2) One matrix product per chunk of frames: (T_c * 3, C * 4) @ (C * 4, rows).
    n_frames = len(skin)
    per_frame = max(1, CHUNK_BYTES // (4 * 12 * max(len(hit), len(groups))))
    worst = np.zeros(len(hit), np.float32)  # squared lengths
    for start in range(0, n_frames, per_frame):
        matrices = np.swapaxes(skin[start:start + per_frame][:, groups], 1, 2)
        moved = (matrices.reshape(-1, len(groups) * 4) @ summed.T).reshape(-1, 3, len(hit))
        np.maximum(worst, np.einsum("tij,tij->tj", moved, moved).max(axis=0), out=worst)
    out[hit] = np.sqrt(worst)
    return out


def fold_tables(surface: Surface, parents: np.ndarray, pinned: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """((G, J) int64 fold parents, (V,) int64 table of each vertex) of `surface`; without tables
    of its own, one from the skeleton's `parents` (J,) with the `pinned` (J,) bool joints kept."""
    if surface.fold_parents is not None:
        return np.asarray(surface.fold_parents, np.int64), np.asarray(surface.groups, np.int64)
    table = np.where(np.asarray(pinned, bool), NO_PARENT, np.asarray(parents, np.int64))
    return table[None], np.zeros(len(surface.joints), np.int64)


def lod_deviation(surface: Surface, parents: np.ndarray, pinned: np.ndarray, kept: np.ndarray,
                  max_influences: int, chunk: int = 8192) -> np.ndarray:
    """(V,) float64 largest distance over all frames of each vertex of a LOD skin from the full
    pose: dropped joints folded onto their nearest kept ancestor in the vertex's skin (its roots
    keep moving), then the strongest `max_influences` kept and renormalized as the LOD skins
    store them.

    kept (J,) bool, closed over ancestors; `pinned` counts only for a surface without fold
    tables (see `fold_tables`). Assumes one set of inverse bind matrices (each vertex's points
    are the same for every influence), as the LOD skins do.
    """
    from skellod_cli.ops import reduce

    table, groups = fold_tables(surface, parents, pinned)
    owner = np.tile(np.arange(table.shape[1], dtype=np.int64), (len(table), 1))
    for j in np.flatnonzero(~np.asarray(kept, bool)):  # parents-first: a parent's owner is known
        up = table[:, j]
        folds = up >= 0
        owner[folds, j] = owner[folds, up[folds]]
    s = surface
    out = np.zeros(len(s.joints))
    # only vertices with a folded or a trimmed influence move (weight rounding aside)
    live = s.weights > 0
    target = owner[groups[:, None], s.joints]
    moves = np.flatnonzero(((target != s.joints) & live).any(axis=1)
                           | (live.sum(axis=1) > max_influences))
    for start in range(0, len(moves), chunk):
        v = moves[start:start + chunk]
        lod = reduce.clean(target[v], s.weights[v], max_influences, reduce.FLOAT_UNITS)
        new_w = lod.weights / reduce.FLOAT_UNITS
        n = len(lod.joints)
        r_new, c_new = np.nonzero(new_w > 0)
        r_old, c_old = np.nonzero(s.weights[v] > 0)
        rows = np.r_[r_new, r_old]
        joints = np.r_[lod.joints[r_new, c_new], s.joints[v][r_old, c_old]]
        weights = np.r_[new_w[r_new, c_new], -s.weights[v][r_old, c_old]]
        points = np.r_[s.points[v][r_new, 0], s.points[v][r_old, c_old]]
        out[v] = max_motion(s.skin, rows, joints, weights, points, n)
    return out


class _Folding:
    """Which joint's skin matrix every joint uses, and the deviation that gives each vertex."""

    def __init__(self, parents: np.ndarray, pinned: np.ndarray, surface: Surface):
        self.parents = np.asarray(parents, np.int64)
        self.table, self.groups = fold_tables(surface, parents, pinned)
        self.surface = surface
        n = len(self.parents)
        self.owner = np.tile(np.arange(n, dtype=np.int64), (len(self.table), 1))  # (G, J)
        self.kept = np.ones(n, bool)
        self.kept_children = np.bincount(self.parents[self.parents >= 0], minlength=n)
        self.error = np.zeros(len(surface.joints))  # (V,) current deviation of each vertex
        live = surface.weights > 0
        rows, slots = np.nonzero(live)
        by_joint = np.argsort(surface.joints[rows, slots], kind="stable")
        self._rows = rows[by_joint]
        self._starts = np.searchsorted(surface.joints[rows, slots][by_joint], np.arange(n + 1))

    def vertices_of(self, joints: np.ndarray) -> np.ndarray:
        """(n,) sorted vertices with a weighted influence on any of `joints`."""
        parts = [self._rows[self._starts[j]:self._starts[j + 1]] for j in joints]
        return np.unique(np.concatenate(parts)) if parts else np.zeros(0, np.int64)

    def moved_by(self, unit: np.ndarray) -> np.ndarray:
        """(n,) joints whose skin matrix changes, in some skin, once `unit` is removed."""
        moved = [np.flatnonzero((self.owner[self.table[:, j] >= 0] == j).any(axis=0))
                 for j in unit]  # where it roots a skin it stays animated: nothing moves there
        return np.unique(np.concatenate(moved)) if moved else np.zeros(0, np.int64)

    def deviation(self, vertices: np.ndarray, unit: np.ndarray) -> np.ndarray:
        """(n,) float64 largest distance over all frames between each vertex as skinned once
        `unit` is removed and as skinned with every joint animated."""
        s = self.surface
        if not len(vertices):
            return np.zeros(0)
        j = s.joints[vertices]
        g = np.broadcast_to(self.groups[vertices][:, None], j.shape)
        a = self.owner[g, j]
        for u in unit:  # what u owns goes to its skin parent's owner, where u folds
            up = self.table[g, u]
            hit = (a == u) & (up >= 0)
            a[hit] = self.owner[g[hit], up[hit]]
        rows, slots = np.nonzero((a != j) & (s.weights[vertices] > 0))
        w = s.weights[vertices][rows, slots]
        q = s.points[vertices][rows, slots]
        return max_motion(s.skin, np.r_[rows, rows], np.r_[a[rows, slots], j[rows, slots]],
                          np.r_[w, -w], np.r_[q, q], len(vertices))

    def apply(self, unit: np.ndarray, vertices: np.ndarray, error: np.ndarray) -> None:
        """Remove `unit`, whose removal gives `vertices` the deviations `error`."""
        for j in unit:
            folds = np.flatnonzero(self.table[:, j] >= 0)
            rows = self.owner[folds]
            self.owner[folds] = np.where(rows == j, self.owner[folds, self.table[folds, j]][:, None],
                                         rows)
        self.error[vertices] = error
        self.kept[unit] = False
        for j in unit:
            if self.parents[j] != NO_PARENT:
                self.kept_children[self.parents[j]] -= 1

    def removable(self, j: int) -> bool:
        return bool(self.kept[j] and self.parents[j] != NO_PARENT and self.kept_children[j] == 0)


def greedy(parents: np.ndarray, pinned: np.ndarray, pairs: np.ndarray, surface: Surface,
           tie_rank: np.ndarray, quantum: float = 0.0, progress=None) -> Removal:
    """The greedy removal order.

    parents (J,) int64 parents-first; pinned (J,) bool joints that stay animated once removed
    (only for a surface without fold tables: see `fold_tables`); pairs (P, 2) int64 mirror
    pairs, removed together once both are leaves; tie_rank (J,) int64:
    among removals whose deviations round to the same multiple of `quantum` (in the units of
    the points), the one with the highest rank goes first. A removal is measured by the
    deviation of the whole surface after it, then by that of the vertices it moves (which tells
    apart removals that leave the worst vertex elsewhere). `progress` (progress.Progress)
    advances once per joint removed.
    """
    parents = np.asarray(parents, np.int64)
    n = len(parents)
    state = _Folding(parents, pinned, surface)
    partner = np.full(n, -1, np.int64)
    pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
    partner[pairs[:, 0]], partner[pairs[:, 1]] = pairs[:, 1], pairs[:, 0]
    cache: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = {}  # unit -> vertices, error
    steps: list[np.ndarray] = []
    errors: list[float] = []
    removable_count = int(np.count_nonzero(parents != NO_PARENT))
    done = 0
    while done < removable_count:
        units = _units(state, partner, n)
        best = None
        for unit in units:
            if unit not in cache:
                vertices = state.vertices_of(state.moved_by(np.array(unit)))
                cache[unit] = (vertices, state.deviation(vertices, np.array(unit)))
            vertices, error = cache[unit]
            moved = float(error.max(initial=0.0))
            rest = state.error.copy()
            rest[vertices] = 0.0
            total = max(moved, float(rest.max(initial=0.0)))
            key = (_step(total, quantum), _step(moved, quantum), -max(int(tie_rank[j]) for j in unit))
            if best is None or key < best[0]:
                best = (key, unit)
        unit = best[1]
        vertices, error = cache.pop(unit)
        state.apply(np.array(unit), vertices, error)
        steps.append(np.array(unit, np.int64))
        errors.append(float(state.error.max(initial=0.0)))
        done += len(unit)
        if progress is not None:
            progress.advance(len(unit))
        # (1) Re-measure only the candidates that share a vertex that just moved.
        changed = np.zeros(len(state.error), bool)
        changed[vertices] = True
        for other in list(cache):
            if any(not state.kept[j] for j in other):
                del cache[other]
                continue
            o_vertices, o_error = cache[other]
            stale = changed[o_vertices]
            if stale.any():
                o_error = o_error.copy()
                o_error[stale] = state.deviation(o_vertices[stale], np.array(other))
                cache[other] = (o_vertices, o_error)
    return Removal(steps=steps, error=np.maximum.accumulate(np.array(errors, np.float64)))


def _step(value: float, quantum: float) -> float:
    return float(np.floor(value / quantum)) if quantum > 0 else value


def _units(state: _Folding, partner: np.ndarray, n: int) -> list[tuple[int, ...]]:
    """What can be removed next: leaves, a mirror pair only with both sides; single sides of a
    pair only when nothing else is left (a pair whose sides never are leaves together)."""
    leaves = [j for j in range(n) if state.removable(j)]
    units: list[tuple[int, ...]] = []
    for j in leaves:
        p = partner[j]
        if p < 0:
            units.append((j,))
        elif state.removable(p) and j < p:
            units.append((j, int(p)))
        elif not state.kept[p]:
            units.append((j,))
    return units or [(j,) for j in leaves]


def sequence_errors(parents: np.ndarray, pinned: np.ndarray, surface: Surface,
                    sequence: np.ndarray) -> np.ndarray:
    """(k,) float64 deviation after removing each joint of `sequence` in turn (running maximum).

    sequence (k,) int64 joints in removal order, each a leaf of the joints left when it goes
    (the reverse of an importance order's tail is one).
    """
    state = _Folding(parents, pinned, surface)
    out = np.zeros(len(sequence))
    for i, j in enumerate(np.asarray(sequence, np.int64)):
        unit = np.array([j])
        vertices = state.vertices_of(state.moved_by(unit))
        state.apply(unit, vertices, state.deviation(vertices, unit))
        out[i] = state.error.max(initial=0.0)
    return np.maximum.accumulate(out)
