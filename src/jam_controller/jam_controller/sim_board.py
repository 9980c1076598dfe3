"""The simulated valve board: :class:`ValveBoard` on ``jam_model.pneumatics``.

Only the channels the scene has are simulated: one chamber per segment (plus the membrane's),
one vacuum line per fiber. Chamber volumes come from the scene: a segment's chamber is
pi R^2 s, with the arc length s of the pattern its fibers' valves make and the free stretch of
the scene's Ogden law (Note S3, eq 28); the membrane's cavity follows the area of its faces
(``jam_model.pneumatics.volumes``, ``docs/pneumatics.md``).
"""

from __future__ import annotations

import math
from typing import Mapping

from jam_model.pneumatics import ChamberSpec, FiberSpec, PneumaticConfig, PneumaticSim
from jam_model.pneumatics.volumes import LinearStretch, MembraneVolume
from jam_model.scene import MEMBRANE_CHAMBER, Scene

from .valve_board import BoardReading, ValveBoard

__all__ = ["SimulatedBoard", "declare_sim_parameters"]


def declare_sim_parameters(node) -> dict:
    """The simulation's node parameters (descriptors with units and ranges)."""
    from jam_model.node_tools import ConfigurationError, declare

    p = {
        "seed": declare(node, "sim.seed", 0, "1; seed of the sensor noise (deterministic runs)",
                        low=0, high=2**31 - 1, integer=True),
        "noise_std": declare(node, "sim.noise_std", 20.0, "Pa; standard deviation of the pressure sensor noise",
                             low=0.0, high=1e4),
        "valve_delay": declare(node, "sim.valve_delay", 4e-3, "s; valve switching delay (miniature solenoid)",
                               low=0.0, high=1.0),
        "supply_pressure": declare(node, "sim.supply_pressure", 50e3,
                                   "Pa gauge; pressure of the chambers' air supply", low=1e3, high=1e6),
        "reservoir_volume": declare(node, "sim.reservoir_volume", 2e-4,
                                    "m^3; vacuum reservoir volume (0.2 L)", low=1e-7, high=1.0),
        "pump_speed": declare(node, "sim.pump_speed", 2e-4,
                              "m^3/s; vacuum pump volumetric speed (12 L/min)", low=0.0, high=1.0),
        "method": declare(node, "sim.method", "LSODA",
                          "integrator: LSODA (default, fastest at equal error here), implicit (Rosenbrock), "
                          "Radau, BDF"),
        "leak_channel": declare(node, "sim.fault.leak_channel", "",
                                "fault for tests: channel with a leak to atmosphere ('' none)"),
        "leak_conductance": declare(node, "sim.fault.leak_conductance", 2e-10,
                                    "m^3/(s Pa); sonic conductance of the injected leak", low=0.0, high=1e-5),
        "stuck_channel": declare(node, "sim.fault.stuck_channel", "",
                                 "fault for tests: channel whose valve is stuck ('' none)"),
        "stuck_mode": declare(node, "sim.fault.stuck_mode", "vent",
                              "fiber: vacuum | vent; chamber: closed | supply | exhaust"),
    }
    if p["method"] not in ("implicit", "Radau", "BDF", "LSODA"):
        raise ConfigurationError(f"parameter 'sim.method' = {p['method']!r}: use implicit, Radau, BDF or LSODA "
                                 f"(explicit methods are unstable at the publish step)")
    return p


class SimulatedBoard(ValveBoard):
    def __init__(self, scene: Scene, *, seed: int = 0, noise_std: float = 20.0, valve_delay: float = 4e-3,
                 supply_pressure: float = 50e3, reservoir_volume: float = 2e-4, pump_speed: float = 2e-4,
                 method: str = "LSODA", leak_channel: str = "",
                 leak_conductance: float = 2e-10, stuck_channel: str = "", stuck_mode: str = "vent"):
        from jam_model.errors import ModelError

        chambers = [ChamberSpec(name=seg.name, inner_radius=seg.inner_radius, length=seg.length,
                                fibers=tuple(f"{seg.name}/f{j}" for j in range(len(seg.fiber_angles))),
                                fiber_angles=tuple(seg.fiber_angles), ogden=scene.ogden,
                                wall_thickness=seg.wall_thickness)
                    for seg in scene.segments]
        if scene.membrane is not None:
            m = scene.membrane
            cavity = math.pi * m.radius ** 2 * m.thickness     # m^3: a disc as deep as the bilayer
            chambers.append(ChamberSpec(name=MEMBRANE_CHAMBER, inner_radius=m.radius, length=m.thickness,
                                        volume_law=MembraneVolume(LinearStretch(1.0 / m.gain), cavity)))
        fibers = [FiberSpec(name=name) for name in scene.fiber_names]
        config = PneumaticConfig(chambers=tuple(chambers), fibers=tuple(fibers), noise_std=noise_std,
                                 valve_delay=valve_delay, supply_pressure=supply_pressure,
                                 reservoir_volume=reservoir_volume, pump_speed=pump_speed,
                                 pump_ultimate=scene.vacuum_pressure, reservoir_initial=scene.vacuum_pressure)
        self.sim = PneumaticSim(config, seed=seed, method=method)
        self.fiber_names = tuple(self.sim.fiber_names)
        self.chamber_names = tuple(self.sim.chamber_names)
        try:
            if leak_channel:
                self.sim.set_leak(leak_channel, leak_conductance)
            if stuck_channel:
                self.sim.set_stuck(stuck_channel, stuck_mode)
        except ModelError as exc:
            from jam_model.node_tools import ConfigurationError

            raise ConfigurationError(f"fault injection: {exc}") from exc

    def set_fibers(self, jammed: Mapping[str, bool], vacuum_pressure: float | None) -> None:
        self.sim.command(fibers_jammed=dict(jammed) if jammed else None, vacuum_level=vacuum_pressure)

    def set_chambers(self, setpoints: Mapping[str, float]) -> None:
        if setpoints:
            self.sim.command(chamber_setpoints=dict(setpoints))

    def apply(self, jammed: Mapping[str, bool], vacuum_pressure: float | None,
              setpoints: Mapping[str, float]) -> None:
        # One sim.command call: it validates everything before it schedules anything.
        self.sim.command(fibers_jammed=dict(jammed) if jammed else None,
                         chamber_setpoints=dict(setpoints) if setpoints else None, vacuum_level=vacuum_pressure)

    def vent(self) -> None:
        self.sim.vent_all()

    def advance(self, dt: float) -> None:
        self.sim.advance(dt)

    def read(self) -> BoardReading:
        r = self.sim.read()
        return BoardReading(
            time=r.time,
            fiber_open=tuple(bool(r.fiber_jammed[n]) for n in self.fiber_names),
            fiber_pressure=tuple(float(r.fiber_pressure[n]) for n in self.fiber_names),
            chamber_setpoint=tuple(float(r.chamber_setpoint[n]) for n in self.chamber_names),
            chamber_pressure=tuple(float(r.chamber_pressure[n]) for n in self.chamber_names),
            supply_vacuum=float(r.reservoir_pressure),
            faults=tuple(self.sim.faults()))
