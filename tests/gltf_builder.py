"""In-memory glTF Documents from numpy arrays, for tests that play animations.

Builds on `tests/rig.py` (nodes, skins, meshes, accessors) and adds what playing needs:

    b = Builder()
    arm = b.tree({"Shoulder": {"Elbow": {}}}, offset=(1, 0, 0))  # name -> node index
    skin = b.skin([arm["Shoulder"], arm["Elbow"]])               # bind-pose IBMs
    b.skinned_mesh(skin, positions, joints, weights)
    b.channels([(arm["Elbow"], "rotation", times, quats, "CUBICSPLINE")], name="Bend")
    b.morph_mesh(positions, deltas, weights=[0.5, 0.0])          # mesh with POSITION targets
    doc = b.document()                                           # skellod Document, no file
    path = b.write(tmp_path / "arm.glb")                         # or a file, by suffix

`document()` runs skellod's structural checks, so a test sees the same errors a file would give.
Values are passed as given: CUBICSPLINE outputs are (3k, c) rows in glTF order (in-tangent,
value, out-tangent per key), morph-weight outputs (k * targets,) flattened per key.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rig import ARRAY_BUFFER, FLOAT, Rig, strip_indices

from skellod_cli.gltf_io import Document, structure


class Builder(Rig):
    """A `Rig` that can also hold morph targets and become a Document."""

    def morph_primitive(self, positions, deltas, **kw) -> dict:
        """A primitive (see `Rig.primitive`) with one POSITION target per (v, 3) array in `deltas`."""
        prim = self.primitive(positions, **kw)
        prim["targets"] = [{"POSITION": self.accessor(np.asarray(d, np.float32), FLOAT, "VEC3",
                                                      target=ARRAY_BUFFER, minmax=True)}
                           for d in deltas]
        return prim

    def morph_mesh(self, positions, deltas, weights=None, indices=None, name: str | None = None,
                   **kw) -> int:
        """A one-primitive mesh with POSITION morph targets and default `weights`; its index."""
        if indices is None:
            indices = strip_indices(len(positions))
        mesh = self.mesh([self.morph_primitive(positions, deltas, indices=indices, **kw)], name)
        if weights is not None:
            self.gltf["meshes"][mesh]["weights"] = [float(w) for w in weights]
        return mesh

    def document(self, name: str = "built.glb") -> Document:
        """The asset as a skellod Document (one buffer, as a GLB would hold), checked."""
        gltf = self.to_json()
        buffers = []
        if self.blob:
            gltf["buffers"] = [{"byteLength": len(self.blob)}]
            buffers = [bytes(self.blob)]
        structure.check_top(gltf, name)
        structure.check(gltf, buffers, name)
        return Document(path=Path(name), json=gltf, buffers=buffers, root=Path("."), is_glb=True)


def rotation_z(angle: float) -> np.ndarray:
    """(4, 4) row-major rotation by `angle` radians about +Z."""
    c, s = np.cos(angle), np.sin(angle)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    return m


def translation(x: float, y: float, z: float) -> np.ndarray:
    """(4, 4) row-major translation."""
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m
