"""validate's sidecar checks: the shared sidecar rules, then inversions, LOD order and ties."""

from __future__ import annotations

import dataclasses
import fnmatch
import math
from pathlib import Path

import numpy as np

from skellod_cli.config import Config
from skellod_cli.ops import importance as importance_mod
from skellod_cli.ops import order as order_mod
from skellod_cli.rules import sidecar as sidecar_rules
from skellod_cli.rules.names import at_line, node_text, ptr
from skellod_cli.sidecar import resolve_importance


def report(fc, problems, sidecar: Path) -> None:
    """Sidecar problems as findings that name the sidecar and line."""
    for p in problems:
        fc.add(p.code, f"{at_line(sidecar, p.line)}: {p.message}", p.pointer, p.line, str(sidecar))


def importance(fc, config: Config, sidecar: Path, sk) -> None:
    """Names, coverage and LOD cuts (the rules build applies too), inversions, LOD order."""
    fc.mark("sidecar-unmatched-name", "sidecar-uncovered-joint", "importance-inversion",
            "lod-bones-out-of-range")
    gltf, side = fc.gltf, str(sidecar)
    values, problems = sidecar_rules.skeleton_problems(config, sk)
    report(fc, problems, sidecar)
    if values is None:  # the joints the sidecar does cover still show their inversions
        tokens = set(sk.names) | {f"#{int(n)}" for n in sk.nodes}
        rules = tuple(r for r in config.rules if (
            any(fnmatch.fnmatchcase(n, r.key) for n in sk.names) if r.is_pattern else r.key in tokens))
        default = config.default_importance if config.default_importance is not None else math.nan
        values = resolve_importance(dataclasses.replace(config, rules=rules,
                                                        default_importance=default), sk)
    missing = np.isnan(values)
    complete = not missing.any()
    order = None
    if complete:
        order = order_mod.sort(importance_mod.effective(values, sk.parents), sk.parents)
    lods = _lods(fc, config, sidecar, sk, order) if config.lods else []
    rule_lines = _rule_lines(config, sk)
    for c in range(len(sk)):
        p = sk.parents[c]
        if p < 0 or not values[c] > values[p]:
            continue
        ancestors = []
        while p >= 0:
            ancestors.append(p)
            p = sk.parents[p]
        effects = []
        for label, threshold in lods:
            forced = 0 if values[c] < threshold else sum(values[a] < threshold for a in ancestors)
            effects.append(f"{forced} into {label}")
        child, parent = int(sk.nodes[c]), int(sk.nodes[sk.parents[c]])
        lod_text = (f"; it forces {', '.join(effects)}: joints kept though their own "
                    "importance is below that LOD's threshold") if effects else ""
        fc.add("importance-inversion", f"joint {node_text(gltf, child, f'importance {values[c]:g}')} "
               f"is more important than its parent "
               f"{node_text(gltf, parent, f'importance {values[sk.parents[c]]:g}')}: effective "
               f"importance keeps the parent, and every ancestor below {values[c]:g}, as long "
               f"as the child{lod_text}",
               ptr("nodes", child), line=rule_lines[c], sidecar=side)

def _lods(fc, config: Config, sidecar: Path, sk, order) -> list[tuple[str, float]]:
    """LOD checks; returns (label, importance threshold) per LOD whose threshold is known."""
    fc.mark("lod-not-decreasing")
    if order is not None:
        fc.mark("lod-threshold-tie")
    side, n = str(sidecar), len(sk)
    counts: list[int | None] = []
    thresholds: list[tuple[str, float]] = []
    for level, spec in enumerate(config.lods, start=1):
        k: int | None
        if sidecar_rules.lod_problem(spec, n, order) is not None:
            k = None  # one cause, one finding: the later LOD checks skip it
        elif spec.bones is not None:
            k = spec.bones
        elif spec.percent is not None:
            k = max(1, int(np.floor(spec.percent * n / 100.0 + 0.5)))
        elif order is None:
            k = None  # a threshold needs every joint's importance
        else:
            k = int(np.count_nonzero(order.effective >= spec.threshold))
        counts.append(k)
        if order is not None and k is not None:
            threshold = spec.threshold if spec.threshold is not None else order.effective[k - 1]
            thresholds.append((f"LOD{level} ({k} bones)", float(threshold)))
    previous, label = n, "LOD0 (every joint)"
    for level, (spec, k) in enumerate(zip(config.lods, counts), start=1):
        if k is None:
            continue
        if k >= previous:
            fc.add("lod-not-decreasing", f"{at_line(sidecar, spec.line)}: LOD{level} keeps {k} "
                   f"bones, no fewer than {label} ({previous})", line=spec.line, sidecar=side)
        previous, label = k, f"LOD{level}"
    if order is not None:
        for level, (spec, k) in enumerate(zip(config.lods, counts), start=1):
            if k is None or order_mod.threshold_exact(order, k):
                continue
            tie = order.effective[k - 1]
            selected = int(np.count_nonzero(order.effective >= tie))
            kept = int(sk.nodes[order.new_to_old[k - 1]])
            dropped = int(sk.nodes[order.new_to_old[k]])
            fc.add("lod-threshold-tie", f"{at_line(sidecar, spec.line)}: LOD{level} ({k} bones) "
                   f"cuts between joints of equal effective importance {tie:g}: "
                   f"{node_text(fc.gltf, kept)} is kept and {node_text(fc.gltf, dropped)} is "
                   f"not, so a runtime animating joints while effective importance >= "
                   f"{tie:g} animates {selected} bones, not {k}", line=spec.line,
                   sidecar=side)
    return thresholds

def _rule_lines(config: Config, sk) -> list[int | None]:
    """Sidecar line of the rule that gives each joint its importance (None for the default).

    Mirrors ops.importance.resolve: exact names and `#<node>` first, then the first pattern.
    """
    exact = {r.key: r.line for r in config.rules if not r.is_pattern}
    patterns = [r for r in config.rules if r.is_pattern]
    out: list[int | None] = []
    for name, node in zip(sk.names, sk.nodes):
        line = exact.get(name, exact.get(f"#{int(node)}"))
        if line is None:
            line = next((r.line for r in patterns if fnmatch.fnmatchcase(name, r.key)), None)
        out.append(line)
    return out
