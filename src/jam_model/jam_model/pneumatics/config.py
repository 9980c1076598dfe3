"""The board's configuration: chambers, fiber lines, reservoir, valves, sensors (all validated)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

from ..params import OgdenParams
from ._checks import (ATMOSPHERE, DEFAULT_INNER_RADIUS, DEFAULT_LENGTH, DEFAULT_TUBING_VOLUME,
                      FIBER_STUCK_MODES, R_AIR, REGULATOR_STUCK_MODES, RESERVOIR, T_REF, ModelError,
                      _CHAMBER_NAME, _FIBER_NAME, _check_bool, _check_choice, _check_real)

from .volumes import LinearStretch, OgdenStretch, SegmentVolume
from ..channels import fiber_channel, fiber_channels

__all__ = ["ChamberSpec", "FiberSpec", "PneumaticConfig"]


@dataclass(frozen=True)
class ChamberSpec:
    """One inflatable chamber (one per segment) behind a proportional pressure regulator.

    Volume law (``volumes``), the first that applies; the tubing adds a fixed volume:

    * ``volume_law(p_gauge, jammed) -> (V, dV/dp, d2V/dp2)``, a law with a ``fibers`` attribute
      (e.g. ``volumes.MembraneVolume``);
    * otherwise ``volumes.SegmentVolume``: pi R^2 s, the arc length s of the pattern of
      ``fibers`` (at ``fiber_angles``, rad) and the free stretch of the Ogden law of Note S3 if
      ``ogden`` is given (with ``wall_thickness``), else lam = 1 + p/stretch_modulus (p >= 0),
      exp(p/stretch_modulus) below. No fibers: the chamber extends freely (s = lam L).

    The regulator opening u = clip((setpoint - p)/regulator_band, -1, 1)
    connects the chamber to the supply (u > 0) or the exhaust to atmosphere (u < 0) through a
    sonic conductance u * regulator_conductance.
    """

    name: str = "seg0"
    inner_radius: float = DEFAULT_INNER_RADIUS  # m, R
    length: float = DEFAULT_LENGTH  # m, L
    stretch_modulus: float = 30e3  # Pa: lam = 1 + p/K (secant of the Ogden law at 10 kPa)
    volume_law: Callable | None = None  # (p_gauge, jammed) -> (m^3, m^3/Pa, m^3/Pa^2), with .fibers
    fibers: tuple[str, ...] = ()  # the segment's fiber channels: their pattern sets the arc length
    fiber_angles: tuple[float, ...] = ()  # rad, one per fiber (default: evenly spaced from 0)
    ogden: OgdenParams | None = None  # Note S3 material: free stretch from eq 28 instead of the linear law
    wall_thickness: float = 1.2e-3  # m, T of eq 28 (only with ogden)
    tubing_volume: float = DEFAULT_TUBING_VOLUME  # m^3
    regulator_conductance: float = 5e-9  # m^3/(s Pa), fully open, both supply and exhaust paths
    regulator_band: float = 2e3  # Pa, proportional band: full opening at |error| >= band
    leak_conductance: float = 0.0  # m^3/(s Pa), fault: orifice to atmosphere
    stuck: str | None = None  # fault: None | "closed" | "supply" | "exhaust"
    initial_pressure: float = 0.0  # Pa gauge
    initial_setpoint: float = 0.0  # Pa gauge

    @property
    def rest_volume(self) -> float:
        """pi R^2 L (m^3), the chamber volume at lam = 1."""
        return math.pi * self.inner_radius**2 * self.length

    def __post_init__(self):
        if not isinstance(self.name, str) or not _CHAMBER_NAME.match(self.name) or self.name == RESERVOIR:
            raise ModelError(
                f"chamber name = {self.name!r} must match [A-Za-z_][A-Za-z0-9_]* and not be {RESERVOIR!r}")
        n = f"chamber {self.name}"
        _check_real(f"{n} inner_radius", self.inner_radius, 0.0, 1.0, True, False, "m")
        _check_real(f"{n} length", self.length, 0.0, 10.0, True, False, "m")
        _check_real(f"{n} stretch_modulus", self.stretch_modulus, 0.0, 1e9, True, False, "Pa")
        _check_real(f"{n} tubing_volume", self.tubing_volume, 0.0, 1.0, False, False, "m^3")
        _check_real(f"{n} regulator_conductance", self.regulator_conductance, 0.0, 1e-5, True, False,
                    "m^3/(s Pa)")
        _check_real(f"{n} regulator_band", self.regulator_band, 0.0, 1e6, True, False, "Pa")
        _check_real(f"{n} leak_conductance", self.leak_conductance, 0.0, 1e-5, False, False, "m^3/(s Pa)")
        _check_choice(f"{n} stuck", self.stuck, REGULATOR_STUCK_MODES)
        _check_real(f"{n} initial_setpoint", self.initial_setpoint, 0.0, math.inf, False, False, "Pa")
        _check_real(f"{n} initial_pressure", self.initial_pressure, -ATMOSPHERE, math.inf, True, False, "Pa")
        if self.volume_law is not None and not (callable(self.volume_law) and hasattr(self.volume_law, "fibers")):
            raise ModelError(f"{n} volume_law = {self.volume_law!r} must be callable (p, jammed) with a "
                             f"'fibers' attribute")
        fibers = (self.fibers,) if isinstance(self.fibers, str) else self.fibers
        object.__setattr__(self, "fibers", tuple(fibers))
        angles = tuple(self.fiber_angles) or tuple(2.0 * math.pi * j / len(self.fibers)
                                                   for j in range(len(self.fibers)))
        if len(angles) != len(self.fibers):
            raise ModelError(f"{n}: {len(angles)} fiber_angles for {len(self.fibers)} fibers")
        object.__setattr__(self, "fiber_angles", tuple(
            _check_real(f"{n} fiber_angles[{j}]", a, unit="rad") for j, a in enumerate(angles)))
        if self.ogden is not None and not isinstance(self.ogden, OgdenParams):
            raise ModelError(f"{n} ogden = {self.ogden!r} must be an OgdenParams or None")
        _check_real(f"{n} wall_thickness", self.wall_thickness, 0.0, self.inner_radius, True, True, "m")
        law = self.volume_law
        if law is None:
            stretch = (LinearStretch(self.stretch_modulus) if self.ogden is None else
                       OgdenStretch(self.ogden, self.inner_radius, self.wall_thickness))
            law = SegmentVolume(stretch, self.inner_radius, self.length, self.fiber_angles, self.fibers)
        object.__setattr__(self, "_law", law)

    @property
    def law(self):
        """The volume law in use."""
        return self._law


@dataclass(frozen=True)
class FiberSpec:
    """One jamming fiber's vacuum sleeve, its tubing, and its 3/2 valve (vacuum | vent)."""

    name: str = "seg0/f0"  # "<segment>/f<j>" by convention, or a standalone name ("fiber0")
    sleeve_volume: float = 1e-7  # m^3
    tubing_volume: float = DEFAULT_TUBING_VOLUME  # m^3, lumped with the sleeve
    valve_conductance: float = 1e-9  # m^3/(s Pa), sonic conductance of the 3/2 valve (each way)
    leak_conductance: float = 0.0  # m^3/(s Pa), fault: orifice to atmosphere
    stuck: str | None = None  # fault: None | "vacuum" | "vent"
    initial_pressure: float = 0.0  # Pa gauge
    initially_jammed: bool = False  # valve position at t = 0 (True: open to the reservoir)

    @property
    def volume(self) -> float:
        return self.sleeve_volume + self.tubing_volume

    def __post_init__(self):
        if not isinstance(self.name, str) or not _FIBER_NAME.match(self.name) or self.name == RESERVOIR:
            raise ModelError(f"fiber name = {self.name!r} must look like '<segment>/f<j>' (e.g. 'seg0/f3') "
                             f"or be a plain name (e.g. 'fiber0'), and not {RESERVOIR!r}")
        n = f"fiber {self.name}"
        _check_real(f"{n} sleeve_volume", self.sleeve_volume, 0.0, 1.0, True, False, "m^3")
        _check_real(f"{n} tubing_volume", self.tubing_volume, 0.0, 1.0, False, False, "m^3")
        _check_real(f"{n} valve_conductance", self.valve_conductance, 0.0, 1e-5, True, False, "m^3/(s Pa)")
        _check_real(f"{n} leak_conductance", self.leak_conductance, 0.0, 1e-5, False, False, "m^3/(s Pa)")
        _check_choice(f"{n} stuck", self.stuck, FIBER_STUCK_MODES)
        _check_real(f"{n} initial_pressure", self.initial_pressure, -ATMOSPHERE, math.inf, True, False, "Pa")
        _check_bool(f"{n} initially_jammed", self.initially_jammed)


