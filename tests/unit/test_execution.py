"""The planner's execution policy without ROS: settle, trim, hold, heartbeat, release, stop.

A toy board: the chamber settles at ``setpoint - offset(t)`` (a regulator offset, a leak that
starts later), with seeded Gaussian sensor noise; the toy model maps pressure to tip x linearly
(``gain`` m/Pa), so every expected value below follows from those two lines.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from jam_controller.execution import ExecutionConfig, ExecutionTracker, Outcome, Phase, heartbeat_problem
from jam_controller.faults import Fault, FaultCode, Level

GAIN = 1e-6   # m/Pa of the toy model


def tip_at(x: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = x
    return T


def predict_x(pressures):
    return tip_at(GAIN * pressures["seg0"])


class ToyBoard:
    def __init__(self, tracker, offset=0.0, noise=0.0, seed=0, apply=True, vented=False, faults=()):
        self.tracker = tracker
        self.setpoint = dict(tracker.setpoints)
        self.sequence = tracker.sequence
        self.offset = offset if callable(offset) else (lambda t, o=offset: o)
        self.rng = np.random.default_rng(seed)
        self.noise, self.apply, self.vented, self.faults = noise, apply, vented, list(faults)
        self.t = 0.0
        self.updates = []
        self.heartbeats = []

    def run(self, seconds, dt=0.01, until=None):
        update = None
        for _ in range(int(round(seconds / dt))):
            self.t = round(self.t + dt, 9)
            tick = self.tracker.tick(self.t)
            assert tick.phase == self.tracker.phase
            if tick.heartbeat:
                self.heartbeats.append(self.t)
            if tick.report:
                self.updates.append(tick)
            p = self.setpoint["seg0"] - self.offset(self.t) + self.noise * self.rng.standard_normal()
            update = self.tracker.update(now=self.t, last_sequence=self.sequence if self.apply else self.sequence - 1,
                                         vented=self.vented, faults=self.faults, measured={"seg0": p},
                                         predict=predict_x)
            # What the node reads off every update: its phase is the tracker's, and a judged error is
            # the toy model's error at the filtered pressure.
            assert update.phase == self.tracker.phase, (update, self.tracker.phase)
            if update.pose_error is not None:
                filtered = self.tracker._filters["seg0"].value
                assert update.pose_error == pytest.approx(GAIN * abs(filtered - self.tracker.planned_pressures["seg0"]),
                                                          rel=1e-9, abs=1e-15)
            if update.new_setpoints is not None:
                self.setpoint = dict(update.new_setpoints)
                self.sequence += 1
                self.tracker.retarget(self.sequence, self.t)
            if update.report:
                self.updates.append(update)
            if until is not None and update.phase in until:
                break
        return update

    def reports(self):
        return [u.report for u in self.updates]


def tracker_for(pressure=10e3, tolerance=1e-4, settle_time=0.2, timeout=5.0, pressure_max=15e3, **config):
    tracker = ExecutionTracker(ExecutionConfig(pressure_max=pressure_max, position_tolerance=tolerance,
                                               settle_time=settle_time, timeout=timeout, **config))
    tracker.start(1, {"seg0": pressure}, tip_at(GAIN * pressure), now=0.0)
    return tracker


# ------------------------------------------------------------------ settling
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


def test_a_command_never_applied_times_out():
    update = ToyBoard(tracker_for(timeout=0.5), apply=False).run(2.0, until=(Phase.FAILED,))
    assert update.phase == Phase.FAILED and "did not apply" in update.report


def test_no_state_at_all_times_out_on_the_clock():
    tracker = tracker_for(timeout=0.5)
    updates = [tracker.tick(0.01 * k) for k in range(1, 100)]
    failed = [u for u in updates if u.phase == Phase.FAILED]
    assert failed and "no valve_state" in failed[0].report
    assert updates.index(failed[0]) == 50          # first tick past 0.5 s


# ------------------------------------------------------------------ heartbeat and holding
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
            assert update.phase == Phase.IDLE and "no longer held" in update.report and update.outcome == Outcome.RELEASED
        before = len(board.heartbeats)
        board.run(2.0)
        assert len(board.heartbeats) == before, end


def test_release_with_nothing_held_says_so():
    tracker = ExecutionTracker(ExecutionConfig(pressure_max=15e3))
    assert "nothing was held" in tracker.release().report


def test_a_plan_without_pose_is_held_once_acknowledged():
    tracker = ExecutionTracker(ExecutionConfig(pressure_max=15e3, timeout=2.0))
    tracker.start(4, {"membrane": 10e3}, None, now=0.0)
    waiting = tracker.update(now=0.6, last_sequence=3, vented=False, faults=[], measured={}, predict=lambda p: None)
    assert waiting.phase == Phase.SETTLING and tracker.held_since is None
    done = tracker.update(now=0.7, last_sequence=4, vented=False, faults=[], measured={}, predict=lambda p: None)
    assert done.phase == Phase.HOLDING and "applied" in done.report
    assert tracker.held_since == 0.7                     # held since the state that acknowledged it


def test_no_trim_in_30_s_of_holding_with_noise_and_no_leak():
    """Sensor noise of 300 Pa is 0.3 mm of raw tip noise here: the hold filter and the hysteresis
    band (0.5 mm for 0.3 s) keep it from ever trimming."""
    tracker = tracker_for(tolerance=1e-3)
    board = ToyBoard(tracker, offset=0.0, noise=300.0, seed=5)
    board.run(1.0)
    assert tracker.phase == Phase.HOLDING
    board.run(30.0)
    assert tracker.phase == Phase.HOLDING and tracker.hold_trims == 0 and tracker.trims == 0


def test_a_leak_during_the_hold_is_trimmed_and_reported():
    """A leak starts at t = 2 s (the regulator then settles 800 Pa low: 0.8 mm, out of the 0.5 mm band):
    one hold trim brings the pose back; it is reported with the setpoint offset."""
    tracker = tracker_for(tolerance=1e-3)
    board = ToyBoard(tracker, offset=lambda t: 800.0 if t >= 2.0 else 0.0, noise=20.0, seed=2)
    board.run(1.5)
    assert tracker.phase == Phase.HOLDING and tracker.hold_trims == 0
    board.run(30.0)
    assert tracker.phase == Phase.HOLDING
    assert tracker.hold_trims == 1
    report = [r for r in board.reports() if r.startswith("holding: trim")]
    assert len(report) == 1 and "/min" in report[0]
    offset = float(re.search(r"seg0 ([+-][0-9]+) Pa", report[0]).group(1))
    # The trim fires 0.3 s after the filtered pose left the band (hold filter: 0.2 s): most of the way.
    assert 600.0 < offset < 900.0
    assert abs(board.setpoint["seg0"] - 10.8e3) < 200.0           # within 0.2 mm, in the 0.5 mm band


def test_a_brief_excursion_out_of_the_band_is_not_trimmed():
    """Hysteresis: out of the band for less than settle_time does not trim."""
    tracker = tracker_for(tolerance=1e-3, settle_time=0.3, filter_time=0.01, hold_filter_time=0.01)
    board = ToyBoard(tracker, offset=lambda t: 800.0 if 2.0 <= t < 2.15 else 0.0)
    board.run(5.0)
    assert tracker.phase == Phase.HOLDING and tracker.hold_trims == 0


def test_a_board_that_lost_the_held_command_is_settled_again():
    tracker = tracker_for()
    board = ToyBoard(tracker)
    board.run(1.0)
    assert tracker.phase == Phase.HOLDING
    update = tracker.update(now=1.01, last_sequence=0, vented=False, faults=[], measured={"seg0": 0.0},
                            predict=predict_x)
    assert update.phase == Phase.SETTLING and "re-sending" in update.report
    board.t = 1.01
    assert board.run(2.0, until=(Phase.HOLDING,)).phase == Phase.HOLDING


def test_holding_without_states_is_reported_blind_and_keeps_the_heartbeat():
    tracker = tracker_for(timeout=1.0, heartbeat_period=0.2)
    board = ToyBoard(tracker)
    board.run(1.0)
    assert tracker.phase == Phase.HOLDING
    updates = [tracker.tick(1.0 + 0.01 * k) for k in range(1, 300)]
    blind = [u.report for u in updates if u.report]
    assert len(blind) == 1 and blind[0].startswith("holding blind")
    assert sum(u.heartbeat for u in updates) >= 14


def test_a_new_plan_replaces_the_held_one():
    tracker = tracker_for()
    ToyBoard(tracker).run(1.0)
    tracker.start(7, {"seg0": 5e3}, tip_at(GAIN * 5e3), now=1.0)
    assert tracker.phase == Phase.SETTLING and tracker.sequence == 7 and tracker.hold_trims == 0


# ------------------------------------------------------------------ heartbeat vs watchdog
@pytest.mark.parametrize("period, timeout, ok", [(0.3, 1.0, True), (0.5, 1.0, True), (0.51, 1.0, False),
                                                 (2.0, None, True), (0.0, None, False), (float("nan"), 1.0, False)])
def test_a_heartbeat_slower_than_half_the_watchdog_is_refused(period, timeout, ok):
    problem = heartbeat_problem(period, timeout)
    assert (problem is None) == ok, problem
    if timeout is not None and not ok and math.isfinite(period) and period > 0:
        assert "too slow" in problem


def test_an_outcome_is_given_once_and_hold_trims_carry_none():
    tracker = tracker_for(tolerance=1e-3)
    board = ToyBoard(tracker, offset=lambda t: 800.0 if t >= 2.0 else 0.0)
    board.run(10.0)
    with_outcome = [u for u in board.updates if u.outcome is not None]
    assert [u.outcome for u in with_outcome] == [Outcome.REACHED]
    assert tracker.hold_trims == 1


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


def test_a_fiber_that_leaves_the_plan_while_held_is_reported_once_and_not_trimmed():
    tracker = tracker_for(tolerance=1e-3)
    board = ToyBoard(tracker)
    board.run(1.0)
    reports = []
    for k in range(1, 100):
        u = tracker.update(now=1.0 + 0.01 * k, last_sequence=board.sequence, vented=False, faults=[],
                           measured={"seg0": 5e3}, predict=predict_x, fibers_off_plan=["seg0/f1"])
        assert u.new_setpoints is None
        if u.report:
            reports.append(u.report)
    assert len(reports) == 1 and "seg0/f1" in reports[0]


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


def test_a_plan_held_at_zero_pressure_is_reached_within_the_achievable():
    """The chamber reads 400 Pa above a 0 Pa plan: a trim would go below 0, so nothing can change."""
    tracker = tracker_for(pressure=0.0, tolerance=1e-4)
    update = ToyBoard(tracker, offset=-400.0).run(2.0, until=(Phase.HOLDING, Phase.FAILED))
    assert update.phase == Phase.HOLDING and tracker.limited
    assert update.report.endswith("from the plan, setpoints cannot be trimmed further")


def test_a_failure_reports_the_last_pose_error():
    tracker = tracker_for(max_trims=0, timeout=60.0)
    update = ToyBoard(tracker, offset=400.0).run(2.0, until=(Phase.FAILED, Phase.HOLDING))
    assert update.phase == Phase.FAILED and update.pose_error == pytest.approx(400.0 * GAIN, rel=1e-9)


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


def test_health_for_diagnostics_ok_blind_limited_failed():
    assert ExecutionTracker(ExecutionConfig(pressure_max=15e3, timeout=1.0)).health(9.0) == (Level.OK, "idle")
    settling = tracker_for(timeout=1.0)                  # no state yet: silent since the plan was sent
    assert settling.health(1.0) == (Level.OK, "settling, command 1")
    assert settling.health(1.5) == (Level.WARN, "blind: no valve_state for 1.5 s while command 1 is held")
    tracker = tracker_for(timeout=1.0)
    board = ToyBoard(tracker)
    board.run(1.0)                                       # held; the last state at 1 s
    assert tracker.phase == Phase.HOLDING and tracker.sequence == 1
    assert tracker.health(2.0) == (Level.OK, "holding, command 1")          # exactly the timeout: not yet blind
    assert tracker.health(2.5) == (Level.WARN, "blind: no valve_state for 1.5 s while command 1 is held")
    limited = tracker_for(pressure=15e3, tolerance=1e-4, settle_time=0.1)
    ToyBoard(limited, offset=2000.0).run(2.0)
    assert limited.health(2.0) == (Level.WARN, "held within the achievable: a setpoint is at pressure_max")
    failed = tracker_for()
    ToyBoard(failed, vented=True).run(0.5)
    assert failed.health(0.5) == (Level.ERROR, "the plan failed (see execution_status); nothing is held")


# ------------------------------------------------------------------ exact reports, on noise-free states
DT = 1.0 / 64.0   # s between states: a binary fraction, so every time below is exact


def exact_tracker(plan=None, tips=None, t0=0.0, **config):
    """Filters off (time constant 0: the filtered pressure is the measured one), settle_time 0.25 s;
    the plan is sent at t0."""
    config = {"pressure_max": 15e3, "position_tolerance": 1e-3, "settle_time": 0.25, "timeout": 5.0,
              "filter_time": 0.0, "hold_filter_time": 0.0, **config}
    plan = plan or {"seg0": 10e3}
    tracker = ExecutionTracker(ExecutionConfig(**config))
    tracker.start(1, plan, tips if tips is not None else tip_at(GAIN * plan["seg0"]), now=t0)
    return tracker


class Drive:
    """The node's side, at exact times: a state every DT (``measured(t, setpoints)``), a trim sent
    with the next sequence and acknowledged at once."""

    def __init__(self, tracker, predict=predict_x):
        self.tracker, self.predict = tracker, predict
        self.k = round(tracker.started / DT)
        self.sequence = tracker.sequence
        self.setpoints = dict(tracker.setpoints)
        self.changed = tracker.started
        self.updates = []

    @property
    def t(self):
        return self.k * DT

    def run(self, until, measured):
        while self.t < until:
            self.k += 1
            update = self.tracker.update(now=self.t, last_sequence=self.sequence, vented=False, faults=[],
                                         measured=measured(self.t, self.setpoints), predict=self.predict)
            assert update.phase == self.tracker.phase
            # while held, every state settle_time after the last command is judged: its update carries
            # the pose error, the one the feedback shows
            if self.tracker.phase == Phase.HOLDING and self.t - self.changed >= self.tracker.config.settle_time:
                assert update.pose_error is not None and update.pose_error == self.tracker.last_error, self.t
            if update.new_setpoints is not None:
                self.setpoints = dict(update.new_setpoints)
                self.sequence += 1
                self.tracker.retarget(self.sequence, self.t)
                self.changed = self.t
            self.updates.append((self.t, update))
            if update.phase == Phase.FAILED:
                break
        return self.updates[-1][1]

    def reports(self):
        return [(t, u.report) for t, u in self.updates if u.report]


def predict_xy(pressures):
    """One tip: x from chamber a, y from chamber b."""
    T = np.eye(4)
    T[0, 3], T[1, 3] = GAIN * pressures["a"], GAIN * pressures["b"]
    return T


def test_hold_trims_report_their_count_rate_and_every_chambers_offset():
    """Reached at 0.25 s; from 0.5 s chamber a reads 600 Pa low and b 300 Pa high (0.671 mm, out of the
    0.5 mm band): trimmed at 0.75 s, settle_time later, by the whole offset. The leak on a doubles at
    0.875 s, before that trim is judged: out of the band again at once, trimmed again at 1.25 s."""
    plan = {"a": 10e3, "b": 8e3}
    tracker = exact_tracker(plan, predict_xy(plan))
    drive = Drive(tracker, predict_xy)
    leak = lambda t: 0.0 if t < 0.5 else 600.0 if t < 0.875 else 1200.0  # noqa: E731
    drive.run(3.0, lambda t, sp: {"a": sp["a"] - leak(t), "b": sp["b"] + (300.0 if t >= 0.5 else 0.0)})
    reports = drive.reports()
    assert reports == [
        (0.25, "reached: predicted pose within 0.000 +- 0.000 mm of the plan"),
        (0.75, "holding: trim 1 in 0.5 s of hold (120.0/min), predicted pose 0.671 mm off the plan; "
               "setpoint offsets a +600 Pa, b -300 Pa (a leak or a drifting regulator)"),
        (1.25, "holding: trim 2 in 1.0 s of hold (120.0/min), predicted pose 0.600 mm off the plan; "
               "setpoint offsets a +1200 Pa, b -300 Pa (a leak or a drifting regulator)"),
    ]
    trims = [u for _, u in drive.updates if u.new_setpoints is not None]
    assert [u.new_setpoints for u in trims] == [{"a": 10.6e3, "b": 7.7e3}, {"a": 11.2e3, "b": 7.7e3}]
    assert [u.pose_error for u in trims] == pytest.approx([GAIN * math.hypot(600.0, 300.0), GAIN * 600.0])
    assert tracker.hold_trims == 2 and tracker.trims == 0 and tracker.phase == Phase.HOLDING
    assert all(u.outcome is None for _, u in drive.updates[16:])      # the outcome was given once, when reached


def test_the_hold_trim_rate_is_per_minute_of_hold():
    """Three trims in 1.5 s of hold: 120/min (not 60 x 3 x 1.5, nor 60 / 3 / 1.5)."""
    tracker = exact_tracker()
    drive = Drive(tracker)
    leak = lambda t: 0.0 if t < 0.5 else 800.0 * (1 + int((t - 0.5) / 0.5))  # noqa: E731  # +800 Pa every 0.5 s
    drive.run(1.8, lambda t, sp: {"seg0": sp["seg0"] - leak(t)})
    texts = [r for _, r in drive.reports() if r.startswith("holding: trim")]
    assert [re.match(r"holding: trim (\d) in ([0-9.]+) s of hold \(([0-9.]+)/min\)", r).groups() for r in texts] == [
        ("1", "0.5", "120.0"), ("2", "1.0", "120.0"), ("3", "1.5", "120.0")]


def test_a_hold_that_runs_into_pressure_max_is_reported_within_the_achievable_once():
    """A plan at 14 kPa, held; from 1 s the chamber reads 2.5 kPa low. The hold trim can add only
    1 kPa (to pressure_max 15 kPa): the pose stays 1.5 mm off, and the user is told so, once."""
    tracker = exact_tracker({"seg0": 14e3})
    drive = Drive(tracker)
    drive.run(6.0, lambda t, sp: {"seg0": sp["seg0"] - (2500.0 if t >= 1.0 else 0.0)})
    reports = drive.reports()
    assert reports[:2] == [
        (0.25, "reached: predicted pose within 0.000 +- 0.000 mm of the plan"),
        (1.25, "holding: trim 1 in 1.0 s of hold (60.0/min), predicted pose 2.500 mm off the plan; "
               "setpoint offsets seg0 +1000 Pa (a leak or a drifting regulator)"),
    ]
    # (the leak's step at 1 s came in settled samples: the noise estimate counts it, hence the +-)
    assert len(reports) == 3 and reports[2][0] == 1.75 and re.fullmatch(
        r"holding within the achievable: predicted pose 1\.500 \+- 0\.[0-9]{3} mm from the plan, "
        r"setpoint of seg0 at pressure_max 15000 Pa", reports[2][1]), reports[2]
    assert tracker.phase == Phase.HOLDING and tracker.hold_trims == 1 and drive.setpoints == {"seg0": 15e3}
    assert tracker.last_error == pytest.approx(1.5e-3)


def test_a_pose_reached_near_the_edge_of_the_tolerance_is_trimmed_into_the_band_while_held():
    """0.8 mm off: reached (tolerance 1 mm), but out of the 0.5 mm hold band from the first held state
    on: trimmed settle_time later, by the whole 800 Pa."""
    tracker = exact_tracker()
    drive = Drive(tracker)
    drive.run(2.0, lambda t, sp: {"seg0": sp["seg0"] - 800.0})
    assert drive.reports() == [
        (0.25, "reached: predicted pose within 0.800 +- 0.000 mm of the plan"),
        (0.25 + DT + 0.25, "holding: trim 1 in 0.3 s of hold (225.9/min), predicted pose 0.800 mm off the plan; "
                           "setpoint offsets seg0 +800 Pa (a leak or a drifting regulator)"),
    ]
    assert drive.setpoints == {"seg0": 10.8e3} and tracker.last_error == 0.0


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


def test_holding_blind_is_reported_after_the_timeout_of_silence_once_per_silence():
    tracker = exact_tracker(t0=2.0, timeout=1.0, heartbeat_period=0.25)
    drive = Drive(tracker)
    drive.run(3.0, lambda t, sp: dict(sp))                            # held at 2.25 s; last state at 3 s
    assert tracker.phase == Phase.HOLDING

    def silence(start, end):
        return [(t, tracker.tick(t)) for t in np.arange(start + DT, end + DT / 2, DT)]

    ticks = silence(3.0, 4.0)                                        # exactly the timeout: not yet blind
    assert [u.report for _, u in ticks if u.report] == []
    assert sum(u.heartbeat for _, u in ticks) == 4                   # the heartbeat goes on
    blind = tracker.tick(4.0 + DT)
    assert blind.phase == Phase.HOLDING and blind.report == ("holding blind: no valve_state for 1.0 s; still sending "
                                                             "command 1 for a driver that returns")
    assert [u.report for _, u in silence(4.0 + DT, 6.0) if u.report] == []         # once
    drive.k = round(6.0 / DT)
    drive.run(6.5, lambda t, sp: dict(sp))                            # the driver returns: its first state says so
    assert [(t, r) for t, r in drive.reports() if t > 6.0] == [
        (6.0 + DT, "holding: valve_state back after 3.0 s; command 1 acknowledged")]
    assert [u.report for _, u in silence(6.5, 7.5) if u.report] == []
    again = tracker.tick(7.5 + DT)                                   # ... and goes silent again: told again
    assert again.blind and again.report.startswith("holding blind")
    assert not tracker.tick(7.5 + 2 * DT).blind                      # once per blind spell


def test_the_vented_failure_quotes_the_boards_vent_faults():
    leak = Fault(FaultCode.LEAK, "leak on seg0")
    stop = Fault(FaultCode.VENTED_REQUEST, "vented: by stop (until a new command)")
    watchdog = Fault(FaultCode.VENTED_WATCHDOG, "vented: no valid command")
    board = Fault(FaultCode.BOARD_WATCHDOG, "board watchdog: the board vented on its own (host silent)")
    # Chosen by code, not by words: a text that says "vent" under another code is not a reason.
    worded = Fault(FaultCode.UNKNOWN, "ventilation fan slow")
    for faults, why in (([leak, stop, watchdog], f"{stop}; {watchdog}"), ([board, worded], str(board)),
                        ([leak, worded], "vented"), ([], "vented")):
        tracker = exact_tracker()
        update = tracker.update(now=0.1, last_sequence=1, vented=True, faults=faults, measured={"seg0": 0.0},
                                predict=predict_x)
        assert update.phase == Phase.FAILED and update.outcome == Outcome.FAILED
        assert update.report == (f"failed: the board is vented (fail-safe): {why}; no longer held (the driver "
                                 f"vents when its command_timeout runs out)")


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


def test_a_chamber_the_board_does_not_report_is_not_trimmed():
    plan = {"seg0": 10e3, "seg1": 6e3}
    tracker = exact_tracker(plan, tip_at(GAIN * 10e3))
    drive = Drive(tracker)                                # the tip moves with seg0 only
    drive.run(1.0, lambda t, sp: {"seg0": sp["seg0"] - 2000.0})
    assert [u.new_setpoints for _, u in drive.updates if u.new_setpoints] == [{"seg0": 12e3, "seg1": 6e3}]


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


def test_a_board_that_lost_the_held_command_is_settled_again_with_every_trim_and_the_timeout_anew():
    """Held after one trim (max_trims 1); at 3 s the driver restarts and reads 2.7 kPa low of the trimmed
    setpoint (1.5 mm): it is settled again, from 3 s, with its one trim."""
    tracker = exact_tracker(max_trims=1, timeout=2.0)
    drive = Drive(tracker)
    drive.run(3.0, lambda t, sp: {"seg0": sp["seg0"] - 1200.0})
    assert tracker.phase == Phase.HOLDING and tracker.trims == 1 and drive.setpoints == {"seg0": 11.2e3}
    lost = tracker.update(now=3.0, last_sequence=0, vented=False, faults=[], measured={"seg0": 8.5e3},
                          predict=predict_x)
    assert lost.phase == Phase.SETTLING and lost.report == ("settling: the board reports command 0, not the held 2; "
                                                            "re-sending it")
    drive.k = round(3.0 / DT)
    drive.run(6.0, lambda t, sp: {"seg0": sp["seg0"] - 2700.0})
    after = [r for t, r in drive.reports() if t > 3.0]
    assert after[0] == "trim 1: predicted pose 1.500 mm off the plan" and len(after) == 2
    assert after[1].startswith("reached: predicted pose within 0.000 +- ")   # (the restart's step counts as noise)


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


def test_states_that_start_after_settle_time_give_a_noise_estimate_from_the_first_two():
    """A driver that starts late: its first state (0.5 s, not yet acknowledged) is already settled, so the
    difference to the second (200 Pa) is noise: sigma = 100 sqrt(2) Pa, the std GAIN sigma (filter off)."""
    tracker = exact_tracker()
    tracker.update(now=0.5, last_sequence=0, vented=False, faults=[], measured={"seg0": 10e3 + 700.0},
                   predict=predict_x)
    reached = tracker.update(now=0.5 + DT, last_sequence=1, vented=False, faults=[], measured={"seg0": 10e3 + 500.0},
                             predict=predict_x)
    assert reached.report == "reached: predicted pose within 0.500 +- 0.141 mm of the plan"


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
