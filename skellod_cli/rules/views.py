"""Layout rules: where each accessor's bytes sit in its buffer view, and what each buffer view is
used for. They read the JSON only, so they also run on a file whose data cannot be read.

Both follow the glTF-Validator, which checks every accessor's offsets and length, and gives
each buffer view and each accessor one use: the first it meets, linking the views' targets,
then meshes, skins and animations in that order.
"""

from __future__ import annotations

from skellod_cli.components import ARRAY_BUFFER, DTYPES, ELEMENT_ARRAY_BUFFER, FLOAT, UNSIGNED_INT
from skellod_cli.gltf_io.accessors import COMPONENTS, element_size, span
from skellod_cli.gltf_io.structure import entries
from skellod_cli.rules import Problem
from skellod_cli.rules.animation import linked
from skellod_cli.rules.names import anim_text, is_index, is_int, prim_text, ptr, skin_text

# a buffer view's use as the validator names it
VERTEX, INDEX, IBM, OTHER = "vertex data", "indices", "inverse bind matrices", "animation data"
TARGET_USE = {ARRAY_BUFFER: VERTEX, ELEMENT_ARRAY_BUFFER: INDEX}
SKELETON_ATTRIBUTES = ("JOINTS_", "WEIGHTS_")
# codes of an accessor whose values the validator then leaves unchecked
MISPLACED = ("accessor-offset-unaligned", "accessor-total-offset-unaligned", "accessor-too-long",
             "accessor-stride-too-small")


def _uint(value) -> bool:
    return is_int(value) and value >= 0


def _layout(acc) -> tuple[int, str, int] | None:
    """(component type, type, count) of an accessor whose layout can be judged, else None."""
    if not isinstance(acc, dict):
        return None
    ctype, type_, count = acc.get("componentType"), acc.get("type"), acc.get("count")
    if not _uint(ctype) or ctype not in DTYPES or not isinstance(type_, str) or \
            type_ not in COMPONENTS or not _uint(count) or not count:
        return None
    return ctype, type_, count


def _target_use(view) -> str | None:
    target = view.get("target") if isinstance(view, dict) else None
    return TARGET_USE.get(target) if _uint(target) else None


def accessor_problems(gltf: dict) -> list[Problem]:
    """Every accessor normalized where glTF forbids it, with a stride smaller than its
    elements, an offset that is not a multiple of its component size (on its own or added to
    its view's), or reaching past its buffer view; and every buffer view past its buffer."""
    out = []
    views, buffers = entries(gltf, "bufferViews"), entries(gltf, "buffers")
    for i, acc in enumerate(entries(gltf, "accessors")):
        if _layout(acc) is None:
            continue
        ctype, type_, count = _layout(acc)
        if acc.get("normalized") is True and ctype in (FLOAT, UNSIGNED_INT):
            out.append(Problem("accessor-normalized-invalid", f"accessor {i} is "
                               f"{'float' if ctype == FLOAT else 'uint32'} and normalized, "
                               "but only 8- and 16-bit integers can be",
                               ptr("accessors", i, "normalized")))
        b, offset = acc.get("bufferView"), acc.get("byteOffset", 0)
        if not is_index(b, len(views)) or not isinstance(views[b], dict) or not _uint(offset):
            continue
        view = views[b]
        size, item = element_size(ctype, type_), DTYPES[ctype].itemsize
        stride = view.get("byteStride") if _uint(view.get("byteStride")) else None
        if stride is not None and stride < size:
            out.append(Problem("accessor-stride-too-small", f"accessor {i}: its elements of {size} "
                               f"bytes do not fit buffer view {b}'s byteStride {stride}",
                               ptr("accessors", i)))
        if offset % item:
            out.append(Problem("accessor-offset-unaligned", f"accessor {i}: byteOffset {offset} "
                               f"is not a multiple of its component size {item}",
                               ptr("accessors", i, "byteOffset")))
        start = view.get("byteOffset", 0)
        if _uint(start) and (start + offset) % item:
            out.append(Problem("accessor-total-offset-unaligned", f"accessor {i} starts at byte "
                               f"{start + offset} of its buffer, not a multiple of its component "
                               f"size {item}", ptr("accessors", i)))
        length, reach = view.get("byteLength"), span(ctype, type_, count, stride)
        if _uint(length) and offset > length:
            out.append(Problem("accessor-too-long", f"accessor {i} starts at byte {offset} of "
                               f"buffer view {b}, which has {length}",
                               ptr("accessors", i, "byteOffset")))
        elif _uint(length) and offset + reach > length:
            out.append(Problem("accessor-too-long", f"accessor {i} reaches {offset + reach - length} "
                               f"bytes past the end of buffer view {b}", ptr("accessors", i)))
    for v, view in enumerate(views):
        if not isinstance(view, dict) or not is_index(view.get("buffer"), len(buffers)):
            continue
        total = buffers[view["buffer"]].get("byteLength") \
            if isinstance(buffers[view["buffer"]], dict) else None
        start, length = view.get("byteOffset", 0), view.get("byteLength")
        if not (_uint(total) and _uint(start) and _uint(length)):
            continue
        if start >= total:
            out.append(Problem("view-too-long", f"buffer view {v} starts at byte {start} of "
                               f"buffer {view['buffer']}, which has {total}",
                               ptr("bufferViews", v, "byteOffset")))
        elif start + length > total:
            out.append(Problem("view-too-long", f"buffer view {v} reaches {start + length - total} "
                               f"bytes past the end of buffer {view['buffer']}",
                               ptr("bufferViews", v, "byteLength")))
    return out


