"""Input checks of the solver and the pose target it minimizes against.

Constructor arguments that are wrong raise ``ModelError`` (a scene is wrong); targets and
budgets that are wrong give a reason string, which the solver turns into an INVALID plan
(a request is wrong; the node must not die on it).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from jam_model.actuator import limit_point
from jam_model.errors import ModelError
from jam_model.params import SegmentParams

from ..plan_status import Status
from .rotations import quaternion_to_matrix, rotation_angle

#: Largest number of fibers per segment (2^q patterns are enumerated at construction).
MAX_FIBERS = 16


def check_base(base) -> np.ndarray:
    if base is None:
        return np.eye(4)
    try:
        B = np.array(base, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"base must be a 4x4 homogeneous transform, got {base!r}") from exc
    if B.shape != (4, 4) or not np.isfinite(B).all():
        raise ModelError(f"base must be a finite 4x4 homogeneous transform, got shape {B.shape}")
    R = B[:3, :3]
    if not np.allclose(B[3], [0, 0, 0, 1], atol=1e-9) or not np.allclose(R.T @ R, np.eye(3), atol=1e-6) \
            or np.linalg.det(R) < 0.0:
        raise ModelError("base must be a rigid transform: rotation part orthonormal with det +1, "
                         "last row (0, 0, 0, 1)")
    return B


def check_segments(segments) -> tuple:
    try:
        segs = tuple(segments)
    except TypeError as exc:
        raise ModelError(f"segments must be a sequence of SegmentParams, got {segments!r}") from exc
    if not segs:
        raise ModelError("segments must hold at least one SegmentParams, got an empty sequence")
    for i, s in enumerate(segs):
        if not isinstance(s, SegmentParams):
            raise ModelError(f"segments[{i}] must be a SegmentParams, got {type(s).__name__}")
        if s.n_fibers > MAX_FIBERS:
            raise ModelError(f"segments[{i}] has {s.n_fibers} fibers; the planner enumerates 2^q patterns "
                             f"and supports q <= {MAX_FIBERS}")
    return segs


def check_pressure_max(segs, ogden, pressure_max) -> float:
    if isinstance(pressure_max, (bool, np.bool_)) or not isinstance(pressure_max, (numbers.Real, np.floating,
                                                                                      np.integer)):
        raise ModelError(f"pressure_max must be a real number (Pa gauge), got {pressure_max!r}")
    pm = float(pressure_max)
    if not math.isfinite(pm) or not pm > 0.0:
        raise ModelError(f"pressure_max must be finite and > 0 Pa, got {pm!r}")
    for i, s in enumerate(segs):
        _, p_lim = limit_point(ogden, s.inner_radius, s.wall_thickness)
        if not pm < p_lim:
            raise ModelError(f"pressure_max = {pm:.6g} Pa must be strictly below the limit point P_max = "
                             f"{p_lim:.6g} Pa of segments[{i}] ({s.name}); it is {pm - p_lim:.6g} Pa beyond")
    return pm



@dataclass
class PoseTarget:
    position: np.ndarray          # (3,) in the chain base frame
    R: np.ndarray | None          # (3, 3) in the chain base frame, or None
    weight: float                 # m/rad (0 when R is None)


def vector_or_reason(name, value, n):
    try:
        v = np.array(value, dtype=float)
    except (TypeError, ValueError):
        return None, f"{name} must be {n} finite numbers, got {value!r}"
    if v.shape != (n,):
        return None, f"{name} must have shape ({n},), got shape {v.shape}"
    if not np.isfinite(v).all():
        return None, f"{name} must be finite, got {v.tolist()}"
    return v, None


#: m: a target coordinate beyond this is refused (a soft actuator is centimetres to metres long).
POSITION_LIMIT = 1e3


def parse_pose(position, orientation, orientation_weight, base):
    p, why = vector_or_reason("position", position, 3)
    if why:
        return None, why
    if float(np.max(np.abs(p))) > POSITION_LIMIT:
        # Finite but absurd (1e308 m): squares of it overflow in the search; no actuator is that large.
        return None, (f"position must be within {POSITION_LIMIT:g} m of the base frame's origin, got "
                      f"{float(np.max(np.abs(p))):.3g} m")
    try:
        w = float(orientation_weight)
    except (TypeError, ValueError):
        return None, f"orientation_weight must be a number >= 0 (m/rad), got {orientation_weight!r}"
    if not math.isfinite(w) or w < 0.0:
        return None, f"orientation_weight must be finite and >= 0 (m/rad), got {w!r}"
    Rb, tb = base[:3, :3], base[:3, 3]
    R = None
    if orientation is not None:
        q, why = vector_or_reason("orientation (quaternion x, y, z, w)", orientation, 4)
        if why:
            return None, why
        nq = float(np.linalg.norm(q))
        if not nq > 1e-9:
            return None, f"orientation quaternion has norm {nq:.3g}: cannot be normalized"
        R = Rb.T @ quaternion_to_matrix(q / nq)
    return PoseTarget(Rb.T @ (p - tb), R, w if R is not None else 0.0), None


def is_real(value) -> bool:
    """A real number (int, float, numpy scalar), not a bool nor a string that looks like one."""
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, (numbers.Real, np.floating, np.integer))


def is_integer(value) -> bool:
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, (numbers.Integral, np.integer))


def check_budget(max_time, max_candidates):
    """Reason why a pose budget is refused, or None (max_time in s, max_candidates a count)."""
    if max_time is not None:
        if not is_real(max_time) or not float(max_time) > 0.0:
            return f"max_time must be None or a number of seconds > 0, got {max_time!r}"
    if max_candidates is not None:
        if not is_integer(max_candidates) or int(max_candidates) < 1:
            return f"max_candidates must be None or an integer >= 1, got {max_candidates!r}"
    return None


def check_grid_points(grid_points):
    """Reason why a coarse grid size (points per segment) is refused, or None."""
    if not is_integer(grid_points) or int(grid_points) < 2:
        return f"grid_points must be an integer >= 2, got {grid_points!r}"
    return None


def pose_errors(tip_chain: np.ndarray, target: PoseTarget):
    """(position error m, orientation error rad, cost m) of a tip (chain base frame)."""
    pe = float(np.linalg.norm(tip_chain[:3, 3] - target.position))
    oe = float(rotation_angle(tip_chain[:3, :3], target.R)) if target.R is not None else 0.0
    return pe, oe, math.hypot(pe, target.weight * oe)


def pose_status(pe, oe, target, tol_p, tol_o, unreachable):
    if unreachable:
        return Status.UNREACHABLE
    ok = pe <= tol_p and (target.weight == 0.0 or oe <= tol_o)
    return Status.OK if ok else Status.APPROXIMATE
