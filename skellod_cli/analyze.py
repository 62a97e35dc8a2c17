"""`analyze`: importances from the character's own animations, by progressive joint removal.

Every clip (or those named) is sampled; `ops.removal.greedy` then removes joints one leaf at a
time, always the one whose removal moves the skinned surface least (mirror pairs together). A
joint's importance is the deviation, in percent of the size (the skinned bind-pose diagonal),
at which it is removed, kept strictly increasing along the removal by steps of 0.0001, so the
sidecar's order is exactly the removal order reversed and a LOD `importance: 1` threshold keeps
the joints whose removal would move the surface 1 % of the size or more. Without animations
the importances are `init`'s skin-weight suggestion.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from skellod_cli import anim, transform
from skellod_cli import config as config_mod
from skellod_cli import skeleton as skeleton_mod
from skellod_cli.character import mirror_pairs
from skellod_cli.errors import InputError, UsageError
from skellod_cli.gltf_io import Document, read
from skellod_cli.gltf_io.atomic import write_files
from skellod_cli.gltf_io.influences import influence_sets
from skellod_cli.init import _comment, _quoted, suggest
from skellod_cli.inspect import influence_summary, tree_order
from skellod_cli.ops import mirror, removal
from skellod_cli.ops import order as order_mod
from skellod_cli.ops import weights as weights_mod
from skellod_cli.progress import SILENT, Progress
from skellod_cli.skeleton import NO_PARENT, Skeleton

UNITS = 10_000            # importance is written in units of 0.0001 % of the size
CHUNK_FRAMES = 64         # frames posed at once while sampling


@dataclass(frozen=True)
class AnalyzeOptions:
    out: Path | None = None                  # YAML to write; default <stem>.skellod.yaml beside it
    clips: tuple[str, ...] = ()              # clip names or indices; empty = every clip
    fps: float = 30.0                        # samples per second, plus every key time
    merge: bool = False                      # keep the existing sidecar's values, fill in the rest
    force: bool = False                      # overwrite an existing file
    curve: Path | None = None                # also plot deviation against joints kept (.png/.csv)
    levels: tuple[float, ...] = (0.005, 0.01, 0.02)  # errors (fractions of the size) of the
                                             # suggested LODs
    resource_root: Path | None = None        # folder the input's URIs may resolve into


ANALYZE_DEFAULTS = AnalyzeOptions()


@dataclass
class AnalyzeResult:
    path: Path                               # the sidecar written
    text: str                                # its YAML
    importance: dict[str, float]             # joint name -> importance written
    kept: np.ndarray                         # (S + 1,) joints kept before and after each step
    error_rel: np.ndarray                    # (S + 1,) deviation (fraction of the size) at each
    lods: list[tuple[int, float]]            # suggested (bones, level)
    frames: int                              # frames sampled over all clips
    diagonal: float                          # the size deviations are relative to
    pairs: list[tuple[str, str]]             # mirror pairs (left, right)
    curve: Path | None = None
    notes: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        """What `skellod analyze --json` prints."""
        return {"file": str(self.path), "importance": self.importance,
                "lods": [{"bones": b, "max_error": level} for b, level in self.lods],
                "curve": {"bones": self.kept.tolist(), "error_rel": self.error_rel.tolist()},
                "frames": self.frames, "diagonal": self.diagonal,
                "mirror_pairs": [list(p) for p in self.pairs], "notes": self.notes,
                **({"curve_file": str(self.curve)} if self.curve else {})}


def analyze(input_path: Path, options: AnalyzeOptions = ANALYZE_DEFAULTS,
            progress: Progress = SILENT) -> AnalyzeResult:
    """Compute importances from the animations and write them as a sidecar."""
    input_path = Path(input_path)
    target = Path(options.out) if options.out else config_mod.sidecar_for(input_path)
    _check(options, target)
    doc = read(input_path, options.resource_root)
    sk = skeleton_mod.from_gltf(doc.json, doc.name)
    pairs = mirror_pairs(doc, sk)
    existing = config_mod.load(target) if options.merge else None
    notes: list[str] = []
    clips = _clips(doc, options)
    if clips:
        values, comments, kept, error_rel, frames, diagonal = _from_animations(
            doc, sk, pairs, clips, options, progress)
        lods = _suggest_lods(kept, error_rel, options.levels, len(sk))
    else:
        notes.append(f"{doc.name} has no animations: importances are suggested from the skin "
                     "weight each joint's subtree carries, as `skellod init` does")
        values, comments = _from_weights(doc, sk, pairs)
        kept, error_rel, frames, diagonal, lods = np.array([len(sk)]), np.zeros(1), 0, 0.0, []
    text = _yaml(doc, sk, values, comments, lods, clips, frames, existing, target)
    config_mod.parse(text, target)  # what analyze writes must load
    files = [(target, text.encode())]
    if options.curve is not None:
        from skellod_cli import verify

        files.append((Path(options.curve), verify.curve_bytes(
            options.curve, kept, error_rel * (diagonal or 1.0),
            [len(sk)] + [b for b, _ in lods], diagonal or 1.0)))
    write_files(files, inputs=doc.source_paths())  # the sidecar and the curve, or neither
    return AnalyzeResult(path=target, text=text,
                         importance={sk.names[j]: float(values[j]) for j in range(len(sk))},
                         kept=kept, error_rel=error_rel, lods=lods, frames=frames,
                         diagonal=diagonal, pairs=[(sk.names[a], sk.names[b]) for a, b in pairs],
                         curve=options.curve, notes=notes)


def _check(options: AnalyzeOptions, target: Path) -> None:
    """Refuse what would fail after the work: options, overwrites, a plot without matplotlib."""
    if not options.fps > 0:
        raise UsageError(f"fps must be greater than 0, not {options.fps}")
    if options.merge and not target.exists():
        raise UsageError(f"--merge: {target} does not exist", hint="run without --merge to "
                         "write a new sidecar, or pass the sidecar to merge with -o")
    if target.exists() and not (options.force or options.merge):
        raise UsageError(f"{target} exists", hint="pass --force to overwrite it, or --merge to "
                         "keep its hand-set values")
    if options.curve is not None:
        suffix = Path(options.curve).suffix.lower()
        if suffix not in (".png", ".csv"):
            raise UsageError(f"unknown curve format '{Path(options.curve).suffix}'; use .png or .csv")
        if suffix == ".png":
            try:
                import matplotlib  # noqa: F401
            except ImportError:
                raise UsageError("--curve FILE.png needs matplotlib",
                                 hint="pip install skellod[plot], or write a .csv") from None


def _clips(doc: Document, options: AnalyzeOptions) -> list[int]:
    if options.clips:
        return list(dict.fromkeys(anim.clip_index(doc, c) for c in options.clips))
    return list(range(len(doc.json.get("animations", []))))


# --- from the animations ----------------------------------------------------------------------


def surface(doc: Document, sk: Skeleton, clips: list[int], fps: float,
            progress: Progress = SILENT) -> tuple[removal.Surface, float]:
    """The skinned vertices of every skinned node and the joints' skin matrices at every sampled
    frame of `clips`, and the size (bind-pose diagonal) deviations are relative to."""
    from skellod_cli import verify

    ibm = anim.first_skin_ibms(doc, sk)
    bind = transform.affine_inverse(ibm)
    nodes = anim.skinned_nodes(doc)
    # (1) Vertices: each influence's point in the bind space of the first skin's matrices.
    rest = anim.sample_locals(doc, None)
    joints, weights, points, groups = [], [], [], []
    tables: dict[tuple[int, ...], int] = {}  # skins over the same joints fold alike
    for n in nodes:
        s = doc.json["nodes"][n]["skin"]
        skin_joints = sk.skins[s]
        group = tables.setdefault(tuple(sorted(skin_joints.tolist())), len(tables))
        skin_ibm = anim.inverse_bind_matrices(doc, s)
        morph = anim.morph_weights(doc, n, rest)
        for p, prim in enumerate(doc.json["meshes"][doc.json["nodes"][n]["mesh"]]["primitives"]):
            attrs = prim["attributes"]
            if "POSITION" not in attrs or not influence_sets(attrs):
                continue
            x = anim.primitive_points(doc, prim, morph)[0]
            j, w = anim.influences(doc, prim, len(skin_joints), f"node {n} primitive {p}")
            u = skin_joints[j]
            m = bind[u] @ skin_ibm[j]                                   # (V, I, 4, 4)
            joints.append(u)
            weights.append(w)
            points.append(np.einsum("vkij,vj->vki", m[..., :3, :3], x) + m[..., :3, 3])
            groups.append(np.full(len(u), group, np.int64))
    if joints:
        width = max(a.shape[1] for a in joints)
        joints = np.concatenate([np.pad(a, ((0, 0), (0, width - a.shape[1]))) for a in joints])
        weights = np.concatenate([np.pad(a, ((0, 0), (0, width - a.shape[1]))) for a in weights])
        points = np.concatenate([np.pad(a, ((0, 0), (0, width - a.shape[1]), (0, 0)))
                                 for a in points])
        groups = np.concatenate(groups)
    else:
        joints, weights, points = (np.zeros((0, 4), np.int64), np.zeros((0, 4)),
                                   np.zeros((0, 4, 3)))
        groups = np.zeros(0, np.int64)
    # (2) Skin matrices at every frame of every clip.
    times = [anim.clip_times(doc, c, fps) for c in clips]
    progress.task("playing clips", sum(len(t) for t in times))
    skin = []
    for c, t in zip(clips, times):
        for start in range(0, len(t), CHUNK_FRAMES):
            chunk = t[start:start + CHUNK_FRAMES]
            world = anim.world_matrices(doc, anim.sample_locals(doc, c, chunk))
            skin.append((world[:, sk.nodes] @ ibm)[:, :, :3, :].astype(np.float32))
            progress.advance(len(chunk), doc.json["animations"][c].get("name") or f"#{c}")
    progress.done()
    matrices = np.concatenate(skin) if skin else np.zeros((0, len(sk), 3, 4), np.float32)
    return (removal.Surface(skin=matrices, joints=joints, weights=weights, points=points,
                            groups=groups, fold_parents=fold_parents(sk, list(tables))),
            verify.bind_diagonal(doc, nodes))


def fold_parents(sk: Skeleton, skins: list[tuple[int, ...]]) -> np.ndarray:
    """(G, J) int64 for each joint set (a skin's `joints`, as skeleton joints), where a removed
    joint's vertices go, as that skin's LOD skins fold them: the nearest ancestor in the set; -1
    for the set's roots, which stay animated, and for joints outside it. One table of the
    skeleton's parents, roots kept, when there are no sets."""
    if not skins:
        return np.asarray(sk.parents, np.int64)[None].copy()
    out = np.full((len(skins), len(sk)), NO_PARENT, np.int64)
    for g, joints in enumerate(skins):
        joints = np.asarray(joints, np.int64)
        member = np.zeros(len(sk), bool)
        member[joints] = True
        nearest = np.full(len(sk), NO_PARENT, np.int64)  # nearest member ancestor of each joint
        for j in range(len(sk)):  # parents-first
            p = sk.parents[j]
            if p != NO_PARENT:
                nearest[j] = p if member[p] else nearest[p]
        out[g, joints] = nearest[joints]
    return out


def skin_roots(sk: Skeleton) -> np.ndarray:
    """(J,) bool joints that are a root of some skin: every LOD keeps them animated."""
    out = np.zeros(len(sk), bool)
    for s, joints in enumerate(sk.skins):
        out[joints[sk.skin_parents(s) < 0]] = True
    return out


def tie_rank(sk: Skeleton, pairs: np.ndarray) -> np.ndarray:
    """(J,) int64 position of each joint in the order all-equal importances give."""
    return order_mod.sort(np.ones(len(sk)), sk.parents, pairs).old_to_new


def _from_animations(doc, sk, pairs, clips, options, progress):
    """(importance (J,), comment per joint, kept (S+1,), error_rel (S+1,), frames, diagonal)."""
    surf, diagonal = surface(doc, sk, clips, options.fps, progress)
    _finite(doc, np.isfinite(diagonal) and np.all(np.isfinite(surf.skin))
            and np.all(np.isfinite(surf.points)))
    size = diagonal if diagonal > 0 else 1.0
    removable = int(np.count_nonzero(sk.parents >= 0))
    progress.task("removing joints", removable)
    result = removal.greedy(sk.parents, skin_roots(sk), pairs, surf, tie_rank(sk, pairs),
                            quantum=size / (100 * UNITS), progress=progress)
    progress.done()
    error_rel = result.error / size
    _finite(doc, np.all(np.isfinite(error_rel)))
    # strictly increasing along the removal, so the sidecar reproduces exactly this order
    units = np.zeros(len(result.steps), np.int64)
    last = 0
    for s, e in enumerate(error_rel):
        last = units[s] = max(int(round(e * 100 * UNITS)), last + 1)
    values = np.full(len(sk), (last + 1) / UNITS)
    comments = ["root: kept in every LOD"] * len(sk)
    for s, joints in enumerate(result.steps):
        values[joints] = units[s] / UNITS
        for j in joints:
            comments[j] = f"error {error_rel[s]:.6f} of the size once removed"
    counts = np.array([len(j) for j in result.steps], np.int64)
    kept = len(sk) - np.concatenate([[0], np.cumsum(counts)])
    return values, comments, kept, np.concatenate([[0.0], error_rel]), len(surf.skin), diagonal


def _finite(doc: Document, ok) -> None:
    if not ok:
        raise InputError("playing the animations gives positions that are not finite numbers "
                         "(values too large for float32, or NaN)", doc.name,
                         hint="run `skellod validate` for the problems of the file")


def _suggest_lods(kept: np.ndarray, error_rel: np.ndarray, levels, n: int) -> list[tuple[int, float]]:
    """(bones, level) for each error level: the fewest joints whose deviation stays within it."""
    out: list[tuple[int, float]] = []
    for level in sorted(levels):
        within = np.flatnonzero(error_rel <= level)
        bones = int(kept[within[-1]]) if len(within) else n
        if bones < n and all(bones != b for b, _ in out):
            out.append((bones, level))
    return sorted(out, key=lambda x: -x[0])


# --- without animations -------------------------------------------------------------------------


def _from_weights(doc, sk, pairs):
    """`init`'s suggestion: importance from the share of skin weight of each joint's subtree."""
    carried = influence_summary(doc, sk)["totals"]
    subtree = weights_mod.subtree_totals(carried, sk.parents)
    total = carried.sum() or 1.0
    values = mirror.equalize(suggest(subtree / total), pairs)
    comments = [f"weight {100 * carried[j] / total:.1f}%, subtree {100 * subtree[j] / total:.1f}%"
                for j in range(len(sk))]
    return values, comments


# --- the YAML ---------------------------------------------------------------------------------


def _yaml(doc, sk, values, comments, lods, clips, frames, existing, target) -> str:
    lines = [f"# skellod sidecar for {_comment(doc.name)} from `skellod analyze`: {len(sk)} joints."]
    if clips:
        lines += [f"# {len(clips)} clip(s), {frames} frames sampled. Each importance is the "
                  "deviation, in percent of the",
                  "# size (the skinned bind-pose diagonal), at which removing the joint moves "
                  "the surface;",
                  "# `importance: 1` as a LOD threshold keeps the joints worth 1% or more."]
    else:
        lines.append("# No animations: importances follow the skin weight of each subtree.")
    lines.append("skellod: 1")
    covered = np.zeros(len(sk), bool)
    kept_rules: list[str] = []
    if existing is not None:
        if existing.default_importance is not None:
            lines.append(f"default_importance: {existing.default_importance:g}")
        covered = _covered(existing, sk)
        width = max([len(_quoted(r.key)) for r in existing.rules] + [0]) + 2
        kept_rules = [f"  {_quoted(r.key) + ':':<{width}} {r.value:g}   # kept from {target.name}"
                      for r in existing.rules]
    lines.append("importance:")
    lines += kept_rules
    used: set[str] = {r.key for r in existing.rules} if existing is not None else set()
    names = [sk.names[j] for j in range(len(sk)) if not covered[j]]
    width = max([len(_quoted(n)) for n in names] + [0]) + 2
    depth = sk.depth
    for j in tree_order(sk.parents):
        if covered[j]:
            continue
        key = sk.names[j]
        if key in used:  # a duplicate name would be a duplicate YAML key: use the node token
            key = f"#{sk.nodes[j]}"
        used.add(key)
        value = f"{values[j]:.4f}" if clips else f"{values[j]:g}"
        lines.append(f"  {_quoted(key) + ':':<{width}} {value:<8} # {'. ' * min(int(depth[j]), 24)}"
                     f"{comments[j]}")
    section = _sections(target) if existing is not None else {}
    if "lods" in section:
        lines.append(section["lods"])
    elif lods:
        lines.append("lods:                      # the fewest joints within each error level")
        for bones, level in lods:
            lines.append(f"  - bones: {bones:<5}           # error within {100 * level:g}% of the size")
    elif not clips:
        lines += ["lods:", "  - bones: \"50%\"", "  - bones: \"25%\""]
    if "validate" in section:
        lines.append(section["validate"])
    return "\n".join(lines) + "\n"


def _covered(config: config_mod.Config, sk: Skeleton) -> np.ndarray:
    """(J,) bool joints some rule of `config` sets (by name, node token or pattern)."""
    out = np.zeros(len(sk), bool)
    for j, name in enumerate(sk.names):
        token = f"#{sk.nodes[j]}"
        out[j] = any(fnmatch.fnmatchcase(name, r.key) if r.is_pattern else r.key in (name, token)
                     for r in config.rules)
    return out


def _sections(path: Path) -> dict[str, str]:
    """The text of the `lods:` and `validate:` sections of a sidecar, as written."""
    text = path.read_text(encoding="utf-8-sig")
    root = yaml.compose(text, Loader=yaml.SafeLoader)
    out = {}
    if isinstance(root, yaml.MappingNode):
        for key, value in root.value:
            if key.value in ("lods", "validate"):
                start = text.rfind("\n", 0, key.start_mark.index) + 1
                out[key.value] = text[start:value.end_mark.index].rstrip()
    return out
