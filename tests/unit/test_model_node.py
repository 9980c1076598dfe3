"""The model node's message building, in-process (no spin): outgoing headers are new objects."""

from __future__ import annotations

import pytest


@pytest.fixture
def model_node():
    import rclpy

    from jam_model.model_node import ModelNode

    context = rclpy.Context()
    rclpy.init(context=context)
    node = ModelNode([], context=context)
    yield node
    node.destroy_node()
    context.try_shutdown()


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
        header = getattr(out, "header", None)
        if header is None:                                  # MarkerArray: each marker has one
            header = out.markers[0].header
        assert header is not msg.header and header.stamp is not msg.header.stamp
        assert header.frame_id == scene.frame_id
        assert (header.stamp.sec, header.stamp.nanosec) == (12, 345)
