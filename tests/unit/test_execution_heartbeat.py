"""The execution policy's clock and its endings: the heartbeat's period against the driver's watchdog, the
stop's vent resent until a state shows it, release, and the rules changed at run time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from execution_toys import ToyBoard, predict_x, tracker_for
from jam_controller.execution import ExecutionConfig, ExecutionTracker, Outcome, Phase, heartbeat_problem


def test_the_heartbeat_runs_while_settling_and_holding_at_its_period():
    tracker = tracker_for(heartbeat_period=0.25)
    board = ToyBoard(tracker, offset=0.0)
    board.run(5.0)
    assert tracker.phase == Phase.HOLDING
    gaps = np.diff([0.0] + board.heartbeats)
    assert len(board.heartbeats) == 20 and np.allclose(gaps, 0.25)


def test_an_unacknowledged_command_is_resent_by_the_heartbeat_until_the_timeout():
    tracker = tracker_for(timeout=2.0, heartbeat_period=0.5)
    board = ToyBoard(tracker, apply=False)
    update = board.run(3.0, until=(Phase.FAILED,))
    assert board.heartbeats == [0.5, 1.0, 1.5, 2.0]
    assert update.phase == Phase.FAILED and "did not apply" in update.report


def test_a_stop_resends_its_vent_command_until_a_state_shows_it_then_never_again():
    """The driver reads commands best effort: a stop's vent command lost on a lossy link would leave the
    chambers pressurized until the watchdog. The vent is resent every heartbeat period until a state shows
    the board vented with the vent's sequence, and for at most the execution timeout."""
    tracker = tracker_for(heartbeat_period=0.1, timeout=2.0)
    board = ToyBoard(tracker)
    board.run(1.0)
    tracker.stop(vent_sequence=7, now=board.t)
    resent = []
    for k in range(1, 31):                         # 0.3 s of ticks, the vent not yet seen on the board
        t = board.t + 0.01 * k
        if tracker.tick(t).heartbeat:
            resent.append(round(t - board.t, 3))
        tracker.vent_seen(last_sequence=1, vented=False)      # states still of the old command
    gaps = np.diff([0.0] + resent)                 # every heartbeat period (plus at most one 10 ms tick)
    assert len(resent) >= 2 and all(0.1 - 1e-9 <= g <= 0.11 + 1e-9 for g in gaps) and tracker.vent_pending, resent
    tracker.vent_seen(last_sequence=7, vented=False)          # acknowledged but not yet vented: keep on
    assert tracker.vent_pending
    tracker.vent_seen(last_sequence=7, vented=True)
    assert not tracker.vent_pending
    assert not any(tracker.tick(board.t + 0.3 + 0.01 * k).heartbeat for k in range(1, 200))


def test_a_vent_nobody_acknowledges_is_resent_for_the_execution_timeout_only():
    tracker = tracker_for(heartbeat_period=0.1, timeout=1.0)
    tracker.stop(vent_sequence=2, now=10.0)
    beats = [t for t in np.arange(10.01, 13.0, 0.01) if tracker.tick(float(t)).heartbeat]
    assert 9 <= len(beats) <= 10 and max(beats) <= 11.0 + 1e-9
    assert not tracker.vent_pending
    assert tracker.stop().phase == Phase.STOPPED and not tracker.vent_pending     # a stop without a vent command


def test_the_automatic_heartbeat_is_a_tenth_of_a_known_watchdog_else_of_1_s():
    from jam_controller.execution import HEARTBEATS_PER_TIMEOUT, auto_heartbeat_period

    assert HEARTBEATS_PER_TIMEOUT == 10
    assert auto_heartbeat_period(1.0) == pytest.approx(0.1, rel=1e-15)
    assert auto_heartbeat_period(0.5) == pytest.approx(0.05, rel=1e-15)      # under 1 s too
    assert auto_heartbeat_period(2.5) == pytest.approx(0.25, rel=1e-15)
    for unknown in (None, 0.0, -1.0, float("nan"), float("inf")):
        assert auto_heartbeat_period(unknown) == pytest.approx(0.1, rel=1e-15), unknown


def test_the_vent_resend_at_its_exact_boundaries():
    """Exact binary times: a resend is due at exactly one heartbeat period, and resends go on up to
    and including exactly the execution timeout after the stop; every update says STOPPED."""
    tracker = tracker_for(heartbeat_period=0.5, timeout=1.0)
    tracker.stop(vent_sequence=4, now=10.0)
    assert tracker.tick(10.25).heartbeat is False
    first = tracker.tick(10.5)
    assert first.heartbeat is True and first.phase == Phase.STOPPED
    last = tracker.tick(11.0)                       # 1.0 s after the stop: not yet over the timeout
    assert last.heartbeat is True and last.phase == Phase.STOPPED and tracker.vent_pending
    over = tracker.tick(11.25)
    assert over.heartbeat is False and over.phase == Phase.STOPPED and not tracker.vent_pending


