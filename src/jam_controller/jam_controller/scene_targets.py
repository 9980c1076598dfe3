"""Targets of the scenes that are not a chain pose: fiber stiffness, grasp modes, membrane shapes.

Pure (no rclpy, no messages). Each returns a :class:`ScenePlan`: what to send to every channel,
what the model predicts, how far that is from the target, and a status with the same values
as ``jam_interfaces/Plan``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from jam_model.channels import fiber_channel
from jam_model.errors import ModelError
from jam_model.scene import MEMBRANE_CHAMBER, Scene

from .fiber_limits import stop_at_strain_limit
from .plan_status import Status

__all__ = ["GRASP_MODES", "ScenePlan", "grasp_directions", "plan_grasp", "plan_shape", "plan_stiffness"]

GRASP_MODES = ("pinch", "hook", "twist")


@dataclass
class ScenePlan:
    status: Status
    fibers: dict[str, bool] = field(default_factory=dict)       # channel -> jammed
    chambers: dict[str, float] = field(default_factory=dict)    # chamber -> Pa gauge
    vacuum_pressure: float = 0.0                                 # Pa gauge (0: no fiber jammed)
    chain_tips: list = field(default_factory=list)               # (4, 4) per chain planned, scene base frame
    chain_indices: list = field(default_factory=list)            # which scene chains chain_tips belong to
    position_error: float = 0.0                                  # m
    position_error_std: float = 0.0          # m, from a calibrated scene's parameter covariance (0: not known)
    orientation_error: float = 0.0                               # rad
    value_error: float = 0.0                                     # target's own unit (N/m, 1/m)
    solve_time: float = 0.0                                      # s
    candidates: int = 0
    message: str = ""
    fiber_vacuum: dict[str, float] = field(default_factory=dict)  # channel -> Pa gauge (per-fiber boards only)
    slip_usage: float = 0.0                                      # 1, largest tension / slip tension (0: not checked)
    pose_target: tuple | None = None        # pose plans: (position (3,) m, quaternion or None, weight m/rad)
    steps: list = field(default_factory=list)   # jam-timing plans: sequence.SequenceStep in order (empty: static)
    static_error: float = 0.0               # rad, the best static plan's direction error (jam-timing plans)
    relock: object = None                   # jam-timing plans: lock pressures {channel: Pa} -> (chambers, locks, tip)


def invalid(reason: str, started: float | None = None) -> ScenePlan:
    return ScenePlan(Status.INVALID, message=reason,
                     solve_time=0.0 if started is None else time.perf_counter() - started)


# ------------------------------------------------------------------ fiber scene
def plan_stiffness(scene: Scene, target: float, tolerance: float = 1e-3) -> ScenePlan:
    """A target stiffness (N/m) -> the vacuum level that gives it (relative tolerance ``tolerance``).

    Reachable stiffnesses run from the unjammed value (vacuum 0) up to the jammed value at the
    scene's strongest vacuum ``vacuum_pressure``; outside that the nearest end is returned,
    APPROXIMATE, with the error. Below the jam threshold the fiber counts as unjammed.
    """
    from jam_model.fiber import fiber_stiffness, vacuum_for_stiffness

    started = time.perf_counter()
    if not isinstance(target, (int, float)) or not math.isfinite(target) or target <= 0:
        return invalid(f"target stiffness must be a finite number > 0 N/m, got {target!r}", started)
    params = scene.fiber
    dp_max = -scene.vacuum_pressure
    k_free = fiber_stiffness(params, vacuum_pa=0.0).unjammed
    k_low = fiber_stiffness(params, vacuum_pa=scene.jam_threshold * (1 + 1e-9)).jammed
    k_high = fiber_stiffness(params, vacuum_pa=dp_max).jammed
    names = list(scene.fibers) or list(scene.fiber_names)
    if target <= 0.5 * (k_free + k_low):      # closer to the unjammed fiber than to the weakest jam
        jam, dp, achieved = False, 0.0, k_free
    elif target <= k_low:                     # between: the weakest vacuum that still counts as jammed
        jam, dp, achieved = True, scene.jam_threshold * (1 + 1e-9), k_low
    elif target >= k_high:
        jam, dp, achieved = True, dp_max, k_high
    else:
        jam = True
        dp = float(vacuum_for_stiffness(params, target))
        achieved = fiber_stiffness(params, vacuum_pa=dp).jammed
    error = abs(achieved - target)
    ok = error <= tolerance * target
    status = Status.OK if ok else Status.APPROXIMATE
    if ok:
        message = f"vacuum {dp / 1e3:.3f} kPa gives {achieved:.4g} N/m"
    else:
        message = (f"{target:.4g} N/m is outside the reachable range [{k_free:.4g} unjammed, "
                   f"{k_low:.4g} .. {k_high:.4g} N/m jammed at up to {dp_max / 1e3:.1f} kPa]: "
                   f"closest {achieved:.4g} N/m, {error:.4g} N/m off")
    return ScenePlan(status, fibers={n: jam for n in names}, vacuum_pressure=-dp if jam else 0.0,
                     value_error=error, solve_time=time.perf_counter() - started, candidates=1,
                     message=message)


# ------------------------------------------------------------------ gripper
def grasp_directions(scene: Scene, mode: str) -> list[np.ndarray]:
    """For each chain (finger), the bend direction of the mode as a unit vector in the scene
    frame: ``pinch`` toward the palm axis (z), ``hook`` away from it, ``twist`` tangential, all
    the same way (counterclockwise seen from +z). Each lies in its finger's base xy-plane when
    the finger hangs along the axis, as in the gripper scene."""
    if mode not in GRASP_MODES:
        raise ModelError(f"unknown grasp mode {mode!r}; known: {list(GRASP_MODES)}")
    out = []
    for chain in scene.chains:
        radial = chain.base[:3, 3].copy()
        radial[2] = 0.0
        norm = np.linalg.norm(radial)
        if norm < 1e-9:
            raise ModelError(f"chain {chain.name!r} sits on the palm axis: pinch/hook/twist are undefined")
        radial /= norm
        tangential = np.cross([0.0, 0.0, 1.0], radial)
        out.append({"pinch": -radial, "hook": radial, "twist": tangential}[mode])
    return out


def plan_grasp(scene: Scene, solvers, mode: str) -> ScenePlan:
    """A grasp mode -> one direction plan per finger at the nominal pressure (the solvers plan
    in the scene frame: each was built with its finger's base)."""
    started = time.perf_counter()
    try:
        directions = grasp_directions(scene, mode)
    except ModelError as exc:
        return invalid(str(exc), started)
    plan = ScenePlan(Status.OK, vacuum_pressure=scene.vacuum_pressure)
    worst = Status.OK
    limited = []
    for chain, solver, direction in zip(scene.chains, solvers, directions):
        result = solver.solve_direction(direction, use_nominal_pressure=True)
        if result.status == Status.INVALID:
            return invalid(f"finger {chain.name}: {result.message}", started)
        worst = max(worst, result.status)
        segments = scene.chain_segments(chain)
        pressures, stopped = stop_at_strain_limit(scene, segments, result.patterns, result.pressures)
        tip = np.asarray(result.tip, dtype=float)                     # solver tips are in the scene frame
        if stopped:
            from jam_model.chain_model import chain_model

            vac = [np.where(np.asarray(p, bool), -scene.vacuum_pressure, 0.0) for p in result.patterns]
            model = chain_model(scene, segments, result.patterns, pressures, vac, base=chain.base)
            tip = np.asarray(model.pose.tips[-1])
            worst = max(worst, Status.APPROXIMATE)
            limited.append(f"finger {chain.name}: {stopped}")
        for seg, pattern, pressure in zip(segments, result.patterns, pressures):
            for j, jam in enumerate(pattern):
                plan.fibers[fiber_channel(seg.name, j)] = bool(jam)
            plan.chambers[seg.name] = float(pressure)
        plan.chain_tips.append(tip)
        plan.chain_indices.append(len(plan.chain_indices))
        plan.orientation_error = max(plan.orientation_error, float(result.orientation_error))
        plan.candidates += int(result.candidates)
    plan.status = worst
    plan.solve_time = time.perf_counter() - started
    plan.message = f"{mode}: {len(scene.chains)} fingers, worst direction error {math.degrees(plan.orientation_error):.2f} deg"
    if limited:
        plan.message += "; stopped at the fiber strain limit: " + "; ".join(limited)
    return plan


# ------------------------------------------------------------------ membrane
def plan_shape(scene: Scene, shape: str, magnitude: float | None = None, tolerance: float = 1e-3) -> ScenePlan:
    """A shape class (flat, cylinder, dome, saddle) and a curvature magnitude (1/m, largest
    |principal curvature|) -> the fiber pattern and the chamber pressure that give it.

    No magnitude (None or 0): the nominal pressure. Beyond pressure_max the plan stops there,
    APPROXIMATE, with the error.
    """
    from scipy.optimize import brentq

    from jam_model.membrane import membrane_shape_for_pattern
    from jam_model.membrane_patterns import TARGET_NAMES, pattern_for

    started = time.perf_counter()
    if shape not in TARGET_NAMES:
        return invalid(f"unknown shape class {shape!r}; known: flat, cylinder, dome, saddle", started)
    if magnitude is not None and (not math.isfinite(magnitude) or magnitude < 0):
        return invalid(f"curvature magnitude must be finite and >= 0 1/m, got {magnitude!r}", started)
    spec = scene.membrane
    case = TARGET_NAMES[shape]
    fibers = pattern_for(shape)

    def curvature_at(pressure: float) -> float:
        s = membrane_shape_for_pattern(fibers, spec.free_stretch(pressure), spec.thickness,
                                       radius=spec.radius, n=3)
        return float(max(abs(s.principal_curvatures[0]), abs(s.principal_curvatures[1])))

    p_max = scene.pressure_max
    if case == "flat":
        pressure, achieved, wanted = 0.0, 0.0, 0.0 if magnitude is None else magnitude
    elif not magnitude:
        pressure = scene.nominal_pressure
        achieved = wanted = curvature_at(pressure)
    else:
        wanted = magnitude
        top = curvature_at(p_max)
        if magnitude >= top:
            pressure, achieved = p_max, top
        else:
            pressure = brentq(lambda p: curvature_at(p) - magnitude, 0.0, p_max, xtol=1e-9, rtol=1e-12)
            achieved = curvature_at(pressure)
    error = abs(achieved - wanted)
    ok = error <= tolerance * max(wanted, 1e-12) or error < 1e-12
    message = (f"{shape}: curvature {achieved:.4g} 1/m at {pressure / 1e3:.3f} kPa" if ok else
               f"{shape}: {wanted:.4g} 1/m needs more than pressure_max {p_max / 1e3:.1f} kPa; "
               f"closest {achieved:.4g} 1/m, {error:.4g} 1/m off")
    jammed_any = any(fibers.values())
    return ScenePlan(Status.OK if ok else Status.APPROXIMATE, fibers=fibers,
                     chambers={MEMBRANE_CHAMBER: float(pressure)},
                     vacuum_pressure=scene.vacuum_pressure if jammed_any else 0.0, value_error=error,
                     solve_time=time.perf_counter() - started, candidates=1, message=message)
