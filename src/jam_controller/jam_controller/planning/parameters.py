"""The planner node's own parameters: name, default, description (with its unit), range, and whether it
applies at run time (pure: the node declares them, with these descriptors, and routes their values).

README's planner tables list the same parameters (tests/unit/test_readme_parameters.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Callable

from ..tip_feedback import TipFeedback
from .scene_planner import DIRECTION_MODES, PlannerSettings

__all__ = ["CANCEL_ACTIONS", "PARAMETERS", "PLANNER_FIELDS", "TRACKER_FIELDS", "Parameter"]

CANCEL_ACTIONS = ("release", "vent")


@dataclass(frozen=True)
class Parameter:
    name: str
    default: Any                # a value, or scene -> value
    description: str
    live: bool = True           # applied at run time (else read-only)
    low: Any = None             # a number, or scene -> number
    high: Any = None
    integer: bool = False
    choices: tuple = ()         # the values a text parameter takes (refused otherwise, with the list)

    def value(self, field: str, scene):
        v = getattr(self, field)
        return v(scene) if callable(v) else v

    def problem(self, value) -> str | None:
        """Why ``value`` is refused beyond its type and range, or None."""
        if self.choices and value not in self.choices:
            return f"use {' or '.join(self.choices)}" if len(self.choices) == 2 else f"use one of {list(self.choices)}"
        return None

    def check(self) -> Callable[[Any], str | None] | None:
        return self.problem if self.choices else None


def _slip_policies() -> tuple:
    from jam_model.slip import SLIP_POLICIES

    return tuple(SLIP_POLICIES)


PARAMETERS = (
    Parameter("dry_run", False, "plan only: new targets publish a plan, never a valve_command (a plan already held "
              "stays held)"),
    Parameter("position_tolerance", 1e-3, "m; a pose plan within this of the target is OK, and the measured pose "
              "within this of the plan is reached", low=1e-9, high=1.0),
    Parameter("orientation_tolerance", 0.02, "rad; a direction (or weighted orientation) within this of the target "
              "is OK", low=1e-9, high=math.pi),
    Parameter("value_tolerance", 1e-3, "1; relative tolerance of stiffness and curvature targets", low=1e-12, high=1.0),
    Parameter("max_solve_time", 0.05, "s; time budget of one pose solve", low=1e-4, high=10.0),
    Parameter("direction_mode", "pointing", "pointing: a target_direction is where the tip should point (fixes bend "
              "direction and angle); azimuth: only its direction around the axis counts, at nominal_pressure "
              "(read-only)", live=False, choices=DIRECTION_MODES),
    Parameter("trim_headroom", 500.0, "Pa; plans stay within [0, pressure_max - this] so that the closed loop can trim "
              "a regulator that settles below its setpoint (default: the driver's settle_tolerance) (read-only)",
              live=False, low=0.0, high=lambda scene: 0.5 * scene.pressure_max),
    Parameter("slip_policy", "refuse", "refuse | report | off: a plan whose taut fibers would carry more than "
              "(1 - slip_margin) of their slip tension (eq 17; equilibrium scenes and per-fiber vacuum) is refused "
              "(INVALID) or reported", choices=_slip_policies()),
    Parameter("per_fiber_vacuum", False, "the board regulates one vacuum per fiber (equilibrium scenes then grade the "
              "vacuums); the simulated board has one supply (read-only)", live=False),
    Parameter("closed_loop", True, "trim chamber pressures until the model's measured pose matches the plan, and "
              "again while it is held"),
    Parameter("execution_timeout", 5.0, "s; give up reaching a plan (reported) after this", low=0.1, high=600.0),
    Parameter("settle_time", 0.3, "s; wait this long after a command before judging or trimming", low=0.0, high=60.0),
    Parameter("heartbeat_period", 0.0, "s; resend the held command this often to feed the driver's watchdog. 0: a "
              "tenth of the command_timeout the driver reports in valve_state (0.1 s until one is known); a period "
              "longer than half the driver's timeout is refused", low=0.0, high=60.0),
    Parameter("tip_feedback", "model", "model | measured: what settling and holding judge, the model's pose from the "
              "measured pressures (model) or the tip measured on tip_pose_measured (measured; pose re-plans with the "
              "model's Ogden unit fitted to the measured tips)", choices=tuple(f.value for f in TipFeedback)),
    Parameter("tip_timeout", 0.2, "s; a measured tip whose newest sample is older than this is stale: the hold goes "
              "on the model and says so", low=0.01, high=10.0),
    Parameter("max_replans", 1, "1; re-plans of a pose target with the model corrected by measured tips before it is "
              "reported approximate (tip_feedback measured)", low=0, high=10, integer=True),
    Parameter("target_chain", lambda scene: scene.chains[0].name if scene.chains else "",
              "chain that direction and pose targets move (default: the first)", live=False),
    Parameter("jam_timing", False, "plan direction targets of one-segment chains (direction_mode pointing) as "
              "sequences that jam fibers mid-inflation when that is strictly better than the static pattern; each "
              "step waits for its jam (vacuum past jam_threshold) for at most jam_timeout"),
    Parameter("jam_timeout", 2.0, "s; a jam-timing step whose jam (or inflation) is not confirmed within this ends "
              "the goal FAILED and the planner vents every channel", low=0.01, high=60.0),
    Parameter("cancel_action", "release", "what canceling a reach_target goal does to the plan: release (end the "
              "heartbeat; the driver vents after its command_timeout) or vent (stop: vent every channel at once) "
              "(read-only)", live=False, choices=CANCEL_ACTIONS),
)

#: parameters that are PlannerSettings fields (same names)
PLANNER_FIELDS = frozenset(f.name for f in fields(PlannerSettings))
#: parameter -> the ExecutionConfig field it sets (tip_feedback and heartbeat_period are converted first)
TRACKER_FIELDS = {"position_tolerance": "position_tolerance", "closed_loop": "closed_loop",
                  "execution_timeout": "timeout", "settle_time": "settle_time", "tip_timeout": "tip_timeout",
                  "tip_feedback": "tip_feedback", "heartbeat_period": "heartbeat_period"}
