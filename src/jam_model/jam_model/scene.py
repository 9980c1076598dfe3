"""Scene files: one ROS 2 parameter file per scene, read and validated by one loader.

A scene file is an ordinary ROS 2 parameter file. Its ``/**`` section holds the scene
(every node reads it); a section named after a node (``valve_driver:`` or
``/jam/valve_driver:``) holds that node's own parameters. The loader here is pure (PyYAML
and the parameter classes only) so that nodes, demos, benchmarks and notebooks build the
same typed :class:`Scene` from the same file, and refuse the same mistakes: an unknown key,
a missing component, an inconsistent count. See ``docs/scenes.md``.

Parameters are flat, dotted names as ROS 2 sees them (``seg0.length``); nested YAML maps
are flattened on load.
"""

from __future__ import annotations

import contextlib
import math
import os
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

import numpy as np

from .channels import fiber_channel
from .errors import ModelError
from .params import FiberParams, OgdenParams, SegmentParams

__all__ = [
    "CalibrationSpec", "COMPONENTS", "DEFAULT_STRAIN_LIMIT", "DEFAULT_VACUUM_FIT_MAX", "SEGMENT_MODELS", "ChainSpec",
    "MembraneSpec", "Scene", "default_scene", "load_scene", "read_parameter_file", "scene_from_parameters", "flatten",
]

#: What a scene can name. Nodes build only the named ones.
COMPONENTS = ("fiber", "actuator", "membrane")

_SEGMENT_KEYS = {
    "fiber_count": int, "fiber_angles": list, "length": float, "inner_radius": float,
    "wall_thickness": float, "fiber_radius": float,
}
_CHAIN_KEYS = {"segments": list, "base_xyz": list, "base_rpy": list}
_FIBER_MODEL_KEYS = {name: (int if name == "n_fibrils" else str if name == "unjammed" else float) for name in (
    "E", "nu", "L", "t0", "A_c", "A_m", "A_pp", "A_ps", "A_pm", "alpha", "e", "mu",
    "n_fibrils", "gamma", "unjammed")}
_OGDEN_KEYS = {"alphas": list, "coefficients": list, "unit": float, "wall_law": str}
_MEMBRANE_KEYS = {"radius": float, "thickness": float, "stretch_per_pressure": float,
                  "shear_modulus": float, "samples": int}
_TOP_KEYS = {
    "scene": str, "components": list, "frame_id": str, "segments": list, "chains": list,
    "fibers": list, "pressure_max": float, "limit_margin": float, "nominal_pressure": float,
    "vacuum_pressure": float, "jam_threshold": float, "segment_model": str, "slip_margin": float,
    "strain_limit": float, "vacuum_fit_max": float,
}
#: Note S1: fibers were pulled to 12 mm of 120 mm, "10% strain represents a factor of safety from
#: performance degradation" (markedly degraded beyond 20 %): the default limit of a jammed fiber's strain.
DEFAULT_STRAIN_LIMIT = 0.10
#: Pa: eq 6's parameters were fitted on the tensile tests at 0, 10, 20 and 40 kPa of vacuum (Fig 2A);
#: beyond 40 kPa the stiffness is an extrapolation (at 73.8 kPa eq 12 gives 8x its 10 kPa value).
DEFAULT_VACUUM_FIT_MAX = 40e3
#: Segment models a scene can select: the paper's kinematic rule (inextensible jammed fibers,
#: the default) or the equilibrium model (finite fiber stiffness, jam_model.equilibrium).
SEGMENT_MODELS = ("kinematic", "equilibrium")
#: Membrane scene channel names: fiber sets on the top and bottom faces at 0 and 90 deg.
MEMBRANE_FIBERS = ("top/f0", "top/f1", "bottom/f0", "bottom/f1")
MEMBRANE_CHAMBER = "membrane"


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mapping -> dotted names, as ROS 2 flattens a parameter file."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def read_parameter_file(path: str | os.PathLike, node_names: Iterable[str] = ()) -> tuple[dict, dict]:
    """Read a ROS 2 parameter file: (scene parameters of ``/**``, parameters of the node).

    ``node_names`` are the names under which the node's own section may appear
    (``valve_driver``, ``/jam/valve_driver``). Other sections are left for their nodes.
    """
    import yaml  # only where a file is read

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ModelError(f"scene file {path!r} does not exist")
    try:
        with open(path, encoding="utf-8") as stream:
            tree = yaml.safe_load(stream)
    except yaml.YAMLError as exc:
        raise ModelError(f"scene file {path!r} is not valid YAML: {exc}".splitlines()[0]) from exc
    if not isinstance(tree, Mapping):
        raise ModelError(f"scene file {path!r} must be a mapping of node sections, got {type(tree).__name__}")
    scene: dict[str, Any] = {}
    node: dict[str, Any] = {}
    wanted = {n.lstrip("/") for n in node_names}
    for section, body in tree.items():
        if not isinstance(body, Mapping) or set(body) != {"ros__parameters"}:
            raise ModelError(
                f"scene file {path!r}: section {section!r} must hold exactly one key 'ros__parameters'")
        params = body["ros__parameters"] or {}
        if not isinstance(params, Mapping):
            raise ModelError(f"scene file {path!r}: {section}.ros__parameters must be a mapping")
        if section == "/**":
            scene.update(flatten(params))
        elif str(section).lstrip("/") in wanted:
            node.update(flatten(params))
    return scene, node


