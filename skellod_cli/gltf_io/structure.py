"""Structural checks of a glTF JSON tree, run before any array is made.

Every index is range-checked, every byte range is checked against the real buffer, and the node
graph is walked iteratively (no recursion), so a hostile file fails here with a one-line reason
instead of allocating gigabytes, hanging on a cycle, or crashing deeper in.
"""

from __future__ import annotations

from skellod_cli.errors import InputError
from skellod_cli.gltf_io.accessors import COMPONENTS, DTYPES, element_size

ARRAYS = ("accessors", "animations", "bufferViews", "buffers", "cameras", "images", "materials",
          "meshes", "nodes", "samplers", "scenes", "skins", "textures")
MAX_INDEX = 2**31 - 1


class _Problems:
    """Collected problems; `graph` ones (cycles, two parents) leave the data readable."""

    def __init__(self, file: str):
        self.file = file
        self.items: list[str] = []
        self.graph: list[str] = []

    def add(self, text: str, graph: bool = False) -> None:
        (self.graph if graph else self.items).append(text)

    def raise_any(self, include_graph: bool = True) -> None:
        items = self.items + (self.graph if include_graph else [])
        if items:
            more = len(items) - 1
            suffix = f" (and {more} more problem{'s' if more > 1 else ''})" if more else ""
            raise InputError(items[0] + suffix, self.file)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def check_top(gltf: dict, file: str) -> None:
    """The top-level shape: an `asset` with version 2.x, and each array really an array of objects."""
    p = _Problems(file)
    asset = gltf.get("asset")
    if not isinstance(asset, dict) or not isinstance(asset.get("version"), str):
        p.add("missing asset.version; not a glTF 2.0 file")
    elif not asset["version"].startswith("2."):
        p.add(f"glTF version {asset['version']} is not supported; only 2.x")
    for key in ARRAYS:
        if key in gltf:
            value = gltf[key]
            if not isinstance(value, list):
                p.add(f"'{key}' must be an array")
            elif not all(isinstance(item, dict) for item in value):
                p.add(f"every entry of '{key}' must be an object")
    for i, buf in enumerate(gltf.get("buffers", []) if isinstance(gltf.get("buffers"), list) else []):
        if not isinstance(buf, dict):
            continue
        if not _is_int(buf.get("byteLength")) or not 0 <= buf["byteLength"] <= 2**53:
            p.add(f"buffer {i}: byteLength must be a non-negative integer")
        uri = buf.get("uri")
        if uri is not None and not isinstance(uri, str):
            p.add(f"buffer {i}: uri must be a string")
    p.raise_any()


def check(gltf: dict, buffers: list[bytes], file: str, strict: bool = True) -> list[str]:
    """Check indices, byte ranges and the node graph; raise InputError naming the first problem.

    With `strict` False, problems of the node graph alone (a cycle, a node with two parents, a
    node that is its own child) are returned instead of raised, for `validate` to report.
    """
    p = _Problems(file)
    count = {key: len(gltf.get(key, [])) for key in ARRAYS}

    def ref(value, kind: str, where: str) -> bool:
        if not _is_int(value) or not 0 <= value < count[kind]:
            p.add(f"{where} refers to {kind[:-1]} {value!r}, but there "
                  f"{'is' if count[kind] == 1 else 'are'} {count[kind]}")
            return False
        return True

    views_ok = _check_views(gltf, buffers, p, ref)
    _check_accessors(gltf, p, ref, views_ok)
    _check_meshes(gltf, p, ref)
    _check_nodes(gltf, p, ref, count)
    _check_skins(gltf, p, ref)
    _check_animations(gltf, p, ref)
    for i, scene in enumerate(gltf.get("scenes", [])):
        nodes = scene.get("nodes", [])
        if not isinstance(nodes, list):
            p.add(f"scene {i}: nodes must be an array")
            continue
        for n in nodes:
            ref(n, "nodes", f"scene {i}")
    if "scene" in gltf:
        ref(gltf["scene"], "scenes", "'scene'")
    for i, tex in enumerate(gltf.get("textures", [])):
        if "source" in tex:
            ref(tex["source"], "images", f"texture {i}")
        if "sampler" in tex:
            ref(tex["sampler"], "samplers", f"texture {i}")
    for i, image in enumerate(gltf.get("images", [])):
        if "bufferView" in image:
            ref(image["bufferView"], "bufferViews", f"image {i}")
        elif not isinstance(image.get("uri"), str):
            p.add(f"image {i} has neither a uri nor a bufferView")
    p.raise_any(include_graph=strict)
    return p.graph


