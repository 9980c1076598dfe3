"""The model's error against measured tips: the pure checks (jam_model.model_error) and the model node
in-process (no spin): model_error = measured - predicted at the measurement's stamp; bad tips counted."""

from __future__ import annotations

import math
import random
import time
import types

import numpy as np
import pytest

from jam_model.model_error import MAX_STATE_GAP, PredictionHistory, TipLimits, TipRejection, TipRejections, check_tip

LIMITS = TipLimits("jam_base", max_age=0.5, max_lead=0.05)
GOOD = dict(frame_id="jam_base", position=(0.1, 0.0, 0.2), orientation=(0.0, 0.0, 0.0, 1.0))


@pytest.mark.parametrize("change, reason", [
    (dict(position=(math.nan, 0.0, 0.2)), TipRejection.NOT_FINITE),
    (dict(orientation=(0.0, 0.0, math.inf, 1.0)), TipRejection.NOT_FINITE),
    (dict(stamp=math.nan), TipRejection.NOT_FINITE),
    (dict(frame_id="world"), TipRejection.WRONG_FRAME),
    (dict(frame_id=""), TipRejection.WRONG_FRAME),
    (dict(stamp=100.0 + 0.051), TipRejection.FUTURE),
    (dict(stamp=100.0 - 0.501), TipRejection.TOO_OLD),
    (dict(stamp=100.0 + 0.049), None),
    (dict(stamp=100.0 - 0.499), None),
    (dict(), None),
])
def test_a_tip_is_judged_only_when_finite_in_the_frame_and_recent(change, reason):
    args = {**GOOD, "stamp": 100.0, **change}
    assert check_tip(args["stamp"], args["frame_id"], args["position"], args["orientation"], 100.0, LIMITS) is reason


def test_the_prediction_is_the_newest_state_at_or_before_the_stamp_within_the_gap():
    history = PredictionHistory(span=1.0)
    for k in range(300):
        history.add(10.0 + 0.01 * k, {"arm": np.array([k, 0.0, 0.0])})
    assert len(history) == 101                          # 1 s of state time at 100 Hz is kept
    stamp, tips = history.at(12.9951)
    assert stamp == pytest.approx(12.99) and tips["arm"][0] == 299
    assert history.at(12.5)[1]["arm"][0] == 250         # exactly at a state's stamp: that state
    assert history.at(12.5 - 1e-6)[1]["arm"][0] == 249
    assert history.at(12.99 + MAX_STATE_GAP - 1e-6) is not None
    assert history.at(12.99 + MAX_STATE_GAP + 1e-6) is None       # no state near enough before it
    assert history.at(11.98) is None                    # older than what is kept
    history.add(5.0, {"arm": np.zeros(3)})              # a restarted stream: the old clock's states are dropped
    assert len(history) == 1 and history.at(12.0) is None


def test_rejections_are_counted_by_reason():
    counts = TipRejections()
    for reason in (TipRejection.WRONG_FRAME, TipRejection.WRONG_FRAME, TipRejection.FUTURE):
        counts.add(reason)
    assert counts.total == 3
    assert counts.summary() == "1 stamped in the future, 2 wrong frame"


# ----------------------------------------------------------------------------- the node, in-process
@pytest.fixture
def arm_model():
    from harness import SCENES, in_process_node
    from jam_model.model_node import ModelNode

    for node in in_process_node(ModelNode, ["--ros-args", "--params-file", str(SCENES / "arm.yaml")]):
        errors = []
        node.error_pubs["arm"] = types.SimpleNamespace(publish=errors.append)
        warnings = []
        node.warn = lambda key, text: warnings.append(text)
        for attr in ("fiber_pub", "state_pub", "poses_pub", "path_pub", "marker_pub"):
            setattr(node, attr, types.SimpleNamespace(publish=lambda msg: None))
        yield types.SimpleNamespace(node=node, errors=errors, warnings=warnings)


