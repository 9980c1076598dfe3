"""jam_model: pure-Python physics of tensile-jamming-fiber soft robots (numpy/scipy only).

Eagerly imported: errors, params, actuator, kinematics.  ``fiber`` and ``membrane`` are
imported on first use of one of their names (PEP 562 ``__getattr__``), so ``import
jam_model`` never loads ``jam_model.membrane``.  Other modules of the package (for
example ``pneumatics`` and ``scene``) are not imported here: import them explicitly.
"""

from importlib import import_module as _import_module

from .versions import check_versions as _check_versions

_check_versions()   # numpy and scipy at least the oldest supported platform's (jam_model.versions)
from .errors import ModelError
from .params import FiberParams, OgdenParams, SegmentParams
from .actuator import limit_point, pressure_from_stretch, stretch_from_pressure
from .kinematics import (ChainPose, Mode, PatternGeometry, SegmentState, arc_transform, bend_direction,
                         classify_patterns, curvature_and_arc_length, forward_kinematics, pattern_geometry,
                         segment_state)

_LAZY = {
    "FiberStiffness": "fiber",
    "fiber_stiffness": "fiber",
    "fiber_force": "fiber",
    "vacuum_for_stiffness": "fiber",
    "jammed_stiffness": "fiber",
    "MembraneShape": "membrane",
    "membrane_shape": "membrane",
    "bilayer_beam": "membrane",
    "membrane_stretch_from_pressure": "membrane",
}

__all__ = [
    "ModelError", "FiberParams", "OgdenParams", "SegmentParams",
    "limit_point", "pressure_from_stretch", "stretch_from_pressure",
    "ChainPose", "Mode", "PatternGeometry", "SegmentState", "arc_transform", "bend_direction",
    "classify_patterns", "curvature_and_arc_length", "forward_kinematics", "pattern_geometry", "segment_state",
    *_LAZY,
]


def __getattr__(name):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'jam_model' has no attribute {name!r}")
    value = getattr(_import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
