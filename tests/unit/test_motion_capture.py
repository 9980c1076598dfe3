"""The simulated motion capture (jam_model.motion_capture): schedule, latency, noise, topic names."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jam_model import ModelError
from jam_model.frames import quaternion_from_matrix
from jam_model.motion_capture import SimulatedMotionCapture, model_error_topic, tip_topic


def tip(x, y, z, yaw=0.0):
    T = np.eye(4)
    T[:3, :3] = [[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = (x, y, z)
    return T


def run(capture, duration, step, tips):
    """Drive the capture from a clock of the test's own: (call time, measurement) of every release."""
    released = []
    for k in range(int(round(duration / step)) + 1):
        now = 100.0 + k * step
        if capture.sample_due(now):
            capture.add(now, tips(now))
        released += [(now, m) for m in capture.release(now)]
    return released


def test_samples_come_at_the_rate_and_are_released_after_the_latency():
    capture = SimulatedMotionCapture(rate=100.0, noise_std=0.0, latency=0.03)
    released = run(capture, 1.0, 0.005, lambda now: {"arm": tip(now, 0.0, 0.2)})
    stamps = np.array([m.stamp for _, m in released])
    assert np.allclose(np.diff(stamps), 0.01, atol=1e-9)          # 100 Hz, driven at twice that
    jittered = SimulatedMotionCapture(rate=100.0, noise_std=0.0, latency=0.0)
    calls = 100.0 + 0.005 * np.arange(400) + np.random.default_rng(1).uniform(-0.002, 0.002, 400)
    assert sum(jittered.sample_due(t) for t in calls) == 200      # +-2 ms of timer jitter: no sample lost
    delays = np.array([t - m.stamp for t, m in released])
    assert delays.min() >= 0.03 - 1e-9 and delays.max() <= 0.03 + 0.005 + 1e-9   # latency + at most one call
    assert all(m.position[0] == pytest.approx(m.stamp, abs=1e-12) for _, m in released)   # the tip at its stamp
    assert len(released) >= 96 and capture.pending <= 4


def test_a_caller_that_falls_behind_gets_no_burst_of_samples():
    capture = SimulatedMotionCapture(rate=100.0, noise_std=0.0, latency=0.0)
    assert capture.sample_due(10.0)
    assert not capture.sample_due(10.005)
    assert capture.sample_due(10.5)          # 0.5 s late: one sample, and the schedule restarts from here
    assert not capture.sample_due(10.505)
    assert not capture.sample_due(10.5074)   # more than a quarter period early
    assert capture.sample_due(10.508)


def test_the_noise_is_white_with_the_given_std_and_seeded():
    def noise(seed, std=2e-4):
        capture = SimulatedMotionCapture(rate=100.0, noise_std=std, latency=0.0, seed=seed)
        out = []
        for k in range(4000):
            capture.add(float(k), {"arm": tip(0.1, 0.2, 0.3)})
            out += [np.array(m.position) - (0.1, 0.2, 0.3) for m in capture.release(float(k))]
        return np.array(out)

    a = noise(3)
    assert a.shape == (4000, 3)
    assert np.std(a, axis=0) == pytest.approx([2e-4] * 3, rel=0.05)     # 4000 samples: ~1.1 % std of a std
    assert np.abs(np.mean(a, axis=0)).max() < 4 * 2e-4 / math.sqrt(4000)
    lag1 = np.mean(a[1:] * a[:-1], axis=0) / np.var(a, axis=0)
    assert np.abs(lag1).max() < 4 / math.sqrt(4000)                     # no correlation between samples
    assert np.array_equal(a, noise(3)) and not np.array_equal(a, noise(4))
    assert np.abs(noise(3, std=0.0)).max() == 0.0


