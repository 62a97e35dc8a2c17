"""`inspect`: what a character holds, as a dict (for --json) and as text."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from skellod_cli import pipeline
from skellod_cli.ops import weights as weights_mod


def report(input_path: Path, importance: Path | None = None,
           resource_root: Path | None = None) -> dict:
    """Joints (tree order), skins, influence histogram and animations of `input_path`."""
    ch = pipeline.load_character(Path(input_path), importance, resource_root)
    doc, sk = ch.doc, ch.skeleton
    carried = weights_mod.joint_totals(doc, sk)
    total = carried.sum() or 1.0
    depth = sk.depth
    with_sidecar = ch.config.path is not None
    joints = []
    for j in _tree_order(sk.parents):
        entry = {"name": sk.names[j], "node": int(sk.nodes[j]), "parent": int(sk.parents[j]),
                 "depth": int(depth[j]), "weight_share": round(float(carried[j] / total), 6)}
        if with_sidecar:
            entry.update(importance=pipeline._num(ch.importance[j]),
                         effective_importance=pipeline._num(ch.effective[j]),
                         position=int(ch.order.old_to_new[j]))
        joints.append(entry)
    skins = []
    for s, skin in enumerate(doc.json["skins"]):
        users = [n for n, node in enumerate(doc.json.get("nodes", [])) if node.get("skin") == s]
        skins.append({"skin": s, "name": skin.get("name"), "joints": len(skin["joints"]),
                      "skeleton": skin.get("skeleton"), "nodes": users,
                      "inverse_bind_matrices": "inverseBindMatrices" in skin})
    animations = []
    for a, anim in enumerate(doc.json.get("animations", [])):
        ends = [float(doc.floats(s["input"]).max()) for s in anim.get("samplers", [])]
        targets = {c["target"].get("node") for c in anim.get("channels", [])}
        animations.append({"index": a, "name": anim.get("name"), "channels": len(anim.get("channels", [])),
                           "duration": round(max(ends, default=0.0), 6),
                           "joints_animated": int(np.isin(sk.nodes, list(t for t in targets if t is not None)).sum())})
    return {
        "file": doc.name,
        "sidecar": str(ch.config.path) if with_sidecar else None,
        "joints": joints,
        "roots": int(np.count_nonzero(sk.parents < 0)),
        "skins": skins,
        "influences": {str(k): v for k, v in weights_mod.influence_histogram(doc).items()},
        "animations": animations,
    }


def render(rep: dict) -> str:
    """The report as indented text."""
    lines = [f"{rep['file']}: {len(rep['joints'])} joints, {rep['roots']} root(s), "
             f"{len(rep['skins'])} skin(s), {len(rep['animations'])} animation(s)"]
    if rep["sidecar"]:
        lines.append(f"sidecar: {rep['sidecar']}")
    lines.append("")
    lines.append("joints" + ("  (importance / effective, new position)" if rep["sidecar"] else ""))
    for j in rep["joints"]:
        label = f"{'  ' * (j['depth'] + 1)}{j['name']}"
        extra = f"  node {j['node']}, weight {100 * j['weight_share']:.1f}%"
        if "importance" in j:
            extra += f", {j['importance']} / {j['effective_importance']}, #{j['position']}"
        lines.append(label + extra)
    lines.append("")
    lines.append("skins")
    for s in rep["skins"]:
        name = f" '{s['name']}'" if s["name"] else ""
        lines.append(f"  skin {s['skin']}{name}: {s['joints']} joints, used by node(s) "
                     f"{', '.join(map(str, s['nodes'])) or 'none'}")
    lines.append("")
    lines.append("influences per vertex")
    for k, v in rep["influences"].items():
        lines.append(f"  {k}: {v}")
    lines.append("")
    lines.append("animations")
    for a in rep["animations"]:
        lines.append(f"  {a['index']}: {a['name'] or '(unnamed)'}  {a['duration']:.3f} s, "
                     f"{a['channels']} channels, {a['joints_animated']} joints animated")
    if not rep["animations"]:
        lines.append("  none")
    return "\n".join(lines) + "\n"


def _tree_order(parents: np.ndarray) -> list[int]:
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
