"""Chain plans for scenes with ``segment_model: equilibrium``, and the slip check (pure).

The chain solver plans with the paper's kinematic rule (fast, exact tables). In the equilibrium
model the same pattern bends more (finite fiber stiffness, docs/model.md), so a kinematic plan
would miss there by centimetres. For an equilibrium scene the planner therefore keeps the
solver's pattern and re-solves the chamber pressures (and, on a board with per-fiber vacuum, the
vacuums) in the equilibrium model (:mod:`jam_controller.graded`); the predicted tip and errors
are the equilibrium model's. Every such plan is checked against fiber slip (eq 17 at each
fiber's vacuum): refused (INVALID, with the reason) or reported, by ``slip_policy``.

With the kinematic model and one vacuum level the scene loader already proved that no pattern
slips up to ``pressure_max`` (``jam_model.scene``), so kinematic plans are not re-checked here.
SI units: m, rad, Pa, N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from jam_model.errors import ModelError
from jam_model.scene import Scene

from .graded import binary_direction_plan, capability_for, graded_direction_plan, pose_plan
from .plan_status import Status
from .slip_check import SLIP_POLICIES, plan_slip_reason

__all__ = ["ChainPlan", "SLIP_POLICIES", "check_slip", "equilibrium_direction", "equilibrium_pose"]


@dataclass
class ChainPlan:
    """What a chain plan needs to become a ScenePlan (scene base frame)."""

    status: Status
    patterns: list                        # one bool array per segment
    pressures: np.ndarray                 # Pa gauge
    tip: np.ndarray                       # (4, 4), scene base frame
    position_error: float = 0.0           # m
    orientation_error: float = 0.0        # rad
    message: str = ""
    vacuums: list | None = None           # per segment, per fiber Pa magnitudes (None: the scene's one level)
    slip_usage: float = 0.0               # 1, largest tension / slip tension
    extra: dict = field(default_factory=dict)


def _status(error: float, tolerance: float) -> Status:
    return Status.OK if error <= tolerance else Status.APPROXIMATE


def equilibrium_pose(scene: Scene, chain, result, position, tolerance: float, per_fiber: bool) -> ChainPlan:
    """Re-solve a kinematic pose plan's pressures in the equilibrium model. ``position``: m, scene frame."""
    segs = scene.chain_segments(chain)
    base = np.asarray(chain.base, dtype=float)
    local = np.linalg.solve(base, np.append(np.asarray(position, dtype=float), 1.0))[:3]
    cap = capability_for(scene, per_fiber=per_fiber)
    gp = pose_plan(scene, segs, result.patterns, local, cap, start_pressures=result.pressures, graded=per_fiber,
                   tolerance=tolerance)
    tip = base @ gp.tip
    error = float(np.linalg.norm(tip[:3, 3] - np.asarray(position, dtype=float)))
    status = gp.status if gp.status == Status.INVALID else _status(error, tolerance)
    return ChainPlan(status, list(gp.patterns), np.asarray(gp.pressures, dtype=float), tip, position_error=error,
                     message=f"equilibrium model: {gp.message}", vacuums=gp.vacuums if per_fiber else None)


def equilibrium_direction(scene: Scene, chain, result, direction, azimuth_mode: bool, tolerance: float,
                          per_fiber: bool) -> ChainPlan:
    """A direction in the equilibrium model. ``azimuth_mode`` on a one-segment chain: the pattern
    (and graded vacuums) nearest the azimuth at nominal pressure; otherwise the kinematic plan's
    pattern and pressure, evaluated (not re-solved) in the equilibrium model and honestly reported."""
    from jam_model.chain_model import chain_model

    segs = scene.chain_segments(chain)
    base = np.asarray(chain.base, dtype=float)
    v = base[:3, :3].T @ (np.asarray(direction, dtype=float) / np.linalg.norm(direction))
    if azimuth_mode and len(segs) == 1:
        azimuth = math.atan2(v[1], v[0])
        cap = capability_for(scene, per_fiber=per_fiber)
        gp = (graded_direction_plan(scene, azimuth, cap) if per_fiber else binary_direction_plan(scene, azimuth))
        return ChainPlan(_status(gp.error, tolerance) if gp.status != Status.INVALID else gp.status,
                         list(gp.patterns), np.asarray(gp.pressures, dtype=float), base @ gp.tip,
                         orientation_error=float(gp.error), message=f"equilibrium model: {gp.message}",
                         vacuums=gp.vacuums if per_fiber else None)
    vacuums = [np.where(np.asarray(p, bool), -scene.vacuum_pressure, 0.0) for p in result.patterns]
    pose = chain_model(scene, segs, result.patterns, result.pressures, vacuums, base=chain.base).pose
    tip = np.asarray(pose.tips[-1])
    z = tip[:3, 2]
    target = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    error = float(math.acos(max(-1.0, min(1.0, float(z @ target)))))
    return ChainPlan(_status(error, tolerance), list(result.patterns), np.asarray(result.pressures, dtype=float),
                     tip, orientation_error=error,
                     message=f"equilibrium model: the kinematic plan's pattern and pressure point "
                             f"{math.degrees(error):.2f} deg from the target (pointing directions are not re-solved "
                             f"in the equilibrium model; direction_mode azimuth is)")


def check_slip(scene: Scene, segments, plan: ChainPlan, policy: str, margin: float) -> ChainPlan:
    """The plan as ``policy`` leaves it: ``refuse`` makes a plan whose fibers would slip INVALID with
    the reason, ``report`` keeps it and says so, ``off`` does not check."""
    if policy == "off" or plan.status == Status.INVALID:
        return plan
    try:
        reason, usage = plan_slip_reason(scene, segments, plan.patterns, plan.pressures, plan.vacuums, margin)
    except ModelError as exc:     # no equilibrium for the plan: its fiber loads are unknown, so it is not safe
        reason, usage = f"the equilibrium model has no solution for this plan: {exc}", math.inf
    plan.slip_usage = float(usage)
    if reason is None:
        return plan
    if policy == "refuse":
        return ChainPlan(Status.INVALID, plan.patterns, plan.pressures, plan.tip, plan.position_error,
                         plan.orientation_error, f"refused, the fibers would slip: {reason}", plan.vacuums,
                         plan.slip_usage)
    plan.message += f"; warning, the fibers would slip: {reason}"
    return plan
