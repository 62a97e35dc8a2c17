"""validate's influence checks: JOINTS_n/WEIGHTS_n (the shared rules), unweighted joints,
targets."""

from __future__ import annotations

import numpy as np

from skellod_cli.gltf_io.influences import (
    read_joints,
    read_weights,
    set_counts,
    skinned_primitives,
)
from skellod_cli.gltf_io.structure import set_gaps
from skellod_cli.ops.weights import subtree_totals
from skellod_cli.rules import influences as influence_rules
from skellod_cli.rules.names import is_index, list_nodes, node_text, prim_text, ptr, skin_text


def attributes(fc) -> set[tuple[int, int]]:
    """The JOINTS_n/WEIGHTS_n attributes of every mesh, skinned or not, as the validator checks
    them: formats, and sets without their pair; returns the (mesh, primitive) pairs reported
    unpaired."""
    reported: set[tuple[int, int]] = set()
    for m, mesh in enumerate(fc.gltf.get("meshes", [])):
        for p, prim in enumerate(mesh["primitives"]):
            attrs = prim.get("attributes", {})
            joints, weights = set_counts(attrs)
            if joints != weights:
                skin_attributes(fc, m, p, attrs, 0, False)  # reports the unpaired set
                reported.add((m, p))
    fc.report(influence_rules.set_gap_problems(fc.gltf))
    fc.report(influence_rules.attribute_formats(fc.gltf))
    fc.report(influence_rules.attribute_counts(fc.gltf))
    return reported


def vertices(fc, sk, reported: set[tuple[int, int]]) -> dict:
    """Influence checks per primitive (`reported`: those already said to be unpaired); returns
    per-joint weight totals (J,), influence counts per primitive, and whether every skinned
    primitive's weights were read."""
    gltf, doc = fc.gltf, fc.doc
    position = {int(n): i for i, n in enumerate(sk.nodes)}
    entry_joint = [np.array([position[j] for j in skin["joints"]], np.int64)
                   for skin in gltf["skins"]]
    totals = np.zeros(len(sk))
    influence: list[tuple[int, int, np.ndarray]] = []
    readable: set[tuple[int, int]] = set()
    complete = True  # every skinned primitive's weights were read
    for m, p, sets, s in influence_rules.skinned(gltf):
        attrs = gltf["meshes"][m]["primitives"][p]["attributes"]
        if not skin_attributes(fc, m, p, attrs, sets, (m, p) in reported):
            complete = False
            continue
        sets_data = [attrs[f"{kind}_{i}"] for i in range(sets) for kind in ("JOINTS", "WEIGHTS")]
        if not all(doc.has_data(a) for a in sets_data):
            complete = False  # compressed: reported once for the file
            continue
        readable.add((m, p))
        joints, w = read_joints(doc, attrs, sets), read_weights(doc, attrs, sets)
        found = influence_rules.check(joints, w, len(gltf["skins"][s]["joints"]))
        fc.report(influence_rules.problems(gltf, m, p, s, found))
        influence.append((m, p, found.influences))
    # each skin's joints carry the weights of the primitives it deforms
    for m, p, s, sets in skinned_primitives(gltf):
        if (m, p) in readable:
            attrs = gltf["meshes"][m]["primitives"][p]["attributes"]
            joints, w = read_joints(doc, attrs, sets), read_weights(doc, attrs, sets)
            ok = (joints < len(entry_joint[s])) & (w > 0)
            totals += np.bincount(entry_joint[s][joints[ok]], w[ok], minlength=len(sk))
    return {"totals": totals, "influence": influence, "complete": complete}


