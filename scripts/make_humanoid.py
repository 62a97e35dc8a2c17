#!/usr/bin/env python3
"""Build a procedural skinned humanoid and its skellod sidecar.

Writes DIR/humanoid.glb and DIR/humanoid.skellod.yaml (DIR defaults to sample_assets/humanoid):

* a 62-joint skeleton in T-pose (metres, Y up, facing +Z): Hips, a four-bone spine, neck, head,
  a three-joint ponytail, shoulders, arms, hands with five three-joint fingers, legs, feet, toes
  and a six-joint tail; every joint node has a translation and a rotation;
* one skinned primitive of capsules swept along the bone chains (about 5,000 triangles), with up
  to four influences per vertex blended smoothly across joints;
* two looping clips, "Walk" (1 s) and "Wave" (2 s), that together move every joint, so a LOD
  that drops joints deviates visibly.

Everything is computed from constants, so every run writes byte-identical files.
"""

import argparse
import fnmatch
import json
import struct
from pathlib import Path

import numpy as np
import yaml

X, Y, Z = np.eye(3)
MIN_WEIGHT = 0.01  # influences below this share of a vertex are dropped before renormalizing
WALK_SECONDS, WAVE_SECONDS, FPS = 1.0, 2.0, 30

# name, base offset from the hand (left side), phalanx lengths (joint 1->2, 2->3, 3->tip)
FINGERS = (
    ("Thumb", (0.025, -0.012, 0.035), (0.035, 0.030, 0.025)),
    ("Index", (0.085, 0.0, 0.028), (0.040, 0.028, 0.022)),
    ("Middle", (0.090, 0.0, 0.008), (0.045, 0.030, 0.024)),
    ("Ring", (0.085, 0.0, -0.012), (0.042, 0.028, 0.022)),
    ("Pinky", (0.075, 0.0, -0.030), (0.032, 0.022, 0.018)),
)


def quat(axis, deg):
    """Axis-angle to a unit quaternion (x, y, z, w). axis (3,), deg () or (N,) -> (4,) or (N, 4)."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    half = np.radians(np.asarray(deg, float)) / 2
    return np.concatenate([np.sin(half)[..., None] * axis, np.cos(half)[..., None]], axis=-1)


def qmul(a, b):
    """Hamilton product a*b (apply b, then a). a, b (..., 4) broadcasting -> (..., 4)."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, float), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, float), -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def quat_to_matrix(q):
    """Unit quaternions (..., 4) -> rotation matrices (..., 3, 3)."""
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def build_skeleton():
    """Joint table. Returns names (J,), parents (J,) with -1 for the root, translations (J, 3),
    rotations (J, 4) and tips {joint: local (3,)} giving where a bone ends when that is not its
    first child. Parents always precede their children."""
    names, parents, trans, rots, tips = [], [], [], [], {}

    def add(name, parent, t, axis=Z, deg=0.0, tip=None):
        names.append(name)
        parents.append(parent)
        trans.append(t)
        rots.append(quat(axis, deg))
        if tip is not None:
            tips[len(names) - 1] = tip
        return len(names) - 1

    hips = chest = add("Hips", -1, (0, 0.95, 0))
    for name in ("Spine", "Spine1", "Spine2", "Chest"):
        chest = add(name, chest, (0, 0.10, 0))
    neck = add("Neck", chest, (0, 0.15, 0))
    head = add("Head", neck, (0, 0.10, 0.01), tip=(0, 0.22, 0))
    j = add("Ponytail1", head, (0, 0.17, -0.09), X, 40)  # hangs down the back of the head
    for k in (2, 3):
        j = add(f"Ponytail{k}", j, (0, -0.07, 0), X, -12)
    tips[j] = (0, -0.07, 0)
    for side, s in (("Left", 1.0), ("Right", -1.0)):  # the character's left is +X
        j = add(side + "Shoulder", chest, (s * 0.03, 0.07, 0))
        j = add(side + "UpperArm", j, (s * 0.15, 0, -0.01))
        j = add(side + "LowerArm", j, (s * 0.28, 0, 0), Y, -s * 5)  # elbow slightly bent forward
        hand = add(side + "Hand", j, (s * 0.26, 0, 0), tip=(s * 0.09, 0, 0.008))  # to Middle1
        for finger, (bx, by, bz), lengths in FINGERS:
            # the thumb turns forward; the other fingers rest slightly curled towards the palm
            axis, deg = (Y, -s * 40) if finger == "Thumb" else (Z, -s * 6)
            j = add(f"{side}{finger}1", hand, (s * bx, by, bz), axis, deg)
            for k in (2, 3):
                j = add(f"{side}{finger}{k}", j, (s * lengths[k - 2], 0, 0), Z, -s * 6)
            tips[j] = (s * lengths[2], 0, 0)
    for side, s in (("Left", 1.0), ("Right", -1.0)):
        j = add(side + "UpperLeg", hips, (s * 0.10, -0.05, 0))
        j = add(side + "LowerLeg", j, (0, -0.42, 0))
        j = add(side + "Foot", j, (0, -0.41, 0))
        add(side + "Toe", j, (0, -0.04, 0.12), tip=(0, 0, 0.07))
    j = add("Tail1", hips, (0, -0.03, -0.10), X, -25)  # starts downwards, curls up (S shape)
    for k in range(2, 7):
        j = add(f"Tail{k}", j, (0, 0, -0.09), X, 12)
    tips[j] = (0, 0, -0.08)
    # round what goes into the JSON, and compute everything else from the rounded values
    trans = np.round(np.array(trans, float), 6) + 0.0
    rots = np.round(np.array(rots), 7) + 0.0  # + 0.0 turns -0.0 into 0.0
    return names, np.array(parents), trans, rots, tips


