"""Per-joint importance from the sidecar's rules, and effective importance over the tree."""

from __future__ import annotations

import difflib
import fnmatch

import numpy as np

from skellod_cli.config import Config
from skellod_cli.errors import ConfigError
from skellod_cli.skeleton import NO_PARENT, Skeleton


def resolve(config: Config, skeleton: Skeleton) -> np.ndarray:
    """(J,) float64 importance of each joint.

    Exact names and `#<node>` tokens win over patterns; among patterns the first match wins;
    the rest get `default_importance`. Every rule that matches no joint (unless inherited from a
    folder profile), and every joint left
    without a value when there is no default, is a problem (ConfigError lists them all).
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
            problems.append((rule.line, f"'{rule.key}' matches no joint{_suggest(rule.key, names)}"))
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
            problems.append((rule.line, f"pattern '{rule.key}' matches no joint"
                                        f"{_suggest(rule.key.strip('*?'), names)}"))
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


def effective(importance: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(J,) eff(j) = max(importance(j), eff(child) for every child); never grows towards the leaves.

    `parents` must be parents-first, so one backward pass carries each maximum up to the root.
    """
    eff = importance.astype(np.float64).copy()
    for i in range(len(parents) - 1, 0, -1):
        p = parents[i]
        if p != NO_PARENT and eff[i] > eff[p]:
            eff[p] = eff[i]
    return eff


def _suggest(key: str, names) -> str:
    close = difflib.get_close_matches(key, list(dict.fromkeys(names)), n=3, cutoff=0.5)
    return f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
