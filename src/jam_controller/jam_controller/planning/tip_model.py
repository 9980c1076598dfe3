"""The planned chains' tips from a measured state, with the scene's segment model (pure: no rclpy).

What the planner's closed loop judges: :func:`jam_model.chain_model.chain_model`, the function the
model node computes its outputs with, so that both agree on the pose. With ``tip_feedback: measured``
the model can be corrected by measured tips: :func:`fit_to_tips` fits the Ogden unit and a scale of
every fiber radius (:func:`jam_controller.tip_feedback.fit_mismatch`) and :func:`corrected_scene` is the
scene with them. SI units: Pa, m.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable, Mapping, Sequence

import numpy as np

__all__ = ["chain_tips", "corrected_scene", "fit_to_tips", "predictor"]


def chain_tips(scene, fibers: Mapping[str, tuple], chambers: Mapping[str, float],
               chain_indices: Sequence[int], locks: Mapping[int, list] | None = None) -> np.ndarray:
    """(k, 4, 4): the tips of the given chains with ``scene``'s constants and segment model, in the scene
    base frame. ``fibers``: :func:`jam_model.measurement.measured_inputs` of a state; ``chambers``:
    name -> Pa gauge (>= 0), e.g. :func:`jam_model.measurement.chamber_inputs`; ``locks``: chain index ->
    one (q_i,) array of lock stretches per segment (a jam-timing plan's; None: every fiber locked at rest)."""
    from jam_model.chain_model import chain_model, chain_vacuums
    from jam_model.measurement import chain_inputs

    tips = []
    for index in chain_indices:
        chain = scene.chains[index]
        segments = scene.chain_segments(chain)
        patterns, pressures = chain_inputs(segments, fibers, chambers)
        model = chain_model(scene, segments, patterns, pressures, chain_vacuums(segments, fibers), base=chain.base,
                            lock_stretch=None if not locks or index not in locks else locks[index])
        tips.append(model.pose.tips[-1])
    return np.array(tips)


def predictor(scene, model_scene, fibers: Mapping[str, tuple], chamber_names: Sequence[str],
              chamber_pressures: Sequence[float], chain_indices: Sequence[int],
              locks: Mapping[int, list] | None = None) -> Callable:
    """predict(chamber pressures) -> the chains' tips (:func:`chain_tips` with ``model_scene``) for the
    measured fiber state ``fibers``; a chamber the argument does not name keeps its measured pressure
    (``chamber_names``, ``chamber_pressures`` of the state, read as ``scene`` reads them); ``locks``: as
    :func:`chain_tips` takes them."""
    from jam_model.measurement import chamber_inputs

    names, measured = list(chamber_names), list(chamber_pressures)

    def predict(pressures: Mapping[str, float]) -> np.ndarray:
        values = [float(pressures.get(n, p)) for n, p in zip(names, measured)]
        return chain_tips(model_scene, fibers, chamber_inputs(scene, names, values), chain_indices, locks)
    return predict


def corrected_scene(scene, unit: float, radius_scale: float):
    """The scene with Ogden unit ``unit`` (Pa) and every fiber radius times ``radius_scale``."""
    segments = tuple(replace(s, fiber_radius=s.fiber_radius * radius_scale) for s in scene.segments)
    return replace(scene, ogden=replace(scene.ogden, unit=unit), segments=segments)


def fit_to_tips(scene, samples: Sequence[tuple], start: tuple[float, float]):
    """The Ogden unit and fiber-radius scale (tip_feedback.MismatchFit) whose model tips at the measured
    pressures are closest to the measured tips. ``samples``: (fibers, chamber pressures Pa, measured tips
    (k, 3) m, chain indices) per judged state; ``start``: (unit Pa, radius scale) to start from."""
    from ..tip_feedback import fit_mismatch

    def residuals(unit: float, radius_scale: float) -> np.ndarray:
        model = corrected_scene(scene, unit, radius_scale)
        out = []
        for fibers, pressures, measured, chains in samples:
            chambers = {name: max(p, 0.0) for name, p in pressures.items()}   # as chamber_inputs reads them
            out.append((chain_tips(model, fibers, chambers, chains)[:, :3, 3] - measured).ravel())
        return np.concatenate(out)

    return fit_mismatch(residuals, scene.ogden.unit, start, len(samples))
