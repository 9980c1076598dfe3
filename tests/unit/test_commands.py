"""Valve command validation: a command is accepted whole or rejected whole, with a reason."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings, strategies as st

from jam_controller.commands import CommandRejected, validate_command

FIBERS = [f"seg0/f{j}" for j in range(8)]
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
    ({"vacuum_pressure": -82e3}, ["vacuum_pressure", "-82000", "0 Pa past -E"]),
    ({"vacuum_pressure": 5e3}, ["vacuum_pressure", "(-82000, 0)"]),
    ({"vacuum_pressure": 0.0}, ["vacuum_pressure"]),
    ({"chamber_pressure": [float("inf")]}, ["seg0", "finite"]),
    ({"chamber_pressure": [16e3]}, ["seg0", "[0, 15000]", "1000 Pa over"]),
    ({"chamber_pressure": [-1.0]}, ["seg0", "[0, 15000]"]),
])
def test_bad_commands_are_rejected_with_the_reason(changes, words):
    with pytest.raises(CommandRejected) as info:
        command(**changes)
    for word in words:
        assert word in str(info.value)


@settings(max_examples=200, deadline=None)
@given(vacuum=st.floats(allow_nan=True, allow_infinity=True),
       pressure=st.floats(allow_nan=True, allow_infinity=True),
       jam=st.booleans())
def test_anything_accepted_is_within_the_limits(vacuum, pressure, jam):
    try:
        cmd = command(vacuum_pressure=vacuum, chamber_pressure=[pressure], fiber_jammed=[jam])
    except CommandRejected:
        return
    assert 0.0 <= cmd.chambers["seg0"] <= 15e3
    if cmd.vacuum_pressure is not None:
        assert -E < cmd.vacuum_pressure < 0.0 and math.isfinite(cmd.vacuum_pressure)
    else:
        assert not jam