@dataclass(frozen=True)
class ChainSpec:
    """Segments in series from a base pose in the scene's base frame."""

    name: str
    segments: tuple[str, ...]
    base_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)   # m
    base_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)   # rad, roll-pitch-yaw (x-y-z fixed axes)

    @property
    def base(self) -> np.ndarray:
        """4x4 homogeneous transform of the chain base in the scene base frame."""
        from scipy.spatial.transform import Rotation

        out = np.eye(4)
        out[:3, :3] = Rotation.from_euler("xyz", self.base_rpy).as_matrix()
        out[:3, 3] = self.base_xyz
        return out


@dataclass(frozen=True)
class MembraneSpec:
    """A circular membrane with fiber sets at 0 and 90 deg on both faces (Note S4)."""

    radius: float = 0.05                 # m
    thickness: float = 2e-3              # m, total bilayer thickness h
    stretch_per_pressure: float | None = None   # 1/Pa: free stretch lambda = 1 + c P; None: thin-shell c
    shear_modulus: float = 63.6e3        # Pa, mu0 of the silicone (Note S5), for the thin-shell c
    samples: int = 15                    # points per side of the sampled surface

    @property
    def gain(self) -> float:
        """c (1/Pa): the given stretch_per_pressure, else the thin-shell estimate
        a / (6 mu0 h) (``membrane.thin_shell_stretch_gain``, docs/model.md)."""
        if self.stretch_per_pressure is not None:
            return self.stretch_per_pressure
        from .membrane import thin_shell_stretch_gain   # only membrane scenes load the membrane model

        return thin_shell_stretch_gain(self.radius, self.thickness, self.shear_modulus)

    def free_stretch(self, pressure: float) -> float:
        """Stretch of a free face at chamber pressure ``pressure`` (Pa gauge): 1 + c P."""
        return 1.0 + self.gain * pressure


