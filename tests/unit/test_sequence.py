"""Running a jam-timing plan's steps (jam_controller.sequence): jam, wait for the vacuum, record the
pressure at the jam instant, inflate, the last step re-solved and handed to the closed loop; a jam
not confirmed in time fails."""

import pytest

from jam_controller.sequence import Action, SequenceStep, SequenceTracker, Stage

F = ("seg0/f0", "seg0/f1")
THRESHOLD = 5e3


def two_steps(timeout=1.0, resolve=None):
    s1 = SequenceStep({F[0]: True, F[1]: False}, (F[0],), {"seg0": 6e3}, timeout)
    s2 = SequenceStep({F[0]: True, F[1]: True}, (F[1],), {"seg0": 11e3}, timeout)
    return SequenceTracker([s1, s2], THRESHOLD, pressure_tolerance=200.0, resolve=resolve)


def test_a_two_step_plan_jams_at_rest_inflates_then_jams_its_neighbour_and_resolves_the_last_pressure():
    seen = {}

    def resolve(locks):
        seen.update(locks)
        return {"seg0": 10.5e3}

    t = two_steps(resolve=resolve)
    u = t.start(0.0)
    assert u.action is Action.COMMAND and u.stage is Stage.RELEASING                  # from rest, always
    assert u.fibers == {F[0]: False, F[1]: False} and u.chambers == {"seg0": 0.0}
    assert t.update(0.02, {F[1]: 9e3}, {"seg0": 0.0}).action is Action.WAIT         # a fiber still locked
    assert t.update(0.04, {}, {"seg0": 800.0}).action is Action.WAIT                 # the chamber not vented
    u = t.update(0.06, {F[1]: 1e3}, {"seg0": 100.0})
    assert u.action is Action.COMMAND and u.fibers == {F[0]: True, F[1]: False} and u.chambers == {"seg0": 0.0}
    # no vacuum yet: wait
    assert t.update(0.1, {F[0]: 1e3}, {"seg0": 0.0}).action is Action.WAIT
    u = t.update(0.2, {F[0]: 8e3}, {"seg0": 10.0})
    assert u.action is Action.COMMAND and u.stage is Stage.INFLATING and u.chambers == {"seg0": 6e3}
    assert t.lock_pressures == {F[0]: 10.0}
    # not yet at p2
    assert t.update(0.3, {F[0]: 8e3}, {"seg0": 5e3}).action is Action.WAIT
    u = t.update(0.4, {F[0]: 8e3}, {"seg0": 5.9e3})
    assert u.action is Action.COMMAND and u.step == 1 and u.stage is Stage.JAMMING
    assert u.fibers == {F[0]: True, F[1]: True} and u.chambers == {"seg0": 6e3}    # held at p2 while jamming
    assert t.update(0.5, {F[0]: 8e3, F[1]: 2e3}, {"seg0": 5.95e3}).action is Action.WAIT
    u = t.update(0.6, {F[0]: 8e3, F[1]: 9e3}, {"seg0": 5.97e3})
    assert u.action is Action.FINAL and u.chambers == {"seg0": 10.5e3} and u.stage is Stage.FINAL
    assert seen == {F[0]: 10.0, F[1]: 5.97e3}          # the filtered pressure at each jam instant
    assert t.update(0.7, {}, {}).action is Action.WAIT  # the closed loop has it now


def test_without_resolve_the_last_step_keeps_its_planned_setpoints():
    t = SequenceTracker([SequenceStep({F[0]: True}, (F[0],), {"seg0": 9e3})], THRESHOLD)
    t.start(0.0)
    t.update(0.05, {}, {"seg0": 0.0})
    u = t.update(0.1, {F[0]: 6e3}, {"seg0": 0.0})
    assert u.action is Action.FINAL and u.chambers == {"seg0": 9e3}


def at_rest(t, now=0.0):
    t.start(now)
    return t.update(now, {}, {"seg0": 0.0})


def test_a_state_not_at_rest_in_time_fails_before_the_first_step():
    t = two_steps(timeout=0.5)
    t.start(0.0)
    u = t.update(0.6, {F[0]: 9e3}, {"seg0": 0.0})
    assert u.action is Action.FAILED and "not at rest within 0.5 s" in u.reason and F[0] in u.reason


def test_a_jam_not_confirmed_within_its_timeout_fails_with_the_reason():
    t = two_steps(timeout=0.5)
    at_rest(t)
    assert t.update(0.5, {F[0]: 4.9e3}, {"seg0": 0.0}).action is Action.WAIT      # at the timeout: still waits
    u = t.update(0.51, {F[0]: 4.9e3}, {"seg0": 0.0})
    assert u.action is Action.FAILED and u.stage is Stage.FAILED
    assert "jam not confirmed within 0.5 s" in u.reason and F[0] in u.reason
    assert t.update(0.6, {F[0]: 9e3}, {"seg0": 0.0}).action is Action.WAIT          # failed stays failed


def test_the_second_jam_times_out_from_its_own_start():
    t = two_steps(timeout=0.5)
    at_rest(t)
    t.update(0.4, {F[0]: 8e3}, {"seg0": 0.0})
    assert t.update(0.8, {F[0]: 8e3}, {"seg0": 6e3}).step == 1          # inflated at 0.8: jams f1 from now
    assert t.update(1.2, {F[0]: 8e3}, {"seg0": 6e3}).action is Action.WAIT
    assert t.update(1.31, {F[0]: 8e3}, {"seg0": 6e3}).action is Action.FAILED


def test_a_chamber_that_does_not_reach_its_setpoint_fails():
    t = two_steps(timeout=0.5)
    at_rest(t)
    t.update(0.1, {F[0]: 8e3}, {"seg0": 0.0})
    u = t.update(0.7, {F[0]: 8e3}, {"seg0": 3e3})
    assert u.action is Action.FAILED and "chamber not at its setpoint" in u.reason


@pytest.mark.parametrize("bad", [
    dict(steps=[]),
    dict(steps=[SequenceStep({F[0]: False}, (F[0],), {"seg0": 1e3})]),
    dict(steps=[SequenceStep({F[0]: True}, (F[0],), {"seg0": 1e3}, jam_timeout=0.0)]),
    dict(steps=[SequenceStep({F[0]: True}, (F[0],), {"seg0": 1e3})], jam_threshold=float("nan")),
])
def test_bad_sequences_are_refused_with_a_reason(bad):
    args = dict(jam_threshold=THRESHOLD) | bad
    with pytest.raises(ValueError):
        SequenceTracker(args.pop("steps"), **args)


def test_the_chamber_dwells_at_the_jam_pressure_and_the_lock_is_the_confirmation_instant():
    t = SequenceTracker([SequenceStep({F[0]: True}, (F[0],), {"seg0": 9e3})], THRESHOLD, dwell=0.1)
    at_rest(t)
    assert t.update(0.10, {F[0]: 6e3}, {"seg0": 40.0}).action is Action.WAIT        # confirmed: dwells
    assert t.lock_pressures == {F[0]: 40.0}
    assert t.update(0.19, {F[0]: 9e3}, {"seg0": 60.0}).action is Action.WAIT
    u = t.update(0.21, {F[0]: 9e3}, {"seg0": 70.0})
    assert u.action is Action.FINAL and t.lock_pressures == {F[0]: 40.0}
