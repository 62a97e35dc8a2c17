"""Structured fuzzing: many deterministic mutations of small real characters, every command.

Each mutation changes one thing in SimpleSkin, RiggedSimple or CesiumMan: a key of a glTF
object removed, a value of the wrong type, an index negative or past its array, a count or
length far beyond the data, a cycle in the node graph, NaN or infinity in the JSON or in the
binary data, a truncated binary chunk, a GLB header or chunk length that lies. Every command
then runs in-process, as a user calls it, and must: exit with a code SPEC.md allows (never 70),
print no traceback, explain a failure in a `skellod: error:` line and write nothing, leave the
input bytes unchanged and no temporary file behind. A command that runs longer than the
harness's alarm (`hostile_harness.TIMEOUT`) fails its case, so a hang is a failure, not a wait.
"""

from __future__ import annotations

import base64
import copy
import json
import struct
from collections.abc import Callable, Iterator
from pathlib import Path

import glb
import numpy as np
import pytest
from conftest import SAMPLES
from hostile_harness import leftovers, run_cli, snapshot

from skellod_cli.gltf_io.reader import CHUNK_BIN

# (folder, file, more commands, every how many JSON mutations): each command costs ten times
# more on CesiumMan, so it takes every eighth JSON mutation (all of its data and GLB ones), and
# no analyze, which plays its 19 clips; the two small samples take everything.
FUZZ_SAMPLES = [
    ("Khronos_SimpleSkin", "SimpleSkin.gltf", ("analyze",), 1),
    ("Khronos_RiggedSimple_glb", "RiggedSimple.glb", ("analyze",), 1),
    ("Khronos_CesiumMan_glb", "CesiumMan.glb", (), 8),
]
# `validate --strict` reads and checks exactly as `validate` does (only severities differ)
BASE_COMMANDS = ("inspect", "validate --strict", "build", "init")
SPEC_CODES = {"inspect": {0, 2}, "validate": {0, 1, 2}, "build": {0, 2, 3}, "init": {0, 2, 3},
              "analyze": {0, 2, 3}}
# A bones-only LOD: the reduction runs, the mesh simplifier (costly, tested elsewhere) does not.
SIDECAR = 'skellod: 1\ndefault_importance: 1\nlods:\n  - bones: "50%"\n'
INDEX_KEYS = {"buffer", "bufferView", "indices", "material", "mesh", "skin", "skeleton",
              "inverseBindMatrices", "input", "output", "sampler", "node", "scene", "source",
              "POSITION", "NORMAL", "JOINTS_0", "WEIGHTS_0", "TEXCOORD_0", "index"}
WRONG_TYPES = {int: ("7",), float: ("x",), str: (1,), list: ({},), dict: ([],), bool: (1,)}

Mutation = Callable[[dict, bytearray | None], bytes | None]


class Sample:
    """A sample's JSON and binary data, and what a mutation needs to find its parts."""

    def __init__(self, folder: str, name: str):
        self.name = name
        self.data = (SAMPLES / folder / name).read_bytes()
        self.is_glb = self.data[:4] == b"glTF"
        self.gltf, binary = glb.unpack(self.data) if self.is_glb else (json.loads(self.data), None)
        self.binary = binary

    def encode(self, gltf: dict, binary: bytes | None) -> bytes:
        text = json.dumps(gltf, allow_nan=True).encode()
        return glb.pack(text, binary) if self.is_glb else text


def _objects(gltf: dict) -> list[tuple[str, dict]]:
    """(path, object) of the glTF objects a character needs: each mutation targets one."""
    skin = gltf["skins"][0]
    prim = gltf["meshes"][0]["primitives"][0]
    anim = gltf["animations"][0]
    out = [("", gltf), ("asset", gltf["asset"]), ("buffers/0", gltf["buffers"][0]),
           ("meshes/0", gltf["meshes"][0]), ("primitive", prim),
           ("attributes", prim["attributes"]), ("skins/0", skin), ("animations/0", anim),
           ("sampler", anim["samplers"][0]), ("channel", anim["channels"][0]),
           ("target", anim["channels"][0]["target"]), ("scenes/0", gltf["scenes"][0])]
    used = {"ibm": skin["inverseBindMatrices"], "position": prim["attributes"]["POSITION"],
            "joints": prim["attributes"]["JOINTS_0"], "weights": prim["attributes"]["WEIGHTS_0"],
            "indices": prim["indices"], "times": anim["samplers"][0]["input"],
            "values": anim["samplers"][0]["output"]}
    for what, a in used.items():
        out.append((f"accessor {what}", gltf["accessors"][a]))
    views = {gltf["accessors"][used["ibm"]]["bufferView"], gltf["accessors"][used["position"]]["bufferView"]}
    out += [(f"bufferViews/{v}", gltf["bufferViews"][v]) for v in sorted(views)]
    mesh_node = next(i for i, n in enumerate(gltf["nodes"]) if "mesh" in n)
    out += [(f"nodes/{skin['joints'][0]}", gltf["nodes"][skin["joints"][0]]),
            (f"nodes/{mesh_node}", gltf["nodes"][mesh_node])]
    return out