def _check_views(gltf, buffers, p, ref) -> list[bool]:
    ok = []
    for i, view in enumerate(gltf.get("bufferViews", [])):
        where = f"buffer view {i}"
        good = ref(view.get("buffer"), "buffers", where)
        offset, length, stride = view.get("byteOffset", 0), view.get("byteLength"), view.get("byteStride")
        if not _is_int(offset) or offset < 0:
            p.add(f"{where}: byteOffset must be a non-negative integer")
            good = False
        if not _is_int(length) or length < 1:
            p.add(f"{where}: byteLength must be a positive integer")
            good = False
        if stride is not None and (not _is_int(stride) or not 4 <= stride <= 252 or stride % 4):
            p.add(f"{where}: byteStride {stride!r} must be a multiple of 4 between 4 and 252")
            good = False
        if good:
            size = len(buffers[view["buffer"]])
            if offset + length > size:
                p.add(f"{where} reads {offset + length - size} bytes past the end of buffer "
                      f"{view['buffer']} ({size} bytes)")
                good = False
        ok.append(good)
    return ok


def _check_accessors(gltf, p, ref, views_ok) -> None:
    views = gltf.get("bufferViews", [])
    for i, acc in enumerate(gltf.get("accessors", [])):
        where = f"accessor {i}"
        ctype, type_, n = acc.get("componentType"), acc.get("type"), acc.get("count")
        if ctype not in DTYPES:
            p.add(f"{where}: componentType {ctype!r} is not a glTF component type")
            continue
        if type_ not in COMPONENTS:
            p.add(f"{where}: type {type_!r} is not a glTF accessor type")
            continue
        if not _is_int(n) or not 1 <= n <= MAX_INDEX:
            p.add(f"{where}: count {n!r} must be a positive integer")
            continue
        offset = acc.get("byteOffset", 0)
        if not _is_int(offset) or offset < 0:
            p.add(f"{where}: byteOffset must be a non-negative integer")
            continue
        size = element_size(ctype, type_)
        if "bufferView" in acc:
            if not ref(acc["bufferView"], "bufferViews", where) or not views_ok[acc["bufferView"]]:
                continue
            view = views[acc["bufferView"]]
            stride = view.get("byteStride") or size
            if stride < size:
                p.add(f"{where}: elements of {size} bytes do not fit buffer view "
                      f"{acc['bufferView']}'s byteStride {stride}")
                continue
            if offset % DTYPES[ctype].itemsize:
                p.add(f"{where}: byteOffset {offset} is not a multiple of its component size")
            end = offset + stride * (n - 1) + size
            if end > view["byteLength"]:
                p.add(f"{where} reads {end - view['byteLength']} bytes past the end of buffer view "
                      f"{acc['bufferView']}")
        elif offset:
            p.add(f"{where}: byteOffset without a bufferView")
        sparse = acc.get("sparse")
        if sparse is not None:
            _check_sparse(sparse, acc, i, views, views_ok, p, ref)


def _check_sparse(sparse, acc, i, views, views_ok, p, ref) -> None:
    where = f"accessor {i} sparse"
    if not isinstance(sparse, dict):
        p.add(f"{where} must be an object")
        return
    n = sparse.get("count")
    if not _is_int(n) or not 1 <= n <= acc["count"]:
        p.add(f"{where}: count {n!r} must be between 1 and the accessor's count {acc['count']}")
        return
    for part, ctype, type_ in (("indices", None, "SCALAR"), ("values", acc["componentType"], acc["type"])):
        block = sparse.get(part)
        if not isinstance(block, dict):
            p.add(f"{where}: missing {part}")
            continue
        if ctype is None:
            ctype = block.get("componentType")
            if ctype not in (5121, 5123, 5125):
                p.add(f"{where} indices: componentType {ctype!r} must be an unsigned integer type")
                continue
        offset = block.get("byteOffset", 0)
        if not _is_int(offset) or offset < 0:
            p.add(f"{where} {part}: byteOffset must be a non-negative integer")
            continue
        if not ref(block.get("bufferView"), "bufferViews", f"{where} {part}") or not views_ok[block["bufferView"]]:
            continue
        view = views[block["bufferView"]]
        end = offset + n * element_size(ctype, type_)
        if end > view["byteLength"]:
            p.add(f"{where} {part} read {end - view['byteLength']} bytes past the end of buffer "
                  f"view {block['bufferView']}")


def _check_meshes(gltf, p, ref) -> None:
    for m, mesh in enumerate(gltf.get("meshes", [])):
        prims = mesh.get("primitives")
        if not isinstance(prims, list) or not prims:
            p.add(f"mesh {m}: primitives must be a non-empty array")
            continue
        for k, prim in enumerate(prims):
            where = f"mesh {m} primitive {k}"
            if not isinstance(prim, dict) or not isinstance(prim.get("attributes"), dict):
                p.add(f"{where}: attributes must be an object")
                continue
            for name, a in prim["attributes"].items():
                ref(a, "accessors", f"{where} attribute {name}")
            if "indices" in prim:
                ref(prim["indices"], "accessors", f"{where} indices")
            if "material" in prim:
                ref(prim["material"], "materials", f"{where}")
            targets = prim.get("targets", [])
            if not isinstance(targets, list) or not all(isinstance(t, dict) for t in targets):
                p.add(f"{where}: targets must be an array of objects")
                continue
            for t, target in enumerate(targets):
                for name, a in target.items():
                    ref(a, "accessors", f"{where} target {t} {name}")


