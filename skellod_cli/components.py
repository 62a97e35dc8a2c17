"""glTF accessor component types: their numbers and the numpy dtypes they store."""

from __future__ import annotations

import numpy as np

BYTE, UNSIGNED_BYTE, SHORT, UNSIGNED_SHORT, UNSIGNED_INT, FLOAT = 5120, 5121, 5122, 5123, 5125, 5126

DTYPES = {
    BYTE: np.dtype("<i1"),
    UNSIGNED_BYTE: np.dtype("<u1"),
    SHORT: np.dtype("<i2"),
    UNSIGNED_SHORT: np.dtype("<u2"),
    UNSIGNED_INT: np.dtype("<u4"),
    FLOAT: np.dtype("<f4"),
}
COMPONENT_TYPES = {dtype: ctype for ctype, dtype in DTYPES.items()}
# Buffer view targets: vertex data and indices.
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
# Largest stored value of each normalized integer type, the divisor that maps it to 1.0.
NORM_MAX = {BYTE: 127, UNSIGNED_BYTE: 255, SHORT: 32767, UNSIGNED_SHORT: 65535}
