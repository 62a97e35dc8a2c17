"""Per-vertex influence rules over JOINTS_n / WEIGHTS_n arrays, as the glTF-Validator reads them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skellod_cli.components import FLOAT, UNSIGNED_BYTE, UNSIGNED_SHORT
from skellod_cli.gltf_io.influences import influence_sets
from skellod_cli.gltf_io.structure import set_gaps
from skellod_cli.rules import WEIGHT_SUM_EPSILON, Problem, pointer, stored
from skellod_cli.rules.names import prim_text, skin_text

# (component type, normalized) that glTF allows for the influence attributes.
INFLUENCE_FORMATS = {"JOINTS": {(UNSIGNED_BYTE, False), (UNSIGNED_SHORT, False)},
                     "WEIGHTS": {(FLOAT, False), (UNSIGNED_BYTE, True), (UNSIGNED_SHORT, True)}}


def format_ok(acc: dict, kind: str) -> bool:
    """Whether an accessor has a format glTF allows for JOINTS_n or WEIGHTS_n (`kind`)."""
    return acc.get("type") == "VEC4" and (
        acc.get("componentType"), bool(acc.get("normalized", False))) in INFLUENCE_FORMATS[kind]


def attribute_formats(gltf: dict) -> list[Problem]:
    """JOINTS_n/WEIGHTS_n attributes of any primitive whose accessor has a format glTF does not
    allow, one issue per attribute as the validator counts; with or without stored values."""
    out = []
    accessors = gltf.get("accessors", [])
    for m, mesh in enumerate(gltf.get("meshes", [])):
        for p, prim in enumerate(mesh.get("primitives", [])):
            bad = []
            for name, a in prim.get("attributes", {}).items():
                kind, _, n = name.partition("_")
                if kind in INFLUENCE_FORMATS and n.isdigit() and isinstance(a, int) and \
                        0 <= a < len(accessors) and not format_ok(accessors[a], kind):
                    acc = accessors[a]
                    norm = " normalized" if acc.get("normalized") else ""
                    bad.append((name, f"{name} is {acc.get('type')} of component type "
                                      f"{acc.get('componentType')}{norm}"))
            if bad:
                out.append(Problem("skin-attributes-format", f"{prim_text(gltf, m, p)}: "
                                   f"{'; '.join(b for _, b in bad)}, which glTF does not allow "
                                   "(JOINTS: unsigned byte or short VEC4; WEIGHTS: float, or "
                                   "normalized unsigned byte or short, VEC4)",
                                   pointer("meshes", m, "primitives", p, "attributes", bad[0][0]),
                                   count=len(bad)))
    return out


def set_gap_problems(gltf: dict) -> list[Problem]:
    """Primitives (of any mesh) whose JOINTS_n or WEIGHTS_n sets are numbered with a gap: one
    issue per kind, as the validator counts them; it then ignores every set of that kind."""
    out = []
    for m, mesh in enumerate(gltf.get("meshes", [])):
        for p, prim in enumerate(mesh.get("primitives", [])):
            attrs = prim.get("attributes", {})
            gaps = set_gaps(attrs)
            if gaps:
                names = ", ".join(sorted(a for a in attrs if a.partition("_")[0] in gaps))
                out.append(Problem("skin-attributes-gap", f"{prim_text(gltf, m, p)}: its "
                                   f"{' and '.join(f'{k}_n' for k in gaps)} sets ({names}) are not "
                                   "numbered 0, 1, ... without a gap, as glTF requires; glTF "
                                   "ignores them, so the primitive has no influences",
                                   pointer("meshes", m, "primitives", p, "attributes"),
                                   count=len(gaps)))
    return out


def attribute_counts(gltf: dict) -> list[Problem]:
    """JOINTS_n/WEIGHTS_n attributes of any primitive whose accessor holds another count than
    the primitive's first attribute, one issue per attribute, as the validator counts them."""
    out = []
    accessors = gltf.get("accessors", [])
    for m, mesh in enumerate(gltf.get("meshes", [])):
        for p, prim in enumerate(mesh.get("primitives", [])):
            first, bad = unequal_counts(prim.get("attributes", {}), accessors)
            if bad:
                out.append(Problem("skin-attributes-count", f"{prim_text(gltf, m, p)}: "
                                   + ", ".join(f"{name} {count}" for name, count in bad)
                                   + f" vertices against {first[1]} in {first[0]}; its weights "
                                   "are not checked",
                                   pointer("meshes", m, "primitives", p, "attributes", bad[0][0]),
                                   count=len(bad)))
    return out