def bind_pose(parents, trans, rots, tips):
    """parents (J,), trans (J, 3), rots (J, 4), tips {joint: local (3,)} -> world matrices
    (J, 4, 4) and bone segments: starts (J, 3) at the joints, ends (J, 3) at the tip or else
    at the first child."""
    local = np.tile(np.eye(4), (len(parents), 1, 1))
    local[:, :3, :3] = quat_to_matrix(rots)
    local[:, :3, 3] = trans
    world, first_child = np.empty_like(local), {}
    for j, p in enumerate(parents):
        world[j] = local[j] if p < 0 else world[p] @ local[j]
        first_child.setdefault(p, j)
    start = world[:, :3, 3]
    end = np.array([(world[j] @ np.append(tips[j], 1.0))[:3] if j in tips
                    else start[first_child[j]] for j in range(len(parents))])
    return world, start, end


def sweep(points, radii, sides, rings, caps, flat=1.0, up=None):
    """Capsule swept along a polyline: points (K, 3), radii (K,) along it.

    `rings` body rings are spaced evenly along the line and `caps` rings plus a pole close each
    end as half ellipsoids; `flat` scales the cross-section along `up`. Returns positions (V, 3),
    normals (V, 3), uvs (V, 2), centres (V, 3) (the centre-line point of each vertex's ring, used
    for skinning) and triangles (T, 3), counter-clockwise seen from outside."""
    points, radii = np.asarray(points, float), np.asarray(radii, float)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    s = np.linspace(0.0, cum[-1], rings)
    centre = np.stack([np.interp(s, cum, points[:, d]) for d in range(3)], axis=1)
    radius = np.interp(s, cum, radii)
    tangent = np.gradient(centre, axis=0)  # central differences round off the polyline's corners
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    # parallel-transport the frame so the rings do not twist along bends
    v = np.asarray(up if up is not None else (Y if abs(tangent[0] @ Z) > 0.9 else Z), float)
    e2 = np.empty_like(centre)
    for i in range(rings):
        v = v - (v @ tangent[i]) * tangent[i]
        v = e2[i] = v / np.linalg.norm(v)
    e1 = np.cross(e2, tangent)  # (e1, e2, tangent) is right-handed
    # caps: from the pole (phi = 0) towards the first/last body ring (phi = pi/2, excluded)
    phi = np.pi / 2 * np.arange(caps + 1) / (caps + 1)
    c_all = np.concatenate([centre[0] - np.outer(radius[0] * np.cos(phi), tangent[0]), centre,
                            centre[-1] + np.outer(radius[-1] * np.cos(phi[::-1]), tangent[-1])])
    r_all = np.concatenate([radius[0] * np.sin(phi), radius, radius[-1] * np.sin(phi[::-1])])
    e1, e2 = (np.concatenate([np.repeat(e[:1], caps + 1, 0), e, np.repeat(e[-1:], caps + 1, 0)])
              for e in (e1, e2))  # cap rings keep the end frames
    theta = 2 * np.pi * np.arange(sides) / sides
    ring_dir = (np.cos(theta)[None, :, None] * e1[:, None]
                + flat * np.sin(theta)[None, :, None] * e2[:, None])  # (N, sides, 3)
    grid = c_all[:, None] + r_all[:, None, None] * ring_dir
    # surface normal = d/dtheta x d/dalong; periodic differences around, gradient along
    d_theta = np.roll(grid, -1, axis=1) - np.roll(grid, 1, axis=1)
    normal = np.cross(d_theta, np.gradient(grid, axis=0))
    normal[0], normal[-1] = -tangent[0], tangent[-1]  # the poles, where d/dtheta vanishes
    normal /= np.linalg.norm(normal, axis=2, keepdims=True)

    n_rings, seam = len(c_all) - 2, np.arange(sides + 1) % sides

    def vertices(a):  # (N, sides, 3) -> (V, 3): one pole vertex, rings repeating their seam, a pole
        return np.concatenate([a[0, :1], a[1:-1, seam].reshape(-1, 3), a[-1, :1]])

    positions, normals = vertices(grid), vertices(normal)
    centres = vertices(np.broadcast_to(c_all[:, None], grid.shape))
    u, v = np.meshgrid(np.arange(sides + 1) / sides, np.arange(1, n_rings + 1) / (n_rings + 1))
    uvs = np.concatenate([[[0.5, 0.0]], np.stack([u.ravel(), v.ravel()], 1), [[0.5, 1.0]]])

    def vid(i, j):
        return 1 + i * (sides + 1) + j

    i, j = np.meshgrid(np.arange(n_rings - 1), np.arange(sides), indexing="ij")
    a, b, c, d = vid(i, j), vid(i, j + 1), vid(i + 1, j), vid(i + 1, j + 1)
    quads = np.stack([np.stack([a, b, c], -1), np.stack([b, d, c], -1)], -2).reshape(-1, 3)
    j = np.arange(sides)
    start = np.stack([np.zeros_like(j), vid(0, j + 1), vid(0, j)], -1)
    end = np.stack([vid(n_rings - 1, j), vid(n_rings - 1, j + 1), np.full_like(j, vid(n_rings, 0))],
                   -1)
    return positions, normals, uvs, centres, np.concatenate([start, quads, end])


