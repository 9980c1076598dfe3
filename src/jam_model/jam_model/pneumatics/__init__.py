"""Simulated pneumatic board: valves, chambers, fiber sleeves, vacuum reservoir (a package).

Pure module (numpy, scipy): no rclpy, no message types. SI units everywhere; pressures
on the public API are Pa gauge (relative to ``PneumaticConfig.atmosphere``), the internal
state is absolute pressure. See ``docs/pneumatics.md`` for the model, its equations and
defaults, the regularization of the ISO 6358 law, and the integrator.

    sim = PneumaticSim(PneumaticConfig(), seed=0)
    sim.command(fibers_jammed={"seg0/f0": True}, chamber_setpoints={"seg0": 10e3})
    sim.advance(0.01)          # integrate the true state by 10 ms
    reading = sim.read()       # noisy sensor sample (Pa gauge)

Modules, one idea each: ``flow`` (the ISO 6358 law, vector and scalar forms), ``config``
(chambers, fiber lines, the board), ``volumes`` (chamber volume laws), ``integrators`` (one
protocol, three families), ``board`` (the simulator). This facade re-exports the public names,
so ``from jam_model.pneumatics import ...`` is unchanged.
"""

from ._checks import (ATMOSPHERE, DEFAULT_INNER_RADIUS, DEFAULT_LENGTH, DEFAULT_TUBING_VOLUME,  # noqa: F401
                      FIBER_STUCK_MODES, METHODS, R_AIR, REGULATOR_STUCK_MODES, RESERVOIR, RHO_REF, T_REF)
from .board import PneumaticSim, Reading
from .config import ChamberSpec, FiberSpec, PneumaticConfig
from .flow import _flow_and_partials, _flow_scalar, flow_function, iso6358_flow  # noqa: F401 (tests)

__all__ = [
    "ATMOSPHERE",
    "T_REF",
    "RHO_REF",
    "R_AIR",
    "METHODS",
    "ChamberSpec",
    "FiberSpec",
    "PneumaticConfig",
    "Reading",
    "PneumaticSim",
    "flow_function",
    "iso6358_flow",
]