def unequal_counts(attrs: dict, accessors: list) -> tuple[tuple | None, list[tuple]]:
    """(first attribute, its count) and the (name, count) of each JOINTS_n/WEIGHTS_n after it
    with another count: the validator compares every attribute with the first."""
    first, bad = None, []
    for name, a in attrs.items():
        if not (isinstance(a, int) and 0 <= a < len(accessors)):
            continue
        count = accessors[a].get("count")
        if first is None:
            first = (name, count)
        elif count != first[1] and name.partition("_")[0] in INFLUENCE_FORMATS:
            bad.append((name, count))
    return first, bad


@dataclass(frozen=True)
class InfluenceCheck:
    """What the rules find in one primitive's influences; masks are (v,) bool.

    `*_elements` count the JOINTS/WEIGHTS components concerned, as the validator reports them
    (one issue per component; one per set for an unnormalized vertex).
    """

    out_of_range: np.ndarray
    out_of_range_elements: int
    weighted_out_of_range: np.ndarray  # out of range and given weight: build cannot repair it
    negative: np.ndarray
    negative_elements: int
    duplicate: np.ndarray
    duplicate_elements: int
    unnormalized: np.ndarray
    unnormalized_elements: int
    zero_weight: np.ndarray            # a slot without weight names a joint other than 0
    zero_weight_elements: int
    empty: np.ndarray                  # no weight at all
    sums: np.ndarray                   # (v,) float64 the validator's float32 sum
    largest: int                       # the largest JOINTS index
    lowest: float                      # the lowest finite weight
    nonfinite: int                     # vertices with a NaN or infinite weight
    influences: np.ndarray             # (v,) int64 distinct joints with non-zero weight


def check(joints: np.ndarray, weights: np.ndarray, joint_count: int) -> InfluenceCheck:
    """The influence rules of one primitive.

    joints (v, 4*sets) integer and weights (v, 4*sets) float64 (normalized integers already
    mapped to [0, 1]), in the stored order: set 0's four components, then set 1's...
    joint_count is the smallest joint count of the skins that deform the primitive.
    Like the validator: a weight is summed once per distinct joint (float32 accumulation), a
    negative weight is not summed, an index past the skin is skipped, and a vertex is not
    normalized when |sum - 1| exceeds WEIGHT_SUM_EPSILON per weight summed.
    """
    joints = np.asarray(joints, np.int64)
    weights = np.asarray(weights, np.float64)
    v, width = joints.shape
    sets = width // 4
    # the validator walks component c of every set before component c + 1
    order = [4 * i + c for c in range(4) for i in range(sets)]
    j, w = joints[:, order], weights[:, order]
    oob = j >= joint_count
    used = ~oob & (w != 0)
    same = (j[:, :, None] == j[:, None, :]) & used[:, :, None] & used[:, None, :]
    earlier = np.tril(np.ones((width, width), bool), -1)  # [k, k'] for k' < k
    dup = (same & earlier[None]).any(axis=2)
    summed = used & ~dup & (w > 0)
    total = np.zeros(v, np.float32)
    for k in range(width):  # float32 after every addition, in the validator's order
        total = np.where(summed[:, k], (total.astype(np.float64) + w[:, k]).astype(np.float32),
                         total)
    distinct = (used & ~dup).sum(axis=1)
    threshold = WEIGHT_SUM_EPSILON * summed.sum(axis=1)
    unnormalized = np.abs(total.astype(np.float64) - 1.0) > threshold
    negative = used & (w < 0)
    zero_weight = (w == 0) & (j != 0) & ~oob  # an index past the skin is reported as that
    bad_float = ~np.isfinite(w)
    return InfluenceCheck(
        out_of_range=oob.any(axis=1), out_of_range_elements=int(oob.sum()),
        weighted_out_of_range=(oob & (w != 0)).any(axis=1),
        negative=negative.any(axis=1) | bad_float.any(axis=1),
        negative_elements=int(negative.sum()),
        duplicate=dup.any(axis=1), duplicate_elements=int(dup.sum()),
        unnormalized=unnormalized, unnormalized_elements=int(unnormalized.sum()) * sets,
        zero_weight=zero_weight.any(axis=1), zero_weight_elements=int(zero_weight.sum()),
        empty=~(np.where(np.isfinite(w), w, 0.0) > 0).any(axis=1),
        sums=total.astype(np.float64), influences=distinct.astype(np.int64),
        largest=int(j.max(initial=0)), lowest=float(np.min(w, where=~bad_float, initial=0.0)),
        nonfinite=int(bad_float.any(axis=1).sum()))


