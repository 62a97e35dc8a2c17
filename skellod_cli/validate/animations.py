"""validate's animation checks: sampler layout, key times and rotation keys (the shared rules)."""

from __future__ import annotations

import numpy as np

from skellod_cli.components import FLOAT
from skellod_cli.rules import animation as animation_rules
from skellod_cli.rules import stored
from skellod_cli.rules.names import LISTED, anim_text, node_text, ptr


def animations(fc) -> None:
    gltf = fc.gltf
    fc.report(animation_rules.structure_problems(gltf))
    fc.report(animation_rules.layout_problems(gltf))
    fc.report(animation_rules.channel_problems(gltf))
    bad_format = set(animation_rules.times_not_float(gltf))
    outputs_seen: set[int] = set()
    for a, anim in animation_rules.checked(gltf):  # the validator checks no other animation
        drives: dict[int, list[str]] = {}
        rotations: dict[int, int] = {}  # sampler -> rotation channels it drives
        for channel in anim["channels"]:
            target, sampler = channel.get("target"), animation_rules.sampler_of(anim, channel)
            if target is None or sampler is None:
                continue
            what = f"{node_text(gltf, target['node'])} {target.get('path')}" if "node" in target \
                else f"{target.get('path')}"
            drives.setdefault(channel["sampler"], []).append(what)
            output = animation_rules.accessor_of(gltf, sampler, "output")
            if target.get("path") == "rotation" and "node" in target and output is not None and \
                    animation_rules.output_format_ok(gltf["accessors"][output], "rotation"):
                rotations[channel["sampler"]] = rotations.get(channel["sampler"], 0) + 1
        name = anim_text(gltf, a)
        for s, sampler in enumerate(anim["samplers"]):
            where = f"{name} sampler {s} (drives {', '.join(drives.get(s, [])[:LISTED]) or 'nothing'})"
            output = animation_rules.accessor_of(gltf, sampler, "output")
            if output is not None and output not in outputs_seen:  # each accessor checked once
                outputs_seen.add(output)
                output_values(fc, output, where, ptr("animations", a, "samplers", s, "output"))
            if s in rotations and stored(gltf, output):  # whatever its key times, as the validator
                rotation_keys(fc, a, s, sampler, where, rotations[s])
            at = ptr("animations", a, "samplers", s, "input")
            keys = animation_rules.accessor_of(gltf, sampler, "input")
            if keys is None or not stored(gltf, keys) or (a, s) in bad_format:
                continue  # none, zeros by definition, or not times at all: nothing to check
            times = fc.decoded(keys, "anim-times-not-increasing", where, at)
            if times is None:
                continue
            t = np.asarray(times)[:, 0]
            not_increasing, negative = animation_rules.bad_times(t)
            if negative.any():
                fc.add("anim-times-negative", f"{where}: {int(negative.sum())} key time(s) are "
                       f"negative, down to {float(t[negative].min()):g}", at,
                       count=int(negative.sum()))
            if not_increasing.any():
                i = int(np.flatnonzero(not_increasing)[0])
                step = f"{t[i - 1]:g} then {t[i]:g}" if i else f"{t[i]:g}"
                fc.add("anim-times-not-increasing", f"{where}: key times do not strictly "
                       f"increase at key {i} ({step}); {int(not_increasing.sum())} bad key(s)", at,
                       count=int(not_increasing.sum()))


def output_values(fc, index: int, where: str, at: str) -> None:
    """NaN or infinite values among a sampler's float outputs (one issue per value)."""
    acc = fc.gltf["accessors"][index]
    if acc.get("componentType") != FLOAT or not stored(fc.gltf, index):
        return
    values = fc.raw_floats(index)
    if values is None:
        return
    bad = int((~np.isfinite(np.asarray(values))).sum())
    if bad:
        fc.add("anim-values-not-finite", f"{where}: its values (accessor {index}) hold {bad} NaN "
               "or infinite number(s)", at, count=bad)


def rotation_keys(fc, a: int, s: int, sampler: dict, where: str, channels: int) -> None:
    """Rotation keys that are not unit quaternions; the validator counts them per channel."""
    at = ptr("animations", a, "samplers", s, "output")
    q = fc.raw_floats(sampler["output"])
    if q is None:
        return
    bad = animation_rules.rotation_not_unit(q, sampler.get("interpolation") == "CUBICSPLINE")
    if bad is None or not bad.any():
        return
    keys = np.asarray(q)
    if sampler.get("interpolation") == "CUBICSPLINE":
        keys = keys.reshape(-1, 3, 4)[:, 1]
    length = np.linalg.norm(keys[bad], axis=1)
    fc.add("anim-rotation-not-unit", f"{where}: {int(bad.sum())} of {len(bad)} rotation keys are "
           f"not unit quaternions (lengths {float(np.nanmin(length)):.6g} to "
           f"{float(np.nanmax(length)):.6g})", at, count=int(bad.sum()) * channels)
