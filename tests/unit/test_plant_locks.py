"""The simulated actuator's lock lengths: jam_model.lock_tracker, Plant.observe and the sim board's
fine steps (sim.plant.lock_lengths tracked).

Expected lock stretches come from closed forms of the paper's rule (free stretch of eq 28 for a
straight segment; a fiber's length s/L (1 - kappa r cos) beside one taut fiber at rest) and, for
the board, from the true state sampled here every 0.05 ms, independently of the board's steps.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from jam_controller.boards.sim import LOCK_STEP, SimulatedBoard
from jam_model import ModelError, forward_kinematics, stretch_from_pressure
from jam_model.lock_tracker import FiberLock, LockState, lock_arrays
from jam_model.plant import Plant, PlantConstants, plant_problem
from jam_model.scene import load_scene
from jam_model.channels import fiber_channel

SCENES = Path(__file__).resolve().parents[2] / "config" / "scenes"
OMNI = load_scene(SCENES / "omni.yaml")
SEG = OMNI.segments[0]
TRACKED = dataclasses.replace(PlantConstants.of_scene(OMNI), lock_lengths="tracked")
VAC = OMNI.vacuum_pressure


def lam_of(p):
    return float(stretch_from_pressure(p, OMNI.ogden, SEG.inner_radius, SEG.wall_thickness))


def state(jammed=(), pressure=0.0, vacuum=None):
    fibers = {fiber_channel("seg0", j): (VAC if vacuum is None else vacuum.get(j, VAC)) if j in jammed else 0.0
              for j in range(8)}
    return fibers, {"seg0": pressure}


def beside_one_at_rest(p, angle):
    """A fiber's stretch at ``angle`` from the one taut fiber (lock 1) at pressure p: the paper's
    single-fiber state a = (lam + 1) / 2, |c| = (lam - 1) / 2, so a - |c| cos(angle)."""
    lam = lam_of(p)
    return 0.5 * (lam + 1.0) - 0.5 * (lam - 1.0) * math.cos(angle)


# --------------------------------------------------------------------------- the tracker
def test_the_tracker_locks_on_jam_keeps_while_jammed_and_clears_on_release():
    s = LockState()
    assert not s.started and s.newly_jammed({"a": True}) == ()
    s = s.advance({"a": True, "b": False}, {}, 0.0)               # first state: a was already jammed
    assert s.locks["a"] == FiberLock(1.0, True, s.locks["a"].since) and math.isnan(s.locks["a"].since)
    assert s.assumed == ("a",)
    assert s.newly_jammed({"a": True, "b": True}) == ("b",)
    s = s.advance({"a": True, "b": True}, {"b": 1.07}, 0.5)
    assert s.locks["b"] == FiberLock(1.07, False, 0.5) and s.stretch("b") == 1.07
    s = s.advance({"a": False, "b": True}, {}, 0.6)               # a released; b keeps its lock
    assert set(s.locks) == {"b"} and s.stretch("a") == 1.0 and s.assumed == ()
    s = s.advance({"a": True, "b": True}, {"a": 1.2}, 0.7)        # a re-jams at the length of that moment
    assert s.locks["a"] == FiberLock(1.2, False, 0.7)
    with pytest.raises(ValueError, match="stretch at that instant"):
        s.advance({"a": False, "b": False, "c": True}, {}, 0.8)
    with pytest.raises(ValueError, match="> 0"):
        s.advance({"a": False, "b": False, "c": True}, {"c": -1.0}, 0.8)
    arrays = lock_arrays(OMNI.segments, LockState({"seg0/f2": True}, {"seg0/f2": FiberLock(1.3, False, 0.0)}))
    assert arrays[0].tolist() == [1.0, 1.0, 1.3, 1.0, 1.0, 1.0, 1.0, 1.0]


def test_assumed_locks_take_the_stretch_the_caller_knows():
    s = LockState().advance({"a": True, "b": True}, {}, 0.0, assumed_stretch={"a": 1.1})
    assert (s.stretch("a"), s.stretch("b")) == (1.1, 1.0) and s.assumed == ("a", "b")


# --------------------------------------------------------------------------- the plant
def test_a_fiber_jammed_beside_one_at_rest_locks_at_its_length_then():
    plant = Plant(OMNI, TRACKED)
    plant.observe(0.0, *state())
    plant.observe(0.1, *state((0,)))                               # jammed at rest: lock 1
    plant.observe(0.2, *state((0,), 8e3))
    plant.observe(0.3, *state((0, 1), 8e3))                        # f1 jams at 8 kPa beside f0
    assert plant.locks.stretch("seg0/f0") == pytest.approx(1.0, abs=1e-15)
    assert plant.locks.stretch("seg0/f1") == pytest.approx(beside_one_at_rest(8e3, math.pi / 4), rel=1e-13)
    assert plant.locks.assumed == ()
    tip = plant.tips(*state((0, 1), 12e3))["omni"]
    expected = forward_kinematics(OMNI.segments, [np.arange(8) < 2], np.array([12e3]), OMNI.ogden,
                                  lock_stretch=[lock_arrays(OMNI.segments, plant.locks)[0]]).tip
    assert np.abs(tip - expected).max() <= 1e-12
    direction = math.atan2(tip[1, 3], tip[0, 3])
    assert 0.0 < direction < math.pi / 8                           # between the two, nearer the shorter f0
    rest = Plant(OMNI).tips(*state((0, 1), 12e3))["omni"]
    assert math.atan2(rest[1, 3], rest[0, 3]) == pytest.approx(math.pi / 8, abs=1e-12)


def test_the_crossing_is_interpolated_between_two_states_in_order():
    """Vacuum 0 -> 10 kPa passes the 5 kPa threshold half-way: with the chamber 0 -> 4 kPa the lock
    is the free stretch at 2 kPa; two fibers crossing at 1/4 and 3/4 lock in that order."""
    plant = Plant(OMNI, TRACKED)
    plant.observe(0.0, *state())
    plant.observe(0.01, *state((3,), 4e3, {3: -10e3}))
    assert plant.locks.stretch("seg0/f3") == pytest.approx(lam_of(2e3), rel=1e-13)
    plant = Plant(OMNI, TRACKED)
    plant.observe(0.0, *state())
    plant.observe(0.01, *state((0, 1), 4e3, {0: -20e3, 1: -20e3 / 3.0}))    # f0 at 1/4, f1 at 3/4
    l0 = lam_of(1e3)
    assert plant.locks.stretch("seg0/f0") == pytest.approx(l0, rel=1e-13)
    lam3 = lam_of(3e3)                                                      # f1 beside f0 locked at l0
    expected = 0.5 * (lam3 + l0) - 0.5 * (lam3 - l0) * math.cos(math.pi / 4)
    assert plant.locks.stretch("seg0/f1") == pytest.approx(expected, rel=1e-12)


def test_unjamming_clears_the_lock_and_the_next_jam_takes_the_length_of_that_moment():
    plant = Plant(OMNI, TRACKED)
    plant.observe(0.0, *state((), 6e3))
    plant.observe(0.1, *state((2,), 6e3))
    assert plant.locks.stretch("seg0/f2") == pytest.approx(lam_of(6e3), rel=1e-13)
    plant.observe(0.2, *state((), 6e3))
    assert "seg0/f2" not in plant.locks.locks
    plant.observe(0.3, *state((), 0.0))
    plant.observe(0.4, *state((2,), 0.0))
    assert plant.locks.stretch("seg0/f2") == 1.0


def test_a_plant_with_rest_locks_tracks_nothing_and_is_the_model():
    plant = Plant(OMNI)
    plant.observe(0.0, *state())
    plant.observe(0.1, *state((0,), 8e3))
    assert plant.locks.locks == {}
    assert np.array_equal(plant.tips(*state((0,), 8e3))["omni"],
                          forward_kinematics(OMNI.segments, [np.arange(8) == 0], np.array([8e3]), OMNI.ogden).tip)


def test_lock_lengths_are_checked():
    assert "lock_lengths must be one of" in plant_problem(OMNI, dataclasses.replace(TRACKED, lock_lengths="soft"))
    assert TRACKED.differences(OMNI) == ["lock lengths tracked (each fiber locks at its length when it jams)"]
    with pytest.raises(ModelError, match="lock_lengths"):
        Plant(OMNI, dataclasses.replace(TRACKED, lock_lengths=""))


def test_the_equilibrium_plant_locks_too():
    scene = dataclasses.replace(OMNI, segment_model="equilibrium")
    plant = Plant(scene, dataclasses.replace(TRACKED, segment_model="equilibrium"))
    plant.observe(0.0, *state((), 7e3))
    plant.observe(0.1, *state((5,), 7e3))
    assert plant.locks.stretch("seg0/f5") == pytest.approx(lam_of(7e3), rel=1e-9)    # straight: free stretch
    bent = plant.tips(*state((5,), 12e3))["omni"]
    fresh = Plant(scene, dataclasses.replace(TRACKED, segment_model="equilibrium")).tips(*state((5,), 12e3))["omni"]
    assert np.linalg.norm(bent[:3, 3] - fresh[:3, 3]) > 0.01                         # locked later: bends less


# --------------------------------------------------------------------------- the simulated board
def settle(board, seconds, dt=0.01):
    for _ in range(int(round(seconds / dt))):
        board.advance(dt)


def crossing(constants_scene, commands, until=0.2, dt=5e-5):
    """An independent run of the same board (no plant tracking), sampled every dt: the true chamber
    pressure when seg0/f0's true vacuum first passes the threshold (linear between samples)."""
    board = SimulatedBoard(constants_scene, noise_std=0.0)
    for cmd in commands:
        cmd(board)
    prev = board.sim.true_state()
    for _ in range(int(until / dt)):
        board.sim.advance(dt)
        now = board.sim.true_state()
        v0, v1 = -prev.fiber_pressure["seg0/f0"], -now.fiber_pressure["seg0/f0"]
        if v1 > OMNI.jam_threshold >= v0:
            f = (OMNI.jam_threshold - v0) / (v1 - v0)
            return prev.chamber_pressure["seg0"] + f * (now.chamber_pressure["seg0"] - prev.chamber_pressure["seg0"])
        prev = now
    raise AssertionError("no crossing")