def test_orientation_is_the_true_one_and_every_chain_is_measured():
    capture = SimulatedMotionCapture(noise_std=1e-3, latency=0.0)
    tips = {"finger0": tip(0.0, 0.1, 0.2, yaw=0.3), "finger1": tip(0.3, 0.1, 0.2, yaw=-1.0)}
    capture.add(5.0, tips)
    out = {m.chain: m for m in capture.release(5.0)}
    assert set(out) == set(tips)
    for chain, T in tips.items():
        assert np.allclose(out[chain].orientation, quaternion_from_matrix(T), atol=1e-15)
        assert out[chain].stamp == 5.0


def test_noise_and_latency_apply_when_changed():
    capture = SimulatedMotionCapture(noise_std=0.0, latency=0.0)
    capture.latency = 0.05
    capture.add(1.0, {"arm": tip(0.0, 0.0, 0.2)})
    assert capture.release(1.04) == [] and len(capture.release(1.05)) == 1
    capture.noise_std = 1e-3
    capture.add(2.0, {"arm": tip(0.0, 0.0, 0.2)})
    assert np.linalg.norm(np.array(capture.release(3.0)[0].position) - (0.0, 0.0, 0.2)) > 0.0


@pytest.mark.parametrize("field, value", [("noise_std", -1e-3), ("noise_std", math.nan), ("latency", -0.01),
                                          ("latency", math.inf), ("rate", 0.0)])
def test_bad_settings_are_refused_and_change_nothing(field, value):
    capture = SimulatedMotionCapture(rate=100.0, noise_std=2e-4, latency=0.01)
    with pytest.raises(ModelError, match=field):
        if field == "rate":
            SimulatedMotionCapture(rate=value)
        else:
            setattr(capture, field, value)
    assert (capture.rate, capture.noise_std, capture.latency) == (100.0, 2e-4, 0.01)


def test_a_tip_that_is_not_a_finite_transform_is_refused():
    capture = SimulatedMotionCapture()
    bad = tip(0.0, 0.0, 0.2)
    bad[0, 3] = math.nan
    with pytest.raises(ModelError, match="finite"):
        capture.add(1.0, {"arm": bad})
    assert capture.pending == 0


def test_topics_are_per_chain_only_when_there_are_several():
    assert tip_topic(["arm"], "arm") == "tip_pose_measured"
    assert model_error_topic(["arm"], "arm") == "model_error"
    fingers = ["finger0", "finger1", "finger2"]
    assert tip_topic(fingers, "finger1") == "tip_pose_measured/finger1"
    assert model_error_topic(fingers, "finger2") == "model_error/finger2"
    with pytest.raises(ModelError, match="unknown chain"):
        tip_topic(fingers, "arm")


def test_tips_are_measured_in_a_shifted_and_turned_frame_when_given_one():
    """p_mocap = Rz(yaw) p_base + offset, checked on a tip at (0.1, 0, 0.2): turned 30 deg about z it is at
    (0.1 cos 30, 0.1 sin 30, 0.2), then shifted."""
    from jam_model.motion_capture import mocap_frame

    capture = SimulatedMotionCapture(noise_std=0.0, latency=0.0, frame=mocap_frame((0.3, -0.2, 0.05), math.radians(30)),
                                     frame_id="world")
    [(_, m)] = run(capture, 0.0, 0.01, lambda now: {"arm": tip(0.1, 0.0, 0.2, yaw=0.5)})
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    assert m.position == pytest.approx((0.3 + 0.1 * c, -0.2 + 0.1 * s, 0.25), abs=1e-15)
    assert np.allclose(m.orientation, quaternion_from_matrix(tip(0, 0, 0, yaw=0.5 + math.radians(30))))
    assert capture.frame_id == "world"
    capture.frame = None                      # back to the base frame
    assert np.array_equal(capture.frame, np.eye(4))


@pytest.mark.parametrize("frame", [np.zeros((4, 4)), np.eye(3), np.diag([1.0, 1.0, -1.0, 1.0]),
                                   np.full((4, 4), np.nan)])
def test_a_frame_that_is_not_a_rigid_transform_is_refused(frame):
    capture = SimulatedMotionCapture()
    with pytest.raises(ModelError, match="transform"):
        capture.frame = frame
    assert np.array_equal(capture.frame, np.eye(4))
