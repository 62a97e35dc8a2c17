"""The skin stage of `build`: each LOD's skins, and the JOINTS_n/WEIGHTS_n they deform."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from skellod_cli.character import Character, LodPlan
from skellod_cli.components import DTYPES, FLOAT, UNSIGNED_SHORT
from skellod_cli.errors import InputError
from skellod_cli.gltf_io.influences import influence_sets, read_joints, read_weights
from skellod_cli.gltf_io.writer import Output
from skellod_cli.manifest import MANIFEST_VERSION, number
from skellod_cli.ops import reduce as reduce_mod
from skellod_cli.ops.rebind import SkinLod, skin_lod
from skellod_cli.rules.matrices import made_affine


@dataclass
class SkinResult:
    """What the skin stage wrote into one LOD's output."""

    max_influences: int = 0          # the largest influence count of any rebound primitive
    # the input mesh of every output mesh that was rebound (a copy when skins needed two remaps)
    mesh_source: dict[int, int] = field(default_factory=dict)


def rebind_skins(out: Output, ch: Character, plan: LodPlan, warnings: list[str]) -> SkinResult:
    """Rewrite every skin and the JOINTS_n/WEIGHTS_n of every primitive it deforms."""
    gltf = out.json
    skins = [skin_lod(ch.skeleton, ch.order, s, plan.bones) for s in range(len(ch.skeleton.skins))]
    # (1) Skins: joints and inverse bind matrices in the output order.
    for s, (skin, lod) in enumerate(zip(gltf["skins"], skins)):
        in_joints = ch.skeleton.skins[s]
        skin["joints"] = [int(ch.skeleton.nodes[in_joints[e]]) for e in lod.entries]
        if "inverseBindMatrices" in ch.doc.json["skins"][s]:
            # the input's problems, this one too, are reported once by the build
            ibm, _ = made_affine(ch.doc.accessor(ch.doc.json["skins"][s]["inverseBindMatrices"]))
            skin["inverseBindMatrices"] = out.add_accessor(ibm[lod.entries], FLOAT, "MAT4")
        extras = skin.get("extras") if isinstance(skin.get("extras"), dict) else {}
        skin["extras"] = {**extras, "skellod": _skin_extras(ch, plan, lod)}
    # (2) Meshes: one copy per distinct remap, so a mesh shared by two skins is never corrupted.
    copies: dict[tuple[int, bytes], int] = {}
    used_meshes: set[int] = set()
    result = SkinResult()
    shared: dict[tuple, dict[str, int]] = {}
    for node in gltf.get("nodes", []):
        if "mesh" not in node or "skin" not in node:
            continue
        m, s = node["mesh"], node["skin"]
        key = (m, skins[s].remap.tobytes())
        if key not in copies:
            target = m if m not in used_meshes else _copy_mesh(gltf, ch.doc.json, m)
            used_meshes.add(m)
            copies[key] = target
            result.mesh_source[target] = m
            _rebind_mesh(out, ch, plan, target, s, skins[s], warnings, result, shared)
        node["mesh"] = copies[key]
    return result


def _copy_mesh(gltf: dict, source: dict, m: int) -> int:
    """Append a copy of the input's mesh m (before any rebinding) and return its index."""
    gltf["meshes"].append(copy.deepcopy(source["meshes"][m]))
    return len(gltf["meshes"]) - 1


