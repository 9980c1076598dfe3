"""``calibrate collect``: drive an identifying excitation against a running stack and record it.

The excitation is :func:`.excitation.design`'s. Each pose is held in one of two ways:

- **through the planner** (the default): a ``reach_target`` pose goal at the scene model's tip
  for the pose; when the goal ends held (REACHED or HELD_APPROXIMATE) the pose is held for
  ``dwell`` s more. The planner picks the pattern (it may not be the excitation's) and trims the
  pressures; whatever it holds is what the bag records;
- **direct** (``--direct``): the planner is released (its ``release`` service, when it runs), the
  board is freed by a vent command, and this tool publishes the valve commands itself, with a
  heartbeat: a pattern changes with the chambers at 0 Pa (vent the chambers, switch the fibers,
  inflate: fibers jam at rest length), then each pose is held until the measured state has
  settled (:func:`.samples.settled`) and ``dwell`` s more.

``valve_state`` and the measured tips (``tip_pose_measured[/<chain>]``) go to a new bag (the
recorder of :mod:`jam_controller.recording`, MCAP) that keeps the scene file. The end, an error
and Ctrl-C all vent: the planner's ``stop`` service, or a vent command of this tool's.
"""

from __future__ import annotations

import math
import secrets
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from jam_model.motion_capture import tip_topic
from jam_model.scene import Scene

from .excitation import Excitation
from .samples import Sample, StateRecord, settled

__all__ = ["CollectError", "Collector", "progress_line"]


class CollectError(RuntimeError):
    """The stack cannot be calibrated against (not running, another scene, no tips); one line."""


def progress_line(done: int, total: int, elapsed: float, label: str, width: int = 24) -> str:
    """``[#####....] 5/12 label, ~7 s left``: the time left is the mean time per pose so far times the poses left."""
    filled = int(round(width * done / total)) if total else width
    left = f", ~{elapsed / done * (total - done):.0f} s left" if done and done < total else ""
    return f"[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {label}{left}"


def excitation_label(e: Excitation) -> str:
    jammed = "+".join(sorted(e.jammed)) or "free"
    return f"{jammed} at {'/'.join(f'{p / 1e3:.1f}' for p in e.pressures.values())} kPa"


@dataclass
class Outcome:
    held: bool
    message: str = ""