@dataclass(frozen=True)
class CalibrationSpec:
    """What a calibration fitted (``calibration.*`` keys; written by ``calibrate fit``, docs/calibration.md).

    The fitted values themselves are the scene's own keys (``ogden.unit``, ``<seg>.fiber_radius``,
    ``<seg>.length``); this block says which they are and how well they are known."""

    parameters: tuple[str, ...]                 # the fitted constants (jam_model.model_constants names)
    covariance: tuple[float, ...] = ()          # their covariance, row-major n x n, SI units squared (empty: none)
    date: str = ""                              # when fitted (ISO 8601, UTC)
    data: str = ""                              # what it was fitted to, for people
    samples: int = 0                            # how many samples
    rms_residual: float | None = None           # m, rms tip distance left by the fit
    mocap_frame: str = ""                       # frame_id of the motion capture registered ('': none)
    mocap_xyz: tuple[float, float, float] | None = None   # m, the base frame's origin in the mocap frame
    mocap_rpy: tuple[float, float, float] | None = None   # rad, its roll-pitch-yaw there (fixed axes x, y, z)

    @property
    def covariance_matrix(self) -> np.ndarray | None:
        """(n, n) SI units squared, in the order of ``parameters``; None when the block has none."""
        if not self.covariance:
            return None
        n = len(self.parameters)
        return np.asarray(self.covariance, dtype=float).reshape(n, n)

    def to_parameters(self) -> dict[str, Any]:
        p: dict[str, Any] = {"calibration.parameters": list(self.parameters)}
        if self.covariance:
            p["calibration.covariance"] = [float(v) for v in self.covariance]
        for key in ("date", "data", "mocap_frame"):
            if getattr(self, key):
                p[f"calibration.{key}"] = getattr(self, key)
        if self.samples:
            p["calibration.samples"] = self.samples
        if self.rms_residual is not None:
            p["calibration.rms_residual"] = self.rms_residual
        if self.mocap_xyz is not None:
            p["calibration.mocap_xyz"] = list(self.mocap_xyz)
            p["calibration.mocap_rpy"] = list(self.mocap_rpy)
        return p


@dataclass(frozen=True)
class Scene:
    """A validated scene: what hardware there is and what the nodes must build."""

    name: str = "omni"
    components: frozenset = frozenset({"actuator"})
    frame_id: str = "jam_base"
    segments: tuple[SegmentParams, ...] = (SegmentParams(),)
    chains: tuple[ChainSpec, ...] = (ChainSpec("chain0", ("seg0",)),)
    fibers: tuple[str, ...] = ()          # standalone fiber channels (fiber scene)
    fiber: FiberParams = FiberParams()
    ogden: OgdenParams = OgdenParams()
    pressure_max: float = 15e3            # Pa gauge, safe maximum chamber pressure
    limit_margin: float = 0.1             # pressure_max <= (1 - margin) * P_max of every segment
    nominal_pressure: float = 10e3        # Pa gauge, pressure for direction targets without a bend angle
    vacuum_pressure: float = -10e3        # Pa gauge, vacuum level used for jammed fibers
    jam_threshold: float = 5e3            # Pa, |sleeve pressure| above which a fiber counts as jammed
    membrane: MembraneSpec | None = None
    segment_model: str = "kinematic"      # SEGMENT_MODELS: kinematic (paper) or equilibrium
    slip_margin: float = 0.1              # 1; a taut fiber must stay below (1 - margin) of its slip tension
    strain_limit: float = DEFAULT_STRAIN_LIMIT      # 1; largest strain a jammed fiber may take (Note S1)
    vacuum_fit_max: float = DEFAULT_VACUUM_FIT_MAX  # Pa; largest vacuum magnitude a plan may use (eq 6's fit)
    calibration: CalibrationSpec | None = None      # what a calibration fitted, and its covariance (None: none)

    # ---------------------------------------------------------------- derived names
    def has(self, component: str) -> bool:
        return component in self.components

    def segment(self, name: str) -> SegmentParams:
        for seg in self.segments:
            if seg.name == name:
                return seg
        raise ModelError(f"unknown segment {name!r}; the scene has {[s.name for s in self.segments]}")

    def chain_segments(self, chain: ChainSpec) -> list[SegmentParams]:
        return [self.segment(n) for n in chain.segments]

    @property
    def fiber_names(self) -> tuple[str, ...]:
        """Every vacuum channel, in a fixed order: segment fibers, standalone, membrane."""
        names = [fiber_channel(seg.name, j) for seg in self.segments for j in range(len(seg.fiber_angles))]
        names.extend(self.fibers)
        if self.membrane is not None:
            names.extend(MEMBRANE_FIBERS)
        return tuple(names)

    @property
    def chamber_names(self) -> tuple[str, ...]:
        names = [seg.name for seg in self.segments]
        if self.membrane is not None:
            names.append(MEMBRANE_CHAMBER)
        return tuple(names)

    def to_parameters(self) -> dict[str, Any]:
        """The flat ROS parameter dict that :func:`scene_from_parameters` reads back."""
        p: dict[str, Any] = {
            "scene": self.name, "components": sorted(self.components), "frame_id": self.frame_id,
            "segments": [s.name for s in self.segments], "chains": [c.name for c in self.chains],
            "fibers": list(self.fibers), "pressure_max": self.pressure_max,
            "limit_margin": self.limit_margin, "nominal_pressure": self.nominal_pressure,
            "vacuum_pressure": self.vacuum_pressure, "jam_threshold": self.jam_threshold,
            "segment_model": self.segment_model, "slip_margin": self.slip_margin,
            "strain_limit": self.strain_limit, "vacuum_fit_max": self.vacuum_fit_max,
        }
        for s in self.segments:
            p.update({f"{s.name}.fiber_count": len(s.fiber_angles),
                      f"{s.name}.fiber_angles": list(s.fiber_angles), f"{s.name}.length": s.length,
                      f"{s.name}.inner_radius": s.inner_radius,
                      f"{s.name}.wall_thickness": s.wall_thickness,
                      f"{s.name}.fiber_radius": s.fiber_radius})
        for c in self.chains:
            p.update({f"{c.name}.segments": list(c.segments), f"{c.name}.base_xyz": list(c.base_xyz),
                      f"{c.name}.base_rpy": list(c.base_rpy)})
        for key in _FIBER_MODEL_KEYS:
            p[f"fiber_model.{key}"] = getattr(self.fiber, key)
        p["ogden.alphas"] = list(self.ogden.alphas)
        p["ogden.coefficients"] = list(self.ogden.coefficients)
        p["ogden.unit"] = self.ogden.unit
        p["ogden.wall_law"] = self.ogden.wall_law
        if self.membrane is not None:
            for key in _MEMBRANE_KEYS:
                if getattr(self.membrane, key) is not None:      # ROS parameters have no None
                    p[f"membrane.{key}"] = getattr(self.membrane, key)
        if self.calibration is not None:
            p.update(self.calibration.to_parameters())
        return p