def _find(gltf: dict, path: str) -> dict:
    return dict(_objects(gltf))[path]


def _json_mutations(sample: Sample) -> Iterator[tuple[str, Mutation]]:
    """Removed keys, wrong types, bad indices, huge counts, cycles, NaN and infinity."""

    def setter(path, key, value=None, delete=False) -> Mutation:
        def mutate(gltf, binary):
            obj = _find(gltf, path)
            if delete:
                obj.pop(key)
            else:
                obj[key] = value
        return mutate

    for path, obj in _objects(sample.gltf):
        for key, value in obj.items():
            if path == "" and key in ("buffers", "asset"):
                continue  # the top level's arrays are mutated through their objects
            yield f"{path}: without {key}", setter(path, key, delete=True)
            for wrong in WRONG_TYPES.get(type(value), ()):
                yield f"{path}: {key} = {json.dumps(wrong)}", setter(path, key, wrong)
            if isinstance(value, int) and not isinstance(value, bool) and key in INDEX_KEYS:
                for bad in (-1, value + 10**3, 0.5):
                    yield f"{path}: {key} = {bad}", setter(path, key, bad)
            if key in ("joints", "children", "nodes") and value:
                for bad in (-1,):
                    yield f"{path}: {key}[0] = {bad}", setter(path, key, [bad, *value[1:]])
                yield f"{path}: {key} doubled", setter(path, key, value + value)
    for what in ("ibm", "position", "joints", "weights", "times", "indices"):
        path = f"accessor {what}"
        for count in (0, 2**32):
            yield f"{path}: count {count}", setter(path, "count", count)
        yield f"{path}: byteOffset 2**40", setter(path, "byteOffset", 2**40)
        yield f"{path}: min NaN", setter(path, "min", [float("nan")] * len(
            _find(sample.gltf, path).get("min", [0])))
        yield f"{path}: max Infinity", setter(path, "max", [float("inf")] * len(
            _find(sample.gltf, path).get("max", [0])))
    for path, _ in _objects(sample.gltf):
        if path.startswith("bufferViews/"):
            for key, value in (("byteLength", 2**53), ("byteLength", 2**31), ("byteOffset", 2**40),
                               ("byteStride", 256), ("byteStride", 3), ("byteStride", 2**31)):
                yield f"{path}: {key} {value}", setter(path, key, value)
    for value in (2**53, 2**53 + 1, 0):
        yield f"buffers/0: byteLength {value}", setter("buffers/0", "byteLength", value)
    joint = f"nodes/{sample.gltf['skins'][0]['joints'][0]}"
    for key, value in (("translation", [float("nan"), 0, 0]), ("rotation", [0, 0, 0, float("inf")]),
                       ("scale", [float("-inf")] * 3), ("matrix", [float("nan")] * 16)):
        yield f"{joint}: {key} non-finite", setter(joint, key, value)
    yield from _graph_mutations(sample)


def _graph_mutations(sample: Sample) -> Iterator[tuple[str, Mutation]]:
    """Cycles and nodes with two parents, through the skeleton."""
    nodes = sample.gltf["nodes"]
    joints = sample.gltf["skins"][0]["joints"]
    parent = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    leaf = next(j for j in reversed(joints) if not nodes[j].get("children"))
    top = joints[0]
    while top in parent:
        top = parent[top]

    def child(of: int, node: int) -> Mutation:
        def mutate(gltf, binary):
            gltf["nodes"][of].setdefault("children", []).append(node)
        return mutate

    yield f"cycle: node {top} is a child of joint {leaf}", child(leaf, top)
    yield f"cycle: joint {leaf} is its own child", child(leaf, leaf)
    yield f"two parents: joint {leaf} under node {top} too", child(top, leaf)
    if leaf in parent:
        yield f"two parents: joint {leaf} listed twice", child(parent[leaf], leaf)


