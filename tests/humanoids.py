"""The sample humanoid as real exporters name and split it: joints renamed to Mixamo, VRM or
Blender (Rigify) names, plus two eye joints under the head whose eye meshes have a skin of their
own rooted at the head (as VRM and many other exports give face parts their own skin).

    path = humanoids.write("vrm", tmp_path)    # tmp_path/vrm.glb
    humanoids.role(name)                       # its joints' roles: "finger", "toe", "trunk"...
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import glb
import numpy as np
from conftest import SAMPLES

from skellod_cli import anim
from skellod_cli.gltf_io import Document

HUMANOID = SAMPLES / "humanoid" / "humanoid.glb"
CONVENTIONS = ("mixamo", "vrm", "blender")
_FINGERS = ("Thumb", "Index", "Middle", "Ring", "Pinky")
# base name (sides as Left/Right) -> each convention's, with {s} the side as the convention marks it
_NAMES = {
    "mixamo": {"Hips": "Hips", "Spine": "Spine", "Spine1": "Spine1", "Spine2": "Spine2",
               "Chest": "Spine3", "Neck": "Neck", "Head": "Head", "Shoulder": "{s}Shoulder",
               "UpperArm": "{s}Arm", "LowerArm": "{s}ForeArm", "Hand": "{s}Hand",
               "Finger": "{s}Hand{f}{k}", "UpperLeg": "{s}UpLeg", "LowerLeg": "{s}Leg",
               "Foot": "{s}Foot", "Toe": "{s}ToeBase", "Eye": "{s}Eye", "Tail": "Tail{k}",
               "Ponytail": "Ponytail{k}"},
    "vrm": {"Hips": "J_Bip_C_Hips", "Spine": "J_Bip_C_Spine", "Spine1": "J_Bip_C_Spine1",
            "Spine2": "J_Bip_C_Chest", "Chest": "J_Bip_C_UpperChest", "Neck": "J_Bip_C_Neck",
            "Head": "J_Bip_C_Head", "Shoulder": "J_Bip_{s}_Shoulder",
            "UpperArm": "J_Bip_{s}_UpperArm", "LowerArm": "J_Bip_{s}_LowerArm",
            "Hand": "J_Bip_{s}_Hand", "Finger": "J_Bip_{s}_{f}{k}",
            "UpperLeg": "J_Bip_{s}_UpperLeg", "LowerLeg": "J_Bip_{s}_LowerLeg",
            "Foot": "J_Bip_{s}_Foot", "Toe": "J_Bip_{s}_ToeBase", "Eye": "J_Adj_{s}_FaceEye",
            "Tail": "J_Sec_Tail_0{k}", "Ponytail": "J_Sec_Hair1_0{k}"},
    "blender": {"Hips": "DEF-hips", "Spine": "DEF-spine", "Spine1": "DEF-spine.001",
                "Spine2": "DEF-spine.002", "Chest": "DEF-chest", "Neck": "DEF-neck",
                "Head": "DEF-head", "Shoulder": "DEF-shoulder.{s}",
                "UpperArm": "DEF-upper_arm.{s}", "LowerArm": "DEF-forearm.{s}",
                "Hand": "DEF-hand.{s}", "Finger": "DEF-{f}.0{k}.{s}", "UpperLeg": "DEF-thigh.{s}",
                "LowerLeg": "DEF-shin.{s}", "Foot": "DEF-foot.{s}", "Toe": "DEF-toe.{s}",
                "Eye": "DEF-eye.{s}", "Tail": "DEF-tail.00{k}", "Ponytail": "DEF-hair.00{k}"},
}
_SIDES = {"mixamo": ("Left", "Right"), "vrm": ("L", "R"), "blender": ("L", "R")}
_ROLES = {"Hips": "trunk", "Spine": "trunk", "Spine1": "trunk", "Spine2": "trunk",
          "Chest": "trunk", "Neck": "neck", "Head": "head", "Shoulder": "shoulder",
          "UpperArm": "upper limb", "LowerArm": "lower limb", "Hand": "hand", "Finger": "finger",
          "UpperLeg": "upper limb", "LowerLeg": "lower limb", "Foot": "foot", "Toe": "toe",
          "Eye": "eye", "Tail": "tail", "Ponytail": "hair"}
_BASE = re.compile(r"^(Left|Right)?(Shoulder|UpperArm|LowerArm|Hand|UpperLeg|LowerLeg|Foot|Toe|"
                   r"Eye|" + "|".join(_FINGERS) + r")(\d)?$|^(Tail|Ponytail)(\d)$")


def rename(base: str, convention: str) -> str:
    """The name `convention` gives the sample humanoid's joint `base` (or an eye: LeftEye)."""
    name = _rename(base, convention)
    return "mixamorig:" + name if convention == "mixamo" else name


def _rename(base: str, convention: str) -> str:
    names = _NAMES[convention]
    if base in names:
        return names[base]
    m = _BASE.match(base)
    if m is None:
        raise KeyError(base)
    if m.group(4):
        return names[m.group(4)].format(k=m.group(5))
    side = _SIDES[convention][0 if m.group(1) == "Left" else 1]
    part = m.group(2)
    if part in _FINGERS:
        finger = part.lower() if convention == "blender" else part
        if convention == "blender" and finger != "thumb":
            finger = "f_" + finger
        return names["Finger"].format(s=side, f=finger, k=m.group(3))
    return names[part].format(s=side)


_ROLE_OF: dict[str, str] = {}


def role(name: str) -> str:
    """What joint `name` of a rig `write` made is: trunk, upper limb, finger, toe, eye..."""
    return _ROLE_OF[name]