def _rebind_mesh(out: Output, ch: Character, plan: LodPlan, m: int, s: int, lod: SkinLod,
                 warnings: list[str], result: SkinResult, shared: dict) -> None:
    """Rebind the primitives of output mesh m; `shared` maps (input accessors, remap) to the
    output accessors already written, so primitives that shared skin data still share it."""
    doc = ch.doc
    skin_size = len(ch.skeleton.skins[s])
    for p, prim in enumerate(out.json["meshes"][m]["primitives"]):
        attrs = prim["attributes"]
        sets = influence_sets(attrs)
        if not sets:
            continue
        names = [f"{kind}_{i}" for i in range(sets) for kind in ("JOINTS", "WEIGHTS")]
        key = (tuple(attrs[n] for n in names), lod.remap.tobytes(), len(lod.entries))
        if key in shared:
            for n in names:
                attrs.pop(n)
            attrs.update(shared[key])
            continue
        where = f"mesh {m} primitive {p}"
        joints = read_joints(doc, attrs, sets)
        weights = read_weights(doc, attrs, sets)
        w_acc = doc.json["accessors"][attrs["WEIGHTS_0"]]
        j_acc = doc.json["accessors"][attrs["JOINTS_0"]]
        bad = (joints >= skin_size) & (weights > 0)
        if bad.any():
            raise InputError(f"{where}: JOINTS index {int(joints[bad].max())} is past the "
                             f"{skin_size} joints of skin {s}", doc.name)
        capacity = joints.shape[1]
        limit = capacity if plan.spec is None else min(plan.spec.max_influences, capacity)
        # (1) A vertex with no weight follows the input skin's joint 0, as players do.
        empty = ~(np.where(np.isfinite(weights), weights, 0.0) > 0).any(axis=1)
        if empty.any():  # both arrays are fresh concatenations, safe to change
            joints[empty, 0], weights[empty, 0] = 0, 1.0
        # (2) One remap for every influence: input skin entry -> output skin entry.
        folded = lod.remap[np.minimum(joints, skin_size - 1)]
        if plan.level == 0:
            if empty.any():
                warnings.append(f"{where}: {int(empty.sum())} vertices have no weight; bound to "
                                "the skin's joint 0, as players do")
        # (3) Merge, keep the strongest, renormalize in the stored type.
        w_type = w_acc["componentType"] if w_acc["componentType"] in reduce_mod.UNITS else FLOAT
        result.max_influences = max(result.max_influences, limit)
        # 8-bit joint indices cannot address more than 256 joints
        j_type = UNSIGNED_SHORT if len(lod.entries) > 256 else j_acc["componentType"]
        stored_joints, stored = _cleaned(folded, weights, limit, w_type, DTYPES[j_type])
        for n in names:
            attrs.pop(n)
        written = {}
        for i in range(stored.shape[1] // 4):
            cols = slice(4 * i, 4 * i + 4)
            written[f"JOINTS_{i}"] = out.add_accessor(stored_joints[:, cols], j_type, "VEC4")
            written[f"WEIGHTS_{i}"] = out.add_accessor(stored[:, cols], w_type, "VEC4",
                                                       normalized=w_type != FLOAT)
        attrs.update(written)
        shared[key] = written


CLEAN_BLOCK = 65536  # vertices cleaned at once: reduce.clean's int64 temporaries stay a few MB


def _cleaned(joints: np.ndarray, weights: np.ndarray, limit: int, w_type: int,
             j_dtype: np.dtype) -> tuple[np.ndarray, np.ndarray]:
    """reduce.clean and stored_weights, a block of vertices at a time (each row is cleaned on
    its own), written straight into the stored types: joints (V, M) `j_dtype`, weights (V, M).

    joints (V, m) int64 already remapped, weights (V, m) float64.
    """
    slots = -(-limit // 4) * 4
    out_j = np.empty((len(joints), slots), j_dtype)
    out_w = np.empty((len(joints), slots), DTYPES[w_type])
    for start in range(0, len(joints), CLEAN_BLOCK):
        rows = slice(start, start + CLEAN_BLOCK)
        cleaned = reduce_mod.clean(joints[rows], weights[rows], limit, reduce_mod.UNITS[w_type])
        out_j[rows] = cleaned.joints
        out_w[rows] = reduce_mod.stored_weights(cleaned, w_type)
    return out_j, out_w


def _skin_extras(ch: Character, plan: LodPlan, lod: SkinLod) -> dict:
    old = ch.order.new_to_old[lod.positions]
    return {
        "version": MANIFEST_VERSION,
        "lod": plan.level,
        "bones": plan.bones,
        "order": [int(x) for x in lod.positions],
        "importance": [number(ch.importance[j]) for j in old],
        "effective_importance": [number(ch.effective[j]) for j in old],
    }
