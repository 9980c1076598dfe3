"""Which jammed fiber sets of a membrane give which shape class (Note S4's three cases).

The membrane has a 0 deg and a 90 deg fiber set on each face: ``top/f0``, ``top/f1``,
``bottom/f0``, ``bottom/f1``. A jammed set stops its face growing along its direction; an
inflated face grows where it is free. Following Note S4:

- one face constrained both ways, the other one way: bends about one axis -> ``cylinder`` (K = 0);
- one face constrained both ways, the other free (isotropic growth) -> ``cap`` (dome, K > 0);
- orthogonal single sets on the two faces -> ``saddle`` (K < 0);
- a single set on one face, the other free: bends about one axis -> ``cylinder``;
- otherwise (nothing jammed, or both faces alike) the faces grow alike -> ``flat``.

Pure: plain dicts in and out.
"""

from __future__ import annotations

from typing import Mapping

from .errors import ModelError

__all__ = ["SHAPE_CLASSES", "TARGET_NAMES", "shape_class", "pattern_for", "free_directions",
           "layer_stretch_ratios"]

SHAPE_CLASSES = ("flat", "cylinder", "cap", "saddle")
#: Target names as users say them -> the model's case names.
TARGET_NAMES = {"flat": "flat", "cylinder": "cylinder", "dome": "cap", "cap": "cap", "saddle": "saddle"}

_PATTERNS = {
    "flat": {"top/f0": False, "top/f1": False, "bottom/f0": False, "bottom/f1": False},
    "cylinder": {"top/f0": True, "top/f1": True, "bottom/f0": True, "bottom/f1": False},
    "cap": {"top/f0": True, "top/f1": True, "bottom/f0": False, "bottom/f1": False},
    "saddle": {"top/f0": True, "top/f1": False, "bottom/f0": False, "bottom/f1": True},
}


def shape_class(jammed: Mapping[str, bool]) -> str:
    """The shape class a jammed pattern gives (see the module docstring)."""
    top = (bool(jammed["top/f0"]), bool(jammed["top/f1"]))
    bottom = (bool(jammed["bottom/f0"]), bool(jammed["bottom/f1"]))
    if top == bottom:
        return "flat"
    n_top, n_bottom = sum(top), sum(bottom)
    if {n_top, n_bottom} == {2, 1}:
        return "cylinder"
    if {n_top, n_bottom} == {2, 0}:
        return "cap"
    if n_top == 1 and n_bottom == 1:
        return "saddle"          # different single sets (equal ones returned flat above)
    return "cylinder"            # one single set, the other face free


def pattern_for(target: str) -> dict[str, bool]:
    """The simplest pattern for a target shape name (``dome`` is the cap)."""
    if target not in TARGET_NAMES:
        raise ModelError(f"unknown shape {target!r}; known: {sorted(TARGET_NAMES)}")
    return dict(_PATTERNS[TARGET_NAMES[target]])


def free_directions(jammed: Mapping[str, bool]) -> tuple[tuple[bool, bool], tuple[bool, bool]]:
    """((top free along x, along y), (bottom free along x, along y)).

    The f0 set runs along x (0 deg), f1 along y (90 deg); a jammed set holds its face's length
    along its own direction, and an inflated face grows along every direction no set holds.
    """
    return ((not jammed["top/f0"], not jammed["top/f1"]),
            (not jammed["bottom/f0"], not jammed["bottom/f1"]))


def layer_stretch_ratios(jammed: Mapping[str, bool], free_stretch: float) -> tuple[float, float]:
    """(lam_tb along x, along y): the stretch of the top face relative to the bottom face.

    lam_tb,i = (1 + e [top free along i]) / (1 + e [bottom free along i]), e = free_stretch - 1:
    a face held along i keeps its length there, a free one grows by the free stretch. This is
    the lam_tb of eqs 32-33, per principal direction i (eq 31).
    """
    top, bottom = free_directions(jammed)
    lam = float(free_stretch)
    if not (lam > 0.0 and lam < float("inf")):
        raise ModelError(f"free_stretch must be finite and > 0, got {free_stretch!r}")
    return tuple((lam if t else 1.0) / (lam if b else 1.0) for t, b in zip(top, bottom))