def _default_chambers():
    return (ChamberSpec("seg0", fibers=fiber_channels("seg0", 8)),)


def _default_fibers():
    return tuple(FiberSpec(fiber_channel("seg0", j)) for j in range(8))


@dataclass(frozen=True)
class PneumaticConfig:
    """The whole board. Defaults: one segment "seg0" with 8 fibers (the default actuator)."""

    chambers: tuple[ChamberSpec, ...] = field(default_factory=_default_chambers)
    fibers: tuple[FiberSpec, ...] = field(default_factory=_default_fibers)
    supply_pressure: float = 50e3  # Pa gauge, chamber supply
    atmosphere: float = ATMOSPHERE  # Pa absolute
    temperature: float = T_REF  # K, isothermal gas
    gas_constant: float = R_AIR  # J/(kg K)
    reservoir_volume: float = 1e-3  # m^3
    reservoir_initial: float = -80e3  # Pa gauge
    reservoir_leak: float = 0.0  # m^3/(s Pa), fault: orifice to atmosphere
    pump_speed: float = 1e-4  # m^3/s volumetric speed at the inlet (6 L/min); 0: no pump
    pump_ultimate: float = -80e3  # Pa gauge, initial vacuum level the reservoir is regulated to
    pump_on: bool = True  # initial pump state
    vacuum_bleed_conductance: float = 5e-9  # m^3/(s Pa): the vacuum regulator's relief from atmosphere
    vacuum_band: float = 2e3  # Pa, proportional band of the relief (fully open at level - band)
    valve_delay: float = 4e-3  # s, a commanded change takes effect after this
    critical_ratio: float = 0.3  # b of ISO 6358, all restrictions
    laminar_ratio: float = 0.999  # r_lam: laminar (linear) branch above this pressure ratio
    sensor_rate: float = 100.0  # Hz, pressure sensor sampling
    noise_std: float = 20.0  # Pa, Gaussian sensor noise (0 allowed)

    def __post_init__(self):
        for fname in ("chambers", "fibers"):
            val = getattr(self, fname)
            if isinstance(val, (str, bytes)) or not isinstance(val, (tuple, list)):
                raise ModelError(f"{fname} = {val!r} must be a tuple of specs")
            object.__setattr__(self, fname, tuple(val))
        for c in self.chambers:
            if not isinstance(c, ChamberSpec):
                raise ModelError(f"chambers entry {c!r} must be a ChamberSpec")
        for f in self.fibers:
            if not isinstance(f, FiberSpec):
                raise ModelError(f"fibers entry {f!r} must be a FiberSpec")
        if not self.chambers and not self.fibers:
            raise ModelError("chambers and fibers are both empty: the board has no channel")
        names = [c.name for c in self.chambers] + [f.name for f in self.fibers]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ModelError(f"channel names must be unique, repeated: {dup}")
        atm = _check_real("atmosphere", self.atmosphere, 1e3, 1e6, False, False, "Pa absolute")
        sup = _check_real("supply_pressure", self.supply_pressure, 0.0, 1e6, True, False, "Pa gauge")
        _check_real("temperature", self.temperature, 150.0, 500.0, False, False, "K")
        _check_real("gas_constant", self.gas_constant, 0.0, 1e5, True, False, "J/(kg K)")
        _check_real("reservoir_volume", self.reservoir_volume, 0.0, 10.0, True, False, "m^3")
        _check_real("reservoir_initial", self.reservoir_initial, -atm, 0.0, True, False, "Pa gauge")
        _check_real("reservoir_leak", self.reservoir_leak, 0.0, 1e-5, False, False, "m^3/(s Pa)")
        _check_real("pump_speed", self.pump_speed, 0.0, 1.0, False, False, "m^3/s")
        _check_real("pump_ultimate", self.pump_ultimate, -atm, 0.0, True, False, "Pa gauge")
        _check_bool("pump_on", self.pump_on)
        _check_real("vacuum_bleed_conductance", self.vacuum_bleed_conductance, 0.0, 1e-5, False, False,
                    "m^3/(s Pa)")
        _check_real("vacuum_band", self.vacuum_band, 0.0, 1e6, True, False, "Pa")
        _check_real("valve_delay", self.valve_delay, 0.0, 1.0, False, False, "s")
        b = _check_real("critical_ratio", self.critical_ratio, 0.0, 1.0, True, True)
        _check_real("laminar_ratio", self.laminar_ratio, b, 1.0, True, True)
        _check_real("sensor_rate", self.sensor_rate, 0.0, 1e5, True, False, "Hz")
        _check_real("noise_std", self.noise_std, 0.0, 1e5, False, False, "Pa")
        fiber_names = {f.name for f in self.fibers}
        for c in self.chambers:
            if c.law is not None:
                missing = [f for f in c.law.fibers if f not in fiber_names]
                if missing:
                    raise ModelError(f"chamber {c.name}: its volume law reads fiber(s) {missing!r} that the "
                                     f"board does not have")
            _check_real(f"chamber {c.name} initial_setpoint", c.initial_setpoint, 0.0, sup, False, False,
                        "Pa gauge (0 to supply_pressure)")
            _check_real(f"chamber {c.name} initial_pressure", c.initial_pressure, -atm, sup, True, False,
                        "Pa gauge")
        for f in self.fibers:
            _check_real(f"fiber {f.name} initial_pressure", f.initial_pressure, -atm, sup, True, False,
                        "Pa gauge")

    @classmethod
    def for_segments(cls, segments: Sequence[str] = ("seg0",), fibers_per_segment: int | Sequence[int] = 8,
                     chamber: Mapping | None = None, fiber: Mapping | None = None, **kwargs):
        """Default chambers/fibers for named segments; ``chamber``/``fiber``: spec field overrides."""
        if isinstance(segments, str):
            segments = (segments,)
        segments = tuple(segments)
        if isinstance(fibers_per_segment, (int, np.integer)) and not isinstance(fibers_per_segment, bool):
            counts = (int(fibers_per_segment),) * len(segments)
        else:
            counts = tuple(fibers_per_segment)
        if len(counts) != len(segments):
            raise ModelError(f"fibers_per_segment has {len(counts)} entries, segments has {len(segments)}")
        for s, n in zip(segments, counts):
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 0 <= n <= 64:
                raise ModelError(f"fibers_per_segment for {s!r} = {n!r} must be an integer in [0, 64]")
        chambers = tuple(ChamberSpec(name=s, **{"fibers": fiber_channels(s, n), **dict(chamber or {})})
                         for s, n in zip(segments, counts))
        fibers = tuple(FiberSpec(name=fiber_channel(s, j), **dict(fiber or {}))
                       for s, n in zip(segments, counts) for j in range(n))
        return cls(chambers=chambers, fibers=fibers, **kwargs)

