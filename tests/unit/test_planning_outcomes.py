"""The execution policy's phases and outcomes as the wire's codes (jam_controller.planning.outcomes):
the enums are the messages' constants, and each mapping is the documented one."""

from __future__ import annotations

import pytest

from jam_controller.execution import Outcome, Phase
from jam_controller.plan_status import Status
from jam_controller.planning.outcomes import (GoalOutcome, StateOutcome, TipCode, WirePhase, goal_outcome,
                                              phase_text, refused_outcome, tip_code, wire_phase)
from jam_controller.tip_feedback import TipStatus


def constants(cls, prefix="", skip=()):
    return {n[len(prefix):]: getattr(cls, n) for n in dir(cls) if n.isupper() and n.startswith(prefix)
            and not any(n.startswith(s) for s in skip) and isinstance(getattr(cls, n), int)}


def test_the_enums_are_the_messages_constants():
    from jam_interfaces.action import ReachTarget
    from jam_interfaces.msg import ExecutionState

    assert {e.name: int(e) for e in WirePhase} == constants(ExecutionState, skip=("EVENT_", "OUTCOME_"))
    assert {e.name: int(e) for e in StateOutcome} == constants(ExecutionState, "OUTCOME_")
    assert {e.name: int(e) for e in GoalOutcome} == constants(ReachTarget.Result)
    assert {e.name: int(e) for e in TipCode} == constants(ReachTarget.Feedback, "TIP_")


@pytest.mark.parametrize("phase, blind, wire", [
    (Phase.IDLE, False, WirePhase.IDLE), (Phase.SETTLING, False, WirePhase.SETTLING),
    (Phase.HOLDING, False, WirePhase.HOLDING), (Phase.HOLDING, True, WirePhase.HOLDING_BLIND),
    (Phase.SETTLING, True, WirePhase.SETTLING), (Phase.FAILED, False, WirePhase.FAILED),
    (Phase.STOPPED, False, WirePhase.STOPPED)])
def test_wire_phase(phase, blind, wire):
    assert wire_phase(phase, blind) is wire


def test_phase_texts_are_the_feedbacks_words():
    assert [phase_text(p) for p in WirePhase] == ["idle", "settling", "holding", "holding blind", "failed", "stopped"]
    assert all(phase_text(wire_phase(p)) == p.value for p in Phase)      # the tracker's own names


@pytest.mark.parametrize("outcome, status, goal", [
    (Outcome.REACHED, Status.OK, GoalOutcome.REACHED), (Outcome.REACHED, Status.APPROXIMATE,
                                                         GoalOutcome.HELD_APPROXIMATE),
    (Outcome.ACHIEVABLE, Status.OK, GoalOutcome.HELD_APPROXIMATE), (Outcome.OPEN_LOOP, Status.OK,
                                                                    GoalOutcome.HELD_APPROXIMATE),
    (Outcome.ON_MODEL, Status.OK, GoalOutcome.HELD_APPROXIMATE), (Outcome.FAILED, Status.APPROXIMATE,
                                                                  GoalOutcome.FAILED),
    (Outcome.STOPPED, Status.OK, GoalOutcome.CANCELED), (Outcome.RELEASED, Status.OK, GoalOutcome.CANCELED)])
def test_goal_outcome(outcome, status, goal):
    assert goal_outcome(outcome, status) is goal
    assert StateOutcome(goal) is not StateOutcome.NONE      # every followed plan's outcome has a wire value


def test_a_goal_not_executed_has_its_outcome_at_once():
    assert refused_outcome(Status.INVALID, False) is GoalOutcome.INVALID
    assert refused_outcome(Status.UNREACHABLE, True) is GoalOutcome.UNREACHABLE
    assert refused_outcome(Status.OK, True) is GoalOutcome.DRY_RUN
    assert refused_outcome(Status.APPROXIMATE, False) is None and refused_outcome(Status.OK, False) is None


def test_tip_codes():
    assert [tip_code(s) for s in (TipStatus.NONE, TipStatus.FRESH, TipStatus.STALE)] == [TipCode.NONE, TipCode.FRESH,
                                                                                        TipCode.STALE]