def _check_nodes(gltf, p, ref, count) -> None:
    nodes = gltf.get("nodes", [])
    parent = [-1] * len(nodes)
    for i, node in enumerate(nodes):
        where = f"node {i}"
        for key, kind in (("mesh", "meshes"), ("skin", "skins"), ("camera", "cameras")):
            if key in node:
                ref(node[key], kind, where)
        children = node.get("children", [])
        if not isinstance(children, list):
            p.add(f"{where}: children must be an array")
            continue
        for c in children:
            if not ref(c, "nodes", f"{where} child"):
                continue
            if c == i:
                p.add(f"{where} lists itself as a child", graph=True)
            elif parent[c] != -1:
                p.add(f"node {c} has two parents, nodes {parent[c]} and {i}", graph=True)
            else:
                parent[c] = i
        matrix = node.get("matrix")
        if matrix is not None and (not isinstance(matrix, list) or len(matrix) != 16
                                   or not all(_is_number(x) for x in matrix)):
            p.add(f"{where}: matrix must be 16 numbers")
        for key, n in (("translation", 3), ("rotation", 4), ("scale", 3)):
            value = node.get(key)
            if value is not None and (not isinstance(value, list) or len(value) != n
                                      or not all(_is_number(x) for x in value)):
                p.add(f"{where}: {key} must be {n} numbers")
    # A cycle has no root: walk up from every node with a step limit instead of recursing.
    state = [0] * len(nodes)  # 0 unseen, 1 on the current path, 2 known to reach a root
    for start in range(len(nodes)):
        path, n = [], start
        while n != -1 and state[n] == 0:
            state[n] = 1
            path.append(n)
            n = parent[n]
        if n != -1 and state[n] == 1:
            p.add(f"node hierarchy has a cycle through node {n}", graph=True)
            for k in path:
                state[k] = 2
            break
        for k in path:
            state[k] = 2


def _check_skins(gltf, p, ref) -> None:
    accessors = gltf.get("accessors", [])
    for s, skin in enumerate(gltf.get("skins", [])):
        where = f"skin {s}"
        joints = skin.get("joints")
        if not isinstance(joints, list) or not joints:
            p.add(f"{where}: joints must be a non-empty array")
            continue
        for j in joints:
            ref(j, "nodes", f"{where} joint")
        if "skeleton" in skin:
            ref(skin["skeleton"], "nodes", f"{where} skeleton")
        if "inverseBindMatrices" in skin and ref(skin["inverseBindMatrices"], "accessors", where):
            acc = accessors[skin["inverseBindMatrices"]]
            if acc.get("type") != "MAT4" or acc.get("componentType") != 5126:
                p.add(f"{where}: inverseBindMatrices must be float MAT4")
            elif acc.get("count", 0) < len(joints):
                p.add(f"{where}: {acc.get('count')} inverse bind matrices for {len(joints)} joints")


def _check_animations(gltf, p, ref) -> None:
    for a, anim in enumerate(gltf.get("animations", [])):
        samplers = anim.get("samplers", [])
        channels = anim.get("channels", [])
        if not isinstance(samplers, list) or not isinstance(channels, list):
            p.add(f"animation {a}: samplers and channels must be arrays")
            continue
        for s, sampler in enumerate(samplers):
            if not isinstance(sampler, dict):
                p.add(f"animation {a} sampler {s} must be an object")
                continue
            ref(sampler.get("input"), "accessors", f"animation {a} sampler {s} input")
            ref(sampler.get("output"), "accessors", f"animation {a} sampler {s} output")
            if sampler.get("interpolation", "LINEAR") not in ("LINEAR", "STEP", "CUBICSPLINE"):
                p.add(f"animation {a} sampler {s}: unknown interpolation "
                      f"{sampler.get('interpolation')!r}")
        for c, channel in enumerate(channels):
            where = f"animation {a} channel {c}"
            if not isinstance(channel, dict) or not isinstance(channel.get("target"), dict):
                p.add(f"{where}: target must be an object")
                continue
            if not _is_int(channel.get("sampler")) or not 0 <= channel["sampler"] < len(samplers):
                p.add(f"{where} refers to sampler {channel.get('sampler')!r}, but the animation "
                      f"has {len(samplers)}")
            target = channel["target"]
            if "node" in target:
                ref(target["node"], "nodes", where)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)
