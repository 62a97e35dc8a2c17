"""The animation stage of `build`: each LOD file keeps only the channels its skins need.

A joint that no LOD skin holds, with no kept joint and no mesh, camera or light below it, moves
nothing the LOD draws (see `ops/prune.py`). Its channels are dropped (the writer then drops
their samplers' data), and its node is set to the rest transform the runtime loop gives it
(`rest_relative`), so the file plays exactly as the loop does. Node indices never change. Every animation keeps at least
one channel and its time span: where pruning would empty or shorten a clip, one constant
two-key channel on a dropped joint holds it. Channels glTF forbids that move nothing (morph
weights of a mesh without morph targets) are left out of every file, the clip's span held the
same way.
"""

from __future__ import annotations

import numpy as np

from skellod_cli import anim, transform
from skellod_cli.character import Character
from skellod_cli.components import FLOAT
from skellod_cli.gltf_io.writer import Output
from skellod_cli.ops import prune, runtime
from skellod_cli.rules import animation as animation_rules

LIGHTS = "KHR_lights_punctual"


def prune_animations(out: Output, ch: Character) -> None:
    """Drop the channels of `out` (a LOD whose skins are already rebound) that it does not need."""
    gltf = out.json
    nodes = gltf.get("nodes", [])
    animations = gltf.get("animations", [])
    if not animations:
        return
    # (1) Mark what the LOD draws with, close over ancestors.
    seeds = np.zeros(len(nodes), bool)
    for skin in gltf.get("skins", []):
        seeds[skin["joints"]] = True
    seeds[[i for i, n in enumerate(nodes) if _attached(n)]] = True
    needed = prune.needed_nodes(ch.skeleton.node_parents, seeds)
    is_joint = np.zeros(len(nodes), bool)
    is_joint[ch.skeleton.nodes] = True
    droppable = prune.droppable_nodes(ch.skeleton.node_parents, is_joint, needed)
    dropped = np.flatnonzero(is_joint & droppable)
    if not len(dropped):
        return
    # (2) Dropped joints rest where the runtime loop puts them.
    _rest_dropped(out, ch, dropped)
    keeper = next((int(n) for n in dropped if "matrix" not in nodes[n]), None)
    # (3) Keep the needed channels of each clip, and its time span.
    for animation in animations:
        channels = animation.get("channels", [])
        targets = np.array([c.get("target", {}).get("node", -1) for c in channels], np.int64)
        keep = prune.kept_channels(targets, droppable)
        kept = [c for c, k in zip(channels, keep) if k]
        span = _span(out, animation, channels)
        if len(kept) < len(channels) and (not kept or span != _span(out, animation, kept)):
            if keeper is None or span is None:  # nothing can hold the span: keep the clip whole
                continue
            kept.append(_constant_channel(out, animation, keeper, span))
        _keep_channels(animation, kept)


def fill_empty(out: Output, ch: Character) -> None:
    """Give each animation of `out` without channels one still channel: the first joint that
    has no matrix, held at its rotation at time 0. glTF requires channels and samplers, and the
    clip keeps its index and name and moves nothing (what REPAIRS says of such a clip)."""
    nodes = out.json.get("nodes", [])
    still = next((int(n) for n in ch.skeleton.nodes if "matrix" not in nodes[n]), None)
    for animation in out.json.get("animations", []):
        if animation.get("channels") or still is None:
            continue
        animation["samplers"] = []  # without channels, none is used
        animation["channels"] = [_constant_channel(out, animation, still, (0.0, 0.0))]


def drop_weights_without_morphs(out: Output) -> None:
    """Leave out of `out` the channels that animate morph weights of a node whose mesh has no
    morph targets (glTF forbids them, and they move nothing); each clip keeps its time span."""
    gltf = out.json
    nodes = gltf.get("nodes", [])
    for animation in gltf.get("animations", []):
        channels = animation.get("channels", [])
        kept = [c for c in channels if not animation_rules.weights_without_morphs(gltf, c)]
        if len(kept) == len(channels):
            continue
        span = _span(out, animation, channels)
        if span is not None and span != _span(out, animation, kept):
            turned = {c["target"].get("node") for c in kept if c["target"].get("path") == "rotation"}
            keeper = next((n for n, node in enumerate(nodes) if n not in turned
                           and "matrix" not in node and "skin" not in node), None)
            if keeper is not None:  # else the clip ends at its last kept key
                kept.append(_constant_channel(out, animation, keeper, span))
        _keep_channels(animation, kept)


