"""Small glTF files built in code for tests: nodes, skins, meshes and animations from numpy arrays.

    rig = Rig()
    j = rig.tree({"Hips": {"Spine": {"Head": {}}}})      # name -> node index
    skin = rig.skin([j["Hips"], j["Spine"], j["Head"]])  # bind-pose inverse bind matrices
    rig.skinned_mesh(skin, positions, joints, weights)   # a mesh plus a node drawing it with the skin
    rig.animation([(j["Head"], "rotation", times, quaternions)], name="Nod")
    path = rig.write(tmp_path / "rig.gltf")              # data-URI .gltf; .glb by suffix

Every array becomes its own accessor and buffer view in one buffer. `rig.gltf` is the plain JSON
being built: tests that need a broken file edit it directly (add a cycle, rename a node) before
`write`, which only adds the buffer and, when there is none yet, a scene of the root nodes.
Matrices are passed as (4, 4) or (n, 4, 4) row-major arrays (`m @ column_vector`) and stored
column-major as glTF wants.
"""

from __future__ import annotations

import base64
import copy
import json
from pathlib import Path

import glb
import numpy as np

from skellod_cli.components import (
    BYTE,
    DTYPES,
    FLOAT,
    SHORT,
    UNSIGNED_BYTE,
    UNSIGNED_INT,
    UNSIGNED_SHORT,
)
from skellod_cli.gltf_io.writer import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER

_TYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}


