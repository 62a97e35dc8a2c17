"""The manifest (`<stem>.skellod.json`): the order, the skins and one entry per LOD."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from skellod_cli import anim
from skellod_cli.gltf_io.writer import Output
from skellod_cli.ops import order as order_mod
from skellod_cli.ops import runtime

MANIFEST_VERSION = 1


def number(x: float) -> float | int:
    """JSON number: integers stay integers so manifests read as the sidecar was written."""
    x = float(x)
    return int(x) if x.is_integer() and abs(x) < 2**53 else x


def lod_entry(ch, plan, name: str, out: Output, skinned, meshed) -> dict:
    """One `lods` entry: bones, threshold, what is drawn, and what the skin stage (a
    `skins.SkinResult`) and the mesh stage (a `mesh_lods.MeshResult`) report."""
    triangles, vertices = drawn_counts(out)
    k = plan.bones
    entry = {
        "level": plan.level,
        "file": name,
        "bones": k,
        "importance_threshold": number(ch.order.effective[k - 1]),
        "threshold_exact": order_mod.threshold_exact(ch.order, k),
        "triangles": triangles,
        "vertices": vertices,
        "max_influences": skinned.max_influences,
    }
    if meshed.primitives:
        entry["simplifier_error"] = round(meshed.simplifier_error, 8)
        entry["primitives"] = meshed.primitives
    if plan.spec is not None:
        entry["triangle_fraction"] = plan.spec.triangles
        if plan.spec.max_error is not None:
            entry["max_error"] = plan.spec.max_error
        if plan.spec.screen_coverage is not None:
            entry["screen_coverage"] = plan.spec.screen_coverage
    return entry


def budget_entry(plan, choices) -> dict:
    """What an error budget chose for this LOD and the bound it met, or nothing."""
    choice = next((c for c in choices if c.level == plan.level), None)
    if choice is None:
        return {}
    spec = plan.spec
    entry = {"max_error": spec.max_error,
             "bones": "auto" if spec.bones_auto else "given",
             "triangles": "auto" if spec.triangles_auto else "given",
             # the combined error the choice measured, and its skin's alone
             "measured_rel": round(choice.error_rel, 8),
             "bones_rel": round(choice.error_bones_rel, 8)}
    # what one step fewer on each chosen axis measures: over the budget
    if choice.fewer_bones is not None:
        entry["fewer_bones"] = {"bones": choice.fewer_bones,
                                "error_rel": round(choice.fewer_bones_rel, 8)}
    if choice.fewer_triangles is not None:
        entry["fewer_triangles"] = {"triangle_fraction": choice.fewer_triangles,
                                    "error_rel": round(choice.fewer_triangles_rel, 8)}
    return {"budget": entry}


def drawn_counts(out: Output) -> tuple[int, int]:
    """Triangles and vertices drawn: every mesh counted once per node that draws it."""
    per_mesh = []
    for mesh in out.json.get("meshes", []):
        triangles = vertices = 0
        for prim in mesh["primitives"]:
            pos = prim["attributes"].get("POSITION")
            if pos is None:
                continue
            n = len(out.values(pos))
            vertices += n
            if prim.get("mode", 4) == 4:
                triangles += (len(out.values(prim["indices"])) if "indices" in prim else n) // 3
        per_mesh.append((triangles, vertices))
    drawn = [per_mesh[node["mesh"]] for node in out.json.get("nodes", []) if "mesh" in node]
    return sum(t for t, _ in drawn), sum(v for _, v in drawn)


def provenance(input_path: Path, ch, options: dict, files: list[tuple[Path, str]]) -> dict:
    """What a build was made from and what it wrote, so a rerun can tell it is up to date.

    `sources` are the files read beside the input (buffers, images, sidecar, folder profile),
    relative to the input's folder; `outputs` every file written except the manifest itself,
    from `files`: (path, SHA-256 in hex) of each.
    """
    from skellod_cli import __version__

    folder = Path(input_path).parent
    read = ch.doc.source_paths()[1:] + list(ch.config.sources)
    # a missing image is left out of the outputs, not an error: record it as missing
    sources = [{"file": relative(p, folder), "sha256": sha256_file(p) if p.is_file() else None}
               for p in dict.fromkeys(Path(p) for p in read)]
    outputs = [{"file": path.name, "sha256": digest} for path, digest in files]
    return {"tool": f"skellod {__version__}", "options": options, "sources": sources,
            "outputs": outputs}


def relative(path: Path, folder: Path) -> str:
    """`path` relative to `folder`, with forward slashes on every system."""
    return Path(os.path.relpath(os.path.abspath(path), os.path.abspath(folder))).as_posix()


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def manifest(ch, input_path: Path, lods: list[dict]) -> dict:
    """The whole manifest of a build; `ch` is the Character the LODs were made from."""
    order, sk = ch.order, ch.skeleton
    rest = runtime.rest_relative(anim.first_skin_ibms(ch.doc, sk), order)
    joints = []
    for pos, j in enumerate(order.new_to_old):
        joints.append({
            "name": sk.names[j],
            "node": int(sk.nodes[j]),
            "parent": int(order.parents[pos]),
            "importance": number(ch.importance[j]),
            "effective_importance": number(ch.effective[j]),
            # column-major, 9 digits: float32 precision, which is what runtimes hold
            "rest_relative": [number(float(f"{x:.9g}")) for x in rest[pos]],
        })
    skins = [{"skin": s, "joints": [int(x) for x in np.sort(order.old_to_new[sk.skins[s]])]}
             for s in range(len(sk.skins))]
    return {
        "skellod": MANIFEST_VERSION,
        "input": {"file": input_path.name,
                  "sha256": sha256_file(input_path)},
        "joints": joints,
        "skins": skins,
        "lods": lods,
    }
