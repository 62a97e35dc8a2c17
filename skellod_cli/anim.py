"""Playing glTF 2.0 animations with numpy: sampling, node world matrices, morphing, skinning.

Everything is batched over a set of T times: a clip is sampled into per-node local matrices
(T, N, 4, 4), composed down the node hierarchy one depth level at a time, and vertices are
morphed and skinned as (T, V, 3) arrays. Python loops run over channels, hierarchy levels and
influence slots, never over vertices or frames. All arithmetic is float64; matrices are
row-major numpy arrays (`M @ p` with column vectors), converted from glTF's column-major storage.

Skinning follows the glTF spec: world(v) = sum_i w_i * jointWorld_i * inverseBind_i * v, with the
skinned node's own transform ignored. Weights are normalized (engines do; glTF requires a sum
of 1 but real exports miss it), negative or non-finite weights count as zero, and a vertex with
no weight at all follows joint 0 of its skin.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skellod_cli.errors import InputError, UsageError
from skellod_cli.gltf_io import Document
from skellod_cli.gltf_io.influences import (
    influence_sets,
    mesh_has_joints,
    read_joints,
    read_weights,
)
from skellod_cli.skeleton import Skeleton, node_parents
from skellod_cli.transform import (
    IDENTITY,
    affine,
    column_major,
    decompose,
    normalize,
    slerp,
    trs_matrices,
)

TRS = {"translation": 3, "rotation": 4, "scale": 3}
# Up to this many joints per skin the weight blend is a dense matrix product (BLAS); beyond,
# a gather per influence slot does less work.
DENSE_JOINTS = 96


@dataclass(frozen=True)
class Pose:
    """One clip sampled at T times.

    times    (T,) float64        sample times in seconds (0.0 for the rest pose)
    local    (T, N, 4, 4) float64 local matrix of every node (rest TRS where not animated)
    weights  node -> (T, M) float64 morph weights of nodes with an animated `weights` channel
    """

    times: np.ndarray
    local: np.ndarray
    weights: dict[int, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.times)


# --- clips and times ------------------------------------------------------------------------


def clip_index(doc: Document, clip: int | str) -> int:
    """Index of the animation named `clip`, or `clip` itself as an index ("2" works too).

    A name wins over an index when a clip is literally named "2". Raises UsageError otherwise.
    """
    anims = doc.json.get("animations", [])
    if isinstance(clip, str):
        named = [a for a, anim in enumerate(anims) if anim.get("name") == clip]
        if named:
            return named[0]
        if not clip.strip().lstrip("-").isdigit():
            names = ", ".join(repr(a.get("name") or f"#{i}") for i, a in enumerate(anims)) or "none"
            raise UsageError(f"no animation named '{clip}' in {doc.name} (clips: {names})")
        clip = int(clip)
    if not 0 <= clip < len(anims):
        raise UsageError(f"animation index {clip} is out of range; {doc.name} has {len(anims)}")
    return int(clip)


def clip_duration(doc: Document, clip: int) -> float:
    """Largest key time of any sampler that a channel of clip `clip` uses."""
    anim = doc.json["animations"][clip]
    used = {c["sampler"] for c in anim.get("channels", [])}
    ends = [float(doc.floats(anim["samplers"][s]["input"]).max()) for s in used]
    return max(ends, default=0.0)


MAX_FRAMES = 1_000_000  # a clip of hours at 30 fps; beyond it a key time is an exporter's bug


def clip_times(doc: Document, clip: int | str | None, fps: float = 30.0) -> np.ndarray:
    """(T,) float64 sorted unique times: every 1/fps over [0, duration], the end, and every key.

    `clip` None is the rest pose: one time, 0.0.
    """
    if clip is None:
        return np.zeros(1)
    if not fps > 0:
        raise UsageError(f"fps must be greater than 0, not {fps}")
    a = clip_index(doc, clip)
    anim = doc.json["animations"][a]
    duration = clip_duration(doc, a)
    if duration * fps > MAX_FRAMES:
        raise InputError(f"animation {a} lasts {duration:g} s: sampling it at {fps:g} fps would "
                         f"take more than {MAX_FRAMES} frames", doc.name,
                         hint="pass --times or a lower --fps")
    parts = [np.arange(int(np.floor(duration * fps + 1e-9)) + 1) / fps, [duration]]
    for c in anim.get("channels", []):
        parts.append(doc.floats(anim["samplers"][c["sampler"]]["input"])[:, 0])
    times = np.unique(np.concatenate([np.asarray(p, np.float64) for p in parts]))
    return times[np.isfinite(times)]


# --- sampling -------------------------------------------------------------------------------


def sample(keys: np.ndarray, values: np.ndarray, interpolation: str, times: np.ndarray,
           rotation: bool = False) -> np.ndarray:
    """Values of one glTF sampler at `times`, clamped to the first and last key.

    keys (K,) float64 non-decreasing; values (K, C) for STEP and LINEAR or (K, 3, C) for
    CUBICSPLINE (in-tangent, value, out-tangent per key); times (T,). Returns (T, C) float64.
    With `rotation` the values are xyzw quaternions: LINEAR is a shortest-path slerp and every
    result is normalized.
    """
    keys = np.asarray(keys, np.float64)
    values = np.asarray(values, np.float64)
    times = np.asarray(times, np.float64)
    cubic = interpolation == "CUBICSPLINE"
    points = values[:, 1] if cubic else values
    if rotation:
        points = normalize(points)
    if len(keys) == 1:
        return np.broadcast_to(points[0], (len(times), points.shape[1])).copy()
    # Last key at or before t; before the first key that is key 0 (clamped below).
    i = np.searchsorted(keys, times, side="right") - 1
    if interpolation == "STEP":
        return points[np.clip(i, 0, len(keys) - 1)].copy()
    i = np.clip(i, 0, len(keys) - 2)
    dt = keys[i + 1] - keys[i]
    # Duplicate key times give an empty interval: take its end, as a jump.
    u = np.where(dt > 0, (times - keys[i]) / np.where(dt > 0, dt, 1.0), 1.0)
    u = np.clip(u, 0.0, 1.0)[:, None]
    if cubic:
        u2, u3 = u * u, u * u * u
        d = dt[:, None]
        out = ((2 * u3 - 3 * u2 + 1) * values[i, 1] + (u3 - 2 * u2 + u) * d * values[i, 2]
               + (-2 * u3 + 3 * u2) * values[i + 1, 1] + (u3 - u2) * d * values[i + 1, 0])
        return normalize(out) if rotation else out
    a, b = points[i], points[i + 1]
    if not rotation:
        return a + u * (b - a)
    return slerp(a, b, u[:, 0])


def _sampler_values(doc: Document, anim: dict, a: int, c: int, channel: dict,
                    width: int | None) -> tuple[np.ndarray, np.ndarray, str]:
    """(keys (K,), values (K, C) or (K, 3, C), interpolation) of channel c, shapes checked.

    `width` is C for TRS paths; None for weights, where C follows from the counts.
    """
    sampler = anim["samplers"][channel["sampler"]]
    interpolation = sampler.get("interpolation", "LINEAR")
    keys = doc.floats(sampler["input"])[:, 0]
    out = doc.floats(sampler["output"]).reshape(-1)
    k = len(keys)
    per_key = 3 if interpolation == "CUBICSPLINE" else 1
    where = f"animation {a} channel {c} ({channel['target'].get('path')})"
    if width is None:
        if len(out) % (k * per_key):
            raise InputError(f"{where}: {len(out)} output values do not divide into {k} keys", doc.name)
        width = len(out) // (k * per_key)
    if len(out) < k * per_key * width:
        raise InputError(f"{where}: {len(out) // width} output values for {k} keys"
                         f"{' (times 3 for CUBICSPLINE)' if per_key == 3 else ''}", doc.name)
    values = out[:k * per_key * width].reshape((k, 3, width) if per_key == 3 else (k, width))
    if np.any(np.diff(keys) < 0):  # invalid but seen in the wild: play it as sorted
        by_time = np.argsort(keys, kind="stable")
        keys, values = keys[by_time], values[by_time]
    return keys, values, interpolation


def sample_locals(doc: Document, clip: int | str | None, times: np.ndarray | None = None,
                  fps: float = 30.0) -> Pose:
    """Every node's local matrix, and animated morph weights, at `times` of clip `clip`.

    `clip` is an index or a name; None is the rest pose (T = 1). `times` (T,) defaults to
    `clip_times(doc, clip, fps)`. Nodes a clip does not animate keep their rest TRS or matrix.
    """
    nodes = doc.json.get("nodes", [])
    if clip is None:
        times = np.zeros(1) if times is None else np.asarray(times, np.float64)
        rest = rest_matrices(doc)
        return Pose(times=times, local=np.broadcast_to(rest, (len(times),) + rest.shape).copy())
    a = clip_index(doc, clip)
    times = clip_times(doc, a, fps) if times is None else np.asarray(times, np.float64).reshape(-1)
    anim = doc.json["animations"][a]
    t_rest, r_rest, s_rest = rest_trs(doc)
    n_times = len(times)
    # (1) Sample each channel: TRS into per-node columns, weights per node.
    animated: dict[int, dict[str, np.ndarray]] = {}
    weights: dict[int, np.ndarray] = {}
    for c, channel in enumerate(anim.get("channels", [])):
        target = channel["target"]
        node, path = target.get("node"), target.get("path")
        if node is None:  # e.g. KHR_animation_pointer: nothing skellod plays
            continue
        if path in TRS:
            keys, values, interp = _sampler_values(doc, anim, a, c, channel, TRS[path])
            animated.setdefault(node, {})[path] = sample(keys, values, interp, times,
                                                         rotation=path == "rotation")
        elif path == "weights":
            keys, values, interp = _sampler_values(doc, anim, a, c, channel, None)
            weights[node] = sample(keys, values, interp, times)
    # (2) Rest matrices everywhere, TRS matrices for the animated nodes in one batch.
    rest = rest_matrices(doc)
    local = np.empty((n_times, len(nodes), 4, 4))
    ids = np.fromiter(animated, np.int64, len(animated))
    still = np.setdiff1d(np.arange(len(nodes)), ids)
    local[:, still] = rest[still]
    if animated:
        t = np.broadcast_to(t_rest[ids], (n_times, len(ids), 3)).copy()
        r = np.broadcast_to(r_rest[ids], (n_times, len(ids), 4)).copy()
        s = np.broadcast_to(s_rest[ids], (n_times, len(ids), 3)).copy()
        for col, node in enumerate(animated):
            paths = animated[node]
            if "translation" in paths:
                t[:, col] = paths["translation"]
            if "rotation" in paths:
                r[:, col] = paths["rotation"]
            if "scale" in paths:
                s[:, col] = paths["scale"]
        local[:, ids] = trs_matrices(t, r, s)
    return Pose(times=times, local=local, weights=weights)


# --- node transforms ------------------------------------------------------------------------


def rest_trs(doc: Document) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest translation (N, 3), rotation (N, 4) and scale (N, 3) of every node.

    Nodes given by `matrix` are decomposed; glTF forbids animating them, but a file that does
    so still plays its animated paths over the matrix's own TRS.
    """
    nodes = doc.json.get("nodes", [])
    t = np.array([n.get("translation", (0.0, 0.0, 0.0)) for n in nodes], np.float64).reshape(-1, 3)
    r = np.array([n.get("rotation", (0.0, 0.0, 0.0, 1.0)) for n in nodes], np.float64).reshape(-1, 4)
    s = np.array([n.get("scale", (1.0, 1.0, 1.0)) for n in nodes], np.float64).reshape(-1, 3)
    with_matrix = [i for i, n in enumerate(nodes) if "matrix" in n]
    if with_matrix:
        dt, dr, ds = decompose(column_major([nodes[i]["matrix"] for i in with_matrix]))
        t[with_matrix], r[with_matrix], s[with_matrix] = dt, dr, ds
    return t, r, s


