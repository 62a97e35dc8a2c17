"""Named targets for classes of runtime, for `validate --profile` and a sidecar's validate.profile."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Profile:
    """Named limits for a class of runtime; every limit is a budget a target platform imposes.

    `relaxed` lists codes that are warnings rather than errors on that runtime.
    """

    max_bones: int
    max_influences: int
    max_depth: int
    description: str
    relaxed: tuple[str, ...] = ()


PROFILES: dict[str, Profile] = {
    "mobile": Profile(64, 4, 32, "OpenGL ES / Vulkan on phones: 4 influences (one JOINTS_0 set), "
                                 "64 joints per skin so the palette fits a uniform buffer, "
                                 "joint chains at most 32 deep"),
    "webgl": Profile(128, 4, 32, "three.js and Babylon.js skin with one set of 4 influences; "
                                 "128 joints per skin keeps the per-frame bone texture upload and "
                                 "CPU update small; chains at most 32 deep"),
    "desktop": Profile(256, 8, 64, "desktop engines: 8 influences (two sets), 256 joints per skin "
                                   "(8-bit joint indices), chains at most 64 deep"),
    "renormalizing": Profile(256, 8, 64, "the desktop targets, for engines that renormalize skin "
                                         "weights on import: weights that do not sum to 1 are a "
                                         "warning, not an error",
                             relaxed=("weights-not-normalized",)),
}
