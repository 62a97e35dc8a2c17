"""Reading a file for `validate`: the reader's own steps, with the problems that are rules here
patched out so every other rule can still run."""

from __future__ import annotations

import copy
from pathlib import Path

from skellod_cli.components import FLOAT
from skellod_cli.errors import InputError, SkellodError
from skellod_cli.gltf_io import Document, structure
from skellod_cli.gltf_io import read as read_document
from skellod_cli.rules import Problem
from skellod_cli.rules import animation as animation_rules
from skellod_cli.rules import influences as influence_rules
from skellod_cli.rules import views as view_rules
from skellod_cli.rules.names import (
    anim_text,
    is_index,
    node_text,
    not_index,
    not_index_code,
    past,
    ptr,
    show,
    skin_text,
)
from skellod_cli.rules.skins import ibm_format_ok


def read(path: Path, resource_root: Path | None
         ) -> tuple[Document, dict, list[Problem], list[InputError]]:
    """The document, the glTF JSON the rules check, the problem of each dangling reference
    patched out of it, and the buffers that could not be read.

    The reader rejects some problems that are rules here: too few inverse bind matrices or
    ones that are not float MAT4, a skin without joints, a channel target past the node
    array, a joint listed twice, malformed JOINTS_n/WEIGHTS_n or ones numbered with a gap,
    accessors misplaced in their buffer views, a channel or sampler without a property or naming
    nothing, an unknown interpolation; and some that no rule here reads (other vertex attributes
    of a bad format or count).
    On failure the file is read once more with those patched, and with each buffer that cannot
    be read (no file, a broken data URI) left without data: the file stays unreadable, but the
    rules that need no data still report, as the Khronos validator does. Any other problem
    keeps the reader's own error.
    """
    try:
        doc = read_document(path, resource_root, strict=False, allow_compressed=True)
        return doc, doc.json, [], []
    except InputError as exc:
        first = exc
    except (TypeError, ValueError, KeyError, IndexError, AttributeError, RecursionError) as exc:
        # A JSON shape the structure check does not expect (e.g. a list where a number belongs):
        # the file is malformed either way, and one file must not end the report of the others.
        raise InputError(f"malformed glTF JSON ({type(exc).__name__}: {exc})", path.name,
                         hint="run the Khronos glTF-Validator for the details") from None
    try:
        patched = _read_patched(path, resource_root)
    except (SkellodError, OSError, ValueError, KeyError, TypeError, IndexError, AttributeError):
        patched = None
    if patched is None:
        raise first
    return patched


def json_only(path: Path) -> dict | None:
    """The file's glTF JSON object, or None when even that cannot be read."""
    try:
        gltf = _parse(path)[0]
    except (SkellodError, OSError, ValueError):
        return None
    return gltf if isinstance(gltf, dict) else None


def _parse(path: Path) -> tuple[dict, bytes | None, bool]:
    """The reader's first steps: (glTF JSON, GLB binary chunk, whether the file is a GLB)."""
    from skellod_cli.gltf_io import reader, resources

    raw = resources.read_file(path, reader.MAX_INPUT_BYTES, path.name)  # never blocks on a pipe
    is_glb = raw[:4] == b"glTF"
    json_bytes, bin_chunk = reader._split_glb(raw, path.name) if is_glb else (raw, None)
    return reader._parse_json(json_bytes, path.name), bin_chunk, is_glb


def _read_patched(path: Path, resource_root: Path | None):
    """The reader's steps, with the rule-checked problems patched between parsing and checking.

    Two copies, with the same accessors: the Document (for decoding) holds `checked`, where
    duplicate joints are replaced by placeholder nodes and malformed influence sets are left
    out; the rules check `gltf`, where only the dangling references are removed, so they still
    see those problems (and never decode a malformed influence set).
    """
    from skellod_cli.gltf_io import reader

    name = path.name
    gltf, bin_chunk, is_glb = _parse(path)
    patches = _patch_references(gltf)
    failed = _drop_unresolved_node_references(gltf, name)
    checked = copy.deepcopy(gltf)
    changed = _patch_for_checks(checked)
    failed += _drop_other_attributes(checked, name)
    structure.check_top(checked, name)
    root = Path(resource_root) if resource_root else path.parent
    buffers = reader._load_buffers(checked, bin_chunk, path, root, name, failed=failed)
    if not changed and not patches and not failed:
        return None
    graph = structure.check(checked, buffers, name, strict=False)
    doc = Document(path=path, json=checked, buffers=buffers, root=root, is_glb=is_glb,
                   problems=graph)
    return doc, gltf, patches, failed


