"""Transforms and stamps to and from message fields (duck-typed: no message import, no rclpy).

Hand-written on purpose: scipy's ``Rotation.from_matrix`` first orthogonalizes its input (an
SVD), about 0.2 ms a call, which was most of the planner's time per target (two poses per
plan). The matrices here come out of the kinematics orthonormal to 1e-12, so Shepperd's method
(pick the largest of w, x, y, z to divide by) is exact to rounding and ~50x faster. The tests
check it against scipy over random rotations.
"""

from __future__ import annotations

import math

__all__ = ["pose_from_matrix", "quaternion_from_matrix", "stamp_to_seconds"]


def quaternion_from_matrix(R) -> tuple[float, float, float, float]:
    """(x, y, z, w) of an orthonormal 3x3 rotation (nested sequences or an array), w >= 0."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = ((float(v) for v in row[:3]) for row in R[:3])
    trace = m00 + m11 + m22
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        w, x, y, z = 0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + m00 - m11 - m22, 0.0))
        w, x, y, z = (m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s
    elif m11 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + m11 - m00 - m22, 0.0))
        w, x, y, z = (m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s
    else:
        s = 2.0 * math.sqrt(max(1.0 + m22 - m00 - m11, 0.0))
        w, x, y, z = (m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if w < 0.0:
        norm = -norm
    return x / norm, y / norm, z / norm, w / norm


def pose_from_matrix(T, pose) -> None:
    """Fill a geometry_msgs/Pose from a 4x4 transform (m)."""
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in T[:3, 3])
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = quaternion_from_matrix(T)


def stamp_to_seconds(stamp) -> float:
    """s: a builtin_interfaces/Time."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)
