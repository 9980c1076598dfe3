"""The heartbeat's clock thread without ROS: it ticks on its own, survives a bad tick, stops cleanly."""

from __future__ import annotations

import threading
import time

import pytest

from jam_controller.clock_thread import ClockThread


def test_it_ticks_on_its_own_thread_at_its_period_until_stopped():
    """0.3 s at 20 ms is 15 ticks; a loaded machine delays some, so the bound is wide (>= 8), and none
    may come after stop() returned."""
    calls = []
    clock = ClockThread(lambda: calls.append((time.monotonic(), threading.current_thread().name)), 0.02, "beat")
    clock.start()
    time.sleep(0.3)
    assert clock.stop() and not clock.alive
    count = len(calls)
    time.sleep(0.1)
    assert len(calls) == count
    assert 8 <= count <= 16, count
    assert {name for _, name in calls} == {"beat"}


def test_a_tick_that_raises_is_reported_and_the_clock_goes_on():
    calls, errors = [], []

    def tick():
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("publisher's context is invalid")

    clock = ClockThread(tick, 0.01, "beat", on_error=errors.append).start()
    deadline = time.monotonic() + 5.0
    while len(calls) < 3 and time.monotonic() < deadline:
        time.sleep(0.01)
    clock.stop()
    assert len(calls) >= 3
    assert [str(e) for e in errors] == ["publisher's context is invalid"]


def test_a_stalled_tick_is_not_followed_by_a_burst_of_catch_up_ticks():
    """A tick that takes 10 periods: the clock starts again a period after it (the tick reads the time
    itself; the ten missed calls at once would only publish ten heartbeats at once)."""
    times, stall_ended = [], []

    def tick():
        times.append(time.monotonic())
        if len(times) == 1:
            time.sleep(0.2)
            stall_ended.append(time.monotonic())

    clock = ClockThread(tick, 0.02, "beat").start()
    deadline = time.monotonic() + 5.0
    while (not stall_ended or time.monotonic() < stall_ended[0] + 0.15) and time.monotonic() < deadline:
        time.sleep(0.01)
    clock.stop()
    ended = stall_ended[0]
    assert len(times) >= 2 and times[1] >= ended + 0.019, [t - ended for t in times[1:]]   # (1 ms: timer rounding)
    assert len([t for t in times if ended <= t <= ended + 0.1]) <= 6, [t - ended for t in times[1:]]


def test_stop_returns_at_once_with_a_long_period_and_a_period_must_be_positive():
    clock = ClockThread(lambda: None, 3600.0, "beat").start()
    t0 = time.monotonic()
    assert clock.stop()
    assert time.monotonic() - t0 < 1.0
    assert ClockThread(lambda: None, 1.0, "never started").stop()
    with pytest.raises(ValueError):
        ClockThread(lambda: None, 0.0, "beat")