def _patch_for_checks(gltf: dict) -> bool:
    """Make skins without joints, duplicate joints, short or malformed inverse bind matrices,
    malformed influence sets and broken channels and samplers pass the structure check;
    whether anything changed. The rules report them from the unpatched JSON."""
    changed = False
    nodes = gltf.get("nodes") if isinstance(gltf.get("nodes"), list) else None
    accessors = structure.entries(gltf, "accessors")
    placed = view_rules.accessor_problems(gltf)
    for i in view_rules.misplaced(gltf, placed):  # no value read, as by the validator
        accessors[i].pop("bufferView", None)
        accessors[i].pop("byteOffset", None)
        changed = True
    for p in placed:
        index = int(p.pointer.split("/")[2])
        if p.code == "accessor-normalized-invalid":  # the rules judge it from the unpatched JSON
            accessors[index].pop("normalized")
            changed = True
        elif p.code == "view-too-long":  # no accessor reads it any more: cut it to its buffer
            view = gltf["bufferViews"][index]
            total = gltf["buffers"][view["buffer"]]["byteLength"]
            view["byteOffset"] = min(view.get("byteOffset", 0), total - 1)
            view["byteLength"] = total - view["byteOffset"]
            changed = True
    for skin in structure.entries(gltf, "skins"):
        joints = skin.get("joints") if isinstance(skin, dict) else None
        if nodes is None or not isinstance(joints, list):
            continue
        if not joints:  # a placeholder joint: the rules check the skin as one without joints
            nodes.append({})
            joints.append(len(nodes) - 1)
            changed = True
        ibm = skin.get("inverseBindMatrices")
        acc = accessors[ibm] if is_index(ibm, len(accessors)) else None
        if isinstance(acc, dict) and (not isinstance(acc.get("count"), int) or acc["count"] < len(joints)
                                      or not ibm_format_ok(acc)):
            del skin["inverseBindMatrices"]  # the rules check the matrices from the accessor
            changed = True
        seen = set()
        for k, j in enumerate(joints):
            if is_index(j, len(nodes)) and j in seen:
                nodes.append({})  # a fresh node keeps every later index of the skin valid
                joints[k] = len(nodes) - 1
                changed = True
            seen.add(j)

    def usable(a, kind: str, count) -> bool:
        acc = accessors[a] if is_index(a, len(accessors)) else None
        if not isinstance(acc, dict) or (count is not None and acc.get("count") != count):
            return False
        return influence_rules.format_ok(acc, kind)

    changed |= _patch_animations(gltf)
    accessors = structure.entries(gltf, "accessors")
    for anim in structure.entries(gltf, "animations"):
        samplers = anim.get("samplers") if isinstance(anim, dict) else None
        for sampler in samplers if isinstance(samplers, list) else []:
            i = sampler.get("input") if isinstance(sampler, dict) else None
            acc = accessors[i] if is_index(i, len(accessors)) else None
            if isinstance(acc, dict) and isinstance(acc.get("count"), int) and (
                    acc.get("type"), acc.get("componentType")) != ("SCALAR", FLOAT):
                # key times of a format glTF forbids: the reader gets zeros in their place
                accessors.append({"componentType": FLOAT, "type": "SCALAR", "count": acc["count"],
                                  "min": [0.0], "max": [0.0]})
                sampler["input"] = len(accessors) - 1
                changed = True
        if isinstance(samplers, list):
            changed |= _patch_outputs(anim, accessors)
    for mesh in structure.entries(gltf, "meshes"):
        prims = mesh.get("primitives") if isinstance(mesh, dict) else None
        for prim in prims if isinstance(prims, list) else []:
            attrs = prim.get("attributes") if isinstance(prim, dict) else None
            if not isinstance(attrs, dict):
                continue
            pos = attrs.get("POSITION")
            count = accessors[pos].get("count") if is_index(pos, len(accessors)) and \
                isinstance(accessors[pos], dict) else None
            i = 0
            while f"JOINTS_{i}" in attrs or f"WEIGHTS_{i}" in attrs:
                keys = (f"JOINTS_{i}", f"WEIGHTS_{i}")
                if not all(k in attrs and usable(attrs[k], k.split("_")[0], count) for k in keys):
                    for k in keys:
                        attrs.pop(k, None)
                    changed = True
                i += 1
            if structure.set_gaps(attrs):  # glTF ignores sets numbered with a gap; so do the rules
                for k in [k for k in attrs if k.partition("_")[0] in ("JOINTS", "WEIGHTS")]:
                    del attrs[k]
                changed = True
    return changed


