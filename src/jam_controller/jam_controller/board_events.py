"""What a board reading tells the driver about the board itself (pure: no rclpy, no messages).

Between two readings the board can lose the link, start a new session (it rebooted, or the host
handshook again), or vent by itself while it held the driver's command (its watchdog, an e-stop,
its over-pressure cut-out). Each of these leaves the board holding nothing: the driver treats it as
a vent of its own (:class:`~jam_controller.command_gate.CommandGate` ``on_vent``), which sticks
until a new command. :func:`board_event` names the event; the node carries it out.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from .faults import FaultCode

__all__ = ["BoardEvent", "LinkView", "board_event"]


class BoardEvent(enum.Enum):
    NONE = "none"
    LINK_LOST = "link lost"                  # the reading says the link is down (it was up)
    NEW_SESSION = "new board session"        # the board started a session since (it vented with its HELLO)
    BOARD_VENT = "board vent"                # the board vented by itself while it held the driver's command
    LINK_BACK = "link back"                  # connected again (the board holds nothing: it is a new session)


@dataclass
class LinkView:
    """What the driver last saw of the link."""

    connected: bool = True
    session: int = 0


_WHY = {FaultCode.BOARD_WATCHDOG: "the board vented on its own watchdog (host silent)",
        FaultCode.OVERPRESSURE: "the board's over-pressure cut-out tripped (it vented)",
        FaultCode.BOARD_VENTED: "the board vented by itself (an e-stop, a local vent)"}


def board_event(view: LinkView, reading, held_sequence: int) -> tuple[BoardEvent, str]:
    """The event in ``reading`` (a BoardReading) after ``view``, and a sentence for the log.

    ``held_sequence``: the command the driver last applied. A board vent counts only when the reading
    acknowledges that very command (a reading older than the driver's newest command says nothing
    about it)."""
    if view.connected and not reading.connected:
        return BoardEvent.LINK_LOST, "link lost"
    if reading.connected and reading.session != view.session:
        return BoardEvent.NEW_SESSION, f"new board session {reading.session} (the board restarted or handshook again)"
    if reading.connected and reading.board_vent is not None and reading.acked_sequence == held_sequence:
        return BoardEvent.BOARD_VENT, _WHY.get(reading.board_vent, "the board vented by itself")
    if reading.connected and not view.connected:
        return BoardEvent.LINK_BACK, f"board link back (session {reading.session})"
    return BoardEvent.NONE, ""
