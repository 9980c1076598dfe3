"""Defects of the execution policy found by the reliability scenarios, each pinned by a test
that failed before its fix: the end of a blind spell is reported (the latched execution_status said
'holding blind' while the plan was held again), and a NaN chamber pressure no longer poisons the
hold filter for good."""

from __future__ import annotations

import numpy as np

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


def test_the_end_of_blindness_is_reported_when_the_returning_driver_acknowledges_the_held_command():
    tracker, predict, t = _held_tracker()
    blind = tracker.tick(t + 6.0)
    assert blind.report and blind.report.startswith("holding blind")
    back = tracker.update(now=t + 6.1, last_sequence=1, vented=False, faults=[], measured={"seg0": 1000.0},
                          predict=predict)
    assert back.report is not None and "holding" in back.report


def test_one_nan_chamber_pressure_does_not_poison_the_hold_filter():
    tracker, predict, t = _held_tracker()
    tracker.update(now=t + 0.01, last_sequence=1, vented=False, faults=[], measured={"seg0": float("nan")},
                   predict=predict)
    tracker.update(now=t + 0.02, last_sequence=1, vented=False, faults=[], measured={"seg0": 1000.0},
                   predict=predict)
    assert np.isfinite(tracker._filters["seg0"].value)
