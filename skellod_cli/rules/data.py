"""Data rules: mesh values `build` must decode and write, which must be finite and whose
indices must point at existing vertices; and every accessor's declared bounds."""

from __future__ import annotations

import numpy as np

from skellod_cli.components import FLOAT
from skellod_cli.errors import InputError, Unsupported
from skellod_cli.gltf_io import Document
from skellod_cli.gltf_io.accessors import decode_accessor
from skellod_cli.rules import Problem, pointer, stored


def mesh_accessors(gltf: dict) -> dict[int, str]:
    """Accessor -> JSON pointer of its first use by a mesh (attributes, indices, targets)."""
    out: dict[int, str] = {}
    for m, mesh in enumerate(gltf.get("meshes", [])):
        for p, prim in enumerate(mesh.get("primitives", [])):
            at = ("meshes", m, "primitives", p)
            for name, a in prim.get("attributes", {}).items():
                out.setdefault(a, pointer(*at, "attributes", name))
            if "indices" in prim:
                out.setdefault(prim["indices"], pointer(*at, "indices"))
            for t, target in enumerate(prim.get("targets", [])):
                for name, a in target.items():
                    out.setdefault(a, pointer(*at, "targets", t, name))
    return out


def mesh_problems(doc: Document) -> list[Problem]:
    """NaN or infinite mesh values, and indices past the vertices they index."""
    out = []
    for index, at in sorted(mesh_accessors(doc.json).items()):
        if not stored(doc.json, index) or not doc.has_data(index):
            continue
        try:
            values = doc.accessor(index)
        except InputError:  # the reader's own checks refused it: say how many values
            values = decode_accessor(doc.json, doc.buffers, index, doc.name)
        if values.dtype.kind == "f":
            bad = int((~np.isfinite(values)).sum())
            if bad:  # JSON cannot hold their bounds, and no loader can draw them
                out.append(Problem("data-not-finite", f"accessor {index} holds {bad} NaN or "
                                   "infinite values", at, count=bad))
            continue
        limit = doc.index_limit(index)
        if limit is not None and values.size and int(values.max()) >= limit:
            bad = int((values >= limit).sum())
            out.append(Problem("indices-out-of-range", f"accessor {index}: {bad} indices are past "
                               f"the {limit} vertices they index (up to {int(values.max())})", at,
                               count=bad))
    return out


# code -> (bound, whether it is the declared bound that is off, or values past it)
BOUNDS_CODES = {"bounds-min-mismatch": ("min", "differs"), "bounds-max-mismatch": ("max", "differs"),
                "bounds-below-min": ("min", "past"), "bounds-above-max": ("max", "past")}


def bounds_problems(doc: Document) -> list[Problem]:
    """Accessors whose declared `min`/`max` are not the bounds of their values, or that hold
    values past them, one issue per component as the glTF-Validator counts; float bounds are
    compared as float32, the stored values as they are stored (normalized integers too).
    Accessors without stored or decodable values are not checked."""
    out = []
    for index, acc in enumerate(doc.json.get("accessors", [])):
        declared = {k: acc.get(k) for k in ("min", "max")}
        if not any(isinstance(v, list) for v in declared.values()) or not stored(doc.json, index) \
                or not doc.has_data(index):
            continue
        try:
            values = doc.accessor(index)
        except Unsupported:
            continue
        except InputError:  # values the reader refuses for their use still have bounds
            values = decode_accessor(doc.json, doc.buffers, index, doc.name)
        if not len(values):
            continue
        as_float = values.astype(np.float64)
        # As the validator scans: from the first element, a NaN never replaces a bound (so a NaN
        # first element stays the bound) and is never past one; infinity is a value like others.
        nan = np.isnan(as_float)
        lead = nan[0]
        with np.errstate(invalid="ignore"):
            actual = {"min": np.where(lead, np.nan, np.where(nan, np.inf, as_float).min(axis=0)),
                      "max": np.where(lead, np.nan, np.where(nan, -np.inf, as_float).max(axis=0))}
        for code, (bound, kind) in BOUNDS_CODES.items():
            given = declared[bound]
            if not isinstance(given, list) or len(given) != values.shape[1] or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in given):
                continue
            given = np.array(given, np.float64)
            if acc.get("componentType") == FLOAT:
                given = given.astype(np.float32).astype(np.float64)
            elif not (given == np.round(given)).all():
                continue  # not integers: a schema error of the bound, whose values go unchecked
            if kind == "differs":
                off = given != actual[bound]
            elif bound == "min":
                off = (np.where(nan, np.inf, as_float) < given).any(axis=0)
            else:
                off = (np.where(nan, -np.inf, as_float) > given).any(axis=0)
            if off.any():
                c, n = int(np.flatnonzero(off)[0]), int(off.sum())
                if kind == "differs":
                    what = (f"the declared {bound} of {n} component(s) is not the {bound} of its "
                            f"values (component {c}: {given[c]:g} declared, {actual[bound][c]:g} "
                            "found)")
                else:
                    side = "below" if bound == "min" else "above"
                    what = (f"{n} component(s) hold values {side} their declared {bound} "
                            f"(component {c}: {bound} {given[c]:g}, values reach {actual[bound][c]:g})")
                out.append(Problem(code, f"accessor {index}: {what}",
                                   pointer("accessors", index, bound, c), count=n))
    return out
