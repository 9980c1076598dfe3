"""Validation of valve commands, apart from the middleware (plain data in, plain data out).

In the spirit of ros2_controllers' forward command controller: a command is checked whole
before anything of it is applied; the first problem found is the reason it is rejected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

__all__ = ["BoardCommand", "CommandRejected", "validate_command"]


class CommandRejected(ValueError):
    """A command that is refused whole; the message says why."""


@dataclass(frozen=True)
class BoardCommand:
    """A validated command: what to change on the board (names not listed keep their state)."""

    sequence: int
    fibers: Mapping[str, bool] = field(default_factory=dict)      # name -> connect to vacuum
    vacuum_pressure: float | None = None                          # Pa gauge, None: keep the level
    chambers: Mapping[str, float] = field(default_factory=dict)   # name -> setpoint, Pa gauge
    fiber_vacuum: Mapping[str, float] = field(default_factory=dict)  # jammed fiber -> its own vacuum, Pa gauge


def _unique_known(kind: str, names: Sequence[str], known: Sequence[str]) -> None:
    seen = set()
    known_set = set(known)
    for name in names:
        if name not in known_set:
            raise CommandRejected(f"unknown {kind} {name!r}; the board has {list(known)}")
        if name in seen:
            raise CommandRejected(f"{kind} {name!r} is listed twice")
        seen.add(name)


def validate_command(*, sequence: int, fiber_names: Sequence[str], fiber_jammed: Sequence[bool],
                     vacuum_pressure: float, chamber_names: Sequence[str],
                     chamber_pressure: Sequence[float], known_fibers: Sequence[str],
                     known_chambers: Sequence[str], vacuum_limit: float,
                     pressure_max: float, fiber_vacuum: Sequence[float] = (),
                     per_fiber_vacuum: bool = False,
                     vacuum_range: tuple[float, float] | None = None) -> BoardCommand:
    """Check a command against the board; return it as a :class:`BoardCommand` or raise.

    - names known and unique, parallel arrays of equal length;
    - every value finite;
    - vacuum in (-vacuum_limit, 0) Pa gauge when any fiber is jammed (vacuum_limit is the
      silicone's modulus E: at -E the interface thickness reaches zero); 0 means "keep the
      current level" and is accepted only when no fiber is jammed by this command; with
      ``vacuum_range`` (the board's declared (deepest, shallowest) level, Pa gauge) also inside it;
    - chamber setpoints in [0, pressure_max] Pa gauge.
    """
    if len(fiber_names) != len(fiber_jammed):
        raise CommandRejected(f"fiber_names has {len(fiber_names)} entries but fiber_jammed has "
                              f"{len(fiber_jammed)}")
    if len(chamber_names) != len(chamber_pressure):
        raise CommandRejected(f"chamber_names has {len(chamber_names)} entries but chamber_pressure "
                              f"has {len(chamber_pressure)}")
    _unique_known("fiber", fiber_names, known_fibers)
    _unique_known("chamber", chamber_names, known_chambers)
    vacuum = float(vacuum_pressure)
    if not math.isfinite(vacuum):
        raise CommandRejected(f"vacuum_pressure must be finite, got {vacuum}")
    jams = any(bool(j) for j in fiber_jammed)
    if vacuum == 0.0 and not jams:
        vacuum_level = None
    elif not -vacuum_limit < vacuum < 0.0:
        raise CommandRejected(
            f"vacuum_pressure must be in ({-vacuum_limit:.6g}, 0) Pa gauge (the silicone's modulus "
            f"E = {vacuum_limit:.6g} Pa bounds it), got {vacuum:.6g} Pa"
            + (f", {(-vacuum - vacuum_limit):.6g} Pa past -E" if vacuum <= -vacuum_limit else ""))
    elif vacuum_range is not None and not vacuum_range[0] <= vacuum <= vacuum_range[1]:
        raise CommandRejected(
            f"vacuum_pressure must be in [{vacuum_range[0]:.6g}, {vacuum_range[1]:.6g}] Pa gauge (the vacuum range "
            f"the board declares), got {vacuum:.6g} Pa")
    else:
        vacuum_level = vacuum
    chambers = {}
    for name, value in zip(chamber_names, chamber_pressure):
        value = float(value)
        if not math.isfinite(value):
            raise CommandRejected(f"chamber_pressure of {name!r} must be finite, got {value}")
        if not 0.0 <= value <= pressure_max:
            raise CommandRejected(
                f"chamber_pressure of {name!r} must be in [0, {pressure_max:.6g}] Pa gauge (the safe "
                f"maximum), got {value:.6g} Pa"
                + (f", {value - pressure_max:.6g} Pa over" if value > pressure_max else ""))
        chambers[name] = value
    fibers = {name: bool(j) for name, j in zip(fiber_names, fiber_jammed)}
    vacuums = {}
    if len(fiber_vacuum):
        if not per_fiber_vacuum:
            raise CommandRejected(f"fiber_vacuum has {len(fiber_vacuum)} entries but this board has one vacuum "
                                  f"supply (no per-fiber vacuum): send it empty")
        if len(fiber_vacuum) != len(fiber_names):
            raise CommandRejected(f"fiber_vacuum has {len(fiber_vacuum)} entries but fiber_names has "
                                  f"{len(fiber_names)}")
        for name, value in zip(fiber_names, fiber_vacuum):
            value = float(value)
            if fibers[name] and not -vacuum_limit < value < 0.0:
                raise CommandRejected(f"fiber_vacuum of jammed fiber {name!r} must be in ({-vacuum_limit:.6g}, 0) "
                                      f"Pa gauge, got {value:.6g} Pa")
            if fibers[name] and vacuum_range is not None and not vacuum_range[0] <= value <= vacuum_range[1]:
                raise CommandRejected(f"fiber_vacuum of jammed fiber {name!r} must be in [{vacuum_range[0]:.6g}, "
                                      f"{vacuum_range[1]:.6g}] Pa gauge (the board's vacuum range), got {value:.6g} Pa")
            if not fibers[name] and value != 0.0:
                raise CommandRejected(f"fiber_vacuum of free fiber {name!r} must be 0, got {value:.6g} Pa")
            if fibers[name]:
                vacuums[name] = value
    return BoardCommand(sequence=int(sequence), fibers=fibers, vacuum_pressure=vacuum_level,
                        chambers=chambers, fiber_vacuum=vacuums)
