"""One command source at a time: the owner policy, the gate's heartbeat per source, and the
planner's count of live drivers."""

from __future__ import annotations

from jam_controller.command_gate import Action, CommandGate, VentReason
from jam_controller.command_owner import CommandOwner, Verdict
from jam_controller.commands import BoardCommand
from jam_controller.live_writers import LiveWriters


def test_the_first_source_claims_a_free_board_and_another_is_refused_naming_both():
    owner = CommandOwner()
    assert owner.check("/jam/planner:a", 1) == (Verdict.ACCEPT, None)
    owner.claimed("/jam/planner:a", 1)
    verdict, why = owner.check("/jam/planner:b", 7)
    assert verdict == Verdict.FOREIGN and "'/jam/planner:a'" in why and "'/jam/planner:b'" in why
    verdict, why = owner.check("", 7)
    assert verdict == Verdict.FOREIGN and "anonymous" in why
    assert owner.check("/jam/planner:a", 2) == (Verdict.ACCEPT, None)


def test_a_vent_is_accepted_from_anybody_and_frees_the_board_once_vented():
    owner = CommandOwner()
    owner.claimed("a", 5)
    assert owner.check("b", 1, vent=True) == (Verdict.ACCEPT, None)
    owner.release()
    assert owner.owner is None and owner.check("b", 1) == (Verdict.ACCEPT, None)
    owner.claimed("b", 1)
    assert owner.check("a", 6)[0] == Verdict.FOREIGN


def test_the_owners_sequence_never_goes_back_and_a_heartbeat_repeats_it():
    owner = CommandOwner()
    owner.claimed("a", 1008)
    assert owner.check("a", 1008) == (Verdict.ACCEPT, None)
    verdict, why = owner.check("a", 6)
    assert verdict == Verdict.BACKWARDS and "6 after 1008" in why


def test_a_new_sources_first_command_is_never_a_heartbeat_of_the_old_plan():
    """A restarted planner starts again at sequence 1: the same sequence and content as its predecessor's
    first command are a new command from it (applied), but a heartbeat from the same source."""
    gate = CommandGate(command_timeout=1.0)
    command = BoardCommand(sequence=1, fibers={"seg0/f0": True}, vacuum_pressure=-10e3, chambers={"seg0": 5e3})
    assert gate.on_command(command, 0.0, "old") == Action.APPLY
    gate.applied(command, 0.0, "old")
    assert gate.on_command(command, 0.1, "old") == Action.HEARTBEAT
    gate.on_vent(VentReason.WATCHDOG, 2.0)
    assert gate.on_command(command, 2.1, "old") == Action.IGNORED_VENTED      # the vent sticks for the old one
    assert gate.on_command(command, 2.2, "new") == Action.APPLY               # a new planner's first command


def test_live_writers_count_only_those_heard_within_the_window():
    writers = LiveWriters(window=2.0)
    writers.heard("driver a", 0.0)
    writers.heard("driver b", 1.0)
    assert writers.alive(1.5) == 2
    assert writers.alive(2.5) == 1           # a lasts heard at 0 s: gone (a killed driver whose lease still runs)
    writers.heard("driver a", 3.0)
    assert writers.alive(3.0) == 2


def test_after_a_vent_an_older_command_of_the_same_source_is_refused_a_new_source_is_not():
    owner = CommandOwner()
    owner.claimed("a", 105879)
    owner.vent_command("a", 105880)                  # a's stop
    owner.release()
    verdict, why = owner.check("a", 105879)          # its older command, resent after the vent
    assert verdict == Verdict.BACKWARDS and "105879 after 105880" in why
    assert owner.check("a", 105881) == (Verdict.ACCEPT, None)
    assert owner.check("restarted", 1) == (Verdict.ACCEPT, None)    # a restarted planner starts again at 1
    owner.claimed("restarted", 1)
    assert owner.released is None


def test_a_vent_command_on_a_free_board_still_orders_that_sources_later_commands():
    owner = CommandOwner()
    owner.claimed("a", 57)
    owner.release()                                  # the watchdog vented
    owner.vent_command("a", 60)
    owner.release()
    assert owner.check("a", 59)[0] == Verdict.BACKWARDS and owner.check("a", 60) == (Verdict.ACCEPT, None)
    owner.vent_command("b", 3)                       # a vent of another source does not move a's sequences
    assert owner.released == ("a", 60)
