"""The rigid transform from the actuator's base frame to a motion-capture frame (pure).

A motion-capture system reports the tip in its own world frame: ``p_mocap = R p_base + t``.
:func:`kabsch` is the least-squares rigid registration of two point sets (scipy's
``Rotation.align_vectors`` on the centred points, the Kabsch solution), the start of the fit,
which then refines ``R`` and ``t`` together with the model's constants (:mod:`.fit`).
:class:`RigidTransform` holds ``R`` and ``t`` and says them as xyz (m) and roll-pitch-yaw (rad,
fixed axes x, y, z, as a scene's ``base_rpy``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["RigidTransform", "kabsch"]


@dataclass(frozen=True)
class RigidTransform:
    """p_mocap = rotation p_base + translation."""

    rotation: Rotation
    translation: np.ndarray          # (3,) m

    @classmethod
    def identity(cls) -> "RigidTransform":
        return cls(Rotation.identity(), np.zeros(3))

    @classmethod
    def from_xyz_rpy(cls, xyz, rpy) -> "RigidTransform":
        return cls(Rotation.from_euler("xyz", rpy), np.asarray(xyz, dtype=float))

    def apply(self, points) -> np.ndarray:
        """(m, 3) points in the base frame -> the mocap frame (m)."""
        return self.rotation.apply(np.asarray(points, dtype=float)) + self.translation

    @property
    def xyz(self) -> tuple[float, float, float]:
        return tuple(float(v) for v in self.translation)

    @property
    def rpy(self) -> tuple[float, float, float]:
        """rad, roll-pitch-yaw about the fixed x, y, z axes."""
        return tuple(float(v) for v in self.rotation.as_euler("xyz"))

    def angle_to(self, other: "RigidTransform") -> float:
        """rad, the angle of the rotation between this transform's and ``other``'s."""
        return float((self.rotation * other.rotation.inv()).magnitude())


def kabsch(base_points, mocap_points) -> tuple[RigidTransform, float]:
    """The rigid transform that maps ``base_points`` ((m, 3), m) closest to ``mocap_points`` in
    least squares, and the rms distance left (m). Needs three points not on one line."""
    a = np.asarray(mocap_points, dtype=float)
    b = np.asarray(base_points, dtype=float)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 3 or len(a) < 3:
        raise ValueError(f"registration needs at least 3 pairs of 3-d points, got shapes {a.shape} and {b.shape}")
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    if np.linalg.matrix_rank(b - cb, tol=1e-9) < 2:
        raise ValueError("registration needs tips that are not all on one line (bend the actuator in two "
                         "directions at least)")
    rotation, _ = Rotation.align_vectors(a - ca, b - cb)
    transform = RigidTransform(rotation, ca - rotation.apply(cb))
    rms = float(np.sqrt(np.mean(np.sum((transform.apply(b) - a) ** 2, axis=1))))
    return transform, rms
