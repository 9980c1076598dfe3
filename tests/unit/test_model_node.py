"""The model node's message building, in-process (no spin): outgoing headers are new objects."""

from __future__ import annotations

import pytest


@pytest.fixture
def model_node():
    from harness import in_process_node
    from jam_model.model_node import ModelNode

    yield from in_process_node(ModelNode)


def test_outgoing_messages_copy_the_header_and_leave_the_state_alone(model_node):
    from jam_interfaces.msg import ValveState

    from jam_model.measurement import chamber_inputs, measured_inputs

    scene = model_node.scene
    msg = ValveState()
    msg.header.frame_id = "board_frame"
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    msg.fiber_names = list(scene.fiber_names)
    msg.fiber_pressure = [-10e3] + [0.0] * (len(msg.fiber_names) - 1)
    msg.chamber_names = list(scene.chamber_names)
    msg.chamber_pressure = [8e3] * len(msg.chamber_names)
    fibers = measured_inputs(scene, msg.fiber_names, msg.fiber_pressure, scene.jam_threshold)
    chambers = chamber_inputs(scene, msg.chamber_names, msg.chamber_pressure)
    outputs = model_node.predict(msg, fibers, chambers)
    assert msg.header.frame_id == "board_frame"            # the incoming state is not rewritten
    assert len(outputs) >= 4
    for _, out in outputs:
        if hasattr(out, "transforms"):                      # /tf: every transform stamped with the state's stamp
            assert out.transforms and all((t.header.stamp.sec, t.header.stamp.nanosec) == (12, 345) and
                                          t.header.stamp is not msg.header.stamp for t in out.transforms)
            continue
        header = getattr(out, "header", None)
        if header is None:                                  # MarkerArray: each marker has one
            header = out.markers[0].header
        assert header is not msg.header and header.stamp is not msg.header.stamp
        assert header.frame_id == scene.frame_id
        assert (header.stamp.sec, header.stamp.nanosec) == (12, 345)


def _state(scene, t: float):
    from jam_interfaces.msg import ValveState

    msg = ValveState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int(round((t - int(t)) * 1e9))
    msg.fiber_names = list(scene.fiber_names)
    msg.fiber_pressure = [-10e3] + [0.0] * (len(msg.fiber_names) - 1)
    msg.chamber_names = list(scene.chamber_names)
    msg.chamber_pressure = [8e3] * len(msg.chamber_names)
    return msg


def _capture(node) -> dict:
    """Replace each publisher's publish with a counter (the node is not spun)."""
    counts: dict[str, int] = {}
    for attr in ("fiber_pub", "state_pub", "poses_pub", "path_pub", "marker_pub"):
        pub = getattr(node, attr)
        counts[pub.topic_name.rsplit("/", 1)[-1]] = 0

        def publish(msg, name=pub.topic_name.rsplit("/", 1)[-1]):
            counts[name] += 1
        pub.publish = publish
    return counts


def test_display_topics_follow_display_rate_and_state_topics_every_state(model_node):
    counts = _capture(model_node)
    for i in range(100):                       # one second of state at 100 Hz
        model_node.on_state(_state(model_node.scene, 50.0 + 0.01 * i))
    assert counts["fiber_stiffness"] == counts["actuator_state"] == counts["actuator_poses"] == 100
    assert counts["markers"] == counts["actuator_path"] == 20     # default display_rate 20 Hz


def test_display_rate_and_restart_threshold_apply_at_run_time_and_bad_values_are_refused(model_node):
    from rclpy.parameter import Parameter

    counts = _capture(model_node)
    result = model_node.set_parameters([Parameter("display_rate", value=0.0)])[0]
    assert result.successful
    for i in range(10):
        model_node.on_state(_state(model_node.scene, 1.0 + 0.01 * i))
    assert counts["markers"] == 0 and counts["actuator_state"] == 10
    refused = model_node.set_parameters([Parameter("display_rate", value=-5.0)])[0]
    assert not refused.successful and refused.reason
    wrong_type = model_node.set_parameters([Parameter("restart_threshold", value="soon")])[0]
    assert not wrong_type.successful
    assert model_node.get_parameter("display_rate").value == 0.0
    assert model_node.set_parameters([Parameter("restart_threshold", value=10.0)])[0].successful
    model_node.on_state(_state(model_node.scene, 0.0))      # 1.09 s back, within 10 s: stale
    assert counts["actuator_state"] == 10


