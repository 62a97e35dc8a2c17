"""A deliberately plain glTF reader and skinning evaluator, independent of skellod's code.

It exists so tests can check skellod's outputs against a second implementation: it decodes
accessors with struct-free numpy views, composes world matrices per node with a Python loop,
and skins each vertex as glTF defines it (sum of w * jointWorld * inverseBind * v).
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np

_DT = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_N = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_NORM = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}


class Gltf:
    def __init__(self, path: Path):
        path = Path(path)
        raw = path.read_bytes()
        self.bin = None
        if raw[:4] == b"glTF":
            n = struct.unpack_from("<I", raw, 12)[0]
            self.json = json.loads(raw[20:20 + n])
            rest = 20 + n
            if rest < len(raw):
                m = struct.unpack_from("<I", raw, rest)[0]
                self.bin = raw[rest + 8:rest + 8 + m]
        else:
            self.json = json.loads(raw)
        self.buffers = []
        for b in self.json.get("buffers", []):
            uri = b.get("uri")
            if uri is None:
                self.buffers.append(self.bin)
            elif uri.startswith("data:"):
                self.buffers.append(base64.b64decode(uri.split(",", 1)[1]))
            else:
                self.buffers.append((path.parent / uri).read_bytes())

    def raw(self, i: int) -> np.ndarray:
        a = self.json["accessors"][i]
        n, dt = _N[a["type"]], np.dtype(_DT[a["componentType"]])
        v = self.json["bufferViews"][a["bufferView"]]
        stride = v.get("byteStride") or n * dt.itemsize
        start = v.get("byteOffset", 0) + a.get("byteOffset", 0)
        buf = self.buffers[v["buffer"]]
        out = np.empty((a["count"], n), dt)
        for k in range(a["count"]):  # plain on purpose: a different path from skellod's reader
            off = start + k * stride
            out[k] = np.frombuffer(buf, dt, n, off)
        return out

    def floats(self, i: int) -> np.ndarray:
        a = self.json["accessors"][i]
        x = self.raw(i).astype(np.float64)
        if a.get("normalized"):
            x = x / _NORM[a["componentType"]]
        return x


def trs_matrix(node: dict, override: dict | None = None) -> np.ndarray:
    """Local matrix of a node; `override` may replace translation/rotation/scale."""
    if "matrix" in node and not override:
        return np.array(node["matrix"], np.float64).reshape(4, 4).T
    o = override or {}
    t = np.array(o.get("translation", node.get("translation", [0, 0, 0])), np.float64)
    x, y, z, w = o.get("rotation", node.get("rotation", [0, 0, 0, 1]))
    s = np.array(o.get("scale", node.get("scale", [1, 1, 1])), np.float64)
    if "matrix" in node and override:
        base = np.array(node["matrix"], np.float64).reshape(4, 4).T
        t = base[:3, 3]
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    m = np.eye(4)
    m[:3, :3] = r * s
    m[:3, 3] = t
    return m


def world_matrices(gltf: dict, overrides: dict | None = None) -> list[np.ndarray]:
    overrides = overrides or {}
    nodes = gltf["nodes"]
    parent = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    cache: dict[int, np.ndarray] = {}

    def world(i):
        if i not in cache:
            local = trs_matrix(nodes[i], overrides.get(i))
            cache[i] = world(parent[i]) @ local if i in parent else local
        return cache[i]

    return [world(i) for i in range(len(nodes))]


def skinned(g: Gltf, overrides: dict | None = None) -> dict[tuple[int, int], np.ndarray]:
    """Skinned positions (V, 3) of every (node, primitive) with a skin, in the given pose."""
    worlds = world_matrices(g.json, overrides)
    out = {}
    for n, node in enumerate(g.json["nodes"]):
        if "mesh" not in node or "skin" not in node:
            continue
        skin = g.json["skins"][node["skin"]]
        ibm = (g.floats(skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
               if "inverseBindMatrices" in skin else np.tile(np.eye(4), (len(skin["joints"]), 1, 1)))
        ibm[:, 3, :] = [0, 0, 0, 1]
        mats = np.stack([worlds[j] for j in skin["joints"]]) @ ibm
        for p, prim in enumerate(g.json["meshes"][node["mesh"]]["primitives"]):
            attrs = prim["attributes"]
            if "JOINTS_0" not in attrs:
                continue
            pos = g.floats(attrs["POSITION"])
            js, ws = [], []
            k = 0
            while f"JOINTS_{k}" in attrs:
                js.append(g.raw(attrs[f"JOINTS_{k}"]).astype(np.int64))
                ws.append(g.floats(attrs[f"WEIGHTS_{k}"]))
                k += 1
            j, w = np.concatenate(js, 1), np.concatenate(ws, 1)
            w = w / w.sum(1, keepdims=True)
            hom = np.c_[pos, np.ones(len(pos))]
            acc = np.zeros((len(pos), 4))
            for c in range(j.shape[1]):
                acc += w[:, c:c + 1] * np.einsum("vij,vj->vi", mats[j[:, c]], hom)
            out[(n, p)] = acc[:, :3]
    return out


def turning_pose(gltf: dict, seed: int = 3, angle: float = 0.6) -> dict:
    """Rotation overrides that turn every node that is a joint of some skin."""
    rng = np.random.default_rng(seed)
    joints = sorted({j for s in gltf["skins"] for j in s["joints"]})
    pose = {}
    for j in joints:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        half = angle * rng.uniform(0.5, 1.0) / 2
        q = [*(axis * np.sin(half)), np.cos(half)]
        node = gltf["nodes"][j]
        if "matrix" in node:
            continue  # a matrix node keeps its transform; its children still turn
        base = node.get("rotation", [0, 0, 0, 1])
        pose[j] = {"rotation": list(_qmul(base, q))}
    return pose


def _qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def diagonal(positions) -> float:
    allp = np.concatenate(list(positions), axis=0)
    return float(np.linalg.norm(allp.max(0) - allp.min(0)))