class Collector:
    """One collection: a session of :mod:`jam_controller.target_cli` (its node spun on this thread), the
    stack's state, the recorder, and one of the two ways to hold a pose."""

    def __init__(self, session, scene: Scene, scene_file: Path, out: Path, *, direct: bool = False,
                 timeout: float = 30.0, dwell: float = 0.6, settle_timeout: float = 5.0, band: float = 300.0,
                 chain: str | None = None, write: Callable[[str], None] | None = None):
        from jam_interfaces.msg import ValveState
        from jam_model.qos import STATE_SUB

        self.session, self.node = session, session.node
        self.scene, self.scene_file, self.out = scene, scene_file, out
        self.direct, self.timeout, self.dwell = direct, timeout, dwell
        self.settle_timeout, self.band = settle_timeout, band
        self.chain = chain or scene.chains[0].name
        if self.chain not in [c.name for c in scene.chains]:
            raise CollectError(f"chain {self.chain!r} is not one of the scene's {[c.name for c in scene.chains]}")
        self.write = write or (lambda text: print(text, file=sys.stderr, flush=True))
        self.state: StateRecord | None = None
        self.state_sequence = 0
        self.node.create_subscription(ValveState, "valve_state", self._on_state, STATE_SUB)
        self.recorder = None
        self.source = f"calibrate-{secrets.token_hex(4)}"
        self.sequence = 0
        self.heartbeat = None
        self._action = None          # the reach_target client, made on the first planned pose
        self._publisher = None       # valve_command, --direct
        self.commanded = False       # this tool (direct) or the planner (through it) has commanded a pose

    # ------------------------------------------------------------------ state
    def _on_state(self, msg) -> None:
        self.state = StateRecord.from_message(msg)
        self.state_sequence = int(msg.last_sequence)

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end:
                return False
            self.session.executor.spin_once(timeout_sec=0.02)
        return True

    def spin_for(self, seconds: float) -> None:
        self.session.spin_for(seconds)

    # ------------------------------------------------------------------ start
    def start(self) -> None:
        """Wait for the stack (its valve_state, for this scene) and its tip measurements, and start the bag."""
        from .. import recording

        ns = self.node.get_namespace().rstrip("/")
        if not self.spin_until(lambda: self.state is not None, self.timeout):
            raise CollectError(f"no valve_state on {ns}/valve_state within {self.timeout:g} s: is the stack running "
                               f"(in namespace {ns or '/'})?")
        if set(self.state.fiber_names) != set(self.scene.fiber_names) or \
                set(self.state.chamber_names) != set(self.scene.chamber_names):
            raise CollectError(f"the stack's board has fibers {list(self.state.fiber_names)} and chambers "
                               f"{list(self.state.chamber_names)}, the scene {self.scene.name!r} "
                               f"{list(self.scene.fiber_names)} and {list(self.scene.chamber_names)}: another scene")
        chains = [c.name for c in self.scene.chains]
        topics = {"valve_state": "jam_interfaces/msg/ValveState"}
        topics.update({tip_topic(chains, c): "geometry_msgs/msg/PoseStamped" for c in chains})
        self.recorder = recording.Recorder(self.node, self.out, topics, scene_file=self.scene_file,
                                           start_at="valve_state")
        tips = [tip_topic(chains, c) for c in chains]
        if not self.spin_until(lambda: all(self.recorder.counts.get(t, 0) for t in ["valve_state", *tips]),
                               self.timeout):
            missing = [t for t in ["valve_state", *tips] if not self.recorder.counts.get(t, 0)]
            raise CollectError(f"no {', '.join(f'{ns}/{t}' for t in missing)} within {self.timeout:g} s: the "
                               f"stack's motion capture does not publish (board:=sim simulates it; a lab remaps "
                               f"its own onto {ns}/{tips[0]}, README 'Measured tip')")
        if self.direct:
            self._take_board()

    # ------------------------------------------------------------------ holding a pose
    def hold(self, excitation: Excitation) -> Outcome:
        return self._hold_direct(excitation) if self.direct else self._hold_planned(excitation)

    def _model_tip(self, e: Excitation) -> np.ndarray:
        from .fit import predict_tips

        fibers = {f: (self.scene.vacuum_pressure if f in e.jammed else 0.0) for f in self.scene.fiber_names}
        return predict_tips(self.scene, [Sample(self.chain, fibers, dict(e.pressures), (0.0, 0.0, 0.0))])[0]

    def _hold_planned(self, e: Excitation) -> Outcome:
        from jam_interfaces.action import ReachTarget

        if self._action is None:
            from rclpy.action import ActionClient

            from ..target_cli import _wait_seen_by_server

            self._action = ActionClient(self.node, ReachTarget, "reach_target")
            name = f"{self.node.get_namespace().rstrip('/')}/reach_target"
            if not self._action.wait_for_server(timeout_sec=self.timeout):
                raise CollectError(f"no action server {name} within {self.timeout:g} s: start the planner, or "
                                   f"collect with --direct")
            _wait_seen_by_server(self.session, f"{name}/_action/send_goal", self.timeout)
        goal = ReachTarget.Goal(target_type=ReachTarget.Goal.TARGET_POSE)
        goal.header.frame_id = self.scene.frame_id
        goal.header.stamp = self.node.get_clock().now().to_msg()
        goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = (float(v) for v in self._model_tip(e))
        goal.pose.orientation.w = 1.0
        handle = self.session.spin_until(self._action.send_goal_async(goal), self.timeout, "reach_target")
        if not handle.accepted:
            return Outcome(False, "goal rejected")
        self.commanded = True
        result = self.session.spin_until(handle.get_result_async(), self.timeout, "reach_target (result)").result
        R = ReachTarget.Result
        if result.outcome not in (R.REACHED, R.HELD_APPROXIMATE):
            from ..target_cli import OUTCOMES

            return Outcome(False, f"{OUTCOMES.get(result.outcome, result.outcome)}: {result.message}")
        self.spin_for(self.dwell)
        return Outcome(True)

    def _command(self, jammed: Sequence[str], pressures: dict, vent: bool = False):
        from jam_interfaces.msg import ValveCommand

        self.sequence += 1
        msg = ValveCommand(sequence=self.sequence, source=self.source, vent=vent)
        msg.header.stamp = self.node.get_clock().now().to_msg()
        if not vent:
            msg.fiber_names = list(self.scene.fiber_names)
            msg.fiber_jammed = [f in jammed for f in self.scene.fiber_names]
            msg.vacuum_pressure = float(self.scene.vacuum_pressure)
            msg.chamber_names = list(self.scene.chamber_names)
            msg.chamber_pressure = [float(pressures.get(c, 0.0)) for c in self.scene.chamber_names]
        return msg

    def _take_board(self) -> None:
        """Release the planner (when it runs) and free the board with a vent command."""
        from jam_interfaces.msg import ValveCommand
        from jam_model.qos import COMMAND
        from std_srvs.srv import Trigger

        release = self.node.create_client(Trigger, "release")
        if release.wait_for_service(timeout_sec=2.0):
            response = self.session.spin_until(release.call_async(Trigger.Request()), self.timeout, "release")
            self.write(f"collect: the planner released its plan: {response.message}")
        self._publisher = self.node.create_publisher(ValveCommand, "valve_command", COMMAND)
        if not self.spin_until(lambda: self._publisher.get_subscription_count() > 0, self.timeout):
            raise CollectError("the valve driver does not subscribe to valve_command")
        self._vent_now()
        from ..processes import Heartbeat

        self.heartbeat = Heartbeat(self.node, self._publisher, 0.25)

    def _vent_now(self) -> bool:
        vent = self._command((), {}, vent=True)
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            self._publisher.publish(vent)
            if self.spin_until(lambda: self.state is not None and self.state.vented, 0.2):
                return True
        return False

    def _send_and_settle(self, jammed, pressures) -> bool:
        msg = self._command(jammed, pressures)
        self.heartbeat.publish(msg)
        self.commanded = True
        target = {c: float(pressures.get(c, 0.0)) for c in self.scene.chamber_names}

        def done() -> bool:
            s = self.state
            if s is None or self.state_sequence < msg.sequence:
                return False
            if any(abs(sp - target[n]) > 1e-6 for n, sp in zip(s.chamber_names, s.chamber_setpoint)):
                return False
            return settled(self.scene, s, self.band)

        return self.spin_until(done, self.settle_timeout)

    def _hold_direct(self, e: Excitation) -> Outcome:
        current = self.state
        jammed_now = {f for f, o in zip(current.fiber_names, current.fiber_open) if o} if current else set()
        if set(e.jammed) != jammed_now:
            if current is not None and any(p > self.band for p in current.chamber_pressure) and \
                    not self._send_and_settle(sorted(jammed_now), {}):
                return Outcome(False, f"the chambers did not vent within {self.settle_timeout:g} s")
            if not self._send_and_settle(sorted(e.jammed), {}):
                return Outcome(False, f"the fibers did not jam within {self.settle_timeout:g} s")
        if not self._send_and_settle(sorted(e.jammed), dict(e.pressures)):
            return Outcome(False, f"the pressures did not settle within {self.settle_timeout:g} s")
        self.spin_for(self.dwell)
        return Outcome(True)

    # ------------------------------------------------------------------ the end
    def vent(self) -> str:
        """Vent (the planner's stop service, or a vent command); says what was done."""
        if self.direct and self.heartbeat is not None:
            self.heartbeat.stop()
            return "vented" if self._vent_now() else "vent command sent (no vented state seen)"
        if not self.direct and self.commanded:
            from std_srvs.srv import Trigger

            stop = self.node.create_client(Trigger, "stop")
            if stop.wait_for_service(timeout_sec=2.0):
                future = stop.call_async(Trigger.Request())
                self.session.executor.spin_until_future_complete(future, timeout_sec=5.0)
                return "vented (the planner's stop)" if future.done() else "the planner's stop did not answer"
            return "the planner's stop service is gone: not vented by this tool"
        return "nothing was commanded"

    def close(self) -> dict:
        return self.recorder.close() if self.recorder is not None else {}

    def run(self, excitations: Sequence[Excitation], interactive: bool) -> tuple[int, list[str]]:
        """Hold every pose; returns (poses held, why the others were not)."""
        held, skipped = 0, []
        started = time.monotonic()
        for k, e in enumerate(excitations):
            outcome = self.hold(e)
            if outcome.held:
                held += 1
            else:
                skipped.append(f"pose {k} ({excitation_label(e)}): {outcome.message}")
                self.write(f"collect: pose {k} skipped: {outcome.message}")
            line = progress_line(k + 1, len(excitations), time.monotonic() - started, excitation_label(e))
            if interactive:
                sys.stderr.write("\r" + line.ljust(100)[:100])
                sys.stderr.flush()
            else:
                self.write(f"collect: {line}")
        if interactive:
            sys.stderr.write("\n")
        return held, skipped


def elapsed_text(seconds: float) -> str:
    return f"{seconds:.1f} s" if seconds < 120 else f"{math.floor(seconds / 60)} min {seconds % 60:.0f} s"
