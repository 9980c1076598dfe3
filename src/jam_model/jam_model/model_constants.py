"""The model's constants a calibration fits, by name (pure: no rclpy).

The paper leaves three constants of the model open for a given actuator: the Ogden unit (the
wall's stiffness, matched to the FEA's Mooney-Rivlin modulus), the fiber radius r of eq 29 and
the rest length as built. This module owns their names, which the fit (``calibrate fit
--params``), a calibrated scene's ``calibration.parameters`` and the tip uncertainty read:

| name | unit | what it sets |
|---|---|---|
| ``ogden.unit`` | Pa | mu_p = coefficients_p x this (every segment's wall) |
| ``fiber_radius`` | m | r of every segment (one value) |
| ``length_scale`` | 1 | every segment's rest length times this (1: the scene's) |
| ``<seg>.fiber_radius`` | m | r of one segment |
| ``<seg>.length`` | m | the rest length L of one segment |

A set that names one quantity twice (``fiber_radius`` with ``seg0.fiber_radius``,
``length_scale`` with ``seg0.length``) is refused: the data could never tell them apart.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Sequence

import numpy as np

from .errors import ModelError

if TYPE_CHECKING:   # pragma: no cover
    from .scene import Scene

__all__ = ["Constant", "ConstantKind", "constant_values", "parse_constants", "with_constants"]


class ConstantKind(enum.Enum):
    OGDEN_UNIT = "ogden_unit"        # Pa, the wall's stiffness
    FIBER_RADIUS = "fiber_radius"    # m, r of eq 29
    LENGTH = "length"                # m (or 1 for length_scale), the rest length


@dataclass(frozen=True)
class Constant:
    """One constant of the model a calibration can fit."""

    name: str                        # as written: ogden.unit, fiber_radius, length_scale, seg0.length, ...
    kind: ConstantKind
    unit: str                        # Pa, m or 1
    segments: tuple[str, ...]        # the segments it acts on
    scale: bool = False              # True: a factor on the scene's values (length_scale), not a value

    @property
    def description(self) -> str:
        where = f"segment {self.segments[0]}" if len(self.segments) == 1 else "every segment"
        return {ConstantKind.OGDEN_UNIT: "Ogden unit (mu_p = coefficients_p x this)",
                ConstantKind.FIBER_RADIUS: f"fiber radius r of eq 29, {where}",
                ConstantKind.LENGTH: (f"rest lengths of {where} times this" if self.scale else
                                      f"rest length L of {where}")}[self.kind]


_GLOBAL = {"ogden.unit": (ConstantKind.OGDEN_UNIT, "Pa", False),
           "fiber_radius": (ConstantKind.FIBER_RADIUS, "m", False),
           "length_scale": (ConstantKind.LENGTH, "1", True)}
_PER_SEGMENT = {"fiber_radius": (ConstantKind.FIBER_RADIUS, "m"), "length": (ConstantKind.LENGTH, "m")}


def known_names(segment_names: Sequence[str]) -> list[str]:
    """Every constant name a scene with these segments has."""
    return list(_GLOBAL) + [f"{seg}.{leaf}" for seg in segment_names for leaf in _PER_SEGMENT]


def parse_constants(names: Sequence[str], segment_names: Sequence[str]) -> tuple[Constant, ...]:
    """The constants named (in the order given), for a scene with these segments. Raises ModelError
    naming the first unknown, repeated or conflicting name and what the scene has."""
    segments = tuple(segment_names)
    if not segments:
        raise ModelError("the scene has no segment: it has no model constant to fit")
    names = [str(n).strip() for n in names]
    if not names or not all(names):
        raise ModelError(f"name at least one constant (empty name in {names!r}); the scene has "
                         f"{', '.join(known_names(segments))}")
    out: list[Constant] = []
    for name in names:
        if name in _GLOBAL:
            kind, unit, scale = _GLOBAL[name]
            out.append(Constant(name, kind, unit, segments, scale))
            continue
        seg, _, leaf = name.rpartition(".")
        if seg in segments and leaf in _PER_SEGMENT:
            kind, unit = _PER_SEGMENT[leaf]
            out.append(Constant(name, kind, unit, (seg,)))
            continue
        raise ModelError(f"unknown constant {name!r}: the scene has {', '.join(known_names(segments))}")
    seen: dict[tuple[ConstantKind, str], str] = {}
    for c in out:
        if c.kind is ConstantKind.OGDEN_UNIT:
            if (c.kind, "") in seen:
                raise ModelError(f"{c.name!r} is named twice")
            seen[(c.kind, "")] = c.name
            continue
        for seg in c.segments:
            other = seen.get((c.kind, seg))
            if other is not None:
                raise ModelError(f"{other!r} and {c.name!r} both set the {c.kind.value.replace('_', ' ')} of "
                                 f"segment {seg!r}: name one of them" if other != c.name else
                                 f"{c.name!r} is named twice")
            seen[(c.kind, seg)] = c.name
    return tuple(out)


def constant_values(scene: "Scene", constants: Sequence[Constant]) -> np.ndarray:
    """The scene's value of each constant (SI; 1 for length_scale; the mean radius for fiber_radius)."""
    out = []
    for c in constants:
        if c.kind is ConstantKind.OGDEN_UNIT:
            out.append(scene.ogden.unit)
        elif c.scale:
            out.append(1.0)
        else:
            attr = "fiber_radius" if c.kind is ConstantKind.FIBER_RADIUS else "length"
            out.append(float(np.mean([getattr(scene.segment(s), attr) for s in c.segments])))
    return np.array(out, dtype=float)


def with_constants(scene: "Scene", constants: Sequence[Constant], values) -> "Scene":
    """The scene with each constant set to its value (SI; length_scale multiplies the scene's own
    lengths). Raises ModelError for a value the model cannot take (not finite, not > 0)."""
    values = np.asarray(values, dtype=float)
    if values.shape != (len(constants),):
        raise ModelError(f"{len(constants)} values expected, got shape {values.shape}")
    ogden = scene.ogden
    segments = {s.name: s for s in scene.segments}
    for c, v in zip(constants, values):
        if not np.isfinite(v) or not v > 0.0:
            raise ModelError(f"{c.name} must be a finite number > 0 {c.unit}, got {v!r}")
        if c.kind is ConstantKind.OGDEN_UNIT:
            ogden = replace(ogden, unit=float(v))
        elif c.kind is ConstantKind.FIBER_RADIUS:
            for s in c.segments:
                segments[s] = replace(segments[s], fiber_radius=float(v))
        elif c.scale:
            for s in c.segments:
                segments[s] = replace(segments[s], length=segments[s].length * float(v))
        else:
            for s in c.segments:
                segments[s] = replace(segments[s], length=float(v))
    return replace(scene, ogden=ogden, segments=tuple(segments[s.name] for s in scene.segments))


def scene_keys(constant: Constant) -> list[str]:
    """The scene file keys a fitted constant is written to (``fiber_radius`` and ``length_scale``
    become every segment's own key)."""
    if constant.kind is ConstantKind.OGDEN_UNIT:
        return ["ogden.unit"]
    leaf = "fiber_radius" if constant.kind is ConstantKind.FIBER_RADIUS else "length"
    return [f"{s}.{leaf}" for s in constant.segments]