def rest_matrices(doc: Document) -> np.ndarray:
    """(N, 4, 4) float64 rest local matrix of every node: its `matrix`, or T * R * S."""
    nodes = doc.json.get("nodes", [])
    t, r, s = rest_trs(doc)
    out = trs_matrices(t, r, s)
    with_matrix = [i for i, n in enumerate(nodes) if "matrix" in n]
    if with_matrix:
        out[with_matrix] = column_major([nodes[i]["matrix"] for i in with_matrix])
    return out


def hierarchy_levels(doc: Document) -> tuple[np.ndarray, list[np.ndarray]]:
    """(parent (N,) int64 with -1 for roots, nodes of each depth >= 1 as int64 arrays)."""
    nodes = doc.json.get("nodes", [])
    parent = node_parents(doc.json)
    depth = np.full(len(nodes), -1, np.int64)
    depth[parent < 0] = 0
    frontier = np.flatnonzero(parent < 0)
    levels = []
    # Breadth-first over the forest; the reader has ruled out cycles, a stray one simply stops here.
    while len(frontier):
        children = np.flatnonzero(np.isin(parent, frontier) & (depth < 0))
        if not len(children):
            break
        depth[children] = len(levels) + 1
        levels.append(children)
        frontier = children
    return parent, levels


def world_matrices(doc: Document, local: np.ndarray | Pose) -> np.ndarray:
    """(T, N, 4, 4) float64 world matrix of every node from local matrices (T, N, 4, 4).

    Composed one depth level at a time: world(n) = world(parent(n)) @ local(n).
    """
    if isinstance(local, Pose):
        local = local.local
    world = np.array(local, np.float64, copy=True)
    parent, levels = hierarchy_levels(doc)
    for level in levels:
        world[:, level] = world[:, parent[level]] @ local[:, level]
    return world


