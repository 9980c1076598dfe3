"""Unit-test set-up: every report the execution policy makes, in any unit test, names the event that
its line tells (TrackerUpdate.event), and a failure due to faults carries them."""

from __future__ import annotations

import pytest

# The opening words of each kind of line (longest first where one begins another), for this check only:
# programs read the event, people the line.
OPENINGS = (
    ("reached within the achievable", "ACHIEVABLE"), ("reached", "REACHED"), ("held open loop", "OPEN_LOOP"),
    ("held on the model", "ON_MODEL"), ("failed: the board is vented", "FAILED_VENTED"),
    ("failed: valve fault", "FAILED_FAULT"), ("failed: sensor fault", "FAILED_FAULT"), ("failed", "FAILED"),
    ("stopped", "STOPPED"), ("released", "RELEASED"), ("holding blind", "BLIND"),
    ("holding: valve_state back", "STATES_BACK"), ("settling: the board reports command", "COMMAND_LOST"),
    ("settling: the board is commanded by", "FOREIGN_OWNER"), ("holding: measured fibers differ", "FIBERS_OFF_PLAN"),
    ("holding within the achievable", "LIMITED"), ("holding: trim", "TRIM"), ("trim ", "TRIM"),
    ("measured tip", "TIP_NOTE"), ("settling on the model", "TIPS_MISSING"), ("holding on the model", "TIPS_MISSING"),
    ("settling: tip measurements back", "TIPS_BACK"), ("holding: tip measurements back", "TIPS_BACK"),
    ("re-planning", "REPLANNING"),
)


def check_event(update) -> None:
    from jam_controller.execution import Event
    from jam_controller.faults import VENT_CODES, FaultCode

    if not update.report:
        assert update.event is None, update
        return
    kind = next((name for opening, name in OPENINGS if update.report.startswith(opening)), None)
    assert kind is not None, f"a line of no known kind: {update.report!r}"
    assert update.event is Event[kind], (update.event, update.report)
    if update.event is Event.FAILED_VENTED:
        assert all(f.code in VENT_CODES for f in update.faults), update.faults
    if update.event is Event.FAILED_FAULT:
        assert len(update.faults) == 1 and update.faults[0].code in (FaultCode.STUCK, FaultCode.SENSOR), update
    if update.event not in (Event.FAILED_VENTED, Event.FAILED_FAULT):
        assert update.faults == (), update


@pytest.fixture(autouse=True)
def every_report_names_its_event(monkeypatch):
    from jam_controller.execution import ExecutionTracker

    for name in ("update", "tick", "stop", "release"):
        original = getattr(ExecutionTracker, name)

        def checked(self, *args, _original=original, **kwargs):
            update = _original(self, *args, **kwargs)
            check_event(update)
            return update

        monkeypatch.setattr(ExecutionTracker, name, checked)
    yield
