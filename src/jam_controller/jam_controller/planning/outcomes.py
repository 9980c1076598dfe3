"""The execution policy's phases and outcomes as the wire's codes (pure: no rclpy, no messages).

The enums carry the constants of jam_interfaces' ExecutionState and ReachTarget (same values, checked
against the messages by tests/unit/test_planning_outcomes.py), so that a node turns a decision of
:mod:`jam_controller.execution` into a message field by ``int()``, and a client reads it back by name.
"""

from __future__ import annotations

import enum

from ..execution import Outcome, Phase
from ..plan_status import Status
from ..tip_feedback import TipStatus

__all__ = ["GoalOutcome", "StateOutcome", "TipCode", "WirePhase", "goal_outcome", "outcome_name", "phase_text",
           "refused_outcome", "tip_code", "wire_phase"]


class WirePhase(enum.IntEnum):
    """ExecutionState's phase constants."""

    IDLE = 0
    SETTLING = 1
    HOLDING = 2
    HOLDING_BLIND = 3
    FAILED = 4
    STOPPED = 5


class GoalOutcome(enum.IntEnum):
    """ReachTarget.Result's outcome constants."""

    REACHED = 0
    HELD_APPROXIMATE = 1
    UNREACHABLE = 2
    INVALID = 3
    FAILED = 4
    CANCELED = 5
    PREEMPTED = 6
    DRY_RUN = 7


class StateOutcome(enum.IntEnum):
    """ExecutionState's OUTCOME_* constants: the goal outcomes a followed plan can have, and none yet."""

    REACHED = GoalOutcome.REACHED
    HELD_APPROXIMATE = GoalOutcome.HELD_APPROXIMATE
    FAILED = GoalOutcome.FAILED
    CANCELED = GoalOutcome.CANCELED
    NONE = 255


class TipCode(enum.IntEnum):
    """ReachTarget.Feedback's TIP_* constants."""

    NONE = 0
    FRESH = 1
    STALE = 2


_PHASES = {Phase.IDLE: WirePhase.IDLE, Phase.SETTLING: WirePhase.SETTLING, Phase.HOLDING: WirePhase.HOLDING,
           Phase.FAILED: WirePhase.FAILED, Phase.STOPPED: WirePhase.STOPPED}
_HELD = {Outcome.ACHIEVABLE: GoalOutcome.HELD_APPROXIMATE, Outcome.OPEN_LOOP: GoalOutcome.HELD_APPROXIMATE,
         Outcome.ON_MODEL: GoalOutcome.HELD_APPROXIMATE, Outcome.FAILED: GoalOutcome.FAILED,
         Outcome.STOPPED: GoalOutcome.CANCELED, Outcome.RELEASED: GoalOutcome.CANCELED}


def wire_phase(phase: Phase, blind: bool = False) -> WirePhase:
    """The wire's phase of a tracker phase; ``blind``: the hold has had no valve_state for its timeout."""
    return WirePhase.HOLDING_BLIND if blind and phase == Phase.HOLDING else _PHASES[phase]


def phase_text(phase: WirePhase) -> str:
    """The phase as the action's feedback names it: settling, holding, holding blind, ..."""
    return phase.name.lower().replace("_", " ")


def goal_outcome(outcome: Outcome, plan_status: Status) -> GoalOutcome:
    """How a followed plan ended, for the reach_target result: a plan REACHED that was itself only
    APPROXIMATE is held approximate."""
    if outcome == Outcome.REACHED:
        return GoalOutcome.HELD_APPROXIMATE if plan_status == Status.APPROXIMATE else GoalOutcome.REACHED
    return _HELD[outcome]


def refused_outcome(plan_status: Status, dry_run: bool) -> GoalOutcome | None:
    """The result of a goal whose plan is not executed (INVALID, UNREACHABLE, or planned only with
    ``dry_run``); None when it is executed."""
    if plan_status == Status.INVALID:
        return GoalOutcome.INVALID
    if plan_status == Status.UNREACHABLE:
        return GoalOutcome.UNREACHABLE
    return GoalOutcome.DRY_RUN if dry_run else None


def outcome_name(value: int) -> str:
    """The name of a reach_target result's outcome (its number, for a value this version does not know)."""
    try:
        return GoalOutcome(value).name
    except ValueError:
        return str(value)


def tip_code(status: TipStatus) -> TipCode:
    return TipCode[status.name]