# Stand-ins for a sampler's input or output that names no accessor: its channels are left out.
_PLACEHOLDERS = {"input": {"componentType": FLOAT, "type": "SCALAR", "count": 1, "min": [0.0],
                           "max": [0.0]},
                 "output": {"componentType": FLOAT, "type": "SCALAR", "count": 1}}


def _patch_animations(gltf: dict) -> bool:
    """Leave out what the rules report as broken: an animation without channels or samplers
    (the validator checks nothing more of it) loses both, a channel without target, path or
    usable sampler is dropped; a sampler's input or output that names no accessor gets a
    placeholder, an unknown interpolation becomes LINEAR. Whether anything changed. Channel
    indices may shift here: the rules read them from the unpatched JSON."""
    changed = False
    # placeholders go past the file's own accessors, which are all a sampler may name
    count = len(gltf["accessors"]) if isinstance(gltf.get("accessors"), list) else 0
    for anim in structure.entries(gltf, "animations"):
        if not isinstance(anim, dict) or any(k in anim and not isinstance(anim[k], list)
                                             for k in ("channels", "samplers")):
            continue  # not arrays at all: the reader's error stands
        channels, samplers = anim.get("channels", []), anim.get("samplers", [])
        if not channels or not samplers:
            changed |= bool(channels or samplers)
            anim["channels"], anim["samplers"] = [], []
            continue
        accessors = gltf.setdefault("accessors", [])
        broken = set()
        for s, sampler in enumerate(samplers):
            if not isinstance(sampler, dict):
                continue
            for key, placeholder in _PLACEHOLDERS.items():
                if not is_index(sampler.get(key), count):
                    accessors.append(dict(placeholder))
                    sampler[key] = len(accessors) - 1
                    broken.add(s)
            interpolation = sampler.get("interpolation")
            if isinstance(interpolation, str) and interpolation not in structure.INTERPOLATIONS:
                sampler["interpolation"] = "LINEAR"
                changed = True
        kept = [c for c in channels if not _broken_channel(c, len(samplers), broken)]
        changed |= bool(broken) or len(kept) < len(channels)
        anim["channels"] = kept
    return changed


def _broken_channel(channel, samplers: int, broken: set[int]) -> bool:
    """A channel without target or path, or whose sampler is none or has a placeholder."""
    if not isinstance(channel, dict):
        return False  # the reader's error stands
    target = channel.get("target")
    return "target" not in channel or (isinstance(target, dict) and "path" not in target) or \
        not is_index(channel.get("sampler"), samplers) or channel["sampler"] in broken


def _drop_other_attributes(gltf: dict, file: str) -> list[InputError]:
    """Remove each vertex attribute other than POSITION, JOINTS_n and WEIGHTS_n that has a
    format the reader refuses, or another count than the attribute the others are counted
    against (POSITION, else the first): no rule here reads them, so the rest can still be
    checked; each keeps the file unreadable, as it is for build."""
    from skellod_cli.gltf_io.structure import ATTRIBUTE_FORMATS, format_problem

    out = []
    accessors = structure.entries(gltf, "accessors")

    def meta(attrs: dict, key: str):
        a = attrs.get(key)
        acc = accessors[a] if is_index(a, len(accessors)) else None
        return acc if isinstance(acc, dict) and isinstance(acc.get("type"), str) else None

    meshes = structure.entries(gltf, "meshes")
    for m, mesh in enumerate(meshes):
        prims = mesh.get("primitives") if isinstance(mesh, dict) else None
        for p, prim in enumerate(prims if isinstance(prims, list) else []):
            attrs = prim.get("attributes") if isinstance(prim, dict) else None
            if not isinstance(attrs, dict) or not attrs:
                continue
            first = "POSITION" if "POSITION" in attrs else next(iter(attrs))
            reference = meta(attrs, first)
            for name in list(attrs):
                acc = meta(attrs, name)
                if name == "POSITION" or name.startswith(("JOINTS_", "WEIGHTS_")) or acc is None:
                    continue
                rule = ATTRIBUTE_FORMATS.get(name)
                why = rule and format_problem(acc, rule, f"mesh {m} primitive {p} attribute {name}")
                if not why and name != first and reference is not None and \
                        acc.get("count") != reference.get("count"):
                    why = (f"mesh {m} primitive {p}: its attributes have different counts "
                           f"({first} {reference.get('count')}, {name} {acc.get('count')})")
                if why:
                    out.append(InputError(why, file))
                    del attrs[name]
    return out


