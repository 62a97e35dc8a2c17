"""How problems name things: nodes, skins, primitives, animations, sidecar lines."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from skellod_cli.rules import pointer as ptr  # noqa: F401  (the pointer every check uses)

LISTED = 5  # names listed in one message before "and N more"


def name_of(gltf: dict, kind: str, index: int) -> str | None:
    items = gltf.get(kind, [])
    name = items[index].get("name") if 0 <= index < len(items) else None
    return name if isinstance(name, str) and name else None


def node_text(gltf: dict, n: int, extra: str = "") -> str:
    """"'Hips' (node 3)" or "node 3 (unnamed)", with `extra` inside the parentheses."""
    name = name_of(gltf, "nodes", n)
    more = f", {extra}" if extra else ""
    return f"'{name}' (node {n}{more})" if name else f"node {n} (unnamed{more})"


def skin_text(gltf: dict, s: int) -> str:
    name = name_of(gltf, "skins", s)
    return f"skin {s} ('{name}')" if name else f"skin {s}"


def prim_text(gltf: dict, m: int, p: int) -> str:
    name = name_of(gltf, "meshes", m)
    return f"mesh {m} ('{name}') primitive {p}" if name else f"mesh {m} primitive {p}"


def anim_text(gltf: dict, a: int) -> str:
    name = name_of(gltf, "animations", a)
    return f"animation {a} ('{name}')" if name else f"animation {a}"


def list_nodes(gltf: dict, nodes: list[int]) -> str:
    shown = ", ".join(node_text(gltf, int(n)) for n in nodes[:LISTED])
    return shown + (f" and {len(nodes) - LISTED} more" if len(nodes) > LISTED else "")


def chain_of(n: int, parents: np.ndarray) -> list[int]:
    """`n` and its ancestors up to its scene root; the graph is acyclic by now."""
    out = [n]
    while parents[out[-1]] != -1 and len(out) <= len(parents):
        out.append(int(parents[out[-1]]))
    return out


def at_line(sidecar: Path, line: int | None) -> str:
    return f"{sidecar.name} line {line}" if line is not None else sidecar.name


def is_int(value) -> bool:
    """An integer of the JSON (true and false are not)."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_index(value, count: int) -> bool:
    return is_int(value) and 0 <= value < count


def past(value, count: int) -> bool:
    """Whether `value` is an index past the end of an array of `count` items."""
    return is_int(value) and value >= count


def not_index_code(rule: str, value) -> str:
    """The glTF-Validator's two codes for a reference that is no index: INVALID_INDEX for a
    negative integer, TYPE_MISMATCH for any other value."""
    negative = is_int(value) and value < 0
    return f"{rule}-invalid" if negative else f"{rule}-type"


def not_index(value) -> str:
    if is_int(value):
        return "but an index cannot be negative"
    return "but an index must be a non-negative integer"


def show(value) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."
