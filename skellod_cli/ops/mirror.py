"""Mirror pairs: left and right joints found by name and confirmed by bind positions.

A name marks a side with a word (`LeftArm`, `mixamorig:RightHand`, `leg-left`, `Arm_Right`) or
a lone letter between separators (`L_Arm`, `arm_l`, `Arm.L`, `l_arm`, `J_Bip_L_Hand`,
`Bip01 L Thigh`), in any case, or with a letter that only its case sets apart (`lShldrBend`,
`HandL`). Two joints pair when their names are equal once the side marker
is blanked out (a trailing number is ignored when that alone keeps them apart, as in Fox's
`b_LeftLeg01_015` and `b_RightLeg01_019`), their parents are the same joint or a pair
themselves, and their bind positions mirror each other across the character's symmetry plane.
The plane is fitted to the candidate pairs, so names that only look like sides (`Lid`, `Rid`)
or sides that are not mirrored in the bind pose are refused.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

NO_PARTNER = -1
_SEP = r"[_.\-: |]"
# A side word: at the start, after a separator, or starting a new capitalized word.
_WORD = re.compile(rf"(?:^|(?<={_SEP})|(?-i:(?<=[a-z0-9])(?=[LR])))(left|right)", re.IGNORECASE)
# A lone side letter between separators (or the ends of the name).
_LETTER = re.compile(rf"(?:^|(?<={_SEP}))([lr])(?=$|{_SEP})", re.IGNORECASE)
# A lowercase side letter before a capitalized word (DAZ `lShldrBend`), or a capital one ending
# a name after a lowercase letter or a digit (`HandL`): case matters, so `Lower` is no side.
_CASED = re.compile(r"^([lr])(?=[A-Z])|(?<=[a-z0-9])([LR])$")
_TRAILING_NUMBER = re.compile(rf"{_SEP}?\d+$")


@dataclass(frozen=True)
class MirrorOptions:
    tolerance: float = 0.02   # largest mismatch of a mirrored position, as a fraction of the size


MIRROR_DEFAULTS = MirrorOptions()


def side_keys(name: str) -> list[tuple[str, int]]:
    """(key, side) for each side marker in `name`: the lowercased name with the marker blanked,
    side 0 for left and 1 for right. Empty when the name has no side marker."""
    out = []
    for pattern in (_WORD, _LETTER, _CASED):
        for m in pattern.finditer(name):
            g = m.lastindex
            side = 0 if m.group(g)[0] in "lL" else 1
            key = (name[:m.start(g)] + "\0" + name[m.end(g):]).lower()
            out.append((key, side))
    return out


def name_candidates(names) -> list[tuple[int, int]]:
    """(left, right) joint indices whose names differ only in their side marker, each joint in
    at most one candidate (ambiguous matches are dropped)."""
    names = list(names)
    found = _match(names, lambda key: key)
    taken = {j for pair in found for j in pair}
    rest = [n if i not in taken else "" for i, n in enumerate(names)]
    found += _match(rest, lambda key: _TRAILING_NUMBER.sub("", key))
    return sorted(found)


def _match(names: list[str], normalize) -> list[tuple[int, int]]:
    by_key: dict[tuple[str, int], set[int]] = {}
    for i, name in enumerate(names):
        if not name:
            continue
        for key, side in side_keys(name):
            by_key.setdefault((normalize(key), side), set()).add(i)
    edges = {(a, b) for (key, side), lefts in by_key.items() if side == 0
             for a in lefts for b in by_key.get((key, 1), ()) if a != b}
    degree: dict[int, int] = {}
    for a, b in edges:
        degree[a] = degree.get(a, 0) + 1
        degree[b] = degree.get(b, 0) + 1
    return [(a, b) for a, b in edges if degree[a] == 1 and degree[b] == 1]


def symmetry_plane(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, float]:
    """(unit normal (3,), offset) of the plane n.p = offset that best maps left (P, 3) onto
    right (P, 3) points by reflection: the normal is the main direction of the differences, the
    offset the median of the midpoints along it."""
    d = left - right
    _, _, vt = np.linalg.svd(d, full_matrices=False)
    normal = vt[0]
    # orient it so the left side is positive: a stable sign for the reflection
    if np.sum(d @ normal) < 0:
        normal = -normal
    offset = float(np.median((left + right) @ normal / 2))
    return normal, offset


def reflect(points: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """(n, 3) points (n, 3) reflected across the plane normal.p = offset."""
    return points - 2.0 * ((points @ normal) - offset)[:, None] * normal


def pairs(names, parents: np.ndarray, positions: np.ndarray,
          options: MirrorOptions = MIRROR_DEFAULTS) -> np.ndarray:
    """(P, 2) int64 confirmed mirror pairs (left, right), sorted by the left joint's index.

    names: J joint names; parents (J,) int64 parents-first (-1 for roots); positions (J, 3)
    float64 bind-pose world position of each joint.
    """
    parents = np.asarray(parents, np.int64)
    positions = np.asarray(positions, np.float64)
    candidates = np.array(name_candidates(names), np.int64).reshape(-1, 2)
    if not len(candidates):
        return candidates
    finite = np.all(np.isfinite(positions), axis=1)
    candidates = candidates[finite[candidates].all(axis=1)]
    if not len(candidates):
        return candidates
    spread = positions[finite].max(axis=0) - positions[finite].min(axis=0)
    size = float(np.linalg.norm(spread)) or 1.0
    tol = options.tolerance * size
    left, right = positions[candidates[:, 0]], positions[candidates[:, 1]]
    sided = np.zeros(len(parents), bool)
    sided[[i for i, n in enumerate(names) if side_keys(n)]] = True
    centre = positions[~sided & finite]

    def fit(normal, offset):
        mismatch = np.linalg.norm(reflect(left, normal, offset) - right, axis=1)
        off_plane = float(np.median(np.abs(centre @ normal - offset))) if len(centre) else 0.0
        return mismatch <= tol, off_plane  # joints on the plane (hips at one point) mirror too

    # (1) Each pair proposes the plane between its sides; the one most pairs agree with (then
    # the one the unsided joints lie closest to) wins and is refitted on those pairs.
    best = None
    for a, b in zip(left, right):
        d = a - b
        if np.linalg.norm(d) <= 0:
            continue
        normal = d / np.linalg.norm(d)
        keep, off_plane = fit(normal, float((a + b) @ normal / 2))
        score = (int(keep.sum()), -off_plane)
        if best is None or score > best[0]:
            best = (score, keep)
    if best is None:
        return np.zeros((0, 2), np.int64)
    keep = best[1]
    keep, off_plane = fit(*symmetry_plane(left[keep], right[keep]))
    # (2) A lone pair fits a plane of its own: the joints without a side must then lie on it.
    if keep.sum() == 1 and off_plane > tol:
        keep[:] = False
    confirmed = candidates[keep]
    # (3) Parents must be the same joint or a confirmed pair (parents-first: one pass).
    partner = np.full(len(parents), NO_PARTNER, np.int64)
    for left, right in sorted(map(tuple, confirmed), key=lambda p: max(p)):
        pl, pr = parents[left], parents[right]
        if pl == pr or (pl >= 0 and partner[pl] == pr):
            partner[left], partner[right] = right, left
    out = [(a, b) for a, b in confirmed if partner[a] == b]
    return np.array(sorted(out), np.int64).reshape(-1, 2)


def partners(pairs_: np.ndarray, n: int) -> np.ndarray:
    """(n,) int64 the other side of each joint's pair, NO_PARTNER when it has none."""
    out = np.full(n, NO_PARTNER, np.int64)
    pairs_ = np.asarray(pairs_, np.int64).reshape(-1, 2)
    out[pairs_[:, 0]] = pairs_[:, 1]
    out[pairs_[:, 1]] = pairs_[:, 0]
    return out


def equalize(values: np.ndarray, pairs_: np.ndarray) -> np.ndarray:
    """(J,) values with both sides of each pair given the larger of the two."""
    out = np.asarray(values, np.float64).copy()
    pairs_ = np.asarray(pairs_, np.int64).reshape(-1, 2)
    if len(pairs_):
        both = np.maximum(out[pairs_[:, 0]], out[pairs_[:, 1]])
        out[pairs_[:, 0]] = both
        out[pairs_[:, 1]] = both
    return out


def split_pairs(pairs_: np.ndarray, effective: np.ndarray) -> np.ndarray:
    """(S, 2) the pairs whose two sides have different effective importance (J,): a bone-count
    cut between them would keep one side only, so such cuts round down past the pair."""
    pairs_ = np.asarray(pairs_, np.int64).reshape(-1, 2)
    effective = np.asarray(effective, np.float64)
    return pairs_[effective[pairs_[:, 0]] != effective[pairs_[:, 1]]]
