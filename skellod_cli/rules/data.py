"""Mesh data rules: the values `build` must decode and write, which must be finite and whose
indices must point at existing vertices."""

from __future__ import annotations

import numpy as np

from skellod_cli.errors import InputError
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
