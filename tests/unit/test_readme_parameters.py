"""The README's parameter tables say what the nodes declare: every parameter a node declares (beyond the
scene file's keys, which docs/scenes.md lists) has its row, and every row names a declared parameter
with the default the README gives."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SECTIONS = {"planner": "### `planner`", "valve_driver": "### `valve_driver`", "model": "### `model`"}
_RCLPY = {"use_sim_time", "start_type_description_service"}


def _declared(node_class) -> dict:
    import rclpy

    from jam_model import node_tools

    context = rclpy.Context()
    rclpy.init(context=context)
    node_tools._BUILDING_FOR_USAGE = True       # as --help builds it: a driver opens no board
    try:
        node = node_class([], context=context)
    finally:
        node_tools._BUILDING_FOR_USAGE = False
    try:
        return {name: node.get_parameter(name).value for name in node._parameters if name not in _RCLPY}
    finally:
        node.destroy_node()
        context.try_shutdown()


def _rows(section: str) -> dict[str, str]:
    """parameter name -> its default cell, from the node's parameter tables (rows may name two or three)."""
    text = (REPO / "README.md").read_text()
    start = text.index(SECTIONS[section])
    end = text.find("\n### ", start + 5)
    body = text[start:end]
    rows = {}
    for table in re.findall(r"^\| parameter \|.*?(?=^\s*$)", body, re.M | re.S):
        for line in table.splitlines()[2:]:
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            for name in re.findall(r"`([^`]+)`", cells[0]):
                rows[name] = cells[1] if len(cells) > 1 else ""
    return rows


def _scene_keys() -> set[str]:
    """What declare_scene declares on a node of its own (every node reads the scene file)."""
    import rclpy

    from jam_model.node_tools import declare_scene

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("scene_only", context=context)
    try:
        declare_scene(node, [])
        return set(node._parameters) - _RCLPY
    finally:
        node.destroy_node()
        context.try_shutdown()


@pytest.mark.parametrize("section", sorted(SECTIONS))
def test_every_declared_parameter_has_its_readme_row_and_every_row_is_declared(section):
    from jam_controller.planner_node import PlannerNode
    from jam_controller.valve_driver_node import ValveDriver
    from jam_model.model_node import ModelNode

    declared = _declared({"planner": PlannerNode, "valve_driver": ValveDriver, "model": ModelNode}[section])
    rows = _rows(section)
    assert rows, f"no parameter table found in the README's {section} section"
    own = set(declared) - _scene_keys()
    assert sorted(own - set(rows)) == [], f"declared by {section} but not in its README table"
    assert sorted(set(rows) - set(declared)) == [], f"in the README's {section} table but not declared"
    for name, cell in rows.items():
        value = declared[name]
        if isinstance(value, bool):
            assert str(value).lower() in cell.lower(), (name, value, cell)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            numbers = [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", cell)]
            # "the scene's": a default taken from the scene file (e.g. the plant's constants)
            assert "the scene's" in cell or any(abs(x - value) <= 1e-9 * max(1.0, abs(value)) for x in numbers), \
                (name, value, cell)
