"""The execution policy's failures: a vented board (by the driver or by itself), a stuck valve or a sensor
out of range, a command never applied, no state, the pressure or the fibers not reached in time; each
says why, and what the heartbeat does then (nothing: the driver's watchdog vents)."""

from __future__ import annotations

import numpy as np
import pytest

from execution_toys import DT, GAIN, Drive, ToyBoard, exact_tracker, predict_x, tip_at, tracker_for
from jam_controller.execution import Event, ExecutionConfig, ExecutionTracker, Outcome, Phase
from jam_controller.faults import Fault, FaultCode


def test_vented_board_fails_even_for_a_plan_without_pose():
    """The vented check comes before the open-loop 'applied' rule."""
    tracker = ExecutionTracker(ExecutionConfig(pressure_max=15e3))
    tracker.start(4, {"membrane": 10e3}, None, now=0.0)
    update = tracker.update(now=0.1, last_sequence=4, vented=True,
                            faults=[Fault(FaultCode.VENTED_WATCHDOG, "vented: no valid command")],
                            measured={}, predict=lambda p: None)
    assert update.phase == Phase.FAILED and "vented" in update.report


def test_vented_board_is_reported():
    tracker = tracker_for()
    update = ToyBoard(tracker, vented=True).run(1.0, until=(Phase.FAILED,))
    assert update.phase == Phase.FAILED and "vented" in update.report and "no longer held" in update.report
    assert update.outcome == Outcome.FAILED


def test_valve_fault_is_reported():
    tracker = tracker_for()
    stuck = Fault(FaultCode.STUCK, "valve seg0/f1 stuck at vent")
    update = ToyBoard(tracker, offset=400.0, faults=[stuck]).run(1.0, until=(Phase.FAILED,))
    assert update.phase == Phase.FAILED and "stuck" in update.report


def test_a_board_sensor_out_of_range_fails_the_plan_as_a_stuck_valve_does():
    sensor = Fault(FaultCode.SENSOR, "sensor of seg0 out of range (board report)", "seg0")
    update = ToyBoard(tracker_for(), faults=[sensor]).run(1.0, until=(Phase.FAILED, Phase.HOLDING))
    assert update.phase == Phase.FAILED and "sensor fault: sensor of seg0" in update.report


def test_a_held_plan_fails_safe_on_a_vent_the_board_made_itself():
    """valve_state of a board-side vent: the held command's sequence, vented, with the board's codes."""
    tracker = tracker_for()
    held = ToyBoard(tracker).run(2.0, until=(Phase.HOLDING,))
    assert held.phase == Phase.HOLDING
    faults = [Fault(FaultCode.BOARD_VENTED, "board vented on its own"),
              Fault(FaultCode.VENTED_BOARD, "vented: the board vented by itself")]
    update = tracker.update(now=3.0, last_sequence=tracker.sequence, vented=True, faults=faults,
                            measured={"seg0": 0.0}, predict=lambda pressures: tip_at(0.0))
    assert update.phase == Phase.FAILED and update.outcome == Outcome.FAILED
    assert "board vented on its own; vented: the board vented by itself" in update.report
    assert not tracker.tick(3.2).heartbeat                  # no heartbeat: nothing for the driver to re-apply


def test_a_fault_is_judged_by_its_code_not_its_words():
    """A leak whose text says 'stuck' is trimmed against, not failed; a stuck code fails whatever its words."""
    leak = Fault(FaultCode.LEAK, "leak on seg0 (a stuck-open bleed screw?)")
    update = ToyBoard(tracker_for(), offset=400.0, faults=[leak]).run(1.0, until=(Phase.FAILED, Phase.HOLDING))
    assert update.phase == Phase.HOLDING, update.report
    terse = Fault(FaultCode.STUCK, "seg0/f1")
    update = ToyBoard(tracker_for(), offset=400.0, faults=[terse]).run(1.0, until=(Phase.FAILED,))
    assert update.phase == Phase.FAILED and "seg0/f1" in update.report


