"""The planner's closed loop on the model, without ROS: a regulator with an offset is trimmed."""

from __future__ import annotations

import numpy as np

from jam_controller.execution import ExecutionTracker, Phase


def tip_at(x: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = x
    return T


def run(tracker, board_offset, gain=1e-6, steps=400, dt=0.01, faults=(), vented=False, apply=True):
    """A board whose chamber settles at setpoint - offset; the 'model' maps pressure to x linearly."""
    setpoint = dict(tracker.setpoints)
    sequence = tracker.sequence
    t = 0.0
    update = None
    for _ in range(steps):
        t += dt
        measured = {n: v - board_offset for n, v in setpoint.items()}
        update = tracker.update(now=t, last_sequence=sequence if apply else sequence - 1, vented=vented,
                                faults=list(faults), measured=measured,
                                predicted_tip=lambda: tip_at(gain * measured["seg0"]))
        if update.new_setpoints is not None:
            setpoint = dict(update.new_setpoints)
            sequence += 1
            tracker.retarget(sequence, t)
        if update.phase in (Phase.REACHED, Phase.FAILED):
            break
    return update, setpoint


def start(timeout=5.0, tolerance=1e-4):
    tracker = ExecutionTracker(pressure_max=15e3, position_tolerance=tolerance, timeout=timeout, settle_time=0.2)
    tracker.start(1, {"seg0": 10e3}, tip_at(1e-6 * 10e3), now=0.0)
    return tracker


def test_an_offset_regulator_is_trimmed_until_the_pose_matches():
    tracker = start()
    update, setpoint = run(tracker, board_offset=400.0)
    assert update.phase == Phase.REACHED, update.message
    assert setpoint["seg0"] == 10e3 + 400.0
    assert tracker.trims == 1


def test_no_trim_when_already_within_tolerance():
    tracker = start()
    update, setpoint = run(tracker, board_offset=10.0)
    assert update.phase == Phase.REACHED
    assert tracker.trims == 0 and setpoint["seg0"] == 10e3


def test_vented_board_is_reported():
    update, _ = run(start(), board_offset=0.0, vented=True)
    assert update.phase == Phase.FAILED and "vented" in update.message


def test_valve_fault_is_reported():
    update, _ = run(start(), board_offset=400.0, faults=["valve seg0/f1 stuck at vent"])
    assert update.phase == Phase.FAILED and "stuck" in update.message


def test_setpoint_limit_is_reported_as_pressure_not_reached():
    tracker = ExecutionTracker(pressure_max=15e3, position_tolerance=1e-4, settle_time=0.1)
    tracker.start(1, {"seg0": 15e3}, tip_at(1e-6 * 15e3), now=0.0)
    update, setpoint = run(tracker, board_offset=2000.0)
    assert update.phase == Phase.FAILED and "pressure not reached" in update.message
    assert setpoint["seg0"] <= 15e3


def test_a_command_never_applied_times_out():
    update, _ = run(start(timeout=0.5), board_offset=0.0, apply=False)
    assert update.phase == Phase.FAILED and "did not apply" in update.message


def test_an_unacknowledged_command_is_resent_until_the_timeout():
    tracker = ExecutionTracker(pressure_max=15e3, timeout=2.0, resend_interval=0.5)
    tracker.start(3, {"seg0": 10e3}, tip_at(0.01), now=0.0)
    resends = []
    for k in range(1, 300):
        t = 0.01 * k
        update = tracker.update(now=t, last_sequence=2, vented=False, faults=[], measured={"seg0": 0.0},
                                predicted_tip=lambda: tip_at(0.0))
        if update.resend:
            resends.append(round(t, 2))
        if update.phase == Phase.FAILED:
            break
    assert resends == [0.5, 1.0, 1.5, 2.0]
    assert update.phase == Phase.FAILED and "did not apply" in update.message


def test_a_plan_without_pose_is_reached_once_acknowledged():
    tracker = ExecutionTracker(pressure_max=15e3, timeout=2.0, resend_interval=0.5)
    tracker.start(4, {"membrane": 10e3}, None, now=0.0)
    waiting = tracker.update(now=0.6, last_sequence=3, vented=False, faults=[], measured={},
                             predicted_tip=lambda: None)
    assert waiting.resend and waiting.phase == Phase.SETTLING
    done = tracker.update(now=0.7, last_sequence=4, vented=False, faults=[], measured={},
                          predicted_tip=lambda: None)
    assert done.phase == Phase.REACHED and "applied" in done.message
