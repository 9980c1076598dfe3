"""The driver's command policy: what a validated command does, and the watchdog (pure).

- A *new* command (a sequence or content other than the last applied) is applied whole and
  leaves the vented state.
- A *heartbeat* (the sequence and content last applied, resent by a planner that holds a plan)
  only feeds the watchdog: nothing is re-applied, and it does not leave the vented state: a vent
  (watchdog, ``vent`` service, vent command) sticks until somebody sends a new command.
- A *vent* command vents at once.
- A vent the board made itself (its watchdog, its own vent or over-pressure cut-out, a reboot or
  a new session) and a lost link are vents like the driver's own: :meth:`on_vent` with
  ``VentReason.BOARD`` or ``VentReason.LINK``. They stick until a new command; the held plan's
  heartbeat does not apply it again. (A restarted driver starts idle, holding nothing: the held
  plan's heartbeat is a new command to it.)
- A *release* (the owner hands the board back) keeps the last command until the watchdog runs
  out; that vent is then the one asked for (``VentReason.RELEASE``), not a lost planner's.
- The watchdog vents when no valid command (new or heartbeat) came for ``command_timeout``.
  It arms with the first command: a driver starts vented (every channel to atmosphere, the
  board's rest state), which is idle, not a fault.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from .commands import BoardCommand

__all__ = ["Action", "CommandGate", "VentReason"]


class Action(enum.Enum):
    APPLY = "apply"                  # apply the command to the board
    HEARTBEAT = "heartbeat"          # watchdog fed, nothing to apply
    IGNORED_VENTED = "ignored"       # a heartbeat while vented: stays vented
    VENT = "vent"                    # vent the board now


class VentReason(enum.Enum):
    STARTUP = "start-up"             # idle: nothing commanded yet
    WATCHDOG = "watchdog"
    COMMAND = "command"              # a vent command (a planner's stop)
    SERVICE = "service"              # the driver's own vent service
    SHUTDOWN = "shutdown"
    DEACTIVATE = "deactivate"        # the lifecycle deactivated the driver (outputs disabled)
    LINK = "link"                    # the link to the board was lost
    BOARD = "board"                  # the board vented by itself (watchdog, e-stop, over-pressure) or restarted
    RELEASE = "release"              # the owner released the board: command_timeout later, as asked


@dataclass
class CommandGate:
    command_timeout: float                   # s
    last_valid: float = 0.0                  # s, monotonic time of the last valid command (start-up at first)
    last_sequence: int = 0
    vented: bool = True
    vent_reason: VentReason | None = VentReason.STARTUP
    heartbeats: int = 0
    released: bool = False                   # the owner released the board: the watchdog's vent is asked for
    _last_content: tuple | None = field(default=None, repr=False)
    _last_source: str | None = field(default="", repr=False)   # None: nobody (a released command)

    @staticmethod
    def content(command: BoardCommand) -> tuple:
        return (tuple(sorted(command.fibers.items())), command.vacuum_pressure,
                tuple(sorted(command.chambers.items())), tuple(sorted(command.fiber_vacuum.items())))

    def classify(self, command: BoardCommand, source: str = "") -> Action:
        """What a validated command of ``source`` is, without changing anything: a heartbeat repeats the
        sequence and content last applied *from the same source* (a restarted planner's first command is
        new, whatever its sequence)."""
        if command.sequence == self.last_sequence and self.content(command) == self._last_content and \
                source == self._last_source:
            return Action.IGNORED_VENTED if self.vented else Action.HEARTBEAT
        return Action.APPLY

    def on_command(self, command: BoardCommand, now: float, source: str = "") -> Action:
        """A validated command arrived at ``now`` (s). For APPLY, call :meth:`applied` once the board
        took it (a board that refuses it leaves the gate as it was)."""
        action = self.classify(command, source)
        if action != Action.APPLY:
            self.last_valid = now
            if action == Action.HEARTBEAT:
                self.heartbeats += 1
        return action

    def applied(self, command: BoardCommand, now: float, source: str = "") -> None:
        self.last_valid = now
        self.last_sequence = command.sequence
        self._last_content = self.content(command)
        self._last_source = source
        self.vented = False
        self.vent_reason = None
        self.released = False

    def on_release(self, now: float) -> None:
        """The owner released the board at ``now``: the last command stays until ``command_timeout``
        after it (a heartbeat of it no longer counts), then the watchdog vents it as asked."""
        if not self.vented:
            self.released = True
            self.last_valid = now
            self._last_source = None   # no source's resend is a heartbeat of a released command

    def on_vent(self, reason: VentReason, now: float, sequence: int | None = None) -> Action:
        """Vent now (a vent command with its sequence, the vent service, shutdown; a board-side vent or a
        lost link, with no sequence): the applied command is kept, so its heartbeat stays vented."""
        if sequence is not None:
            self.last_sequence = sequence
            self.last_valid = now
        self.vented = True
        self.vent_reason = reason
        return Action.VENT

    def expired(self, now: float) -> bool:
        """The watchdog would vent at ``now`` (changes nothing): the driver's cue to take the commands
        already waiting in its reader first, which were sent in time and are not silence."""
        return not self.vented and now - self.last_valid > self.command_timeout

    def on_tick(self, now: float) -> Action | None:
        """The driver's clock: VENT when the watchdog runs out (once), else None."""
        if self.expired(now):
            self.on_vent(VentReason.RELEASE if self.released else VentReason.WATCHDOG, now)
            return Action.VENT
        return None

    def silence(self, now: float) -> float:
        """s since the last valid command."""
        return now - self.last_valid
