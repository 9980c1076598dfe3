"""The execution policy's view of the measured pressures: the smoothing of each phase, the noise estimated
from settled samples, and a NaN that does not poison the filter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from execution_toys import DT, GAIN, Drive, ToyBoard, exact_tracker, held_tracker, predict_x, tracker_for
from jam_controller.execution import Phase


@pytest.mark.parametrize("phase_filter", ["settling", "holding"])
def test_each_phase_filters_with_its_own_time_constant(phase_filter):
    """A 1000 Pa step in the measured pressure moves the filtered pressure by alpha x 1000 Pa in one
    10 ms sample, alpha = 1 - exp(-dt / tau), with tau = filter_time while settling and
    hold_filter_time while holding; the pose error reported is GAIN x that."""
    tracker = tracker_for(tolerance=1e-3, settle_time=0.5, filter_time=0.05, hold_filter_time=0.2)
    board = ToyBoard(tracker)
    if phase_filter == "settling":
        board.run(0.49)          # 49 samples, not yet settled: the step comes with the first judgement
        assert tracker.phase == Phase.SETTLING
        tau = 0.05
    else:
        board.run(2.0)
        assert tracker.phase == Phase.HOLDING
        tau = 0.2
    update = tracker.update(now=round(board.t + 0.01, 9), last_sequence=board.sequence, vented=False, faults=[],
                            measured={"seg0": 10e3 - 1000.0}, predict=predict_x)
    alpha = 1.0 - math.exp(-0.01 / tau)
    assert update.pose_error == pytest.approx(GAIN * 1000.0 * alpha, rel=1e-9)


def test_the_filter_starts_with_the_plain_mean_of_its_first_samples():
    """Time constant 1 s, a state every 1/64 s: 16 samples (the judgement at 0.25 s) are far fewer than
    1/alpha = 64.5, so the filtered pressure is their mean: one first sample 1600 Pa high moves it
    by 100 Pa, 0.100 mm, and nothing else does."""
    tracker = exact_tracker(filter_time=1.0)
    drive = Drive(tracker)
    drive.run(0.25, lambda t, sp: {"seg0": sp["seg0"] + (1600.0 if t == DT else 0.0)})
    assert drive.updates[-1][1].pose_error == pytest.approx(GAIN * 100.0, rel=1e-9)


def test_the_filter_step_follows_the_actual_time_between_states():
    """A 1000 Pa step after 1/64 s moves the filtered pressure by 1000 (1 - exp(-(1/64) / tau)), not by a
    fixed 10 ms step; the first state only starts the filter."""
    tracker = exact_tracker(filter_time=0.05, hold_filter_time=0.05, settle_time=0.0)
    drive = Drive(tracker)
    drive.run(1.0, lambda t, sp: dict(sp))
    update = tracker.update(now=1.0 + DT, last_sequence=1, vented=False, faults=[], measured={"seg0": 9e3},
                            predict=predict_x)
    assert update.pose_error == pytest.approx(GAIN * 1000.0 * (1.0 - math.exp(-DT / 0.05)), rel=1e-9)


def test_the_noise_is_estimated_from_consecutive_settled_samples():
    """Samples alternating 100 Pa either side of the setpoint: consecutive differences of 200 Pa, so
    var(x_k - x_(k-1)) = 2 sigma^2 gives sigma = 100 sqrt(2) Pa; with the filter off (alpha 1) the
    std of the tip is GAIN sigma. Before two settled samples there is no estimate: std 0."""
    tracker = exact_tracker(settle_time=0.0)
    first = tracker.update(now=DT, last_sequence=1, vented=False, faults=[], measured={"seg0": 10e3 + 900.0},
                           predict=predict_x)
    assert first.report == "reached: predicted pose within 0.900 +- 0.000 mm of the plan" and first.pose_error_std == 0
    tracker = exact_tracker(position_tolerance=2e-3)
    drive = Drive(tracker)
    drive.run(0.25, lambda t, sp: {"seg0": sp["seg0"] + 900.0 + (100.0 if round(t / DT) % 2 else -100.0)})
    # judged at 0.25 s on a sample 100 Pa below +900; two settled samples (0.234 s is not settled)
    reached = drive.updates[-1][1]
    assert reached.report == "reached: predicted pose within 0.800 +- 0.141 mm of the plan"
    assert reached.pose_error_std == pytest.approx(GAIN * 100.0 * math.sqrt(2.0), rel=1e-9)
    assert tracker.last_error_std == reached.pose_error_std


def test_states_that_start_after_settle_time_give_a_noise_estimate_from_the_first_two():
    """A driver that starts late: its first state (0.5 s, not yet acknowledged) is already settled, so the
    difference to the second (200 Pa) is noise: sigma = 100 sqrt(2) Pa, the std GAIN sigma (filter off)."""
    tracker = exact_tracker()
    tracker.update(now=0.5, last_sequence=0, vented=False, faults=[], measured={"seg0": 10e3 + 700.0},
                   predict=predict_x)
    reached = tracker.update(now=0.5 + DT, last_sequence=1, vented=False, faults=[], measured={"seg0": 10e3 + 500.0},
                             predict=predict_x)
    assert reached.report == "reached: predicted pose within 0.500 +- 0.141 mm of the plan"


def test_one_nan_chamber_pressure_does_not_poison_the_hold_filter():
    tracker, predict, t = held_tracker()
    tracker.update(now=t + 0.01, last_sequence=1, vented=False, faults=[], measured={"seg0": float("nan")},
                   predict=predict)
    tracker.update(now=t + 0.02, last_sequence=1, vented=False, faults=[], measured={"seg0": 1000.0},
                   predict=predict)
    assert np.isfinite(tracker._filters["seg0"].value)