def test_a_command_never_applied_times_out():
    update = ToyBoard(tracker_for(timeout=0.5), apply=False).run(2.0, until=(Phase.FAILED,))
    assert update.phase == Phase.FAILED and "did not apply" in update.report


def test_no_state_at_all_times_out_on_the_clock():
    tracker = tracker_for(timeout=0.5)
    updates = [tracker.tick(0.01 * k) for k in range(1, 100)]
    failed = [u for u in updates if u.phase == Phase.FAILED]
    assert failed and "no valve_state" in failed[0].report
    assert updates.index(failed[0]) == 50          # first tick past 0.5 s


def test_a_failure_reports_the_last_pose_error():
    tracker = tracker_for(max_trims=0, timeout=60.0)
    update = ToyBoard(tracker, offset=400.0).run(2.0, until=(Phase.FAILED, Phase.HOLDING))
    assert update.phase == Phase.FAILED and update.pose_error == pytest.approx(400.0 * GAIN, rel=1e-9)


def test_a_pose_not_reached_in_time_fails_with_its_error():
    """A regulator 400 Pa low that the trims cannot touch (closed loop, no trims left after the timeout)."""
    tracker = tracker_for(timeout=1.0, max_trims=100)
    board = ToyBoard(tracker)
    board.offset = lambda t: 400.0 + (board.setpoint["seg0"] - 10e3)     # the pressure never moves
    update = board.run(3.0, until=(Phase.FAILED, Phase.HOLDING))
    assert update.phase == Phase.FAILED
    assert update.report.startswith("failed: pressure not reached: predicted pose still 0.40 mm off the plan "
                                    "after 1 s")
    assert update.pose_error == pytest.approx(400.0 * GAIN, rel=1e-9)
    assert 1.0 < board.t <= 1.02


def test_max_trims_failure_says_how_far_off():
    tracker = tracker_for(max_trims=0, timeout=60.0)
    update = ToyBoard(tracker, offset=400.0).run(2.0, until=(Phase.FAILED,))
    assert "pressure not reached after 0 trims: predicted pose 0.40 mm off the plan" in update.report


def test_timeouts_fail_only_once_the_timeout_is_over():
    """Sent at 2 s, timeout 1 s: 3 s is still within it; the first event after it fails."""
    # never acknowledged
    tracker = exact_tracker(t0=2.0, timeout=1.0)
    for k in range(1, 65):
        update = tracker.update(now=2.0 + k * DT, last_sequence=0, vented=False, faults=[], measured={"seg0": 0.0},
                                predict=predict_x)
        assert update.phase == Phase.SETTLING and update.report is None, k
    update = tracker.update(now=3.0 + DT, last_sequence=0, vented=False, faults=[], measured={"seg0": 0.0},
                            predict=predict_x)
    assert update.report == ("failed: the board did not apply command 1 within 1 s; no longer held (the driver "
                             "vents when its command_timeout runs out)")
    # no valve_state at all, or none since one at 2.5 s
    for last_state in (None, 2.5):
        tracker = exact_tracker(t0=2.0, timeout=1.0)
        if last_state is not None:
            tracker.update(now=last_state, last_sequence=0, vented=False, faults=[], measured={}, predict=predict_x)
        end = 2.0 + 1.0 if last_state is None else last_state + 1.0
        assert all(tracker.tick(t).phase == Phase.SETTLING for t in np.arange(2.0 + DT, end + DT / 2, DT))
        failed = tracker.tick(end + DT)
        assert failed.phase == Phase.FAILED and failed.report.startswith("failed: no valve_state for 1 s:")
    # a pose the trims cannot reach: the judgement at exactly the timeout still trims, the next one fails
    tracker = exact_tracker(t0=2.0, timeout=1.0, max_trims=100, pressure_max=1e6)
    drive = Drive(tracker)
    update = drive.run(4.0, lambda t, sp: {"seg0": 1000.0})          # a regulator stuck at 1 kPa: 9 mm off
    assert [t for t, u in drive.updates if u.new_setpoints is not None] == [2.25, 2.5, 2.75, 3.0]
    assert [t for t, u in drive.updates if u.phase == Phase.FAILED][:1] == [3.25]
    assert update.report.startswith("failed: pressure not reached: predicted pose still 9.00 mm off the plan "
                                    "after 1 s;")
    assert drive.reports()[0] == (2.25, "trim 1: predicted pose 9.000 mm off the plan")


