"""The conformance kit (board_conformance) against the board side of the protocol on a pty: it passes
against the virtual board's BoardCore and fails, naming the check and the reason, against each way a
board can misbehave (the BoardCore fault switches, or one of its rules broken). Each run goes through
the executable's main(), as a lab runs it; its table is what is asserted."""

from __future__ import annotations

import pytest

from board_fixtures import PtyBoard
from jam_controller import board_conformance
from jam_controller.boards import protocol as p
from jam_model.scene import default_scene

SCENE = default_scene()
SECONDS = 0.5          # s, each state rate measured this long (the kit's --seconds)


def run_kit(device, capsys, *extra) -> tuple[int, dict[str, tuple[str, str]]]:
    code = board_conformance.main(["--port", device.link, "--seconds", str(SECONDS), *extra])
    out = capsys.readouterr().out
    rows = {}
    for line in out.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("| ") and len(cells) == 3 and cells[0] not in ("check", "---"):
            rows[cells[0]] = (cells[1], cells[2])
    assert rows, out
    return code, rows


def failed(rows) -> dict[str, str]:
    return {name: detail for name, (outcome, detail) in rows.items() if outcome == "FAIL"}


@pytest.fixture
def make_board(tmp_path):
    boards = []

    def make(**core) -> PtyBoard:
        board = PtyBoard(SCENE, tmp_path / f"board{len(boards)}.link", **core)
        boards.append(board)
        return board
    yield make
    for board in boards:
        board.stop()


def test_the_kit_passes_against_the_virtual_board_and_exits_0(make_board, capsys, tmp_path):
    """The board runs in this (Python) test process: beside other tests on 2 cores it cannot keep 500 Hz
    (measured: 370 Hz with two CPU hogs), which is a fact of the test machine, not of the protocol; it
    offers 200 Hz here, and make bench measures the sustained 500 Hz stream (bench/bench_board_link.py)."""
    device = make_board(max_state_rate=200)
    report = tmp_path / "report.md"
    code, rows = run_kit(device, capsys, "--out", str(report))
    assert failed(rows) == {} and code == 0
    assert {outcome for outcome, _ in rows.values()} <= {"pass", "n/a"}
    expected = {"NOT_READY before HELLO", "handshake (version 2)", "initial state after HELLO", "STATE at 100 Hz",
                "STATE at 200 Hz", "SET_FIBERS applied", "SET_CHAMBERS applied", "whole command acknowledged",
                "HEARTBEAT feeds the watchdog", "refuse a setpoint above pressure_max", "refuse an unknown fiber",
                "refuse an unknown chamber", "refuse a vacuum level outside the range", "refuse a board-to-host frame",
                "refuse a HELLO of another version", "corrupted frames counted in rx_dropped", "VENT applied",
                "board watchdog vents", "STATE streams on after a vent", "a SET clears VENTED and WATCHDOG",
                "a new HELLO mid-session vents and starts over", "serves a version 1 host",
                "flags consistent with the outputs"}
    assert expected <= {name for name, (outcome, _) in rows.items() if outcome == "pass"}, rows
    assert "the board conforms" in report.read_text()
    assert device.core.vented                                 # the kit leaves the board vented


def test_the_kit_checks_the_hello_limits_of_a_board_that_has_them(make_board, capsys):
    device = make_board(max_state_rate=200, min_watchdog_ms=50)
    code, rows = run_kit(device, capsys)
    assert code == 0, failed(rows)
    assert rows["refuse a HELLO above max_state_rate"][0] == "pass"
    assert rows["refuse a HELLO below min_watchdog_ms"][0] == "pass"
    assert rows["STATE at 200 Hz"][0] == "pass"


def quantizes(core):
    core.quantize_pa = 100                     # holds 9037 Pa as 9000 Pa, declares 0 Pa


def drops_set_fibers(core):
    core.drop(p.FrameType.SET_FIBERS)


def refuses_hello(core):
    core.refuse_hello = True