def skin_weights(centres, candidates, seg_a, seg_b, sigma):
    """Weights from the distance of each ring centre to the candidate bones' segments.

    centres (V, 3); candidates (C,) joint indices; seg_a, seg_b (J, 3) bone start/end points;
    sigma is the blend width in metres. A Gaussian falloff makes vertices near a joint share
    the parent and child bones. Returns joints (V, 4) int and weights (V, 4) float64, strongest
    first, rows summing to 1, unused slots joint 0 with weight 0."""
    cand = np.asarray(candidates)
    a, ab = seg_a[cand], seg_b[cand] - seg_a[cand]
    rel = centres[:, None, :] - a[None]
    t = np.clip((rel * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    dist = np.linalg.norm(rel - t[..., None] * ab, axis=-1)
    logit = -(dist / sigma) ** 2
    w = np.exp(logit - logit.max(axis=1, keepdims=True))  # the nearest bone gets 1: no underflow
    w /= w.sum(axis=1, keepdims=True)
    w[w < MIN_WEIGHT] = 0.0
    pad = max(0, 4 - len(cand))
    w, cand = np.pad(w, ((0, 0), (0, pad))), np.pad(cand, (0, pad))
    order = np.argsort(-w, axis=1, kind="stable")[:, :4]
    w4 = np.take_along_axis(w, order, axis=1)
    w4 /= w4.sum(axis=1, keepdims=True)
    j4 = np.where(w4 > 0, cand[order], 0)
    return j4, w4


def float32_weights(w):
    """Rows (V, 4) float64 summing to 1, strongest first -> float32 rows whose sum is 1 to float32
    precision: the rounding residual goes onto the strongest influence."""
    w32 = w.astype(np.float32)
    residual = 1.0 - w32.astype(np.float64).sum(axis=1)
    w32[:, 0] = (w32[:, 0].astype(np.float64) + residual).astype(np.float32)
    return w32


def build_mesh(names, world, seg_a, seg_b):
    """All body pieces as one primitive: a dict of vertex arrays (V, ...) and "idx" (T, 3)."""
    idx = {n: i for i, n in enumerate(names)}
    parts = {k: [] for k in ("POSITION", "NORMAL", "TEXCOORD_0", "JOINTS_0", "WEIGHTS_0", "idx")}

    def at(name, offset=(0, 0, 0)):  # world position of a point given in a joint's local frame
        return (world[idx[name]] @ np.append(offset, 1.0))[:3]

    def chain(joints):  # the joints' positions, then where the last bone ends
        return [at(n) for n in joints] + [seg_b[idx[joints[-1]]]]

    def piece(points, radii, cand, sigma, sides, rings, caps, flat=1.0, up=None):
        pos, nrm, uv, centres, tris = sweep(points, radii, sides, rings, caps, flat, up)
        joints, weights = skin_weights(centres, [idx[n] for n in cand], seg_a, seg_b, sigma)
        base = sum(len(p) for p in parts["POSITION"])
        for key, arr in zip(parts, (pos, nrm, uv, joints, weights, tris + base), strict=True):
            parts[key].append(arr)

    spine = ["Hips", "Spine", "Spine1", "Spine2", "Chest", "Neck"]
    piece([at("Hips", (0, -0.02, 0))] + [at(n) for n in spine[1:]],
          [0.12, 0.115, 0.11, 0.12, 0.14, 0.07], spine, 0.05, 16, 12, 3, 0.65, Z)
    piece([at("Hips", (-0.07, -0.03, 0)), at("Hips", (0.07, -0.03, 0))], [0.12, 0.12],
          ["Hips", "LeftUpperLeg", "RightUpperLeg", "Spine"], 0.06, 14, 3, 3, 0.8, Z)  # pelvis
    piece([at("Neck"), at("Head")], [0.05, 0.045], ["Chest", "Neck", "Head"], 0.035, 10, 4, 1)
    piece([at("Head", (0, 0.07, 0.015)), at("Head", (0, 0.13, 0.015))], [0.10, 0.095],
          ["Neck", "Head"], 0.03, 16, 3, 5)
    tail = [f"Tail{k}" for k in range(1, 7)]
    piece(chain(tail), np.linspace(0.045, 0.012, 7), ["Hips"] + tail, 0.04, 10, 14, 2)
    pony = ["Ponytail1", "Ponytail2", "Ponytail3"]
    piece(chain(pony), [0.03, 0.025, 0.018, 0.01], ["Head"] + pony, 0.035, 8, 8, 1)
    for side in ("Left", "Right"):
        arm = [side + n for n in ("Shoulder", "UpperArm", "LowerArm", "Hand")]
        piece([at(arm[0]), at(arm[1])], [0.045, 0.05], ["Chest"] + arm[:2], 0.04, 8, 3, 1)
        piece([at(n) for n in arm[1:]], [0.05, 0.04, 0.03], arm, 0.05, 10, 12, 2)
        bases = [f"{side}{f}1" for f, _, _ in FINGERS]
        piece(chain(arm[3:]), [0.035, 0.042], arm[2:] + bases, 0.02, 10, 3, 2, 0.45, Y)  # palm
        for finger, _, _ in FINGERS:
            joints = [f"{side}{finger}{k}" for k in (1, 2, 3)]
            radii = [0.013, 0.012, 0.011, 0.009] if finger == "Thumb" else [0.011, 0.01, 0.009, 0.008]
            piece(chain(joints), radii, arm[3:] + joints, 0.012, 6, 6, 1)
        leg = [side + n for n in ("UpperLeg", "LowerLeg", "Foot", "Toe")]
        piece([at(n) for n in leg[:3]], [0.08, 0.05, 0.04], ["Hips"] + leg[:3], 0.06, 12, 14, 2)
        piece([at(leg[2], (0, -0.03, -0.05))] + chain(leg[3:]), [0.04, 0.035, 0.03], leg[1:],
              0.035, 10, 5, 2, 0.6, Y)  # the foot, from the heel, flat in Y
    mesh = {k: np.concatenate(v) for k, v in parts.items()}
    mesh["WEIGHTS_0"] = float32_weights(mesh["WEIGHTS_0"])
    return mesh


def walk_clip(t):
    """t (N,) seconds -> ({joint name: local delta rotation (N, 4)}, Hips translation offset
    (N, 3)). Legs swing, arms counter-swing at the sides, spine, tail and ponytail sway."""
    ph = 2 * np.pi * t / WALK_SECONDS
    sin, cos = np.sin, np.cos
    rot = {"Hips": quat(Y, 6 * sin(ph)), "Neck": quat(X, 3 * sin(2 * ph)),
           "Head": quat(Y, -4 * sin(ph))}
    for k, name in enumerate(("Spine", "Spine1", "Spine2", "Chest")):
        rot[name] = qmul(quat(Y, -2.5 * sin(ph - 0.2 * k)), quat(Z, 1.5 * sin(ph)))
    for side, s in (("Left", 1.0), ("Right", -1.0)):
        leg = ph if s > 0 else ph + np.pi
        arm = leg + np.pi  # each arm swings with the opposite leg
        rot[side + "UpperLeg"] = quat(X, -25 * sin(leg))
        rot[side + "LowerLeg"] = quat(X, 5 + 35 * (0.5 + 0.5 * cos(leg)) ** 2)
        rot[side + "Foot"] = quat(X, -10 * sin(leg + 0.5))
        rot[side + "Toe"] = quat(X, -25 * (0.5 - 0.5 * cos(leg)) ** 2)
        rot[side + "Shoulder"] = quat(Z, s * 2 * sin(2 * ph))
        # lower the arm from the T-pose to the side, then swing it forward and back
        rot[side + "UpperArm"] = qmul(quat(X, -20 * sin(arm)), quat(Z, -s * 72))
        rot[side + "LowerArm"] = quat(Y, -s * (15 + 10 * sin(arm)))
        rot[side + "Hand"] = quat(Z, -s * 8 * sin(arm))
        for f, (finger, _, _) in enumerate(FINGERS):
            for k in (1, 2, 3):
                rot[f"{side}{finger}{k}"] = quat(Z, -s * (10 + 8 * sin(arm - 0.3 * f - 0.4 * k)))
    for k in range(1, 7):
        rot[f"Tail{k}"] = qmul(quat(Y, 10 * sin(ph - 0.7 * k)), quat(X, 3 * sin(2 * ph - 0.5 * k)))
    for k in (1, 2, 3):
        rot[f"Ponytail{k}"] = qmul(quat(X, 6 * sin(2 * ph - 0.8 * k)), quat(Z, 5 * sin(ph - 0.8 * k)))
    bob = np.stack([0.02 * sin(ph), 0.02 * cos(2 * ph), np.zeros_like(ph)], axis=1)
    return rot, bob


def wave_clip(t):
    """t (N,) seconds -> {joint name: local delta rotation (N, 4)}. The right arm rises, the hand
    waves and the fingers curl; the left arm drops to the side; spine, head, tail react."""
    ph = 2 * np.pi * t / WAVE_SECONDS
    sin, cos = np.sin, np.cos
    ramp = np.clip(np.minimum(t, WAVE_SECONDS - t) / 0.4, 0, 1)
    e = ramp * ramp * (3 - 2 * ramp)  # smooth in and out, so the clip loops from the rest pose
    rot = {"Hips": quat(Y, 3 * e * sin(ph)), "Spine2": quat(Z, 4 * e),
           "Chest": quat(Y, 5 * e * sin(ph)), "Neck": quat(Z, -3 * e),
           "Head": qmul(quat(Z, -6 * e), quat(Y, 8 * e * sin(2 * ph))),
           "RightShoulder": quat(Z, -10 * e), "RightUpperArm": quat(Z, -60 * e),
           # bend the elbow up and turn the palm forward (twist about the forearm)
           "RightLowerArm": qmul(quat(Z, -40 * e), quat(X, -90 * e)),
           "RightHand": quat(Y, 25 * e * sin(6 * ph)),
           "LeftUpperArm": quat(Z, -72 * e), "LeftLowerArm": quat(Y, -10 * e)}
    for f, (finger, _, _) in enumerate(FINGERS):
        for k in (1, 2, 3):
            rot[f"Right{finger}{k}"] = quat(Z, 45 * e * (0.5 - 0.5 * cos(2 * ph - 0.5 * f)))
    for k in range(1, 7):
        rot[f"Tail{k}"] = quat(Y, 20 * sin(4 * ph - 0.6 * k))
    for k in (1, 2, 3):
        rot[f"Ponytail{k}"] = quat(Z, 6 * sin(2 * ph - 0.8 * k))
    return rot, None


class Glb:
    """Collects accessors into one tightly packed, 4-byte aligned binary buffer."""

    TYPES = {np.dtype("<f4"): 5126, np.dtype("<u2"): 5123, np.dtype("<u4"): 5125}

    def __init__(self):
        self.blob, self.views, self.accessors = bytearray(), [], []

    def add(self, data, kind, dtype="<f4", target=None, bounds=False):
        """data (N, ...) -> index of a new accessor of glTF type `kind` over its own view."""
        data = np.ascontiguousarray(data, dtype=dtype)
        self.blob += bytes(-len(self.blob) % 4)
        view = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": data.nbytes}
        self.views.append(view if target is None else {**view, "target": target})
        self.blob += data.tobytes()
        acc = {"bufferView": len(self.views) - 1, "componentType": self.TYPES[data.dtype],
               "count": len(data), "type": kind}
        if bounds:
            flat = data.reshape(len(data), -1)
            acc["min"] = [float(x) for x in flat.min(axis=0)]
            acc["max"] = [float(x) for x in flat.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1


def animation(glb, name, seconds, clip, names, trans, rots):
    """Sample a clip at FPS over one loop; rotation channels for the joints it moves (node of
    joint j is j + 2), a translation channel for Hips when it has one."""
    t = np.arange(round(seconds * FPS) + 1) / FPS
    rot, bob = clip(t)
    time = glb.add(t, "SCALAR", bounds=True)
    samplers, channels = [], []

    def channel(node, path, values, kind):
        channels.append({"sampler": len(samplers), "target": {"node": node, "path": path}})
        samplers.append({"input": time, "interpolation": "LINEAR",
                         "output": glb.add(values, kind)})

    for j, joint in enumerate(names):
        if joint in rot:
            q = qmul(rots[j], rot[joint])  # the delta is applied in the joint's rest frame
            q /= np.linalg.norm(q, axis=1, keepdims=True)
            # flip keys into the hemisphere of their predecessor so LINEAR takes the short way
            q[1:] *= np.cumprod(np.where((q[1:] * q[:-1]).sum(axis=1) < 0, -1.0, 1.0))[:, None]
            channel(j + 2, "rotation", q, "VEC4")
        if joint == "Hips" and bob is not None:
            channel(j + 2, "translation", trans[j] + bob, "VEC3")
    return {"name": name, "channels": channels, "samplers": samplers}, set(rot)


SIDECAR = """\
# Bone importances for humanoid.glb (written by scripts/make_humanoid.py).
# Higher means kept longer; a parent is always kept while any of its children is.
skellod: 1
default_importance: 1        # fallback for joints added later; every joint is matched below
importance:
  # trunk: dropping these moves the whole body
  Hips: 100
  Spine: 95
  Spine1: 92
  Spine2: 90
  Chest: 88
  Neck: 77
  Head: 76
  # limbs (patterns cover both sides; exact names above win over patterns)
  "*UpperLeg": 85
  "*LowerLeg": 80
  "*Shoulder": 79
  "*UpperArm": 78
  "*LowerArm": 74
  "*Foot": 60
  "*Hand": 45
  "*Toe": 25
  # the tail and the ponytail fade out towards their tips
  Tail1: 40
  Tail2: 34
  Tail3: 28
  Tail4: 22
  Tail5: 16
  Tail6: 10
  Ponytail1: 14
  Ponytail2: 9
  Ponytail3: 5
  # fingers go first
  "*Thumb*": 8
  "*Index*": 7
  "*Middle*": 6
  "*Ring*": 4
  "*Pinky*": 3
lods:
  # mid distance: trunk, limbs, hands, toes and tail; fingers and ponytail tip fold away
  - bones: 30
    triangles: 0.5
    max_influences: 4
  # far: trunk, head, thighs, shins, shoulders and upper arms only
  - bones: 15
    triangles: 0.25
    max_influences: 2
validate:
  max_bones: 75
  max_influences: 4
"""


def check_sidecar(names):
    """Every exact name in SIDECAR is a joint and every pattern matches one."""
    for key in yaml.safe_load(SIDECAR)["importance"]:
        ok = key in names if not any(ch in key for ch in "*?[") else fnmatch.filter(names, key)
        assert ok, f"sidecar key {key!r} matches no joint"


def main():
    root = Path(__file__).resolve().parent.parent
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=root / "sample_assets" / "humanoid",
                        help="output folder (default: sample_assets/humanoid)")
    out = parser.parse_args().out

    names, parents, trans, rots, tips = build_skeleton()
    world, seg_a, seg_b = bind_pose(parents, trans, rots, tips)
    mesh = build_mesh(names, world, seg_a, seg_b)
    check_sidecar(names)

    glb = Glb()
    n_vert = len(mesh["POSITION"])
    attributes = {
        "POSITION": glb.add(mesh["POSITION"], "VEC3", target=34962, bounds=True),
        "NORMAL": glb.add(mesh["NORMAL"], "VEC3", target=34962),
        "TEXCOORD_0": glb.add(mesh["TEXCOORD_0"], "VEC2", target=34962),
        "JOINTS_0": glb.add(mesh["JOINTS_0"], "VEC4", "<u2", target=34962),
        "WEIGHTS_0": glb.add(mesh["WEIGHTS_0"], "VEC4", target=34962),
    }
    index_type = "<u2" if n_vert < 65535 else "<u4"
    indices = glb.add(mesh["idx"].ravel(), "SCALAR", index_type, target=34963)
    ibm = np.linalg.inv(world)
    ibm[:, 3] = (0, 0, 0, 1)  # exactly affine
    ibm_acc = glb.add(ibm.transpose(0, 2, 1).reshape(-1, 16), "MAT4")  # column-major
    walk, moved_walk = animation(glb, "Walk", WALK_SECONDS, walk_clip, names, trans, rots)
    wave, moved_wave = animation(glb, "Wave", WAVE_SECONDS, wave_clip, names, trans, rots)
    assert moved_walk | moved_wave == set(names), "every joint must move in some clip"

    # node 0: the skinned mesh (a root, untransformed); node 1: armature root; joint j is node j+2
    nodes = [{"name": "Body", "mesh": 0, "skin": 0}, {"name": "Armature", "children": [2]}]
    for j, name in enumerate(names):
        children = [int(c) + 2 for c in np.flatnonzero(parents == j)]
        nodes.append({"name": name, "translation": trans[j].tolist(), "rotation": rots[j].tolist(),
                      **({"children": children} if children else {})})
    gltf = {
        "asset": {"version": "2.0", "generator": "skellod make_humanoid"},
        "scene": 0,
        "scenes": [{"name": "Scene", "nodes": [0, 1]}],
        "nodes": nodes,
        "meshes": [{"name": "Body", "primitives": [
            {"attributes": attributes, "indices": indices, "material": 0}]}],
        "materials": [{"name": "Skin", "pbrMetallicRoughness": {
            "baseColorFactor": [0.8, 0.62, 0.5, 1.0], "metallicFactor": 0.0,
            "roughnessFactor": 0.8}}],
        "skins": [{"name": "Armature", "inverseBindMatrices": ibm_acc, "skeleton": 2,
                   "joints": list(range(2, len(names) + 2))}],
        "animations": [walk, wave],
        "accessors": glb.accessors,
        "bufferViews": glb.views,
        "buffers": [{"byteLength": len(glb.blob)}],
    }
    text = json.dumps(gltf, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    blob = bytes(glb.blob) + bytes(-len(glb.blob) % 4)
    data = (struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(text) + 8 + len(blob))
            + struct.pack("<II", len(text), 0x4E4F534A) + text
            + struct.pack("<II", len(blob), 0x004E4942) + blob)

    out.mkdir(parents=True, exist_ok=True)
    (out / "humanoid.glb").write_bytes(data)
    (out / "humanoid.skellod.yaml").write_bytes(SIDECAR.encode())  # "\n" on every platform
    influences = np.bincount((mesh["WEIGHTS_0"] > 0).sum(axis=1), minlength=5)[1:]
    print(f"{out / 'humanoid.glb'}: {len(names)} joints, {n_vert} vertices, "
          f"{len(mesh['idx'])} triangles, influences 1..4: {influences.tolist()}")


if __name__ == "__main__":
    main()