def misplaced(gltf: dict, problems: list[Problem]) -> set[int]:
    """Accessors whose values the validator leaves unchecked, for the problems found above:
    the misplaced ones, and those of a buffer view past its buffer whose bytes lie past it."""
    out = {int(p.pointer.split("/")[2]) for p in problems if p.code in MISPLACED}
    long_views = {int(p.pointer.split("/")[2]) for p in problems if p.code == "view-too-long"}
    views, buffers = entries(gltf, "bufferViews"), entries(gltf, "buffers")
    for i, acc in enumerate(entries(gltf, "accessors")):
        if i in out or _layout(acc) is None or not _uint(acc.get("bufferView")) or \
                acc["bufferView"] not in long_views or not _uint(acc.get("byteOffset", 0)):
            continue
        view = views[acc["bufferView"]]
        stride = view.get("byteStride") if _uint(view.get("byteStride")) else None
        end = view.get("byteOffset", 0) + acc.get("byteOffset", 0) + span(*_layout(acc), stride)
        if end > buffers[view["buffer"]]["byteLength"]:
            out.add(i)
    return out


def _attributes(gltf: dict):
    """(mesh, primitive, attribute name, accessor) of every primitive attribute, in order."""
    for m, mesh in enumerate(entries(gltf, "meshes")):
        prims = mesh.get("primitives") if isinstance(mesh, dict) else None
        for p, prim in enumerate(prims if isinstance(prims, list) else []):
            attrs = prim.get("attributes") if isinstance(prim, dict) else None
            for name, a in (attrs.items() if isinstance(attrs, dict) else ()):
                yield m, p, name, a


def attribute_problems(gltf: dict) -> list[Problem]:
    """JOINTS_n and WEIGHTS_n accessors whose byteOffset is not a multiple of 4, as vertex data
    must be, or that share a buffer view without a byteStride with another attribute's accessor
    met before them (one issue per attribute of every primitive, as the validator counts)."""
    out = []
    accessors, views = entries(gltf, "accessors"), entries(gltf, "bufferViews")
    sharing: dict[int, set[int]] = {}  # unstrided view -> the accessors met in it
    for m, p, name, a in _attributes(gltf):
        if not is_index(a, len(accessors)) or not isinstance(accessors[a], dict):
            continue
        ours = name.startswith(SKELETON_ATTRIBUTES)
        at, what = ptr("meshes", m, "primitives", p, "attributes", name), \
            f"{prim_text(gltf, m, p)} {name} (accessor {a})"
        offset = accessors[a].get("byteOffset", 0)
        if ours and _uint(offset) and offset % 4:
            out.append(Problem("skin-attributes-unaligned", f"{what} starts at byteOffset "
                               f"{offset}, not a multiple of 4 as vertex data must", at))
        b = accessors[a].get("bufferView")
        if not is_index(b, len(views)) or not isinstance(views[b], dict) or \
                "byteStride" in views[b]:
            continue
        met = sharing.setdefault(b, set())
        if a not in met:
            met.add(a)
            if len(met) > 1 and ours:
                out.append(Problem("skin-attributes-unstrided", f"{what} shares buffer view {b} "
                                   f"with {len(met) - 1} other attribute accessor(s), but the view "
                                   "has no byteStride, which glTF then requires", at))
    return out


