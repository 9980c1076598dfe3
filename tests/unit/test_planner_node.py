"""The planner node in-process (no spin, no other process): what it publishes for the policy's
decisions, and that no sequence of log lines can kill it (rclpy keys its log filters by call site)."""

from __future__ import annotations

import numpy as np
import pytest
from jam_model.channels import fiber_channel


@pytest.fixture
def planner():
    from harness import in_process_node
    from jam_controller.planner_node import PlannerNode

    yield from in_process_node(PlannerNode)


def test_reports_of_every_severity_from_one_place_do_not_raise_and_are_all_published(planner):
    from jam_controller.execution import Outcome, Phase, TrackerUpdate

    published = []
    planner.status_pub = type("P", (), {"publish": lambda self, m: published.append(m.data)})()
    reports = ["reached: predicted pose within 0.1 mm", "failed: the board is vented", "holding: trim 1"]
    planner.carry_out(TrackerUpdate(Phase.HOLDING, reports[0], outcome=Outcome.REACHED))
    planner.carry_out(TrackerUpdate(Phase.FAILED, reports[1], outcome=Outcome.FAILED))
    planner.carry_out(TrackerUpdate(Phase.HOLDING, reports[2]))
    assert published == reports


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


def set_param(node, name, value):
    from rclpy.parameter import Parameter

    return node.set_parameters([Parameter(name, value=value)])[0]


def vector(x, y, z):
    from geometry_msgs.msg import Vector3

    return Vector3(x=float(x), y=float(y), z=float(z))


def test_dry_run_set_at_run_time_stops_commands(planner):
    sent = []
    planner.command_pub = type("P", (), {"publish": lambda self, m: sent.append(m)})()
    planner.plan_pub = type("P", (), {"publish": lambda self, m: None})()
    planner.execute(planner.plan_direction("", vector(1, 0, 1)))
    assert len(sent) == 1
    assert set_param(planner, "dry_run", True).successful
    planner.execute(planner.plan_direction("", vector(0, 1, 1)))
    assert len(sent) == 1
    assert not set_param(planner, "dry_run", "yes").successful             # wrong type, refused


def test_tolerances_set_at_run_time_change_the_plan_status(planner):
    """(0, 0, 0.01) m is within the omni segment's reach sphere but not on its workspace (the closest
    plan misses it by ~72 mm): APPROXIMATE at the shipped 1 mm, OK once the tolerance is 0.5 m; the
    the other way for a direction the patterns miss by 0.0155 rad."""
    from geometry_msgs.msg import Pose

    from jam_controller.plan_status import Status

    far = Pose()
    far.position.z = 0.01
    assert planner.plan_pose("", far).status == Status.APPROXIMATE
    assert set_param(planner, "position_tolerance", 0.5).successful
    assert planner.plan_pose("", far).status == Status.OK
    assert planner.tracker.config.position_tolerance == 0.5
    down = vector(0.2, 0.1, -1)          # the binary patterns point 0.0155 rad from it at best
    plan = planner.plan_direction("", down)
    assert plan.status == Status.OK and 0.005 < plan.orientation_error < 0.02, plan.message
    assert set_param(planner, "orientation_tolerance", 0.001).successful
    assert planner.plan_direction("", down).status == Status.APPROXIMATE
    assert not set_param(planner, "position_tolerance", 0.0).successful   # below its range
    assert planner.solvers[0].position_tolerance == 0.5


def test_max_solve_time_set_at_run_time_is_the_budget_the_solver_gets(planner, monkeypatch):
    from geometry_msgs.msg import Pose

    seen = []
    original = planner.solvers[0].solve_pose
    monkeypatch.setattr(planner.solvers[0], "solve_pose",
                        lambda *a, **kw: (seen.append(kw["max_time"]), original(*a, **kw))[1])
    assert set_param(planner, "max_solve_time", 0.2).successful
    target = Pose()
    target.position.z = 0.1
    planner.plan_pose("", target)
    assert seen == [0.2]


