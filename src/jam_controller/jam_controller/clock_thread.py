"""A clock on a thread of its own: calls a function every period until stopped (no rclpy).

The planner's heartbeat runs on one (planner_node.py): an executor's timer waits behind every
callback queued before it, and under CPU load the queue of 100 Hz valve_states does not drain, so a
timer-driven heartbeat starved and the driver's watchdog vented a held plan. A thread of its own
needs only the OS scheduler and the GIL, which the busy executor thread gives up every switch
interval (5 ms).
"""

from __future__ import annotations

import threading
import time
from typing import Callable

__all__ = ["ClockThread"]


class ClockThread:
    """Calls ``tick()`` every ``period`` s on a daemon thread until :meth:`stop`.

    The calls keep to a fixed grid (a slow call does not shift the next one); after a stall longer than
    a period the clock starts a new grid from now instead of calling ``tick`` in a burst to catch up:
    ``tick`` reads the time itself, and one late call does what the missed ones would have done.
    An exception from ``tick`` goes to ``on_error`` (if given) and the clock goes on: one bad call must
    not end a heartbeat.
    """

    def __init__(self, tick: Callable[[], None], period: float, name: str,
                 on_error: Callable[[BaseException], None] | None = None):
        if not (period > 0.0):
            raise ValueError(f"period must be > 0 s, got {period!r}")
        self.period = period
        self._tick, self._on_error = tick, on_error
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def start(self) -> "ClockThread":
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> bool:
        """Stop and wait up to ``timeout`` s for a call in progress to finish; True once the thread ended."""
        self._stop.set()
        if self._thread.ident is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        return not self._thread.is_alive()

    def _run(self) -> None:
        due = time.monotonic() + self.period
        while not self._stop.wait(max(due - time.monotonic(), 0.0)):
            try:
                self._tick()
            except Exception as exc:
                if self._on_error is not None:
                    try:
                        self._on_error(exc)
                    except Exception:
                        pass
            due += self.period
            now = time.monotonic()
            if due <= now:
                due = now + self.period
