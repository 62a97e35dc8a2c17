"""A synthetic skinned character of any size, for measuring how build scales.

    python bench/big_character.py OUT.glb TRIANGLES      # writes the .glb and its sidecar

The character is a tube bent by a chain of joints: `sides` vertices around and `rings` along,
so 2 * sides * rings triangles, with normals, one UV set (a seam where the tube closes), four
influences per vertex and one clip that bends every joint. Its sidecar asks for two LODs of half
and a quarter of the triangles.
"""

from __future__ import annotations

import json
import math
import struct
import sys
from pathlib import Path

import numpy as np

JOINTS = 16
KEYS = 31
SIDECAR = """skellod: 1
default_importance: 1
lods:
  - bones: "50%"
    triangles: 0.5
  - bones: "25%"
    triangles: 0.25
    max_influences: 2
"""


def tube(triangles: int) -> dict[str, np.ndarray]:
    """Vertex arrays and indices of a tube of about `triangles` triangles, 1 unit per joint."""
    sides = max(8, int(math.sqrt(triangles / 4)))
    rings = max(JOINTS, triangles // (2 * sides))
    angle = np.linspace(0.0, 2 * np.pi, sides + 1)
    angle[-1] = 0.0  # the seam column repeats column 0's position bit for bit
    along = np.linspace(0.0, float(JOINTS), rings + 1)
    ring = np.stack([np.cos(angle), np.zeros_like(angle), np.sin(angle)], axis=1) * 0.3
    positions = (ring[None, :, :] + along[:, None, None] * np.array([0.0, 1.0, 0.0]))
    normals = np.broadcast_to(ring / 0.3, positions.shape)
    u, v = np.meshgrid(np.linspace(0, 1, sides + 1), along / JOINTS)
    # each vertex blends the two joints nearest along the tube, plus two empty slots
    segment = np.clip(along - 0.5, 0, JOINTS - 1)
    low = np.floor(segment).astype(np.int64)
    high = np.minimum(low + 1, JOINTS - 1)
    w_high = (segment - low).astype(np.float32)
    joints = np.zeros((rings + 1, 4), np.uint8)
    joints[:, 0], joints[:, 1] = low, high
    weights = np.zeros((rings + 1, 4), np.float32)
    weights[:, 1] = w_high
    weights[:, 0] = np.float32(1.0) - w_high
    r, k = np.meshgrid(np.arange(rings), np.arange(sides), indexing="ij")
    a, b = (r * (sides + 1) + k).ravel(), ((r + 1) * (sides + 1) + k).ravel()
    indices = np.concatenate([np.stack([a, b, a + 1], 1), np.stack([a + 1, b, b + 1], 1)])
    count = (rings + 1) * (sides + 1)
    return {
        "POSITION": positions.reshape(count, 3).astype(np.float32),
        "NORMAL": np.ascontiguousarray(normals.reshape(count, 3), np.float32),
        "TEXCOORD_0": np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float32),
        "JOINTS_0": np.repeat(joints, sides + 1, axis=0),
        "WEIGHTS_0": np.repeat(weights, sides + 1, axis=0),
        "indices": indices.reshape(-1).astype(np.uint32),
    }


def write_glb(path: Path, triangles: int) -> Path:
    """Writes the character to `path` and `<stem>.skellod.yaml` beside it; returns the sidecar."""
    arrays = tube(triangles)
    blob = bytearray()
    gltf: dict = {"asset": {"version": "2.0", "generator": "skellod bench"},
                  "accessors": [], "bufferViews": []}

    def add(data: np.ndarray, component: int, kind: str, **extra) -> int:
        while len(blob) % 4:
            blob.append(0)
        gltf["bufferViews"].append({"buffer": 0, "byteOffset": len(blob),
                                    "byteLength": data.nbytes})
        blob.extend(np.ascontiguousarray(data).tobytes())
        count = len(data) if data.ndim > 1 else data.size
        gltf["accessors"].append({"bufferView": len(gltf["bufferViews"]) - 1,
                                  "componentType": component, "count": int(count),
                                  "type": kind, **extra})
        return len(gltf["accessors"]) - 1

    pos = arrays["POSITION"]
    attributes = {
        "POSITION": add(pos, 5126, "VEC3", min=pos.min(axis=0).tolist(),
                        max=pos.max(axis=0).tolist()),
        "NORMAL": add(arrays["NORMAL"], 5126, "VEC3"),
        "TEXCOORD_0": add(arrays["TEXCOORD_0"], 5126, "VEC2"),
        "JOINTS_0": add(arrays["JOINTS_0"], 5121, "VEC4"),
        "WEIGHTS_0": add(arrays["WEIGHTS_0"], 5126, "VEC4"),
    }
    indices = add(arrays["indices"], 5125, "SCALAR")
    # joints: a chain up the tube, one unit apart; inverse bind = translate down
    nodes = [{"name": f"J{j}", "translation": [0.0, 1.0 if j else 0.0, 0.0],
              **({"children": [j + 1]} if j + 1 < JOINTS else {})} for j in range(JOINTS)]
    nodes.append({"name": "Tube", "mesh": 0, "skin": 0})
    ibm = np.tile(np.eye(4, dtype=np.float32), (JOINTS, 1, 1))
    ibm[:, 1, 3] = -np.arange(JOINTS, dtype=np.float32)
    times = np.linspace(0.0, 2.0, KEYS, dtype=np.float32)
    bend = 0.25 * np.sin(2 * np.pi * times / 2.0)
    rotation = np.stack([np.sin(bend / 2), np.zeros_like(bend), np.zeros_like(bend),
                         np.cos(bend / 2)], axis=1).astype(np.float32)
    t_acc = add(times, 5126, "SCALAR", min=[float(times[0])], max=[float(times[-1])])
    r_acc = add(rotation, 5126, "VEC4")
    gltf.update({
        "scene": 0, "scenes": [{"nodes": [0, JOINTS]}], "nodes": nodes,
        "meshes": [{"primitives": [{"attributes": attributes, "indices": indices}]}],
        "skins": [{"joints": list(range(JOINTS)),
                   "inverseBindMatrices": add(ibm.transpose(0, 2, 1).reshape(-1, 16), 5126,
                                              "MAT4")}],
        "animations": [{"name": "Bend",
                        "samplers": [{"input": t_acc, "output": r_acc}],
                        "channels": [{"sampler": 0, "target": {"node": j, "path": "rotation"}}
                                     for j in range(1, JOINTS)]}],
    })
    while len(blob) % 4:
        blob.append(0)
    gltf["buffers"] = [{"byteLength": len(blob)}]
    text = json.dumps(gltf, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        f.write(struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(text) + 8 + len(blob)))
        f.write(struct.pack("<II", len(text), 0x4E4F534A) + text)
        f.write(struct.pack("<II", len(blob), 0x004E4942))
        f.write(blob)
    sidecar = path.with_name(path.stem + ".skellod.yaml")
    sidecar.write_text(SIDECAR)
    return sidecar


if __name__ == "__main__":
    write_glb(Path(sys.argv[1]), int(sys.argv[2]))