# --- vertices -------------------------------------------------------------------------------


def inverse_bind_matrices(doc: Document, skin: int) -> np.ndarray:
    """(J_s, 4, 4) float64 affine inverse bind matrices of skin `skin`; identity when absent."""
    entry = doc.json["skins"][skin]
    n = len(entry["joints"])
    if "inverseBindMatrices" not in entry:
        return np.broadcast_to(IDENTITY, (n, 4, 4)).copy()
    return affine(column_major(doc.floats(entry["inverseBindMatrices"])[:n]))


def first_skin_ibms(doc: Document, skeleton: Skeleton) -> np.ndarray:
    """(J, 4, 4) float64 affine inverse bind matrix of each skeleton joint, from the first skin
    that lists the joint (identity where that skin stores none)."""
    out = np.empty((len(skeleton), 4, 4))
    done = np.zeros(len(skeleton), bool)
    for s, joints in enumerate(skeleton.skins):
        fresh = ~done[joints]
        if fresh.any():
            out[joints[fresh]] = inverse_bind_matrices(doc, s)[fresh]
            done[joints[fresh]] = True
    return out


def skin_matrices(doc: Document, skin: int, world: np.ndarray) -> np.ndarray:
    """(T, J_s, 3, 4) float64 top rows of jointWorld @ inverseBind for each joint of skin `skin`.

    world (T, N, 4, 4) node world matrices.
    """
    joints = np.asarray(doc.json["skins"][skin]["joints"], np.int64)
    return world[:, joints, :3, :] @ inverse_bind_matrices(doc, skin)


