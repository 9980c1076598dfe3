"""The simulated board's actuator and motion capture: the ``sim.plant.*`` parameters.

``board:=sim`` simulates the pneumatics and, for a scene with an actuator, the actuator itself
(:class:`jam_model.plant.Plant`, constants defaulting to the scene's) and a motion-capture
system on its tips (:class:`jam_model.motion_capture.SimulatedMotionCapture`). The driver
publishes what that system measures on ``tip_pose_measured`` (one chain) or
``tip_pose_measured/<chain>``, in the scene's base frame or (``sim.mocap.*``) in a frame shifted
and turned from it, as an unregistered tracker's. The plant's constants, the noise, the latency
and the frame apply at run time; a value the plant cannot take is refused with the reason and
changes nothing.
"""

from __future__ import annotations

import math

from jam_model.lock_tracker import LOCK_LENGTHS
from jam_model.plant import PlantConstants, plant_problem
from jam_model.scene import SEGMENT_MODELS, Scene

__all__ = ["declare_mocap_frame", "declare_plant_parameters", "mocap_offset_problem", "plant_constants"]

#: ROS parameter -> PlantConstants field
_CONSTANT_KEYS = {"sim.plant.segment_model": "segment_model", "sim.plant.ogden_unit": "ogden_unit",
                  "sim.plant.fiber_radius": "fiber_radius", "sim.plant.length_scale": "length_scale",
                  "sim.plant.unjammed_stiffness": "unjammed_stiffness", "sim.plant.lock_lengths": "lock_lengths"}


def _common_fiber_radius(scene: Scene) -> float:
    """m: the scene's fiber radius when every segment has the same one, else 0 (each its own)."""
    radii = {s.fiber_radius for s in scene.segments}
    return radii.pop() if len(radii) == 1 else 0.0


def plant_constants(scene: Scene, values: dict) -> PlantConstants:
    """PlantConstants from the parameter values (field name -> value); fiber_radius 0 or the
    scene's common radius: each segment keeps its own."""
    radius = float(values["fiber_radius"])
    keep = radius == 0.0 or radius == _common_fiber_radius(scene)
    return PlantConstants(segment_model=str(values["segment_model"]), ogden_unit=float(values["ogden_unit"]),
                          fiber_radius=None if keep else radius, length_scale=float(values["length_scale"]),
                          unjammed_stiffness=float(values["unjammed_stiffness"]),
                          lock_lengths=str(values["lock_lengths"]))


def declare_plant_parameters(node, scene: Scene, live=None) -> dict:
    """Declare ``sim.plant.*`` (descriptors with SI units and ranges) for a scene with an actuator;
    returns the SimulatedBoard keyword arguments (``plant``, ``tip_rate``, ``tip_noise_std``,
    ``tip_latency``). With ``live`` the constants, the noise and the latency apply at run time to
    ``node.board``."""
    from jam_model.node_tools import ConfigurationError, declare

    if not scene.has("actuator"):
        return {}
    values: dict = {}

    def check(field: str):
        def problem(value):
            try:
                constants = plant_constants(scene, {**values, field: value})
            except (TypeError, ValueError) as exc:
                return str(exc)
            return plant_problem(scene, constants)
        return problem

    def apply(field: str):
        def set_value(value):
            values[field] = value
            board = getattr(node, "board", None)
            if board is not None and getattr(board, "plant", None) is not None:
                board.set_plant(plant_constants(scene, values))
        return set_value

    descriptions = {
        "segment_model": (scene.segment_model, f"the plant's segment model: {' | '.join(SEGMENT_MODELS)} (default: "
                                               f"the scene's)", {}),
        "ogden_unit": (scene.ogden.unit, "Pa; the plant's Ogden unit, mu_p = coefficients_p x this (default: the "
                                         "scene's)", dict(low=1e3, high=1e6)),
        "fiber_radius": (_common_fiber_radius(scene), "m; the plant's fiber radius r, every segment (0: each "
                                                      "segment's own; default: the scene's)", dict(low=0.0, high=0.1)),
        "length_scale": (1.0, "1; the plant's rest lengths are the scene's times this", dict(low=0.5, high=2.0)),
        "unjammed_stiffness": (0.0, "N/m; tension-only spring of each free fiber in the plant (0 as in the paper; "
                                    "Note S2 eq 9 gives ~35 N/m; needs segment_model equilibrium)",
                               dict(low=0.0, high=1e4)),
        "lock_lengths": ("rest", f"the plant's lock lengths: {' | '.join(LOCK_LENGTHS)} (rest: every jammed fiber "
                                 "locked at its rest length, the paper's; tracked: at its length when its true "
                                 "vacuum passes jam_threshold)", {}),
    }
    for name, field in _CONSTANT_KEYS.items():
        default, text, limits = descriptions[field]
        if live is None:
            values[field] = declare(node, name, default, text, **limits)
        else:
            values[field] = live.declare(name, default, text, apply(field), **limits)
    problem = check("segment_model")(values["segment_model"])
    if problem:
        raise ConfigurationError(f"parameters 'sim.plant.*': {problem}")
    if live is not None:
        for name, field in _CONSTANT_KEYS.items():      # checked once every constant is known
            live.add_check(name, check(field))
    rate = declare(node, "sim.plant.rate", 100.0, "Hz; rate of the simulated tip measurements (tip_pose_measured)",
                   low=1.0, high=1000.0)
    settings = {"rate": rate}

    def set_sensor(field: str):
        def set_value(value):
            settings[field] = value
            capture = getattr(getattr(node, "board", None), "motion_capture", None)
            if capture is not None:
                setattr(capture, field, value)
        return set_value

    sensor = {"noise_std": ("m; standard deviation of the measured tip position's noise, per axis",
                            2e-4, dict(low=0.0, high=0.1)),
              "latency": ("s; a tip measurement is published this long after the instant it shows",
                          0.01, dict(low=0.0, high=1.0))}
    for field, (text, default, limits) in sensor.items():
        name = f"sim.plant.{field}"
        settings[field] = declare(node, name, default, text, **limits) if live is None else \
            live.declare(name, default, text, set_sensor(field), **limits)
    frame = declare_mocap_frame(node, live)
    return {"plant": plant_constants(scene, values), "tip_rate": settings["rate"],
            "tip_noise_std": settings["noise_std"], "tip_latency": settings["latency"], **frame}


