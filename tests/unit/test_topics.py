"""One table of the stack's topics (jam_model.qos.TOPICS): every publisher and subscription of the nodes
(built in-process for every shipped kind of scene) has its topic in the table, with the table's type and
profile; the recorder reads the table's recorded topics with their profiles; README's QoS table is it."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from harness import SCENES
from jam_model.qos import PROFILES, TOPICS, profile_name, topic

REPO = Path(__file__).resolve().parents[2]
# rclpy's own: parameter events, the log, the action's hidden topics
_RCLPY = re.compile(r"^/(parameter_events|rosout)$|/_action/")


def _type_name(msg_type) -> str:
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def _same(a, b) -> bool:
    return (a.history, a.depth, a.reliability, a.durability) == (b.history, b.depth, b.reliability, b.durability)


def _mismatches(node) -> list[str]:
    """Every endpoint of ``node`` that the table does not have, or has with another type or profile."""
    namespace = node.get_namespace().rstrip("/") + "/"
    out = []
    for kind, endpoints in (("publisher", node.publishers), ("subscriber", node.subscriptions)):
        for e in endpoints:
            if _RCLPY.search(e.topic_name):
                continue
            name = e.topic_name[len(namespace):] if e.topic_name.startswith(namespace) else e.topic_name
            try:
                entry = topic(name)
            except KeyError as exc:
                out.append(str(exc))
                continue
            if _type_name(e.msg_type) != entry.type:
                out.append(f"{kind} of {name}: type {_type_name(e.msg_type)}, the table's {entry.type}")
            if not _same(e.qos_profile, getattr(entry, kind)):
                out.append(f"{kind} of {name}: QoS {e.qos_profile}, the table's {profile_name(getattr(entry, kind))}")
    return out


def _built(node_class, argv):
    import rclpy

    context = rclpy.Context()
    rclpy.init(args=["node", *argv], context=context)      # the context carries the -p overrides
    node = node_class(list(argv), context=context)
    return node, context


@pytest.mark.parametrize("scene", ["omni", "arm", "gripper", "fiber", "membrane"])
def test_the_nodes_publish_and_subscribe_as_the_table_says(scene):
    from jam_controller.planner_node import PlannerNode
    from jam_controller.valve_driver_node import ValveDriver
    from jam_model.model_node import ModelNode

    args = ["--ros-args", "--params-file", str(SCENES / f"{scene}.yaml")]
    seen, wrong = set(), {}
    for node_class in (PlannerNode, ModelNode, ValveDriver):
        node, context = _built(node_class, args)
        try:
            wrong[node.get_name()] = _mismatches(node)
            seen |= {e.topic_name for e in list(node.publishers) + list(node.subscriptions)}
        finally:
            node.destroy_node()
            context.try_shutdown()
    assert wrong == {"planner": [], "model": [], "valve_driver": []}
    assert {"/jam/valve_command", "/jam/valve_state", "/jam/plan", "/jam/execution_state", "/diagnostics"} <= seen


def test_the_virtual_boards_own_topic_is_the_tables(tmp_path):
    from jam_controller.virtual_board import VirtualBoard

    node, context = _built(VirtualBoard, ["--ros-args", "--params-file", str(SCENES / "omni.yaml"), "-p",
                                          f"link:={tmp_path / 'board'}"])
    try:
        assert _mismatches(node) == []
        assert "/jam/virtual_board/measured_state" in {p.topic_name for p in node.publishers}
    finally:
        node.on_shutdown()                             # the board thread stops, the pty closes
        node.destroy_node()
        context.try_shutdown()


def test_a_topic_not_in_the_table_is_refused_by_name():
    assert topic("tip_pose_measured/finger0") is TOPICS["tip_pose_measured"]
    with pytest.raises(KeyError, match="not in jam_model.qos.TOPICS"):
        topic("valve_state/seg0")                       # not a per-chain topic
    with pytest.raises(KeyError):
        topic("target_velocity")


def test_the_recorder_reads_the_tables_recorded_topics_with_their_profiles(tmp_path):
    import rclpy

    from jam_controller.recording import RECORDED_TOPICS, Recorder

    assert RECORDED_TOPICS == {n: t.type for n, t in TOPICS.items() if t.record is not None}
    assert {"valve_command", "valve_state", "plan", "execution_status", "execution_state"} <= set(RECORDED_TOPICS)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("recorder_probe", namespace="/jam", context=context)
    try:
        recorder = Recorder(node, tmp_path / "bag")
        readers = {s.topic_name.rsplit("/jam/", 1)[-1]: s for s in node.subscriptions}
        assert set(readers) == set(RECORDED_TOPICS)
        for name, reader in readers.items():
            assert _type_name(reader.msg_type) == TOPICS[name].type, name
            assert _same(reader.qos_profile, TOPICS[name].record), name
        recorder.close()
    finally:
        node.destroy_node()
        context.try_shutdown()


def test_the_readme_qos_table_is_the_topic_table():
    text = (REPO / "README.md").read_text()
    section = text[text.index("### QoS"):text.index("Why each profile")]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and cells[0].startswith("`"):
            name = cells[0].strip("`").removesuffix("[/<chain>]")
            rows[name] = (cells[1], *(c.strip("`") for c in cells[2:]), cells[0].endswith("[/<chain>]`"))
    expected = {n: (t.type, profile_name(t.publisher), profile_name(t.subscriber),
                    profile_name(t.record) if t.record is not None else "no", t.per_chain) for n, t in TOPICS.items()}
    assert rows == expected
    assert set(PROFILES) <= set(re.findall(r"^- `([A-Z_]+)`", text[text.index("Why each profile"):], re.M)) | \
        {"RECORD_SAMPLES", "STATE_SUB", "RECORD_MEASUREMENTS", "TF_STATIC"}  # (named in other bullets)
