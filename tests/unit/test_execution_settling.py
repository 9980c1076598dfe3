"""The execution policy while settling: a command was sent; trim until the pose the model predicts from
the filtered measured pressures is on the plan, then hold (reached, within the achievable, open loop).
The toys: tests/unit/execution_toys.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from execution_toys import DT, GAIN, Drive, ToyBoard, exact_tracker, predict_x, tip_at, tracker_for
from jam_controller.execution import ExecutionConfig, ExecutionTracker, Outcome, Phase


def test_an_offset_regulator_is_trimmed_until_the_pose_matches_then_held():
    tracker = tracker_for()
    board = ToyBoard(tracker, offset=400.0)
    update = board.run(3.0, until=(Phase.HOLDING, Phase.FAILED))
    assert update.phase == Phase.HOLDING, board.reports()
    assert update.report.startswith("reached: predicted pose within") and update.outcome == Outcome.REACHED
    assert board.setpoint["seg0"] == pytest.approx(10e3 + 400.0, abs=1e-6)
    assert tracker.trims == 1


def test_no_trim_when_already_within_tolerance():
    tracker = tracker_for()
    board = ToyBoard(tracker, offset=10.0)
    update = board.run(3.0, until=(Phase.HOLDING, Phase.FAILED))
    assert update.phase == Phase.HOLDING
    assert tracker.trims == 0 and board.setpoint["seg0"] == 10e3


def test_nothing_is_judged_before_settle_time():
    """A pressure within tolerance at once is still not reached before settle_time has passed."""
    tracker = tracker_for(settle_time=0.5)
    board = ToyBoard(tracker, offset=0.0)
    board.run(0.49)
    assert tracker.phase == Phase.SETTLING and tracker.trims == 0
    board.run(0.03)
    assert tracker.phase == Phase.HOLDING


def test_trims_stop_at_max_trims():
    """A leak the trims chase but never catch (the offset grows with every trim): fail after max_trims."""
    tracker = tracker_for(max_trims=3, timeout=60.0)
    board = ToyBoard(tracker)
    board.offset = lambda t: 500.0 * (1 + board.sequence)
    update = board.run(10.0, until=(Phase.FAILED, Phase.HOLDING))
    assert update.phase == Phase.FAILED and "after 3 trims" in update.report
    assert tracker.trims == 3


def test_the_judgement_uses_filtered_pressures():
    """With 200 Pa of sensor noise most raw samples are more than 0.1 mm (the tolerance) off; the
    filtered pressure (std 32 Pa) is not, so the plan is reached without trims."""
    tracker = tracker_for(tolerance=1e-4, filter_time=0.2, settle_time=0.5)
    board = ToyBoard(tracker, noise=200.0, seed=3)
    update = board.run(3.0, until=(Phase.HOLDING, Phase.FAILED))
    assert update.phase == Phase.HOLDING, board.reports()
    assert tracker.trims == 0


def test_the_reported_error_carries_its_noise_uncertainty():
    tracker = tracker_for(tolerance=1e-3, filter_time=0.05, hold_filter_time=0.05)
    board = ToyBoard(tracker, noise=100.0, seed=1)
    board.run(3.0)
    reached = [u for u in board.updates if u.report.startswith("reached")]
    assert len(reached) == 1 and "+-" in reached[0].report and reached[0].pose_error_std > 0
    # std of an exponential filter of white noise: sigma sqrt(alpha / (2 - alpha)), alpha = 1 - exp(-dt/tau),
    # through the toy model's sensitivity GAIN; the noise is estimated from the 300 samples seen.
    alpha = 1 - math.exp(-0.01 / 0.05)
    expected = GAIN * 100.0 * math.sqrt(alpha / (2 - alpha))
    filtered = {n: f.value for n, f in tracker._filters.items()}
    assert tracker.error_std(predict_x, filtered, alpha) == pytest.approx(expected, rel=0.3)


def test_a_plan_at_the_limit_is_reached_within_the_achievable_not_failed():
    tracker = tracker_for(pressure=15e3, tolerance=1e-4, settle_time=0.1)
    board = ToyBoard(tracker, offset=2000.0)
    update = board.run(3.0, until=(Phase.HOLDING, Phase.FAILED))
    assert update.phase == Phase.HOLDING
    assert update.report.startswith("reached within the achievable") and "pressure_max" in update.report
    assert update.outcome == Outcome.ACHIEVABLE
    assert board.setpoint["seg0"] == 15e3


def test_closed_loop_off_reports_the_open_loop_error_not_reached():
    tracker = tracker_for(closed_loop=False, tolerance=1e-4)
    board = ToyBoard(tracker, offset=400.0)
    update = board.run(2.0, until=(Phase.HOLDING, Phase.FAILED))
    assert update.phase == Phase.HOLDING
    assert update.report.startswith("held open loop: predicted error") and update.outcome == Outcome.OPEN_LOOP
    assert "0.400" in update.report          # 400 Pa x 1e-6 m/Pa = 0.400 mm
    assert tracker.trims == 0


def test_closed_loop_off_within_tolerance_is_reached():
    tracker = tracker_for(closed_loop=False, tolerance=1e-3)
    update = ToyBoard(tracker, offset=400.0).run(2.0, until=(Phase.HOLDING,))
    assert update.report.startswith("reached")


def test_no_pose_is_judged_while_a_fiber_is_not_as_planned():
    """A sleeve still evacuating: the pose (right by chance here) is not judged until settle_time after
    the fibers agree with the plan; one that never does fails at the timeout, naming it."""
    tracker = tracker_for(settle_time=0.2, timeout=2.0)
    for k in range(1, 60):
        t = 0.01 * k
        update = tracker.update(now=t, last_sequence=1, vented=False, faults=[], measured={"seg0": 10e3},
                                predict=predict_x, fibers_off_plan=["seg0/f3"] if t < 0.3 else [])
        if t < 0.485:               # the last mismatch is at 0.29 s: judged from 0.49 s on
            assert update.phase == Phase.SETTLING, t
    assert update.phase == Phase.HOLDING
    tracker = tracker_for(settle_time=0.2, timeout=1.0)
    for k in range(1, 150):
        update = tracker.update(now=0.01 * k, last_sequence=1, vented=False, faults=[], measured={"seg0": 10e3},
                                predict=predict_x, fibers_off_plan=["seg0/f3"])
        if update.phase == Phase.FAILED:
            break
    assert update.phase == Phase.FAILED and "seg0/f3" in update.report


def test_a_plan_held_at_zero_pressure_is_reached_within_the_achievable():
    """The chamber reads 400 Pa above a 0 Pa plan: a trim would go below 0, so nothing can change."""
    tracker = tracker_for(pressure=0.0, tolerance=1e-4)
    update = ToyBoard(tracker, offset=-400.0).run(2.0, until=(Phase.HOLDING, Phase.FAILED))
    assert update.phase == Phase.HOLDING and tracker.limited
    assert update.report.endswith("from the plan, setpoints cannot be trimmed further")


def test_a_trim_says_how_far_off_the_pose_was_and_carries_the_error():
    tracker = tracker_for()
    board = ToyBoard(tracker, offset=400.0)
    board.run(3.0, until=(Phase.HOLDING, Phase.FAILED))
    trims = [u for u in board.updates if u.new_setpoints is not None]
    assert len(trims) == 1 and trims[0].phase == Phase.SETTLING
    assert trims[0].report == "trim 1: predicted pose 0.400 mm off the plan"
    assert trims[0].pose_error == pytest.approx(400.0 * GAIN, rel=1e-9)
    reached = board.updates[-1]
    assert reached.report.startswith(f"reached: predicted pose within {reached.pose_error * 1e3:.3f} +- 0.000 mm")
    assert reached.report.endswith(" of the plan") and tracker.held_since == pytest.approx(board.t)


def test_the_error_is_the_worst_of_several_planned_tips():
    """Two chains, one chamber each: tip k moves with chamber k; the error is the larger tip error
    (max over tips, not the norm over all), and its std takes the more sensitive tip."""
    tracker = ExecutionTracker(ExecutionConfig(pressure_max=15e3, position_tolerance=1e-5, settle_time=0.1,
                                               max_trims=0, timeout=60.0))
    plan = {"a": 10e3, "b": 8e3}

    def predict(pressures):     # tip a = GAIN pa; tip b = GAIN pa + 2 GAIN pb (chamber a moves both)
        return [tip_at(GAIN * pressures["a"]), tip_at(GAIN * pressures["a"] + 2 * GAIN * pressures["b"])]

    tracker.start(1, plan, predict(plan), now=0.0)
    for k in range(1, 40):
        update = tracker.update(now=0.01 * k, last_sequence=1, vented=False, faults=[],
                                measured={"a": 10e3 - 300.0, "b": 8e3 + 200.0}, predict=predict)
        if update.phase == Phase.FAILED:
            break
    assert update.phase == Phase.FAILED
    # tip errors 0.3 mm and |-0.3 + 0.4| = 0.1 mm: the worst is 0.3 mm (the norm over both would be 0.32)
    assert update.pose_error == pytest.approx(300.0 * GAIN, rel=1e-9)
    filtered = {n: f.value for n, f in tracker._filters.items()}
    tracker._filters["a"].noise_variance = tracker._filters["b"].noise_variance = 100.0 ** 2
    alpha = 0.5
    one = 100.0 * math.sqrt(alpha / (2 - alpha))
    # chamber a: slope GAIN on both tips -> GAIN^2 (the worst tip, not the sum 2 GAIN^2); chamber b: (2 GAIN)^2
    expected = math.sqrt(GAIN ** 2 * one ** 2 + 4 * GAIN ** 2 * one ** 2)
    assert tracker.error_std(predict, filtered, alpha) == pytest.approx(expected, rel=1e-6)


def test_an_error_of_exactly_the_tolerance_is_reached_and_of_exactly_the_band_is_not_trimmed():
    """Exact binary numbers (x = p / 2^20 m, tolerance 2^-10 m): 1024 Pa low is the tolerance, 512 Pa the band."""
    scale = 2.0 ** -20

    def predict(pressures):
        return tip_at(scale * pressures["seg0"])

    for low, trims in ((1024.0, 0), (1024.0 + 64.0, 1)):
        tracker = exact_tracker({"seg0": 8192.0}, tip_at(scale * 8192.0), position_tolerance=2.0 ** -10)
        drive = Drive(tracker, predict)
        drive.run(0.5, lambda t, sp: {"seg0": sp["seg0"] - low})
        assert tracker.trims == trims and tracker.phase == Phase.HOLDING, low
    for low, trims in ((512.0, 0), (512.0 + 64.0, 1)):
        tracker = exact_tracker({"seg0": 8192.0}, tip_at(scale * 8192.0), position_tolerance=2.0 ** -10)
        drive = Drive(tracker, predict)
        drive.run(2.0, lambda t, sp: {"seg0": sp["seg0"] - low})
        assert tracker.phase == Phase.HOLDING and tracker.trims == 0 and tracker.hold_trims == trims, low


def test_closed_loop_off_reports_its_error_and_keeps_it_for_the_feedback_then_trims_when_switched_on():
    tracker = exact_tracker(closed_loop=False)
    drive = Drive(tracker)
    drive.run(1.0, lambda t, sp: {"seg0": sp["seg0"] - 1200.0})
    held = [u for _, u in drive.updates if u.report]
    assert [u.report for u in held] == ["held open loop: predicted error 1.200 +- 0.000 mm from the plan "
                                        "(closed_loop is off)"]
    assert held[0].outcome == Outcome.OPEN_LOOP and held[0].pose_error == pytest.approx(1.2e-3)
    assert held[0].pose_error_std == 0.0 and tracker.last_error_std == 0.0
    tracker.configure(closed_loop=True)               # switched on while held: the hold trims, its rate from 0.25 s
    drive.run(2.0, lambda t, sp: {"seg0": sp["seg0"] - 1200.0})
    # out of the band from the first state after the switch (1.016 s), trimmed settle_time later: 1.016 s of hold
    assert drive.reports()[1] == (1.265625, "holding: trim 1 in 1.0 s of hold (59.1/min), predicted pose 1.200 mm "
                                            "off the plan; setpoint offsets seg0 +1200 Pa (a leak or a drifting "
                                            "regulator)")


def test_reached_within_the_achievable_names_only_the_chambers_at_pressure_max_and_is_told_once():
    """a and b at pressure_max read 1000 and 500 Pa low; c, 0.5 Pa below it, reads its setpoint.
    Later the board reads 1 kPa over a's plan: the hold trims a down, its rate counted from the hold."""
    plan = {"a": 15e3, "b": 15e3, "c": 15e3 - 0.5}

    def predict(p):
        T = np.eye(4)
        T[:3, 3] = GAIN * np.array([p["a"], p["b"], p["c"]])
        return T

    tracker = exact_tracker(plan, predict(plan))
    drive = Drive(tracker, predict)
    low = lambda t: {"a": 1000.0, "b": 500.0, "c": 0.0} if t < 1.0 else {"a": -1000.0, "b": 0.0, "c": 0.0}  # noqa
    drive.run(2.0, lambda t, sp: {n: sp[n] - low(t)[n] for n in sp})
    reports = drive.reports()
    assert reports[0] == (0.25, "reached within the achievable: predicted pose 1.118 +- 0.000 mm from the plan, "
                                "setpoint of a, b at pressure_max 15000 Pa")
    assert drive.updates[15][1].outcome == Outcome.ACHIEVABLE
    assert drive.updates[15][1].pose_error == pytest.approx(GAIN * math.hypot(1000.0, 500.0))
    assert drive.updates[15][1].pose_error_std == 0.0 and tracker.last_error_std == 0.0
    assert len(reports) == 2
    t, report = reports[1]
    held = t - 0.25                                       # held since the achievable was reached
    assert 1.0 < t <= 1.25 + DT and report == (
        f"holding: trim 1 in {held:.1f} s of hold ({60.0 / held:.1f}/min), predicted pose 1.000 mm off the plan; "
        f"setpoint offsets a -1000 Pa, b +0 Pa, c +0 Pa (a leak or a drifting regulator)")