#: m: the largest |offset| per axis of the simulated mocap frame
MOCAP_OFFSET_MAX = 10.0


def mocap_offset_problem(value) -> str | None:
    """Why a value cannot be ``sim.mocap.offset`` (None: it can)."""
    try:
        values = [float(v) for v in value]
    except (TypeError, ValueError):
        return f"must be 3 numbers (m), got {value!r}"
    if len(values) != 3 or isinstance(value, str):
        return f"must be 3 numbers (m: x, y, z), got {len(values)}"
    if not all(math.isfinite(v) and abs(v) <= MOCAP_OFFSET_MAX for v in values):
        return f"each must be a finite number in [{-MOCAP_OFFSET_MAX:g}, {MOCAP_OFFSET_MAX:g}] m, got {values}"
    return None


def declare_mocap_frame(node, live=None) -> dict:
    """Declare ``sim.mocap.offset``, ``sim.mocap.yaw`` and ``sim.mocap.frame_id``: the frame the simulated
    motion capture measures the tips in (p_mocap = Rz(yaw) p_base + offset; default the base frame itself,
    as a tracker registered to the base). Returns the SimulatedBoard keyword arguments ``tip_frame`` and
    ``tip_frame_id``; with ``live`` they apply at run time to ``node.board``'s motion capture."""
    from jam_model.motion_capture import mocap_frame
    from jam_model.node_tools import ConfigurationError, declare

    values: dict = {}

    def apply(field: str):
        def set_value(value):
            values[field] = list(value) if field == "offset" else value
            capture = getattr(getattr(node, "board", None), "motion_capture", None)
            if capture is not None:
                capture.frame = mocap_frame(values["offset"], values["yaw"])
                capture.frame_id = values["frame_id"]
        return set_value

    entries = {
        "offset": ([0.0, 0.0, 0.0], f"m; the scene's base origin in the frame the simulated motion capture measures "
                                    f"tips in (x, y, z; each within +-{MOCAP_OFFSET_MAX:g} m)", {}),
        "yaw": (0.0, "rad; the base frame turned about that frame's z: p_mocap = Rz(yaw) p_base + offset",
                dict(low=-math.pi, high=math.pi)),
        "frame_id": ("", "frame_id of the simulated tip measurements ('': the scene's frame_id)", {}),
    }
    for field, (default, text, limits) in entries.items():
        name = f"sim.mocap.{field}"
        check = mocap_offset_problem if field == "offset" else None
        if live is None:
            values[field] = declare(node, name, default, text, **limits)
        else:
            values[field] = live.declare(name, default, text, apply(field), check=check, **limits)
    problem = mocap_offset_problem(values["offset"])
    if problem:
        raise ConfigurationError(f"parameter 'sim.mocap.offset': {problem}")
    values["offset"] = [float(v) for v in values["offset"]]
    return {"tip_frame": mocap_frame(values["offset"], values["yaw"]), "tip_frame_id": str(values["frame_id"])}

