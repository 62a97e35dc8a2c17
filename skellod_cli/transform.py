"""Matrix and quaternion math over numpy arrays, shared by playback and the runtime reference.

Matrices are row-major numpy (..., 4, 4) float64 (`M @ p` with column vectors); glTF stores them
column-major as 16-element arrays (`column_major` converts). Quaternions are xyzw.
"""

from __future__ import annotations

import numpy as np

IDENTITY = np.eye(4)
# Below this sin(angle) slerp falls back to normalized lerp, which is exact in the limit.
SLERP_EPS = 1e-8


def slerp(a: np.ndarray, b: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Shortest-path spherical interpolation of unit quaternions a, b (T, 4) at u (T,); normalized."""
    dot = np.sum(a * b, axis=-1)
    b = np.where(dot[:, None] < 0, -b, b)
    dot = np.clip(np.abs(dot), 0.0, 1.0)
    theta = np.arccos(dot)
    sin = np.sin(theta)
    small = sin < SLERP_EPS
    safe = np.where(small, 1.0, sin)
    wa = np.where(small, 1.0 - u, np.sin((1.0 - u) * theta) / safe)
    wb = np.where(small, u, np.sin(u * theta) / safe)
    return normalize(wa[:, None] * a + wb[:, None] * b)


def normalize(q: np.ndarray) -> np.ndarray:
    """Rows scaled to unit length; zero rows become the identity quaternion (0, 0, 0, 1)."""
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    out = q / np.where(n > 0, n, 1.0)
    if q.shape[-1] == 4:
        out[..., 3] = np.where(n[..., 0] > 0, out[..., 3], 1.0)
    return out


def _rotation_into(out: np.ndarray, q: np.ndarray, scale: np.ndarray | None) -> None:
    """Write R(q) (columns times `scale` (..., 3) if given) into out (..., >=3, >=3)."""
    q = normalize(q)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = 2 * x * x, 2 * y * y, 2 * z * z
    xy, xz, yz, xw, yw, zw = 2 * x * y, 2 * x * z, 2 * y * z, 2 * x * w, 2 * y * w, 2 * z * w
    rows = ((1 - yy - zz, xy - zw, xz + yw),
            (xy + zw, 1 - xx - zz, yz - xw),
            (xz - yw, yz + xw, 1 - xx - yy))
    for i in range(3):
        for j in range(3):
            out[..., i, j] = rows[i][j] if scale is None else rows[i][j] * scale[..., j]


def trs_matrices(t: np.ndarray, r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(..., 4, 4) float64 T * R * S from translations (..., 3), xyzw rotations (..., 4), scales (..., 3)."""
    t = np.asarray(t, np.float64)
    out = np.empty(t.shape[:-1] + (4, 4))
    _rotation_into(out, np.asarray(r, np.float64), np.asarray(s, np.float64))
    out[..., :3, 3] = t
    out[..., 3, :3] = 0.0
    out[..., 3, 3] = 1.0
    return out


def column_major(values) -> np.ndarray:
    """(..., 4, 4) row-major matrices from glTF column-major 16-element arrays (..., 16)."""
    m = np.asarray(values, np.float64)
    return np.swapaxes(m.reshape(m.shape[:-1] + (4, 4)), -1, -2)


def decompose(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Translation (n, 3), xyzw rotation (n, 4), scale (n, 3) of affine matrices m (n, 4, 4).

    A negative determinant goes into the x scale; shear is dropped (TRS cannot hold it).
    """
    t = m[:, :3, 3].copy()
    basis = m[:, :3, :3]
    s = np.linalg.norm(basis, axis=1)
    s[np.linalg.det(basis) < 0, 0] *= -1
    rot = basis / np.where(s != 0, s, 1.0)[:, None, :]
    return t, matrix_quaternions(rot), s


def matrix_quaternions(m: np.ndarray) -> np.ndarray:
    """xyzw unit quaternions (n, 4) of rotation matrices m (n, 3, 3) (Shepperd's method)."""
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    diag = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2], tr], axis=1)
    pick = np.argmax(diag, axis=1)
    q = np.zeros((len(m), 4))
    for k in range(4):  # one formula per largest component, each numerically stable
        sel = pick == k
        if not sel.any():
            continue
        a = m[sel]
        if k == 3:
            w = np.sqrt(np.maximum(1 + tr[sel], 0)) / 2
            f = 4 * np.where(w > 0, w, 1)
            q[sel] = np.stack([(a[:, 2, 1] - a[:, 1, 2]) / f, (a[:, 0, 2] - a[:, 2, 0]) / f,
                               (a[:, 1, 0] - a[:, 0, 1]) / f, w], axis=1)
            continue
        i, j, h = k, (k + 1) % 3, (k + 2) % 3
        v = np.sqrt(np.maximum(1 + a[:, i, i] - a[:, j, j] - a[:, h, h], 0)) / 2
        f = 4 * np.where(v > 0, v, 1)
        out = np.empty((len(a), 4))
        out[:, i] = v
        out[:, j] = (a[:, j, i] + a[:, i, j]) / f
        out[:, h] = (a[:, h, i] + a[:, i, h]) / f
        out[:, 3] = (a[:, h, j] - a[:, j, h]) / f
        q[sel] = out
    return normalize(q)


def affine(m: np.ndarray) -> np.ndarray:
    """Matrices (..., 4, 4) with the last row forced to 0 0 0 1 (glTF requires affine IBMs)."""
    out = np.array(m, np.float64, copy=True)
    out[..., 3, :] = (0.0, 0.0, 0.0, 1.0)
    return out


def affine_inverse(m: np.ndarray) -> np.ndarray:
    """(..., 4, 4) float64 inverses of affine matrices m (..., 4, 4), last row taken as 0 0 0 1.

    A singular linear part (a joint scaled to zero) gets its pseudo-inverse instead of failing.
    """
    m = np.asarray(m, np.float64)
    a, t = m[..., :3, :3], m[..., :3, 3]
    flat = a.reshape(-1, 3, 3)
    inv = np.empty_like(flat)
    ok = np.abs(np.linalg.det(flat)) > 1e-300
    if ok.any():
        inv[ok] = np.linalg.inv(flat[ok])
    if not ok.all():
        inv[~ok] = np.linalg.pinv(flat[~ok])
    inv = inv.reshape(a.shape)
    out = np.zeros(m.shape)
    out[..., :3, :3] = inv
    out[..., :3, 3] = -(inv @ t[..., None])[..., 0]
    out[..., 3, 3] = 1.0
    return out
