"""The triangle side of an error budget: how far simplifying moves the posed surface.

The fraction is searched on a ladder (1, 0.9, 0.81, ..., each about 10 % fewer triangles):
a binary search, each rung simplified as build will. The mesh error of a rung is the error
model's (`ops.deviation`) with every joint animated, at every sampled frame of every clip. A
LOD's combined error is at most its bones-only error plus its mesh error (each point of a LOD
is a blend of kept vertices, none of which moves more than the bones-only error), so a budget
is met when that sum is within it.
"""

from __future__ import annotations

import numpy as np

from skellod_cli import anim, mesh_lods, verify
from skellod_cli.ops import deviation

STEP = 0.9             # each rung keeps about 10 % fewer triangles than the one above
SMALLEST = 0.02        # the ladder stops here: below, meshes are mostly gone
CHUNK_FRAMES = 64      # frames posed at once
KEEP_VALUES = 16_000_000  # posed coordinates kept in memory between rungs (64 MB); beyond, replayed


def ladder(ceiling: float = 1.0) -> list[float]:
    """Fractions from `ceiling` down, each STEP of the one before, no lower than SMALLEST."""
    out = [ceiling]
    while out[-1] * STEP >= SMALLEST:
        out.append(round(out[-1] * STEP, 6))
    return out


class MeshMeasure:
    """Mesh error (fraction of the size) of simplifying every skinned primitive to a fraction,
    under the error model with every joint animated; each fraction simplified and measured once.
    """

    def __init__(self, ch, size: float, clips: list[int], fps: float, deform=None):
        """`deform` is the posed-positions function build weighs the simplifier with."""
        self.ch, self.size = ch, size
        self.deform = deform
        self.cache: dict[float, float] = {1.0: 0.0}
        doc = ch.doc
        self.nodes = anim.skinned_nodes(doc)
        self.meshes = {n: verify.node_mesh(doc, n) for n in self.nodes}
        self.times = [(c, anim.clip_times(doc, c, fps)) for c in clips] or [(None, np.zeros(1))]
        values = sum(len(t) for _, t in self.times) * sum(len(m.positions)
                                                          for m in self.meshes.values()) * 3
        self.posed = list(self._frames()) if values <= KEEP_VALUES else None

    def __call__(self, fraction: float) -> float:
        if fraction not in self.cache:
            self.cache[fraction] = self._measure(fraction)
        return self.cache[fraction]

    def _frames(self):
        """{node: (T_c, V, 3) float32} per chunk of frames of every clip, in the full pose."""
        doc = self.ch.doc
        for clip, times in self.times:
            for start in range(0, len(times), CHUNK_FRAMES):
                pose = anim.sample_locals(doc, clip, times[start:start + CHUNK_FRAMES])
                world = anim.world_matrices(doc, pose)
                yield {n: np.concatenate(anim.skinned_positions(doc, n, pose, world), axis=1)
                       .astype(np.float32) for n in self.nodes}

    def _measure(self, fraction: float) -> float:
        doc = self.ch.doc
        plan = mesh_lods.plan(doc, [1.0, fraction], mesh_lods.MESH_DEFAULTS, self.deform)
        pairs = {}
        for n in self.nodes:
            nm = self.meshes[n]
            m = doc.json["nodes"][n]["mesh"]
            source, tris = [], []
            for p in range(len(nm.offsets) - 1):
                entry = plan.primitives.get((m, p))
                lay = entry.layout if entry is not None else None
                first, count = int(nm.offsets[p]), int(nm.offsets[p + 1] - nm.offsets[p])
                base = sum(len(s) for s in source)
                if lay is None:
                    source.append(np.arange(first, first + count))
                    inside = (nm.triangles >= first) & (nm.triangles < first + count)
                    tris.append(nm.triangles[inside.all(axis=1)] - first + base)
                else:
                    source.append(first + lay.order[:lay.prefix[1]].astype(np.int64))
                    tris.append(lay.indices[1].astype(np.int64).reshape(-1, 3) + base)
            source = np.concatenate(source) if source else np.zeros(0, np.int64)
            tris = np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)
            pairs[n] = (deviation.correspond(nm.positions, nm.triangles, nm.positions[source],
                                             tris, source), source)
        worst = 0.0
        for chunk in (self.posed if self.posed is not None else self._frames()):
            for n, (corr, source) in pairs.items():
                full = chunk[n]
                worst = max(worst, float(deviation.deviation(corr, full, full[:, source])
                                         .error.max(initial=0.0)))
        return worst / self.size


def fewest_triangles(rungs: list[float], within) -> float:
    """The smallest rung (rungs descending, within(rungs[0]) true) for which `within` holds and
    fails one rung below: a binary search, then a walk down in case it is not monotonic."""
    lo, hi = 0, len(rungs) - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if within(rungs[mid]):
            lo = mid
        else:
            hi = mid - 1
    while lo + 1 < len(rungs) and within(rungs[lo + 1]):
        lo += 1
    return rungs[lo]
