"""Valve command validation: a command is accepted whole or rejected whole, with a reason."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings, strategies as st

from jam_controller.commands import CommandRejected, validate_command
from jam_model.channels import fiber_channel

FIBERS = [fiber_channel("seg0", j) for j in range(8)]
CHAMBERS = ["seg0"]
E = 82e3


def command(**changes):
    args = dict(sequence=7, fiber_names=["seg0/f1"], fiber_jammed=[True], vacuum_pressure=-10e3,
                chamber_names=["seg0"], chamber_pressure=[10e3], known_fibers=FIBERS,
                known_chambers=CHAMBERS, vacuum_limit=E, pressure_max=15e3)
    args.update(changes)
    return validate_command(**args)


def test_a_valid_command_is_returned_as_data():
    cmd = command()
    assert cmd.sequence == 7
    assert cmd.fibers == {"seg0/f1": True}
    assert cmd.vacuum_pressure == -10e3
    assert cmd.chambers == {"seg0": 10e3}


def test_zero_vacuum_without_jamming_keeps_the_level():
    cmd = command(fiber_jammed=[False], vacuum_pressure=0.0)
    assert cmd.vacuum_pressure is None


@pytest.mark.parametrize("changes, words", [
    ({"fiber_jammed": [True, False]}, ["fiber_names has 1", "fiber_jammed has 2"]),
    ({"chamber_pressure": []}, ["chamber_names has 1"]),
    ({"fiber_names": ["seg9/f0"]}, ["unknown fiber", "seg9/f0"]),
    ({"chamber_names": ["seg3"]}, ["unknown chamber", "seg3"]),
    ({"fiber_names": ["seg0/f1", "seg0/f1"], "fiber_jammed": [True, True]}, ["twice"]),
    ({"vacuum_pressure": float("nan")}, ["vacuum_pressure", "finite"]),
    ({"vacuum_pressure": float("inf")}, ["vacuum_pressure", "finite"]),
    ({"vacuum_pressure": -82e3}, ["vacuum_pressure", "-82000", ", 0 Pa past -E"]),
    ({"vacuum_pressure": -90e3}, ["vacuum_pressure", "got -90000 Pa, 8000 Pa past -E"]),
    ({"vacuum_pressure": 5e3}, ["vacuum_pressure", "(-82000, 0)"]),
    ({"vacuum_pressure": 0.0}, ["vacuum_pressure"]),
    ({"chamber_pressure": [float("inf")]}, ["seg0", "finite"]),
    ({"chamber_pressure": [float("nan")]}, ["seg0", "finite"]),
    ({"chamber_pressure": [float("-inf")]}, ["seg0", "finite"]),
    ({"chamber_pressure": [16e3]}, ["seg0", "[0, 15000]", "got 16000 Pa, 1000 Pa over"]),
    ({"chamber_pressure": [-1.0]}, ["seg0", "[0, 15000]"]),
])
def test_bad_commands_are_rejected_with_the_reason(changes, words):
    with pytest.raises(CommandRejected) as info:
        command(**changes)
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize("changes, ending", [
    ({"vacuum_pressure": 5e3}, "got 5000 Pa"),                 # inside -E: no "past -E" clause
    ({"vacuum_pressure": 0.0}, "got 0 Pa"),
    ({"chamber_pressure": [-1.0]}, "got -1 Pa"),               # under 0: no "over" clause
])
def test_a_value_on_the_safe_side_of_a_limit_is_not_said_to_be_past_it(changes, ending):
    with pytest.raises(CommandRejected) as info:
        command(**changes)
    assert str(info.value).endswith(ending), str(info.value)


@pytest.mark.parametrize("pressure", [0.0, -0.0, 5e-324, 0.5, 1.0, 15e3 - 1e-9, 15e3])
def test_chamber_pressures_on_and_inside_the_closed_limits_are_accepted(pressure):
    assert command(chamber_pressure=[pressure]).chambers == {"seg0": pressure}


@pytest.mark.parametrize("vacuum", [math.nextafter(-E, 0.0), -1.0, -5e-324])
def test_vacuum_just_inside_the_open_limits_is_accepted(vacuum):
    assert command(vacuum_pressure=vacuum).vacuum_pressure == vacuum


PMAX = 15e3
SPECIAL = [float("nan"), float("inf"), float("-inf"), 0.0, -0.0, 5e-324, -5e-324, 1e300, -1e300]


def around(low, high):
    """The range, its boundaries and their float neighbours, special values and anything else."""
    edges = [low, high, math.nextafter(low, -math.inf), math.nextafter(low, math.inf),
             math.nextafter(high, -math.inf), math.nextafter(high, math.inf)]
    return st.one_of(st.floats(low, high), st.sampled_from(edges + SPECIAL), st.floats())


def should_accept(vacuum, pressure, jam):
    """The documented rule, written independently of the validator."""
    pressure_ok = math.isfinite(pressure) and 0.0 <= pressure <= PMAX
    vacuum_ok = (vacuum == 0.0 and not jam) or (math.isfinite(vacuum) and -E < vacuum < 0.0)
    return pressure_ok and vacuum_ok


@settings(max_examples=400, deadline=None)
@given(vacuum=around(-E, 0.0), pressure=around(0.0, PMAX), jam=st.booleans())
def test_accepted_if_and_only_if_within_the_limits(vacuum, pressure, jam):
    try:
        cmd = command(vacuum_pressure=vacuum, chamber_pressure=[pressure], fiber_jammed=[jam])
    except CommandRejected:
        assert not should_accept(vacuum, pressure, jam), (vacuum, pressure, jam)
        return
    assert should_accept(vacuum, pressure, jam), (vacuum, pressure, jam)
    assert cmd.chambers == {"seg0": pressure}
    assert cmd.fibers == {"seg0/f1": jam}
    assert cmd.vacuum_pressure == (None if vacuum == 0.0 else vacuum)


@settings(max_examples=100, deadline=None)
@given(vacuum=st.floats(-E, 0.0, exclude_min=True, exclude_max=True), pressure=st.floats(0.0, PMAX))
def test_every_value_in_the_range_is_accepted(vacuum, pressure):
    """Vacuum in the open (-E, 0), chamber pressure in the closed [0, pressure_max]: the half of the
    property that a validator rejecting everything fails."""
    cmd = command(vacuum_pressure=vacuum, chamber_pressure=[pressure])
    assert cmd.vacuum_pressure == vacuum and cmd.chambers == {"seg0": pressure}


def _per_fiber(**kw):
    from jam_controller.commands import validate_command

    args = dict(sequence=1, fiber_names=["seg0/f0", "seg0/f1"], fiber_jammed=[True, False], vacuum_pressure=-10e3,
                chamber_names=["seg0"], chamber_pressure=[5e3], known_fibers=["seg0/f0", "seg0/f1"],
                known_chambers=["seg0"], vacuum_limit=82e3, pressure_max=15e3)
    args.update(kw)
    return validate_command(**args)


def test_per_fiber_vacuum_only_where_the_board_has_it_and_within_its_range():
    import pytest

    from jam_controller.commands import CommandRejected

    assert _per_fiber().fiber_vacuum == {}
    with pytest.raises(CommandRejected, match="one vacuum supply"):
        _per_fiber(fiber_vacuum=[-20e3, 0.0])
    ok = _per_fiber(fiber_vacuum=[-20e3, 0.0], per_fiber_vacuum=True)
    assert ok.fiber_vacuum == {"seg0/f0": -20e3}
    for bad, words in (([-20e3], "has 1 entries"), ([-82e3, 0.0], "must be in (-82000, 0)"),
                       ([0.0, 0.0], "must be in"), ([-20e3, -5e3], "free fiber"), ([float("nan"), 0.0], "must be in")):
        with pytest.raises(CommandRejected, match=None) as info:
            _per_fiber(fiber_vacuum=bad, per_fiber_vacuum=True)
        assert words in str(info.value), (bad, str(info.value))


def test_the_boards_declared_vacuum_range_bounds_the_vacuum_inside_minus_e():
    board = (-20e3, -5e3)                                       # Pa gauge: deepest, shallowest the board takes
    for vacuum in (-20e3, -12e3, -5e3):                         # its closed bounds are accepted
        assert command(vacuum_pressure=vacuum, vacuum_range=board).vacuum_pressure == vacuum
    for vacuum in (-20e3 - 1, -4999.0, -30e3):                  # inside (-E, 0), outside the board's range
        with pytest.raises(CommandRejected, match=r"\[-20000, -5000\] Pa gauge \(the vacuum range the board"):
            command(vacuum_pressure=vacuum, vacuum_range=board)
    assert command(vacuum_pressure=0.0, fiber_jammed=[False], vacuum_range=board).vacuum_pressure is None
