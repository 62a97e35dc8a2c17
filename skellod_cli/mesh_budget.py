"""The triangle side of an error budget: the LOD meshes a list of fractions gives, as build
writes them, matched to the input's mesh as `verify` matches a LOD file.

Fractions are searched on a ladder (1, 0.9, 0.81, ..., each about 10 % fewer triangles). Build
simplifies every LOD of a character together (each LOD from the one before, the layout chosen
over all of them), so a LOD's mesh depends on every LOD's fraction: a candidate is always
simplified with the whole list of fractions, and each list once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skellod_cli import anim, mesh_lods, verify
from skellod_cli.gltf_io import Document
from skellod_cli.ops import deviation

STEP = 0.9             # each rung keeps about 10 % fewer triangles than the one above
SMALLEST = 0.02        # the ladder stops here: below, meshes are mostly gone
KEEP_PLANS = 8         # simplified lists of fractions kept (the last one is build's)


def ladder(ceiling: float = 1.0) -> list[float]:
    """Fractions from `ceiling` down, each STEP of the one before, no lower than SMALLEST."""
    out = [ceiling]
    while out[-1] * STEP >= SMALLEST:
        out.append(round(out[-1] * STEP, 6))
    return out


def nested(fractions: list[float]) -> tuple[float, ...]:
    """The fractions as build simplifies them: LOD0 whole, none above the LOD before."""
    out = [1.0]
    for f in fractions[1:]:
        out.append(min(out[-1], float(f)))
    return tuple(out)


@dataclass(frozen=True)
class NodeLod:
    """One skinned node's LOD mesh, matched to the input's in the bind pose as verify does.

    source (W,) int64: the input vertex (in the node's mesh) each LOD vertex copies;
    correspondence: input mesh against LOD mesh; alone: the same on the input's vertices
    (`deviation.on_source`), which a LOD skin posed on the input's vertices measures.
    """

    source: np.ndarray
    correspondence: deviation.Correspondence
    alone: deviation.Correspondence


class Meshes:
    """The LOD meshes of a character for lists of fractions, simplified as build simplifies."""

    def __init__(self, doc: Document, options: mesh_lods.MeshOptions = mesh_lods.MESH_DEFAULTS,
                 deformation: mesh_lods.Deformation | None = None):
        self.doc, self.options, self.deformation = doc, options, deformation
        self.nodes = anim.skinned_nodes(doc)
        self.meshes = {n: verify.node_mesh(doc, n) for n in self.nodes}
        self.probes: dict | None = None  # the poses verify settles its matches in, when needed
        self.plans: dict[tuple[float, ...], mesh_lods.MeshPlan] = {}
        self.lods: dict[tuple[tuple[float, ...], int], dict[int, NodeLod]] = {}
        self.simplified = 0   # lists of fractions simplified so far

    def plan(self, fractions: list[float], progress=None) -> mesh_lods.MeshPlan:
        """mesh_lods.plan of the fractions, each distinct (nested) list simplified once."""
        key = nested(fractions)
        if key not in self.plans:
            if len(self.plans) >= KEEP_PLANS:
                self.plans.pop(next(iter(self.plans)))
            kwargs = {} if progress is None else {"progress": progress}
            self.plans[key] = mesh_lods.plan(self.doc, list(key), self.options, self.deformation,
                                             **kwargs)
            self.simplified += 1
        return self.plans[key]

    def lod(self, fractions: list[float], level: int) -> dict[int, NodeLod]:
        """Per skinned node, LOD `level`'s mesh when every LOD has its fraction in `fractions`."""
        key = (nested(fractions), level)
        if key not in self.lods:
            self.lods[key] = self._match(key[0], level)
        return self.lods[key]

    def _match(self, fractions: tuple[float, ...], level: int) -> dict[int, NodeLod]:
        plan = self.plan(list(fractions)) if fractions[level] < 1.0 else None
        out = {}
        matches: dict[int, tuple[np.ndarray, deviation.Match]] = {}  # nodes drawing one mesh
        for n in self.nodes:
            nm = self.meshes[n]
            if plan is None:  # every triangle: each input vertex is kept as itself
                every = np.arange(len(nm.positions), dtype=np.int64)
                corr = deviation.identity(every)
                out[n] = NodeLod(every, corr, deviation.on_source(corr, every))
                continue
            m = self.doc.json["nodes"][n]["mesh"]
            if self.probes is None:
                self.probes = verify.probe_poses(self.doc, self.nodes)
            if m not in matches:
                matches[m] = self._bind_match(plan, nm, m, level)
            source, bind = matches[m]
            corr = deviation.settle(bind, self.probes[n])
            out[n] = NodeLod(source, corr, deviation.on_source(corr, source))
        return out

    @staticmethod
    def _bind_match(plan: mesh_lods.MeshPlan, nm: verify.NodeMesh, m: int, level: int
                    ) -> tuple[np.ndarray, deviation.Match]:
        """Mesh `m`'s LOD `level` in the plan: the input vertex of each LOD vertex, and its
        bind-pose match with the input's mesh."""
        source, tris, base = [], [], 0
        for p in range(len(nm.offsets) - 1):
            entry = plan.primitives.get((m, p))
            lay = entry.layout if entry is not None else None
            first, count = int(nm.offsets[p]), int(nm.offsets[p + 1] - nm.offsets[p])
            if lay is None:  # kept as it is (too small, not triangles)
                source.append(np.arange(first, first + count, dtype=np.int64))
                inside = (nm.triangles >= first) & (nm.triangles < first + count)
                tris.append(nm.triangles[inside.all(axis=1)] - first + base)
            else:
                source.append(first + lay.order[:lay.prefix[level]].astype(np.int64))
                tris.append(lay.indices[level].astype(np.int64).reshape(-1, 3) + base)
            base += len(source[-1])
        source = np.concatenate(source) if source else np.zeros(0, np.int64)
        tris = np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)
        return source, deviation.match(nm.positions, nm.triangles, nm.positions[source], tris,
                                      source)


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