def test_execution_parameters_set_at_run_time_reach_the_policy(planner):
    """closed_loop, execution_timeout, settle_time, heartbeat_period: the tracker works with the new
    values at once (the heartbeat comes at the new period)."""
    for name, value, field in (("closed_loop", False, "closed_loop"), ("execution_timeout", 2.5, "timeout"),
                               ("settle_time", 0.1, "settle_time"), ("heartbeat_period", 0.2, "heartbeat_period")):
        assert set_param(planner, name, value).successful, name
        assert getattr(planner.tracker.config, field) == value, name
    planner.tracker.start(1, {"seg0": 5e3}, None, now=0.0)
    beats = [t for t in (0.01 * k for k in range(1, 106)) if planner.tracker.tick(t).heartbeat]
    gaps = np.diff([0.0] + beats)
    assert len(beats) == 5 and all(0.2 - 1e-9 <= g <= 0.21 + 1e-9 for g in gaps), beats   # every 0.2 s
    assert set_param(planner, "heartbeat_period", 0.0).successful  # auto: a tenth of the driver's 1 s
    assert abs(planner.tracker.config.heartbeat_period - 0.1) < 1e-12
    assert not set_param(planner, "settle_time", -1.0).successful


def test_slip_policy_set_at_run_time_and_a_bad_one_refused(planner):
    assert set_param(planner, "slip_policy", "report").successful and planner.slip_policy == "report"
    refused = set_param(planner, "slip_policy", "ignore")
    assert not refused.successful and "refuse" in refused.reason and planner.slip_policy == "report"


def test_read_only_parameters_say_so_and_refuse_changes(planner):
    for name in ("trim_headroom", "cancel_action", "direction_mode", "target_chain", "per_fiber_vacuum"):
        descriptor = planner.describe_parameter(name)
        assert descriptor.read_only and "read-only" in descriptor.description, name
    assert not set_param(planner, "trim_headroom", 100.0).successful


def test_the_planner_publishes_its_execution_health_on_diagnostics(planner):
    from diagnostic_msgs.msg import DiagnosticStatus

    sent = []
    planner.diag_pub = type("P", (), {"publish": lambda self, m: sent.append(m)})()
    planner.on_diagnostics()
    status = sent[-1].status[0]
    assert status.level == DiagnosticStatus.OK and status.name.endswith("execution")
    assert {kv.key for kv in status.values} >= {"phase", "sequence", "targets_dropped", "heartbeat_period_s"}
    planner.tracker.start(3, {"seg0": 5e3}, None, now=0.0)          # held, and no state for a long time
    planner.tracker.phase = planner.tracker.phase.__class__.HOLDING
    planner.on_diagnostics()
    assert sent[-1].status[0].level == DiagnosticStatus.WARN and "blind" in sent[-1].status[0].message


def test_stop_resends_its_vent_until_a_state_shows_it_then_sends_nothing(planner, monkeypatch):
    """The node's side of ExecutionTracker.stop: the vent command (vent: true, a new sequence) is what the
    heartbeat resends, until a valve_state shows the board vented with it; then nothing more."""
    from jam_interfaces.msg import ValveState
    from std_srvs.srv import Trigger

    from jam_controller import planner_node

    sent = []
    planner.command_pub = type("P", (), {"publish": lambda self, m: sent.append((m.sequence, m.vent))})()
    planner.status_pub = type("P", (), {"publish": lambda self, m: None})()
    clock = [100.0]
    monkeypatch.setattr(planner_node.time, "monotonic", lambda: clock[0])
    planner.on_stop(Trigger.Request(), Trigger.Response())
    assert len(sent) == 1 and sent[0][1] is True
    vent_sequence = sent[0][0]
    for _ in range(5):                               # 0.5 s of 0.1 s heartbeats, no state yet
        clock[0] += 0.1 + 1e-6
        planner.on_tick()
    assert sent[1:] == [(vent_sequence, True)] * 5
    planner.on_state(ValveState(last_sequence=vent_sequence, vented=True, command_timeout=1.0))
    for _ in range(20):
        clock[0] += 0.1 + 1e-6
        planner.on_tick()
    assert len(sent) == 6


class Recorder:
    """A publisher stand-in that records (sequence, vent, monotonic time); ``pause`` s in each publish
    (released GIL, as a real publish releases it) widens the window another thread could send in."""

    def __init__(self, pause: float = 0.0):
        self.sent, self.pause = [], pause

    def publish(self, msg) -> None:
        import time

        self.sent.append((msg.sequence, msg.vent, time.monotonic()))
        if self.pause:
            time.sleep(self.pause)


SINK = type("Sink", (), {"publish": lambda self, m: None})()


