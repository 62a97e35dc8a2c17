"""Error budgets: LODs that give `max_error` and let build choose their bones and triangles.

Every candidate is measured as `verify` measures the written file: the input's clips played at
FPS samples per second plus every key time (the rest pose without clips), the LOD's skin
(folded and trimmed to its `max_influences`, weights quantized as the file stores them) on the
LOD's mesh (simplified with every LOD's fraction, as build simplifies), against the input, under
the error model of `ops.deviation`. A choice is minimal on each axis it chooses: the next smaller
bone count at a mirror-pair boundary, and the next rung of triangles (about 10 % fewer), each
with the other axis as chosen, would exceed the budget.

A budget that chooses both starts the bones at BONES_SHARE of it (measured on every triangle),
takes the fewest triangles within the whole budget with those bones, then the fewest bones with
those triangles, and so on until neither moves. A LOD's mesh also depends on the LODs after it
(build weighs all of them when it simplifies), so the LODs are chosen again, up to PASSES times,
until every choice holds with all the others'.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from skellod_cli import anim, mesh_budget, mesh_lods, verify
from skellod_cli.character import Character, LodPlan
from skellod_cli.errors import ConfigError
from skellod_cli.gltf_io.influences import influence_sets
from skellod_cli.ops import deviation, rebind, skinning
from skellod_cli.ops import order as order_mod
from skellod_cli.ops import reduce as reduce_mod
from skellod_cli.progress import SILENT, Progress

BONES_SHARE = 0.5      # of a budget that also chooses triangles, what the bones start with
FPS = 30.0             # samples per second, plus every key time: verify's default
PASSES = 3             # rounds of choosing every LOD again with the others' choices
CHUNK_VALUES = 400_000  # posed coordinates per chunk of frames, as verify poses them
KEEP_VALUES = 48_000_000  # posed coordinates kept between measurements (192 MB); beyond,
                          # the clips are played again for each


@dataclass(frozen=True)
class Choice:
    """What a budget chose for one LOD and what it measured (errors are fractions of the size).

    fewer_bones / fewer_triangles: the next smaller candidate on each axis (None when there is
    none or the axis was given), and the combined error it measures with the other axis as
    chosen: over the budget, which is what makes the choice minimal.
    """

    level: int
    bones: int
    triangles: float
    error_rel: float                 # combined error: the LOD's skin on the LOD's mesh
    error_bones_rel: float           # its skin on every input vertex
    fewer_bones: int | None = None
    fewer_bones_rel: float | None = None
    fewer_triangles: float | None = None
    fewer_triangles_rel: float | None = None


@dataclass
class Resolved:
    """Plans with every budget's counts chosen, what was chosen, and the meshes simplified on the
    way (`meshes.plan(fractions)` is build's mesh plan, simplified once); meshes is None without
    budgets."""

    plans: list[LodPlan]
    choices: list[Choice]
    meshes: mesh_budget.Meshes | None = None


class Playback:
    """The input's clips played once as verify plays them; the combined error of LOD candidates.

    Positions are posed in float32 relative to the joints' centre, chunk by chunk, by verify's
    NodePoser; the LOD's own vertices are the LOD skin's posed input vertices at their sources,
    as they are in a file build writes. A LOD skin is posed as the skin of every joint (with the
    same max_influences) with only the vertices whose influences differ skinned again.
    """

    def __init__(self, ch: Character, progress: Progress = SILENT):
        doc = ch.doc
        options = verify.VerifyOptions(fps=FPS)
        self.ch = ch
        self.nodes = anim.skinned_nodes(doc)
        self.clips = verify.select_clips(doc, options)
        self.times = [verify.sample_times(doc, c, options) for c in self.clips]
        self.size = verify.bind_diagonal(doc, self.nodes) or 1.0
        self.posers = {n: verify.NodePoser(doc, n) for n in self.nodes}
        self.joints = np.unique(np.concatenate(
            [[]] + [doc.json["skins"][doc.json["nodes"][n]["skin"]]["joints"]
                    for n in self.nodes])).astype(np.int64)
        vertices = sum(int(p.offsets[-1]) for p in self.posers.values())
        frames = sum(len(t) for t in self.times)
        self.step = max(8, CHUNK_VALUES // max(1, 3 * vertices))
        # the input's posed vertices and the whole LOD skin's, and the world matrices, kept if
        # they fit; otherwise every measurement plays the clips again
        self.kept = frames * (6 * vertices + 32 * len(doc.json.get("nodes", []))) <= KEEP_VALUES
        self.frames = list(self._play(progress)) if self.kept and self.nodes else None
        self.bases: dict[int, tuple[dict, list]] = {}   # max_influences -> (influences, poses)
        self.skins: dict[tuple[int, int], dict] = {}
        self.cache: dict[tuple, tuple[float, float]] = {}
        self.measured = 0

    def _play(self, progress: Progress = SILENT):
        """(pose, world, origin (T, 3), {node: (V, 3, T) float32}) per chunk of frames."""
        doc = self.ch.doc
        progress.task("playing clips for the error budgets", sum(len(t) for t in self.times))
        for clip, times in zip(self.clips, self.times):
            for start in range(0, len(times), self.step):
                t = times[start:start + self.step]
                pose = anim.sample_locals(doc, clip, t)
                world = anim.world_matrices(doc, pose)
                origin = (world[:, self.joints][:, :, :3, 3].mean(axis=1) if len(self.joints)
                          else np.zeros((len(t), 3)))
                progress.advance(len(t))
                yield pose, world, origin, {n: self.posers[n].pose(pose, world, origin)
                                            for n in self.nodes}

    def _base(self, max_influences: int) -> tuple[dict, list | None]:
        """The skin of every joint trimmed to max_influences: per node its influences and
        poser, and its posed vertices per chunk when they are kept."""
        if max_influences not in self.bases:
            top = len(self.ch.skeleton)
            influences = {n: lod_influences(self.ch, n, top, max_influences) for n in self.nodes}
            posers = {n: verify.NodePoser(self.ch.doc, n, influences[n]) for n in self.nodes}
            poses = ([{n: posers[n].pose(pose, world, origin) for n in self.nodes}
                      for pose, world, origin, _ in self.frames] if self.frames is not None
                     else None)
            self.bases[max_influences] = ({n: (influences[n], posers[n]) for n in self.nodes},
                                          poses)
        return self.bases[max_influences]

    def skin(self, k: int, max_influences: int) -> dict:
        """Per skinned node, how the LOD skin of the first k joints differs from the base: a
        NodePoser of the whole mesh (morphed meshes), or (rows, skin, Prepared) per primitive
        whose influences differ."""
        key = (k, max_influences)
        if key not in self.skins:
            if len(self.skins) > 4:
                self.skins.pop(next(iter(self.skins)))
            base, _ = self._base(max_influences)
            doc = self.ch.doc
            out = {}
            for n in self.nodes:
                influences = lod_influences(self.ch, n, k, max_influences)
                prims = doc.json["meshes"][doc.json["nodes"][n]["mesh"]]["primitives"]
                if any(p.get("targets") for p in prims):
                    out[n] = verify.NodePoser(doc, n, influences)
                    continue
                offsets, parts = self.posers[n].offsets, []
                for p, (mine, theirs) in enumerate(zip(influences, base[n][0])):
                    if mine is None:
                        continue
                    rows = np.flatnonzero((mine[0] != theirs[0]).any(axis=1)
                                          | (mine[1] != theirs[1]).any(axis=1))
                    if len(rows):
                        points = doc.floats(prims[p]["attributes"]["POSITION"])[rows]
                        parts.append((offsets[p] + rows, skinning.prepare(
                            points, mine[0][rows], mine[1][rows])))
                out[n] = parts
            self.skins[key] = out
        return self.skins[key]

    def error(self, k: int, max_influences: int, lod: dict[int, mesh_budget.NodeLod],
              key=None) -> tuple[float, float]:
        """(combined, bones alone) largest error over every frame, fractions of the size, of the
        LOD skin of the first k joints on the LOD meshes `lod` (per node). `key` names `lod` for
        the cache of measurements."""
        if key is not None and (k, max_influences, key) in self.cache:
            return self.cache[(k, max_influences, key)]
        self.measured += 1
        doc = self.ch.doc
        skins = self.skin(k, max_influences)
        base, base_poses = self._base(max_influences)
        total = bones = 0.0
        frames = self.frames if self.frames is not None else self._play()
        for c, (pose, world, origin, full) in enumerate(frames):
            for n in self.nodes:
                if isinstance(skins[n], verify.NodePoser):
                    moved = skins[n].pose(pose, world, origin)
                else:
                    moved = (base_poses[c][n] if base_poses is not None
                             else base[n][1].pose(pose, world, origin))
                    if skins[n]:
                        moved = moved.copy()
                        matrices = anim.skin_matrices(doc, doc.json["nodes"][n]["skin"], world)
                        for rows, prepared in skins[n]:
                            moved[rows] = skinning.skin(prepared, matrices, origin)
                corr = lod[n].correspondence
                kept, dropped = deviation.displacements_planar(full[n], moved,
                                                               [corr.kept, corr.dropped])
                [rest] = deviation.deviations_planar(lod[n].alone, full[n], [moved])
                bones = max(bones, float(kept.error.max(initial=0.0)),
                            float(dropped.error.max(initial=0.0)))
                total = max(total, float(kept.error.max(initial=0.0)),
                            float(rest.error.max(initial=0.0)))
        out = (total / self.size, bones / self.size)
        if key is not None:
            self.cache[(k, max_influences, key)] = out
        return out


def lod_influences(ch: Character, node: int, k: int, max_influences: int) -> list:
    """Per primitive of node `node`'s mesh, the influences (joints (V, I) int64 into the input's
    skin, weights (V, I) float64) the LOD of the first k joints stores for the input's vertices,
    or None for a primitive without skin: folded onto kept ancestors, the strongest
    `max_influences` kept, weights quantized in the input's stored type (as build stores them,
    and as verify reads them)."""
    doc = ch.doc
    s = doc.json["nodes"][node]["skin"]
    lod = rebind.skin_lod(ch.skeleton, ch.order, s, k)
    size = len(ch.skeleton.skins[s])
    out = []
    for p, prim in enumerate(doc.json["meshes"][doc.json["nodes"][node]["mesh"]]["primitives"]):
        attrs = prim["attributes"]
        if "POSITION" not in attrs or not influence_sets(attrs):
            out.append(None)
            continue
        joints, weights = anim.influences(doc, prim, size, f"node {node} primitive {p}")
        ctype = doc.json["accessors"][attrs["WEIGHTS_0"]]["componentType"]
        units = reduce_mod.UNITS.get(ctype, reduce_mod.FLOAT_UNITS)
        cleaned = reduce_mod.clean(lod.remap[joints], weights,
                                   min(max_influences, joints.shape[1]), units)
        out.append((lod.entries[cleaned.joints], cleaned.weights / units))
    return out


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


def _walk_down(candidates: list, within):
    """The last of `candidates` (from the current, which holds, downwards) reached while each
    next one still holds."""
    i = 0
    while i + 1 < len(candidates) and within(candidates[i + 1]):
        i += 1
    return candidates[i]


class _Search:
    """Every LOD's bones and triangles as they stand, and the budgets' searches over them."""

    def __init__(self, ch: Character, plans: list[LodPlan], play: Playback,
                 meshes: mesh_budget.Meshes, progress: Progress):
        self.ch, self.plans, self.play, self.meshes = ch, plans, play, meshes
        self.progress = progress
        self.options = counts(ch.order)
        self.bones = [p.bones for p in plans]
        # a LOD whose triangles are still to be chosen takes the ceiling (the LOD before's)
        self.fractions = [1.0] + [1.0 if p.spec.triangles_auto else p.spec.triangles
                                  for p in plans[1:]]
        self.chosen: set[int] = set()   # levels with a choice made

    def error(self, level: int, k: int, f: float) -> tuple[float, float]:
        """(combined, bones alone) of LOD `level` with k bones and fraction f, the other LODs
        as they stand."""
        fractions = list(self.fractions)
        fractions[level] = f
        key = (mesh_budget.nested(fractions), level)
        lod = self.meshes.lod(fractions, level)
        self.progress.advance(1, f"LOD{level}: {k} joints, {100 * key[0][level]:.3g}% of the "
                                 "triangles")
        return self.play.error(k, self.plans[level].spec.max_influences, lod, key)

    def ceiling(self, level: int) -> float:
        return mesh_budget.nested(self.fractions)[level - 1]

    def choose(self, level: int) -> tuple[int, float] | str:
        """(bones, fraction) for LOD `level`'s budget, or what makes it impossible."""
        spec = self.plans[level].spec
        budget = float(spec.max_error)
        top, ceiling = self.options[-1], self.ceiling(level)
        k, f = self.bones[level], self.fractions[level]

        def within(n, x):
            return self.error(level, n, x)[0] <= budget

        # (1) What the other axis allows at best.
        if spec.triangles_auto:
            f = ceiling
            if not spec.bones_auto and not within(k, f):
                return (f"with its {k} bones and the triangles of the LOD before, the LOD "
                        f"deviates {self.error(level, k, f)[0]:.4g} of the size")
        if spec.bones_auto and not within(top, f):
            what = "the triangles of the LOD before" if spec.triangles_auto else \
                f"{100 * f:.3g}% of the triangles"
            return (f"even every joint, with {what}, deviates {self.error(level, top, f)[0]:.4g} "
                    f"of the size with max_influences {spec.max_influences}")
        # (2) The previous choice still holds with the others' choices: keep it.
        if level in self.chosen and self._holds(level, self.bones[level],
                                                self.fractions[level]):
            return self.bones[level], self.fractions[level]
        # (3) The split: bones on every triangle within their share, then the triangles.
        if spec.bones_auto and spec.triangles_auto:
            k = fewest(self.options, lambda n: self.error(level, n, 1.0)[1]
                       <= BONES_SHARE * budget) or top
            if not within(k, f):
                k = fewest(self.options, lambda n: within(n, f))
        elif spec.bones_auto:
            k = top
        # (4) Each axis in turn, never above where it stands, until neither moves: the first
        # search of an axis bisects, later ones walk down from where it stands (one step,
        # usually, to see that it still holds).
        searched_f = searched_k = None  # the other axis's value each axis was searched at
        while True:
            if spec.triangles_auto and searched_f != k:
                rungs = mesh_budget.ladder(ceiling)
                rungs = rungs[rungs.index(f) if f in rungs else 0:]
                f = (mesh_budget.fewest_triangles(rungs, lambda x, k=k: within(k, x))
                     if searched_f is None else _walk_down(rungs, lambda x, k=k: within(k, x)))
                searched_f = k
            if spec.bones_auto and searched_k != f:
                below = [n for n in self.options if n <= k][::-1]
                k = (fewest(below[::-1], lambda n, f=f: within(n, f)) if searched_k is None
                     else _walk_down(below, lambda n, f=f: within(n, f)))
                searched_k = f
            if ((not spec.triangles_auto or searched_f == k)
                    and (not spec.bones_auto or searched_k == f)):
                return k, f

    def settle(self, level: int) -> None:
        """Make LOD `level` meet its budget with the others as they stand, by bones only (its
        mesh does not change), when it has bones to choose."""
        spec = self.plans[level].spec
        budget = float(spec.max_error)
        f = self.fractions[level]
        if spec.bones_auto and self.error(level, self.bones[level], f)[0] > budget:
            k = fewest(self.options, lambda n: self.error(level, n, f)[0] <= budget)
            self.bones[level] = self.bones[level] if k is None else k

    def _holds(self, level: int, k: int, f: float) -> bool:
        """Whether (k, f) is within LOD `level`'s budget and minimal on each axis it chooses."""
        spec = self.plans[level].spec
        if spec.bones_auto and k not in self.options:
            return False
        if spec.triangles_auto and f not in mesh_budget.ladder(self.ceiling(level)):
            return False
        budget = float(spec.max_error)
        if self.error(level, k, f)[0] > budget:
            return False
        fewer_k, fewer_f = self.fewer(level, k, f)
        if fewer_k is not None and self.error(level, fewer_k, f)[0] <= budget:
            return False
        return fewer_f is None or self.error(level, k, fewer_f)[0] > budget

    def fewer(self, level: int, k: int, f: float) -> tuple[int | None, float | None]:
        """The next smaller candidate of each axis LOD `level` chooses, or None."""
        spec = self.plans[level].spec
        below = [n for n in self.options if n < k]
        fewer_k = below[-1] if spec.bones_auto and below else None
        fewer_f = None
        if spec.triangles_auto:
            rungs = mesh_budget.ladder(self.ceiling(level))
            if f in rungs and rungs.index(f) + 1 < len(rungs):
                fewer_f = rungs[rungs.index(f) + 1]
        return fewer_k, fewer_f

    def choice(self, level: int) -> Choice:
        k, f = self.bones[level], self.fractions[level]
        total, bones = self.error(level, k, f)
        fewer_k, fewer_f = self.fewer(level, k, f)
        return Choice(level=level, bones=k, triangles=f, error_rel=total, error_bones_rel=bones,
                      fewer_bones=fewer_k,
                      fewer_bones_rel=None if fewer_k is None else self.error(level, fewer_k, f)[0],
                      fewer_triangles=fewer_f,
                      fewer_triangles_rel=None if fewer_f is None else self.error(level, k,
                                                                                   fewer_f)[0])


