"""The Modbus register map of ``board:=modbus`` (pure: no I/O, no rclpy).

Every scene channel is named with its addresses (docs/modbus.md)::

    modbus.map.fibers:                   [seg0/f0, seg0/f1, ...]   # every scene fiber, once
    modbus.map.fiber_coils:              [0, 1, ...]               # coil: 1 = sleeve to vacuum, 0 = vent
    modbus.map.fiber_pressure_registers: [8, 9, ...]               # input register: measured sleeve
    modbus.map.chambers:                 [seg0]                    # every scene chamber, once
    modbus.map.chamber_setpoint_registers: [0]                     # holding register: setpoint
    modbus.map.chamber_pressure_registers: [0]                     # input register: measured chamber

Values in registers are counts: ``Pa = offset + scale * count`` (``*_scale`` Pa per count,
``*_offset`` Pa at count 0; one value for the whole group or one per channel), counts are uint16,
or int16 with ``modbus.map.signed``. Optional: a vacuum setpoint holding register, a supply
(reservoir) pressure input register, and a vent coil (1: the device vents every output); without
a vent coil a vent writes the safe state (every fiber coil 0, every chamber setpoint 0 Pa).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

__all__ = ["Channel", "MapError", "RegisterMap", "Scaled", "load_map_file", "spans"]

MAX_ADDRESS = 65535
MAX_READ_REGISTERS = 125       # Modbus: registers per read request (FC 3, 4)
MAX_READ_COILS = 2000          # Modbus: coils per read request (FC 1)
MAX_WRITE_REGISTERS = 123      # Modbus: registers per write request (FC 16)
MAX_WRITE_COILS = 1968         # Modbus: coils per write request (FC 15)


class MapError(ValueError):
    """A register map that does not fit the scene or Modbus; the message is one sentence."""


@dataclass(frozen=True)
class Scaled:
    """One register: Pa = offset (Pa) + scale (Pa per count) * count."""

    address: int          # register address, 0-based as on the wire
    scale: float          # Pa per count, != 0
    offset: float         # Pa at count 0

    def to_pa(self, raw: int, signed: bool) -> float:
        count = raw - 0x10000 if signed and raw >= 0x8000 else raw
        return self.offset + self.scale * count

    def count_for(self, pa: float, signed: bool) -> int | None:
        """The register value (uint16 on the wire) for pa; None when it is out of the count range."""
        count = round((pa - self.offset) / self.scale)
        low, high = (-0x8000, 0x7FFF) if signed else (0, 0xFFFF)
        if not low <= count <= high:
            return None
        return count & 0xFFFF

    def pa_range(self, signed: bool) -> tuple[float, float]:
        low, high = (-0x8000, 0x7FFF) if signed else (0, 0xFFFF)
        a, b = self.offset + self.scale * low, self.offset + self.scale * high
        return min(a, b), max(a, b)


@dataclass(frozen=True)
class Channel:
    name: str                       # scene channel name
    output: int | Scaled            # fiber: coil address; chamber: setpoint holding register
    measured: Scaled                # input register of the measured pressure


def spans(addresses: Iterable[int], max_count: int) -> list[tuple[int, int]]:
    """Contiguous runs of addresses as (first, count), each at most max_count long (one request each).
    Only contiguous addresses are joined: a device may refuse to read an address it does not have."""
    out: list[tuple[int, int]] = []
    for a in sorted(set(addresses)):
        if out and out[-1][0] + out[-1][1] == a and out[-1][1] < max_count:
            out[-1] = (out[-1][0], out[-1][1] + 1)
        else:
            out.append((a, 1))
    return out


@dataclass(frozen=True)
class RegisterMap:
    fibers: tuple[Channel, ...]               # scene fiber order
    chambers: tuple[Channel, ...]             # scene chamber order
    vacuum_setpoint: Scaled | None = None     # holding register of the vacuum level, Pa gauge
    supply_pressure: Scaled | None = None     # input register of the vacuum reservoir, Pa gauge
    vent_coil: int | None = None              # coil: 1 = the device vents every output
    signed: bool = False                      # registers are int16 (two's complement), else uint16

    # ------------------------------------------------------------------ building and checking
    @classmethod
    def from_parameters(cls, values: Mapping[str, object], *, fiber_names: Sequence[str],
                        chamber_names: Sequence[str], pressure_max: float, vacuum_pressure: float) -> "RegisterMap":
        """From the ``modbus.map.*`` values (keys without the prefix); MapError naming the problem."""
        def ints(key):
            return [int(v) for v in (values.get(key) or [])]

        def per_channel(key, n, what):
            got = [float(v) for v in (values.get(key) or [])]
            if len(got) == 1:
                got = got * n
            if len(got) != n:
                raise MapError(f"modbus.map.{key} has {len(got)} values for {n} {what} (give 1 or {n})")
            for v in got:
                if not math.isfinite(v) or (key.endswith("scale") and v == 0.0):
                    raise MapError(f"modbus.map.{key} = {v}: a scale must be finite and not 0 (Pa per count), "
                                   f"an offset finite (Pa)")
            return got

        def names(key, scene_names, what):
            got = [str(v) for v in (values.get(key) or [])]
            if sorted(got) != sorted(scene_names) or len(set(got)) != len(got):
                missing = [n for n in scene_names if n not in got]
                extra = [n for n in got if n not in scene_names]
                raise MapError(f"modbus.map.{key} must name every scene {what} once: missing {missing}, "
                               f"unknown {extra}, {len(got) - len(set(got))} named twice")
            return got

        def scaled_group(prefix, n, what, addresses):
            scale = per_channel(f"{prefix}_scale", n, what)
            offset = per_channel(f"{prefix}_offset", n, what)
            return [Scaled(a, s, o) for a, s, o in zip(addresses, scale, offset)]

        def sized(key, n, what):
            got = ints(key)
            if len(got) != n:
                raise MapError(f"modbus.map.{key} has {len(got)} addresses for {n} {what}")
            return got

        fnames = names("fibers", fiber_names, "fiber")
        cnames = names("chambers", chamber_names, "chamber")
        coils = sized("fiber_coils", len(fnames), "fibers")
        fiber_in = scaled_group("fiber_pressure", len(fnames), "fibers",
                                sized("fiber_pressure_registers", len(fnames), "fibers"))
        chamber_out = scaled_group("chamber_setpoint", len(cnames), "chambers",
                                   sized("chamber_setpoint_registers", len(cnames), "chambers"))
        chamber_in = scaled_group("chamber_pressure", len(cnames), "chambers",
                                  sized("chamber_pressure_registers", len(cnames), "chambers"))

        def optional(prefix):
            address = int(values.get(f"{prefix}_register", -1))
            if address < 0:
                return None
            return Scaled(address, *per_channel(f"{prefix}_scale", 1, "register"),
                          *per_channel(f"{prefix}_offset", 1, "register"))

        vent = int(values.get("vent_coil", -1))
        by_name_f = dict(zip(fnames, zip(coils, fiber_in)))
        by_name_c = dict(zip(cnames, zip(chamber_out, chamber_in)))
        rmap = cls(fibers=tuple(Channel(n, *by_name_f[n]) for n in fiber_names),
                   chambers=tuple(Channel(n, *by_name_c[n]) for n in chamber_names),
                   vacuum_setpoint=optional("vacuum_setpoint"), supply_pressure=optional("supply_pressure"),
                   vent_coil=vent if vent >= 0 else None, signed=bool(values.get("signed", False)))
        rmap.check(pressure_max=pressure_max, vacuum_pressure=vacuum_pressure)
        return rmap

    def check(self, *, pressure_max: float, vacuum_pressure: float) -> None:
        """Addresses in range and unique per table; the scene's pressures representable."""
        tables = {"coil": self.coil_addresses(), "holding register": self.holding_addresses(),
                  "input register": self.input_addresses()}
        for table, addresses in tables.items():
            bad = [a for a in addresses if not 0 <= a <= MAX_ADDRESS]
            if bad:
                raise MapError(f"{table} addresses {bad} outside [0, {MAX_ADDRESS}]")
            twice = sorted({a for a in addresses if addresses.count(a) > 1})
            if twice:
                raise MapError(f"{table} addresses {twice} are used twice")
        for ch in self.chambers:
            low, high = ch.output.pa_range(self.signed)
            if low > 0.0 or high < pressure_max:
                raise MapError(f"chamber {ch.name}: its setpoint register {ch.output.address} holds [{low:.0f}, "
                               f"{high:.0f}] Pa, which does not cover [0, pressure_max {pressure_max:.0f}] Pa "
                               f"(scale and offset)")
        if self.vacuum_setpoint is not None:
            low, high = self.vacuum_setpoint.pa_range(self.signed)
            if not low <= vacuum_pressure <= high:
                raise MapError(f"the vacuum setpoint register {self.vacuum_setpoint.address} holds [{low:.0f}, "
                               f"{high:.0f}] Pa, not the scene's vacuum_pressure {vacuum_pressure:.0f} Pa")

    # ------------------------------------------------------------------ addresses
    def coil_addresses(self) -> list[int]:
        return [ch.output for ch in self.fibers] + ([self.vent_coil] if self.vent_coil is not None else [])

    def holding_addresses(self) -> list[int]:
        return [ch.output.address for ch in self.chambers] + \
            ([self.vacuum_setpoint.address] if self.vacuum_setpoint is not None else [])

    def input_addresses(self) -> list[int]:
        return [ch.measured.address for ch in (*self.fibers, *self.chambers)] + \
            ([self.supply_pressure.address] if self.supply_pressure is not None else [])

    # ------------------------------------------------------------------ commands -> writes
    def writes(self, jammed: Mapping[str, bool], vacuum_pressure: float | None,
               setpoints: Mapping[str, float]) -> tuple[dict[int, bool], dict[int, int]]:
        """(coil address -> value, holding register -> value) of one command; MapError when a value
        does not fit its register (nothing is written then)."""
        coils = {ch.output: bool(jammed[ch.name]) for ch in self.fibers if ch.name in jammed}
        registers = {}
        for ch in self.chambers:
            if ch.name in setpoints:
                count = ch.output.count_for(setpoints[ch.name], self.signed)
                if count is None:
                    raise MapError(f"chamber {ch.name}: {setpoints[ch.name]:.0f} Pa does not fit register "
                                   f"{ch.output.address}")
                registers[ch.output.address] = count
        if vacuum_pressure is not None and self.vacuum_setpoint is not None:
            count = self.vacuum_setpoint.count_for(vacuum_pressure, self.signed)
            if count is None:
                raise MapError(f"vacuum {vacuum_pressure:.0f} Pa does not fit register {self.vacuum_setpoint.address}")
            registers[self.vacuum_setpoint.address] = count
        return coils, registers

    def safe_state(self) -> tuple[dict[int, bool], dict[int, int]]:
        """Every fiber coil 0 (vent), every chamber setpoint 0 Pa (the nearest count)."""
        coils = {ch.output: False for ch in self.fibers}
        registers = {}
        for ch in self.chambers:
            count = ch.output.count_for(0.0, self.signed)
            registers[ch.output.address] = count if count is not None else 0
        return coils, registers

    # ------------------------------------------------------------------ reads -> values
    def decode(self, coils: Mapping[int, bool], holding: Mapping[int, int], inputs: Mapping[int, int]) -> dict:
        """Register values -> fiber_open, fiber_pressure (Pa), chamber_setpoint (Pa), chamber_pressure (Pa),
        supply (Pa or None), in scene order."""
        s = self.signed
        return {
            "fiber_open": tuple(bool(coils[ch.output]) for ch in self.fibers),
            "fiber_pressure": tuple(ch.measured.to_pa(inputs[ch.measured.address], s) for ch in self.fibers),
            "chamber_setpoint": tuple(ch.output.to_pa(holding[ch.output.address], s) for ch in self.chambers),
            "chamber_pressure": tuple(ch.measured.to_pa(inputs[ch.measured.address], s) for ch in self.chambers),
            "supply": None if self.supply_pressure is None else
            self.supply_pressure.to_pa(inputs[self.supply_pressure.address], s),
        }

    # ------------------------------------------------------------------ a default layout
    @classmethod
    def contiguous(cls, fiber_names: Sequence[str], chamber_names: Sequence[str], *, pressure_scale: float = 2.0,
                   pressure_offset: float = -65536.0, vent_coil: bool = True, vacuum_setpoint: bool = True,
                   supply: bool = True) -> "RegisterMap":
        """Coils 0.. for the fibers (the vent coil after them), holding registers 0.. for the chamber
        setpoints (the vacuum setpoint after them), input registers 0.. for the chambers, then the
        fibers, then the supply; uint16 counts, Pa = pressure_offset + pressure_scale * count."""
        nf, nc = len(fiber_names), len(chamber_names)
        sc = pressure_scale

        def reg(a):
            return Scaled(a, sc, pressure_offset)

        fibers = tuple(Channel(n, j, reg(nc + j)) for j, n in enumerate(fiber_names))
        chambers = tuple(Channel(n, reg(i), reg(i)) for i, n in enumerate(chamber_names))
        return cls(fibers, chambers, vacuum_setpoint=reg(nc) if vacuum_setpoint else None,
                   supply_pressure=reg(nc + nf) if supply else None, vent_coil=nf if vent_coil else None)

    def to_parameters(self) -> dict:
        """The ``modbus.map.*`` values (keys without the prefix) that build this map again."""
        out = {
            "fibers": [ch.name for ch in self.fibers], "fiber_coils": [ch.output for ch in self.fibers],
            "fiber_pressure_registers": [ch.measured.address for ch in self.fibers],
            "fiber_pressure_scale": [ch.measured.scale for ch in self.fibers],
            "fiber_pressure_offset": [ch.measured.offset for ch in self.fibers],
            "chambers": [ch.name for ch in self.chambers],
            "chamber_setpoint_registers": [ch.output.address for ch in self.chambers],
            "chamber_setpoint_scale": [ch.output.scale for ch in self.chambers],
            "chamber_setpoint_offset": [ch.output.offset for ch in self.chambers],
            "chamber_pressure_registers": [ch.measured.address for ch in self.chambers],
            "chamber_pressure_scale": [ch.measured.scale for ch in self.chambers],
            "chamber_pressure_offset": [ch.measured.offset for ch in self.chambers],
            "vent_coil": -1 if self.vent_coil is None else self.vent_coil, "signed": self.signed,
        }
        for key, reg in (("vacuum_setpoint", self.vacuum_setpoint), ("supply_pressure", self.supply_pressure)):
            out[f"{key}_register"] = -1 if reg is None else reg.address
            out[f"{key}_scale"] = [1.0 if reg is None else reg.scale]
            out[f"{key}_offset"] = [0.0 if reg is None else reg.offset]
        return out


def load_map_file(path, scene) -> RegisterMap:
    """The register map in a parameter file's valve_driver section (``modbus.map.*``), for the scene."""
    from jam_model.scene import read_parameter_file

    _, node = read_parameter_file(path, ["/jam/valve_driver", "valve_driver"])
    values = {k[len("modbus.map."):]: v for k, v in node.items() if k.startswith("modbus.map.")}
    return RegisterMap.from_parameters(values, fiber_names=scene.fiber_names, chamber_names=scene.chamber_names,
                                       pressure_max=scene.pressure_max, vacuum_pressure=scene.vacuum_pressure)
