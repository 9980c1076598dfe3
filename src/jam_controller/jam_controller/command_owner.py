"""One command source at a time (pure): which sender may command the board.

As ros2_control claims a command interface for one controller, the driver serves one *source* (the
``source`` of each ValveCommand: a session id that a planner draws at start-up) at a time:

- a free board is claimed by the first source whose command is applied;
- while a source owns it, a command of another source is refused (nothing applied) with a reason
  that names both; vent commands are accepted from anybody (venting is always safe);
- the owner's sequences never go back: a lower sequence than its last is refused (a heartbeat
  repeats the last one), also after a vent freed the board (a resend of its older command must not
  end the vent it asked for after it);
- the board is free again when it is vented (the owner's heartbeat ended and the watchdog vented,
  a stop, the vent service, a lifecycle transition), not when the link to the board drops (the
  held plan comes back with the link).

A restarted planner has a new source: its first command is a new command even when its sequence
and content are those its predecessor left, never a heartbeat of the old plan.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = ["CommandOwner", "Verdict"]


class Verdict(enum.Enum):
    ACCEPT = "accept"
    FOREIGN = "foreign"          # another source owns the board
    BACKWARDS = "backwards"      # the owner's sequence went back


def _name(source: str) -> str:
    return repr(source) if source else "an anonymous sender (empty source)"


@dataclass
class CommandOwner:
    owner: str | None = None     # the source that holds the board; None: free
    last_sequence: int = 0       # the owner's last applied (or heartbeat) sequence
    released: tuple[str, int] | None = None   # (source, its last sequence) when a vent freed the board

    def check(self, source: str, sequence: int, vent: bool = False) -> tuple[Verdict, str | None]:
        """May ``source`` command the board with ``sequence``? (Verdict, reason when refused)."""
        if vent:
            return Verdict.ACCEPT, None
        if self.owner is None:
            if self.released is not None and source == self.released[0] and sequence < self.released[1]:
                return Verdict.BACKWARDS, (f"sequence {sequence} after {self.released[1]} from {_name(source)}, "
                                           f"which the vent freed the board after: a source's sequences never go back")
            return Verdict.ACCEPT, None
        if source != self.owner:
            return Verdict.FOREIGN, (f"the board is commanded by {_name(self.owner)}; {_name(source)} is refused "
                                     f"until that source stops, releases or goes silent for command_timeout")
        if sequence < self.last_sequence:
            return Verdict.BACKWARDS, (f"sequence {sequence} after {self.last_sequence} from {_name(source)}: a "
                                       f"source's sequences never go back")
        return Verdict.ACCEPT, None

    def claimed(self, source: str, sequence: int) -> None:
        """A command of ``source`` was applied, or its heartbeat accepted: it owns the board."""
        self.owner, self.last_sequence = source, sequence
        self.released = None

    def vent_command(self, source: str, sequence: int) -> None:
        """A vent command of ``source`` with ``sequence`` (before the vent releases the board): the
        source's later commands come after it."""
        if source == self.owner:
            self.last_sequence = max(self.last_sequence, sequence)
        elif self.owner is None and (self.released is None or self.released[0] == source):
            self.released = (source, max(sequence, self.released[1] if self.released is not None else 0))

    def release(self) -> None:
        """The board was vented: the next source to send a command may claim it (the one that held it
        with no older sequence than its last)."""
        if self.owner is not None:
            self.released = (self.owner, self.last_sequence)
        self.owner, self.last_sequence = None, 0