def valve_state(scene, t, pressures):
    from jam_interfaces.msg import ValveState

    msg = ValveState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int(round((t - int(t)) * 1e9))
    msg.fiber_names = list(scene.fiber_names)
    msg.fiber_pressure = [-10e3 if n in ("seg0/f0", "seg1/f1") else 0.0 for n in msg.fiber_names]
    msg.chamber_names = list(scene.chamber_names)
    msg.chamber_pressure = list(pressures)
    return msg


def tip_message(t, position, frame_id="jam_base"):
    from geometry_msgs.msg import PoseStamped

    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int(round((t - int(t)) * 1e9))
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = position
    msg.pose.orientation.w = 1.0
    return msg


def predicted_tip(scene, pressures):
    from jam_model.kinematics import forward_kinematics

    patterns = [np.array([True, False, False, False]), np.array([False, True, False, False])]
    return forward_kinematics(scene.segments, patterns, np.array(pressures), scene.ogden).tip[:3, 3]


def test_model_error_is_measured_minus_the_prediction_from_the_state_at_the_stamp(arm_model):
    node, scene = arm_model.node, arm_model.node.scene
    now = time.time()
    node.on_state(valve_state(scene, now - 0.03, [4e3, 4e3]))
    node.on_state(valve_state(scene, now - 0.02, [9e3, 6e3]))
    node.on_state(valve_state(scene, now - 0.01, [12e3, 2e3]))
    measured = np.array([0.12, 0.05, 0.15])
    node.on_tip(tip_message(now - 0.015, measured), "arm")      # between the 2nd and 3rd state: the 2nd
    [msg] = arm_model.errors
    error = np.array([msg.vector.x, msg.vector.y, msg.vector.z])
    assert np.abs(error - (measured - predicted_tip(scene, [9e3, 6e3]))).max() < 1e-12
    assert msg.header.frame_id == "jam_base"
    assert abs(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec - (now - 0.015)) < 1e-6


def test_bad_tips_are_ignored_with_a_warning_and_counted(arm_model):
    node, scene = arm_model.node, arm_model.node.scene
    now = time.time()
    node.on_state(valve_state(scene, now - 0.01, [5e3, 5e3]))
    good = predicted_tip(scene, [5e3, 5e3])
    bad = [tip_message(now - 0.005, (math.nan, 0.0, 0.2)), tip_message(now - 0.005, good, frame_id="world"),
           tip_message(now + 5.0, good), tip_message(now - 5.0, good),
           tip_message(now - 0.2, good)]                  # recent, but no state at (or before) its stamp
    for msg in bad:
        node.on_tip(msg, "arm")
    assert arm_model.errors == []
    counts = node.tip_rejections.counts
    assert counts == {TipRejection.NOT_FINITE: 1, TipRejection.WRONG_FRAME: 1, TipRejection.FUTURE: 1,
                      TipRejection.TOO_OLD: 1, TipRejection.NO_STATE: 1}
    assert "wrong frame" in arm_model.warnings[1] and "'world'" in arm_model.warnings[1]
    assert "5 ignored so far" in arm_model.warnings[-1]
    node.on_tip(tip_message(now - 0.005, good), "arm")       # and a good one after them is judged
    [msg] = arm_model.errors
    assert abs(msg.vector.x) + abs(msg.vector.y) + abs(msg.vector.z) < 1e-12


def test_a_thousand_hostile_tips_are_all_refused_and_none_kills_the_node(arm_model):
    from reliability.fuzz import TIP_CATEGORIES, tip

    node, scene = arm_model.node, arm_model.node.scene
    node.on_state(valve_state(scene, time.time() - 0.01, [5e3, 5e3]))
    rng = random.Random(23)
    seen = set()
    for k in range(1000):
        msg, category = tip(rng, k, time.time())
        seen.add(category)
        node.on_tip(msg, "arm")
    assert seen == set(TIP_CATEGORIES)
    assert arm_model.errors == []
    assert node.tip_rejections.total == 1000
    assert set(node.tip_rejections.counts) == set(TipRejection)      # every reason among them
