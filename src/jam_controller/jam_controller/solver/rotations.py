"""Angles and rotations used by the solver: circular distances, the angle between vectors and
between rotations (accurate near 0), rotation vectors (Shepperd's quaternion), quaternions."""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def circ_dist(a, b):
    """|a - b| on the circle, in [0, pi]."""
    d = np.mod(np.asarray(a, dtype=float) - np.asarray(b, dtype=float) + math.pi, TWO_PI) - math.pi
    return np.abs(d)


def wrap_angle(a):
    """a wrapped to (-pi, pi]."""
    return math.pi - np.mod(math.pi - np.asarray(a, dtype=float), TWO_PI)


def angle_between(u, v) -> float:
    """Angle (rad) between two 3-vectors, accurate near 0 and pi."""
    ux, uy, uz = float(u[0]), float(u[1]), float(u[2])
    vx, vy, vz = float(v[0]), float(v[1]), float(v[2])
    cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), ux * vx + uy * vy + uz * vz)


def rotation_angle(Ra, Rb):
    """Angle (rad) of Ra^T Rb, accurate near 0 (uses the skew part as well as the trace)."""
    M = np.swapaxes(Ra, -1, -2) @ Rb
    tr = M[..., 0, 0] + M[..., 1, 1] + M[..., 2, 2]
    s = np.stack([M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]], -1)
    return np.arctan2(0.5 * np.linalg.norm(s, axis=-1), 0.5 * (tr - 1.0))


def rotation_vectors(M):
    """Rotation vectors (B, 3) of rotation matrices (B, 3, 3) via Shepperd's quaternion."""
    m00, m11, m22 = M[:, 0, 0], M[:, 1, 1], M[:, 2, 2]
    tr = m00 + m11 + m22
    cand = np.stack([tr, m00, m11, m22], axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((M.shape[0], 4))          # (w, x, y, z)
    # case 0: w largest
    for case in range(4):
        sel = k == case
        if not sel.any():
            continue
        A = M[sel]
        if case == 0:
            t = 1.0 + A[:, 0, 0] + A[:, 1, 1] + A[:, 2, 2]
            s = 0.5 / np.sqrt(t)
            q[sel] = np.stack([0.25 / s, (A[:, 2, 1] - A[:, 1, 2]) * s, (A[:, 0, 2] - A[:, 2, 0]) * s,
                               (A[:, 1, 0] - A[:, 0, 1]) * s], 1)
        elif case == 1:
            t = 1.0 + A[:, 0, 0] - A[:, 1, 1] - A[:, 2, 2]
            s = 0.5 / np.sqrt(t)
            q[sel] = np.stack([(A[:, 2, 1] - A[:, 1, 2]) * s, 0.25 / s, (A[:, 0, 1] + A[:, 1, 0]) * s,
                               (A[:, 0, 2] + A[:, 2, 0]) * s], 1)
        elif case == 2:
            t = 1.0 - A[:, 0, 0] + A[:, 1, 1] - A[:, 2, 2]
            s = 0.5 / np.sqrt(t)
            q[sel] = np.stack([(A[:, 0, 2] - A[:, 2, 0]) * s, (A[:, 0, 1] + A[:, 1, 0]) * s, 0.25 / s,
                               (A[:, 1, 2] + A[:, 2, 1]) * s], 1)
        else:
            t = 1.0 - A[:, 0, 0] - A[:, 1, 1] + A[:, 2, 2]
            s = 0.5 / np.sqrt(t)
            q[sel] = np.stack([(A[:, 1, 0] - A[:, 0, 1]) * s, (A[:, 0, 2] + A[:, 2, 0]) * s,
                               (A[:, 1, 2] + A[:, 2, 1]) * s, 0.25 / s], 1)
    q *= np.where(q[:, :1] < 0.0, -1.0, 1.0)
    v = q[:, 1:]
    nv = np.linalg.norm(v, axis=1)
    ang = 2.0 * np.arctan2(nv, q[:, 0])
    scale = np.where(nv > 1e-300, ang / np.where(nv > 1e-300, nv, 1.0), 2.0)
    return v * scale[:, None]


def quaternion_to_matrix(q) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(c) for c in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
