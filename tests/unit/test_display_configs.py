"""The RViz config and the Foxglove layout in config/: fixed frame jam_base, topics the stack publishes,
QoS an RViz subscriber needs to match the model's publishers (jam_model.qos)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import yaml

from jam_model.qos import TOPICS
from rclpy.qos import ReliabilityPolicy

CONFIG = Path(__file__).resolve().parents[2] / "config"


def test_the_rviz_config_shows_the_model_topics_in_jam_base_with_matching_qos():
    rviz = yaml.safe_load((CONFIG / "jam.rviz").read_text())
    manager = rviz["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == "jam_base"
    topics = {d["Topic"]["Value"]: d["Topic"] for d in manager["Displays"] if "Topic" in d}
    assert set(topics) == {"/jam/markers", "/jam/actuator_path", "/jam/actuator_poses", "/jam/membrane_surface"}
    for name, topic in topics.items():
        publisher = TOPICS[name.rsplit("/", 1)[-1]].publisher
        if topic["Reliability Policy"] == "Reliable":     # a reliable reader needs a reliable writer
            assert publisher.reliability == ReliabilityPolicy.RELIABLE, name
        assert topic["Durability Policy"] == "Volatile"   # matches volatile and transient-local writers


def test_the_foxglove_layout_parses_and_names_only_published_topics():
    layout = json.loads((CONFIG / "foxglove_layout.json").read_text())
    text = json.dumps(layout)
    named = set(re.findall(r"/jam/([a-z_]+)", text))
    assert named and named <= set(TOPICS)
    panels = set(layout["configById"])
    assert {"3D!jam", "Plot!pressures"} <= panels
    assert layout["configById"]["3D!jam"]["followTf"] == "jam_base"


def test_the_display_configs_follow_the_namespace_and_still_parse():
    from jam_controller.display_configs import NamespaceError, for_namespace

    import pytest

    rviz_text = (CONFIG / "jam.rviz").read_text()
    moved = yaml.safe_load(for_namespace(rviz_text, "/left_arm"))
    topics = {d["Topic"]["Value"] for d in moved["Visualization Manager"]["Displays"] if "Topic" in d}
    assert topics == {"/left_arm/markers", "/left_arm/actuator_path", "/left_arm/actuator_poses",
                      "/left_arm/membrane_surface"}
    assert "share/jam_controller/config/jam.rviz" in for_namespace(rviz_text, "/left_arm")    # not a topic
    nested = yaml.safe_load(for_namespace(rviz_text, "robot/arm2/"))
    assert {d["Topic"]["Value"] for d in nested["Visualization Manager"]["Displays"] if "Topic" in d} == {
        f"/robot/arm2/{t}" for t in ("markers", "actuator_path", "actuator_poses", "membrane_surface")}
    layout = json.loads(for_namespace((CONFIG / "foxglove_layout.json").read_text(), "/left_arm"))
    text = json.dumps(layout)
    assert "/jam/" not in text and set(re.findall(r"/left_arm/([a-z_]+)", text)) <= set(TOPICS)
    assert for_namespace(rviz_text, "/jam") == rviz_text
    for bad in ("/1arm", "/left arm", "/a//b"):
        with pytest.raises(NamespaceError):
            for_namespace(rviz_text, bad)