def skinned(gltf: dict) -> list[tuple[int, int, int, int]]:
    """(mesh, primitive, sets, skin) for each primitive with influences of each mesh a skinned
    node uses, once per primitive; `skin` is the one with the fewest joints among the skins
    that deform the mesh, which is what its JOINTS indices must stay below. Influences that
    store no values (all zeros) are left out, as the validator leaves them."""
    fewest: dict[int, int] = {}
    skins = gltf.get("skins", [])
    for node in gltf.get("nodes", []):
        # a skin without joints: the validator checks no influences against it
        if "mesh" in node and "skin" in node and skins[node["skin"]]["joints"]:
            m, s = node["mesh"], node["skin"]
            if m not in fewest or len(skins[s]["joints"]) < len(skins[fewest[m]]["joints"]):
                fewest[m] = s
    out = []
    for m in sorted(fewest):
        for p, prim in enumerate(gltf["meshes"][m]["primitives"]):
            attrs = prim.get("attributes", {})
            sets = influence_sets(attrs)
            if sets and all(stored(gltf, attrs[f"{kind}_{i}"]) for i in range(sets)
                            for kind in ("JOINTS", "WEIGHTS")):
                out.append((m, p, sets, fewest[m]))
    return out


def problems(gltf: dict, m: int, p: int, s: int, found: InfluenceCheck) -> list[Problem]:
    """The findings of `check` on mesh m primitive p, whose JOINTS index skin s."""
    where = prim_text(gltf, m, p)
    v = len(found.sums)
    at = pointer("meshes", m, "primitives", p, "attributes")
    out = []
    if found.out_of_range.any():
        count = len(gltf["skins"][s]["joints"])
        out.append(Problem("joints-out-of-range", f"{where}: {int(found.out_of_range.sum())} "
                           f"vertices use JOINTS indices up to {found.largest}, but "
                           f"{skin_text(gltf, s)} has {count} joints "
                           f"({int(found.weighted_out_of_range.sum())} of these vertices give "
                           "them weight)", at + "/JOINTS_0",
                           count=found.out_of_range_elements))
    if found.negative.any():
        nonfinite = f"; {found.nonfinite} with NaN or infinity" if found.nonfinite else ""
        out.append(Problem("weights-negative", f"{where}: {int(found.negative.sum())} of {v} "
                           f"vertices have negative weights (down to {found.lowest:.6g}"
                           f"{nonfinite})", at + "/WEIGHTS_0",
                           count=max(1, found.negative_elements)))
    if found.unnormalized.any():
        sums = found.sums[found.unnormalized]
        empty = int(found.empty.sum())
        extra = f"; {empty} have no weight at all" if empty else ""
        out.append(Problem("weights-not-normalized", f"{where}: {int(found.unnormalized.sum())} "
                           f"of {v} vertices have weights that do not sum to 1 (sums "
                           f"{float(np.nanmin(sums)):.6g} to {float(np.nanmax(sums)):.6g}{extra})",
                           at + "/WEIGHTS_0", count=found.unnormalized_elements))
    if found.duplicate.any():
        out.append(Problem("weights-duplicate-joint", f"{where}: {int(found.duplicate.sum())} of "
                           f"{v} vertices name the same joint in two slots with weight",
                           at + "/JOINTS_0", count=found.duplicate_elements))
    if found.zero_weight.any():
        out.append(Problem("joints-zero-weight", f"{where}: {int(found.zero_weight.sum())} of {v} "
                           f"vertices have {found.zero_weight_elements} slot(s) with zero weight "
                           "that name a joint other than 0 (unused slots should name joint 0)",
                           at + "/JOINTS_0", count=found.zero_weight_elements))
    return out
