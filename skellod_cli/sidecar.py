"""The sidecar against a skeleton: names and patterns matched to joints, LOD bone counts.

Every problem carries the sidecar line it comes from, so a user fixes them all in one pass.
"""

from __future__ import annotations

import fnmatch
from pathlib import Path

import numpy as np

from skellod_cli import config as config_mod
from skellod_cli.config import Config, LodSpec
from skellod_cli.errors import ConfigError, did_you_mean
from skellod_cli.ops import order as order_mod
from skellod_cli.skeleton import Skeleton


def load_config(input_path: Path, importance: Path | None, strict: bool = True,
                root: Path | None = None) -> Config:
    """The sidecar given, or `<stem>.skellod.yaml` beside the input over the nearest folder
    profile (`skellod.yaml`, searched up to `root`), or the built-in default."""
    return config_mod.for_asset(Path(input_path), importance, strict, root)


def resolve_importance(config: Config, skeleton: Skeleton) -> np.ndarray:
    """(J,) float64 importance of each joint.

    Exact names and `#<node>` tokens win over patterns; among patterns the first match wins;
    the rest get `default_importance`. Every rule that matches no joint (unless inherited from a
    folder profile), and every joint left without a value when there is no default, is a
    problem (ConfigError lists them all).
    """
    names = skeleton.names
    value = np.full(len(skeleton), np.nan)
    problems: list[tuple[int | None, str]] = []
    by_name: dict[str, list[int]] = {}
    for i, name in enumerate(names):
        by_name.setdefault(name, []).append(i)
        by_name.setdefault(f"#{skeleton.nodes[i]}", []).append(i)
    # (1) Exact names and node tokens.
    for rule in config.rules:
        if rule.is_pattern:
            continue
        hits = by_name.get(rule.key)
        if not hits:
            if rule.inherited:
                continue
            close = did_you_mean(rule.key, names, n=3, cutoff=0.5)
            problems.append((rule.line, f"'{rule.key}' matches no joint{close}"))
            continue
        value[hits] = rule.value
    # (2) Patterns, first match wins, never over an exact name.
    exact = ~np.isnan(value)
    taken = exact.copy()
    for rule in config.rules:
        if not rule.is_pattern:
            continue
        matched = np.array([fnmatch.fnmatchcase(n, rule.key) for n in names], bool)
        if not matched.any():
            if rule.inherited:
                continue
            close = did_you_mean(rule.key.strip("*?"), names, n=3, cutoff=0.5)
            problems.append((rule.line, f"pattern '{rule.key}' matches no joint{close}"))
            continue
        fresh = matched & ~taken
        value[fresh] = rule.value
        taken |= matched
    # (3) The default.
    missing = np.isnan(value)
    if missing.any():
        if config.default_importance is None:
            listed = ", ".join(names[i] for i in np.flatnonzero(missing)[:5])
            more = f" and {int(missing.sum()) - 5} more" if missing.sum() > 5 else ""
            problems.append((None, f"{int(missing.sum())} joint(s) have no importance and there is "
                                   f"no default_importance: {listed}{more}"))
        else:
            value[missing] = config.default_importance
    if problems:
        raise ConfigError(problems, config.file,
                          hint="run `skellod init` for a sidecar that lists every joint")
    return value


def bone_count(spec: LodSpec, order: order_mod.Order, file: str | None) -> int:
    """How many leading joints of the order LOD `spec` keeps (1..J)."""
    n = len(order.new_to_old)
    if spec.threshold is not None:
        return max(1, int(np.count_nonzero(order.effective >= spec.threshold)))
    if spec.percent is not None:
        return max(1, int(np.floor(spec.percent * n / 100.0 + 0.5)))
    problem = bones_problem(spec, n)
    if problem:
        raise ConfigError([problem], file)
    return spec.bones


def bones_problem(spec: LodSpec, n: int) -> tuple[int, str] | None:
    """(line, text) when a LOD's bone count cannot be cut from a skeleton of n joints."""
    if spec.bones is not None and not 1 <= spec.bones <= n:
        return spec.line, f"bones: {spec.bones} is out of range; the skeleton has {n} joints"
    return None