def test_a_plan_without_a_pose_reports_what_was_applied_and_is_then_held_quietly():
    tracker = ExecutionTracker(ExecutionConfig(pressure_max=15e3))
    tracker.start(4, {"membrane": 10e3}, [], now=0.0)
    assert tracker.planned_points is None
    updates = [tracker.update(now=0.1 * k, last_sequence=4, vented=False, faults=[], measured={"membrane": 9e3},
                              predict=lambda p: None) for k in range(1, 5)]
    assert updates[0].report == "reached: command 4 applied (open loop: no pose to check)"
    assert updates[0].outcome == Outcome.REACHED
    assert [(u.phase, u.report, u.outcome) for u in updates[1:]] == [(Phase.HOLDING, None, None)] * 3


def test_planned_tips_are_kept_as_points_one_per_chain():
    tracker = exact_tracker()
    assert tracker.planned_points.shape == (1, 3) and tracker.planned_points[0, 0] == pytest.approx(GAIN * 10e3)
    tips = [tip_at(0.01), tip_at(0.02)]
    tips[1][:3, 3] = [0.02, -0.01, 0.3]
    tracker.start(2, {"seg0": 10e3}, tips, now=0.0)
    np.testing.assert_array_equal(tracker.planned_points, [[0.01, 0.0, 0.0], [0.02, -0.01, 0.3]])
    assert tracker.last_error is None and tracker.limited is False      # a new plan: nothing judged yet