def _buffer_view_bytes(sample: Sample, accessor: int) -> tuple[int, int]:
    """(offset of accessor `accessor`'s first element in its buffer, that buffer)."""
    acc = sample.gltf["accessors"][accessor]
    view = sample.gltf["bufferViews"][acc["bufferView"]]
    return view.get("byteOffset", 0) + acc.get("byteOffset", 0), view["buffer"]


def _binary_mutations(sample: Sample) -> Iterator[tuple[str, Mutation]]:
    """Non-finite floats and out-of-range joints in the data; truncated data."""
    skin = sample.gltf["skins"][0]
    prim = sample.gltf["meshes"][0]["primitives"][0]
    targets = {"ibm": (skin["inverseBindMatrices"], "<f4"),
               "position": (prim["attributes"]["POSITION"], "<f4"),
               "weights": (prim["attributes"]["WEIGHTS_0"], "<f4"),
               "times": (sample.gltf["animations"][0]["samplers"][0]["input"], "<f4"),
               "values": (sample.gltf["animations"][0]["samplers"][0]["output"], "<f4")}
    values = {"NaN": np.float32("nan"), "inf": np.float32("inf"), "-1e30": np.float32(-1e30)}

    def poke(accessor: int, fmt: str, value) -> Mutation:
        def mutate(gltf, binary):
            ctype = gltf["accessors"][accessor]["componentType"]
            # normalized integers cannot be NaN: the largest value stands in
            raw = (np.array([value], fmt).tobytes() if ctype == 5126
                   else {5121: b"\xff", 5123: b"\xff\xff"}[ctype])
            _write(gltf, binary, sample, accessor, raw)
        return mutate

    for what, (accessor, fmt) in targets.items():
        for label, value in values.items():
            yield f"data: {what} {label}", poke(accessor, fmt, value)
    joints = prim["attributes"]["JOINTS_0"]
    big = {5121: struct.pack("<B", 255), 5123: struct.pack("<H", 65535)}[
        sample.gltf["accessors"][joints]["componentType"]]
    yield "data: joint index past the skin", lambda g, b: _write(g, b, sample, joints, big)
    indices = prim["indices"]
    big_index = {5121: b"\xff", 5123: b"\xff\xff", 5125: b"\xff\xff\xff\xff"}[
        sample.gltf["accessors"][indices]["componentType"]]
    yield "data: index past the vertices", lambda g, b: _write(g, b, sample, indices, big_index)
    for fraction in (0.5, 0.99):
        yield f"data: buffer 0 cut to {fraction:.0%}", _cut(sample, fraction)


def _write(gltf: dict, binary: bytearray | None, sample: Sample, accessor: int,
           raw: bytes) -> None:
    """Overwrite the first element of `accessor` with `raw`, in the GLB chunk or a data URI."""
    offset, b = _buffer_view_bytes(sample, accessor)
    if binary is not None and b == 0 and "uri" not in gltf["buffers"][0]:
        binary[offset:offset + len(raw)] = raw
        return
    uri = gltf["buffers"][b]["uri"]
    head, payload = uri.split(",", 1)
    data = bytearray(base64.b64decode(payload))
    data[offset:offset + len(raw)] = raw
    gltf["buffers"][b]["uri"] = head + "," + base64.b64encode(bytes(data)).decode()


def _cut(sample: Sample, fraction: float) -> Mutation:
    def mutate(gltf, binary):
        if binary is not None:
            del binary[int(len(binary) * fraction):]
            return None
        head, payload = gltf["buffers"][0]["uri"].split(",", 1)
        data = base64.b64decode(payload)
        gltf["buffers"][0]["uri"] = head + "," + base64.b64encode(
            data[:int(len(data) * fraction)]).decode()
        return None
    return mutate


