"""`init`: a starter sidecar that lists every joint, so an artist only edits numbers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from skellod_cli import config as config_mod
from skellod_cli import skeleton as skeleton_mod
from skellod_cli.errors import UsageError
from skellod_cli.gltf_io import read
from skellod_cli.gltf_io.atomic import write_files
from skellod_cli.inspect import _tree_order
from skellod_cli.ops import weights as weights_mod


def suggest(subtree_share: np.ndarray) -> np.ndarray:
    """(J,) importances in [1, 100] from each joint's share of the skin weight in its subtree.

    The square root spreads the small shares of fingers and tails apart; a subtree never
    carries less than its children, so the suggestion has no inversions.
    """
    return np.round(1.0 + 99.0 * np.sqrt(np.clip(subtree_share, 0.0, 1.0)), 1)


def sidecar_text(input_path: Path, resource_root: Path | None = None) -> str:
    """YAML listing every joint in tree order, indented in comments, with suggested importances."""
    doc = read(input_path, resource_root)
    sk = skeleton_mod.from_gltf(doc.json, doc.name)
    carried = weights_mod.joint_totals(doc, sk)
    subtree = weights_mod.subtree_totals(carried, sk.parents)
    total = carried.sum() or 1.0
    values = suggest(subtree / total)
    depth = sk.depth
    lines = [
        f"# skellod sidecar for {doc.name}: {len(sk)} joints.",
        "# Higher importance keeps a joint in more LODs. The numbers below are suggestions from",
        "# the share of skin weight each joint's subtree carries; edit them freely.",
        "skellod: 1",
        "default_importance: 1      # for joints not listed",
        "importance:",
    ]
    used: set[str] = set()
    width = max(len(json.dumps(n)) for n in sk.names) + 2
    for j in _tree_order(sk.parents):
        key = sk.names[j]
        if key in used:  # a duplicate name would be a duplicate YAML key: use the node token
            key = f"#{sk.nodes[j]}"
        used.add(key)
        share = 100.0 * carried[j] / total
        value = f"{values[j]:g}"
        lines.append(f"  {json.dumps(key) + ':':<{width}} {value:<6} # {'. ' * int(depth[j])}"
                     f"weight {share:.1f}%, subtree {100.0 * subtree[j] / total:.1f}%")
    lines += [
        "lods:                      # LOD0 (every joint, every triangle) is always written",
        "  - bones: \"50%\"           # a count, a percentage, or `importance: N` (a threshold)",
        "    max_influences: 4",
        "  - bones: \"25%\"",
        "    max_influences: 2",
        "",
    ]
    return "\n".join(lines)


def write_sidecar(input_path: Path, out_path: Path | None, force: bool,
                  resource_root: Path | None = None) -> tuple[Path, str]:
    """Write the starter sidecar; refuses to overwrite an existing file unless `force`."""
    input_path = Path(input_path)
    target = Path(out_path) if out_path else config_mod.sidecar_for(input_path)
    text = sidecar_text(input_path, resource_root)
    if target.exists() and not force:
        raise UsageError(f"{target} exists", hint="pass --force to overwrite it")
    if target.resolve() == input_path.resolve():
        raise UsageError(f"output {target} is the input file")
    config_mod.parse(text, target)  # what init writes must load
    write_files([(target, text.encode())])
    return target, text