def test_a_trim_however_small_is_sent_when_the_pose_needs_it():
    """A sensitive chain (2 mm/Pa): 0.75 Pa low is 1.5 mm off. The trim is 0.75 Pa, and it reaches the
    plan: it is not 'within the achievable'."""
    def predict(pressures):
        return tip_at(2e-3 * pressures["seg0"])

    tracker = exact_tracker({"seg0": 1000.0}, tip_at(2.0))
    drive = Drive(tracker, predict)
    drive.run(1.0, lambda t, sp: {"seg0": sp["seg0"] - 0.75})
    assert [r for _, r in drive.reports()][:2] == ["trim 1: predicted pose 1.500 mm off the plan",
                                                   "reached: predicted pose within 0.000 +- 0.000 mm of the plan"]
    assert drive.setpoints == {"seg0": 1000.75}


def test_a_board_commanded_by_another_source_is_said_once_and_named_in_the_failure():
    tracker = ExecutionTracker(ExecutionConfig(pressure_max=15e3, timeout=5.0))
    tracker.start(1, {"seg0": 5e3}, None, now=0.0)
    common = dict(last_sequence=7, vented=False, faults=[], measured={"seg0": 0.0}, predict=lambda p: None)
    first = tracker.update(now=0.1, foreign_owner="/jam/planner:a", **common)
    assert first.phase == Phase.SETTLING and "commanded by '/jam/planner:a'" in first.report
    assert tracker.update(now=0.2, foreign_owner="/jam/planner:a", **common).report is None     # said once
    failed = tracker.update(now=5.1, foreign_owner="/jam/planner:a", **common)
    assert failed.phase == Phase.FAILED and "commanded by '/jam/planner:a'" in failed.report
    # with no foreign owner the same wait says nothing and fails without naming one
    tracker.start(2, {"seg0": 5e3}, None, now=10.0)
    assert tracker.update(now=10.1, **common).report is None
    assert "commanded by" not in tracker.update(now=15.1, **common).report
