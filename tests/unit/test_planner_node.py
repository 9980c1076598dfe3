"""The planner node in-process (no spin, no other process): what it publishes for the policy's
decisions, and that no sequence of log lines can kill it (rclpy keys its log filters by call site)."""

from __future__ import annotations

import pytest


@pytest.fixture
def planner():
    import rclpy

    from jam_controller.planner_node import PlannerNode

    context = rclpy.Context()
    rclpy.init(context=context)
    node = PlannerNode([], context=context)
    yield node
    node.destroy_node()
    context.try_shutdown()


def test_reports_of_every_severity_from_one_place_do_not_raise(planner):
    from jam_controller.execution import Outcome, Phase, TrackerUpdate

    planner.carry_out(TrackerUpdate(Phase.HOLDING, "reached: predicted pose within 0.1 mm", outcome=Outcome.REACHED))
    planner.carry_out(TrackerUpdate(Phase.FAILED, "failed: the board is vented", outcome=Outcome.FAILED))
    planner.carry_out(TrackerUpdate(Phase.HOLDING, "holding: trim 1"))


def test_a_throttled_warning_then_a_plain_one_do_not_raise(planner):
    """rclpy's deprecated ``warn`` is a wrapper: every ``warn`` call shared its call site, so a throttled
    warning followed by a plain one raised ValueError inside the node (seen killing the planner)."""
    from geometry_msgs.msg import Vector3
    from jam_interfaces.msg import ValveState

    from jam_controller.execution import ExecutionConfig

    planner.tracker.start(1, {"seg0": 5e3}, [planner.solvers[0].forward([[False] * 8], [5e3])], now=0.0)
    bad = ValveState(last_sequence=1, chamber_names=["seg0"], chamber_pressure=[5e3], fiber_names=["nope"],
                     fiber_pressure=[0.0])
    planner.tracker.configure(**{"settle_time": 0.0})
    assert isinstance(planner.tracker.config, ExecutionConfig)
    planner.on_state(bad)                                          # throttled warning: a bad state
    planner.execute(planner.plan_direction("", Vector3(x=0.0, y=0.0, z=0.0)))   # plain warning: refused target
    planner.on_state(bad)