def test_a_stop_without_the_time_it_was_sent_resends_nothing():
    tracker = tracker_for(heartbeat_period=0.1)
    tracker.stop(vent_sequence=5)
    assert not tracker.vent_pending
    assert not any(tracker.tick(1.0 + 0.1 * k).heartbeat for k in range(20))


def test_a_state_given_to_update_while_stopped_ends_the_vent_resend():
    """The node may hand every state to update(); while stopped, a state showing the vent ends it."""
    tracker = tracker_for(heartbeat_period=0.1, timeout=5.0)
    tracker.stop(vent_sequence=9, now=1.0)
    common = dict(faults=[], measured={"seg0": 0.0}, predict=predict_x)
    assert tracker.update(now=1.01, last_sequence=1, vented=False, **common).phase == Phase.STOPPED
    assert tracker.vent_pending
    tracker.update(now=1.02, last_sequence=9, vented=False, **common)
    assert tracker.vent_pending
    tracker.update(now=1.03, last_sequence=9, vented=True, **common)
    assert not tracker.vent_pending
    assert not tracker.tick(1.5).heartbeat


def test_failed_stopped_and_released_plans_get_no_heartbeat():
    for end in ("fail", "stop", "release"):
        tracker = tracker_for(heartbeat_period=0.1)
        board = ToyBoard(tracker)
        board.run(1.0)
        if end == "fail":
            board.vented = True
            board.run(0.05)
            assert tracker.phase == Phase.FAILED
        elif end == "stop":
            stopped = tracker.stop()
            assert stopped.phase == Phase.STOPPED and stopped.outcome == Outcome.STOPPED
        else:
            update = tracker.release()
            assert update.phase == Phase.IDLE and "no longer held" in update.report
            assert update.outcome == Outcome.RELEASED
        before = len(board.heartbeats)
        board.run(2.0)
        assert len(board.heartbeats) == before, end


def test_release_with_nothing_held_says_so():
    tracker = ExecutionTracker(ExecutionConfig(pressure_max=15e3))
    assert "nothing was held" in tracker.release().report


@pytest.mark.parametrize("period, timeout, ok", [(0.3, 1.0, True), (0.5, 1.0, True), (0.51, 1.0, False),
                                                 (2.0, None, True), (0.0, None, False), (float("nan"), 1.0, False)])
def test_a_heartbeat_slower_than_half_the_watchdog_is_refused(period, timeout, ok):
    problem = heartbeat_problem(period, timeout)
    assert (problem is None) == ok, problem
    if timeout is not None and not ok and math.isfinite(period) and period > 0:
        assert "too slow" in problem


@pytest.mark.parametrize("period, timeout, slow", [(0.51, 1.0, "0.01 s too slow"), (2.0, 3.0, "0.5 s too slow")])
def test_a_refused_heartbeat_says_by_how_much_it_is_too_slow(period, timeout, slow):
    assert f"({slow})" in heartbeat_problem(period, timeout)


def test_a_driver_that_reports_no_watchdog_refuses_no_heartbeat():
    """command_timeout 0 is what a state says before the driver filled it in: nothing to fit."""
    assert heartbeat_problem(5.0, 0.0) is None


def test_configure_changes_the_rule_at_run_time():
    tracker = tracker_for(tolerance=1e-4)
    tracker.configure(position_tolerance=1e-3)
    assert tracker.config.position_tolerance == 1e-3 and tracker.config.settle_time == 0.2
    update = ToyBoard(tracker, offset=400.0).run(2.0, until=(Phase.HOLDING, Phase.FAILED))
    assert update.report.startswith("reached") and tracker.trims == 0   # 0.4 mm: within the new tolerance


def test_stop_and_release_say_what_they_ended():
    tracker = tracker_for()
    ToyBoard(tracker).run(1.0)
    update = tracker.stop()
    assert tracker.phase == Phase.STOPPED and update.phase == Phase.STOPPED
    assert update.report == "stopped: every channel vented on request (was holding, command 1)"
    assert tracker.stop().report == "stopped: every channel vented on request"
    update = tracker.release()
    assert update.phase == Phase.STOPPED and tracker.phase == Phase.STOPPED
    assert update.report == "released: nothing was held (phase stopped)"
    tracker = tracker_for()
    update = tracker.release()
    assert update.phase == Phase.IDLE and tracker.phase == Phase.IDLE
    assert update.report.startswith("released: command 1 no longer held")
