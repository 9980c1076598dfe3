"""The recorder's start (jam_controller.recording), in-process: messages are handed to it as the
raw CDR bytes a raw subscription delivers, in the order discovery under load delivered them
(the model's outputs matched up to 2 s before the driver's valve states)."""

from __future__ import annotations

import pytest


class _Node:
    """A node for in_process_node: a recorder needs only subscriptions and a clock."""

    def __new__(cls, argv, context=None):
        from rclpy.node import Node

        return Node("recorder_test", namespace="/jam", context=context)


@pytest.fixture
def node():
    from harness import in_process_node

    yield from in_process_node(_Node)


def _raw(msg_class, t: float) -> bytes:
    from rclpy.serialization import serialize_message

    msg = msg_class()
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int(round((t - int(t)) * 1e9))
    return serialize_message(msg)


def _bag_stamps(path) -> dict[str, list[float]]:
    from rosbags.highlevel import AnyReader

    stamps: dict[str, list[float]] = {}
    with AnyReader([path]) as reader:
        for connection, _, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            stamp = getattr(msg, "header", None)
            stamps.setdefault(connection.topic, []).append(
                None if stamp is None else stamp.stamp.sec + 1e-9 * stamp.stamp.nanosec)
    return stamps


def test_a_bag_started_at_a_valve_state_holds_no_output_of_a_state_it_lacks(node, tmp_path):
    from jam_interfaces.msg import ActuatorState, ValveState
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from jam_controller.recording import Recorder

    status = serialize_message(String(data="reached"))      # no header: only the start applies
    recorder = Recorder(node, tmp_path / "bag", start_at="valve_state")
    write = recorder._write                 # what each raw subscription's callback calls
    write("actuator_state", "jam_interfaces/msg/ActuatorState", _raw(ActuatorState, 9.0))   # before any state
    write("execution_status", "std_msgs/msg/String", status)
    assert recorder.counts == {} and recorder.start_stamp is None
    write("valve_state", "jam_interfaces/msg/ValveState", _raw(ValveState, 10.0))
    assert recorder.start_stamp == (10, 0)
    write("actuator_state", "jam_interfaces/msg/ActuatorState", _raw(ActuatorState, 9.99))  # its state is not in
    write("actuator_state", "jam_interfaces/msg/ActuatorState", _raw(ActuatorState, 10.0))
    write("valve_state", "jam_interfaces/msg/ValveState", _raw(ValveState, 10.01))
    write("actuator_state", "jam_interfaces/msg/ActuatorState", _raw(ActuatorState, 10.01))
    write("execution_status", "std_msgs/msg/String", status)
    assert recorder.left_out == 3
    assert recorder.close() == {"valve_state": 2, "actuator_state": 2, "execution_status": 1}
    stamps = _bag_stamps(tmp_path / "bag")
    assert stamps["/jam/valve_state"] == pytest.approx([10.0, 10.01])
    assert stamps["/jam/actuator_state"] == pytest.approx([10.0, 10.01])
    assert set(stamps["/jam/actuator_state"]) <= set(stamps["/jam/valve_state"])


def test_without_a_start_every_message_is_written_as_it_comes(node, tmp_path):
    from jam_interfaces.msg import ActuatorState

    from jam_controller.recording import Recorder

    recorder = Recorder(node, tmp_path / "bag")
    recorder._write("actuator_state", "jam_interfaces/msg/ActuatorState", _raw(ActuatorState, 9.0))
    assert recorder.close() == {"actuator_state": 1} and recorder.left_out == 0


def test_a_start_topic_that_is_not_recorded_is_refused_before_any_file_is_made(node, tmp_path):
    from jam_controller.recording import Recorder

    with pytest.raises(ValueError, match="start_at 'valve_states' is not among the recorded topics"):
        Recorder(node, tmp_path / "bag", start_at="valve_states")
    assert not (tmp_path / "bag").exists()


def test_waiting_for_a_stream_that_never_comes_fails_naming_it_and_what_was_recorded(node, tmp_path):
    from jam_interfaces.msg import ValveState

    from jam_controller.recording import Recorder

    recorder = Recorder(node, tmp_path / "bag", start_at="valve_state")
    recorder._write("valve_state", "jam_interfaces/msg/ValveState", _raw(ValveState, 1.0))
    recorder.wait_until_recording(["valve_state"], 1.0)
    with pytest.raises(AssertionError, match=r"valve_state, actuator_state in the bag .*'valve_state': 1"):
        recorder.wait_until_recording(["valve_state", "actuator_state"], 0.05)
    recorder.close()
