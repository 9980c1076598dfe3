"""Following plans: the execution policy's decisions carried out (pure: no rclpy; what is sent and said
goes to :class:`Outputs`, callables the planner node binds to its publishers, logger and goal).

:class:`PlanRunner` sends a plan's command with a new sequence and publishes the plan, feeds the
policy (:class:`~jam_controller.execution.ExecutionTracker`) every measured state and clock tick, and
carries out what it returns: a trimmed command, a heartbeat (the held command resent as it is), a
line on ``execution_status`` with its typed ``execution_state``, the end of a goal, a re-plan with the
model corrected by measured tips. A lock (the heartbeat clock runs on a thread of its own) keeps a
heartbeat of an old command from following a trim that replaced it.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from ..execution import ACTIVE, Event, Outcome, Phase
from ..plan_status import Status
from ..scene_targets import invalid
from . import plan_messages as messages
from .outcomes import GoalOutcome, StateOutcome, goal_outcome

__all__ = ["NOT_RUN", "Outputs", "PlanRunner"]

NOT_RUN = (Status.INVALID, Status.UNREACHABLE)   # plans that send nothing
_TIP_SAMPLES = 20     # judged states the Ogden unit is fitted to (the newest ones)


@dataclass(frozen=True)
class Outputs:
    """Where the runner's decisions go. rclpy keys its log filters by call site, and refuses a call
    site whose severity or throttle changes: give the logger's own methods (the call sites are then
    this module's lines, one severity each), and ``throttled`` a function of its own."""

    send: Callable[[object], None]             # a ValveCommand (valve_command)
    plan: Callable[[object], None]             # a Plan (plan)
    status: Callable[[str], None]              # a line for people (execution_status)
    state: Callable[[object], None]            # an ExecutionState (execution_state)
    stamp: Callable[[], object]                # now, as a builtin_interfaces/Time
    info: Callable[[str], None]
    warning: Callable[[str], None]
    error: Callable[[str], None]
    throttled: Callable[[str], None]           # a warning at most every few seconds
    ended: Callable[[int, str], None]          # the running goal's outcome (ReachTarget code) and message
    followed: Callable[[object], None]         # the Plan now followed (a running goal's plan changes with it)
    feedback: Callable[[object, bool], None]   # a judged valve_state (force: it ends the goal)
    blind: Callable[[], None]                  # the hold just went blind