def _patch_outputs(anim: dict, accessors: list) -> bool:
    """Point each channel whose values have a format glTF forbids for its path, or too few
    values for its key times, at a new sampler of zeros; whether it changed any."""
    changed = False
    samplers = anim["samplers"]
    channels = anim.get("channels") if isinstance(anim.get("channels"), list) else []
    for channel in channels:
        s = channel.get("sampler") if isinstance(channel, dict) else None
        target = channel.get("target") if isinstance(channel, dict) else None
        if not is_index(s, len(samplers)) or not isinstance(target, dict) or \
                target.get("path") not in animation_rules.PATH_TYPES or \
                not isinstance(samplers[s], dict):
            continue
        sampler, path = samplers[s], target["path"]
        i, o = sampler.get("input"), sampler.get("output")
        if not (is_index(i, len(accessors)) and is_index(o, len(accessors))
                and isinstance(accessors[i], dict) and isinstance(accessors[o], dict)
                and isinstance(accessors[i].get("count"), int)
                and isinstance(accessors[o].get("count"), int)):
            continue
        keys = accessors[i]["count"] * (3 if sampler.get("interpolation") == "CUBICSPLINE" else 1)
        if animation_rules.output_format_ok(accessors[o], path) and (
                path == "weights" or accessors[o]["count"] >= keys):
            continue
        accessors.append({"componentType": FLOAT, "type": animation_rules.PATH_TYPES[path],
                          "count": max(keys, accessors[o]["count"])})
        samplers.append(dict(sampler, output=len(accessors) - 1))
        channel["sampler"] = len(samplers) - 1
        changed = True
    return changed




def _drop_unresolved_node_references(gltf: dict, file: str) -> list[InputError]:
    """Remove a node's mesh or camera, a node's child and a scene's node that do not exist: no
    skeleton rule reads them, so the rest can still be checked; each keeps the file unreadable.
    Runs after the skin references are patched, so a skin on such a node is judged as found."""
    out = []
    nodes = structure.entries(gltf, "nodes")
    count = {k: len(gltf[k]) if isinstance(gltf.get(k), list) else 0 for k in ("meshes", "cameras")}

    def kept(items: list, where: str) -> list:
        for c in items:
            if not is_index(c, len(nodes)):
                out.append(InputError(f"{where} refers to node {show(c)}, but there are "
                                      f"{len(nodes)}", file))
        return [c for c in items if is_index(c, len(nodes))]

    for n, node in enumerate(nodes):
        if not isinstance(node, dict):
            continue
        for key, kind in (("mesh", "meshes"), ("camera", "cameras")):
            if key in node and not is_index(node[key], count[kind]):
                out.append(InputError(f"node {n} refers to {key} {show(node[key])}, but there "
                                      f"are {count[kind]}", file))
                del node[key]
        if isinstance(node.get("children"), list):
            node["children"] = kept(node["children"], f"node {n} child")
    for i, scene in enumerate(structure.entries(gltf, "scenes")):
        if isinstance(scene, dict) and isinstance(scene.get("nodes"), list):
            scene["nodes"] = kept(scene["nodes"], f"scene {i}")
    return out


def _patch_references(gltf: dict) -> list[Problem]:
    """Remove channel targets and skin references that resolve to nothing: past their array,
    negative, or not integers (each one a finding, as the glTF-Validator reports it)."""
    out = _patch_skin_references(gltf)
    nodes = structure.entries(gltf, "nodes")
    animations = structure.entries(gltf, "animations")
    for a, anim in enumerate(animations):
        channels = anim.get("channels") if isinstance(anim, dict) else None
        for c, channel in enumerate(channels if isinstance(channels, list) else []):
            target = channel.get("target") if isinstance(channel, dict) else None
            if isinstance(target, dict) and "node" in target and not is_index(target["node"], len(nodes)):
                node, where = target["node"], f"{anim_text(gltf, a)} channel {c} ({target.get('path')})"
                at = ptr("animations", a, "channels", c, "target", "node")
                if past(node, len(nodes)):
                    out.append(Problem("anim-target-missing", f"{where} targets node {node!r}, "
                                       f"but the file has {len(nodes)} nodes", at))
                else:
                    out.append(Problem(not_index_code("anim-target", node),
                                       f"{where} targets node {show(node)}, {not_index(node)}", at))
                del target["node"]
    return out