def _typed(name: str, value: Any, kind: type) -> Any:
    if kind is str:
        if not isinstance(value, str):
            raise ModelError(f"{name} must be a string, got {value!r}")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or float(value) != int(value):
            raise ModelError(f"{name} must be an integer, got {value!r}")
        return int(value)
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ModelError(f"{name} must be a finite number, got {value!r}")
        return float(value)
    if kind is list:
        if not isinstance(value, (list, tuple)):
            raise ModelError(f"{name} must be a list, got {value!r}")
        return list(value)
    raise AssertionError(kind)  # pragma: no cover


def _names(name: str, value: list) -> tuple[str, ...]:
    for item in value:
        if not isinstance(item, str) or not item or "/" in item or "." in item:
            raise ModelError(f"{name} must list names without '/' or '.', got {item!r}")
    if len(set(value)) != len(value):
        raise ModelError(f"{name} lists a name twice: {value!r}")
    return tuple(value)


def _floats(name: str, value: list, count: int | None = None) -> tuple[float, ...]:
    out = tuple(_typed(f"{name}[{i}]", v, float) for i, v in enumerate(value))
    if count is not None and len(out) != count:
        raise ModelError(f"{name} must have {count} entries, got {len(out)}")
    return out


@contextlib.contextmanager
def _named(source: str, prefix: str, key_prefix: str):
    """Say a parameter class's refusal with the scene file and its key (``seg0.length``, not
    ``SegmentParams.length``)."""
    try:
        yield
    except ModelError as exc:
        raise ModelError(f"{source}: {str(exc).replace(prefix, key_prefix)}") from None


