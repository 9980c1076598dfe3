"""One owner per convention: fiber channel names come from jam_model.channels alone, plan statuses and goal
outcomes are named by their enums (plan_status.Status, planning.outcomes.GoalOutcome), never written out,
and the nodes take their QoS profiles from the topic table (jam_model.qos.TOPICS, tests/unit/test_topics.py)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from jam_model.channels import fiber_channel, fiber_channels

REPO = Path(__file__).resolve().parents[2]
SOURCES = sorted(p for d in ("src", "tests", "bench", "tools") for p in (REPO / d).rglob("*.py"))
CHANNEL_OWNER = REPO / "src" / "jam_model" / "jam_model" / "channels.py"
# The literal that builds a fiber's channel name in an f-string, spelled so that this file does not contain it.
CHANNEL_FORMAT = "/f" + "{"


def test_the_channel_names_are_the_scenes():
    from harness import SCENES
    from jam_model.scene import load_scene

    assert fiber_channel("seg0", 3) == "seg0/f3" and fiber_channels("top", 2) == ("top/f0", "top/f1")
    scene = load_scene(SCENES / "gripper.yaml")
    assert scene.fiber_names == tuple(n for s in scene.segments for n in fiber_channels(s.name, len(s.fiber_angles)))


def test_only_jam_model_channels_builds_a_fiber_channel_name():
    builders = [str(p.relative_to(REPO)) for p in SOURCES
                if p != CHANNEL_OWNER and CHANNEL_FORMAT in p.read_text(encoding="utf-8")]
    assert builders == []
    assert CHANNEL_FORMAT in CHANNEL_OWNER.read_text(encoding="utf-8")


def _named_constants(path: Path, names: set[str]) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return [f"{node.lineno}: {node.value!r}" for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in names]


TOOLS = [REPO / "src/jam_controller/jam_controller/demo.py", REPO / "src/jam_controller/jam_controller/target_cli.py",
         *sorted((REPO / "bench").rglob("*.py")), *sorted((REPO / "tests/reliability").glob("*.py"))]


@pytest.mark.parametrize("path", TOOLS, ids=lambda p: str(p.relative_to(REPO)))
def test_status_and_outcome_names_come_from_their_enums(path):
    from jam_controller.plan_status import Status
    from jam_controller.planning.outcomes import GoalOutcome

    # (OK and FAILED are words of other tables too, e.g. a conformance check's result: those are left out)
    names = {s.name for s in (*Status, *GoalOutcome)} - {"OK", "FAILED"}
    assert _named_constants(path, names) == []


def test_no_node_makes_a_qos_profile_of_its_own():
    nodes = [REPO / "src/jam_controller/jam_controller" / f for f in ("planner_node.py", "valve_driver_node.py",
                                                                       "virtual_board.py", "recording.py")]
    nodes.append(REPO / "src/jam_model/jam_model/model_node.py")
    made = {str(p.relative_to(REPO)): [n.lineno for n in ast.walk(ast.parse(p.read_text(encoding="utf-8")))
                                       if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "QoSProfile"]
            for p in nodes}
    assert {p: lines for p, lines in made.items() if lines} == {}
