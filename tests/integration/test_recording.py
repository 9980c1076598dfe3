"""A recorded demo run: a bag that a reader that is not ours opens and decodes, and a replay
that feeds its valve_state stream to a fresh model node and reproduces the model's outputs."""

from __future__ import annotations

import subprocess
import sys

import pytest

RECORDED = ("valve_command", "valve_state", "plan", "execution_status", "execution_state", "fiber_stiffness",
            "actuator_state", "actuator_poses", "actuator_path", "markers")


@pytest.fixture(scope="module")
def arm_bag(tmp_path_factory):
    from jam_controller.processes import localhost_env

    out = tmp_path_factory.mktemp("demo_arm")
    proc = subprocess.run([sys.executable, "-m", "jam_controller.demo", "--quick", "--scene", "arm", "--out",
                           str(out)], env=localhost_env(), capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"bag: {out / 'bag'}" in proc.stdout
    return out / "bag"


def test_the_demo_bag_opens_with_rosbags_and_every_message_decodes(arm_bag):
    from rosbags.highlevel import AnyReader

    assert (arm_bag / "metadata.yaml").is_file() and len(list(arm_bag.glob("*.mcap"))) == 1
    decoded: dict[str, int] = {}
    stamps: dict[str, set] = {"/jam/valve_state": set(), "/jam/actuator_state": set()}
    # AnyReader decodes with the message definitions stored in the MCAP file itself.
    with AnyReader([arm_bag]) as reader:
        assert all(c.msgtype.startswith(("jam_interfaces/", "std_msgs/", "geometry_msgs/", "nav_msgs/",
                                         "visualization_msgs/")) for c in reader.connections)
        for connection, _, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            decoded[connection.topic] = decoded.get(connection.topic, 0) + 1
            if connection.topic in stamps:
                stamps[connection.topic].add((msg.header.stamp.sec, msg.header.stamp.nanosec))
            if connection.topic == "/jam/valve_state":
                assert list(msg.chamber_names) == ["seg0", "seg1"]
    for topic in RECORDED:
        assert decoded.get(f"/jam/{topic}", 0) > 0, f"no {topic} in the bag: {decoded}"
    # every model output's valve state is in the bag too (a recorder that fell behind the driver's
    # writer history once lost a quarter of them on a loaded machine, and the replay cannot reproduce those)
    missing = stamps["/jam/actuator_state"] - stamps["/jam/valve_state"]
    assert not missing, (f"{len(missing)} of {len(stamps['/jam/actuator_state'])} actuator states "
                         "without their valve state")
    # display topics at 20 Hz, state topics at every state
    assert decoded["/jam/markers"] < decoded["/jam/actuator_state"] / 3


def test_the_replay_reproduces_the_model_tip_poses_to_1e_9_m_and_writes_them(arm_bag, tmp_path):
    """The replay tool (its executable) on the bag's own scene, by name here: a fresh model node in
    /jam_replay gets the recorded valve_state stream one state at a time."""
    import re

    from rosbags.highlevel import AnyReader

    from jam_controller.processes import localhost_env, resolve_executable

    replayed = tmp_path / "replayed"
    proc = subprocess.run([str(resolve_executable("jam_controller", "replay")), str(arm_bag), "--scene", "arm",
                           "--out", str(replayed)], env=localhost_env(), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "replay: reproduced within 1e-09" in proc.stdout and "0 without outputs" in proc.stdout
    matched, recorded, without, largest = re.search(
        r"actuator_state: (\d+)/(\d+) recorded outputs reproduced \((\d+) without their valve_state in the bag\), "
        r"largest difference (\S+) m", proc.stdout).groups()
    assert int(matched) == int(recorded) > 50 and int(without) == 0 and float(largest) <= 1e-9
    with AnyReader([replayed]) as reader:
        topics = {c.topic for c in reader.connections}
    assert topics == {"/jam_replay/fiber_stiffness", "/jam_replay/actuator_state"}
