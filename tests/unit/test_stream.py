"""Stamps of the measured state stream: stale states, restarted streams, the display grid."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from jam_model.stream import DisplayThrottle, StampGate, Verdict


def test_a_state_slightly_older_than_the_last_is_stale_and_a_much_older_one_restarts_the_stream():
    gate = StampGate(restart_threshold=1.0)
    assert gate.judge(100.0) is Verdict.NEW
    gate.accept(100.0)
    assert gate.judge(100.0) is Verdict.NEW            # as new as the last: accepted (same sample twice)
    assert gate.judge(99.5) is Verdict.STALE           # 0.5 s back: reordered or late, ignored
    assert gate.judge(98.9) is Verdict.RESTART         # 1.1 s back: a new stream
    gate.accept(0.0)                                   # the node accepts the restarted stream...
    assert gate.judge(0.01) is Verdict.NEW             # ...and follows it from there


def test_a_zero_restart_threshold_treats_every_step_back_as_a_restart():
    gate = StampGate(restart_threshold=0.0)
    gate.accept(5.0)
    assert gate.judge(4.999) is Verdict.RESTART


def test_a_100_hz_stream_shown_at_20_hz_gives_every_fifth_state():
    throttle = DisplayThrottle(20.0)
    shown = []
    for i in range(100):
        stamp = 1000.0 + i * 0.01
        if throttle.due(stamp):
            throttle.shown(stamp)
            shown.append(i)
    assert shown == list(range(0, 100, 5))


@given(st.lists(st.floats(0.002, 0.02), min_size=200, max_size=400), st.floats(1.0, 50.0))
def test_the_display_rate_holds_on_a_jittered_stream(steps, rate):
    throttle = DisplayThrottle(rate)
    stamp, frames = 0.0, 0
    for dt in steps:
        stamp += dt
        if throttle.due(stamp):
            throttle.shown(stamp)
            frames += 1
    # Frames sit on a grid of 1/rate s of state time: never more than one per period (plus the
    # first), and never a gap longer than a period plus one state interval.
    assert frames <= stamp * rate + 1
    assert frames >= stamp * rate / (1.0 + 0.02 * rate) - 1


def test_display_rate_zero_shows_nothing_and_a_reset_shows_the_next_state():
    off = DisplayThrottle(0.0)
    assert not off.due(1.0)
    throttle = DisplayThrottle(20.0)
    throttle.shown(10.0)
    assert not throttle.due(10.01)
    throttle.reset()
    assert throttle.due(0.0)
