"""`inspect`: what a glTF file holds, as a dict (for --json) and as text.

Any valid glTF can be inspected, not only characters: a file without skins shows its nodes,
meshes and animations and says "no skins"; a Draco or meshopt file is read without decoding
its compressed geometry (what cannot be decoded is counted as skipped, never guessed).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skellod_cli import skeleton as skeleton_mod
from skellod_cli.character import mirror_pairs
from skellod_cli.config import Config
from skellod_cli.errors import ConfigError, SkellodError
from skellod_cli.gltf_io import Document, read
from skellod_cli.gltf_io.influences import read_joints, read_weights, skinned_primitives
from skellod_cli.ops import importance as importance_mod
from skellod_cli.ops import order as order_mod
from skellod_cli.rules.sidecar import resolve_sidecar
from skellod_cli.sidecar import load_config
from skellod_cli.skeleton import Skeleton

MODES = {0: "points", 1: "lines", 2: "line loop", 3: "line strip", 4: "triangles",
         5: "triangle strip", 6: "triangle fan"}
COMPRESSION = ("KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_meshopt_compression")


@dataclass(frozen=True)
class InspectOptions:
    importance: Path | None = None     # sidecar YAML; default `<stem>.skellod.yaml` beside the input
    resource_root: Path | None = None  # folder URIs may resolve into; default the input's folder


INSPECT_DEFAULTS = InspectOptions()


@dataclass
class InspectResult:
    """What the file holds: `report` is the dict `skellod inspect --json` prints."""

    report: dict

    @property
    def joints(self) -> list[dict]:
        return self.report["joints"]

    @property
    def skins(self) -> list[dict]:
        return self.report["skins"]

    @property
    def meshes(self) -> list[dict]:
        return self.report["meshes"]

    @property
    def animations(self) -> list[dict]:
        return self.report["animations"]

    @property
    def warnings(self) -> list[str]:
        return self.report["warnings"]

    def to_json(self) -> dict:
        return self.report

    def text(self) -> str:
        """The report as the command line prints it."""
        return render(self.report)


def inspect(input_path: str | Path, options: InspectOptions = INSPECT_DEFAULTS) -> InspectResult:
    """Read any glTF 2.0 file and describe its joints, skins, meshes, influences and clips."""
    return InspectResult(report(Path(input_path), options.importance, options.resource_root))


def report(input_path: Path, importance: Path | None = None,
           resource_root: Path | None = None) -> dict:
    """Nodes, meshes, joints (tree order), skins, influence histogram and animations.

    With a sidecar (given, or `<stem>.skellod.yaml` beside the input, or a folder profile) each
    joint also gets its importance, effective importance and position in the new order; a
    sidecar problem raises ConfigError, as `build` would.
    """
    input_path = Path(input_path)
    doc = read(input_path, resource_root, allow_compressed=True)
    config = load_config(input_path, importance, strict=False)
    warnings = list(doc.warnings)
    skinned = bool(doc.json.get("skins"))
    sk = skeleton_mod.from_gltf(doc.json, doc.name) if skinned else None
    pairs = pairs_of(doc, sk)
    ranks = _sidecar_ranks(config, sk, pairs) if config.path is not None and sk is not None else None
    if config.path is not None and sk is None:
        if config.problems:
            raise ConfigError(list(config.problems), config.file)
        warnings.append(f"{config.file} is not used: the file has no skins")
    summary = influence_summary(doc, sk)
    if summary["skipped"]:
        warnings.append(f"{summary['skipped']} skinned primitive(s) hold compressed data or "
                        "data in a buffer without a uri; their influences are not counted")
    joints = _joints(sk, summary["totals"], ranks) if sk is not None else []
    used = gltf_extensions(doc.json)
    return {
        "file": doc.name,
        "sidecar": str(config.path) if config.path is not None else None,
        "profile": str(config.profile) if config.profile is not None else None,
        "joints": joints,
        "roots": int(np.count_nonzero(sk.parents < 0)) if sk is not None else 0,
        "mirror_pairs": [{"left": sk.names[a], "right": sk.names[b]} for a, b in pairs],
        "skins": _skins(doc),
        "influences": {str(k): v for k, v in summary["histogram"].items()},
        "animations": _animations(doc, sk),
        "nodes": len(doc.json.get("nodes", [])),
        "scenes": len(doc.json.get("scenes", [])),
        "meshes": _meshes(doc),
        "compression": [e for e in COMPRESSION if e in used],
        "warnings": warnings,
    }


def gltf_extensions(gltf: dict) -> set[str]:
    """Extension names the file declares as used or required."""
    return {e for key in ("extensionsUsed", "extensionsRequired") for e in gltf.get(key, [])}


def pairs_of(doc: Document, sk: Skeleton | None) -> np.ndarray:
    """(P, 2) mirror pairs; none when there is no skeleton or its inverse bind matrices are
    compressed or unreadable (their positions confirm the pairs)."""
    skins = doc.json.get("skins", [])
    none = np.zeros((0, 2), np.int64)
    if sk is None or not all(doc.has_data(s["inverseBindMatrices"]) for s in skins
                             if "inverseBindMatrices" in s):
        return none
    try:
        return mirror_pairs(doc, sk)
    except SkellodError:  # unreadable matrices (NaN): inspect still shows the rest
        return none


def _sidecar_ranks(config: Config, sk: Skeleton, pairs: np.ndarray) -> dict:
    """Importance, effective importance and new position of each joint."""
    values = resolve_sidecar(config, sk)
    effective = importance_mod.effective(values, sk.parents)
    order = order_mod.sort(effective, sk.parents, pairs)
    return {"importance": values, "effective": effective, "position": order.old_to_new}


def influence_summary(doc: Document, sk: Skeleton | None) -> dict:
    """Weight each joint carries and influence counts, over every skinned primitive with data.

    Returns {"totals": (J,) float64, "histogram": {influences: vertices}, "skipped": number of
    skinned primitives whose JOINTS/WEIGHTS are compressed and so not read}.
    """
    totals = np.zeros(len(sk) if sk is not None else 0)
    histogram: dict[int, int] = {}
    skipped = 0
    if sk is None:
        return {"totals": totals, "histogram": histogram, "skipped": 0}
    for mesh, prim, skin, sets in skinned_primitives(doc.json):
        attrs = doc.json["meshes"][mesh]["primitives"][prim]["attributes"]
        names = [f"{kind}_{i}" for i in range(sets) for kind in ("JOINTS", "WEIGHTS")]
        if not all(doc.has_data(attrs[n]) for n in names):
            skipped += 1
            continue
        joints, weights = read_joints(doc, attrs, sets), read_weights(doc, attrs, sets)
        live = np.isfinite(weights) & (weights > 0)
        skin_joints = sk.skins[skin]
        ok = live & (joints < len(skin_joints))
        totals += np.bincount(skin_joints[joints[ok]], weights[ok], minlength=len(sk))
        per_vertex = np.count_nonzero(live, axis=1)
        for n, c in zip(*np.unique(per_vertex, return_counts=True)):
            histogram[int(n)] = histogram.get(int(n), 0) + int(c)
    return {"totals": totals, "histogram": dict(sorted(histogram.items())), "skipped": skipped}


def _joints(sk: Skeleton, carried: np.ndarray, ranks: dict | None) -> list[dict]:
    total = carried.sum() or 1.0
    depth = sk.depth
    out = []
    for j in tree_order(sk.parents):
        entry = {"name": sk.names[j], "node": int(sk.nodes[j]), "parent": int(sk.parents[j]),
                 "depth": int(depth[j]), "weight_share": round(float(carried[j] / total), 6)}
        if ranks is not None:
            entry.update(importance=_num(ranks["importance"][j]),
                         effective_importance=_num(ranks["effective"][j]),
                         position=int(ranks["position"][j]))
        out.append(entry)
    return out


def _skins(doc: Document) -> list[dict]:
    users: dict[int, list[int]] = {}
    for n, node in enumerate(doc.json.get("nodes", [])):
        if "skin" in node:
            users.setdefault(node["skin"], []).append(n)
    return [{"skin": s, "name": skin.get("name"), "joints": len(skin["joints"]),
             "skeleton": skin.get("skeleton"), "nodes": users.get(s, []),
             "inverse_bind_matrices": "inverseBindMatrices" in skin}
            for s, skin in enumerate(doc.json.get("skins", []))]


def _meshes(doc: Document) -> list[dict]:
    """Per mesh: primitives with their mode and counts, read from the JSON (nothing decoded)."""
    accessors = doc.json.get("accessors", [])
    users: dict[int, list[int]] = {}
    for n, node in enumerate(doc.json.get("nodes", [])):
        if "mesh" in node:
            users.setdefault(node["mesh"], []).append(n)
    out = []
    for m, mesh in enumerate(doc.json.get("meshes", [])):
        prims = []
        for prim in mesh["primitives"]:
            pos = prim["attributes"].get("POSITION")
            vertices = accessors[pos]["count"] if pos is not None else 0
            mode = prim.get("mode", 4)
            count = accessors[prim["indices"]]["count"] if "indices" in prim else vertices
            triangles = count // 3 if mode == 4 else max(count - 2, 0) if mode in (5, 6) else 0
            ext = prim.get("extensions", {})
            prims.append({"mode": MODES.get(mode, str(mode)), "vertices": vertices,
                          "triangles": triangles, "targets": len(prim.get("targets", [])),
                          "skinned": "JOINTS_0" in prim["attributes"],
                          "compressed": any(e in ext for e in COMPRESSION)})
        out.append({"mesh": m, "name": mesh.get("name"), "nodes": users.get(m, []),
                    "primitives": prims})
    return out


def _animations(doc: Document, sk: Skeleton | None) -> list[dict]:
    joint_nodes = set(int(n) for n in sk.nodes) if sk is not None else set()
    out = []
    for a, anim in enumerate(doc.json.get("animations", [])):
        ends = []
        for s in anim.get("samplers", []):
            if doc.has_data(s["input"]):
                keys = doc.floats(s["input"])
                if keys.size:
                    ends.append(float(keys.max()))
        decoded = len(ends) == len(anim.get("samplers", []))
        targets = {c["target"]["node"] for c in anim.get("channels", []) if "node" in c["target"]}
        out.append({"index": a, "name": anim.get("name"), "channels": len(anim.get("channels", [])),
                    "duration": round(max(ends, default=0.0), 6) if decoded else None,
                    "nodes_animated": len(targets),
                    "joints_animated": len(targets & joint_nodes)})
    return out


def render(rep: dict) -> str:
    """The report as indented text."""
    n_anims = len(rep["animations"])
    if rep["skins"]:
        lines = [f"{rep['file']}: {len(rep['joints'])} joints, {rep['roots']} root(s), "
                 f"{len(rep['skins'])} skin(s), {n_anims} animation(s)"]
    else:
        lines = [f"{rep['file']}: no skins, {rep.get('nodes', 0)} node(s), "
                 f"{len(rep.get('meshes', []))} mesh(es), {n_anims} animation(s)"]
    if rep["sidecar"]:
        over = rep.get("profile") if rep.get("profile") not in (None, rep["sidecar"]) else None
        lines.append(f"sidecar: {rep['sidecar']}" + (f" over folder profile {over}" if over else ""))
    if rep.get("compression"):
        lines.append(f"compressed with {', '.join(rep['compression'])}: geometry not decoded")
    if rep["skins"]:
        lines.append("")
        lines.append("joints" + ("  (importance / effective, new position)" if rep["sidecar"] else ""))
        for j in rep["joints"]:
            label = f"{'  ' * (j['depth'] + 1)}{j['name']}"
            extra = f"  node {j['node']}, weight {100 * j['weight_share']:.1f}%"
            if "importance" in j:
                extra += f", {j['importance']} / {j['effective_importance']}, #{j['position']}"
            lines.append(label + extra)
    if rep.get("mirror_pairs"):
        lines.append("")
        lines.append(f"mirror pairs ({len(rep['mirror_pairs'])})")
        width = max(len(p["left"]) for p in rep["mirror_pairs"])
        for p in rep["mirror_pairs"]:
            lines.append(f"  {p['left']:<{width}}  <->  {p['right']}")
    lines.append("")
    lines.append("skins")
    for s in rep["skins"]:
        name = f" '{s['name']}'" if s["name"] else ""
        lines.append(f"  skin {s['skin']}{name}: {s['joints']} joints, used by node(s) "
                     f"{', '.join(map(str, s['nodes'])) or 'none'}")
    if not rep["skins"]:
        lines.append("  no skins")
    if rep.get("meshes"):
        lines.append("")
        lines.append("meshes")
        for m in rep["meshes"]:
            name = f" '{m['name']}'" if m["name"] else ""
            prims = ", ".join(_primitive_text(p) for p in m["primitives"])
            lines.append(f"  mesh {m['mesh']}{name}: {prims}")
    if rep["skins"]:
        lines.append("")
        lines.append("influences per vertex")
        for k, v in rep["influences"].items():
            lines.append(f"  {k}: {v}")
    lines.append("")
    lines.append("animations")
    for a in rep["animations"]:
        duration = "?" if a["duration"] is None else f"{a['duration']:.3f}"
        lines.append(f"  {a['index']}: {a['name'] or '(unnamed)'}  {duration} s, "
                     f"{a['channels']} channels, {a['joints_animated']} joints animated")
    if not rep["animations"]:
        lines.append("  none")
    for w in rep.get("warnings", []):
        lines.append(f"warning: {w}")
    return "\n".join(lines) + "\n"


def _primitive_text(prim: dict) -> str:
    """'5148 vertices, 1716 triangles'; a strip or fan says so, other modes name themselves."""
    text = f"{prim['vertices']} vertices, "
    triangles = f"{prim['triangles']} triangle{'' if prim['triangles'] == 1 else 's'}"
    if prim["mode"] == "triangles":
        text += triangles
    elif prim["mode"] in ("triangle strip", "triangle fan"):
        text += f"{triangles} ({prim['mode']})"
    else:
        text += prim["mode"]
    return text + (" (compressed)" if prim["compressed"] else "")


def tree_order(parents: np.ndarray) -> list[int]:
    """Depth-first order of a parents-first forest, children in index order (iterative)."""
    children: list[list[int]] = [[] for _ in parents]
    roots = []
    for i, p in enumerate(parents):
        (children[p] if p >= 0 else roots).append(i)
    out, stack = [], list(reversed(roots))
    while stack:
        i = stack.pop()
        out.append(i)
        stack.extend(reversed(children[i]))
    return out


_tree_order = tree_order  # the name other modules import


def _num(x: float) -> float | int:
    """JSON number: integers stay integers so reports read as the sidecar was written."""
    x = float(x)
    return int(x) if x.is_integer() and abs(x) < 2**53 else x