def _calibration(take, source: str, segment_names: list[str]) -> CalibrationSpec:
    """The ``calibration.*`` block, validated: known constants, a symmetric positive semi-definite
    covariance of the right size, a registration given whole."""
    from .model_constants import parse_constants

    names = take("calibration.parameters", list, None, required=True)
    try:
        parse_constants([n if isinstance(n, str) else repr(n) for n in names], segment_names)
    except ModelError as exc:
        raise ModelError(f"{source}: calibration.parameters: {exc}") from None
    n = len(names)
    covariance = _floats(f"{source}: calibration.covariance", take("calibration.covariance", list, []))
    if covariance:
        if len(covariance) != n * n:
            raise ModelError(f"{source}: calibration.covariance must have {n * n} entries ({n} parameters squared, "
                             f"row-major), got {len(covariance)}")
        c = np.asarray(covariance).reshape(n, n)
        scale = np.sqrt(np.outer(np.abs(np.diag(c)), np.abs(np.diag(c))))
        if np.any(np.diag(c) < 0.0):
            raise ModelError(f"{source}: calibration.covariance has a negative variance on its diagonal: "
                             f"{np.diag(c).tolist()}")
        if np.any(np.abs(c - c.T) > 1e-9 * np.maximum(scale, 1e-300)):
            raise ModelError(f"{source}: calibration.covariance must be symmetric (row-major {n} x {n})")
        with np.errstate(invalid="ignore", divide="ignore"):
            d = np.where(np.diag(c) > 0, 1.0 / np.sqrt(np.diag(c)), 0.0)
        smallest = float(np.linalg.eigvalsh(c * np.outer(d, d)).min())
        if smallest < -1e-9:
            raise ModelError(f"{source}: calibration.covariance is not positive semi-definite (its correlation "
                             f"matrix has the eigenvalue {smallest:.3g})")
    samples = take("calibration.samples", int, 0)
    if samples < 0:
        raise ModelError(f"{source}: calibration.samples must be >= 0, got {samples}")
    rms = take("calibration.rms_residual", float, None)
    if rms is not None and rms < 0.0:
        raise ModelError(f"{source}: calibration.rms_residual must be >= 0 m, got {rms:g}")
    xyz = take("calibration.mocap_xyz", list, None)
    rpy = take("calibration.mocap_rpy", list, None)
    frame = take("calibration.mocap_frame", str, "")
    if (xyz is None) != (rpy is None) or (xyz is not None and not frame):
        raise ModelError(f"{source}: a registration needs calibration.mocap_frame, calibration.mocap_xyz (m) and "
                         f"calibration.mocap_rpy (rad) together")
    return CalibrationSpec(
        parameters=tuple(names), covariance=covariance, date=take("calibration.date", str, ""),
        data=take("calibration.data", str, ""), samples=samples, rms_residual=rms, mocap_frame=frame,
        mocap_xyz=None if xyz is None else _floats(f"{source}: calibration.mocap_xyz", xyz, 3),
        mocap_rpy=None if rpy is None else _floats(f"{source}: calibration.mocap_rpy", rpy, 3))