def _patch_skin_references(gltf: dict) -> list[Problem]:
    """A node's skin that is no skin (past the skin array, negative, not an integer) is removed.
    A skin's joints that are no node become placeholder nodes under its skeleton, or under the
    root of its first good joint (so JOINTS_n indices keep their joints and no false root is
    found); a skeleton or inverse bind matrices accessor that is none is removed (identity
    matrices)."""
    out = []
    skins = structure.entries(gltf, "skins")
    nodes = gltf.get("nodes")
    count = len(nodes) if isinstance(nodes, list) else 0
    accessors = structure.entries(gltf, "accessors")
    placeholders: dict[tuple[str, str], int] = {}
    for n, node in enumerate(nodes if isinstance(nodes, list) else []):
        if isinstance(node, dict) and "skin" in node and not is_index(node["skin"], len(skins)):
            if past(node["skin"], len(skins)):
                out.append(Problem("skin-reference-missing", f"{node_text(gltf, n)} has skin "
                                   f"{node['skin']}, but the file has {len(skins)} skins",
                                   ptr("nodes", n, "skin")))
            else:
                out.append(Problem(not_index_code("skin-reference", node["skin"]),
                                   f"{node_text(gltf, n)} has skin {show(node['skin'])}, "
                                   f"{not_index(node['skin'])}", ptr("nodes", n, "skin")))
            if "mesh" not in node:  # the validator still says the skin needs a mesh
                out.append(Problem("skin-node-without-mesh", f"{node_text(gltf, n)} has a skin "
                                   "but no mesh", ptr("nodes", n, "skin")))
            del node["skin"]
    for s, skin in enumerate(skins):
        if not isinstance(skin, dict):
            continue
        if not skin.get("joints") and "nodes" not in gltf:  # a file of skins alone
            gltf["nodes"] = []
        if "joints" not in skin:  # checked as a skin without joints, as the validator does
            out.append(Problem("skin-joints-undefined", f"{skin_text(gltf, s)} has no joints "
                               "array, which glTF requires; it deforms nothing", ptr("skins", s)))
            skin["joints"] = []
        elif skin["joints"] == []:
            out.append(Problem("skin-joints-empty", f"{skin_text(gltf, s)} lists no joints (an "
                               "empty joints array, which glTF forbids); it deforms nothing",
                               ptr("skins", s, "joints")))
        joints = skin.get("joints") if isinstance(skin.get("joints"), list) else []
        for k, j in enumerate(joints):
            if past(j, count):
                out.append(Problem("skin-reference-missing", f"{skin_text(gltf, s)} joint {k} is "
                                   f"node {j}, but the file has {count} nodes",
                                   ptr("skins", s, "joints", k)))
            elif not is_index(j, count):  # in an array of indices any other value is one code
                out.append(Problem("skin-reference-invalid", f"{skin_text(gltf, s)} joint {k} is "
                                   f"{show(j)}, {not_index(j)}", ptr("skins", s, "joints", k)))
        for key, kind, limit in (("skeleton", "node", count),
                                 ("inverseBindMatrices", "accessor", len(accessors))):
            if key not in skin or skin[key] is None or is_index(skin[key], limit):
                continue
            if past(skin[key], limit):
                out.append(Problem("skin-reference-missing", f"{skin_text(gltf, s)} {key} is "
                                   f"{kind} {skin[key]}, but the file has {limit} {kind}s",
                                   ptr("skins", s, key)))
            else:
                out.append(Problem(not_index_code("skin-reference", skin[key]),
                                   f"{skin_text(gltf, s)} {key} is {show(skin[key])}, "
                                   f"{not_index(skin[key])}", ptr("skins", s, key)))
            del skin[key]
        if all(is_index(j, count) for j in joints):
            continue
        if not isinstance(nodes, list):
            nodes = gltf["nodes"] = []
        root = skin["skeleton"] if is_index(skin.get("skeleton"), count) else \
            _top(nodes, next((j for j in joints if is_index(j, count)), None))
        for k, j in enumerate(joints):
            if not is_index(j, count):
                key = (type(j).__name__, repr(j))  # True and 1, or 1 and 1.5, stay apart
                if key not in placeholders:
                    placeholders[key] = len(nodes)
                    nodes.append({"name": f"(missing node {show(j)})"})
                    if root is not None:
                        nodes[root].setdefault("children", []).append(placeholders[key])
                joints[k] = placeholders[key]
    return out


def _top(nodes: list, start: int | None) -> int | None:
    """The topmost ancestor of node `start` (itself when it has no parent); stops at a loop."""
    if start is None:
        return None
    parent = {}
    for i, node in enumerate(nodes):
        children = node.get("children") if isinstance(node, dict) else None
        for c in children if isinstance(children, list) else []:
            if is_index(c, len(nodes)):
                parent.setdefault(c, i)
    seen = {start}
    while start in parent and parent[start] not in seen:
        start = parent[start]
        seen.add(start)
    if not isinstance(nodes[start], dict):
        return None
    return start