def influences(doc: Document, prim: dict, skin_size: int, where: str = "primitive"
               ) -> tuple[np.ndarray, np.ndarray]:
    """joints (V, 4*sets) int64 and weights (V, 4*sets) float64 of a primitive, normalized.

    Negative and non-finite weights count as zero; rows are scaled to sum to 1; a row with no
    weight follows joint 0. Raises InputError for a weighted joint index past the skin.
    """
    attrs = prim["attributes"]
    sets = influence_sets(attrs)
    joints = read_joints(doc, attrs, sets)
    weights = read_weights(doc, attrs, sets)
    w = np.where(np.isfinite(weights) & (weights > 0), weights, 0.0)
    bad = (joints >= skin_size) & (w > 0)
    if bad.any():
        raise InputError(f"{where}: JOINTS index {int(joints[bad].max())} is past the "
                         f"{skin_size} joints of its skin", doc.name)
    joints = np.where(w > 0, joints, 0)
    total = w.sum(axis=1)
    empty = total <= 0
    w[empty, 0], total[empty] = 1.0, 1.0
    return joints, w / total[:, None]


def morph_weights(doc: Document, node: int, pose: Pose) -> np.ndarray | None:
    """(T, M) float64 morph weights of node `node`, or None when its mesh has no targets.

    Animated weights win; otherwise node.weights, then mesh.weights, then zeros.
    """
    entry = doc.json["nodes"][node]
    mesh = doc.json["meshes"][entry["mesh"]]
    m = max((len(p.get("targets", [])) for p in mesh["primitives"]), default=0)
    if not m:
        return None
    if node in pose.weights:
        w = pose.weights[node]
    else:
        w = np.asarray(entry.get("weights", mesh.get("weights", [0.0] * m)), np.float64)[None]
    out = np.zeros((len(pose) if node in pose.weights else 1, m))
    k = min(m, w.shape[1])
    out[:, :k] = w[:, :k]
    return out


def primitive_points(doc: Document, prim: dict, weights: np.ndarray | None) -> np.ndarray:
    """(T, V, 3) float64 morphed POSITION of a primitive; (1, V, 3) without active weights.

    weights (T, M) or None; targets without a POSITION delta contribute nothing.
    """
    base = doc.floats(prim["attributes"]["POSITION"])
    targets = prim.get("targets", [])
    if weights is None or not targets or not np.any(weights[:, :len(targets)]):
        return base[None]
    out = np.broadcast_to(base, (len(weights),) + base.shape).copy()
    for k, target in enumerate(targets):
        if "POSITION" in target and k < weights.shape[1] and np.any(weights[:, k]):
            out += weights[:, k, None, None] * doc.floats(target["POSITION"])[None]
    return out