def scene_from_parameters(params: Mapping[str, Any], source: str = "scene") -> Scene:
    """Build and validate a :class:`Scene` from flat ROS parameters.

    Refuses unknown keys, missing components, inconsistent counts and out-of-range values
    with one :class:`ModelError` whose message names the key and says what is expected.
    """
    params = dict(params)
    used: set[str] = set()

    def take(key: str, kind: type, default: Any = None, required: bool = False) -> Any:
        if key not in params:
            if required:
                raise ModelError(f"{source}: missing key {key!r}")
            return default
        used.add(key)
        return _typed(f"{source}: {key}", params[key], kind)

    name = take("scene", str, "unnamed")
    components = take("components", list, None, required=True)
    for comp in components:
        if comp not in COMPONENTS:
            raise ModelError(f"{source}: unknown component {comp!r} in 'components'; known: {list(COMPONENTS)}")
    if not components:
        raise ModelError(f"{source}: 'components' is empty; name at least one of {list(COMPONENTS)}")
    components = frozenset(components)
    kwargs: dict[str, Any] = {"name": name, "components": components}
    kwargs["frame_id"] = take("frame_id", str, "jam_base")
    if not kwargs["frame_id"]:
        raise ModelError(f"{source}: frame_id must not be empty")

    segment_names = _names(f"{source}: segments", take("segments", list, []))
    if "actuator" in components and not segment_names:
        raise ModelError(f"{source}: component 'actuator' needs at least one segment in 'segments'")
    if segment_names and "actuator" not in components:
        raise ModelError(f"{source}: 'segments' are listed but component 'actuator' is not named")
    segments = []
    for seg in segment_names:
        count = take(f"{seg}.fiber_count", int, None)
        angles = take(f"{seg}.fiber_angles", list, None)
        if angles is None and count is None:
            raise ModelError(f"{source}: segment {seg!r} needs 'fiber_angles' (rad) or 'fiber_count'")
        if angles is None:
            angles = [2.0 * math.pi * j / count for j in range(count)]
        angles = _floats(f"{source}: {seg}.fiber_angles", angles)
        if count is not None and count != len(angles):
            raise ModelError(f"{source}: {seg}.fiber_angles lists {len(angles)} angles for "
                             f"{seg}.fiber_count = {count} fibers")
        geometry = {k: take(f"{seg}.{k}", float) for k in ("length", "inner_radius",
                                                             "wall_thickness", "fiber_radius")}
        with _named(source, "SegmentParams.", f"{seg}."):
            segments.append(SegmentParams(name=seg, fiber_angles=angles,
                                          **{k: v for k, v in geometry.items() if v is not None}))
    if segments:
        kwargs["segments"] = tuple(segments)
    else:
        kwargs["segments"] = ()

    chain_names = _names(f"{source}: chains", take("chains", list, []))
    chains = []
    if chain_names:
        placed: list[str] = []
        for chain in chain_names:
            members = _names(f"{source}: {chain}.segments", take(f"{chain}.segments", list, None, required=True))
            for m in members:
                if m not in segment_names:
                    raise ModelError(f"{source}: chain {chain!r} names unknown segment {m!r}")
            placed.extend(members)
            xyz = _floats(f"{source}: {chain}.base_xyz", take(f"{chain}.base_xyz", list, [0, 0, 0]), 3)
            rpy = _floats(f"{source}: {chain}.base_rpy", take(f"{chain}.base_rpy", list, [0, 0, 0]), 3)
            chains.append(ChainSpec(chain, members, xyz, rpy))
        if sorted(placed) != sorted(segment_names):
            raise ModelError(f"{source}: every segment must be in exactly one chain; chains hold "
                             f"{placed}, segments are {list(segment_names)}")
    elif segment_names:
        chains.append(ChainSpec("chain0", segment_names))
    kwargs["chains"] = tuple(chains)

    fibers = _names(f"{source}: fibers", take("fibers", list, []))
    if "fiber" in components and not fibers and not segment_names:
        raise ModelError(f"{source}: component 'fiber' needs a fiber channel in 'fibers' or a segment")
    if fibers and "fiber" not in components:
        raise ModelError(f"{source}: 'fibers' are listed but component 'fiber' is not named")
    kwargs["fibers"] = fibers

    fiber_kw = {k: take(f"fiber_model.{k}", kind) for k, kind in _FIBER_MODEL_KEYS.items()}
    with _named(source, "FiberParams.", "fiber_model."):
        kwargs["fiber"] = FiberParams(**{k: v for k, v in fiber_kw.items() if v is not None})
    ogden_kw = {k: take(f"ogden.{k}", kind) for k, kind in _OGDEN_KEYS.items()}
    if ogden_kw["alphas"] is not None:
        ogden_kw["alphas"] = _floats(f"{source}: ogden.alphas", ogden_kw["alphas"])
    if ogden_kw["coefficients"] is not None:
        ogden_kw["coefficients"] = _floats(f"{source}: ogden.coefficients", ogden_kw["coefficients"])
    with _named(source, "OgdenParams", "ogden"):
        kwargs["ogden"] = OgdenParams(**{k: v for k, v in ogden_kw.items() if v is not None})

    for key in ("pressure_max", "limit_margin", "nominal_pressure", "vacuum_pressure", "jam_threshold",
                "slip_margin", "strain_limit", "vacuum_fit_max"):
        value = take(key, float)
        if value is not None:
            kwargs[key] = value
    model = take("segment_model", str, None)
    if model is not None:
        if model not in SEGMENT_MODELS:
            raise ModelError(f"{source}: segment_model must be one of {list(SEGMENT_MODELS)}, got {model!r}")
        kwargs["segment_model"] = model

    if "membrane" in components:
        mem_kw = {k: take(f"membrane.{k}", kind) for k, kind in _MEMBRANE_KEYS.items()}
        kwargs["membrane"] = MembraneSpec(**{k: v for k, v in mem_kw.items() if v is not None})
        m = kwargs["membrane"]
        for key in ("radius", "thickness", "stretch_per_pressure", "shear_modulus"):
            if getattr(m, key) is not None and not getattr(m, key) > 0:
                raise ModelError(f"{source}: membrane.{key} must be > 0, got {getattr(m, key)}")
        if m.samples < 3:
            raise ModelError(f"{source}: membrane.samples must be >= 3, got {m.samples}")
    else:
        stray = sorted(k for k in params if k.startswith("membrane."))
        if stray:
            raise ModelError(f"{source}: {stray[0]!r} is set but component 'membrane' is not named")

    if any(k.startswith("calibration.") for k in params):
        kwargs["calibration"] = _calibration(take, source, [s.name for s in kwargs["segments"]])

    unknown = sorted(set(params) - used)
    if unknown:
        raise ModelError(f"{source}: unknown key {unknown[0]!r}" +
                         (f" (and {len(unknown) - 1} more)" if len(unknown) > 1 else "") +
                         "; see docs/scenes.md for the keys a scene takes")

    scene = Scene(**kwargs)
    _check_limits(scene, source)
    return scene


