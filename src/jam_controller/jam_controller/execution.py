"""The planner's execution policy: follow a plan, hold it, let it go (pure: no rclpy, no messages).

Phases (docs/planner.md, "Execution"):

- IDLE: nothing to hold (start-up, or after ``release``).
- SETTLING: a command was sent; wait until the board acknowledges it (``last_sequence``) and
  the measured pressures had ``settle_time``; trim the chamber setpoints by the remaining
  pressure error until the pose the model predicts from the *filtered measured* pressures is
  within ``position_tolerance`` of the plan.
- HOLDING: reached (or, for plans without a pose to check, acknowledged). The command is kept
  alive by a heartbeat well inside the driver's watchdog, and the closed loop keeps judging:
  a pose that drifts out of a hysteresis band (a leak, a drifting regulator) is trimmed again.
- FAILED: the plan cannot be followed (vented, by the driver or by the board itself, a stuck
  valve, a sensor out of range, never acknowledged, pressure not reached). The heartbeat stops,
  so the driver's watchdog vents.
- STOPPED: the user stopped (the node sends a vent command); nothing is held.

With ``tip_feedback`` MEASURED (:mod:`jam_controller.tip_feedback`) settling and holding judge the
filtered measured tip instead of the model's pose; trims move the setpoints by the model's
Jacobian applied to the measured error; when trims cannot remove it the node is asked to re-plan
(``TrackerUpdate.replan``) before the target is reported approximate; without a fresh tip the
hold goes on the model (the pressures where the measured tip was last on the plan), never on a
stale pose.

The heartbeat resends the current command with its *own* sequence number: one sequence is one
setpoint change, a board acknowledges it once, and a driver can tell a heartbeat (same sequence,
same content: only its watchdog is fed) from a new command. The same resend covers a command
published before the board's subscription matched.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, replace
from typing import Callable, Mapping, Sequence

import numpy as np

from .faults import VENT_CODES, Fault, FaultCode, Level
from .tip_feedback import TipFeedback, TipObservation, TipStatus, jacobian, tip_step

__all__ = ["Event", "ExecutionConfig", "ExecutionTracker", "Outcome", "Phase", "TrackerUpdate", "heartbeat_problem"]

_SENSITIVITY_STEP = 50.0   # Pa: finite-difference step of the pose's sensitivity to one chamber pressure
_NOISE_ALPHA = 0.02        # 1: smoothing of the noise-variance estimate (about 50 samples)
# 1: a measured-tip trim that leaves more than this fraction of the error (beyond the noise) has
# stalled: the pattern cannot remove it (an approximate Jacobian removes ~80 % per trim when it can).
_STALL_RATIO = 0.7


class Phase(enum.Enum):
    IDLE = "idle"
    SETTLING = "settling"
    HOLDING = "holding"
    FAILED = "failed"
    STOPPED = "stopped"


ACTIVE = (Phase.SETTLING, Phase.HOLDING)   # phases in which the command is kept alive


class Event(enum.IntEnum):
    """What a report tells (the EVENT_* constants of jam_interfaces/ExecutionState, same values)."""

    STARTED = 0
    TRIM = 1
    REACHED = 2
    ACHIEVABLE = 3
    OPEN_LOOP = 4
    ON_MODEL = 5
    FAILED = 6
    FAILED_VENTED = 7
    FAILED_FAULT = 8
    STOPPED = 9
    RELEASED = 10
    BLIND = 11
    STATES_BACK = 12
    COMMAND_LOST = 13
    FOREIGN_OWNER = 14
    FIBERS_OFF_PLAN = 15
    LIMITED = 16
    TIP_NOTE = 17
    TIPS_MISSING = 18
    TIPS_BACK = 19
    REPLANNING = 20
    REPLANNED = 21
    REPLAN_REFUSED = 22
    CONFLICT = 23


class Outcome(enum.Enum):
    """How following a plan ended (the reach_target action's result maps from it)."""

    REACHED = "reached"            # the measured pose (or the applied command) matches the plan: held
    ACHIEVABLE = "achievable"      # held, but a setpoint is at pressure_max and the pose is off the plan
    OPEN_LOOP = "open loop"        # held with closed_loop off, the pose off the plan by more than the tolerance
    ON_MODEL = "on the model"      # held on the model's pose: tip_feedback measured, and no fresh tip came
    FAILED = "failed"              # not followed any more
    STOPPED = "stopped"            # vented on request
    RELEASED = "released"          # let go on request


@dataclass(frozen=True)
class ExecutionConfig:
    """What the policy is told; every field can change at run time (``ExecutionTracker.configure``)."""

    pressure_max: float                    # Pa gauge: trims are capped at the board's safe maximum
    position_tolerance: float = 1e-3       # m: a pose within this of the plan is reached
    settle_time: float = 0.3               # s: wait this long after a (trimmed) command before judging
    timeout: float = 5.0                   # s: give up reaching the plan after this
    max_trims: int = 5                     # trims while settling (the hold trims as often as needed)
    heartbeat_period: float = 0.1          # s: resend the current command this often (auto_heartbeat_period)
    closed_loop: bool = True               # trim; False: send the plan once and report what it gives
    hold_band: float = 0.5                 # 1: while holding, trim when the error exceeds this x tolerance
    filter_time: float = 0.05              # s: time constant of the measured-pressure filter while settling
    hold_filter_time: float = 0.2          # s: the same while holding (drift is slow; noise must not trim)
    tip_feedback: TipFeedback = TipFeedback.MODEL   # what settling and holding judge
    tip_timeout: float = 0.2               # s: a measured tip older than this is stale (the node's TipFilter)
    max_tip_change: float = 3000.0         # Pa: largest setpoint change of one measured-tip trim


# The automatic heartbeat is this many times faster than the driver's watchdog. The driver reads
# valve_command best effort (jam_model/qos.py COMMAND_SUB): each heartbeat arrives or is lost on its
# own, so a vent needs this many losses in a row (1e-10 at 10 % packet loss). A third of the timeout
# (the first choice) vented held plans under 10 % loss: 3 losses in a row happen every few minutes.
HEARTBEATS_PER_TIMEOUT = 10


def auto_heartbeat_period(command_timeout: float | None) -> float:
    """s: the heartbeat period for a driver's watchdog (1 s when it is not known yet)."""
    known = command_timeout is not None and math.isfinite(command_timeout) and command_timeout > 0
    timeout = command_timeout if known else 1.0
    return timeout / HEARTBEATS_PER_TIMEOUT


def heartbeat_problem(heartbeat_period: float, command_timeout: float | None) -> str | None:
    """Why a heartbeat period does not fit a driver's watchdog (None: it fits).

    A heartbeat must fit twice into the timeout, so that one lost or late message does not vent.
    """
    if not math.isfinite(heartbeat_period) or heartbeat_period <= 0.0:
        return f"heartbeat period must be a finite number > 0 s, got {heartbeat_period!r}"
    if command_timeout is not None and command_timeout > 0 and heartbeat_period > command_timeout / 2:
        return (f"heartbeat period {heartbeat_period:g} s is slower than half the driver's command_timeout "
                f"{command_timeout:g} s ({heartbeat_period - command_timeout / 2:.3g} s too slow): one lost "
                f"heartbeat would vent the held plan")
    return None


def _points(tips) -> np.ndarray:
    arr = np.asarray(tips, dtype=float)
    if arr.shape == (4, 4):
        arr = arr[None]
    return arr[..., :3, 3]


@dataclass
class TrackerUpdate:
    """What the node must do after one event. ``report`` is a line for ``execution_status``
    (only on a change worth telling); ``new_setpoints`` a trimmed command to send with a new
    sequence; ``heartbeat`` asks to resend the current command as it is."""

    phase: Phase
    report: str | None = None
    new_setpoints: dict[str, float] | None = None   # Pa gauge
    heartbeat: bool = False
    blind: bool = False                   # the hold just went blind (no valve_state for ``timeout``)
    pose_error: float | None = None                 # m, predicted-from-filtered-measured vs plan
    pose_error_std: float | None = None             # m, its standard deviation from the sensor noise
    outcome: Outcome | None = None                  # set once, when following the plan ends or it is held
    measured_error: float | None = None             # m, filtered measured tip vs plan (None: no fresh tip)
    replan: bool = False                            # tip_feedback measured: trims cannot remove the error
    event: Event | None = None                      # what ``report`` tells (set with every report)
    faults: tuple[Fault, ...] = ()                  # the faults a failure is due to (FAILED_VENTED, FAILED_FAULT)

    def __post_init__(self) -> None:
        if self.event is None and self.outcome is not None:
            self.event = _OUTCOME_EVENTS[self.outcome]


_OUTCOME_EVENTS = {Outcome.REACHED: Event.REACHED, Outcome.ACHIEVABLE: Event.ACHIEVABLE,
                   Outcome.OPEN_LOOP: Event.OPEN_LOOP, Outcome.ON_MODEL: Event.ON_MODEL, Outcome.FAILED: Event.FAILED,
                   Outcome.STOPPED: Event.STOPPED, Outcome.RELEASED: Event.RELEASED}


@dataclass
class _Filter:
    """Exponential smoothing of one measured pressure, with the sensor noise's variance alongside.

    The noise is estimated from consecutive raw samples (var(x_k - x_{k-1}) = 2 sigma^2 for white
    noise), and only once the pressure has settled: a rising pressure is not noise.
    """

    value: float
    last_raw: float = math.nan
    noise_variance: float = math.nan   # Pa^2, of one raw sample
    samples: int = 1

    def add(self, x: float, alpha: float, settled: bool) -> None:
        # The plain mean until there are 1/alpha samples: an exponential filter started at its first
        # (noisy) sample would carry that sample's noise for several time constants.
        self.samples += 1
        self.value += max(alpha, 1.0 / self.samples) * (x - self.value)
        if settled and math.isfinite(self.last_raw):
            half_square = 0.5 * (x - self.last_raw) ** 2
            self.noise_variance = half_square if math.isnan(self.noise_variance) else \
                self.noise_variance + _NOISE_ALPHA * (half_square - self.noise_variance)
        self.last_raw = x

    def std_of_value(self, alpha: float) -> float:
        """Std of the smoothed value: noise std x sqrt(alpha / (2 - alpha)) for white noise."""
        variance = 0.0 if math.isnan(self.noise_variance) else self.noise_variance
        return math.sqrt(variance * alpha / (2.0 - alpha))


Predict = Callable[[Mapping[str, float]], np.ndarray]


@dataclass
class ExecutionTracker:
    """Follows one plan at a time; the node feeds it events and carries out what it returns."""

    config: ExecutionConfig
    phase: Phase = Phase.IDLE
    sequence: int = 0
    planned_pressures: dict[str, float] = field(default_factory=dict)
    setpoints: dict[str, float] = field(default_factory=dict)
    planned_points: np.ndarray | None = None   # (k, 3) m: every planned chain tip
    target_points: np.ndarray | None = None    # (k, 3) m: the pose target (the measured tip's goal), if given
    started: float = 0.0
    trims: int = 0                             # while settling
    hold_trims: int = 0                        # while holding
    held_since: float | None = None
    limited: bool = False                      # a setpoint is at pressure_max and cannot be trimmed further
    last_error: float | None = None            # m, the latest judged pose error (filtered)
    last_error_std: float | None = None        # m, its std when last reported
    last_measured_error: float | None = None   # m, the latest filtered measured tip vs the plan (None: no fresh tip)
    tip_status: TipStatus = TipStatus.NONE     # of the latest state's tip observation
    replans: int = 0                           # re-plans made for the current target
    replans_left: int = 0                      # re-plans the current plan may still ask for
    model_reference: np.ndarray | None = None  # (k, 3) m: the model's tips where the measured tip was on the plan
    reference_pressures: dict[str, float] | None = None   # Pa: the filtered pressures there
    _filters: dict[str, _Filter] = field(default_factory=dict)
    _changed: float = 0.0
    _sent: float = 0.0
    _last_state: float | None = None
    _out_of_band_since: float | None = None
    _blind_reported: bool = False
    _vent_pending: tuple | None = None    # (vent command sequence, s sent): resent until a state shows it
    _fibers_reported: bool = False
    _owner_reported: str | None = None    # the foreign owner last reported while settling
    _on_model_reported: bool = False
    _previous_measured: float | None = None
    _measured_reported: bool = False      # tip_feedback model: the measured tip of the hold was told once

    # ------------------------------------------------------------------ commands from the node
    def configure(self, **changes) -> None:
        self.config = replace(self.config, **changes)

    def start(self, sequence: int, pressures: Mapping[str, float], planned_tips, now: float, *,
              replans_done: int = 0, replans_left: int = 0, target_points=None) -> None:
        """A new plan was sent with ``sequence``. planned_tips: one (4, 4) tip or a sequence of them
        (one per chain planned); None or empty for plans with no pose to check (fiber, membrane),
        which are held once the board acknowledges them. ``replans_done``: re-plans already made for
        this target (this plan is one of them when > 0); ``replans_left``: how many more it may ask for.
        ``target_points`` ((k, 3) m, pose targets): what the measured tip is judged against (default: the
        planned tips; an approximate plan's tips are off the target, a measured tip need not be)."""
        self.phase = Phase.SETTLING
        self.sequence = sequence
        self.planned_pressures = dict(pressures)
        self.setpoints = dict(pressures)
        self.planned_points = _points(planned_tips) if planned_tips is not None and len(planned_tips) else None
        self.target_points = None if target_points is None or self.planned_points is None else \
            np.asarray(target_points, dtype=float).reshape(self.planned_points.shape)
        self.started = now
        self.trims = self.hold_trims = 0
        self.held_since = None
        self.limited = False
        self.last_error = None
        self.last_measured_error = None
        self.replans, self.replans_left = replans_done, replans_left
        self.model_reference = self.reference_pressures = None
        self._on_model_reported = False
        self._previous_measured = None
        self._measured_reported = False
        self._filters = {}
        self._changed = self._sent = now
        self._last_state = None
        self._out_of_band_since = None
        self._owner_reported = None

    def filtered_pressures(self) -> dict[str, float]:
        """Pa gauge: the filtered measured pressures of the planned chambers."""
        return {n: f.value for n, f in self._filters.items()}

    def observe(self, now: float, measured: Mapping[str, float]) -> dict[str, float]:
        """A state while a jam-timing step runs (:mod:`jam_controller.sequence` decides): the pressures
        are filtered and the state counts as heard; nothing is judged or trimmed. Returns the
        filtered pressures (Pa gauge)."""
        if self.phase in ACTIVE:
            self._smooth(now, measured)
            self._last_state = now
        return self.filtered_pressures()

    def fail_step(self, message: str) -> TrackerUpdate:
        """A jam-timing step failed (its jam not confirmed in time): FAILED; the node vents every channel."""
        self.phase = Phase.FAILED
        return TrackerUpdate(Phase.FAILED, f"failed: {message}; every channel vented", outcome=Outcome.FAILED,
                             event=Event.FAILED)

    def retarget(self, sequence: int, now: float) -> None:
        """A trimmed command with this sequence was sent."""
        self.sequence = sequence
        self._changed = self._sent = now
        self._out_of_band_since = None

    def stop(self, vent_sequence: int | None = None, now: float | None = None) -> TrackerUpdate:
        """The user stops: the node vents; nothing is held any more. With ``vent_sequence`` (the vent
        command the node sent at ``now``), :meth:`tick` asks for it again every heartbeat period until a
        state shows the board vented with that sequence, for at most ``timeout``: the driver reads
        commands best effort, and a vent lost on a lossy link would otherwise wait for the watchdog."""
        was = self.phase
        self.phase = Phase.STOPPED
        self._vent_pending = (vent_sequence, now) if vent_sequence is not None and now is not None else None
        if self._vent_pending is not None:
            self._sent = now
        what = f" (was {was.value}, command {self.sequence})" if was in ACTIVE else ""
        return TrackerUpdate(Phase.STOPPED, f"stopped: every channel vented on request{what}", outcome=Outcome.STOPPED)

    @property
    def vent_pending(self) -> bool:
        """A stop's vent command is still resent (no state has shown it applied)."""
        return self.phase == Phase.STOPPED and self._vent_pending is not None

    def vent_seen(self, last_sequence: int, vented: bool) -> None:
        """A state while stopped: once it shows the board vented on the stop's command, no more resends."""
        if self.vent_pending and vented and last_sequence == self._vent_pending[0]:
            self._vent_pending = None

    def release(self) -> TrackerUpdate:
        """The user lets go: the heartbeat ends and the driver's watchdog vents after its timeout."""
        was = self.phase
        if was not in ACTIVE:
            return TrackerUpdate(was, f"released: nothing was held (phase {was.value})", event=Event.RELEASED)
        self.phase = Phase.IDLE
        return TrackerUpdate(Phase.IDLE, f"released: command {self.sequence} no longer held; the driver "
                                         f"vents when its command_timeout runs out", outcome=Outcome.RELEASED)

    @property
    def blind(self) -> bool:
        """Holding, and the hold was reported blind (no valve_state for ``timeout``) with no state since."""
        return self.phase == Phase.HOLDING and self._blind_reported

    def health(self, now: float) -> tuple[Level, str]:
        """(level, why) for diagnostics: ERROR when the plan failed, WARN while holding blind (no
        valve_state for execution_timeout) or limited by the pressure, else OK."""
        silent = now - (self._last_state if self._last_state is not None else self.started)
        if self.phase == Phase.FAILED:
            return Level.ERROR, "the plan failed (see execution_status); nothing is held"
        if self.phase in ACTIVE and silent > self.config.timeout:
            return Level.WARN, f"blind: no valve_state for {silent:.1f} s while command {self.sequence} is held"
        if self.phase == Phase.HOLDING and self.config.tip_feedback is TipFeedback.MEASURED and \
                self.tip_status is not TipStatus.FRESH:
            return Level.WARN, f"holding on the model: no fresh tip measurement ({self.tip_status.value})"
        if self.phase == Phase.HOLDING and self.limited:
            return Level.WARN, "held within the achievable: a setpoint is at pressure_max"
        return Level.OK, f"{self.phase.value}" + (f", command {self.sequence}" if self.phase in ACTIVE else "")

    # ------------------------------------------------------------------ events
    def tick(self, now: float) -> TrackerUpdate:
        """The heartbeat clock (called by a timer, whether or not states arrive)."""
        if self.phase == Phase.STOPPED and self._vent_pending is not None:
            if now - self._vent_pending[1] > self.config.timeout:
                self._vent_pending = None       # no state acknowledged it: no driver listens (it vents at start)
                return TrackerUpdate(self.phase)
            resend = now - self._sent >= self.config.heartbeat_period
            if resend:
                self._sent = now
            return TrackerUpdate(self.phase, heartbeat=resend)
        if self.phase not in ACTIVE:
            return TrackerUpdate(self.phase)
        if self.phase == Phase.SETTLING and now - self.started > self.config.timeout and \
                (self._last_state is None or now - self._last_state > self.config.timeout):
            return self._fail(f"no valve_state for {self.config.timeout:g} s: is the valve driver running?")
        heartbeat = now - self._sent >= self.config.heartbeat_period
        if heartbeat:
            self._sent = now
        report, blind = None, False
        silent = now - (self._last_state if self._last_state is not None else self.started)
        if self.phase == Phase.HOLDING and silent > self.config.timeout and not self._blind_reported:
            # The driver may have died: keep the heartbeat, so that a driver that returns gets the plan.
            self._blind_reported = blind = True
            report = (f"holding blind: no valve_state for {silent:.1f} s; still sending command "
                      f"{self.sequence} for a driver that returns")
        return TrackerUpdate(self.phase, report, heartbeat=heartbeat, blind=blind,
                             event=Event.BLIND if blind else None)

    def update(self, *, now: float, last_sequence: int, vented: bool, faults: Sequence[Fault],
               measured: Mapping[str, float], predict: Predict, fibers_off_plan: Sequence[str] = (),
               tip: TipObservation | None = None, tip_status: TipStatus = TipStatus.NONE,
               foreign_owner: str | None = None) -> TrackerUpdate:
        """One measured state (see :meth:`_judge_state`); after a blind spell, the first state that
        acknowledges the held command also says that the states are back (the latched
        execution_status would otherwise keep saying "holding blind")."""
        was_blind = self._blind_reported and self._last_state is not None and self.phase == Phase.HOLDING
        silent = now - self._last_state if self._last_state is not None else 0.0
        self.tip_status = tip_status if tip is not None or tip_status is not TipStatus.FRESH else TipStatus.NONE
        result = self._judge_state(now=now, last_sequence=last_sequence, vented=vented, faults=faults,
                                   measured=measured, predict=predict, fibers_off_plan=fibers_off_plan,
                                   tip=tip if self.tip_status is TipStatus.FRESH else None,
                                   foreign_owner=foreign_owner)
        if was_blind and result.report is None and result.phase == Phase.HOLDING and last_sequence == self.sequence:
            result.report = f"holding: valve_state back after {silent:.1f} s; command {self.sequence} acknowledged"
            result.event = Event.STATES_BACK
        return result

    def _judge_state(self, *, now: float, last_sequence: int, vented: bool, faults: Sequence[Fault],
                     measured: Mapping[str, float], predict: Predict, fibers_off_plan: Sequence[str] = (),
                     tip: TipObservation | None = None, foreign_owner: str | None = None) -> TrackerUpdate:
        """One measured state. ``predict(chamber_pressures)`` gives the model's tip(s) for the
        measured fiber state and the given chamber pressures (Pa gauge), in the order of the
        planned tips; it is called only when needed. ``fibers_off_plan``: the fibers whose measured
        state (jammed or not) is not the plan's; no pose is judged (nor trimmed) until there are none.
        ``tip``: the filtered measured tips of the planned chains when fresh (None otherwise)."""
        if self.phase not in ACTIVE:
            self.vent_seen(last_sequence, vented)
            return TrackerUpdate(self.phase)
        alpha = self._smooth(now, measured)
        self._last_state = now
        self._blind_reported = False
        if last_sequence != self.sequence:
            if self.phase == Phase.HOLDING:
                # The board lost the held command (a restarted driver) or another client commanded it:
                # the heartbeat re-sends it; judge it again from the start.
                self.phase = Phase.SETTLING
                self.started = self._changed = now
                self.trims = 0
                return TrackerUpdate(self.phase, f"settling: the board reports command {last_sequence}, not the "
                                                 f"held {self.sequence}; re-sending it", event=Event.COMMAND_LOST)
            held_by = f": the board is commanded by {foreign_owner!r}" if foreign_owner else ""
            if now - self.started > self.config.timeout:
                return self._fail(f"the board did not apply command {self.sequence} within "
                                  f"{self.config.timeout:g} s{held_by}")
            if foreign_owner and self._owner_reported != foreign_owner:
                # Another source holds the board: the driver refuses this one until that source's
                # heartbeat ends (a restarted planner's predecessor) or it releases.
                self._owner_reported = foreign_owner
                return TrackerUpdate(self.phase, f"settling: the board is commanded by {foreign_owner!r}; command "
                                                 f"{self.sequence} is refused until it stops or releases",
                                     event=Event.FOREIGN_OWNER)
            return TrackerUpdate(self.phase)
        if vented:
            why = tuple(f for f in faults if f.code in VENT_CODES)
            return self._fail("the board is vented (fail-safe): " + ("; ".join(why) or "vented"),
                              event=Event.FAILED_VENTED, faults=why)
        # A leak can be trimmed against; a stuck valve cannot, nor can a pressure read by a sensor out of range.
        hard = [f for f in faults if f.code in (FaultCode.STUCK, FaultCode.SENSOR)]
        if hard:
            return self._fail(f"{'valve' if hard[0].code == FaultCode.STUCK else 'sensor'} fault: {hard[0]}",
                              event=Event.FAILED_FAULT, faults=(hard[0],))
        if fibers_off_plan:
            # A sleeve still evacuating (or venting) changes the pattern: a pressure trim cannot make
            # up for it, and a pose judged now would be judged on the wrong pattern.
            self._changed = max(self._changed, now)   # a fiber switching is a change: settle_time after it
            names = ", ".join(sorted(fibers_off_plan))
            if self.phase == Phase.SETTLING and now - self.started > self.config.timeout:
                return self._fail(f"fibers not as planned after {self.config.timeout:g} s: {names}")
            if self.phase == Phase.HOLDING and not self._fibers_reported:
                self._fibers_reported = True
                return TrackerUpdate(self.phase, f"holding: measured fibers differ from the plan: {names} "
                                                 f"(a sleeve leak or a stuck valve?)", event=Event.FIBERS_OFF_PLAN)
            return TrackerUpdate(self.phase)
        self._fibers_reported = False
        if self.planned_points is None:
            if self.phase == Phase.SETTLING:
                return self._hold(now, f"reached: command {self.sequence} applied (open loop: no pose to check)",
                                  outcome=Outcome.REACHED)
            return TrackerUpdate(self.phase)
        settled = now - self._changed >= self.config.settle_time
        if not settled:
            return TrackerUpdate(self.phase)
        filtered = {n: f.value for n, f in self._filters.items()}
        error = self._error(predict, filtered)
        self.last_error = error
        self.last_measured_error = None if tip is None else \
            float(np.max(np.linalg.norm(tip.points - self._tip_goal_points, axis=-1)))
        if self.config.tip_feedback is TipFeedback.MEASURED:
            if tip is None:
                return self._judge_on_model(now, predict, filtered, alpha)
            return self._judge_measured(now, error, tip, predict, filtered, alpha)
        if self.phase == Phase.SETTLING:
            return self._judge_settling(now, error, predict, filtered, alpha)
        result = self._judge_holding(now, error, predict, filtered, alpha)
        if self.last_measured_error is not None and not self._measured_reported and result.report is None:
            # The model judges (tip_feedback model), and what the tip measures is not hidden: told once a hold.
            self._measured_reported = True
            result.report = (f"measured tip {self.last_measured_error * 1e3:.3f} mm off the {self.tip_goal} while "
                             f"the model's pose is held (tip_feedback model; predicted {error * 1e3:.3f} mm)")
            result.event = Event.TIP_NOTE
        result.measured_error = self.last_measured_error
        return result

    # ------------------------------------------------------------------ judgement
    def _judge_settling(self, now, error, predict, filtered, alpha) -> TrackerUpdate:
        cfg = self.config
        if error <= cfg.position_tolerance:
            return self._hold(now, "reached: predicted pose within " + self._error_text(error, predict, filtered, alpha)
                              + " of the plan" + self._measured_text(), error, predict, filtered, alpha,
                              outcome=Outcome.REACHED)
        if not cfg.closed_loop:
            return self._hold(now, "held open loop: predicted error " + self._error_text(
                error, predict, filtered, alpha) + " from the plan (closed_loop is off)" + self._measured_text(),
                              error, predict, filtered, alpha, outcome=Outcome.OPEN_LOOP)
        if now - self.started > cfg.timeout:
            return self._fail(f"pressure not reached: predicted pose still {error * 1e3:.2f} mm off the plan "
                              f"after {cfg.timeout:g} s", error)
        if self.trims >= cfg.max_trims:
            return self._fail(f"pressure not reached after {self.trims} trims: predicted pose "
                              f"{error * 1e3:.2f} mm off the plan", error)
        trimmed = self._trimmed(filtered)
        if trimmed is None:
            return self._hold(now, "reached within the achievable: predicted pose " + self._error_text(
                error, predict, filtered, alpha) + f" from the plan, {self._limit_text()}" + self._measured_text(),
                error, predict, filtered, alpha, outcome=Outcome.ACHIEVABLE)
        self.trims += 1
        return TrackerUpdate(self.phase, f"trim {self.trims}: predicted pose {error * 1e3:.3f} mm off the plan"
                             + self._measured_text(), new_setpoints=trimmed, pose_error=error,
                             measured_error=self.last_measured_error, event=Event.TRIM)

    def _judge_holding(self, now, error, predict, filtered, alpha, targets=None) -> TrackerUpdate:
        """``targets``: the pressures (Pa) a trim restores (default: the plan's)."""
        cfg = self.config
        if not cfg.closed_loop or error <= cfg.hold_band * cfg.position_tolerance:
            self._out_of_band_since = None
            return TrackerUpdate(self.phase, pose_error=error)
        # Hysteresis: out of the band for a whole settle_time (noise does not stay out that long).
        if self._out_of_band_since is None:
            self._out_of_band_since = now
        if now - self._out_of_band_since < cfg.settle_time:
            return TrackerUpdate(self.phase, pose_error=error)
        reported = self.limited     # (_trimmed sets limited: whether it was so before tells if it was reported)
        trimmed = self._trimmed(filtered, targets)
        if trimmed is None:
            self._out_of_band_since = None
            if reported:
                return TrackerUpdate(self.phase, pose_error=error)
            self.limited = True
            return TrackerUpdate(self.phase, "holding within the achievable: predicted pose " + self._error_text(
                error, predict, filtered, alpha) + f" from the plan, {self._limit_text()}", pose_error=error,
                event=Event.LIMITED)
        self.hold_trims += 1
        held = max(now - (self.held_since or now), 1e-9)
        offsets = ", ".join(f"{n} {trimmed[n] - p:+.0f} Pa" for n, p in (targets or self.planned_pressures).items())
        return TrackerUpdate(self.phase, f"holding: trim {self.hold_trims} in {held:.1f} s of hold "
                                         f"({60.0 * self.hold_trims / held:.1f}/min), predicted pose "
                                         f"{error * 1e3:.3f} mm off the plan; setpoint offsets {offsets} "
                                         f"(a leak or a drifting regulator)", new_setpoints=trimmed, pose_error=error,
                             event=Event.TRIM)

    # ------------------------------------------------------------------ helpers
    def _smooth(self, now: float, measured: Mapping[str, float]) -> float:
        """Filter the measured chamber pressures (sensor noise); returns the smoothing factor used."""
        dt = 0.01 if self._last_state is None else max(now - self._last_state, 0.0)
        tau = self.config.hold_filter_time if self.phase == Phase.HOLDING else self.config.filter_time
        alpha = 1.0 - math.exp(-max(dt, 1e-4) / tau) if tau > 0 else 1.0
        settled = now - self._changed >= self.config.settle_time
        for name in self.planned_pressures:
            if name in measured and math.isfinite(float(measured[name])):   # a NaN would stay in the filter
                value = float(measured[name])
                if name not in self._filters:
                    self._filters[name] = _Filter(value, last_raw=value)
                else:
                    self._filters[name].add(value, alpha, settled)
        return alpha

    def _error(self, predict: Predict, pressures: Mapping[str, float]) -> float:
        tips = _points(predict(pressures))
        return float(np.max(np.linalg.norm(tips - self.planned_points, axis=-1)))

    def error_std(self, predict: Predict, pressures: Mapping[str, float], alpha: float) -> float:
        """Std of the predicted tip (m) from the filtered pressures' noise, through the model's
        sensitivity (finite differences of ``predict``, one chamber at a time)."""
        base = _points(predict(pressures))
        variance = 0.0
        for name, f in self._filters.items():
            shifted = dict(pressures)
            shifted[name] = pressures[name] + _SENSITIVITY_STEP
            slope = (_points(predict(shifted)) - base) / _SENSITIVITY_STEP     # m/Pa, per chain tip
            variance += float(np.max(np.sum(slope * slope, axis=-1))) * f.std_of_value(alpha) ** 2
        return math.sqrt(variance)

    def _error_text(self, error, predict, filtered, alpha) -> str:
        std = self.error_std(predict, filtered, alpha)
        return f"{error * 1e3:.3f} +- {std * 1e3:.3f} mm"

    def _trimmed(self, filtered: Mapping[str, float], targets: Mapping[str, float] | None = None
                 ) -> dict[str, float] | None:
        """Setpoints moved by the remaining pressure error to ``targets`` (Pa; default the plan's),
        capped to [0, pressure_max]; None when the cap leaves nothing to change (limited by the pressure)."""
        trimmed = {}
        for name, target in (targets or self.planned_pressures).items():
            offset = target - filtered.get(name, target)
            trimmed[name] = float(np.clip(self.setpoints[name] + offset, 0.0, self.config.pressure_max))
        if all(abs(trimmed[n] - self.setpoints[n]) < 1e-6 for n in trimmed):
            self.limited = any(abs(v - self.config.pressure_max) < 1e-6 or v == 0.0 for v in trimmed.values())
            return None
        self.setpoints = trimmed
        return trimmed

    def _limit_text(self) -> str:
        at = [n for n, v in self.setpoints.items() if abs(v - self.config.pressure_max) < 1e-6]
        return (f"setpoint of {', '.join(at)} at pressure_max {self.config.pressure_max:.0f} Pa" if at
                else "setpoints cannot be trimmed further")

    def _hold(self, now, text, error=None, predict=None, filtered=None, alpha=None, *, outcome: Outcome,
              measured: float | None = None) -> TrackerUpdate:
        self.phase = Phase.HOLDING
        self.held_since = now
        self._out_of_band_since = None
        std = self.error_std(predict, filtered, alpha) if predict is not None else None
        self.last_error_std = std
        return TrackerUpdate(Phase.HOLDING, text, pose_error=error, pose_error_std=std, outcome=outcome,
                             measured_error=measured)

    @property
    def _tip_goal_points(self) -> np.ndarray:
        return self.target_points if self.target_points is not None else self.planned_points

    @property
    def tip_goal(self) -> str:
        """What the measured tip is judged against, for texts: the target (pose targets) or the plan."""
        return "target" if self.target_points is not None else "plan"

    def _measured_text(self) -> str:
        """What the measured tip says, for texts judged on the model (empty without a fresh tip)."""
        if self.last_measured_error is None:
            return ""
        return f"; measured tip {self.last_measured_error * 1e3:.3f} mm off the {self.tip_goal}"

    # ------------------------------------------------------------------ judgement on the measured tip
    def _tip_text(self, measured: float, predicted: float, tip: TipObservation) -> str:
        return (f"{measured * 1e3:.3f} +- {math.sqrt(3.0) * tip.std * 1e3:.3f} mm (model's prediction "
                f"{predicted * 1e3:.3f} mm)")

    def _remember_reference(self, predict: Predict, filtered: Mapping[str, float]) -> None:
        """Where the measured tip is on the plan: the model's tips and the pressures, for holding on the
        model if the tip measurements stop."""
        self.model_reference = _points(predict(filtered))
        self.reference_pressures = dict(filtered)

    def _judge_measured(self, now, predicted, tip: TipObservation, predict, filtered, alpha) -> TrackerUpdate:
        measured = self.last_measured_error
        back = None
        if self._on_model_reported:
            self._on_model_reported = False
            back = (f"{self.phase.value}: tip measurements back; judging the measured tip again, "
                    f"{measured * 1e3:.3f} mm off the {self.tip_goal}")
        if self.phase == Phase.SETTLING:
            result = self._settle_on_tip(now, predicted, measured, tip, predict, filtered, alpha)
        else:
            result = self._hold_on_tip(now, predicted, measured, tip, predict, filtered)
        if back is not None:
            result.report = back if result.report is None else f"{back}; {result.report}"
            result.event = Event.TIPS_BACK          # what the line tells first (an outcome stays in ``outcome``)
        return result

    def _step(self, predict, filtered, tip: TipObservation):
        names = list(self.planned_pressures)
        jac = jacobian(predict, {n: filtered.get(n, self.setpoints[n]) for n in names}, names)
        return tip_step(jac, self._tip_goal_points - tip.points, self.setpoints, names, self.config.pressure_max,
                        self.config.max_tip_change)

    def _settle_on_tip(self, now, predicted, measured, tip, predict, filtered, alpha) -> TrackerUpdate:
        cfg = self.config
        text, goal = self._tip_text(measured, predicted, tip), self.tip_goal
        if measured <= cfg.position_tolerance:
            self._remember_reference(predict, filtered)
            return self._hold(now, f"reached: measured tip within {text} of the {goal}", predicted, predict,
                              filtered, alpha, outcome=Outcome.REACHED, measured=measured)
        if not cfg.closed_loop:
            return self._hold(now, f"held open loop: measured tip {text} from the {goal} (closed_loop is off)",
                              predicted, predict, filtered, alpha, outcome=Outcome.OPEN_LOOP, measured=measured)
        if now - self.started > cfg.timeout:
            return self._fail(f"measured tip still {text} off the {goal} after {cfg.timeout:g} s", predicted)
        noise = 3.0 * math.sqrt(3.0) * tip.std
        stalled = self._previous_measured is not None and measured > _STALL_RATIO * self._previous_measured and \
            measured - noise > cfg.position_tolerance
        step = None if stalled or self.trims >= cfg.max_trims else self._step(predict, filtered, tip)
        if step is None:
            why = (f"the last trim left {measured / self._previous_measured:.0%} of the error" if stalled else
                   f"{self.trims} trims made" if self.trims >= cfg.max_trims else "the setpoints are at their bounds")
            if self.replans_left > 0:
                return TrackerUpdate(self.phase, f"re-planning: measured tip {text} off the {goal} and {why}",
                                     pose_error=predicted, measured_error=measured, replan=True, event=Event.REPLANNING)
            self.limited = True
            return self._hold(now, f"reached within the achievable: measured tip {text} from the {goal}; {why}, "
                                   f"after {self.replans} re-plan(s)", predicted, predict, filtered, alpha,
                              outcome=Outcome.ACHIEVABLE, measured=measured)
        self._previous_measured = measured
        self.trims += 1
        self.setpoints = step.setpoints
        return TrackerUpdate(self.phase, f"trim {self.trims}: measured tip {text} off the {goal}; setpoints moved "
                                         f"by up to {step.change:.0f} Pa (model Jacobian)",
                             new_setpoints=step.setpoints, pose_error=predicted, measured_error=measured,
                             event=Event.TRIM)

    def _hold_on_tip(self, now, predicted, measured, tip, predict, filtered) -> TrackerUpdate:
        cfg = self.config
        # The band is widened by the filtered tip's noise: noise alone must not trim (2 sigma of the norm).
        band = cfg.hold_band * cfg.position_tolerance + 2.0 * math.sqrt(3.0) * tip.std
        if not cfg.closed_loop or measured <= band:
            self._out_of_band_since = None
            self._remember_reference(predict, filtered)
            return TrackerUpdate(self.phase, pose_error=predicted, measured_error=measured)
        if self._out_of_band_since is None:
            self._out_of_band_since = now
        if now - self._out_of_band_since < cfg.settle_time:
            return TrackerUpdate(self.phase, pose_error=predicted, measured_error=measured)
        self._out_of_band_since = None
        step = self._step(predict, filtered, tip)
        text = self._tip_text(measured, predicted, tip)
        if step is None:
            if self.limited:
                return TrackerUpdate(self.phase, pose_error=predicted, measured_error=measured)
            self.limited = True
            return TrackerUpdate(self.phase, f"holding within the achievable: measured tip {text} from the "
                                             f"{self.tip_goal}, setpoints cannot be trimmed further",
                                 pose_error=predicted, measured_error=measured, event=Event.LIMITED)
        self.hold_trims += 1
        self.setpoints = step.setpoints
        held = max(now - (self.held_since or now), 1e-9)
        return TrackerUpdate(self.phase, f"holding: trim {self.hold_trims} in {held:.1f} s of hold, measured tip "
                                         f"{text} off the {self.tip_goal}; setpoints moved by up to "
                                         f"{step.change:.0f} Pa",
                             new_setpoints=step.setpoints, pose_error=predicted, measured_error=measured,
                             event=Event.TRIM)

    def _judge_on_model(self, now, predict, filtered, alpha) -> TrackerUpdate:
        """tip_feedback measured without a fresh tip: never chase a stale pose. Settling waits for one (and
        holds on the model after ``timeout``); holding keeps the pressures where the measured tip was on
        the plan (the plan's, if no tip ever judged it), trimmed on the model's pose there."""
        cfg = self.config
        known = self.model_reference is not None
        reference = self.model_reference if known else self.planned_points
        error = float(np.max(np.linalg.norm(_points(predict(filtered)) - reference, axis=-1)))
        # Right after a command change no sample stamped after its settling has arrived yet (the latency):
        # that is waiting for the tip, not missing it; nothing is judged (nor trimmed) meanwhile.
        if self.tip_status is TipStatus.NONE and now - self._changed - cfg.settle_time <= cfg.tip_timeout:
            return TrackerUpdate(self.phase, pose_error=error)
        report = None
        if not self._on_model_reported:
            self._on_model_reported = True
            why = "no tip measurement yet" if self.tip_status is TipStatus.NONE else \
                f"tip measurements stale (none for over tip_timeout {cfg.tip_timeout:g} s)"
            where = "the pressures where the measured tip was on the plan" if known else "the plan's pressures"
            report = f"{self.phase.value} on the model: {why}; keeping {where}, not chasing a stale pose"
        if self.phase == Phase.SETTLING:
            if now - self.started > cfg.timeout:
                return self._hold(now, "held on the model: no fresh tip measurement within execution_timeout "
                                       f"{cfg.timeout:g} s (tip_feedback measured); predicted pose "
                                       + self._error_text(error, predict, filtered, alpha) + " from the plan",
                                  error, predict, filtered, alpha, outcome=Outcome.ON_MODEL)
            return TrackerUpdate(self.phase, report, pose_error=error, event=Event.TIPS_MISSING if report else None)
        result = self._judge_holding(now, error, predict, filtered, alpha,
                                     targets=self.reference_pressures if known else None)
        if report is not None:
            result.report = report if result.report is None else f"{report}; {result.report}"
            result.event = Event.TIPS_MISSING       # what the line tells first (an outcome stays in ``outcome``)
        return result

    def _fail(self, message: str, error: float | None = None, *, event: Event = Event.FAILED,
              faults: tuple[Fault, ...] = ()) -> TrackerUpdate:
        self.phase = Phase.FAILED
        return TrackerUpdate(Phase.FAILED, f"failed: {message}; no longer held (the driver vents when its "
                                           f"command_timeout runs out)", pose_error=error, outcome=Outcome.FAILED,
                             event=event, faults=faults)
