"""Error budgets: LODs that give `max_error` and let build choose their bones (and triangles).

A LOD with `bones: auto` (or `max_error` alone) gets the fewest bones whose skin, folded and
trimmed to its `max_influences` exactly as the LOD file stores it, deviates at most `max_error`
(a fraction of the size, the skinned bind-pose diagonal) from the full pose at every sampled
frame of every clip. The count is a pair boundary (a cut never keeps one side of a mirror pair),
and it is minimal: the next smaller count that keeps pairs whole would exceed the budget.

When the triangles are chosen too, the bones get the first `BONES_SHARE` of the budget; the
triangles then take the fewest of a ladder of fractions (each about 10 % below the one
before) that keeps the combined error within the whole budget, and the bones are minimized
once more against the whole budget with those triangles.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from skellod_cli import mesh_budget
from skellod_cli.character import Character, LodPlan
from skellod_cli.errors import ConfigError
from skellod_cli.ops import order as order_mod
from skellod_cli.ops import removal
from skellod_cli.progress import SILENT, Progress

BONES_SHARE = 0.5      # of a budget that also chooses triangles, what the bones may use first
FPS = 30.0             # samples per second the budgets are measured at, plus every key time


@dataclass(frozen=True)
class Choice:
    """What a budget chose for one LOD, and what it measured (fractions of the size)."""

    level: int
    bones: int
    triangles: float
    error_rel: float          # combined error of the choice
    error_bones_rel: float    # its skin alone (every triangle)


class _Measure:
    """Bones-only deviation of every LOD skin of a character, measured once per bone count."""

    def __init__(self, ch: Character, progress: Progress):
        from skellod_cli import analyze

        self.clips = list(range(len(ch.doc.json.get("animations", []))))
        self.surface, diagonal = analyze.surface(ch.doc, ch.skeleton, self.clips, FPS, progress)
        self.size = diagonal if diagonal > 0 else 1.0
        self.pinned = analyze.skin_roots(ch.skeleton)
        self.ch = ch
        self.cache: dict[tuple[int, int], float] = {}

    def bones(self, k: int, max_influences: int) -> float:
        """Deviation (fraction of the size) of the first k joints of the order."""
        key = (k, max_influences)
        if key not in self.cache:
            kept = np.zeros(len(self.ch.skeleton), bool)
            kept[self.ch.order.new_to_old[:k]] = True
            error = removal.lod_deviation(self.surface, self.ch.skeleton.parents, self.pinned,
                                          kept, max_influences)
            self.cache[key] = float(error.max(initial=0.0)) / self.size
        return self.cache[key]


def counts(order: order_mod.Order) -> list[int]:
    """Bone counts a cut can keep without splitting a mirror pair, ascending."""
    return sorted({order_mod.pair_boundary(order, k) for k in range(1, len(order.new_to_old) + 1)})


def fewest(candidates: list[int], within) -> int | None:
    """The smallest candidate for which `within(k)` holds and fails for the candidate below it
    (a binary search, then a walk down in case the error is not monotonic); None if none does."""
    lo, hi = 0, len(candidates) - 1
    if not within(candidates[hi]):
        return None
    while lo < hi:
        mid = (lo + hi) // 2
        if within(candidates[mid]):
            hi = mid
        else:
            lo = mid + 1
    while lo > 0 and within(candidates[lo - 1]):
        lo -= 1
    return candidates[lo]


def resolve(ch: Character, plans: list[LodPlan], progress: Progress = SILENT,
            deformation_for=None) -> tuple[list[LodPlan], list[Choice]]:
    """Plans with every budget's bones (and triangles) chosen, and what each budget chose.

    `deformation_for(ch)` gives the poses build weighs the simplifier with, so the triangles a
    budget measures are simplified as build will simplify them.
    """
    budgeted = [p for p in plans if p.spec is not None and p.spec.budget]
    if not budgeted:
        return plans, []
    measure = _Measure(ch, progress)
    deform = deformation_for(ch) if deformation_for is not None else None
    mesh = mesh_budget.MeshMeasure(ch, measure.size, measure.clips, FPS, deform)
    options = counts(ch.order)
    out, choices, problems = [], [], []
    ceiling = 1.0  # LODs are nested: none has more triangles than the one before
    progress.task("error budgets", len(budgeted))
    for plan in plans:
        spec = plan.spec
        if spec is not None and spec.budget:
            progress.advance(1, f"LOD{plan.level}")
        if spec is None or not spec.budget:
            out.append(plan)
            ceiling = min(ceiling, spec.triangles) if spec is not None else ceiling
            continue
        budget = float(spec.max_error)
        m = spec.max_influences
        best = measure.bones(len(ch.skeleton), m)
        if best > budget:
            problems.append((spec.line, f"max_error {budget:g} cannot be met: even every joint "
                             f"deviates {best:.4g} of the size with max_influences {m}"))
            out.append(plan)
            continue
        if spec.triangles_auto:
            chosen = choose(measure, mesh, spec, options, budget, plan.bones, ceiling)
        else:
            f = min(ceiling, spec.triangles)
            k = fewest(options, lambda n, m=m, f=f, b=budget: measure.bones(n, m) + mesh(f) <= b) \
                if spec.bones_auto else plan.bones
            chosen = None if k is None else (k, f, measure.bones(k, m) + mesh(f))
        if chosen is None:
            problems.append((spec.line, f"max_error {budget:g} cannot be met: with every joint, "
                             f"the triangles of the LOD before alone deviate {mesh(ceiling):.4g} "
                             "of the size"))
            out.append(plan)
            continue
        k, triangles, combined = chosen
        ceiling = triangles
        out.append(LodPlan(level=plan.level, bones=k,
                           spec=dataclasses.replace(spec, triangles=triangles)))
        choices.append(Choice(level=plan.level, bones=k, triangles=triangles,
                              error_rel=combined, error_bones_rel=measure.bones(k, m)))
    progress.done()
    if problems:
        raise ConfigError(problems, ch.config.file,
                          hint="raise max_error, or allow more max_influences")
    return out, choices


def choose(measure: _Measure, mesh: mesh_budget.MeshMeasure, spec, options: list[int],
           budget: float, bones_given: int, ceiling: float) -> tuple[int, float, float] | None:
    """(bones, triangle fraction, combined error) for a budget that chooses the triangles, at
    most `ceiling` (the LOD before's fraction: LODs are nested); None when even every bone and
    the ceiling's triangles exceed it."""
    m = spec.max_influences
    k = bones_given
    if spec.bones_auto:
        k = fewest(options, lambda n: measure.bones(n, m) <= BONES_SHARE * budget) or options[-1]
    bones = measure.bones(k, m)
    if bones + mesh(ceiling) > budget:
        return None
    f = mesh_budget.fewest_triangles(mesh_budget.ladder(ceiling),
                                     lambda x: bones + mesh(x) <= budget)
    if spec.bones_auto:
        k = fewest(options, lambda n: measure.bones(n, m) + mesh(f) <= budget)
    return k, f, measure.bones(k, m) + mesh(f)
