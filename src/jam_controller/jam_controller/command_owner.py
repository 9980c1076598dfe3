"""One command source at a time (pure): which sender may command the board.

As ros2_control claims a command interface for one controller, the driver serves one *source* (the
``source`` of each ValveCommand: a session id that a planner draws at start-up) at a time:

- a free board is claimed by the first source whose command is applied;
- while a source owns it, a command of another source is refused (nothing applied) with a reason
  that names both; vent commands are accepted from anybody (venting is always safe);
- the owner's sequences never go back: a lower sequence than its last is refused (a heartbeat
  repeats the last one);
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

    def check(self, source: str, sequence: int, vent: bool = False) -> tuple[Verdict, str | None]:
        """May ``source`` command the board with ``sequence``? (Verdict, reason when refused)."""
        if vent or self.owner is None:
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

    def release(self) -> None:
        """The board was vented: the next source to send a command may claim it."""
        self.owner, self.last_sequence = None, 0