def test_max_trims_failure_names_the_trims_and_the_error():
    tracker = exact_tracker(max_trims=2, pressure_max=1e6)
    drive = Drive(tracker)
    update = drive.run(2.0, lambda t, sp: {"seg0": 1000.0})
    assert update.phase == Phase.FAILED and tracker.trims == 2
    assert update.report == ("failed: pressure not reached after 2 trims: predicted pose 9.00 mm off the plan; "
                             "no longer held (the driver vents when its command_timeout runs out)")


def test_the_vented_failure_quotes_the_boards_vent_faults():
    leak = Fault(FaultCode.LEAK, "leak on seg0")
    stop = Fault(FaultCode.VENTED_REQUEST, "vented: by stop (until a new command)")
    watchdog = Fault(FaultCode.VENTED_WATCHDOG, "vented: no valid command")
    board = Fault(FaultCode.BOARD_WATCHDOG, "board watchdog: the board vented on its own (host silent)")
    # Chosen by code, not by words: a text that says "vent" under another code is not a reason.
    worded = Fault(FaultCode.UNKNOWN, "ventilation fan slow")
    for faults, why, typed in (([leak, stop, watchdog], f"{stop}; {watchdog}", (stop, watchdog)),
                               ([board, worded], str(board), (board,)), ([leak, worded], "vented", ()),
                               ([], "vented", ())):
        tracker = exact_tracker()
        update = tracker.update(now=0.1, last_sequence=1, vented=True, faults=faults, measured={"seg0": 0.0},
                                predict=predict_x)
        assert update.phase == Phase.FAILED and update.outcome == Outcome.FAILED
        assert update.report == (f"failed: the board is vented (fail-safe): {why}; no longer held (the driver "
                                 f"vents when its command_timeout runs out)")
        # the same reasons, typed (ExecutionState.fault_codes)
        assert update.event is Event.FAILED_VENTED and update.faults == typed
        assert [f.code for f in update.faults] == [f.code for f in typed]


def test_fibers_off_plan_are_named_and_time_out_from_the_plan_not_the_clock():
    tracker = exact_tracker(t0=2.0, timeout=1.0)
    for k in range(1, 66):
        update = tracker.update(now=2.0 + k * DT, last_sequence=1, vented=False, faults=[], measured={"seg0": 10e3},
                                predict=predict_x, fibers_off_plan=["seg0/f3", "seg0/f1"])
        assert (update.phase == Phase.FAILED) == (k == 65), k
    assert update.report.startswith("failed: fibers not as planned after 1 s: seg0/f1, seg0/f3;")
    tracker = exact_tracker()
    Drive(tracker).run(1.0, lambda t, sp: dict(sp))
    reports = []
    for k, off in enumerate([["b", "a"], ["b", "a"], [], ["a"]]):
        u = tracker.update(now=1.0 + (k + 1) * DT, last_sequence=1, vented=False, faults=[], measured={"seg0": 10e3},
                           predict=predict_x, fibers_off_plan=off)
        assert u.phase == Phase.HOLDING == tracker.phase
        reports.append(u.report)
    assert reports == ["holding: measured fibers differ from the plan: a, b (a sleeve leak or a stuck valve?)", None,
                       None, "holding: measured fibers differ from the plan: a (a sleeve leak or a stuck valve?)"]