def test_the_board_locks_a_fiber_jammed_while_inflating_at_the_chamber_pressure_of_its_jam():
    jam_and_inflate = [lambda b: b.apply({"seg0/f0": True}, VAC, {"seg0": 10e3})]
    board = SimulatedBoard(OMNI, noise_std=0.0, plant=TRACKED)
    for cmd in jam_and_inflate:
        cmd(board)
    settle(board, 0.5)
    p_jam = crossing(OMNI, jam_and_inflate)
    assert p_jam > 100.0                                   # the chamber had started to fill
    lock = board.plant.locks.stretch("seg0/f0")
    assert lock == pytest.approx(lam_of(p_jam), abs=1e-5)  # (lam - 1 = 0.05 here)
    assert lock > 1.0
    tracked = board.true_tips()["omni"]
    truth = board.sim.true_state()
    rest = Plant(OMNI).tips(truth.fiber_pressure, truth.chamber_pressure)["omni"]
    print(f"jammed while inflating: at {p_jam:.1f} Pa, lock stretch {lock:.6f}, tip "
          f"{1e3 * np.linalg.norm(tracked[:3, 3] - rest[:3, 3]):.2f} mm from the rest-locked plant's")
    assert np.linalg.norm(tracked[:3, 3] - rest[:3, 3]) > 1e-3


