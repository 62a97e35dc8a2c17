"""The rules skellod checks on its input, each a plain function defined once.

`build` and `validate` both call them: build repairs or refuses what they find, validate reports
it. Every tolerance is here, one per quantity, and follows the Khronos glTF-Validator where the
validator has one, so a file `validate --strict` passes is one the validator passes too.
"""

from __future__ import annotations

from dataclasses import dataclass

# A vertex's float32 weight sum may miss 1 by this much per weight summed (the glTF-Validator's
# rule: the rounding error of float32 additions).
WEIGHT_SUM_EPSILON = 2e-7
# |length - 1| allowed for a rotation key: slightly more than 8-bit quantization's error.
QUATERNION_TOLERANCE = 0.00769
# The last row of an inverse bind matrix must be exactly (0, 0, 0, 1), as the validator checks.
IBM_LAST_ROW = (0.0, 0.0, 0.0, 1.0)
# An inverse bind matrix whose smallest / largest singular value is at most this is singular.
SINGULAR_RATIO = 1e-6


@dataclass(frozen=True)
class Problem:
    """One problem a rule found: `code` is validate's code, `line` a sidecar line, `count` how
    many issues the Khronos glTF-Validator reports for it."""

    code: str
    message: str
    pointer: str | None = None
    line: int | None = None
    count: int = 1


def pointer(*parts) -> str:
    """RFC 6901 JSON pointer from path parts."""
    return "".join("/" + str(p).replace("~", "~0").replace("/", "~1") for p in parts)


def stored(gltf: dict, accessor: int) -> bool:
    """Whether an accessor stores values: one without a buffer view or sparse part is all zeros,
    and the glTF-Validator checks no data rule on it."""
    accessors = gltf.get("accessors", [])
    if not isinstance(accessor, int) or not 0 <= accessor < len(accessors):
        return True  # a dangling reference is another rule's finding
    return "bufferView" in accessors[accessor] or "sparse" in accessors[accessor]