def reports_vented(core):
    core.report_vented = True


def vents_by_itself_when_held(core):
    """An e-stop that trips 0.2 s into any command."""
    tick = core.tick
    held_since = {}

    def own_vent_tick(now):
        if not core.vented:
            start = held_since.setdefault(core.acked, now)
            if now - start > 0.2:
                core.own_vent()
        tick(now)
    core.tick = own_vent_tick


def trips_below_its_safe_maximum(core):
    handle = core.handle

    def tripping(frame, now):
        out = handle(frame, now)
        if any(sp > 0.5 * core.capabilities.pressure_max_pa for sp in core.setpoints):
            core.trip_overpressure()
        return out
    core.handle = tripping


def reboots_after_its_first_vent(core):
    handle = core.handle
    vents = []

    def rebooting(frame, now):
        out = handle(frame, now)
        if isinstance(frame, p.Vent) and core.session and not vents:
            vents.append(frame)
            core.reboot()
        return out
    core.handle = rebooting


def has_no_watchdog(core):
    core.tick = lambda now: None


@pytest.mark.parametrize("misbehave, core, check, reason", [
    (quantizes, {}, "SET_CHAMBERS applied", "chamber 0 setpoint 9000 Pa for 9037 Pa asked (declared resolution 0 Pa)"),
    (drops_set_fibers, {}, "SET_FIBERS applied", "no STATE acknowledged sequence 101 within 0.5 s"),
    (refuses_hello, {}, "handshake (version 2)", "answered with Error(sequence=0, code=4, detail=0), no CAPABILITIES"),
    (reports_vented, {}, "SET_FIBERS applied", "still VENTED"),
    (reports_vented, {}, "flags consistent with the outputs", "VENTED with outputs on"),
    (vents_by_itself_when_held, {}, "HEARTBEAT feeds the watchdog", "the board let go of the command while fed"),
    (trips_below_its_safe_maximum, {}, "flags consistent with the outputs", "OVERPRESSURE at setpoints"),
    (trips_below_its_safe_maximum, {}, "SET_CHAMBERS applied", "chamber 0 setpoint 0 Pa for 9037 Pa asked"),
    (reboots_after_its_first_vent, {}, "board watchdog vents", "NOT_READY: it lost its session"),
    (has_no_watchdog, {}, "board watchdog vents", "no WATCHDOG flag within 0.8 s of host silence"),
    (None, dict(versions=(1,)), "handshake (version 2)", "no answer to a version 2 HELLO; a version 1 HELLO is "
                                                         "answered: a version 1 board"),
    (None, dict(versions=(1,)), "refuse a HELLO of another version", "answered None, expected"),
], ids=["quantizes", "drops SET_FIBERS", "refuses HELLO", "reports VENTED (SET)", "reports VENTED (flags)",
        "vents by itself", "over-pressure below its maximum (flags)", "over-pressure below its maximum (SET)",
        "reboots (NOT_READY)", "no watchdog", "version 1 board", "version 1 board (versions)"])
def test_the_kit_fails_a_misbehaving_board_naming_the_check_and_the_reason(make_board, capsys, misbehave, core,
                                                                           check, reason):
    device = make_board(**core)
    if misbehave is not None:
        with device.lock:
            misbehave(device.core)
    code, rows = run_kit(device, capsys)
    assert code == 1
    assert check in failed(rows), (check, rows)
    assert reason in failed(rows)[check], failed(rows)[check]


def test_the_kit_says_why_it_cannot_open_a_port(tmp_path, capsys):
    code = board_conformance.main(["--port", str(tmp_path / "nothing-here")])
    assert code == 2 and "cannot open" in capsys.readouterr().err


def test_the_kit_has_a_help_that_names_its_options(capsys):
    with pytest.raises(SystemExit) as info:
        board_conformance.main(["--help"])
    assert info.value.code == 0
    text = capsys.readouterr().out
    assert "--port" in text and "--out" in text and "Conformance" in text