def test_a_restarted_state_stream_is_followed_instead_of_ignored(model_node):
    counts = _capture(model_node)
    for t in (100.0, 100.01, 100.005):          # the last is 5 ms late: stale, ignored
        model_node.on_state(_state(model_node.scene, t))
    assert counts["actuator_state"] == 2
    for i in range(5):                          # the driver restarted: its clock starts again at 0
        model_node.on_state(_state(model_node.scene, 0.01 * i))
    assert counts["actuator_state"] == 7
    assert counts["markers"] == 2               # the first state and the first after the restart (20 Hz grid)


def test_fiber_stiffness_carries_each_chain_fiber_s_tension_and_slip_usage(model_node):
    """The default scene (kinematic poses): the jammed fiber of a pressurized segment is taut, and its
    tension and slip usage are the equilibrium model's (jam_model.chain_model), published per fiber."""
    from jam_interfaces.msg import FiberStiffnessArray, ValveState

    from jam_model.chain_model import chain_model, chain_vacuums
    from jam_model.measurement import chain_inputs, chamber_inputs, measured_inputs

    scene = model_node.scene
    msg = ValveState()
    msg.fiber_names = list(scene.fiber_names)
    msg.fiber_pressure = [-10e3] + [0.0] * (len(msg.fiber_names) - 1)
    msg.chamber_names = list(scene.chamber_names)
    msg.chamber_pressure = [8e3] * len(msg.chamber_names)
    fibers = measured_inputs(scene, msg.fiber_names, msg.fiber_pressure, scene.jam_threshold)
    chambers = chamber_inputs(scene, msg.chamber_names, msg.chamber_pressure)
    array = next(m for _, m in model_node.predict(msg, fibers, chambers) if isinstance(m, FiberStiffnessArray))
    assert array.segment_model == "kinematic"
    by_name = {f.name: f for f in array.fibers}
    segs = scene.chain_segments(scene.chains[0])
    patterns, pressures = chain_inputs(segs, fibers, chambers)
    loads = chain_model(scene, segs, patterns, pressures, chain_vacuums(segs, fibers), with_loads=True).loads
    f0 = by_name["seg0/f0"]
    assert f0.taut and f0.tension > 0.1 and 0.0 < f0.slip_usage < 1.0 - scene.slip_margin
    assert f0.tension == loads["seg0/f0"].tension and f0.slip_tension == loads["seg0/f0"].slip_tension
    assert not by_name["seg0/f4"].taut and by_name["seg0/f4"].tension == 0.0


@pytest.mark.parametrize("scene_name", ["omni", "arm", "trunk", "gripper", "membrane", "fiber"])
def test_sample_topics_are_the_state_topics_the_node_publishes_for_each_scene(scene_name):
    """What a recorder waits for before a demo run (sample_topics) is what the node publishes with
    the STATE profile; the rest of its topics are the display ones and, for an actuator, the model's
    error against measured tips (SENSOR: it flows only while tips are measured)."""
    from harness import SCENES, in_process_node
    from jam_model.model_node import ModelNode, sample_topics
    from jam_model.motion_capture import model_error_topic
    from jam_model.qos import DISPLAY, SENSOR, STATE

    nodes = in_process_node(ModelNode, ["--ros-args", "--params-file", str(SCENES / f"{scene_name}.yaml")])
    node = next(nodes)
    try:
        published = {p.topic_name[len("/jam/"):]: p.qos_profile for p in node.publishers
                     if p.topic_name.startswith("/jam/")}
        state = sorted(t for t, qos in published.items() if qos == STATE)
        assert sorted(sample_topics(node.scene)) == state
        chains = [c.name for c in node.scene.chains] if node.scene.has("actuator") else []
        errors = {model_error_topic(chains, c) for c in chains}
        assert {t for t, qos in published.items() if qos == SENSOR} == errors
        assert all(published[t] == DISPLAY for t in set(published) - set(state) - errors)
    finally:
        nodes.close()
