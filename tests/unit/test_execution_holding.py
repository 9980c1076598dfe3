"""The execution policy while holding: the heartbeat keeps the plan, the closed loop trims a pose that
drifts out of its band (a leak, a regulator), a hold without states is blind and says so, a board that
lost the held command is settled again, and the diagnostics' health of each."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from execution_toys import (DT, GAIN, Drive, ToyBoard, exact_tracker, held_tracker, predict_x, predict_xy, tip_at,
                            tracker_for)
from jam_controller.execution import Event, ExecutionConfig, ExecutionTracker, Outcome, Phase
from jam_controller.faults import Level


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


def test_an_outcome_is_given_once_and_hold_trims_carry_none():
    tracker = tracker_for(tolerance=1e-3)
    board = ToyBoard(tracker, offset=lambda t: 800.0 if t >= 2.0 else 0.0)
    board.run(10.0)
    with_outcome = [u for u in board.updates if u.outcome is not None]
    assert [u.outcome for u in with_outcome] == [Outcome.REACHED]
    assert tracker.hold_trims == 1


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


def test_a_chamber_the_board_does_not_report_is_not_trimmed():
    plan = {"seg0": 10e3, "seg1": 6e3}
    tracker = exact_tracker(plan, tip_at(GAIN * 10e3))
    drive = Drive(tracker)                                # the tip moves with seg0 only
    drive.run(1.0, lambda t, sp: {"seg0": sp["seg0"] - 2000.0})
    assert [u.new_setpoints for _, u in drive.updates if u.new_setpoints] == [{"seg0": 12e3, "seg1": 6e3}]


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


def test_the_end_of_blindness_is_reported_when_the_returning_driver_acknowledges_the_held_command():
    """The latched status would otherwise keep saying 'holding blind' while the plan is held again."""
    tracker, predict, t = held_tracker()
    blind = tracker.tick(t + 6.0)
    assert blind.event is Event.BLIND and tracker.blind
    back = tracker.update(now=t + 6.1, last_sequence=1, vented=False, faults=[], measured={"seg0": 1000.0},
                          predict=predict)
    assert back.event is Event.STATES_BACK and back.report.startswith("holding: valve_state back after")
    assert not tracker.blind and back.phase == Phase.HOLDING


def test_the_measured_tip_is_told_once_a_hold_while_the_model_judges():
    """tip_feedback model: the model's pose is held, and a fresh measured tip 2 mm off the plan is not hidden:
    told once (EVENT_TIP_NOTE, with its error), and carried by every judged update of the hold."""
    from jam_controller.tip_feedback import TipObservation, TipStatus

    tracker = exact_tracker()
    assert tracker.update(now=0.25, last_sequence=1, vented=False, faults=[], measured={"seg0": 10e3},
                          predict=predict_x).outcome == Outcome.REACHED
    tip = TipObservation(np.array([[GAIN * 10e3 + 2e-3, 0.0, 0.0]]), std=0.0, samples=10)
    updates = [tracker.update(now=0.25 + k * DT, last_sequence=1, vented=False, faults=[], measured={"seg0": 10e3},
                              predict=predict_x, tip=tip, tip_status=TipStatus.FRESH) for k in range(1, 4)]
    assert updates[0].event is Event.TIP_NOTE and updates[0].report == (
        "measured tip 2.000 mm off the plan while the model's pose is held (tip_feedback model; predicted 0.000 mm)")
    assert [u.report for u in updates[1:]] == [None, None] and tracker.phase == Phase.HOLDING
    assert all(u.measured_error == pytest.approx(2e-3, abs=1e-12) for u in updates)