def _attached(node: dict) -> bool:
    return "mesh" in node or "camera" in node or LIGHTS in node.get("extensions", {})


def _rest_dropped(out: Output, ch: Character, dropped: np.ndarray) -> None:
    """Give each dropped joint's node its runtime rest transform relative to its parent joint.

    Non-joint nodes between a joint and its parent joint keep their own rest transforms, which
    are divided out. Nodes already at that transform are left as they are.
    """
    doc, sk, order = ch.doc, ch.skeleton, ch.order
    rest = anim.rest_matrices(doc)
    relative = transform.column_major(runtime.rest_relative(anim.first_skin_ibms(doc, sk), order))
    joint_of = {int(n): j for j, n in enumerate(sk.nodes)}
    nodes = out.json["nodes"]
    for n in dropped:
        j = joint_of[int(n)]
        parent = sk.parents[j]
        if parent < 0:
            continue
        between = np.eye(4)
        up = sk.node_parents[n]
        while up != sk.nodes[parent]:
            between = rest[up] @ between
            up = sk.node_parents[up]
        local = transform.affine_inverse(between) @ relative[order.old_to_new[j]]
        if _same(local, rest[n]):
            continue
        node = nodes[n]
        t, r, s = transform.decompose(local[None])
        if "matrix" not in node and np.allclose(transform.trs_matrices(t, r, s)[0], local, atol=1e-6):
            node["translation"], node["rotation"], node["scale"] = _floats(t[0]), _floats(r[0]), \
                _floats(s[0])
        else:  # a shear only a matrix can hold; no channel targets this node any more
            for key in ("translation", "rotation", "scale"):
                node.pop(key, None)
            node["matrix"] = _floats(np.swapaxes(local, 0, 1).reshape(16))


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal up to the float32 noise of inverting bind matrices (translations relative to size)."""
    size = max(1.0, float(np.abs(b[:3, 3]).max()))
    return bool(np.allclose(a[:3, :3], b[:3, :3], rtol=0, atol=1e-5)
                and np.allclose(a[:3, 3], b[:3, 3], rtol=0, atol=1e-5 * size))


def _floats(values: np.ndarray) -> list[float]:
    return [float(x) for x in values]


def _span(out: Output, animation: dict, channels: list[dict]) -> tuple[float, float] | None:
    """(first, last) key time over the samplers `channels` use, None without channels (key
    times are float: their stored values are their times)."""
    samplers = animation.get("samplers", [])
    times = np.concatenate([out.values(samplers[s]["input"]).reshape(-1).astype(np.float64)
                            for s in {c["sampler"] for c in channels}] or [np.zeros(0)])
    times = times[np.isfinite(times)]
    return (float(times.min()), float(times.max())) if len(times) else None


def _constant_channel(out: Output, animation: dict, node: int, span: tuple[float, float]) -> dict:
    """A channel holding `node`'s rest rotation over `span`: the clip's length, nothing moving."""
    times = np.unique(np.asarray(span, np.float32))
    rotation = np.tile(np.asarray(out.json["nodes"][node].get("rotation", [0, 0, 0, 1]),
                                  np.float32), (len(times), 1))
    samplers = animation.setdefault("samplers", [])
    samplers.append({"input": out.add_accessor(times[:, None], FLOAT, "SCALAR"),
                     "output": out.add_accessor(rotation, FLOAT, "VEC4"),
                     "interpolation": "LINEAR"})
    return {"sampler": len(samplers) - 1, "target": {"node": node, "path": "rotation"}}


def _keep_channels(animation: dict, kept: list[dict]) -> None:
    """Leave only `kept` channels and the samplers they use, renumbered in their order."""
    samplers = animation.get("samplers", [])
    used = sorted({c["sampler"] for c in kept})
    new_index = {old: new for new, old in enumerate(used)}
    animation["samplers"] = [samplers[s] for s in used]
    animation["channels"] = [{**c, "sampler": new_index[c["sampler"]]} for c in kept]
