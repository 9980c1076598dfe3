"""A target in, a plan out: the planner node's planning, for every kind of target a scene takes (pure:
no rclpy; targets are read duck-typed, ``.x``/``.y``/``.z`` vectors and poses with ``.position`` and
``.orientation``).

- direction and pose targets: one chain (``target_chain``) of an ``actuator`` scene, by its
  :class:`~jam_controller.solver.ChainSolver`; with ``segment_model: equilibrium`` re-solved and
  slip-checked in that model (:mod:`jam_controller.equilibrium_plans`); every chain plan held to the
  fiber limits (:mod:`jam_controller.fiber_limits`);
- grasp modes (scenes with several chains), stiffness (fiber scene) and shapes (membrane scene):
  :mod:`jam_controller.scene_targets`.

Plans stay within ``[0, pressure_max - trim_headroom]``. With ``tip_feedback: measured`` the node can
correct the model by measured tips (:meth:`ScenePlanner.correct`): pose targets are then planned with
the corrected model. A target that cannot be planned gives an INVALID plan with the reason, never an
exception (:meth:`ScenePlanner.safely`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from ..plan_status import Status
from ..scene_targets import ScenePlan, invalid
from .tip_model import chain_tips, corrected_scene
from jam_model.channels import fiber_channel

__all__ = ["DIRECTION_MODES", "PlannerSettings", "ScenePlanner", "TargetType"]

DIRECTION_MODES = ("pointing", "azimuth")


class TargetType:
    """jam_interfaces/Solve's (and ReachTarget's) TARGET_* constants."""

    DIRECTION, POSE, MODE, STIFFNESS, SHAPE = 0, 1, 2, 3, 4


@dataclass(frozen=True)
class PlannerSettings:
    """What the planner is told (the planner node's parameters of the same names)."""

    position_tolerance: float = 1e-3     # m: a pose plan within this of the target is OK
    orientation_tolerance: float = 0.02  # rad: a direction (or weighted orientation) within this is OK
    value_tolerance: float = 1e-3        # 1: relative tolerance of stiffness and curvature targets
    max_solve_time: float = 0.05         # s: time budget of one pose solve
    direction_mode: str = "pointing"     # pointing | azimuth (DIRECTION_MODES)
    trim_headroom: float = 500.0         # Pa: plans stay below pressure_max by this
    slip_policy: str = "refuse"          # refuse | report | off (jam_model.slip.SLIP_POLICIES)
    per_fiber_vacuum: bool = False       # the board regulates one vacuum per fiber
    target_chain: str = ""               # chain that direction and pose targets move ('' : the first)
    jam_timing: bool = False             # plan direction targets of one-segment chains with jam timing too
    jam_timeout: float = 2.0             # s: a jam-timing step whose jam is not confirmed within this fails


class ScenePlanner:
    """Plans for one scene. ``settings`` can change at run time (:meth:`configure`); building the chain
    solvers may raise ValueError with the reason (an unknown ``target_chain``, a solver that cannot be made)."""

    def __init__(self, scene, settings: PlannerSettings):
        self.scene, self.settings = scene, settings
        if settings.direction_mode not in DIRECTION_MODES:
            raise ValueError(f"parameter 'direction_mode' = {settings.direction_mode!r}: use pointing or azimuth")
        self.model_scene = scene             # the scene, or with the Ogden unit fitted to measured tips
        self.unit_fit = None                 # the last fit (tip_feedback measured), for people
        self.corrected_solvers = None        # ChainSolvers on model_scene, once it differs from the scene
        self.solvers = []
        self.chain_index = 0
        # /tf_static as the planner heard it: a target in a frame it connects to the base frame is planned
        # in the base frame (jam_model.tf_tree.StaticTree; static transforms only)
        from jam_model.tf_tree import StaticTree

        self.frames = StaticTree()
        if scene.has("actuator"):
            names = [c.name for c in scene.chains]
            target = settings.target_chain or names[0]
            if target not in names:
                raise ValueError(f"parameter 'target_chain' = {target!r}: the scene's chains are {names}")
            try:
                self.solvers = self._solvers(scene)
            except Exception as exc:
                raise ValueError(f"cannot build the solver: {exc}") from exc
            self.chain_index = names.index(target)

    @property
    def planning_max(self) -> float:
        """Pa: the highest chamber pressure a plan may have (the rest is the closed loop's to trim)."""
        return self.scene.pressure_max - self.settings.trim_headroom

    def _solvers(self, scene) -> list:
        from ..solver import ChainSolver

        s, top = self.settings, self.planning_max
        return [ChainSolver(scene.chain_segments(c), scene.ogden, top, base=c.base,
                            position_tolerance=s.position_tolerance, orientation_tolerance=s.orientation_tolerance,
                            nominal_pressure=min(scene.nominal_pressure, top)) for c in scene.chains]

    def configure(self, **changes) -> None:
        self.settings = replace(self.settings, **changes)
        for solver in self.solvers:
            solver.position_tolerance = self.settings.position_tolerance
            solver.orientation_tolerance = self.settings.orientation_tolerance

    def _equilibrium(self) -> bool:
        return self.scene.segment_model == "equilibrium"

    # ------------------------------------------------------------------ the model corrected by measured tips
    def correct(self, fit) -> None:
        """Plan pose targets with the scene whose Ogden unit and fiber radii are ``fit``'s
        (tip_feedback.MismatchFit); may raise ValueError (a solver that cannot be made), and then
        changes nothing."""
        self.use_correction(fit, *self.prepare_correction(fit))

    def prepare_correction(self, fit) -> tuple:
        """(scene, solvers) of ``fit``'s correction, changing nothing (the slow part: solvers are built)."""
        scene = corrected_scene(self.scene, fit.unit, fit.radius_scale)
        return scene, self._solvers(scene)

    def use_correction(self, fit, scene, solvers) -> None:
        self.model_scene, self.corrected_solvers, self.unit_fit = scene, solvers, fit

    def reset_model(self) -> None:
        """Plan with the scene's own model again."""
        self.model_scene, self.corrected_solvers, self.unit_fit = self.scene, None, None

    # ------------------------------------------------------------------ targets
    def safely(self, make_plan: Callable[[], ScenePlan], on_error: Callable[[str], None] | None = None) -> ScenePlan:
        """``make_plan()``, or an INVALID plan naming the exception (told to ``on_error`` too); its solve time."""
        started = time.perf_counter()
        try:
            plan = make_plan()
        except Exception as exc:  # never die on a target
            if on_error is not None:
                on_error(f"planning failed: {type(exc).__name__}: {exc}")
            plan = invalid(f"internal error: {type(exc).__name__}: {exc}")
        if not plan.solve_time:
            plan.solve_time = time.perf_counter() - started
        return plan

    def request(self, request, frame_id: str) -> ScenePlan:
        """A plan for a Solve request or a reach_target goal (the same target fields); never raises."""
        handlers = {
            TargetType.DIRECTION: lambda: self.direction(frame_id, request.direction),
            TargetType.POSE: lambda: self.pose(frame_id, request.pose, request.orientation_weight),
            TargetType.MODE: lambda: self.mode(request.mode),
            TargetType.STIFFNESS: lambda: self.stiffness(request.stiffness),
            TargetType.SHAPE: lambda: self.shape(request.mode, request.magnitude),
        }
        handler = handlers.get(request.target_type)
        if handler is None:
            return invalid(f"unknown target_type {request.target_type}; known: 0 direction, 1 pose, "
                           f"2 mode, 3 stiffness, 4 shape")
        return self.safely(handler)

    def add_static_transforms(self, transforms) -> list[str]:
        """Static transforms heard (geometry_msgs/TransformStamped, duck-typed): the frames a target may be given
        in. Returns why each one refused was (a non-unit rotation, a frame with two parents, ...)."""
        from jam_model.errors import ModelError
        from jam_model.tf_tree import FrameTransform

        from .plan_messages import transform_matrix

        refused = []
        for t in transforms:
            try:
                self.frames.add(FrameTransform(t.header.frame_id, t.child_frame_id, transform_matrix(t)))
            except (ModelError, ValueError) as exc:
                refused.append(str(exc))
        return refused

    def _in_base(self, frame_id: str) -> tuple[np.ndarray | None, str | None]:
        """(the pose of ``frame_id`` in the base frame, None) or (None, why it cannot be planned): the base
        frame (or an empty frame id) itself, or a frame /tf_static connects to it."""
        if not frame_id or frame_id == self.scene.frame_id:
            return np.eye(4), None
        pose = self.frames.pose_in(self.scene.frame_id, frame_id)
        if pose is None:
            known = sorted(self.frames.frames)
            return None, (f"target frame '{frame_id[:100]}' is not the base frame '{self.scene.frame_id}' and no "
                          f"/tf_static transform connects them (static frames heard: "
                          f"{', '.join(known[:12]) if known else 'none'})")
        return pose, None

    def direction(self, frame_id: str, vector) -> ScenePlan:
        if not self.solvers:
            return invalid(f"scene '{self.scene.name}' has no actuator: direction targets do not apply")
        frame, reason = self._in_base(frame_id)
        if reason:
            return invalid(reason)
        s, scene = self.settings, self.scene
        azimuth = s.direction_mode == "azimuth"
        target = [vector.x, vector.y, vector.z]
        if frame_id and frame_id != scene.frame_id:      # (the base frame's targets as given, bit for bit)
            target = (frame[:3, :3] @ np.array(target, dtype=float)).tolist()
        result = self.solvers[self.chain_index].solve_direction(target, use_nominal_pressure=azimuth)
        refine = None
        if self._equilibrium():
            from ..equilibrium_plans import equilibrium_direction

            def refine(chain, r):
                return equilibrium_direction(scene, chain, r, target, azimuth, s.orientation_tolerance,
                                             s.per_fiber_vacuum)
        chain = scene.chains[self.chain_index]

        def errors_of(tip):
            z, t = np.asarray(tip)[:3, 2], np.asarray(target, dtype=float)
            if azimuth:       # only the azimuth about the chain's axis counts
                zl, tl = chain.base[:3, :3].T @ z, chain.base[:3, :3].T @ t
                d = math.atan2(zl[1], zl[0]) - math.atan2(tl[1], tl[0])
                return None, abs((d + math.pi) % (2.0 * math.pi) - math.pi)
            return None, math.acos(max(-1.0, min(1.0, float(z @ t) / float(np.linalg.norm(t)))))

        plan = self._from_chain(self.chain_index, result, refine, errors_of=errors_of)
        if s.jam_timing and not azimuth:
            from .jam_plans import jam_timing_direction

            timed = jam_timing_direction(scene, self.chain_index, target, self.planning_max, plan,
                                         s.orientation_tolerance, s.jam_timeout)
            if timed is not None:
                return timed
        return plan

    def pose(self, frame_id: str, pose, orientation_weight: float = 0.0) -> ScenePlan:
        if not self.solvers:
            return invalid(f"scene '{self.scene.name}' has no actuator: pose targets do not apply")
        frame, reason = self._in_base(frame_id)
        if reason:
            return invalid(reason)
        if not math.isfinite(orientation_weight) or orientation_weight < 0:
            return invalid(f"orientation_weight must be finite and >= 0 m/rad, got {orientation_weight}")
        p, q = pose.position, pose.orientation
        orientation = [q.x, q.y, q.z, q.w] if orientation_weight > 0 else None
        if orientation is not None:
            norm = math.sqrt(sum(v * v for v in orientation))
            if not math.isfinite(norm) or abs(norm - 1.0) > 1e-3:
                return invalid(f"orientation quaternion (x, y, z, w) = {tuple(orientation)} has norm {norm:.6g}: "
                               f"give a unit quaternion with orientation_weight {orientation_weight:g} m/rad "
                               f"(or orientation_weight 0 to ignore it)")
        position = (float(p.x), float(p.y), float(p.z))
        if frame_id and frame_id != self.scene.frame_id:  # (the base frame's targets as given, bit for bit)
            position = tuple(float(v) for v in frame[:3, :3] @ np.array(position) + frame[:3, 3])
            if orientation is not None:
                from scipy.spatial.transform import Rotation

                orientation = (Rotation.from_matrix(frame[:3, :3]) * Rotation.from_quat(orientation)).as_quat().tolist()
        return self.solve_pose(position, orientation, orientation_weight)

    def solve_pose(self, position, orientation, orientation_weight: float) -> ScenePlan:
        """A pose plan for the target chain with the model that plans now: the scene's, or with a
        correction by measured tips (:meth:`correct`), the corrected one."""
        s = self.settings
        corrected = self.corrected_solvers is not None
        scene = self.model_scene if corrected else self.scene
        solvers = self.corrected_solvers if corrected else self.solvers
        result = solvers[self.chain_index].solve_pose(list(position), orientation,
                                                      orientation_weight=orientation_weight, max_time=s.max_solve_time)
        refine = None
        if self._equilibrium():
            from ..equilibrium_plans import equilibrium_pose

            def refine(chain, r):
                return equilibrium_pose(scene, chain, r, list(position), s.position_tolerance, s.per_fiber_vacuum)

        def errors_of(tip):
            return float(np.linalg.norm(np.asarray(tip)[:3, 3] - np.asarray(position, dtype=float))), None

        plan = self._from_chain(self.chain_index, result, refine, scene, errors_of)
        plan.pose_target = (tuple(position), orientation, orientation_weight)
        self._calibrated_std(plan)
        if corrected and plan.message:
            plan.message += f" (model corrected by measured tips: {self.unit_fit.text()})"
        return plan

    def _calibrated_std(self, plan: ScenePlan) -> None:
        """A calibrated scene's parameter covariance through the model's Jacobian (first order): the predicted
        tip's standard deviation (the root of its covariance's trace), on the plan and in its message. (Along
        the predicted error it would vanish at an optimum: the error is normal to the tips the pressures
        reach, and the constants move the tip along those.)"""
        if plan.status not in (Status.OK, Status.APPROXIMATE) or not plan.chain_tips or \
                self.scene.calibration is None or self.scene.calibration.covariance_matrix is None:
            return
        from ..calibration.uncertainty import tip_uncertainty

        chain = self.scene.chains[self.chain_index].name
        jammed = [name for name, on in plan.fibers.items() if on]
        vacuum = plan.vacuum_pressure if plan.vacuum_pressure else None
        u = tip_uncertainty(self.scene, chain, jammed, plan.chambers, vacuum)
        if u is None:
            return
        plan.position_error_std = u.std
        plan.message += f"; calibration: tip +- {plan.position_error_std * 1e3:.3g} mm (1 sigma)"

    def mode(self, mode: str) -> ScenePlan:
        if len(self.solvers) < 2:
            return invalid(f"scene '{self.scene.name}' has no named modes (a gripper's pinch, hook, twist)")
        from ..scene_targets import plan_grasp

        return plan_grasp(self.scene, self.solvers, mode)

    def stiffness(self, stiffness: float) -> ScenePlan:
        if not self.scene.has("fiber"):
            return invalid(f"scene '{self.scene.name}' has no fiber component: stiffness targets do not apply")
        from ..scene_targets import plan_stiffness

        return plan_stiffness(self.scene, stiffness, tolerance=self.settings.value_tolerance)

    def shape(self, shape: str, curvature: float) -> ScenePlan:
        if not self.scene.has("membrane"):
            return invalid(f"scene '{self.scene.name}' has no membrane: shape targets do not apply")
        from ..scene_targets import plan_shape

        return plan_shape(self.scene, shape, curvature or None, tolerance=self.settings.value_tolerance)

    # ------------------------------------------------------------------ a chain solver's result as a plan
    def _from_chain(self, index: int, result, refine=None, scene=None, errors_of=None) -> ScenePlan:
        """A ChainSolver result -> ScenePlan (only that chain's channels are commanded). ``refine``:
        for an equilibrium scene, result -> ChainPlan re-solved (and slip-checked) in that model.
        Every plan is then held to the fiber limits (``fiber_limits``): a vacuum beyond eq 6's fitted
        range is refused, a segment whose jammed fiber would pass the strain limit stops at it
        (APPROXIMATE); ``errors_of(tip) -> (position error m, orientation error rad)`` re-measures
        the stopped plan against its target. ``scene``: the model that plans (default the scene's own;
        with tip feedback, the one corrected by measured tips)."""
        scene = scene or self.scene
        chain = self.scene.chains[index]
        if refine is not None and result.status not in (Status.INVALID, Status.UNREACHABLE):
            from ..equilibrium_plans import check_slip

            started = time.perf_counter()
            refined = check_slip(scene, scene.chain_segments(chain), refine(chain, result),
                                 self.settings.slip_policy, self.scene.slip_margin)
            plan = ScenePlan(refined.status, message=refined.message, position_error=refined.position_error,
                             orientation_error=refined.orientation_error,
                             solve_time=float(result.solve_time) + time.perf_counter() - started,
                             candidates=int(result.candidates), slip_usage=refined.slip_usage)
            if refined.status == Status.INVALID:
                return plan
            patterns, pressures, tip, vacuums = refined.patterns, refined.pressures, refined.tip, refined.vacuums
        else:
            plan = ScenePlan(result.status, message=result.message, position_error=float(result.position_error),
                             orientation_error=float(result.orientation_error), solve_time=float(result.solve_time),
                             candidates=int(result.candidates))
            if result.status == Status.INVALID:
                return plan
            patterns, pressures, tip, vacuums = result.patterns, result.pressures, result.tip, None
        from ..fiber_limits import stop_at_strain_limit, vacuum_reason

        segments = scene.chain_segments(chain)
        why = vacuum_reason(scene, segments, patterns, vacuums)
        if why:
            return invalid(f"refused: {why}")
        pressures, stopped = stop_at_strain_limit(scene, segments, patterns, pressures, vacuums)
        if stopped:
            from jam_model.chain_model import chain_model

            vac = vacuums if vacuums is not None else [np.where(np.asarray(p, bool), -scene.vacuum_pressure, 0.0)
                                                       for p in patterns]
            tip = np.asarray(chain_model(scene, segments, patterns, pressures, vac, base=chain.base).pose.tips[-1])
            if errors_of is not None:
                pos, ori = errors_of(tip)
                plan.position_error = plan.position_error if pos is None else float(pos)
                plan.orientation_error = plan.orientation_error if ori is None else float(ori)
            plan.status = max(plan.status, Status.APPROXIMATE)
            head, _, rest = plan.message.partition(": ")
            plan.message = (f"{plan.status.name}: {rest if rest else head}; stopped at the fiber strain limit: "
                            f"{stopped}")
        for i, (seg, pattern, pressure) in enumerate(zip(self.scene.chain_segments(chain), patterns, pressures)):
            for j, jam in enumerate(pattern):
                plan.fibers[fiber_channel(seg.name, j)] = bool(jam)
                if vacuums is not None:
                    plan.fiber_vacuum[fiber_channel(seg.name, j)] = -float(vacuums[i][j]) if jam else 0.0
            plan.chambers[seg.name] = float(pressure)
        plan.vacuum_pressure = self.scene.vacuum_pressure if any(plan.fibers.values()) else 0.0
        plan.chain_tips = [np.asarray(tip, dtype=float)]
        plan.chain_indices = [index]
        return plan

    # ------------------------------------------------------------------ the planned chains' tips
    def tips(self, fibers, chambers, chain_indices, scene=None) -> np.ndarray:
        """(k, 4, 4): the given chains' tips for a measured state with ``scene``'s constants (default the
        model that plans now), as the model node computes them."""
        return chain_tips(scene or self.model_scene, fibers, chambers, chain_indices)