def test_the_board_jammed_at_rest_then_inflated_is_the_rest_locked_plant():
    board = SimulatedBoard(OMNI, noise_std=0.0, plant=TRACKED)
    board.apply({"seg0/f0": True}, VAC, {"seg0": 0.0})
    settle(board, 0.3)
    board.apply({"seg0/f0": True}, VAC, {"seg0": 10e3})
    settle(board, 0.5)
    assert board.plant.locks.stretch("seg0/f0") == pytest.approx(1.0, abs=1e-12)
    truth = board.sim.true_state()
    assert np.abs(board.true_tips()["omni"] - Plant(OMNI).tips(truth.fiber_pressure, truth.chamber_pressure)["omni"]
                  ).max() <= 1e-9
    board.vent()
    settle(board, 0.5)
    assert board.plant.locks.locks == {}                    # vented: released


def test_the_board_steps_finely_only_while_a_fiber_valve_switches():
    board = SimulatedBoard(OMNI, noise_std=0.0, plant=TRACKED)
    seen = []
    observe = board.plant.observe
    board.plant.observe = lambda t, f, c: (seen.append(t), observe(t, f, c))
    settle(board, 0.1)
    assert len(seen) == 10                                  # idle: one observation per advance
    board.apply({"seg0/f0": True}, VAC, {"seg0": 5e3})
    seen.clear()
    settle(board, 0.1)
    # fine steps from the command until the sleeve has passed the threshold (valve delay 4 ms + ~2 ms)
    fine = np.diff([0.0] + seen) < 0.5 * 0.01
    assert 0.004 / LOCK_STEP < fine.sum() < 0.02 / LOCK_STEP
    assert len(seen) - fine.sum() >= 8
    before = board.plant.locks.locks
    assert "seg0/f0" in before
    board.set_plant(dataclasses.replace(TRACKED, ogden_unit=1.1 * OMNI.ogden.unit))   # new constants, same locks
    assert board.plant.locks.locks == before


def test_fine_steps_do_not_change_the_pneumatics():
    rest, tracked = SimulatedBoard(OMNI, seed=3), SimulatedBoard(OMNI, seed=3, plant=TRACKED)
    for board in (rest, tracked):
        board.apply({"seg0/f0": True, "seg0/f1": True}, VAC, {"seg0": 10e3})
        settle(board, 0.3)
        board.apply({"seg0/f1": False}, VAC, {"seg0": 6e3})
        settle(board, 0.3)
    a, b = rest.sim.true_state(), tracked.sim.true_state()
    assert a.time == pytest.approx(b.time, abs=1e-12)
    for name in a.fiber_pressure:
        assert a.fiber_pressure[name] == pytest.approx(b.fiber_pressure[name], abs=1e-6)
    assert a.chamber_pressure["seg0"] == pytest.approx(b.chamber_pressure["seg0"], abs=1e-6)
    ra, rb = rest.read(), tracked.read()
    assert ra.chamber_pressure == pytest.approx(rb.chamber_pressure, abs=1e-6)       # the same noise draws
