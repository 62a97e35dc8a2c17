"""Sidecar rules: its content, and its names and LODs against a skeleton."""

from __future__ import annotations

import numpy as np

from skellod_cli.config import Config
from skellod_cli.errors import ConfigError
from skellod_cli.ops import importance as importance_mod
from skellod_cli.ops import order as order_mod
from skellod_cli.rules import Problem
from skellod_cli.sidecar import bones_problem, resolve_importance
from skellod_cli.skeleton import Skeleton


def resolve_sidecar(config: Config, skeleton: Skeleton) -> np.ndarray:
    """Per-joint importance; raises ConfigError listing every problem of the sidecar, on its own
    and against this skeleton, at once."""
    values, problems = skeleton_problems(config, skeleton)
    problems = content_problems(config) + problems
    if problems:
        hint = ("run `skellod init` for a sidecar that lists every joint"
                if any(p.code.startswith("sidecar-u") for p in problems) else None)
        raise ConfigError(sorted(((p.line, p.message) for p in problems), key=lambda p: p[0] or 0),
                          config.file, hint)
    return values


def content_problems(config: Config) -> list[Problem]:
    """Problems of the sidecar on its own: unknown keys, values of the wrong kind, and so on."""
    return [Problem("sidecar-invalid", text, line=line) for line, text in config.problems]


def skeleton_problems(config: Config, skeleton: Skeleton) -> tuple[np.ndarray | None, list[Problem]]:
    """Per-joint importance (None when some joint gets none) and the sidecar's problems against
    this skeleton: names that match no joint, joints left without importance, LODs whose bone
    count or importance threshold cannot be cut from it."""
    problems = []
    try:
        values = resolve_importance(config, skeleton)
    except ConfigError as exc:
        values = None
        for line, text in exc.problems:
            code = "sidecar-unmatched-name" if line is not None else "sidecar-uncovered-joint"
            problems.append(Problem(code, text, line=line))
    order = None
    if values is not None:
        order = order_mod.sort(importance_mod.effective(values, skeleton.parents), skeleton.parents)
    for level, spec in enumerate(config.lods, start=1):
        text = lod_problem(spec, len(skeleton), order)
        if text:
            problems.append(Problem("lod-bones-out-of-range", f"LOD{level}: {text}",
                                    line=spec.line))
    return values, problems


def lod_problem(spec, joints: int, order: order_mod.Order | None) -> str | None:
    """Why LOD `spec` cannot be cut from a skeleton of `joints` joints in `order`, or None."""
    bones = bones_problem(spec, joints)
    if bones is not None:
        return bones[1]
    if spec.threshold is not None and order is not None and \
            not np.count_nonzero(order.effective >= spec.threshold):
        return (f"importance: {spec.threshold:g} is above every joint's effective importance "
                f"(at most {order.effective[0]:g}): no joint reaches it")
    return None