def _check_limits(scene: Scene, source: str) -> None:
    """Pressures of the scene against each other and against the physics' limits."""
    if not 0.0 <= scene.limit_margin < 1.0:
        raise ModelError(f"{source}: limit_margin must be in [0, 1), got {scene.limit_margin}")
    if not scene.pressure_max > 0.0:
        raise ModelError(f"{source}: pressure_max must be > 0 Pa (a safe maximum chamber pressure), "
                         f"got {scene.pressure_max:.6g} Pa")
    if not 0.0 <= scene.nominal_pressure <= scene.pressure_max:
        raise ModelError(f"{source}: nominal_pressure must be in [0, pressure_max = "
                         f"{scene.pressure_max:.6g}] Pa, got {scene.nominal_pressure:.6g} Pa")
    E = scene.fiber.E
    if not -E < scene.vacuum_pressure < 0.0:
        raise ModelError(f"{source}: vacuum_pressure must be in (-E, 0) = ({-E:.6g}, 0) Pa gauge, "
                         f"got {scene.vacuum_pressure:.6g} Pa")
    if not 0.0 < scene.jam_threshold < -scene.vacuum_pressure:
        raise ModelError(f"{source}: jam_threshold must be in (0, |vacuum_pressure| = "
                         f"{-scene.vacuum_pressure:.6g}) Pa, got {scene.jam_threshold:.6g} Pa")
    if not 0.0 <= scene.slip_margin < 1.0:
        raise ModelError(f"{source}: slip_margin must be in [0, 1), got {scene.slip_margin}")
    if not 0.0 < scene.strain_limit < 1.0:
        raise ModelError(f"{source}: strain_limit must be in (0, 1) (a jammed fiber's largest strain; Note S1: "
                         f"0.1 normal, degraded beyond 0.2), got {scene.strain_limit}")
    if not 0.0 < scene.vacuum_fit_max < E:
        raise ModelError(f"{source}: vacuum_fit_max must be in (0, E) = (0, {E:.6g}) Pa (the largest vacuum "
                         f"magnitude eq 6 is trusted at), got {scene.vacuum_fit_max:.6g} Pa")
    if -scene.vacuum_pressure > scene.vacuum_fit_max:
        raise ModelError(f"{source}: vacuum_pressure = {scene.vacuum_pressure:.6g} Pa is beyond the fitted range of "
                         f"eq 6 (0 to vacuum_fit_max = {scene.vacuum_fit_max:.6g} Pa of vacuum) by "
                         f"{-scene.vacuum_pressure - scene.vacuum_fit_max:.6g} Pa; raise vacuum_fit_max only with "
                         f"a fit that covers it")
    if scene.segments:
        from .actuator import limit_point

        for seg in scene.segments:
            _, p_limit = limit_point(scene.ogden, seg.inner_radius, seg.wall_thickness)
            allowed = (1.0 - scene.limit_margin) * p_limit
            if scene.pressure_max > allowed:
                raise ModelError(
                    f"{source}: pressure_max = {scene.pressure_max:.6g} Pa exceeds the safe limit "
                    f"{allowed:.6g} Pa of segment {seg.name!r} (limit-point pressure {p_limit:.6g} Pa "
                    f"less a margin of {scene.limit_margin:.0%}); lower it by "
                    f"{scene.pressure_max - allowed:.6g} Pa")
        _check_slip(scene, source)


