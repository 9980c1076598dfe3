"""Following plans without a node (jam_controller.planning.plan_runner, .plan_messages, .measured_tips):
what is sent and said for the policy's decisions, through recording stand-ins for the node's outputs."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from harness import SCENES
from jam_controller.execution import Event, ExecutionConfig, ExecutionTracker, Outcome, Phase, TrackerUpdate
from jam_controller.faults import Fault, FaultCode
from jam_controller.plan_status import Status
from jam_controller.planning import plan_messages as messages
from jam_controller.planning.measured_tips import MeasuredTips
from jam_controller.planning.plan_runner import Outputs, PlanRunner
from jam_controller.planning.scene_planner import PlannerSettings, ScenePlanner
from jam_controller.scene_targets import ScenePlan
from jam_controller.tip_feedback import TipStatus
from jam_model.scene import load_scene


class Recorded:
    """Every output of the runner, in order: (kind, value)."""

    def __init__(self):
        self.events = []

    def of(self, kind):
        return [v for k, v in self.events if k == kind]

    def outputs(self) -> Outputs:
        def keep(kind):
            return lambda *value: self.events.append((kind, value[0] if len(value) == 1 else value))

        from builtin_interfaces.msg import Time

        return Outputs(send=keep("send"), plan=keep("plan"), status=keep("status"), state=keep("state"),
                       stamp=lambda: Time(sec=7), info=keep("info"), warning=keep("warning"), error=keep("error"),
                       throttled=keep("throttled"), ended=keep("ended"), followed=keep("followed"),
                       feedback=keep("feedback"), blind=lambda: self.events.append(("blind", None)))


@pytest.fixture
def runner():
    scene = load_scene(SCENES / "omni.yaml")
    planner = ScenePlanner(scene, PlannerSettings())
    tracker = ExecutionTracker(ExecutionConfig(pressure_max=scene.pressure_max, heartbeat_period=0.1))
    recorded = Recorded()
    run = PlanRunner(scene, planner, tracker, MeasuredTips(scene.frame_id, 1, 0.2), "me:1", recorded.outputs())
    run.recorded = recorded
    return run


def direction_plan(runner):
    return runner.planner.direction("", SimpleNamespace(x=1.0, y=0.0, z=1.0))


def test_a_plan_is_sent_published_followed_and_said_to_have_started(runner):
    plan = direction_plan(runner)
    runner.execute(plan)
    r = runner.recorded
    assert [k for k, _ in r.events] == ["ended", "send", "plan", "followed", "state"]
    command, published, state = r.of("send")[0], r.of("plan")[0], r.of("state")[0]
    assert r.of("ended") == [(6, "preempted by a newer target")]          # ReachTarget PREEMPTED, if a goal runs
    assert command.sequence == 1 and command.source == "me:1" and command.header.stamp.sec == 7
    assert dict(zip(command.chamber_names, command.chamber_pressure)) == plan.chambers
    assert published.command is command and published.status == int(Status.OK) and r.of("followed") == [published]
    assert (state.event, state.plan_sequence, state.message) == (Event.STARTED, 1, "")
    assert runner.tracker.phase == Phase.SETTLING and runner.tracker.sequence == 1 and runner.current is plan


@pytest.mark.parametrize("setup", ["dry_run", "rivals", "invalid"])
def test_a_plan_that_is_not_run_is_published_and_nothing_is_sent(runner, setup):
    plan = direction_plan(runner)
    if setup == "dry_run":
        runner.dry_run = True
    elif setup == "rivals":
        runner.rivals = "2 valve drivers"
    else:
        plan = ScenePlan(Status.INVALID, message="bad")
    runner.execute(plan)
    r = runner.recorded
    assert r.of("send") == [] and r.of("state") == [] and runner.tracker.phase == Phase.IDLE
    (published,) = r.of("plan")
    assert published.command.sequence == 0
    if setup == "rivals":
        assert published.status == int(Status.INVALID) and published.message == "not executed: 2 valve drivers"
        assert r.of("warning") == ["target refused: not executed: 2 valve drivers"]


def test_a_trim_is_a_new_sequence_and_a_heartbeat_the_same_command_restamped(runner):
    runner.execute(direction_plan(runner))
    first = runner.last_command
    runner.carry_out(TrackerUpdate(Phase.SETTLING, "trim 1: ...", new_setpoints={"seg0": 9e3}, event=Event.TRIM))
    trimmed = runner.recorded.of("send")[-1]
    assert trimmed.sequence == 2 and list(trimmed.chamber_pressure) == [9e3] and runner.tracker.sequence == 2
    assert list(trimmed.fiber_jammed) == list(first.fiber_jammed)
    runner.carry_out(TrackerUpdate(Phase.SETTLING, heartbeat=True))
    assert runner.recorded.of("send")[-1] is trimmed
    state = runner.recorded.of("state")[-1]
    assert (state.event, state.command_sequence, state.plan_sequence) == (Event.TRIM, 2, 1)


def test_an_outcome_ends_the_goal_and_stays_on_the_wire_for_the_plan(runner):
    runner.execute(direction_plan(runner))
    runner.tracker.phase = Phase.HOLDING
    runner.carry_out(TrackerUpdate(Phase.HOLDING, "reached: ...", outcome=Outcome.REACHED))
    assert runner.recorded.of("ended")[-1] == (0, "reached: ...")              # ReachTarget REACHED
    runner.carry_out(TrackerUpdate(Phase.HOLDING, "holding: trim 1 ...", event=Event.TRIM), end_goal=False)
    assert [s.outcome for s in runner.recorded.of("state")] == [255, 0, 0]
    assert runner.recorded.of("info") == ["reached: ...", "holding: trim 1 ..."]
    assert runner.recorded.of("status") == ["reached: ...", "holding: trim 1 ..."]


def test_a_failure_is_a_warning_with_the_fault_codes_on_the_wire(runner):
    from jam_interfaces.msg import ValveState

    runner.execute(direction_plan(runner))
    vent = Fault(FaultCode.VENTED_LINK, "vented: the board link was lost")
    runner.carry_out(TrackerUpdate(Phase.FAILED, "failed: vented", outcome=Outcome.FAILED, event=Event.FAILED_VENTED,
                                   faults=(vent,)))
    state = runner.recorded.of("state")[-1]
    assert list(state.fault_codes) == [ValveState.FAULT_VENTED_LINK] and state.outcome == 4
    assert runner.recorded.of("warning") == ["failed: vented"] and runner.recorded.of("ended")[-1][0] == 4


def test_a_report_without_an_event_is_said_and_logged_as_an_error_not_typed(runner):
    runner.carry_out(TrackerUpdate(Phase.IDLE, "something"))
    assert runner.recorded.of("status") == ["something"] and runner.recorded.of("state") == []
    assert runner.recorded.of("error") == ["a report without an event, not on execution_state: something"]


def test_stop_sends_a_vent_that_the_heartbeat_resends_and_release_ends_it(runner, monkeypatch):
    from jam_controller.planning import plan_runner

    clock = [10.0]
    monkeypatch.setattr(plan_runner.time, "monotonic", lambda: clock[0])
    runner.execute(direction_plan(runner))
    update = runner.stop()
    vent = runner.recorded.of("send")[-1]
    assert vent.vent and vent.sequence == 2 and update.outcome == Outcome.STOPPED
    clock[0] += 0.15
    runner.tick()
    assert runner.recorded.of("send")[-1] is vent and len(runner.recorded.of("send")) == 3
    assert runner.release().report.startswith("released: nothing was held")


def test_a_malformed_state_is_not_usable_and_changes_nothing(runner):
    from jam_interfaces.msg import ValveState

    bad = ValveState(last_sequence=1, chamber_names=["seg0"], chamber_pressure=[5e3], fiber_names=["nope"],
                     fiber_pressure=[0.0])
    assert runner.on_state(bad) is False                                    # idle: a state no reader may use
    runner.execute(direction_plan(runner))
    assert runner.on_state(bad) is False and runner.tracker.phase == Phase.SETTLING
    assert runner.recorded.of("throttled")[-1].startswith("closed loop: ignoring a valve_state: StateError")


def test_a_replan_without_measured_tips_reports_the_target_approximate(runner):
    runner.execute(runner.planner.pose("", SimpleNamespace(position=SimpleNamespace(x=0.0, y=0.0, z=0.01),
                                                           orientation=None)))
    runner.tracker.replans_left = 1
    runner.replan()
    assert runner.tracker.replans_left == 0 and len(runner.recorded.of("send")) == 1


def test_measured_tips_are_filtered_per_chain_and_refused_ones_counted():
    from jam_model.model_error import TipRejection

    tips = MeasuredTips("jam_base", 2, timeout=0.2)
    assert tips.add(0, 10.0, "world", (0, 0, 0.1), (0, 0, 0, 1), 10.0) is TipRejection.WRONG_FRAME
    assert tips.add(0, 10.0, "jam_base", (math.nan, 0, 0.1), (0, 0, 0, 1), 10.0) is TipRejection.NOT_FINITE
    assert tips.rejections.total == 2 and tips.filters[0].newest is None and tips.age_text(10.0) == "none"
    for k in range(10):
        assert tips.add(0, 10.0 + 0.01 * k, "jam_base", (0.01, 0.0, 0.2), (0, 0, 0, 1), 10.1) is None
    observation, status = tips.observation([0], 10.1)
    assert status is TipStatus.FRESH and observation.points == pytest.approx(np.array([[0.01, 0.0, 0.2]]))
    assert tips.observation([0, 1], 10.1) == (None, TipStatus.NONE)          # the worst chain's: none yet
    assert tips.observation([0], 11.0)[1] is TipStatus.STALE
    tips.set_timeout(5.0)
    assert tips.observation([0], 11.0)[1] is TipStatus.FRESH
    tips.reset(12.0)                          # a command changed the pose: samples count from 12 s on
    assert tips.observation([0], 11.0)[1] is TipStatus.NONE


def test_messages_carry_the_plan_and_the_trackers_numbers():
    plan = ScenePlan(Status.APPROXIMATE, fibers={"seg0/f0": True, "seg0/f1": False}, chambers={"seg0": 5e3},
                     vacuum_pressure=-20e3, chain_tips=[np.eye(4)], chain_indices=[0], position_error=2e-3,
                     message="m", fiber_vacuum={"seg0/f0": -15e3}, slip_usage=0.5)
    cmd = messages.command_message(plan, 4, "src", "jam_base", None)
    assert (cmd.sequence, list(cmd.fiber_jammed), list(cmd.fiber_vacuum)) == (4, [True, False], [-15e3, 0.0])
    assert messages.command_message(ScenePlan(Status.INVALID), 4, "src", "jam_base", None).sequence == 0
    msg = messages.plan_message(plan, cmd, "jam_base", None, 3, "kinematic")
    assert (msg.status, msg.position_error, msg.targets_dropped, msg.slip_usage) == (1, 2e-3, 3, 0.5)
    assert msg.predicted_tip.orientation.w == 1.0 and len(msg.predicted_chain_tips) == 1
    tracker = ExecutionTracker(ExecutionConfig(pressure_max=15e3))
    feedback = messages.feedback_message(tracker)
    assert feedback.phase == "idle" and math.isnan(feedback.predicted_error) and feedback.tip_status == 0
    tracker.phase, tracker.last_error = Phase.HOLDING, 1e-4
    assert messages.feedback_message(tracker).predicted_error == 1e-4
    blind = messages.feedback_message(tracker, blind=True)
    assert blind.phase == "holding blind" and math.isnan(blind.predicted_error)
    values = dict(messages.diagnostic_values(tracker, 2, None, "none", 0))
    assert values["phase"] == "holding" and values["targets_dropped"] == "2" and values["driver_command_timeout_s"] \
        == "None"


# ------------------------------------------------------------------ jam-timing plans
def timed_runner(runner):
    runner.planner.configure(jam_timing=True, jam_timeout=0.5)
    runner.step_dwell = 0.0                   # (the dwell after a jam: tests/unit/test_sequence.py)
    return runner


def timed_plan(runner, azimuth_deg=33.0, bend_deg=50.0):
    from jam_controller.solver.jam_timing import target_vector

    v = target_vector(math.radians(bend_deg), math.radians(azimuth_deg))
    return runner.planner.direction("", SimpleNamespace(x=v[0], y=v[1], z=v[2]))


def valve_state(sequence, fibers_jammed, chamber):
    from jam_interfaces.msg import ValveState
    from jam_model.channels import fiber_channel

    names = [fiber_channel("seg0", j) for j in range(8)]
    return ValveState(last_sequence=sequence, chamber_names=["seg0"], chamber_pressure=[chamber], fiber_names=names,
                      fiber_pressure=[-10e3 if n in fibers_jammed else 0.0 for n in names])


def test_a_jam_timing_plan_jams_inflates_jams_and_hands_the_relocked_last_step_to_the_closed_loop(runner,
                                                                                                   monkeypatch):
    from jam_controller.planning import plan_runner

    clock = [10.0]
    monkeypatch.setattr(plan_runner.time, "monotonic", lambda: clock[0])
    plan = timed_plan(timed_runner(runner))
    assert len(plan.steps) == 2 and plan.orientation_error < plan.static_error
    f1, = plan.steps[0].jam
    f2, = plan.steps[1].jam
    p2 = plan.steps[0].chambers["seg0"]
    runner.execute(plan)
    sent = runner.recorded.of("send")
    assert not any(sent[0].fiber_jammed) and list(sent[0].chamber_pressure) == [0.0]   # from rest
    published = runner.recorded.of("plan")[0]
    assert len(published.steps) == 2 and list(published.steps[1].jam_fibers) == [f2]
    clock[0] += 0.05
    runner.on_state(valve_state(1, {f2}, 3e3))                              # a lock of a held plan: wait
    assert len(runner.recorded.of("send")) == 1
    for _ in range(10):                                                      # (the chamber pressure is filtered)
        clock[0] += 0.02
        runner.on_state(valve_state(1, set(), 50.0))
    sent = runner.recorded.of("send")[-1]
    assert [n for n, j in zip(sent.fiber_names, sent.fiber_jammed) if j] == [f1]
    assert list(sent.chamber_pressure) == [0.0] and sent.sequence == 2       # step 1 jams at rest
    clock[0] += 0.05
    runner.on_state(valve_state(2, {f1}, 0.0))                              # jammed: inflate to p2
    assert list(runner.recorded.of("send")[-1].chamber_pressure) == [p2] and runner.sequence == 3
    clock[0] += 0.05
    runner.tick()                                                            # the step's command is heartbeated
    assert runner.recorded.of("send")[-1].sequence == 3
    p_at = p2 - 60.0                                                         # the regulator settles a bit below
    for _ in range(10):
        clock[0] += 0.02
        runner.on_state(valve_state(3, {f1}, p_at))
    third = runner.recorded.of("send")[-1]
    assert third.sequence == 4 and {n for n, j in zip(third.fiber_names, third.fiber_jammed) if j} == {f1, f2}
    assert list(third.chamber_pressure) == [p2]                              # held at p2 while f2 jams
    clock[0] += 0.02
    runner.on_state(valve_state(4, {f1, f2}, p_at))
    final = runner.recorded.of("send")[-1]
    assert final.sequence == 5 and runner.steps is None and runner.locks is not None
    assert runner.tracker.phase == Phase.SETTLING and runner.tracker.planned_points is not None
    # f2 locked at p_at, not p2: the final pressure is re-solved for the target bend with that lock
    from jam_model.kinematics import segment_state

    seg = runner.scene.segments[0]
    pattern = np.array([n in (f1, f2) for n in final.fiber_names])
    st = segment_state(seg, runner.scene.ogden, pattern, final.chamber_pressure[0],
                       lock_stretch=runner.locks[0][0])
    assert st.bend_angle == pytest.approx(math.radians(50.0), abs=1e-6)
    assert final.chamber_pressure[0] != pytest.approx(plan.chambers["seg0"], abs=1e-3)


def test_a_jam_not_confirmed_in_time_fails_the_goal_and_vents(runner, monkeypatch):
    from jam_controller.planning import plan_runner

    clock = [10.0]
    monkeypatch.setattr(plan_runner.time, "monotonic", lambda: clock[0])
    runner.execute(timed_plan(timed_runner(runner)))
    runner.on_state(valve_state(1, set(), 0.0))                              # at rest: step 1 jams
    for _ in range(7):
        clock[0] += 0.1
        runner.on_state(valve_state(1, set(), 0.0))                          # the fiber never jams
    vent = runner.recorded.of("send")[-1]
    assert vent.vent and runner.tracker.phase == Phase.FAILED
    code, text = runner.recorded.of("ended")[-1]
    assert code == 4 and "jam not confirmed within 0.5 s" in text          # ReachTarget FAILED
    assert runner.recorded.of("state")[-1].event == Event.FAILED
    clock[0] += 0.2
    n = len(runner.recorded.of("send"))
    runner.tick()
    assert len(runner.recorded.of("send")) == n                              # nothing held any more