def skin_points(points: np.ndarray, joints: np.ndarray, weights: np.ndarray,
                matrices: np.ndarray) -> np.ndarray:
    """(T, V, 3) float64 skinned points.

    points (T or 1, V, 3) float64; joints (V, I) int64 and weights (V, I) float64 per influence
    slot; matrices (T, J_s, 3, 4) skin matrices (jointWorld @ inverseBind, top rows).
    """
    n_times, n_joints = matrices.shape[:2]
    n_verts, slots = joints.shape
    # Blend matrices as (V, T * 12): one row per vertex, rows of joints contiguous.
    by_joint = np.ascontiguousarray(np.moveaxis(matrices, 1, 0).reshape(n_joints, -1))
    if n_joints <= DENSE_JOINTS:
        # A dense (V, J) weight matrix turns the blend into one BLAS product.
        cells = (np.arange(n_verts)[:, None] * n_joints + joints).ravel()
        dense = np.bincount(cells, weights.ravel(), minlength=n_verts * n_joints).reshape(
            n_verts, n_joints)
        blend = dense @ by_joint
    else:
        blend = np.zeros((n_verts, n_times * 12))
        for i in range(slots):
            w = weights[:, i]
            if w.any():
                blend += w[:, None] * by_joint[joints[:, i]]
    homogeneous = np.concatenate([np.moveaxis(points, 0, 1),
                                  np.ones((n_verts, points.shape[0], 1))], axis=2)  # (V, T|1, 4)
    if points.shape[0] == 1:
        # One point per vertex: a (T * 3, 4) @ (4,) product per vertex.
        out = np.matmul(blend.reshape(n_verts, n_times * 3, 4), homogeneous[:, 0, :, None])
    else:
        b = blend.reshape(n_verts, n_times, 3, 4)
        out = sum(b[..., c] * homogeneous[:, :, None, c] for c in range(4))
    return np.ascontiguousarray(np.moveaxis(out.reshape(n_verts, n_times, 3), 0, 1))


def skinned_positions(doc: Document, node: int, pose: Pose,
                      world: np.ndarray | None = None) -> list[np.ndarray]:
    """World positions (T, V, 3) float64 of each primitive of node `node`'s mesh (V = 0 without
    a POSITION attribute).

    A skinned node is skinned (its own transform ignored, as glTF says); an unskinned one is its
    world matrix times the morphed positions. `world` (T, N, 4, 4) defaults to
    `world_matrices(doc, pose)`; pass it to reuse it, or to skin with other joint matrices.
    """
    if world is None:
        world = world_matrices(doc, pose)
    entry = doc.json["nodes"][node]
    mesh_index = entry["mesh"]
    weights = morph_weights(doc, node, pose)
    skin = entry.get("skin")
    matrices = skin_matrices(doc, skin, world) if skin is not None else None
    out = []
    for p, prim in enumerate(doc.json["meshes"][mesh_index]["primitives"]):
        if "POSITION" not in prim["attributes"]:  # allowed by glTF; nothing to place
            out.append(np.zeros((len(world), 0, 3)))
            continue
        points = primitive_points(doc, prim, weights)
        if matrices is not None and influence_sets(prim["attributes"]):
            joints, w = influences(doc, prim, matrices.shape[1], f"mesh {mesh_index} primitive {p}")
            out.append(skin_points(points, joints, w, matrices))
        else:
            m = world[:, node]
            out.append(np.einsum("tij,tvj->tvi", m[:, :3, :3], np.broadcast_to(
                points, (len(world),) + points.shape[1:])) + m[:, None, :3, 3])
    return out


def spread_times(doc: Document, count: int, least: int = 1) -> list[tuple[int, np.ndarray]]:
    """About `count` times spread over the clips that last, as (clip, times (n,)): at most
    `count` clips, each with at least `least` times at odd multiples of duration / (2 n)."""
    clips = [c for c in range(len(doc.json.get("animations", [])))
             if clip_duration(doc, c) > 0][:count]
    per = max(least, count // len(clips)) if clips else 0
    return [(c, clip_duration(doc, c) * (np.arange(per) + 0.5) / per) for c in clips]


def skinned_nodes(doc: Document) -> list[int]:
    """Indices of the nodes that have both a skin and a mesh with JOINTS_n (a skin on a mesh
    without them moves nothing, and build leaves it out)."""
    meshes = doc.json.get("meshes", [])
    return [n for n, node in enumerate(doc.json.get("nodes", []))
            if "mesh" in node and "skin" in node and mesh_has_joints(meshes[node["mesh"]])]
