"""Direction targets planned with jam timing (pure: no rclpy): fibers jammed mid-inflation lock at
the length they have then, so that one segment points between its static patterns' directions
(:mod:`jam_controller.solver.jam_timing`).

:func:`jam_timing_direction` plans a direction target of a one-segment chain as a sequence of steps
and returns it only when it is strictly better than the static plan it is given; the plan's
``relock`` re-solves the final pressure for the pressures the fibers were measured to jam at (the
execution's :class:`~jam_controller.sequence.SequenceTracker` calls it). SI units: Pa, rad, m, s.
"""

from __future__ import annotations

import math

import numpy as np

from jam_model.channels import fiber_channel

from ..plan_status import Status
from ..scene_targets import ScenePlan
from ..sequence import SequenceStep

__all__ = ["jam_timing_direction"]


def jam_timing_direction(scene, chain_index: int, target, planning_max: float, static: ScenePlan,
                         orientation_tolerance: float, jam_timeout: float) -> ScenePlan | None:
    """The jam-timing plan of the direction ``target`` (3-vector, scene base frame) for chain
    ``chain_index``, or None when the chain has more than one segment or the sequence is not
    strictly better than ``static`` (its orientation_error)."""
    from ..solver.jam_timing import TIE, JamTimingSolver

    chain = scene.chains[chain_index]
    segments = scene.chain_segments(chain)
    if len(segments) != 1 or static.status == Status.INVALID:
        return None
    seg = segments[0]
    solver = JamTimingSolver(seg, scene.ogden, planning_max, model=scene.segment_model, fiber=scene.fiber,
                             vacuum=-scene.vacuum_pressure, base=chain.base)
    plan = solver.solve_vector(target)
    if plan.static or not plan.error < static.orientation_error - TIE:
        return None
    names = [fiber_channel(seg.name, j) for j in range(seg.n_fibers)]
    steps = [SequenceStep(fibers=dict(zip(names, (bool(b) for b in s.pattern))), jam=tuple(names[j] for j in s.jam),
                          chambers={seg.name: float(s.pressure)}, jam_timeout=jam_timeout,
                          jam_pressure=float(s.jam_pressure),
                          lock_stretch={n: float(v) for n, v in zip(names, s.lock_stretch)}, tip=np.array(s.tip))
             for s in plan.steps]
    v = np.asarray(target, dtype=float)
    local = chain.base[:3, :3].T @ (v / np.linalg.norm(v))
    bend = math.atan2(math.hypot(local[0], local[1]), local[2])

    def relock(lock_pressures):
        """{channel: Pa gauge} the fibers jammed at -> ({chamber: Pa} final setpoints, {chain: [locks]}, tip)."""
        by_index = {names.index(n): float(p) for n, p in lock_pressures.items() if n in names}
        pressure, locks, tip = solver.relocked(plan, by_index, bend)
        return {seg.name: float(pressure)}, {chain_index: [np.asarray(locks, dtype=float)]}, np.asarray(tip)

    last = plan.steps[-1]
    status = Status.OK if plan.error <= orientation_tolerance else Status.APPROXIMATE
    out = ScenePlan(status, fibers=dict(steps[-1].fibers), chambers=dict(steps[-1].chambers),
                    vacuum_pressure=scene.vacuum_pressure, chain_tips=[np.array(last.tip)],
                    chain_indices=[chain_index], orientation_error=float(plan.error),
                    solve_time=float(static.solve_time) + float(plan.solve_time),
                    candidates=int(static.candidates) + int(plan.evaluations),
                    message=f"{status.name}: {plan.message}", steps=steps, static_error=float(static.orientation_error))
    out.relock = relock
    return out
