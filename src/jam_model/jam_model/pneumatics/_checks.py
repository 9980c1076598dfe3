"""Constants of the pneumatic model and the validation helpers every module of it shares."""

from __future__ import annotations

import math
import re

import numpy as np

from ..errors import ModelError

ATMOSPHERE = 101325.0  # Pa absolute
T_REF = 293.15  # K, ISO 8778 reference temperature
RHO_REF = 1.185  # kg/m^3, ISO 8778 reference density (ISO 6358 uses it in the flow law)
R_AIR = 287.05  # J/(kg K), specific gas constant of dry air

DEFAULT_INNER_RADIUS = 11.3e-3  # m, Note S5
DEFAULT_LENGTH = 0.120  # m, Note S5
DEFAULT_TUBING_VOLUME = math.pi * (1e-3) ** 2 * 1.0  # m^3: 1 m of 2 mm ID tube

METHODS = ("implicit", "Radau", "BDF", "LSODA", "RK45", "explicit_euler")

FIBER_STUCK_MODES = ("vacuum", "vent")
REGULATOR_STUCK_MODES = ("closed", "supply", "exhaust")

_CHAMBER_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_FIBER_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z0-9_]+)?$")
RESERVOIR = "reservoir"

# ----------------------------------------------------------------------------- validation


def _fmt_range(lo, hi, lo_open, hi_open, unit):
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    u = f" {unit}" if unit else ""
    return f"{left}{lo:g}, {hi:g}{right}{u}"


def _check_real(name, value, lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False, unit=""):
    """Return ``value`` as a float; ModelError naming it, its value and the range otherwise."""
    rng = _fmt_range(lo, hi, lo_open, hi_open, unit)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ModelError(f"{name} = {value!r} must be a real number in {rng}")
    v = float(value)
    if not math.isfinite(v):
        raise ModelError(f"{name} = {v!r} must be finite, in {rng}")
    if v < lo or v > hi or (lo_open and v == lo) or (hi_open and v == hi):
        raise ModelError(f"{name} = {v:g} is outside the valid range {rng}")
    return v


def _check_bool(name, value):
    if not isinstance(value, (bool, np.bool_)):
        raise ModelError(f"{name} = {value!r} must be a bool")
    return bool(value)


def _check_choice(name, value, choices):
    if value is not None and value not in choices:
        raise ModelError(f"{name} = {value!r} must be None or one of {choices}")
    return value