def test_the_heartbeat_thread_resends_the_held_command_while_the_executor_thread_is_busy(planner):
    """Nothing spins the node and this (the executor's) thread runs Python flat out for 0.6 s: the
    heartbeat thread still resends the plan's command at the automatic 0.1 s (6 expected, at least 3 on
    a loaded machine); after release() returns nothing more is sent; stopping ends the thread."""
    import time

    planner.command_pub, planner.plan_pub, planner.status_pub = Recorder(), SINK, SINK
    planner.execute(planner.plan_direction("", vector(1, 0, 1)))
    (sequence, _, _), = planner.command_pub.sent
    planner.start_heartbeat()
    clock = planner._heartbeat_clock
    end = time.monotonic() + 0.6
    while time.monotonic() < end:
        sum(range(1000))                              # an executor thread busy with the closed loop
    beats = planner.command_pub.sent[1:]
    assert 3 <= len(beats) <= 7, beats
    assert {(s, vent) for s, vent, _ in beats} == {(sequence, False)}
    planner.on_release(None, type("R", (), {})())
    after_release = len(planner.command_pub.sent)
    time.sleep(0.3)
    assert len(planner.command_pub.sent) == after_release
    planner.stop_heartbeat()
    assert not clock.alive and planner._heartbeat_clock is None


def test_a_heartbeat_never_resends_a_command_older_than_one_already_sent(planner):
    """Targets executed back to back while the heartbeat thread ticks every 20 ms (and may resend 1 ms after
    a command): each publish gives the GIL away for 2 ms, in the middle of execute(). The lock keeps a
    heartbeat from sending the previous last_command after the new one went out (the driver would apply
    the old setpoints again)."""
    import time

    planner.command_pub, planner.plan_pub = Recorder(pause=0.002), SINK
    assert set_param(planner, "heartbeat_period", 0.001).successful   # a heartbeat at every tick
    plan = planner.plan_direction("", vector(1, 0, 1))
    ticks = []
    tick = planner.on_tick
    planner.on_tick = lambda: (ticks.append(1), tick())
    planner.start_heartbeat()
    try:
        for _ in range(150):
            planner.execute(plan)
            time.sleep(0.001)                         # an executor waits for its next event
    finally:
        planner.stop_heartbeat()
    sequences = [s for s, _, _ in planner.command_pub.sent]
    assert len(ticks) >= 5, f"only {len(ticks)} ticks: the test did not exercise the race"
    assert all(a <= b for a, b in zip(sequences, sequences[1:])), [
        (a, b) for a, b in zip(sequences, sequences[1:]) if a > b][:5]


def test_an_orientation_that_is_not_a_unit_quaternion_is_invalid_when_it_is_weighted(planner):
    from geometry_msgs.msg import Pose

    from jam_controller.plan_status import Status

    target = Pose()
    target.position.z = 0.1
    target.orientation.w = 0.0                        # the zero quaternion: no rotation at all
    plan = planner.plan_pose("", target, orientation_weight=1.0)
    assert plan.status == Status.INVALID and "norm 0" in plan.message
    assert planner.plan_pose("", target, orientation_weight=0.0).status != Status.INVALID   # ignored: fine
    target.orientation.w = 2.0
    assert planner.plan_pose("", target, orientation_weight=1.0).status == Status.INVALID
    target.orientation.w = 1.0
    assert planner.plan_pose("", target, orientation_weight=1.0).status != Status.INVALID


def test_plan_status_names_come_from_one_place_and_match_the_message():
    from jam_interfaces.msg import Plan

    from jam_controller.plan_status import Status, status_name

    assert {s.name: int(s) for s in Status} == {n: getattr(Plan, n) for n in ("OK", "APPROXIMATE", "UNREACHABLE",
                                                                              "INVALID")}
    assert status_name(Plan.UNREACHABLE) == "UNREACHABLE" and status_name(42) == "42"


@pytest.fixture
def arm_planner():
    from harness import SCENES, in_process_node
    from jam_controller.planner_node import PlannerNode

    yield from in_process_node(PlannerNode, ["--ros-args", "--params-file", str(SCENES / "arm.yaml")])


def tip_message(position, stamp, frame_id="jam_base"):
    from geometry_msgs.msg import PoseStamped

    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(stamp), int(round((stamp - int(stamp)) * 1e9))
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in position)
    msg.pose.orientation.w = 1.0
    return msg


def test_tip_feedback_is_live_and_a_bad_value_is_refused(arm_planner):
    from jam_controller.tip_feedback import TipFeedback

    assert arm_planner.tracker.config.tip_feedback is TipFeedback.MODEL          # the default: as before
    assert set_param(arm_planner, "tip_feedback", "measured").successful
    assert arm_planner.tracker.config.tip_feedback is TipFeedback.MEASURED
    refused = set_param(arm_planner, "tip_feedback", "both")
    assert not refused.successful and "model or measured" in refused.reason
    assert arm_planner.tracker.config.tip_feedback is TipFeedback.MEASURED
    assert set_param(arm_planner, "tip_timeout", 0.5).successful
    assert arm_planner.tracker.config.tip_timeout == 0.5 and arm_planner.tip_filters[0].timeout == 0.5
    assert not set_param(arm_planner, "tip_timeout", 0.0).successful