def _uses(gltf: dict):
    """(accessor, accessor use, view use, JSON pointer, what it is, skeleton's, times the view's
    use is set) for every use of an accessor, in the validator's order (which sets the view of
    an animation's values twice)."""
    for m, mesh in enumerate(entries(gltf, "meshes")):
        prims = mesh.get("primitives") if isinstance(mesh, dict) else None
        for p, prim in enumerate(prims if isinstance(prims, list) else []):
            if not isinstance(prim, dict):
                continue
            at = ("meshes", m, "primitives", p)
            attrs = prim.get("attributes") if isinstance(prim.get("attributes"), dict) else {}
            for name, a in attrs.items():
                yield (a, "vertex attribute", VERTEX, ptr(*at, "attributes", name),
                       f"{prim_text(gltf, m, p)} {name}", name.startswith(SKELETON_ATTRIBUTES), 1)
            if "indices" in prim:
                yield prim["indices"], "indices", INDEX, ptr(*at, "indices"), "", False, 1
            targets = prim.get("targets") if isinstance(prim.get("targets"), list) else []
            for t, target in enumerate(targets):
                for name, a in (target.items() if isinstance(target, dict) else ()):
                    yield (a, "vertex attribute", VERTEX, ptr(*at, "targets", t, name), "", False,
                           1)
    for s, skin in enumerate(entries(gltf, "skins")):
        if isinstance(skin, dict) and "inverseBindMatrices" in skin:
            yield (skin["inverseBindMatrices"], IBM, IBM, ptr("skins", s, "inverseBindMatrices"),
                   f"{skin_text(gltf, s)} inverse bind matrices", True, 1)
    for a, anim in enumerate(entries(gltf, "animations")):
        if not isinstance(anim, dict) or not linked(anim):  # the validator links none of it
            continue
        for s, sampler in enumerate(anim["samplers"]):
            if not isinstance(sampler, dict):
                continue
            for key, use, times in (("input", "key times", 1), ("output", "animation values", 2)):
                if key in sampler:
                    yield (sampler[key], use, OTHER, ptr("animations", a, "samplers", s, key),
                           f"{anim_text(gltf, a)} sampler {s} {key}", True, times)


def usage_problems(gltf: dict) -> list[Problem]:
    """Skeleton data (JOINTS_n, WEIGHTS_n, inverse bind matrices, animation samplers) in an
    accessor or buffer view that another use, or the view's target, claimed first: glTF keeps
    each to one use. One issue per use, as the validator counts them."""
    accessors, views = entries(gltf, "accessors"), entries(gltf, "bufferViews")
    accessor_use: dict[int, str] = {}
    view_use = {v: _target_use(view) for v, view in enumerate(views) if _target_use(view)}
    out = []
    for a, use, view_kind, at, what, ours, times in _uses(gltf):
        if not is_index(a, len(accessors)) or not isinstance(accessors[a], dict):
            continue
        first = accessor_use.setdefault(a, use)
        if first != use and ours:
            out.append(Problem("accessor-usage-conflict", f"{what}: accessor {a} is already used "
                               f"as {first}, and glTF gives an accessor one use", at))
        b = accessors[a].get("bufferView")
        if not is_index(b, len(views)):
            continue
        first = view_use.setdefault(b, view_kind)
        if first != view_kind and ours:
            targeted = _target_use(views[b]) is not None
            out.append(Problem("view-usage-conflict", f"{what}: accessor {a} sits in buffer view "
                               f"{b}, which holds {first}{' by its target' if targeted else ''}, "
                               "and glTF gives a buffer view one use", at, count=times))
    return out


def problems(gltf: dict) -> list[Problem]:
    """Every layout problem: accessors, skin attributes, then the uses of views and accessors."""
    return accessor_problems(gltf) + attribute_problems(gltf) + usage_problems(gltf)