def _glb_mutations(sample: Sample) -> Iterator[tuple[str, Callable[[bytes], bytes]]]:
    """GLB headers and chunk headers whose lengths lie, and chunks cut short."""
    if not sample.is_glb:
        return
    json_length = struct.unpack_from("<I", sample.data, 12)[0]
    bin_header = 20 + json_length

    def patched(offset: int, value: int) -> Callable[[bytes], bytes]:
        def mutate(data: bytes) -> bytes:
            out = bytearray(data)
            struct.pack_into("<I", out, offset, value % 2**32)
            return bytes(out)
        return mutate

    total = len(sample.data)
    for delta in (-4, -1, 1, 4, 2**31):
        yield f"glb: length {delta:+}", patched(8, total + delta)
    yield "glb: length 0", patched(8, 0)
    for delta in (-4, -1, 1, 4, 2**31):
        yield f"glb: JSON chunk length {delta:+}", patched(12, json_length + delta)
        yield f"glb: BIN chunk length {delta:+}", patched(bin_header, len(sample.binary) + delta)
    yield "glb: BIN chunk type unknown", patched(bin_header + 4, 0x4E4B4E55)
    yield "glb: JSON chunk type BIN", patched(16, CHUNK_BIN)
    for keep in (12, 19, 20 + json_length // 2, bin_header + 4, total - 4):
        yield f"glb: cut at byte {keep}", lambda data, keep=keep: data[:keep]

    def consistent_cut(data: bytes) -> bytes:
        """The BIN chunk shortened by 4 bytes, every length rewritten to agree."""
        out = bytearray(data[:-4])
        struct.pack_into("<I", out, 8, len(out))
        struct.pack_into("<I", out, bin_header, len(sample.binary) - 4)
        return bytes(out)

    yield "glb: BIN chunk 4 bytes short, lengths consistent", consistent_cut


def _cases() -> list[tuple[int, str, Callable]]:
    out = []
    for s, (folder, name, _, stride) in enumerate(FUZZ_SAMPLES):
        sample = Sample(folder, name)
        tree = [*list(_json_mutations(sample))[::stride], *_binary_mutations(sample)]
        for label, mutate in tree:
            out.append((s, label, ("tree", mutate)))
        for label, mutate in _glb_mutations(sample):
            out.append((s, label, ("bytes", mutate)))
    return out


_SAMPLES: dict[int, Sample] = {}
CASES = _cases()


def _mutated(index: int, kind_and_mutation) -> tuple[Sample, bytes]:
    folder, name, _, _ = FUZZ_SAMPLES[index]
    sample = _SAMPLES.setdefault(index, Sample(folder, name))
    kind, mutate = kind_and_mutation
    if kind == "bytes":
        return sample, mutate(sample.data)
    gltf = copy.deepcopy(sample.gltf)
    binary = bytearray(sample.binary) if sample.binary is not None else None
    mutate(gltf, binary)
    return sample, sample.encode(gltf, bytes(binary) if binary is not None else None)


@pytest.mark.parametrize("sample, label, mutation", CASES,
                         ids=[f"{FUZZ_SAMPLES[s][1]}-{label}" for s, label, _ in CASES])
def test_every_command_on_a_mutation(sample, label, mutation, tmp_path: Path, capsys):
    real, data = _mutated(sample, mutation)
    asset = tmp_path / "asset"
    asset.mkdir()
    input_path = asset / real.name
    input_path.write_bytes(data)
    sidecar = tmp_path / "lods.yaml"
    sidecar.write_text(SIDECAR)
    before = snapshot(asset)
    for command in BASE_COMMANDS + FUZZ_SAMPLES[sample][2]:
        out = tmp_path / f"out-{command.replace(' ', '')}"
        args = {"build": ["-i", sidecar, "-o", out], "init": ["-o", out / "a.yaml"],
                "analyze": ["--fps", "5", "-o", out / "a.yaml"]}.get(command, [])
        code, stdout, stderr = run_cli(capsys, *command.split(), input_path, *args)
        where = f"{label}: skellod {command} exit {code}\n{stderr[-1500:]}"
        assert code in SPEC_CODES[command.split()[0]], where
        assert "Traceback" not in stdout + stderr, where
        assert snapshot(asset) == before, f"{where}\nthe input changed"
        assert not leftovers(tmp_path), where
        written = sorted(p.name for p in out.rglob("*")) if out.exists() else []
        if code and not command.startswith("validate"):
            assert "skellod: error: " in stderr, where
            assert written == [], f"{where}\nfailed but wrote {written}"
        elif command == "build":
            stem = input_path.stem
            assert {f"{stem}.skellod.json", f"{stem}.lod0.glb", f"{stem}.lod1.glb"} <= set(written)
    assert input_path.read_bytes() == data


def test_the_mutations_cover_every_kind():
    labels = [label for _, label, _ in CASES]
    for kind in ("without", " = -1", "count 4294967296", "cycle", "two parents", "non-finite",
                 "data: ibm NaN", "data: times inf", "cut to", "glb: length", "glb: BIN chunk",
                 "glb: JSON chunk length", "consistent", "byteStride", "Infinity"):
        assert any(kind in label for label in labels), kind
    assert len(CASES) > 650
