"""`init`: a starter sidecar that lists every joint, so an artist only edits numbers."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skellod_cli import config as config_mod
from skellod_cli import skeleton as skeleton_mod
from skellod_cli.errors import UsageError
from skellod_cli.gltf_io import read
from skellod_cli.gltf_io.atomic import write_files
from skellod_cli.gltf_io.reader import refuse_unsupported
from skellod_cli.inspect import influence_summary, pairs_of, tree_order
from skellod_cli.ops import mirror
from skellod_cli.ops import weights as weights_mod

MAX_DRAWN_DEPTH = 24  # beyond this the comment shows the depth as a number


def suggest(subtree_share: np.ndarray) -> np.ndarray:
    """(J,) importances in [1, 100] from each joint's share of the skin weight in its subtree.

    The square root spreads the small shares of fingers and tails apart; a subtree never
    carries less than its children, so the suggestion has no inversions.
    """
    return np.round(1.0 + 99.0 * np.sqrt(np.clip(subtree_share, 0.0, 1.0)), 1)


def _sidecar(input_path: Path, resource_root: Path | None):
    """(YAML text, the Document it describes): every joint in tree order, indented in comments,
    with suggested importances."""
    # Joints come from the JSON, so a buffer without data is no obstacle; but a sidecar for
    # a file `build` refuses (compressed geometry) would be of no use, so it is refused alike.
    doc = read(input_path, resource_root, allow_compressed=True)
    refuse_unsupported(doc.json, doc.name)
    sk = skeleton_mod.from_gltf(doc.json, doc.name)
    summary = influence_summary(doc, sk)
    carried = summary["totals"]
    subtree = weights_mod.subtree_totals(carried, sk.parents)
    total = carried.sum() or 1.0
    # both sides of a mirror pair alike, so a cut keeps or drops them together
    values = mirror.equalize(suggest(subtree / total), pairs_of(doc, sk))
    depth = sk.depth
    lines = [
        f"# skellod sidecar for {_comment(doc.name)}: {len(sk)} joints.",
        "# Higher importance keeps a joint in more LODs. The numbers below are suggestions from",
        "# the share of skin weight each joint's subtree carries; edit them freely.",
    ]
    if summary["skipped"]:
        lines.append(f"# The weights of {summary['skipped']} primitive(s) lie in a buffer "
                     "without data and are not counted.")
    lines += [
        "skellod: 1",
        "default_importance: 1      # for joints not listed",
        "importance:",
    ]
    used: set[str] = set()
    width = max(len(_quoted(n)) for n in sk.names) + 2
    for j in tree_order(sk.parents):
        key = sk.names[j]
        if key in used:  # a duplicate name would be a duplicate YAML key: use the node token
            key = f"#{sk.nodes[j]}"
        used.add(key)
        share = 100.0 * carried[j] / total
        value = f"{values[j]:g}"
        d = int(depth[j])
        # the tree drawn with dots, up to a depth where lines would grow past reading
        tree = ". " * d if d <= MAX_DRAWN_DEPTH else f"(depth {d}) "
        lines.append(f"  {_quoted(key) + ':':<{width}} {value:<6} # {tree}"
                     f"weight {share:.1f}%, subtree {100.0 * subtree[j] / total:.1f}%")
    lines += [
        "lods:                      # LOD0 (every joint, every triangle) is always written",
        "  - bones: \"50%\"           # a count, a percentage, or `importance: N` (a threshold)",
        "    max_influences: 4",
        "  - bones: \"25%\"",
        "    max_influences: 2",
        "",
    ]
    return "\n".join(lines), doc


def _quoted(name: str) -> str:
    """`name` as a YAML double-quoted key that loads back to exactly `name`.

    JSON quoting is not enough: it writes emoji as surrogate pairs, which YAML reads as two
    separate characters, and leaves characters YAML refuses (U+2028, C1 controls) raw.
    """
    out = []
    for c in name:
        if c in '"\\':
            out.append("\\" + c)
        elif c.isprintable() and c not in "\u2028\u2029\ufeff":
            out.append(c)
        elif ord(c) <= 0xFFFF:
            out.append(f"\\u{ord(c):04x}")
        else:
            out.append(f"\\U{ord(c):08x}")
    return '"' + "".join(out) + '"'


def _comment(text: str) -> str:
    """Text safe inside a YAML comment: a line break in a file name would end the comment."""
    return "".join(c if c.isprintable() else "?" for c in text)


@dataclass(frozen=True)
class InitOptions:
    out: Path | None = None            # where to write; default `<stem>.skellod.yaml` beside the input
    force: bool = False                # overwrite an existing file
    resource_root: Path | None = None  # folder URIs may resolve into; default the input's folder


INIT_DEFAULTS = InitOptions()


@dataclass
class InitResult:
    path: Path                         # the sidecar written
    text: str                          # its YAML

    @property
    def lines(self) -> int:
        return self.text.count("\n")

    def to_json(self) -> dict:
        return {"file": str(self.path)}


def init(input_path: str | Path, options: InitOptions = INIT_DEFAULTS) -> InitResult:
    """Write a starter sidecar listing every joint with a suggested importance."""
    path, text = write_sidecar(Path(input_path), options.out, options.force, options.resource_root)
    return InitResult(path=path, text=text)


def write_sidecar(input_path: Path, out_path: Path | None, force: bool,
                  resource_root: Path | None = None) -> tuple[Path, str]:
    """Write the starter sidecar; refuses to overwrite an existing file unless `force`."""
    input_path = Path(input_path)
    target = Path(out_path) if out_path else config_mod.sidecar_for(input_path)
    text, doc = _sidecar(input_path, resource_root)
    if target.exists() and not force:
        raise UsageError(f"{target} exists", hint="pass --force to overwrite it")
    config_mod.parse(text, target)  # what init writes must load
    # never the asset, its buffers or its images, also through a link
    write_files([(target, text.encode())], inputs=doc.source_paths())
    return target, text
