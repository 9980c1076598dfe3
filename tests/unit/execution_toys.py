"""The execution policy's test toys (tests/unit/test_execution_*.py): a toy board and the node's side at
exact times.

A toy board: the chamber settles at ``setpoint - offset(t)`` (a regulator offset, a leak that
starts later), with seeded Gaussian sensor noise; the toy model maps pressure to tip x linearly
(``GAIN`` m/Pa), so every expected value in the tests follows from those two lines.
"""

from __future__ import annotations

import numpy as np
import pytest

from jam_controller.execution import ExecutionConfig, ExecutionTracker, Phase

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


def held_tracker():
    """A plan held at 1 kPa after 0.3 s of states on it (settle_time 0, a 5 s timeout), its predict and the
    time of its last state."""
    tracker = ExecutionTracker(ExecutionConfig(pressure_max=15e3, settle_time=0.0, timeout=5.0))
    tip = np.eye(4)
    tracker.start(1, {"seg0": 1000.0}, [tip], 0.0)

    def predict(pressures):
        return np.array([tip])
    t = 0.0
    for _ in range(30):
        t += 0.01
        update = tracker.update(now=t, last_sequence=1, vented=False, faults=[], measured={"seg0": 1000.0},
                                predict=predict)
    assert tracker.phase == Phase.HOLDING, update
    return tracker, predict, t
