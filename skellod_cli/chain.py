"""The `--chain` file: every LOD in one document, all reading prefixes of one vertex buffer."""

from __future__ import annotations

import copy

from skellod_cli import mesh_lods
from skellod_cli.character import Character, LodPlan
from skellod_cli.components import FLOAT
from skellod_cli.gltf_io.writer import Output
from skellod_cli.outputs import repaired_output
from skellod_cli.skins import SkinResult, rebind_skins


def chain_output(ch: Character, plans: list[LodPlan], mesh_plan: mesh_lods.MeshPlan,
                 outputs: list[tuple[Output, SkinResult]],
                 mesh_options: mesh_lods.MeshOptions) -> Output:
    """One document holding every LOD: LOD0's nodes as in the input, and for each mesh node one
    node per coarser LOD (linked with MSFT_lod), whose primitives read prefixes of LOD0's
    vertex buffers and use that LOD's reduced skin."""
    chain = repaired_output(ch)  # as every LOD file
    skinned = rebind_skins(chain, ch, plans[0], [])
    mesh_lods.apply(chain, mesh_plan, 0, skinned.mesh_source, mesh_options)
    gltf = chain.json
    skin_copies: dict[tuple[int, int], int] = {}
    for n in range(len(gltf.get("nodes", []))):
        node = gltf["nodes"][n]
        if "mesh" not in node:
            continue
        ids = []
        for plan, (out_k, skinned_k) in zip(plans[1:], outputs[1:]):
            k = plan.level
            node_k = out_k.json["nodes"][n]
            mesh_k = out_k.json["meshes"][node_k["mesh"]]
            m_in = skinned_k.mesh_source.get(node_k["mesh"], node_k["mesh"])
            base = gltf["meshes"][node["mesh"]]
            new_mesh = {key: copy.deepcopy(v) for key, v in mesh_k.items() if key != "primitives"}
            new_mesh["primitives"] = [
                _chain_primitive(chain, out_k, prim_k, base["primitives"][p],
                                 mesh_plan.primitives.get((m_in, p)), k)
                for p, prim_k in enumerate(mesh_k["primitives"])]
            gltf["meshes"].append(new_mesh)
            lod_node = {"name": f"{node.get('name', f'node{n}')}_LOD{k}",
                        "mesh": len(gltf["meshes"]) - 1}
            if "skin" in node_k:
                key = (k, node_k["skin"])
                if key not in skin_copies:
                    skin = copy.deepcopy(out_k.json["skins"][node_k["skin"]])
                    if "inverseBindMatrices" in skin:
                        skin["inverseBindMatrices"] = chain.add_accessor(
                            out_k.values(skin["inverseBindMatrices"]), FLOAT, "MAT4")
                    gltf["skins"].append(skin)
                    skin_copies[key] = len(gltf["skins"]) - 1
                lod_node["skin"] = skin_copies[key]
            gltf["nodes"].append(lod_node)
            ids.append(len(gltf["nodes"]) - 1)
        if ids:
            node.setdefault("extensions", {})["MSFT_lod"] = {"ids": ids}
            extras = node.get("extras") if isinstance(node.get("extras"), dict) else {}
            node["extras"] = {**extras, "MSFT_screencoverage": _coverage(plans)}
    if any("MSFT_lod" in nd.get("extensions", {}) for nd in gltf.get("nodes", [])):
        used = gltf.setdefault("extensionsUsed", [])
        if "MSFT_lod" not in used:
            used.append("MSFT_lod")
    return chain


def _chain_primitive(chain: Output, out_k: Output, prim_k: dict, base: dict,
                     entry: mesh_lods.PrimitiveLayout | None, level: int) -> dict:
    """LOD `level`'s primitive in the chain: skin data of its own, the rest prefixes of LOD0's."""
    prim = {key: copy.deepcopy(v) for key, v in prim_k.items()
            if key not in ("attributes", "indices", "targets")}
    lay = entry.layout if entry else None
    n_k = lay.prefix[level] if lay else None
    attrs = {}
    for name, index in prim_k["attributes"].items():
        if name.startswith(("JOINTS_", "WEIGHTS_")):
            # the LOD file's own skin data, already in the coarsest-first order and cut to n_k
            attrs[name] = chain.like_from(out_k, index, out_k.values(index))
        elif name in base["attributes"]:
            attrs[name] = (chain.add_prefix(base["attributes"][name], n_k) if lay
                           else base["attributes"][name])
    prim["attributes"] = attrs
    if "targets" in base:
        prim["targets"] = [{name: chain.add_prefix(a, n_k) if lay else a for name, a in t.items()}
                           for t in base["targets"]]
    if lay:
        prim["indices"] = mesh_lods._indices(chain, lay.indices[level], n_k)
    elif "indices" in base:
        prim["indices"] = base["indices"]
    return prim


def _coverage(plans: list[LodPlan]) -> list[float]:
    """Screen coverage below which each LOD gives way: the sidecar's, else halving per level."""
    out = [0.5]
    for plan in plans[1:]:
        given = plan.spec.screen_coverage if plan.spec else None
        out.append(given if given is not None else round(out[-1] / 2, 6))
    return out


