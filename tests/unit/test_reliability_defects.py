"""Defects found by the reliability work (issue 17) in modules this branch may not change (execution.py).
Each test fails today and is marked xfail(strict=True) with the fix it asks for: it turns into an XPASS
failure the day the fix lands, so that the mark is removed."""

from __future__ import annotations

import numpy as np
import pytest

from jam_controller.execution import ExecutionConfig, ExecutionTracker, Phase


def _held_tracker():
    tracker = ExecutionTracker(ExecutionConfig(pressure_max=15e3, settle_time=0.0, timeout=5.0))
    tip = np.eye(4)
    tracker.start(1, {"seg0": 1000.0}, [tip], 0.0)

    def predict(pressures):
        return np.array([tip])
    t = 0.0
    for _ in range(30):
        t += 0.01
        update = tracker.update(now=t, last_sequence=1, vented=False, faults=[], measured={"seg0": 1000.0},
                                predict=predict)
    assert tracker.phase == Phase.HOLDING, update
    return tracker, predict, t


@pytest.mark.xfail(strict=True, reason="execution.py: after 'holding blind', the first state of a driver that "
                   "acknowledges the held sequence reports nothing, so the latched execution_status keeps saying "
                   "'holding blind' while the plan is held again. Fix: in update(), when _blind_reported was set, "
                   "return a report such as 'holding: valve_state back after X s; command N acknowledged'.")
def test_the_end_of_blindness_is_reported_when_the_returning_driver_acknowledges_the_held_command():
    tracker, predict, t = _held_tracker()
    blind = tracker.tick(t + 6.0)
    assert blind.report and blind.report.startswith("holding blind")
    back = tracker.update(now=t + 6.1, last_sequence=1, vented=False, faults=[], measured={"seg0": 1000.0},
                          predict=predict)
    assert back.report is not None and "holding" in back.report


@pytest.mark.xfail(strict=True, reason="execution.py/_smooth: a NaN chamber pressure in one valve_state (the fiber "
                   "arrays valid) enters the filter and stays NaN for good: every later judgement raises in the model "
                   "(StateError, caught and ignored by the node), so the closed loop is dead while the plan looks "
                   "held. Fix: skip non-finite measured pressures in _smooth (or reject the state whole, as "
                   "jam_model.measurement does for fibers) before they reach a filter.")
def test_one_nan_chamber_pressure_does_not_poison_the_hold_filter():
    tracker, predict, t = _held_tracker()
    tracker.update(now=t + 0.01, last_sequence=1, vented=False, faults=[], measured={"seg0": float("nan")},
                   predict=predict)
    tracker.update(now=t + 0.02, last_sequence=1, vented=False, faults=[], measured={"seg0": 1000.0},
                   predict=predict)
    assert np.isfinite(tracker._filters["seg0"].value)