def skin_attributes(fc, m: int, p: int, attrs: dict, sets: int, reported: bool) -> bool:
    """Whether the influence accessors can be read as (v, 4*sets) arrays at all."""
    accessors = fc.gltf["accessors"]
    problems = []
    counts = {}
    readable = True
    for i in range(sets):
        for kind in influence_rules.INFLUENCE_FORMATS:
            a = attrs[f"{kind}_{i}"]
            if not is_index(a, len(accessors)):  # only a salvaged read lets this through
                problems.append(f"{kind}_{i} refers to accessor {a!r}, which does not exist")
                continue
            acc = accessors[a]
            counts[f"{kind}_{i}"] = acc["count"]
            # reported on its own, as skin-attributes-format; joint indices flagged normalized
            # are still read as the stored integers, as the validator reads them
            if not influence_rules.format_ok(acc, kind) and not (
                    kind == "JOINTS" and influence_rules.format_ok(dict(acc, normalized=False), kind)):
                readable = False
    # a JOINTS_n without its WEIGHTS_n (or the other way round) is a set glTF cannot pair
    joints, weights = set_counts(attrs)
    if joints != weights and not reported:
        gaps = " (sets numbered with a gap do not count)" if set_gaps(attrs) else ""
        fc.add("skin-attributes-unpaired", f"{prim_text(fc.gltf, m, p)} has {joints} JOINTS_n "
               f"and {weights} WEIGHTS_n attributes{gaps}; glTF pairs them set by set",
               ptr("meshes", m, "primitives", p, "attributes"))
        reported = True
    for name in attrs:
        kind, _, n = name.partition("_")
        if kind in ("JOINTS", "WEIGHTS") and n.isdigit() and int(n) >= sets:
            other = "WEIGHTS" if kind == "JOINTS" else "JOINTS"
            if f"{other}_{n}" not in attrs:
                problems.append(f"{name} has no {other}_{n}")
    if "POSITION" in attrs:
        counts["POSITION"] = accessors[attrs["POSITION"]]["count"]
    if len(set(counts.values())) > 1:
        readable = False
        if not influence_rules.unequal_counts(attrs, accessors)[1]:  # else skin-attributes-count
            problems.append("counts differ: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    if problems and not reported:
        fc.add("skin-attributes-invalid", f"{prim_text(fc.gltf, m, p)}: {'; '.join(problems)}; "
               "its weights were not checked", ptr("meshes", m, "primitives", p, "attributes"))
    return readable and not problems

def unweighted(fc, sk, totals: np.ndarray) -> None:
    gltf = fc.gltf
    # A rigid (unskinned) mesh below a joint is moved by it: not a stray joint.
    carries = np.zeros(len(gltf.get("nodes", [])), bool)
    for n, node in enumerate(gltf.get("nodes", [])):
        if "mesh" in node and "skin" not in node:
            x, steps = n, 0
            while x != -1 and not carries[x] and steps <= len(carries):
                carries[x] = True
                x, steps = int(sk.node_parents[x]), steps + 1
    dead = (subtree_totals(totals, sk.parents) <= 0) & ~carries[sk.nodes]
    top = np.full(len(sk), -1, np.int64)
    below: dict[int, list[int]] = {}
    for j in range(len(sk)):  # parents-first: a dead joint's top is known before it
        if not dead[j]:
            continue
        p = sk.parents[j]
        top[j] = top[p] if p >= 0 and dead[p] else j
        if top[j] != j:
            below.setdefault(int(top[j]), []).append(int(sk.nodes[j]))
    for j in np.flatnonzero(top == np.arange(len(sk))):
        node = int(sk.nodes[j])
        more = below.get(int(j), [])
        tail = f" (nor do its {len(more)} descendant joints: {list_nodes(gltf, more)})" \
            if more else ""
        fc.add("joint-unweighted", f"joint {node_text(gltf, node)} carries no skin weight, has no "
               f"weighted descendant and no mesh under it{tail}; remove it or --ignore "
               "joint-unweighted if it is an attachment socket", ptr("nodes", node))

def target_checks(fc, sk, stats: dict, targets: dict[str, tuple[int, str]]) -> None:
    gltf = fc.gltf
    if "max_bones" in targets:
        fc.mark("bones-over-target")
        limit, source = targets["max_bones"]
        for s, skin in enumerate(gltf["skins"]):
            if len(skin["joints"]) > limit:
                fc.add("bones-over-target", f"{skin_text(gltf, s)} has {len(skin['joints'])} "
                       f"joints, more than the target of {limit} ({source}); a LOD with "
                       f"`bones: {limit}` or splitting the skin fits it",
                       ptr("skins", s, "joints"))
    if "max_influences" in targets:
        fc.mark("influences-over-target")
        limit, source = targets["max_influences"]
        for m, p, counts in stats["influence"]:
            over = counts > limit
            if over.any():
                fc.add("influences-over-target", f"{prim_text(gltf, m, p)}: {int(over.sum())} of "
                       f"{len(counts)} vertices have more than {limit} influences (up to "
                       f"{int(counts.max())}; target from {source})",
                       ptr("meshes", m, "primitives", p))
    if "max_depth" in targets:
        fc.mark("depth-over-target")
        limit, source = targets["max_depth"]
        depth = sk.depth + 1
        over = depth > limit
        if over.any():
            deepest = int(np.argmax(depth))
            fc.add("depth-over-target", f"{int(over.sum())} joint(s) are deeper than the target "
                   f"of {limit} ({source}); the deepest, {node_text(gltf, int(sk.nodes[deepest]))}, "
                   f"is at depth {int(depth[deepest])}", ptr("nodes", int(sk.nodes[deepest])))
