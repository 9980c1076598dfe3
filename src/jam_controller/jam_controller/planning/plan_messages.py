"""Plans and the execution's state as messages (no rclpy: jam_interfaces messages, filled from plain data).

- :func:`command_message`, :func:`vent_message`: the ValveCommand that executes a plan (or a trim of
  it), and the one that vents every channel;
- :func:`plan_message`: the Plan a target gets (``plan`` topic, ``solve``, the action's result);
- :func:`execution_state`: ExecutionState from the tracker and one report;
- :func:`feedback_message`: the reach_target action's feedback;
- :func:`diagnostic_values`: the planner's /diagnostics key-values.

Stamps are passed in (a builtin_interfaces/Time, the node's clock) so that every function is pure.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from jam_model.frames import pose_from_matrix

from ..plan_status import Status
from .outcomes import phase_text, tip_code, wire_phase

__all__ = ["command_message", "diagnostic_values", "execution_state", "feedback_message", "plan_message",
           "step_message", "vent_message"]


def _nan(value: float | None) -> float:
    return math.nan if value is None else float(value)


def command_message(plan, sequence: int, source: str, frame_id: str, stamp, chambers: dict | None = None):
    """The ValveCommand of ``plan`` with ``sequence`` (``chambers``: trimmed setpoints, Pa, instead of the
    plan's); an empty one for an INVALID plan."""
    from jam_interfaces.msg import ValveCommand

    cmd = ValveCommand()
    if plan.status == Status.INVALID:
        return cmd
    cmd.header.stamp, cmd.header.frame_id = stamp, frame_id
    cmd.sequence, cmd.source = sequence, source
    cmd.fiber_names = list(plan.fibers)
    cmd.fiber_jammed = [bool(v) for v in plan.fibers.values()]
    cmd.vacuum_pressure = float(plan.vacuum_pressure)
    if plan.fiber_vacuum:
        cmd.fiber_vacuum = [float(plan.fiber_vacuum.get(n, 0.0)) for n in cmd.fiber_names]
    values = chambers if chambers is not None else plan.chambers
    cmd.chamber_names = list(values)
    cmd.chamber_pressure = [float(v) for v in values.values()]
    return cmd


def vent_message(sequence: int, source: str, frame_id: str, stamp):
    """A command that vents every channel, with its own ``sequence``."""
    from jam_interfaces.msg import ValveCommand

    vent = ValveCommand(sequence=sequence, vent=True, source=source)
    vent.header.stamp, vent.header.frame_id = stamp, frame_id
    return vent


def release_message(sequence: int, source: str, frame_id: str, stamp):
    """A command that lets the held one go (``release``): the driver keeps it until its command_timeout,
    then vents as asked; the board is free for another source."""
    from jam_interfaces.msg import ValveCommand

    release = ValveCommand(sequence=sequence, release=True, source=source)
    release.header.stamp, release.header.frame_id = stamp, frame_id
    return release


def plan_message(plan, command, frame_id: str, stamp, targets_dropped: int, segment_model: str):
    """The Plan message of ``plan`` executed by ``command``."""
    from geometry_msgs.msg import Pose
    from jam_interfaces.msg import Plan

    msg = Plan()
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    msg.status = int(plan.status)
    msg.command = command
    msg.predicted_tip.orientation.w = 1.0
    for i, tip in enumerate(plan.chain_tips):
        pose = Pose()
        pose_from_matrix(tip, pose)
        msg.predicted_chain_tips.append(pose)
        if i == 0:
            pose_from_matrix(tip, msg.predicted_tip)
    msg.position_error = float(plan.position_error)
    msg.position_error_std = float(plan.position_error_std)
    msg.orientation_error = float(plan.orientation_error)
    msg.target_error = float(plan.value_error)
    msg.solve_time = float(plan.solve_time)
    msg.candidates = int(plan.candidates)
    msg.message = plan.message
    msg.targets_dropped = targets_dropped
    msg.segment_model = segment_model
    msg.slip_usage = float(plan.slip_usage)
    msg.steps = [step_message(step, command) for step in plan.steps]
    msg.static_error = float(plan.static_error)
    return msg


def step_message(step, command):
    """The PlanStep of a sequence.SequenceStep, in ``command``'s fiber and chamber order."""
    from jam_interfaces.msg import PlanStep

    msg = PlanStep()
    fibers = list(command.fiber_names) or list(step.fibers)
    chambers = list(command.chamber_names) or list(step.chambers)
    msg.fiber_jammed = [bool(step.fibers.get(n, False)) for n in fibers]
    msg.jam_fibers = list(step.jam)
    msg.jam_pressure = float(step.jam_pressure)
    msg.chamber_setpoint = [float(step.chambers.get(n, 0.0)) for n in chambers]
    msg.lock_stretch = [float(step.lock_stretch.get(n, 0.0)) for n in fibers]
    msg.predicted_tip.orientation.w = 1.0
    if step.tip is not None:
        pose_from_matrix(step.tip, msg.predicted_tip)
    msg.jam_timeout = float(step.jam_timeout)
    return msg


def execution_state(tracker, event, outcome, plan_sequence: int, faults: Sequence, text: str | None, frame_id: str,
                    stamp):
    """ExecutionState of one report: ``event`` (execution.Event), the current plan's ``outcome``
    (outcomes.StateOutcome), the faults it is due to (typed faults), the line for people."""
    from jam_interfaces.msg import ExecutionState

    from ..fault_wire import wire_codes

    t = tracker
    msg = ExecutionState(phase=int(wire_phase(t.phase, t.blind)), event=int(event), outcome=int(outcome),
                         plan_sequence=plan_sequence, command_sequence=t.sequence, trims=t.trims + t.hold_trims,
                         predicted_error=_nan(t.last_error), measured_error=_nan(t.last_measured_error),
                         fault_codes=wire_codes(faults), message=text or "")
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    return msg


def feedback_message(tracker, tip=None, blind: bool = False):
    """The reach_target feedback: phase, trims, the judged errors (m, NaN when none) and ``tip`` ((4, 4),
    the target chain's tip from the measured state, if known). ``blind``: the hold just went blind, no
    error is judged."""
    from jam_interfaces.action import ReachTarget

    t = tracker
    feedback = ReachTarget.Feedback(phase=phase_text(wire_phase(t.phase, blind or t.blind)),
                                    trims=t.trims + t.hold_trims)
    feedback.predicted_error = math.nan if blind else _nan(t.last_error)
    feedback.predicted_error_std = math.nan if blind else _nan(t.last_error_std)
    feedback.measured_error = math.nan if blind else _nan(t.last_measured_error)
    if not blind:
        feedback.tip_status = int(tip_code(t.tip_status))
    feedback.measured_tip.orientation.w = 1.0
    if tip is not None:
        pose_from_matrix(tip, feedback.measured_tip)
    return feedback


def diagnostic_values(tracker, targets_dropped: int, driver_timeout: float | None, tip_age: str,
                      tips_ignored: int) -> list[tuple[str, str]]:
    """The execution's key-values on /diagnostics (texts, as DiagnosticStatus carries them)."""
    t = tracker
    values = (("phase", t.phase.value), ("sequence", t.sequence), ("trims", t.trims), ("hold_trims", t.hold_trims),
              ("targets_dropped", targets_dropped), ("heartbeat_period_s", f"{t.config.heartbeat_period:.3g}"),
              ("driver_command_timeout_s", driver_timeout), ("tip_feedback", t.config.tip_feedback.value),
              ("tip_status", t.tip_status.value), ("tip_age_s", tip_age), ("tips_ignored", tips_ignored))
    return [(k, str(v)) for k, v in values]


def transform_matrix(t) -> np.ndarray:
    """4x4 of a geometry_msgs/TransformStamped (its child frame's pose in its parent frame); ValueError for a
    non-finite or non-unit rotation."""
    r, v = t.transform.rotation, t.transform.translation
    q = np.array([r.x, r.y, r.z, r.w], dtype=float)
    n = float(np.linalg.norm(q))
    if not np.all(np.isfinite(q)) or abs(n - 1.0) > 1e-3:
        raise ValueError(f"transform {t.header.frame_id[:60]!r} -> {t.child_frame_id[:60]!r}: rotation {q.tolist()} "
                         f"is not a unit quaternion")
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(q / n).as_matrix()
    m[:3, 3] = [v.x, v.y, v.z]
    return m