def resolve(ch: Character, plans: list[LodPlan],
            mesh_options: mesh_lods.MeshOptions = mesh_lods.MESH_DEFAULTS,
            progress: Progress = SILENT, deformation_for=None) -> Resolved:
    """Plans with every budget's bones (and triangles) chosen, and what each budget chose.

    `deformation_for(ch)` gives the poses build weighs the simplifier with and `mesh_options`
    its options, so the triangles a budget measures are simplified as build will simplify them.
    Raises ConfigError naming the smallest figure reachable when a budget cannot be met.
    """
    budgeted = [p.level for p in plans if p.spec is not None and p.spec.budget]
    if not budgeted:
        return Resolved(plans, [])
    play = Playback(ch, progress)
    deform = deformation_for(ch) if deformation_for is not None else None
    meshes = mesh_budget.Meshes(ch.doc, mesh_options, deform)
    search = _Search(ch, plans, play, meshes, progress)
    progress.task("error budgets")
    for _ in range(PASSES):
        problems, moved = [], False
        for level in budgeted:
            chosen = search.choose(level)
            if isinstance(chosen, str):
                spec = plans[level].spec
                problems.append((spec.line, f"max_error {spec.max_error:g} cannot be met: "
                                 f"{chosen}"))
                continue
            moved |= chosen != (search.bones[level], search.fractions[level])
            search.bones[level], search.fractions[level] = chosen
            search.chosen.add(level)
        if problems:
            progress.done()
            raise ConfigError(problems, ch.config.file,
                              hint="raise max_error, or allow more max_influences or triangles")
        if not moved:
            break
    else:  # still moving: at least keep each LOD within its budget, with the bones alone
        for level in budgeted:
            search.settle(level)
    out = [plan if plan.level not in budgeted else
           LodPlan(level=plan.level, bones=search.bones[plan.level],
                   spec=dataclasses.replace(plan.spec, triangles=search.fractions[plan.level]))
           for plan in plans]
    choices = [search.choice(level) for level in budgeted]
    progress.done()
    return Resolved(out, choices, meshes)