def test_measured_tips_feed_the_filter_and_bad_ones_are_counted(arm_planner):
    import math
    import time

    from jam_controller.tip_feedback import TipStatus

    now = time.time()
    for msg in (tip_message((math.nan, 0.0, 0.2), now), tip_message((0.0, 0.0, 0.2), now, "world"),
                tip_message((0.0, 0.0, 0.2), now + 100.0)):
        arm_planner.on_tip(msg, 0)
    assert arm_planner.tip_rejections.total == 3 and arm_planner.tip_filters[0].newest is None
    for k in range(10):
        arm_planner.on_tip(tip_message((0.01, 0.0, 0.2), now - 0.1 + 0.01 * k), 0)
    assert arm_planner.tip_filters[0].status(now) is TipStatus.FRESH
    assert arm_planner.tip_filters[0].value == pytest.approx([0.01, 0.0, 0.2])


def test_a_re_plan_fits_the_plant_to_the_measured_tips_and_follows_the_plants_pattern(arm_planner):
    """The plant has the Ogden unit +15 % and 13.5 mm fibers. Its tip with seg0/f0 and seg1/f1 jammed at 8 and
    6 kPa is a target the model plans with other fibers (APPROXIMATE); three measured tips of that plan are
    enough for the fit to find the plant's constants, and the re-plan jams the plant's fibers."""
    import dataclasses

    from geometry_msgs.msg import Pose
    from jam_model.kinematics import forward_kinematics
    from jam_model.measurement import measured_inputs

    from jam_controller.plan_status import Status

    scene = arm_planner.scene
    status, sent = [], []
    arm_planner.status_pub = type("P", (), {"publish": lambda self, m: status.append(m.data)})()
    arm_planner.command_pub = type("P", (), {"publish": lambda self, m: sent.append(m)})()
    plant_segments = [dataclasses.replace(s, fiber_radius=13.5e-3) for s in scene.segments]
    plant_ogden = dataclasses.replace(scene.ogden, unit=1.15 * scene.ogden.unit)
    pattern = [np.array([True, False, False, False]), np.array([False, True, False, False])]
    target = forward_kinematics(plant_segments, pattern, np.array([8e3, 6e3]), plant_ogden).tip[:3, 3]
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in target)
    plan = arm_planner.plan_pose("", pose)
    assert plan.status == Status.APPROXIMATE
    assert set_param(arm_planner, "tip_feedback", "measured").successful
    arm_planner.execute(plan)
    planned = [[plan.fibers[fiber_channel(f"seg{i}", j)] for j in range(4)] for i in range(2)]
    fibers = measured_inputs(scene, list(plan.fibers), [-10e3 if v else 0.0 for v in plan.fibers.values()],
                             scene.jam_threshold)
    for scale in (0.9, 1.0, 1.1):       # the plan's pressures and two trims around them
        pressures = {name: p * scale for name, p in plan.chambers.items()}
        tip = forward_kinematics(plant_segments, [np.array(p) for p in planned],
                                 np.array([pressures["seg0"], pressures["seg1"]]), plant_ogden).tip[:3, 3]
        arm_planner.tip_samples.append((fibers, pressures, tip[None], [0]))
    arm_planner.replan()
    fit = arm_planner.unit_fit
    assert fit.unit == pytest.approx(1.15 * scene.ogden.unit, rel=1e-3)
    assert fit.radius_scale == pytest.approx(1.08, rel=1e-3)
    new = arm_planner.current
    assert new is not plan and new.status == Status.OK
    assert [n for n, v in new.fibers.items() if v] == ["seg0/f0", "seg1/f1"]
    assert new.chambers == pytest.approx({"seg0": 8e3, "seg1": 6e3}, rel=1e-3)    # the plant's own pressures
    assert sent[-1].sequence == arm_planner.tracker.sequence and arm_planner.tracker.replans == 1
    assert status[-1].startswith("re-planned (1 of 1): effective Ogden unit")
    np.testing.assert_allclose(arm_planner.tracker.target_points, [target])


