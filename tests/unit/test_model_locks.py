"""The model follows the lock history: jam_model.lock_tracker.follow_state and the model node's
``lock_lengths`` (in-process node, no spin).

Expected lock stretches come from closed forms of the paper's rule: a fiber jammed while the
segment is straight locks at the free stretch of eq 28; one jammed beside a single taut fiber
(locked at rest) at s/L (1 - kappa r cos) = (lam + 1) / 2 - (lam - 1) / 2 cos(angle).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from jam_model import forward_kinematics, stretch_from_pressure
from jam_model.equilibrium import segment_equilibrium
from jam_model.lock_tracker import LockState, follow_state
from jam_model.measurement import chamber_inputs, measured_inputs
from jam_model.scene import default_scene
from jam_model.channels import fiber_channel


def scene_omni():
    from pathlib import Path

    from jam_model.scene import load_scene

    return load_scene(Path(__file__).resolve().parents[2] / "config" / "scenes" / "omni.yaml")


OMNI = scene_omni()
SEG = OMNI.segments[0]


def lam_of(p):
    return float(stretch_from_pressure(p, OMNI.ogden, SEG.inner_radius, SEG.wall_thickness))


def inputs(scene, jammed=(), pressure=0.0):
    names = list(scene.fiber_names)
    fp = [scene.vacuum_pressure if n in {fiber_channel("seg0", j) for j in jammed} else 0.0 for n in names]
    fibers = measured_inputs(scene, names, fp, scene.jam_threshold)
    chambers = chamber_inputs(scene, list(scene.chamber_names), [pressure] * len(scene.chamber_names))
    return fibers, chambers


def run(scene, steps):
    locks = LockState()
    for t, (jammed, p) in enumerate(steps):
        locks = follow_state(locks, scene, *inputs(scene, jammed, p), float(t))
    return locks


# --------------------------------------------------------------------------- follow_state
def test_a_fiber_jammed_beside_one_at_rest_locks_at_its_stretch_in_the_models_state():
    locks = run(OMNI, [((), 0.0), ((0,), 0.0), ((0,), 8e3), ((0, 2), 8e3)])
    assert locks.stretch("seg0/f0") == 1.0 and locks.locks["seg0/f0"].since == 1.0
    lam = lam_of(8e3)
    assert locks.stretch("seg0/f2") == pytest.approx(0.5 * (lam + 1) - 0.5 * (lam - 1) * math.cos(math.pi / 2),
                                                     rel=1e-13)
    assert locks.assumed == ()


def test_jammed_while_straight_locks_at_the_free_stretch_and_release_clears():
    locks = run(OMNI, [((), 5e3), ((4, 5), 5e3)])                  # both in the same state: both free before
    assert locks.stretch("seg0/f4") == locks.stretch("seg0/f5") == pytest.approx(lam_of(5e3), rel=1e-13)
    locks = follow_state(locks, OMNI, *inputs(OMNI, (5,), 5e3), 2.0)
    assert set(locks.locks) == {"seg0/f5"}


def test_a_stream_that_starts_jammed_assumes_lock_stretch_1():
    locks = run(OMNI, [((1,), 9e3), ((1,), 12e3)])
    assert locks.assumed == ("seg0/f1",) and locks.stretch("seg0/f1") == 1.0


def test_the_equilibrium_model_locks_at_its_own_fiber_stretch():
    scene = dataclasses.replace(OMNI, segment_model="equilibrium")
    locks = run(scene, [((), 0.0), ((0,), 0.0), ((0,), 8e3), ((0, 1), 8e3)])
    m = np.zeros(8, bool)
    m[0] = True
    st = segment_equilibrium(SEG, scene.ogden, scene.fiber, m, abs(scene.vacuum_pressure), 8e3)
    assert locks.stretch("seg0/f1") == pytest.approx(float(st.fiber_stretch[1]), rel=1e-12)
    assert locks.stretch("seg0/f1") != pytest.approx(0.5 * (lam_of(8e3) + 1) - 0.5 * (lam_of(8e3) - 1) / math.sqrt(2))


# --------------------------------------------------------------------------- the node
def model_with(lock_lengths: str):
    """A model node in a context of its own whose arguments set ``lock_lengths`` (no spin)."""
    import rclpy

    from jam_model.model_node import ModelNode

    argv = ["--ros-args", "-p", f"lock_lengths:={lock_lengths}"]
    context = rclpy.Context()
    rclpy.init(args=argv, context=context)
    try:
        node = ModelNode(argv, context=context)
    except Exception:
        context.try_shutdown()
        raise
    try:
        yield node
    finally:
        node.destroy_node()
        context.try_shutdown()


@pytest.fixture
def node(request):
    yield from model_with(request.param)


def valve_state(scene, t, jammed=(), pressure=0.0, bad=False):
    from jam_interfaces.msg import ValveState

    msg = ValveState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int(round((t - int(t)) * 1e9))
    msg.fiber_names = list(scene.fiber_names)
    msg.fiber_pressure = [scene.vacuum_pressure if n in {fiber_channel("seg0", j) for j in jammed} else 0.0
                          for n in msg.fiber_names]
    msg.chamber_names = list(scene.chamber_names)
    msg.chamber_pressure = [math.nan if bad else pressure] * len(msg.chamber_names)
    return msg


def states_of(node):
    out = []
    node.state_pub.publish = out.append
    return out


@pytest.mark.parametrize("node", ["tracked"], indirect=True)
def test_the_node_reports_each_fibers_lock_and_bends_with_it(node):
    scene = node.scene
    out = states_of(node)
    for t, (jammed, p) in enumerate([((), 0.0), ((0,), 0.0), ((0,), 9e3), ((0, 1), 9e3), ((0, 1), 12e3)]):
        node.on_state(valve_state(scene, 10.0 + 0.01 * t, jammed, p))
    last = out[-1]
    assert last.lock_lengths == last.LOCKS_TRACKED and not last.locks_assumed
    names = list(last.fiber_names)
    assert names == [fiber_channel("seg0", j) for j in range(8)]
    lam = lam_of(9e3)
    lock1 = 0.5 * (lam + 1) - 0.5 * (lam - 1) * math.cos(math.pi / 4)
    assert last.fiber_lock_stretch[0] == 1.0 and last.fiber_lock_stretch[1] == pytest.approx(lock1, rel=1e-13)
    assert list(last.fiber_lock_stretch[2:]) == [0.0] * 6 and not any(last.fiber_lock_assumed)
    expected = forward_kinematics(scene.segments, [np.arange(8) < 2], np.array([12e3]), scene.ogden,
                                  lock_stretch=[np.array([1.0, lock1] + [1.0] * 6)]).tip[:3, 3]
    tip = np.array([last.tip.position.x, last.tip.position.y, last.tip.position.z])
    assert np.abs(tip - expected).max() <= 1e-12
    assert 0.0 < math.atan2(tip[1], tip[0]) < math.pi / 8          # toward f0, the shorter


@pytest.mark.parametrize("node", ["tracked"], indirect=True)
def test_a_node_started_mid_hold_says_its_locks_are_assumed(node):
    scene = node.scene
    out = states_of(node)
    node.on_state(valve_state(scene, 20.0, (3,), 8e3))
    node.on_state(valve_state(scene, 20.01, (3,), 8e3))
    first = out[-1]
    assert first.locks_assumed and list(first.fiber_lock_assumed) == [j == 3 for j in range(8)]
    assert first.fiber_lock_stretch[3] == 1.0
    # a restarted stream (stamp far back) starts unknown again; a bad state changes nothing
    node.on_state(valve_state(scene, 30.0, (), 0.0))
    node.on_state(valve_state(scene, 30.01, (2,), 5e3))
    assert not out[-1].locks_assumed and out[-1].fiber_lock_stretch[2] == pytest.approx(lam_of(5e3), rel=1e-13)
    before = node.locks
    node.on_state(valve_state(scene, 30.02, (2, 3), 5e3, bad=True))
    assert node.locks is before
    node.on_state(valve_state(scene, 5.0, (2,), 5e3))              # restart: f2 was jammed before it
    assert out[-1].locks_assumed and out[-1].fiber_lock_assumed[2]


@pytest.mark.parametrize("node", ["rest"], indirect=True)
def test_with_rest_locks_the_node_is_the_papers_rule_and_says_so(node):
    scene = node.scene
    out = states_of(node)
    node.on_state(valve_state(scene, 10.0, (), 5e3))
    node.on_state(valve_state(scene, 10.01, (0, 1), 9e3))
    last = out[-1]
    assert last.lock_lengths == last.LOCKS_REST and not last.locks_assumed
    assert list(last.fiber_lock_stretch) == [1.0, 1.0] + [0.0] * 6
    expected = forward_kinematics(scene.segments, [np.arange(8) < 2], np.array([9e3]), scene.ogden).tip[:3, 3]
    tip = np.array([last.tip.position.x, last.tip.position.y, last.tip.position.z])
    assert np.array_equal(tip, expected)


def test_a_bad_lock_lengths_value_is_refused_at_start_up():
    from jam_model.node_tools import ConfigurationError

    with pytest.raises(ConfigurationError, match="lock_lengths"):
        next(model_with("soft"))


def test_the_default_scene_has_the_omni_segment():
    assert default_scene().segments[0].fiber_angles == SEG.fiber_angles


def test_the_replay_runs_its_model_with_the_recordings_lock_lengths():
    import types

    from jam_controller.replay import lock_lengths_of
    from jam_interfaces.msg import ActuatorState

    tracked = ActuatorState(lock_lengths=ActuatorState.LOCKS_TRACKED)
    assert lock_lengths_of({"actuator_state": {(1, 0): ActuatorState(), (2, 0): tracked}}) == "tracked"
    assert lock_lengths_of({"actuator_state": {(1, 0): ActuatorState()}}) == "rest"
    assert lock_lengths_of({"actuator_state": {(1, 0): types.SimpleNamespace()}}) == "rest"    # an older bag
    assert lock_lengths_of({"fiber_stiffness": {}}) == "rest"


@pytest.mark.parametrize("node", ["rest"], indirect=True)
def test_the_node_reports_each_fibers_strain_and_a_jammed_one_past_the_limit(node):
    """Closed forms of the paper's rule: with no fiber jammed every fiber stretches as the free
    generator (lam - 1, eq 28); with fiber 0 jammed it keeps its rest length (strain 0), the
    opposite fiber is the free generator (s/L (1 + kappa r) = lam with kappa r = (lam - 1)/(lam + 1),
    s/L = (lam + 1)/2) and the side fibers follow the centreline (s/L - 1 = (lam - 1)/2)."""
    scene = node.scene
    out = states_of(node)
    node.on_state(valve_state(scene, 10.0, (), 9e3))
    free = out[-1]
    assert list(free.fiber_strain) == pytest.approx([lam_of(9e3) - 1.0] * 8, rel=1e-12)
    assert free.fiber_strain_limit == scene.strain_limit and not free.strain_over_limit
    node.on_state(valve_state(scene, 10.01, (0,), 9e3))
    bent = out[-1]
    lam = lam_of(9e3)
    assert bent.fiber_strain[0] == pytest.approx(0.0, abs=1e-12)
    assert bent.fiber_strain[4] == pytest.approx(lam - 1.0, rel=1e-12)
    assert bent.fiber_strain[2] == bent.fiber_strain[6] == pytest.approx(0.5 * (lam - 1.0), rel=1e-12)
    assert not bent.strain_over_limit                         # the jammed fiber is not stretched
    node.scene = dataclasses.replace(scene, strain_limit=0.05)
    node.on_state(valve_state(scene, 10.02, (4,), 9e3))       # free fibers stretch: not a jammed fiber's strain
    assert not out[-1].strain_over_limit


@pytest.mark.parametrize("node", ["tracked"], indirect=True)
def test_a_fiber_jammed_while_stretched_past_the_limit_is_reported(node):
    """Jammed while straight at 9 kPa, fiber 0 keeps the free stretch lam (eq 28): strain lam - 1 =
    28.7 %, past the default 10 % limit (Note S1)."""
    scene = node.scene
    out = states_of(node)
    node.on_state(valve_state(scene, 10.0, (), 9e3))
    node.on_state(valve_state(scene, 10.01, (0,), 9e3))
    last = out[-1]
    assert last.fiber_strain[0] == pytest.approx(lam_of(9e3) - 1.0, rel=1e-12) and lam_of(9e3) - 1.0 > 0.2
    assert last.strain_over_limit