def _check_slip(scene: Scene, source: str) -> None:
    """The scene's vacuum must hold every taut fiber below (1 - slip_margin) of its slip
    tension (Note S2, eq 17) at pressure_max, for every jamming pattern, in the equilibrium
    model (whatever segment_model is: slip is physical, the kinematic rule only ignores it)."""
    from .slip import worst_pattern_load

    dp = -scene.vacuum_pressure
    allowed_usage = 1.0 - scene.slip_margin
    for seg in scene.segments:
        try:
            tension, limit, pattern = worst_pattern_load(seg, scene.ogden, scene.fiber, dp, scene.pressure_max)
        except ModelError as exc:
            raise ModelError(f"{source}: segment {seg.name!r} at pressure_max: {exc}") from None
        if tension > allowed_usage * limit:
            from .slip import minimum_safe_vacuum

            try:
                need = f"about {minimum_safe_vacuum(scene.fiber, tension, scene.slip_margin):.6g} Pa of vacuum"
            except ModelError as exc:
                need = f"no vacuum below E is enough ({exc})"
            fibers = ", ".join(fiber_channel(seg.name, j) for j in pattern)
            raise ModelError(
                f"{source}: vacuum_pressure = {scene.vacuum_pressure:.6g} Pa is too weak for pressure_max = "
                f"{scene.pressure_max:.6g} Pa: with {fibers} jammed a fiber of segment {seg.name!r} carries "
                f"{tension:.4g} N, {100.0 * tension / limit:.4g} % of its slip tension {limit:.4g} N (eq 17), "
                f"above the allowed {100.0 * allowed_usage:.4g} % (slip_margin {scene.slip_margin:g}); "
                f"the fibers need {need}, or lower pressure_max")


def load_scene(path: str | os.PathLike) -> Scene:
    """Read and validate the ``/**`` section of a scene file."""
    flat, _ = read_parameter_file(path)
    return scene_from_parameters(flat, source=os.path.basename(os.fspath(path)))


def default_scene() -> Scene:
    """One segment with 8 fibers at j x 45 deg, the defaults of docs/model.md (the omni scene)."""
    return scene_from_parameters({"scene": "omni", "components": ["actuator"], "segments": ["seg0"],
                                  "seg0.fiber_count": 8}, source="default scene")