class PlanRunner:
    def __init__(self, scene, planner, tracker, tips, source: str, outputs: Outputs, max_replans: int = 1):
        self.scene, self.planner, self.tracker, self.tips = scene, planner, tracker, tips
        self.source, self.out, self.max_replans = source, outputs, max_replans
        self.lock = threading.RLock()
        self.replan_pending = False              # carry_out asked for a re-plan (run_pending_replan runs it)
        self.dry_run = False
        self.rivals: str | None = None           # why targets are not executed (two stacks in the namespace)
        self.sequence = 0
        self.targets_dropped = 0                 # targets replaced by a newer one before they were planned
        self.current = self.last_command = self.last_plan_msg = None
        self.plan_sequence = 0                   # the current plan's first command (ExecutionState.plan_sequence)
        self.plan_outcome = StateOutcome.NONE    # how following it went so far (ExecutionState.outcome)
        self.tip_samples: list = []              # judged states: (fibers, filtered pressures, measured tips, chains)
        self.steps = None                        # a jam-timing plan's sequence.SequenceTracker while its steps run
        self.locks = None                        # {chain: [lock stretches per segment]} of the followed jam-timing plan
        self.step_tolerance = 100.0              # Pa: a chamber this close to a step's setpoint has reached it
        self.step_dwell = 0.1                    # s: the chamber stays at a jam's pressure this long after it

    # ------------------------------------------------------------------ messages
    def command_for(self, plan, sequence: int, chambers: dict | None = None):
        return messages.command_message(plan, sequence, self.source, self.scene.frame_id, self.out.stamp(), chambers)

    def to_message(self, plan, command):
        return messages.plan_message(plan, command, self.scene.frame_id, self.out.stamp(), self.targets_dropped,
                                     self.scene.segment_model)

    def refused(self, plan):
        """``plan``, or INVALID when it would be executed while two stacks share the namespace."""
        if self.rivals and plan.status not in NOT_RUN and not self.dry_run:
            return invalid(f"not executed: {self.rivals}")
        return plan

    # ------------------------------------------------------------------ plans
    def execute(self, plan) -> None:
        """INVALID and UNREACHABLE targets send nothing (the closest plan is reported, not run), and change
        nothing: a plan being held stays held. So does any target with ``dry_run`` or while two stacks share
        the namespace (the held plan, if any, stays held: its driver serves only this planner)."""
        plan = self.refused(plan)
        if plan.status in NOT_RUN or self.dry_run:
            self.out.plan(self.to_message(plan, self.command_for(plan, 0)))
            if plan.status == Status.INVALID:
                self.out.warning(f"target refused: {plan.message}")
            elif plan.status == Status.UNREACHABLE:
                self.out.warning(f"target unreachable, nothing sent: {plan.message}")
            return
        with self.lock:
            self.out.ended(int(GoalOutcome.PREEMPTED), "preempted by a newer target")
            if plan.steps:
                self.follow_steps(plan)
            else:
                self.follow(plan, replans_left=self.max_replans if plan.pose_target is not None else 0)
            self.report(None, Event.STARTED)

    def follow(self, plan, **start) -> None:
        """Send ``plan``'s command with a new sequence, publish the plan and have the tracker follow it.
        Chain plans are followed until the model's measured pose matches; fiber and membrane plans until
        the board acknowledges them. Then both are held (heartbeat, re-trims)."""
        self.sequence += 1
        command = self.command_for(plan, self.sequence)
        self.out.send(command)          # first: the plan message costs more to build than the command
        self.last_plan_msg = self.to_message(plan, command)
        self.out.plan(self.last_plan_msg)
        self.out.followed(self.last_plan_msg)
        self.current, self.last_command = plan, command
        target = None if plan.pose_target is None else np.array([plan.pose_target[0]], dtype=float)
        self.tracker.start(self.sequence, plan.chambers, plan.chain_tips, time.monotonic(), target_points=target,
                           **start)
        self.reset_tips()
        self.plan_sequence, self.plan_outcome = self.sequence, StateOutcome.NONE
        self.steps = self.locks = None

    def follow_steps(self, plan) -> None:
        """A jam-timing plan: publish it, then run its steps (:class:`~jam_controller.sequence.SequenceTracker`);
        the closed loop takes the last step only, with the lock stretches of the measured jam pressures."""
        from ..sequence import SequenceTracker

        self.sequence += 1
        self.last_plan_msg = self.to_message(plan, self.command_for(plan, self.sequence))
        self.out.plan(self.last_plan_msg)
        self.out.followed(self.last_plan_msg)
        self.current = plan
        now = time.monotonic()
        self.steps = SequenceTracker(plan.steps, self.scene.jam_threshold, self.step_tolerance,
                                     dwell=self.step_dwell)
        self.locks = None
        self.plan_sequence, self.plan_outcome = self.sequence, StateOutcome.NONE
        first = self.steps.start(now)
        self.last_command = self.command_for(replace(plan, fibers=first.fibers, chambers=first.chambers),
                                             self.sequence)
        self.out.send(self.last_command)
        self.tracker.start(self.sequence, first.chambers, None, now)
        self.out.status(first.reason)

    def _run_step(self, msg, fibers) -> None:
        """One valve_state while a jam-timing plan's steps run (heartbeats go on: :meth:`tick`)."""
        from ..sequence import Action

        now = time.monotonic()
        filtered = self.tracker.observe(now, dict(zip(msg.chamber_names, msg.chamber_pressure)))
        u = self.steps.update(now, {name: v for name, (_, v) in fibers.items()}, filtered)
        if u.action is Action.WAIT:
            return
        if u.action is Action.FAILED:
            self.steps = None
            self.send_vent()
            self.carry_out(self.tracker.fail_step(u.reason))
            return
        elif u.action is Action.COMMAND:
            self.sequence += 1
            self.last_command = self.command_for(replace(self.current, fibers=u.fibers, chambers=u.chambers),
                                                 self.sequence)
            self.out.send(self.last_command)
            self.tracker.retarget(self.sequence, now)
            self.out.status(u.reason)
            return
        # FINAL: the last step re-solved for the measured jam pressures; the closed loop takes it from here
        plan = self.current
        chambers, locks, tip = plan.relock(self.steps.lock_pressures) if plan.relock is not None else \
            (dict(plan.chambers), None, plan.chain_tips[0])
        self.steps, self.locks = None, locks
        self.current = replace(plan, chambers=chambers, chain_tips=[tip])
        self.sequence += 1
        self.last_command = self.command_for(self.current, self.sequence)
        self.out.send(self.last_command)
        self.tracker.start(self.sequence, chambers, self.current.chain_tips, now)
        self.reset_tips()
        self.out.status(u.reason)

    def reset_tips(self) -> None:
        """A command changed the pose: measured tips count from settle_time after now (their stamps)."""
        self.tips.reset(time.time() + self.tracker.config.settle_time)

    def goal_outcome(self, outcome) -> int:
        return int(goal_outcome(outcome, self.current.status if self.current is not None else Status.OK))

    # ------------------------------------------------------------------ the policy's decisions
    def carry_out(self, update, end_goal: bool = True) -> None:
        """Publish what the execution policy decided: a trimmed command, a heartbeat, a report. Called with
        the lock held: a heartbeat of the old command must not follow a trim that replaced it."""
        if update.new_setpoints is not None and self.current is not None:
            self.sequence += 1
            self.last_command = self.command_for(self.current, self.sequence, update.new_setpoints)
            self.out.send(self.last_command)
            self.tracker.retarget(self.sequence, time.monotonic())
            self.reset_tips()
        elif update.heartbeat and self.last_command is not None:
            # The same command (sequence and content), stamped when it is sent again.
            self.last_command.header.stamp = self.out.stamp()
            self.out.send(self.last_command)
        if update.outcome is Outcome.RELEASED:     # after the heartbeat stopped: the driver's vent is asked for
            self.out.send(messages.release_message(self.sequence, self.source, self.scene.frame_id, self.out.stamp()))
        if update.report:
            # One call site per severity: rclpy refuses a call site whose severity changes between calls.
            if update.phase == Phase.FAILED:
                self.out.warning(update.report)
            else:
                self.out.info(update.report)
            if update.outcome is not None:
                self.plan_outcome = StateOutcome(self.goal_outcome(update.outcome))
            self.report(update.report, update.event, update.faults)
        if update.replan:
            # Re-planning builds solvers for the corrected model, which can take longer than the driver's
            # command_timeout on a loaded machine: it runs outside the lock (run_pending_replan, on the
            # executor thread), so the heartbeat of the held command goes on meanwhile.
            self.replan_pending = True
        if end_goal and update.outcome is not None:
            self.out.ended(self.goal_outcome(update.outcome), update.report)

    def report(self, text: str | None, event: Event | None, faults=()) -> None:
        """``text`` on execution_status (when given), and the typed execution_state beside it."""
        if text:
            self.out.status(text)
        if event is None:        # every report of the policy names its event (tests/unit/test_typed_decisions.py)
            self.out.error(f"a report without an event, not on execution_state: {text}")
            return
        self.out.state(messages.execution_state(self.tracker, event, self.plan_outcome, self.plan_sequence, faults,
                                                text, self.scene.frame_id, self.out.stamp()))

    def tick(self) -> None:
        """The policy's clock: whatever it decides (a heartbeat, a vent resent, a blind or timed-out report)."""
        with self.lock:
            update = self.tracker.tick(time.monotonic())
            if update.blind:
                self.out.blind()
            self.carry_out(update)

    def stop(self, end_goal: bool = True):
        """Vent every channel now (a vent command, resent until a state shows it); nothing is held."""
        with self.lock:
            update = self.tracker.stop(self.send_vent(), time.monotonic())
            self.carry_out(update, end_goal)
        return update

    def release(self, end_goal: bool = True):
        """Hold nothing: the heartbeat ends and the driver vents after its command_timeout."""
        with self.lock:
            update = self.tracker.release()
            self.carry_out(update, end_goal)
        return update

    def shutdown(self) -> None:
        with self.lock:
            if self.tracker.phase in ACTIVE:
                self.carry_out(self.tracker.release())

    def send_vent(self) -> int:
        """Publish a vent command with a new sequence; it is what a heartbeat resends until the board
        reports it (ExecutionTracker.stop). Returns its sequence."""
        self.sequence += 1
        self.last_command = messages.vent_message(self.sequence, self.source, self.scene.frame_id, self.out.stamp())
        self.out.send(self.last_command)
        return self.sequence

    # ------------------------------------------------------------------ the closed loop
    def _fibers(self, msg):
        from jam_model.measurement import measured_inputs

        return measured_inputs(self.scene, list(msg.fiber_names), list(msg.fiber_pressure), self.scene.jam_threshold)

    def on_state(self, msg) -> bool:
        """The closed loop on one valve_state; True when the state was usable (known channels)."""
        from ..fault_wire import faults_from_state
        from jam_model.frames import stamp_to_seconds
        from jam_model.measurement import chamber_inputs

        with self.lock:
            if self.tracker.phase not in ACTIVE:
                self.tracker.vent_seen(int(msg.last_sequence), bool(msg.vented))   # a stop's vent acknowledged
                try:
                    self._fibers(msg)
                    chamber_inputs(self.scene, list(msg.chamber_names), list(msg.chamber_pressure))
                except Exception:       # a state no reader may use (a malformed message): not a driver's
                    return False
                return True
            plan = self.current
            try:
                fibers = self._fibers(msg)
                if self.steps is not None:
                    self._run_step(msg, fibers)
                    return True
                off_plan = [name for name, jammed in plan.fibers.items()
                            if name in fibers and fibers[name][0] != bool(jammed)]
                tip, tip_status = self.tips.observation(plan.chain_indices, stamp_to_seconds(msg.header.stamp))
                update = self.tracker.update(
                    now=time.monotonic(), last_sequence=msg.last_sequence, vented=msg.vented,
                    faults=faults_from_state(list(msg.faults), list(msg.fault_codes)),
                    measured=dict(zip(msg.chamber_names, msg.chamber_pressure)), predict=self.predictor(msg, fibers),
                    fibers_off_plan=off_plan, tip=tip, tip_status=tip_status,
                    foreign_owner=msg.owner if msg.owner not in ("", self.source) else None)
                if tip is not None and update.measured_error is not None and \
                        (update.new_setpoints is not None or update.replan or update.outcome is not None):
                    # A judged, settled state: what the mismatch estimate of a re-plan is fitted to.
                    self.tip_samples = (self.tip_samples + [(fibers, self.tracker.filtered_pressures(), tip.points,
                                                             list(plan.chain_indices))])[-_TIP_SAMPLES:]
            except Exception as exc:  # a malformed state must not stop the planner
                self.out.throttled(f"closed loop: ignoring a valve_state: {type(exc).__name__}: {exc}")
                return False
            self.out.feedback(msg, update.outcome is not None)   # the judgement that ends a goal too
            self.carry_out(update)
            return True

    def predictor(self, msg, fibers=None):
        """predict(chamber pressures) -> the planned chains' tips (scene base frame) for the measured fiber
        state of ``msg`` (``fibers``: measured_inputs of it, if already made), as the model node computes them."""
        from .tip_model import predictor

        return predictor(self.scene, self.planner.model_scene, self._fibers(msg) if fibers is None else fibers,
                         msg.chamber_names, msg.chamber_pressure, self.current.chain_indices, self.locks)

    # ------------------------------------------------------------------ re-planning on measured tips
    def replan(self) -> None:
        """The trims cannot remove the measured error: fit the model's Ogden unit and fiber radii to the
        measured tips so far, plan the same pose target with the corrected model, and follow that plan
        (the goal goes on). All at once, on the calling thread (run_pending_replan splits it around the lock)."""
        with self.lock:
            job = self._replan_job()
            if job is not None:
                self._replan_with(job, self._prepare_replan(job))

    def run_pending_replan(self) -> None:
        """A re-plan carry_out asked for: its inputs taken under the lock, the fit and the corrected model's
        solvers built outside it (the held command's heartbeat goes on), the new plan followed under it
        again, unless a new target replaced the plan meanwhile."""
        with self.lock:
            if not self.replan_pending:
                return
            self.replan_pending = False
            job = self._replan_job()
        if job is None:
            return
        prepared = self._prepare_replan(job)
        with self.lock:
            if self.current is job[0]:
                self._replan_with(job, prepared)

    def _replan_job(self):
        """(the plan, its measured tips, the start of the fit), or None: nothing to re-plan with (the next
        judgement reports the target approximate). Called with the lock held."""
        plan, last = self.current, self.planner.unit_fit
        if plan is None or plan.pose_target is None or not self.tip_samples:
            self.tracker.replans_left = 0
            return None
        return plan, list(self.tip_samples), (last.unit, last.radius_scale) if last else (self.scene.ogden.unit, 1.0)

    def _prepare_replan(self, job):
        """(fit, scene, solvers) or the exception: the slow part, with no shared state changed."""
        from .tip_model import fit_to_tips

        try:
            fit = fit_to_tips(self.scene, job[1], job[2])
            return (fit, *self.planner.prepare_correction(fit))
        except Exception as exc:       # a fit or solver that fails: report the target approximate instead
            return exc

    def _replan_with(self, job, prepared) -> None:
        plan, tracker, planner = job[0], self.tracker, self.planner
        if isinstance(prepared, Exception):
            self.out.warning(f"re-plan failed: {type(prepared).__name__}: {prepared}")
            tracker.replans_left = 0
            return
        fit, scene, solvers = prepared
        planner.use_correction(fit, scene, solvers)
        new = planner.safely(lambda: planner.solve_pose(*plan.pose_target), self.out.error)
        if new.status in NOT_RUN:
            self.report(f"re-plan refused ({new.message}); {fit.text()}", Event.REPLAN_REFUSED)
            tracker.replans_left = 0
            return
        done, left = tracker.replans + 1, tracker.replans_left - 1
        self.follow(new, replans_done=done, replans_left=left)
        report = f"re-planned ({done} of {done + left}): {fit.text()}; {new.message or new.status.name}"
        self.out.info(report)
        self.report(report, Event.REPLANNED)
