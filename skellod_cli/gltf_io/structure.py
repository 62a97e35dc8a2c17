"""Structural checks of a glTF JSON tree, run before any array is made.

Every index is range-checked, every byte range is checked against the real buffer, the format
of every accessor that skellod decodes is checked against its use, and the node graph is
walked iteratively (no recursion), so a hostile file fails here with a one-line reason instead
of allocating gigabytes, hanging on a cycle, or crashing deeper in. After `check` passes, code
may index the tree without type checks: arrays are lists of objects, indices are in range.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from skellod_cli.components import BYTE, DTYPES, FLOAT, SHORT
from skellod_cli.components import UNSIGNED_BYTE as UBYTE
from skellod_cli.components import UNSIGNED_INT as UINT
from skellod_cli.components import UNSIGNED_SHORT as USHORT
from skellod_cli.errors import InputError
from skellod_cli.gltf_io.accessors import COMPONENTS, element_size, span

ARRAYS = ("accessors", "animations", "bufferViews", "buffers", "cameras", "images", "materials",
          "meshes", "nodes", "samplers", "scenes", "skins", "textures")
MAX_INDEX = 2**31 - 1
MAX_BYTES = 2**53  # beyond any file; keeps every offset sum an exact integer

# Component types a vertex attribute may have (KHR_mesh_quantization widens POSITION etc.).
QUANTIZED = (FLOAT, BYTE, UBYTE, SHORT, USHORT)
# (allowed types, allowed component types, must the integers be normalized)
ATTRIBUTE_FORMATS = {
    "POSITION": (("VEC3",), QUANTIZED, False),
    "NORMAL": (("VEC3",), (FLOAT, BYTE, SHORT), False),
    "TANGENT": (("VEC4",), (FLOAT, BYTE, SHORT), False),
    "JOINTS": (("VEC4",), (UBYTE, USHORT), False),
    "WEIGHTS": (("VEC4",), (FLOAT, UBYTE, USHORT), True),
}
TARGET_FORMATS = {
    "POSITION": (("VEC3",), QUANTIZED, False),
    "NORMAL": (("VEC3",), (FLOAT, BYTE, SHORT), False),
    "TANGENT": (("VEC3",), (FLOAT, BYTE, SHORT), False),
}
# Animation output types per target path; rotations and weights may be normalized integers.
PATH_TYPES = {"translation": "VEC3", "rotation": "VEC4", "scale": "VEC3", "weights": "SCALAR"}
TEXTURE_SLOTS = ("baseColorTexture", "metallicRoughnessTexture")
MATERIAL_TEXTURES = ("normalTexture", "occlusionTexture", "emissiveTexture")
INTERPOLATIONS = ("LINEAR", "STEP", "CUBICSPLINE")
DRACO = "KHR_draco_mesh_compression"
MESHOPT = ("EXT_meshopt_compression", "KHR_meshopt_compression")
# Deeper JSON is refused: nothing in glTF nests this deep, and copying or printing a tree
# that does would overflow Python's stack.
MAX_DEPTH = 64


class MissingBuffer(bytes):
    """A buffer declared without data, such as a meshopt fallback buffer: zero bytes here.

    Buffer views into it are checked against the declared `byteLength`, and accessors on them
    cannot be decoded (`Layout.no_data`).
    """


@dataclass
class Layout:
    """What the checks learned about the data, for decoding accessors safely.

    no_data       accessors whose bytes are not available (compressed, or a fallback buffer)
    index_limit   accessor used as indices -> the smallest vertex count it indexes into
    finite        float accessors whose values must be finite (geometry, matrices, key times)
    notes         facts worth reporting that do not stop reading (joints outside every scene)
    unknown_type  accessors of a type glTF does not define (maybe an extension's): valid while
                  nothing uses them, and never decoded
    """

    no_data: set[int] = field(default_factory=set)
    unknown_type: set[int] = field(default_factory=set)
    index_limit: dict[int, int] = field(default_factory=dict)
    finite: set[int] = field(default_factory=set)
    notes: list[str] = field(default_factory=list)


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


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _size(v, low: int = 0) -> bool:
    """A byte count or offset: an integer in [low, 2**53]."""
    return _is_int(v) and low <= v <= MAX_BYTES


def entries(gltf: dict, key: str) -> list:
    """`gltf[key]` where it is an array, else an empty one."""
    value = gltf.get(key, [])
    return value if isinstance(value, list) else []


def _ext(obj: dict, name: str):
    """Extension `name` of a checked object, or None."""
    ext = obj.get("extensions")
    return ext.get(name) if isinstance(ext, dict) else None


def check_tree(gltf: dict, file: str) -> None:
    """Nesting depth, no null property, and every `extensions` of a glTF object an object.

    `extras` and the payload of each extension are free-form JSON, so only their depth is
    checked. Iterative, so a file nested a million levels deep fails here instead of in the
    stack.
    """
    # each entry keeps (parent's place, key), so a message can name the path without building
    # a string for every value
    stack = [(gltf, 1, False, None)]
    while stack:
        value, depth, free, place = stack.pop()
        if depth > MAX_DEPTH:
            raise InputError(f"JSON is nested more than {MAX_DEPTH} levels deep", file)
        if isinstance(value, dict):
            for key, item in value.items():
                if key == "extensions" and not free:
                    if not isinstance(item, dict):
                        raise InputError(f"'extensions' must be an object, not {_show(item)}",
                                         file)
                    stack.extend((payload, depth + 2, True, None) for payload in item.values()
                                 if isinstance(payload, (dict, list)))
                elif isinstance(item, (dict, list)):
                    stack.append((item, depth + 1, free or key == "extras", (place, key)))
                elif item is None and not free and key != "extras":
                    # no glTF property may be null; code reading `key in obj` would see one
                    raise InputError(f"{_pointer((place, key))} is null; glTF properties cannot "
                                     "be null", file)
        else:
            for i, item in enumerate(value):
                if isinstance(item, (dict, list)):
                    stack.append((item, depth + 1, free, (place, i)))


def _pointer(place) -> str:
    """A JSON pointer ('/accessors/0/sparse') from nested (parent, key) pairs."""
    keys = []
    while place is not None:
        place, key = place
        keys.append(_show(key).strip("'") if isinstance(key, str) else str(key))
    return "/" + "/".join(reversed(keys))


def check_top(gltf: dict, file: str) -> None:
    """The top-level shape: an `asset` with version 2.x, and each array really an array of objects."""
    check_tree(gltf, file)
    p = _Problems(file)
    asset = gltf.get("asset")
    if not isinstance(asset, dict) or not isinstance(asset.get("version"), str):
        p.add("missing asset.version; not a glTF 2.0 file")
    elif not asset["version"].startswith("2."):
        p.add(f"glTF version {asset['version'][:20]} is not supported; only 2.x")
    for key in ARRAYS:
        if key in gltf:
            value = gltf[key]
            if not isinstance(value, list):
                p.add(f"'{key}' must be an array")
            elif not all(isinstance(item, dict) for item in value):
                p.add(f"every entry of '{key}' must be an object")
    for key in ("extensionsUsed", "extensionsRequired"):
        value = gltf.get(key, [])
        if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
            p.add(f"'{key}' must be an array of names")
    for i, buf in enumerate(entries(gltf, "buffers")):
        if not isinstance(buf, dict):
            continue
        if not _size(buf.get("byteLength")):
            p.add(f"buffer {i}: byteLength {_show(buf.get('byteLength'))} must be an integer "
                  "from 0 to 2^53")
        uri = buf.get("uri")
        if uri is not None and not isinstance(uri, str):
            p.add(f"buffer {i}: uri must be a string")
    for i, image in enumerate(entries(gltf, "images")):
        if isinstance(image, dict) and "uri" in image and not isinstance(image["uri"], str):
            p.add(f"image {i}: uri must be a string")
    p.raise_any()


def check(gltf: dict, buffers: list[bytes], file: str, strict: bool = True) -> list[str]:
    """Check indices, byte ranges, formats and the node graph; raise InputError naming the first.

    With `strict` False, problems of the node graph alone (a cycle, a node with two parents, a
    node that is its own child) are returned instead of raised, for `validate` to report.
    """
    return check_all(gltf, buffers, file, strict)[0]


def check_all(gltf: dict, buffers: list[bytes], file: str, strict: bool = True,
              raise_problems: bool = True) -> tuple[list[str], Layout]:
    """`check`, also returning the Layout the reader keeps for decoding.

    With `raise_problems` False nothing is raised: the Layout of a tree checked by other means
    (a Document built by hand, a tree patched after its check).
    """
    p = _Problems(file)
    layout = Layout()
    count = {key: len(entries(gltf, key)) for key in ARRAYS}

    def ref(value, kind: str, where: str) -> bool:
        if not _is_int(value) or not 0 <= value < count[kind]:
            n, thing = count[kind], kind[:-1].replace('meshe', 'mesh')
            if _is_int(value) and value >= 0:
                p.add(f"{where} refers to {thing} {_show(value)}, but there "
                      f"{'is' if n == 1 else 'are'} {n}")
            else:
                p.add(f"{where} refers to {thing} {_show(value)}, which is not an index (a "
                      "non-negative integer)")
            return False
        return True

    views_ok, view_no_data = _check_views(gltf, buffers, p, ref)
    accessors_ok = _check_accessors(gltf, p, ref, views_ok, view_no_data, layout)
    _check_meshes(gltf, p, ref, accessors_ok, layout)
    parent = _check_nodes(gltf, p, ref, accessors_ok)
    _check_skins(gltf, p, ref, accessors_ok, layout)
    _check_animations(gltf, p, ref, accessors_ok, layout)
    for i, scene in enumerate(entries(gltf, "scenes")):
        nodes = scene.get("nodes", [])
        if not isinstance(nodes, list):
            p.add(f"scene {i}: nodes must be an array")
            continue
        for n in nodes:
            ref(n, "nodes", f"scene {i}")
    if "scene" in gltf:
        ref(gltf["scene"], "scenes", "'scene'")
    for i, tex in enumerate(entries(gltf, "textures")):
        if "source" in tex:
            ref(tex["source"], "images", f"texture {i}")
        if "sampler" in tex:
            ref(tex["sampler"], "samplers", f"texture {i}")
    for i, image in enumerate(entries(gltf, "images")):
        if "bufferView" in image:
            ref(image["bufferView"], "bufferViews", f"image {i}")
        elif not isinstance(image.get("uri"), str):
            p.add(f"image {i} has neither a uri nor a bufferView")
    _check_materials(gltf, p, ref)
    if layout.unknown_type and not p.items:
        used = {holder[key] for holder, key in accessor_refs(gltf)}
        for i in sorted(layout.unknown_type & used):
            p.add(f"accessor {i}: type {_show(gltf['accessors'][i]['type'])} is not a glTF "
                  "accessor type")
    if raise_problems:
        p.raise_any(include_graph=strict)
    if not p.graph and not p.items:
        layout.notes += _joints_outside_scenes(gltf, parent)
    return p.graph, layout


def _show(value) -> str:
    """A JSON value for a message, cut short: hostile files put megabytes where a number goes."""
    if isinstance(value, list):
        return f"an array of {len(value)}"
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, str) and len(value) > 40:
        value = value[:37] + "..."
    if _is_int(value) and value.bit_length() > 64:
        return "a number beyond 64 bits"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _check_views(gltf, buffers, p, ref) -> tuple[list[bool], list[bool]]:
    ok, no_data = [], []
    buffer_list = entries(gltf, "buffers")
    for i, view in enumerate(entries(gltf, "bufferViews")):
        where = f"buffer view {i}"
        good = ref(view.get("buffer"), "buffers", where)
        offset, length, stride = view.get("byteOffset", 0), view.get("byteLength"), view.get("byteStride")
        if not _size(offset):
            p.add(f"{where}: byteOffset {_show(offset)} must be an integer from 0 to 2^53")
            good = False
        if not _size(length, 1):
            p.add(f"{where}: byteLength {_show(length)} must be an integer from 1 to 2^53")
            good = False
        if stride is not None and (not _is_int(stride) or not 4 <= stride <= 252 or stride % 4):
            p.add(f"{where}: byteStride {_show(stride)} must be a multiple of 4 between 4 and 252")
            good = False
        missing = False
        if good:
            b = view["buffer"]
            missing = isinstance(buffers[b], MissingBuffer)
            size = buffer_list[b]["byteLength"] if missing else len(buffers[b])
            if offset + length > size:
                p.add(f"{where} reads {offset + length - size} bytes past the end of buffer "
                      f"{b} ({size} bytes)")
                good = False
        for name in MESHOPT:
            if _ext(view, name) is not None:
                good &= _check_meshopt(_ext(view, name), f"{where} {name}", gltf, buffers, p, ref)
        ok.append(good)
        no_data.append(missing)
    return ok, no_data


def _check_meshopt(ext, where, gltf, buffers, p, ref) -> bool:
    """The compressed range of a meshopt buffer view must lie inside a buffer with data."""
    if not isinstance(ext, dict):
        p.add(f"{where} must be an object")
        return False
    if not ref(ext.get("buffer"), "buffers", where):
        return False
    offset, length = ext.get("byteOffset", 0), ext.get("byteLength")
    if not _size(offset) or not _size(length, 1):
        p.add(f"{where}: byteOffset and byteLength must be non-negative integers")
        return False
    for key in ("byteStride", "count"):
        if not _size(ext.get(key), 1):
            p.add(f"{where}: {key} {_show(ext.get(key))} must be a positive integer")
            return False
    data = buffers[ext["buffer"]]
    if not isinstance(data, MissingBuffer) and offset + length > len(data):
        p.add(f"{where} reads {offset + length - len(data)} bytes past the end of buffer "
              f"{ext['buffer']}")
        return False
    return True


def _check_accessors(gltf, p, ref, views_ok, view_no_data, layout) -> list[bool]:
    views = entries(gltf, "bufferViews")
    ok = []
    for i, acc in enumerate(entries(gltf, "accessors")):
        good = _check_accessor(i, acc, views, views_ok, view_no_data, p, ref, layout)
        ok.append(good)
    return ok


def _check_accessor(i, acc, views, views_ok, view_no_data, p, ref, layout) -> bool:
    where = f"accessor {i}"
    ctype, type_, n = acc.get("componentType"), acc.get("type"), acc.get("count")
    if not _is_int(ctype) or ctype not in DTYPES:
        p.add(f"{where}: componentType {_show(ctype)} is not a glTF component type")
        return False
    if isinstance(type_, str) and type_ not in COMPONENTS:
        layout.unknown_type.add(i)  # the validator warns; only a use of it is an error
        layout.no_data.add(i)
        return False
    if not isinstance(type_, str):
        p.add(f"{where}: type {_show(type_)} is not a glTF accessor type")
        return False
    if not _is_int(n) or not 1 <= n <= MAX_INDEX:
        p.add(f"{where}: count {_show(n)} must be a positive integer below 2^31")
        return False
    normalized = acc.get("normalized", False)
    if not isinstance(normalized, bool):
        p.add(f"{where}: normalized must be true or false")
        return False
    if normalized and ctype in (FLOAT, UINT):
        p.add(f"{where}: a {'float' if ctype == FLOAT else 'uint32'} accessor cannot be normalized")
        return False
    offset = acc.get("byteOffset", 0)
    if not _size(offset):
        p.add(f"{where}: byteOffset {_show(offset)} must be an integer from 0 to 2^53")
        return False
    size = element_size(ctype, type_)
    good = True
    if "bufferView" in acc:
        b = acc["bufferView"]
        if not ref(b, "bufferViews", where) or not views_ok[b]:
            return False
        view = views[b]
        stride = view.get("byteStride") or size
        if stride < size:
            p.add(f"{where}: elements of {size} bytes do not fit buffer view {b}'s byteStride "
                  f"{stride}")
            return False
        end = offset + span(ctype, type_, n, stride)
        if end > view["byteLength"]:
            p.add(f"{where} reads {end - view['byteLength']} bytes past the end of buffer view {b}")
            good = False
        if view_no_data[b]:
            layout.no_data.add(i)
    elif offset:
        p.add(f"{where}: byteOffset without a bufferView")
        good = False
    sparse = acc.get("sparse")
    if sparse is not None:
        good &= _check_sparse(sparse, acc, i, views, views_ok, view_no_data, p, ref, layout)
    return good


def _check_sparse(sparse, acc, i, views, views_ok, view_no_data, p, ref, layout) -> bool:
    where = f"accessor {i} sparse"
    if not isinstance(sparse, dict):
        p.add(f"{where} must be an object")
        return False
    n = sparse.get("count")
    if not _is_int(n) or not 1 <= n <= acc["count"]:
        p.add(f"{where}: count {_show(n)} must be between 1 and the accessor's count {acc['count']}")
        return False
    good = True
    for part, ctype, type_ in (("indices", None, "SCALAR"), ("values", acc["componentType"], acc["type"])):
        block = sparse.get(part)
        if not isinstance(block, dict):
            p.add(f"{where}: missing {part}")
            good = False
            continue
        if ctype is None:
            ctype = block.get("componentType")
            if not _is_int(ctype) or ctype not in (UBYTE, USHORT, UINT):
                p.add(f"{where} indices: componentType {_show(ctype)} must be an unsigned integer "
                      "type")
                good = False
                continue
        offset = block.get("byteOffset", 0)
        if not _size(offset):
            p.add(f"{where} {part}: byteOffset must be a non-negative integer")
            good = False
            continue
        b = block.get("bufferView")
        if not ref(b, "bufferViews", f"{where} {part}") or not views_ok[b]:
            good = False
            continue
        view = views[b]
        end = offset + span(ctype, type_, n)
        if end > view["byteLength"]:
            p.add(f"{where} {part} read {end - view['byteLength']} bytes past the end of buffer "
                  f"view {b}")
            good = False
        if view_no_data[b]:
            layout.no_data.add(i)
    return good


def format_problem(acc: dict, rule: tuple, what: str) -> str | None:
    """Why accessor `acc` cannot hold `what` (a vertex attribute, indices...), or None."""
    types, ctypes, normalized = rule
    if acc["type"] not in types:
        return f"{what} must be {' or '.join(types)}, not {acc['type']}"
    if acc["componentType"] not in ctypes:
        return f"{what} cannot have componentType {acc['componentType']}"
    if normalized and acc["componentType"] != FLOAT and not acc.get("normalized", False):
        return f"{what} integers must be normalized"
    return None


def _semantic(name: str) -> str:
    base, _, index = name.partition("_")
    return base if base in ("JOINTS", "WEIGHTS") and index.isdigit() else name


def set_gaps(attrs: dict) -> list[str]:
    """"JOINTS" and "WEIGHTS" where a primitive's sets of that kind are not numbered 0, 1, ...
    without a gap, as glTF requires; the glTF-Validator then ignores every set of the kind."""
    out = []
    for kind in ("JOINTS", "WEIGHTS"):
        sets = [int(i) for base, _, i in (name.partition("_") for name in attrs)
                if base == kind and i.isdigit()]
        if sets and max(sets) + 1 != len(sets):
            out.append(kind)
    return out


def _check_meshes(gltf, p, ref, accessors_ok, layout) -> None:
    accessors = entries(gltf, "accessors")

    def usable(a, where) -> bool:
        return ref(a, "accessors", where) and accessors_ok[a]

    for m, mesh in enumerate(entries(gltf, "meshes")):
        prims = mesh.get("primitives")
        if not isinstance(prims, list) or not prims:
            p.add(f"mesh {m}: primitives must be a non-empty array")
            continue
        if "weights" in mesh and not _numbers(mesh["weights"]):
            p.add(f"mesh {m}: weights must be an array of numbers")
        for k, prim in enumerate(prims):
            where = f"mesh {m} primitive {k}"
            if not isinstance(prim, dict) or not isinstance(prim.get("attributes"), dict):
                p.add(f"{where}: attributes must be an object")
                continue
            mode = prim.get("mode", 4)
            if not _is_int(mode) or not 0 <= mode <= 6:
                p.add(f"{where}: mode {_show(mode)} is not a glTF primitive mode")
            counts = set()
            draco = _draco(prim, where, p, ref)
            for name, a in prim["attributes"].items():
                if not usable(a, f"{where} attribute {name}"):
                    continue
                acc = accessors[a]
                rule = ATTRIBUTE_FORMATS.get(_semantic(name))
                problem = rule and format_problem(acc, rule, f"{where} attribute {name}")
                if problem:
                    p.add(problem)
                counts.add(acc["count"])
                if name in ("POSITION", "NORMAL", "TANGENT") and acc["componentType"] == FLOAT:
                    layout.finite.add(a)
                if draco and "bufferView" not in acc and "sparse" not in acc:
                    layout.no_data.add(a)
            joints = sum(1 for name in prim["attributes"] if _semantic(name) == "JOINTS")
            weights = sum(1 for name in prim["attributes"] if _semantic(name) == "WEIGHTS")
            if joints != weights:
                p.add(f"{where}: {joints} JOINTS attribute(s) but {weights} WEIGHTS")
            for kind in set_gaps(prim["attributes"]):
                p.add(f"{where}: its {kind}_n sets are not numbered 0, 1, ... without a gap, as "
                      "glTF requires")
            if "indices" in prim and usable(prim["indices"], f"{where} indices"):
                a = prim["indices"]
                acc = accessors[a]
                if (acc["type"] != "SCALAR" or acc["componentType"] not in (UBYTE, USHORT, UINT)
                        or acc.get("normalized")):
                    p.add(f"{where} indices must be unsigned integer scalars")
                elif counts:
                    layout.index_limit[a] = min(layout.index_limit.get(a, MAX_INDEX), min(counts))
                if draco and "bufferView" not in acc:
                    layout.no_data.add(a)
            if "material" in prim:
                ref(prim["material"], "materials", where)
            targets = prim.get("targets", [])
            if not isinstance(targets, list) or not all(isinstance(t, dict) for t in targets):
                p.add(f"{where}: targets must be an array of objects")
                continue
            for t, target in enumerate(targets):
                for name, a in target.items():
                    if not usable(a, f"{where} target {t} {name}"):
                        continue
                    acc = accessors[a]
                    rule = TARGET_FORMATS.get(name)
                    problem = rule and format_problem(acc, rule, f"{where} target {t} {name}")
                    if problem:
                        p.add(problem)
                    counts.add(acc["count"])
                    if rule and acc["componentType"] == FLOAT:
                        layout.finite.add(a)
            if len(counts) > 1:
                p.add(f"{where}: its attributes have different counts ({', '.join(map(str, sorted(counts)))})")


def _draco(prim: dict, where: str, p, ref) -> bool:
    """Whether the primitive is Draco-compressed; its extension object is checked."""
    ext = _ext(prim, DRACO)
    if ext is None:
        return False
    if (not isinstance(ext, dict) or not isinstance(ext.get("attributes"), dict)
            or not all(_is_int(v) for v in ext["attributes"].values())):
        p.add(f"{where}: {DRACO} needs a bufferView and integer attribute ids")
        return True
    ref(ext.get("bufferView"), "bufferViews", f"{where} {DRACO}")
    return True


def _numbers(value, length: int | None = None) -> bool:
    return (isinstance(value, list) and (length is None or len(value) == length)
            and all(_is_number(x) for x in value))


def _check_nodes(gltf, p, ref, accessors_ok) -> list[int]:
    """Node checks; returns each node's parent (-1 for roots, the first parent where two)."""
    nodes = entries(gltf, "nodes")
    parent = [-1] * len(nodes)
    for i, node in enumerate(nodes):
        where = f"node {i}"
        for key, kind in (("mesh", "meshes"), ("skin", "skins"), ("camera", "cameras")):
            if key in node:
                ref(node[key], kind, where)
        matrix = node.get("matrix")
        if matrix is not None and not _numbers(matrix, 16):
            p.add(f"{where}: matrix must be 16 numbers")
        for key, n in (("translation", 3), ("rotation", 4), ("scale", 3)):
            if key in node and not _numbers(node[key], n):
                p.add(f"{where}: {key} must be {n} numbers")
        if "weights" in node and not _numbers(node["weights"]):
            p.add(f"{where}: weights must be an array of numbers")
        inst = _ext(node, "EXT_mesh_gpu_instancing")
        if inst is not None:
            attrs = inst.get("attributes") if isinstance(inst, dict) else None
            if not isinstance(attrs, dict):
                p.add(f"{where}: EXT_mesh_gpu_instancing needs attributes")
            else:
                for name, a in attrs.items():
                    ref(a, "accessors", f"{where} instancing attribute {name}")
        children = node.get("children", [])
        if not isinstance(children, list):
            p.add(f"{where}: children must be an array")
            continue
        for c in children:
            if not ref(c, "nodes", f"{where} child"):
                continue
            if c == i:
                p.add(f"{where} lists itself as a child", graph=True)
            elif parent[c] == i:
                p.add(f"{where} lists node {c} twice as a child", graph=True)
            elif parent[c] != -1:
                p.add(f"node {c} has two parents, nodes {parent[c]} and {i}", graph=True)
            else:
                parent[c] = i
    loops = cycles(parent)
    if loops:
        p.add(f"node hierarchy has a cycle through node {loops[0][0]}", graph=True)
    return parent


def cycles(parent: list[int]) -> list[list[int]]:
    """Every cycle of a parent array, each as its nodes in child -> parent order: the last
    node's parent is the first. Iterative (walk up from every node, marking what is known), so a
    cycle of any length is found without recursion; `parent` itself is left as it is."""
    parent = list(parent)
    state = [0] * len(parent)  # 0 unseen, 1 on the current path, 2 known to reach a root
    found = []
    for start in range(len(parent)):
        path, n = [], start
        while n != -1 and state[n] == 0:
            state[n] = 1
            path.append(n)
            n = parent[n]
        if n != -1 and state[n] == 1:
            loop = path[path.index(n):]
            found.append(loop)
            parent[loop[-1]] = -1  # broken here, so the rest of the walk sees a tree
        for k in path:
            state[k] = 2
    return found


def _check_skins(gltf, p, ref, accessors_ok, layout) -> None:
    accessors = entries(gltf, "accessors")
    for s, skin in enumerate(entries(gltf, "skins")):
        where = f"skin {s}"
        joints = skin.get("joints")
        if not isinstance(joints, list) or not joints:
            p.add(f"{where}: joints must be a non-empty array")
            continue
        seen = set()
        for j in joints:
            if ref(j, "nodes", f"{where} joint"):
                if j in seen:
                    p.add(f"{where} lists node {j} twice in its joints")
                seen.add(j)
        if "skeleton" in skin:
            ref(skin["skeleton"], "nodes", f"{where} skeleton")
        ibm = skin.get("inverseBindMatrices")
        if ibm is not None and ref(ibm, "accessors", f"{where} inverseBindMatrices") and accessors_ok[ibm]:
            acc = accessors[ibm]
            if acc["type"] != "MAT4" or acc["componentType"] != FLOAT:
                p.add(f"{where}: inverseBindMatrices must be float MAT4")
            elif acc["count"] < len(joints):
                p.add(f"{where}: {acc['count']} inverse bind matrices for {len(joints)} joints")
            else:
                layout.finite.add(ibm)


def _check_animations(gltf, p, ref, accessors_ok, layout) -> None:
    accessors = entries(gltf, "accessors")
    for a, anim in enumerate(entries(gltf, "animations")):
        samplers = anim.get("samplers", [])
        channels = anim.get("channels", [])
        if not isinstance(samplers, list) or not isinstance(channels, list):
            p.add(f"animation {a}: samplers and channels must be arrays")
            continue
        good = []
        for s, sampler in enumerate(samplers):
            where = f"animation {a} sampler {s}"
            if not isinstance(sampler, dict):
                p.add(f"{where} must be an object")
                good.append(False)
                continue
            ok = True
            for key in ("input", "output"):
                a_ = sampler.get(key)
                if key not in sampler:
                    p.add(f"{where} has no {key}")
                    ok = False
                else:
                    ok &= ref(a_, "accessors", f"{where} {key}") and accessors_ok[a_]
            interpolation = sampler.get("interpolation", "LINEAR")
            if interpolation not in INTERPOLATIONS:
                p.add(f"{where}: unknown interpolation {_show(interpolation)}")
                ok = False
            if ok:
                keys = accessors[sampler["input"]]
                if keys["type"] != "SCALAR" or keys["componentType"] != FLOAT:
                    p.add(f"{where}: input (key times) must be float scalars")
                    ok = False
                else:
                    layout.finite.add(sampler["input"])
                if accessors[sampler["output"]]["componentType"] == FLOAT:
                    layout.finite.add(sampler["output"])
            good.append(ok)
        for c, channel in enumerate(channels):
            where = f"animation {a} channel {c}"
            if isinstance(channel, dict) and "target" not in channel:
                p.add(f"{where} has no target")
                continue
            if not isinstance(channel, dict) or not isinstance(channel.get("target"), dict):
                p.add(f"{where}: target must be an object")
                continue
            s = channel.get("sampler")
            if "sampler" not in channel:
                p.add(f"{where} has no sampler")
                continue
            if not _is_int(s) or not 0 <= s < len(samplers):
                p.add(f"{where} refers to sampler {_show(s)}, but the animation has "
                      f"{len(samplers)}")
                continue
            target = channel["target"]
            path = target.get("path")
            if "path" not in target:
                p.add(f"{where}: its target has no path")
                continue
            if not isinstance(path, str):
                p.add(f"{where}: target path must be a name")
                continue
            if "node" in target and not ref(target["node"], "nodes", where):
                continue
            # Only node paths are checked: KHR_animation_pointer may animate other types.
            if path in PATH_TYPES and good[s]:
                sampler = samplers[s]
                out = accessors[sampler["output"]]
                if out["componentType"] != FLOAT and not out.get("normalized", False):
                    p.add(f"{where}: {path} output must be float or normalized integers")
                elif out["type"] != PATH_TYPES[path]:
                    p.add(f"{where}: {path} output must be {PATH_TYPES[path]}, not {out['type']}")
                elif path != "weights":
                    per_key = 3 if sampler.get("interpolation") == "CUBICSPLINE" else 1
                    keys = accessors[sampler["input"]]["count"]
                    if out["count"] < keys * per_key:
                        p.add(f"{where}: {out['count']} {path} values for {keys} key times"
                              f"{' (times 3 for CUBICSPLINE)' if per_key == 3 else ''}")


def _check_materials(gltf, p, ref) -> None:
    for i, material in enumerate(entries(gltf, "materials")):
        slots = [(key, material.get(key)) for key in MATERIAL_TEXTURES]
        pbr = material.get("pbrMetallicRoughness")
        if isinstance(pbr, dict):
            slots += [(key, pbr.get(key)) for key in TEXTURE_SLOTS]
        elif pbr is not None:
            p.add(f"material {i}: pbrMetallicRoughness must be an object")
        for key, info in slots:
            if info is None:
                continue
            if not isinstance(info, dict):
                p.add(f"material {i}: {key} must be an object")
            else:
                ref(info.get("index"), "textures", f"material {i} {key}")


def _joints_outside_scenes(gltf: dict, parent: list[int]) -> list[str]:
    """Skins with joints that no scene shows: valid data, but an engine never poses them."""
    scenes = entries(gltf, "scenes")
    skins = entries(gltf, "skins")
    if not scenes or not skins:
        return []
    nodes = entries(gltf, "nodes")
    shown = [False] * len(nodes)
    stack = [n for scene in scenes for n in scene.get("nodes", [])]
    while stack:  # iterative: the hierarchy is a checked forest, but deep
        n = stack.pop()
        if shown[n]:
            continue
        shown[n] = True
        stack.extend(nodes[n].get("children", []))
    notes = []
    for s, skin in enumerate(skins):
        outside = [j for j in skin["joints"] if not shown[j]]
        if outside:
            listed = ", ".join(map(str, outside[:5])) + (" ..." if len(outside) > 5 else "")
            notes.append(f"skin {s}: {len(outside)} joint(s) are in no scene (node {listed})")
    return notes


def accessor_refs(gltf: dict):
    """Every place that names an accessor, as (container, key) pairs, so one remap reaches all."""
    for mesh in gltf.get("meshes", []):
        for prim in mesh.get("primitives", []):
            attrs = prim.get("attributes", {})
            for name in attrs:
                yield attrs, name
            if "indices" in prim:
                yield prim, "indices"
            for target in prim.get("targets", []):
                for name in target:
                    yield target, name
    for skin in gltf.get("skins", []):
        if "inverseBindMatrices" in skin:
            yield skin, "inverseBindMatrices"
    for anim in gltf.get("animations", []):
        for sampler in anim.get("samplers", []):
            yield sampler, "input"
            yield sampler, "output"
    for node in gltf.get("nodes", []):
        inst = node.get("extensions", {}).get("EXT_mesh_gpu_instancing", {}).get("attributes", {})
        for name in inst:
            yield inst, name
