#!/usr/bin/env python3
"""Benchmark of jam-timing plans (jam_controller.solver.jam_timing) on the omni scene.

Direction targets of one segment, on/off valves at the scene's one vacuum level:

* rows: the azimuths 10, 33, 77, 100, 200, 345 deg at bend angles 30, 55 and 80 deg: the static
  plan's error (ChainSolver.solve_direction, today's planner), the jam-timing plan's error and
  steps, its solve time (best of ``repeat``) and that time over the static solve's of the same run;
  the sensitivity of the planned direction to the jam pressure of step 2 (deg per 100 Pa, both
  ways, from the model with the lock stretch of a fiber jammed 100 Pa off);
* sweep: 24 evenly spaced azimuths at a bend of 55 deg, worst and median error of both;
* the equilibrium model on the same six azimuths at 55 deg (fewer repeats: ~0.1 s per solve).

    python bench/bench_jam_timing.py [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

_ROOT = Path(__file__).resolve().parents[1]
try:
    from jam_controller.solver import ChainSolver
    from jam_controller.solver.jam_timing import JamTimingSolver, target_vector
    from jam_model import segment_state
    from jam_model.kinematics import fiber_stretches
    from jam_model.scene import load_scene
except ImportError:  # source checkout without the workspace environment
    sys.path.insert(0, str(_ROOT / "src" / "jam_model"))
    sys.path.insert(0, str(_ROOT / "src" / "jam_controller"))
    from jam_controller.solver import ChainSolver
    from jam_controller.solver.jam_timing import JamTimingSolver, target_vector
    from jam_model import segment_state
    from jam_model.kinematics import fiber_stretches
    from jam_model.scene import load_scene

DEG = math.pi / 180.0
AZIMUTHS = (10, 33, 77, 100, 200, 345)
BENDS = (30, 55, 80)


def best_time(fn, repeat):
    out, best = None, math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, best


def sensitivity(scene, plan, dp=100.0):
    """deg: the largest change of the final direction when step 2's fiber jams at p2 +- dp."""
    seg = scene.segments[0]
    first, second = plan.steps
    [j] = second.jam
    worst = 0.0
    for d in (-dp, dp):
        st = segment_state(seg, scene.ogden, np.array(first.pattern), max(first.pressure + d, 0.0))
        locks = np.where(np.array(second.pattern), second.lock_stretch, 1.0)
        locks[j] = float(fiber_stretches(seg, st.curvature, st.direction, st.arc_length)[j])
        fin = segment_state(seg, scene.ogden, np.array(second.pattern), second.pressure, lock_stretch=locks)
        worst = max(worst, abs(math.remainder(fin.direction - second.direction, 2 * math.pi)) / DEG)
    return worst


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    repeat = 2 if args.quick else 5
    scene = load_scene(_ROOT / "src" / "jam_controller" / "config" / "scenes" / "omni.yaml")
    seg = scene.segments[0]
    timing = JamTimingSolver(seg, scene.ogden, scene.pressure_max)
    static = ChainSolver(scene.segments, scene.ogden, scene.pressure_max)
    rows = []
    for az in AZIMUTHS:
        for bend in BENDS:
            target = target_vector(bend * DEG, az * DEG)
            plan, t_jam = best_time(lambda: timing.solve(bend * DEG, az * DEG), repeat)
            today, t_static = best_time(lambda: static.solve_direction(target), repeat)
            rows.append({"azimuth_deg": az, "bend_deg": bend, "static_error_deg": today.orientation_error / DEG,
                         "error_deg": plan.error / DEG, "steps": len(plan.steps), "solve_ms": 1e3 * t_jam,
                         "static_solve_ms": 1e3 * t_static, "over_static": t_jam / t_static,
                         "evaluations": plan.evaluations,
                         "jam_pressure_pa": plan.steps[0].pressure if len(plan.steps) == 2 else None,
                         "lock_stretch": max(plan.steps[-1].lock_stretch),
                         "deg_per_100pa": sensitivity(scene, plan) if len(plan.steps) == 2 else None})
    sweep = {"static": [], "jam_timing": []}
    for k in range(24):
        az = 15.0 * k
        sweep["static"].append(static.solve_direction(target_vector(55 * DEG, az * DEG)).orientation_error / DEG)
        sweep["jam_timing"].append(timing.solve(55 * DEG, az * DEG).error / DEG)
    eq = JamTimingSolver(seg, scene.ogden, scene.pressure_max, model="equilibrium", fiber=scene.fiber,
                         vacuum=abs(scene.vacuum_pressure))
    eq_rows = []
    for az in AZIMUTHS:
        plan, t = best_time(lambda: eq.solve(55 * DEG, az * DEG), 1)
        eq_rows.append({"azimuth_deg": az, "bend_deg": 55, "error_deg": plan.error / DEG,
                        "static_error_deg": plan.static_error / DEG, "steps": len(plan.steps), "solve_ms": 1e3 * t,
                        "evaluations": plan.evaluations})
    times = [r["solve_ms"] for r in rows]
    data = {"config": {"scene": "omni", "pressure_max_pa": scene.pressure_max, "repeat": repeat,
                       "timing": f"best of {repeat} per target (wall clock, this machine)"},
            "rows": rows, "equilibrium": eq_rows,
            "sweep": {k: {"max_deg": max(v), "median_deg": statistics.median(v)} for k, v in sweep.items()},
            "median_solve_ms": statistics.median(times), "median_over_static": statistics.median(
                [r["over_static"] for r in rows]), "worst_error_deg": max(r["error_deg"] for r in rows)}
    text = json.dumps(data, indent=1)
    if args.json:
        Path(args.json).write_text(text, encoding="utf-8")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
