"""The triangle side of an error budget: how far simplifying moves the posed surface.

The fraction is searched on a ladder (1, 0.9, 0.81, ..., each about 10 % fewer triangles):
a binary search, each rung simplified as build will; the mesh error of a rung is the largest
distance of an input vertex the LOD dropped from the LOD's surface, in the rest pose and in
the poses build weighs the simplifier with, relative to the size. The combined error of a bone count and a
fraction is bounded by the sum of the two (the triangle inequality), which is what a budget
must stay within.
"""

from __future__ import annotations

import numpy as np

from skellod_cli import mesh_lods
from skellod_cli.ops import surface

STEP = 0.9             # each rung keeps about 10 % fewer triangles than the one above
SMALLEST = 0.02        # the ladder stops here: below, meshes are mostly gone
PROBES = 4000          # dropped vertices measured per primitive, rung and pose (evenly spread)


def ladder(ceiling: float = 1.0) -> list[float]:
    """Fractions from `ceiling` down, each STEP of the one before, no lower than SMALLEST."""
    out = [ceiling]
    while out[-1] * STEP >= SMALLEST:
        out.append(round(out[-1] * STEP, 6))
    return out


class MeshMeasure:
    """Mesh error (fraction of the size) of simplifying every skinned primitive to a fraction,
    each fraction simplified and measured once."""

    def __init__(self, ch, size: float):
        from skellod_cli.pipeline import deformation_for

        self.ch, self.size = ch, size
        self.deform = deformation_for(ch)
        self.cache: dict[float, float] = {1.0: 0.0}

    def __call__(self, fraction: float) -> float:
        if fraction not in self.cache:
            self.cache[fraction] = self._measure(fraction)
        return self.cache[fraction]

    def _measure(self, fraction: float) -> float:
        doc = self.ch.doc
        plan = mesh_lods.plan(doc, [1.0, fraction], mesh_lods.MESH_DEFAULTS, self.deform)
        worst = 0.0
        for (m, p), entry in plan.primitives.items():
            lay = entry.layout
            if lay is None:
                continue
            positions = doc.floats(doc.json["meshes"][m]["primitives"][p]["attributes"]
                                   ["POSITION"]).astype(np.float64)
            frames = [positions]
            posed = self.deform(m, p) if self.deform is not None else None
            if posed is not None and len(posed) == len(positions):
                frames += [posed[:, 3 * i:3 * i + 3].astype(np.float64)
                           for i in range(posed.shape[1] // 3)]
            used = np.unique(lay.order[lay.indices[0].astype(np.int64)])
            tris = lay.order[lay.indices[1].astype(np.int64)].reshape(-1, 3)
            dropped = np.setdiff1d(used, tris)
            if not len(dropped):
                continue
            if not len(tris):
                return np.inf
            probes = dropped[np.linspace(0, len(dropped) - 1,
                                         min(PROBES, len(dropped))).astype(np.int64)]
            worst = max([worst] + [float(surface.distance_to_surface(f[probes], f[tris])
                                         .max(initial=0.0)) for f in frames])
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


def choose(measure, mesh: MeshMeasure, spec, options: list[int], budget: float, bones_given: int,
           ceiling: float) -> tuple[int, float, float] | None:
    """(bones, triangle fraction, combined error) for a budget that chooses the triangles, at
    most `ceiling` (the LOD before's fraction: LODs are nested); None when even every bone and
    the ceiling's triangles exceed it."""
    from skellod_cli.budgets import BONES_SHARE, fewest

    m = spec.max_influences
    k = bones_given
    if spec.bones_auto:
        k = fewest(options, lambda n: measure.bones(n, m) <= BONES_SHARE * budget) or options[-1]
    bones = measure.bones(k, m)
    if bones + mesh(ceiling) > budget:
        return None
    f = fewest_triangles(ladder(ceiling), lambda x: bones + mesh(x) <= budget)
    if spec.bones_auto:
        k = fewest(options, lambda n: measure.bones(n, m) + mesh(f) <= budget)
    return k, f, measure.bones(k, m) + mesh(f)