def _base_role(base: str) -> str:
    if base in _ROLES:
        return _ROLES[base]
    m = _BASE.match(base)
    part = m.group(2) or m.group(4)
    return _ROLES["Finger" if part in _FINGERS else part]


def write(convention: str, folder: Path) -> Path:
    """Write `folder/<convention>.glb` and return its path."""
    gltf, binary = glb.unpack(HUMANOID.read_bytes())
    blob = bytearray(binary)
    nodes = gltf["nodes"]
    joints = gltf["skins"][0]["joints"]
    head = next(n for n in joints if nodes[n]["name"] == "Head")
    # (1) Two eye joints under the head, looking around in the first clip.
    eyes = []
    for side, x in (("Left", 0.035), ("Right", -0.035)):
        nodes.append({"name": f"{side}Eye", "translation": [x, 0.09, 0.085]})
        nodes[head].setdefault("children", []).append(len(nodes) - 1)
        eyes.append(len(nodes) - 1)

    def add(values: np.ndarray, ctype: int, kind: str, target: int | None = None) -> int:
        blob.extend(bytes(-len(blob) % 4))
        view = {"buffer": 0, "byteOffset": len(blob), "byteLength": values.nbytes}
        gltf["bufferViews"].append(view if target is None else {**view, "target": target})
        blob.extend(values.tobytes())
        acc = {"bufferView": len(gltf["bufferViews"]) - 1, "componentType": ctype,
               "count": len(values), "type": kind}
        if kind == "VEC3" and ctype == 5126:
            acc["min"] = values.min(axis=0).tolist()
            acc["max"] = values.max(axis=0).tolist()
        gltf["accessors"].append(acc)
        return len(gltf["accessors"]) - 1

    times = np.linspace(0.0, 1.0, 5, dtype=np.float32)
    look = np.radians([0, 20, 0, -20, 0])
    quats = np.stack([np.zeros(5), np.sin(look / 2), np.zeros(5), np.cos(look / 2)], 1)
    walk = gltf["animations"][0]
    t_acc, q_acc = add(times, 5126, "SCALAR"), add(quats.astype(np.float32), 5126, "VEC4")
    gltf["accessors"][t_acc].update(min=[0.0], max=[1.0])
    for eye in eyes:
        walk["channels"].append({"sampler": len(walk["samplers"]),
                                 "target": {"node": eye, "path": "rotation"}})
        walk["samplers"].append({"input": t_acc, "output": q_acc, "interpolation": "LINEAR"})
    # (2) The eye meshes, on a skin of Head and the eyes: Head is that skin's root.
    doc = Document(path=HUMANOID, json=gltf, buffers=[bytes(blob)], root=HUMANOID.parent,
                   is_glb=True)
    world = anim.world_matrices(doc, anim.sample_locals(doc, None))[0]
    lat, lon = np.meshgrid(np.linspace(0.2, np.pi - 0.2, 5), np.linspace(0, 2 * np.pi, 8,
                                                                          endpoint=False))
    ball = 0.015 * np.stack([np.sin(lat) * np.cos(lon), np.cos(lat), np.sin(lat) * np.sin(lon)],
                            -1).reshape(-1, 3) + [0, 0, 0.01]
    grid = np.arange(40).reshape(8, 5)  # (longitude, latitude) -> vertex
    a, b = grid[:, :-1], np.roll(grid, -1, axis=0)[:, :-1]
    c, d = grid[:, 1:], np.roll(grid, -1, axis=0)[:, 1:]
    triangles = np.concatenate([np.stack([a, b, c], -1), np.stack([b, d, c], -1)]).reshape(-1, 3)
    positions, influence = [], []
    for e, eye in enumerate(eyes):
        positions.append(ball + world[eye, :3, 3])
        influence.append(np.full(len(ball), 1 + e))  # skin entry: Head 0, eyes 1 and 2
    positions = np.concatenate(positions).astype(np.float32)
    skin_joints = np.zeros((len(positions), 4), np.uint16)
    skin_joints[:, 0] = np.concatenate(influence)
    skin_joints[:, 1] = 0
    weights = np.zeros((len(positions), 4), np.float32)
    weights[:, :2] = (0.75, 0.25)
    indices = np.concatenate([triangles, triangles + len(ball)]).astype(np.uint16).reshape(-1)
    ibm = np.linalg.inv(world[[head] + eyes])
    ibm[:, 3] = (0, 0, 0, 1)
    gltf["skins"].append({"name": "Eyes", "joints": [head] + eyes,
                          "inverseBindMatrices": add(np.ascontiguousarray(
                              ibm.transpose(0, 2, 1).reshape(-1, 16), np.float32), 5126, "MAT4")})
    attributes = {"POSITION": add(positions, 5126, "VEC3", 34962),
                  "JOINTS_0": add(skin_joints, 5123, "VEC4", 34962),
                  "WEIGHTS_0": add(weights, 5126, "VEC4", 34962)}
    gltf["meshes"].append({"name": "Eyes", "primitives": [
        {"attributes": attributes, "indices": add(indices, 5123, "SCALAR", 34963)}]})
    nodes.append({"name": "Eyes", "mesh": len(gltf["meshes"]) - 1, "skin": len(gltf["skins"]) - 1})
    gltf["scenes"][0]["nodes"].append(len(nodes) - 1)
    # (3) The names.
    for n in joints + eyes:
        base = nodes[n]["name"]
        nodes[n]["name"] = rename(base, convention)
        _ROLE_OF[nodes[n]["name"]] = _base_role(base)
    gltf["buffers"] = [{"byteLength": len(blob)}]
    path = Path(folder) / f"{convention}.glb"
    path.write_bytes(glb.pack(json.dumps(gltf).encode(), bytes(blob)))
    return path