class Rig:
    """A glTF document under construction; see the module docstring."""

    def __init__(self):
        self.gltf: dict = {"asset": {"version": "2.0", "generator": "tests/rig.py"}, "nodes": []}
        self.blob = bytearray()

    # -- nodes -----------------------------------------------------------------------------

    def node(self, name: str | None = None, parent: int | None = None, **props) -> int:
        """Append a node (props: translation, rotation, scale, matrix, mesh, skin, extras...);
        `parent` appends it to that node's children. Returns its index."""
        node = {} if name is None else {"name": name}
        for key, value in props.items():
            if value is None:
                continue
            if key == "matrix":
                value = _column_major(np.asarray(value, float)).tolist()
            elif isinstance(value, np.ndarray):
                value = value.tolist()
            node[key] = value
        self.gltf["nodes"].append(node)
        index = len(self.gltf["nodes"]) - 1
        if parent is not None:
            self.gltf["nodes"][parent].setdefault("children", []).append(index)
        return index

    def tree(self, spec: dict, parent: int | None = None, offset=(0.0, 1.0, 0.0)) -> dict[str, int]:
        """Nodes from a nested {name: {child: {...}}} spec, each `offset` from its parent.

        Returns {name: node index}. A key starting with "_" makes an unnamed node (the key
        still indexes the result).
        """
        out: dict[str, int] = {}
        for name, children in spec.items():
            n = self.node(None if name.startswith("_") else name, parent=parent,
                          translation=list(offset) if parent is not None else None)
            out[name] = n
            out.update(self.tree(children or {}, n, offset))
        return out

    def world_matrices(self) -> np.ndarray:
        """(N, 4, 4) world transform of every node in the rest pose (TRS or matrix)."""
        nodes = self.gltf["nodes"]
        parent = np.full(len(nodes), -1)
        for i, node in enumerate(nodes):
            for c in node.get("children", []):
                parent[c] = i
        world: dict[int, np.ndarray] = {}

        def get(i: int, depth: int = 0) -> np.ndarray:
            if i not in world:
                local = local_matrix(nodes[i])
                up = get(int(parent[i]), depth + 1) if parent[i] >= 0 and depth < len(nodes) else np.eye(4)
                world[i] = up @ local
            return world[i]

        return np.array([get(i) for i in range(len(nodes))]).reshape(len(nodes), 4, 4)

    # -- data ------------------------------------------------------------------------------

    def accessor(self, values, ctype: int | None = None, type_: str | None = None,
                 normalized: bool = False, target: int | None = None,
                 minmax: bool = False) -> int:
        """Append `values` (count, components) or (count,) as an accessor; returns its index.

        The component type defaults from the dtype (float64 is stored as float32). A vertex
        attribute (`target=ARRAY_BUFFER`) whose element is not a multiple of 4 bytes gets a
        padded byteStride, as glTF requires.
        """
        values = np.asarray(values)
        if values.ndim == 1:
            values = values[:, None]
        if ctype is None:
            ctype = {np.dtype("float64"): FLOAT, np.dtype("float32"): FLOAT,
                     np.dtype("uint8"): UNSIGNED_BYTE, np.dtype("uint16"): UNSIGNED_SHORT,
                     np.dtype("uint32"): UNSIGNED_INT, np.dtype("int8"): BYTE,
                     np.dtype("int16"): SHORT, np.dtype("int32"): UNSIGNED_INT,
                     np.dtype("int64"): UNSIGNED_INT}.get(values.dtype, FLOAT)
        stored = np.ascontiguousarray(values.astype(DTYPES[ctype]))
        raw = stored.reshape(len(stored), -1).view(np.uint8)
        size = raw.shape[1]
        view: dict = {"buffer": 0}
        if target == ARRAY_BUFFER and size % 4:
            stride = size + (-size % 4)
            raw = np.pad(raw, ((0, 0), (0, stride - size)))
            view["byteStride"] = stride
        self.blob.extend(b"\0" * (-len(self.blob) % 4))
        view.update(byteOffset=len(self.blob), byteLength=int(raw.size))
        if target is not None:
            view["target"] = target
        self.blob.extend(raw.tobytes())
        views = self.gltf.setdefault("bufferViews", [])
        views.append(view)
        acc = {"bufferView": len(views) - 1, "componentType": ctype, "count": int(len(values)),
               "type": type_ or _TYPE[values.shape[1]]}
        if normalized:
            acc["normalized"] = True
        if minmax and np.isfinite(stored).all():  # JSON has no NaN; broken data goes without
            acc["min"] = [_num(x) for x in stored.min(axis=0)]
            acc["max"] = [_num(x) for x in stored.max(axis=0)]
        accessors = self.gltf.setdefault("accessors", [])
        accessors.append(acc)
        return len(accessors) - 1

    def skin(self, joints: list[int], inverse_bind_matrices="bind", skeleton: int | None = None,
             name: str | None = None) -> int:
        """Append a skin over `joints` (node indices); returns its index.

        inverse_bind_matrices: "bind" (inverse of each joint's rest world matrix), None (none
        stored, so identity), or an (n, 4, 4) row-major array stored as given (n may differ
        from the joint count, for tests of bad counts).
        """
        skin: dict = {"joints": list(joints)}
        if name is not None:
            skin["name"] = name
        if skeleton is not None:
            skin["skeleton"] = skeleton
        if isinstance(inverse_bind_matrices, str) and inverse_bind_matrices == "bind":
            inverse_bind_matrices = np.linalg.inv(self.world_matrices()[list(joints)])
        if inverse_bind_matrices is not None:
            m = np.asarray(inverse_bind_matrices, float).reshape(-1, 4, 4)
            skin["inverseBindMatrices"] = self.accessor(_column_major(m).reshape(-1, 16), FLOAT, "MAT4")
        skins = self.gltf.setdefault("skins", [])
        skins.append(skin)
        return len(skins) - 1

    def primitive(self, positions, indices=None, joints=None, weights=None,
                  joints_type: int = UNSIGNED_SHORT, weights_type: int = FLOAT,
                  **attributes) -> dict:
        """A primitive dict: positions (v, 3); indices (t*3,); joints and weights (v, 4*k) split
        into JOINTS_i/WEIGHTS_i sets of 4 (integer weight types are stored normalized, the
        values given as stored integers); other attributes by name, e.g. NORMAL=(v, 3)."""
        positions = np.asarray(positions, np.float32)
        attrs = {"POSITION": self.accessor(positions, FLOAT, "VEC3", target=ARRAY_BUFFER, minmax=True)}
        if joints is not None:
            joints, weights = np.asarray(joints), np.asarray(weights)
            width = -(-joints.shape[1] // 4) * 4
            joints = np.pad(joints, ((0, 0), (0, width - joints.shape[1])))
            weights = np.pad(weights, ((0, 0), (0, width - weights.shape[1])))
            for i in range(width // 4):
                cols = slice(4 * i, 4 * i + 4)
                attrs[f"JOINTS_{i}"] = self.accessor(joints[:, cols], joints_type, "VEC4",
                                                     target=ARRAY_BUFFER)
                attrs[f"WEIGHTS_{i}"] = self.accessor(weights[:, cols], weights_type, "VEC4",
                                                      normalized=weights_type != FLOAT,
                                                      target=ARRAY_BUFFER)
        for key, values in attributes.items():
            attrs[key] = self.accessor(np.asarray(values, np.float32), FLOAT, target=ARRAY_BUFFER)
        prim: dict = {"attributes": attrs}
        if indices is not None:
            indices = np.asarray(indices).reshape(-1)
            ctype = UNSIGNED_SHORT if indices.max(initial=0) < 65535 else UNSIGNED_INT
            prim["indices"] = self.accessor(indices, ctype, "SCALAR", target=ELEMENT_ARRAY_BUFFER)
        return prim

    def mesh(self, primitives: list[dict], name: str | None = None) -> int:
        meshes = self.gltf.setdefault("meshes", [])
        meshes.append({"primitives": primitives, **({"name": name} if name else {})})
        return len(meshes) - 1

    def skinned_mesh(self, skin: int, positions, joints, weights, indices=None,
                     name: str | None = None, parent: int | None = None, **kw) -> tuple[int, int]:
        """A one-primitive mesh and a node drawing it with `skin`; returns (mesh, node)."""
        if indices is None:
            indices = strip_indices(len(positions))
        mesh = self.mesh([self.primitive(positions, indices, joints, weights, **kw)], name)
        return mesh, self.node(name, parent=parent, mesh=mesh, skin=skin)

    def animation(self, channels: list[tuple], name: str | None = None,
                  interpolation: str = "LINEAR") -> int:
        """Append an animation; each channel is (node, path, times (k,), values (k, c)), one
        sampler per channel. Returns its index."""
        return self.channels([(*channel, interpolation) for channel in channels], name)

    def channels(self, channels: list[tuple], name: str | None = None) -> int:
        """Append an animation; each channel is (node, path, times (k,), values, interpolation).

        values: (k, c) for STEP/LINEAR, (3k, c) for CUBICSPLINE, flattened per key for
        `weights`. One sampler per channel. Returns the animation's index.
        """
        samplers, out = [], []
        for c, (node, path, times, values, interpolation) in enumerate(channels):
            times = np.asarray(times, np.float32).reshape(-1)
            values = np.asarray(values, np.float32)
            if path == "weights" or values.ndim == 1:
                values = values.reshape(-1, 1)
            samplers.append({"input": self.accessor(times, FLOAT, "SCALAR", minmax=True),
                             "output": self.accessor(values, FLOAT),
                             "interpolation": interpolation})
            out.append({"sampler": c, "target": {"node": node, "path": path}})
        anims = self.gltf.setdefault("animations", [])
        anims.append({"channels": out, "samplers": samplers, **({"name": name} if name else {})})
        return len(anims) - 1

    # -- output ----------------------------------------------------------------------------

    def to_json(self, bin_uri: str | None = None) -> dict:
        """The finished glTF JSON; the buffer as a data URI unless `bin_uri` names a file."""
        gltf = copy.deepcopy(self.gltf)
        if "scenes" not in gltf:
            children = {c for node in gltf["nodes"] for c in node.get("children", [])}
            gltf["scenes"] = [{"nodes": [i for i in range(len(gltf["nodes"])) if i not in children]}]
            gltf["scene"] = 0
        if self.blob:
            uri = bin_uri or ("data:application/octet-stream;base64,"
                              + base64.b64encode(bytes(self.blob)).decode())
            gltf["buffers"] = [{"byteLength": len(self.blob), "uri": uri}]
        return gltf

    def write(self, path: Path, external_bin: bool = False) -> Path:
        """Write a .gltf (data URI, or `<stem>.bin` beside it) or, by suffix, a .glb/.vrm."""
        path = Path(path)
        if path.suffix.lower() in (".glb", ".vrm"):
            gltf = self.to_json()
            binary = bytes(self.blob)
            if binary:
                gltf["buffers"] = [{"byteLength": len(binary)}]
            path.write_bytes(glb.pack(json.dumps(gltf).encode(), binary))
            return path
        if external_bin:
            bin_path = path.with_suffix(".bin")
            bin_path.write_bytes(bytes(self.blob))
            path.write_text(json.dumps(self.to_json(bin_uri=bin_path.name), indent=1))
        else:
            path.write_text(json.dumps(self.to_json(), indent=1))
        return path


# -- geometry and math helpers -----------------------------------------------------------------


def strip_indices(n: int) -> np.ndarray:
    """(3*(n-2),) triangles over consecutive vertices, a simple strip; empty below 3."""
    if n < 3:
        return np.zeros(0, np.uint16)
    i = np.arange(n - 2)
    return np.stack([i, i + 1, i + 2], axis=1).reshape(-1)


def local_matrix(node: dict) -> np.ndarray:
    """(4, 4) row-major local transform of a glTF node dict."""
    if "matrix" in node:
        return np.asarray(node["matrix"], float).reshape(4, 4).T
    t = np.asarray(node.get("translation", [0, 0, 0]), float)
    x, y, z, w = node.get("rotation", [0, 0, 0, 1])
    s = np.asarray(node.get("scale", [1, 1, 1]), float)
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = r * s
    m[:3, 3] = t
    return m


def quat_z(angles) -> np.ndarray:
    """(k, 4) unit quaternions (x, y, z, w) rotating by each angle (radians) about +Z."""
    a = np.asarray(angles, float) / 2
    return np.stack([np.zeros_like(a), np.zeros_like(a), np.sin(a), np.cos(a)], axis=1)


def _column_major(m: np.ndarray) -> np.ndarray:
    return np.swapaxes(m, -1, -2).reshape(*m.shape[:-2], 16) if m.ndim > 2 else m.T.reshape(16)


def _num(x):
    return float(x) if isinstance(x, (np.floating, float)) else int(x)