def test_a_thousand_hostile_tips_leave_the_planners_filters_untouched(arm_planner):
    """The fuzz of every interface (tests/reliability/fuzz.py): the planner checks no state history, so
    a recent well-formed tip stamped before the model's first state is a good tip to it, not fuzz."""
    import random
    import time

    from reliability.fuzz import tip

    rng = random.Random(29)
    sent = 0
    for k in range(1100):
        msg, category = tip(rng, k, time.time())
        if category == "stamp-before-any-state":
            continue
        arm_planner.on_tip(msg, 0)
        sent += 1
    assert sent >= 1000
    assert arm_planner.tip_rejections.total == sent
    assert arm_planner.tip_filters[0].newest is None


def test_execution_state_carries_the_reports_in_typed_fields(planner, monkeypatch):
    """A plan starts (EVENT_STARTED, its sequence), is reached (phase HOLDING, outcome REACHED, kept in the
    next report of the same plan), goes blind (HOLDING_BLIND) and fails on a vent (the vent's fault code)."""
    from jam_interfaces.msg import ExecutionState, ValveState

    from jam_controller import planner_node
    from jam_controller.execution import Event, Outcome, Phase, TrackerUpdate
    from jam_controller.faults import Fault, FaultCode

    states, lines = [], []
    planner.state_pub = type("P", (), {"publish": lambda self, m: states.append(m)})()
    planner.status_pub = type("P", (), {"publish": lambda self, m: lines.append(m.data)})()
    planner.command_pub, planner.plan_pub = SINK, SINK
    clock = [10.0]
    monkeypatch.setattr(planner_node.time, "monotonic", lambda: clock[0])
    planner.execute(planner.plan_direction("", vector(1, 0, 1)))
    started = states[-1]
    assert (started.event, started.phase, started.outcome) == (ExecutionState.EVENT_STARTED, ExecutionState.SETTLING,
                                                               ExecutionState.OUTCOME_NONE)
    assert started.plan_sequence == started.command_sequence == planner.runner.sequence and started.message == ""
    assert lines == []                                   # the start is not a line for people
    planner.tracker.phase = Phase.HOLDING
    planner.carry_out(TrackerUpdate(Phase.HOLDING, "reached: on the plan", outcome=Outcome.REACHED))
    reached = states[-1]
    assert (reached.event, reached.phase, reached.outcome) == (ExecutionState.EVENT_REACHED, ExecutionState.HOLDING,
                                                               ExecutionState.OUTCOME_REACHED)
    assert reached.message == lines[-1] == "reached: on the plan"
    planner.carry_out(TrackerUpdate(Phase.HOLDING, "holding: trim 1", event=Event.TRIM))
    assert (states[-1].event, states[-1].outcome) == (ExecutionState.EVENT_TRIM, ExecutionState.OUTCOME_REACHED)
    clock[0] += 60.0                                     # no valve_state for a minute
    planner.on_tick()
    assert (states[-1].event, states[-1].phase) == (ExecutionState.EVENT_BLIND, ExecutionState.HOLDING_BLIND)
    vent = Fault(FaultCode.VENTED_WATCHDOG, "vented: no valid command for more than 1 s")
    planner.carry_out(TrackerUpdate(Phase.FAILED, "failed: the board is vented", outcome=Outcome.FAILED,
                                    event=Event.FAILED_VENTED, faults=(vent,)))
    failed = states[-1]
    assert (failed.event, failed.outcome) == (ExecutionState.EVENT_FAILED_VENTED, ExecutionState.OUTCOME_FAILED)
    assert list(failed.fault_codes) == [ValveState.FAULT_VENTED_WATCHDOG]


def test_a_reached_approximate_plan_is_held_approximate_on_the_wire(planner):
    from geometry_msgs.msg import Pose
    from jam_interfaces.msg import ExecutionState

    from jam_controller.execution import Outcome, Phase, TrackerUpdate
    from jam_controller.plan_status import Status

    states = []
    planner.state_pub = type("P", (), {"publish": lambda self, m: states.append(m)})()
    planner.command_pub, planner.plan_pub, planner.status_pub = SINK, SINK, SINK
    far = Pose()
    far.position.z = 0.01                                # APPROXIMATE at the shipped tolerance (see above)
    plan = planner.plan_pose("", far)
    assert plan.status == Status.APPROXIMATE
    planner.execute(plan)
    planner.tracker.phase = Phase.HOLDING
    planner.carry_out(TrackerUpdate(Phase.HOLDING, "reached: predicted pose within", outcome=Outcome.REACHED))
    assert states[-1].outcome == ExecutionState.OUTCOME_HELD_APPROXIMATE and states[-1].phase == ExecutionState.HOLDING
