"""Animation rules: key times, rotation keys, and how sampler data is laid out."""

from __future__ import annotations

import numpy as np

from skellod_cli.rules import QUATERNION_TOLERANCE, Problem, pointer
from skellod_cli.rules.names import anim_text


def bad_times(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(non_increasing, negative), each (n,) bool, for key times t (n,) float, as the validator
    reads them: a negative key is reported and skipped; any other key must be above the last
    non-negative key before it. Non-finite keys count as not increasing."""
    t = np.asarray(t, np.float64)
    n = len(t)
    negative = t < 0
    index = np.where(negative, -1, np.arange(n))
    last = np.maximum.accumulate(np.concatenate([[-1], index[:-1]])) if n else index
    previous = np.where(last >= 0, t[np.maximum(last, 0)], 0.0)
    not_increasing = (~negative & (np.arange(n) > 0) & ~(t > previous)) | ~np.isfinite(t)
    return not_increasing, negative


def rotation_not_unit(q: np.ndarray, cubic: bool) -> np.ndarray | None:
    """(keys,) bool: rotation keys whose length is off 1 by more than QUATERNION_TOLERANCE.

    q (n, 4) float (normalized integers mapped to [-1, 1]); for CUBICSPLINE only the values are
    checked, not the tangents. None when the data has no quaternion shape.
    """
    q = np.asarray(q, np.float64)
    if q.ndim != 2 or q.shape[1] != 4:
        return None
    if cubic:
        if len(q) % 3:
            return None
        q = q.reshape(-1, 3, 4)[:, 1]
    length = np.sqrt((q * q).sum(axis=1))
    return ~np.isfinite(length) | (np.abs(length - 1.0) > QUATERNION_TOLERANCE)


def strided_sampler_data(gltf: dict) -> list[tuple[int, int, str]]:
    """(animation, sampler, "input" or "output") of every sampler accessor whose buffer view has
    a byteStride, which glTF forbids for animation data."""
    out = []
    for a, anim in enumerate(gltf.get("animations", [])):
        for s, sampler in enumerate(anim.get("samplers", [])):
            for key in ("input", "output"):
                if _strided(gltf, sampler.get(key)):
                    out.append((a, s, key))
    return out


def strided_ibm(gltf: dict) -> list[int]:
    """Skins whose inverse bind matrices sit in a buffer view with a byteStride (forbidden)."""
    return [s for s, skin in enumerate(gltf.get("skins", []))
            if _strided(gltf, skin.get("inverseBindMatrices"))]


def inputs_without_bounds(gltf: dict) -> list[tuple[int, int]]:
    """(animation, sampler) whose key times accessor lacks min or max (glTF requires both)."""
    accessors = gltf.get("accessors", [])
    out = []
    for a, anim in enumerate(gltf.get("animations", [])):
        for s, sampler in enumerate(anim.get("samplers", [])):
            i = sampler.get("input")
            if _index(i, len(accessors)) and ("min" not in accessors[i] or "max" not in accessors[i]):
                out.append((a, s))
    return out


def _strided(gltf: dict, accessor) -> bool:
    accessors, views = gltf.get("accessors", []), gltf.get("bufferViews", [])
    if not _index(accessor, len(accessors)):
        return False
    view = accessors[accessor].get("bufferView")
    return _index(view, len(views)) and views[view].get("byteStride") is not None


def _index(value, count: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value < count


def layout_problems(gltf: dict) -> list[Problem]:
    """Per animation: sampler data with a byteStride, and key times without min and max."""
    out = []
    strided: dict[int, list[tuple[int, str]]] = {}
    for a, s, key in strided_sampler_data(gltf):
        strided.setdefault(a, []).append((s, key))
    for a, items in strided.items():
        first = items[0]
        out.append(Problem("anim-data-strided", f"{anim_text(gltf, a)}: {len(items)} sampler "
                           "accessor(s) sit in buffer views with a byteStride, which glTF forbids "
                           f"for animation data (first: sampler {first[0]} {first[1]})",
                           pointer("animations", a, "samplers", first[0], first[1]),
                           count=len(items)))
    unbounded: dict[int, list[int]] = {}
    for a, s in inputs_without_bounds(gltf):
        unbounded.setdefault(a, []).append(s)
    for a, samplers in unbounded.items():
        out.append(Problem("anim-times-no-bounds", f"{anim_text(gltf, a)}: the key times of "
                           f"{len(samplers)} sampler(s) have no min and max (first: sampler "
                           f"{samplers[0]})", pointer("animations", a, "samplers", samplers[0],
                                                      "input"), count=len(samplers)))
    return out
