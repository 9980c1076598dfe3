#!/usr/bin/env python3
"""Benchmark of path planning (jam_controller.solver.path_plan) on the arm scene.

Each path is planned as a whole (``plan_path``: fewest switches, switch penalty 100) and
waypoint by waypoint (``greedy_path``: ``solve_pose`` on each alone, what the planner does for a
pose target), same solver, same run: planning time (best of ``repeat``, wall clock), switches,
unreachable waypoints, largest planned error, predicted execution time (ramps and switches at
the documented rates).  Paths:

* two sweeps: 20 waypoints, the pattern "f0 on both segments" inflated 2 -> 12 kPa and back to
  1 kPa (near straight), then "f1 on both segments" from 1 to 12 kPa (seg1 at 0.6 of seg0);
* circle and figure of eight in the vertical plane y = 0 above the base (the plane fibers f0
  and f2 bend the arm in), centred on the tip of "f0 on both segments" at 6 kPa each: circle of
  radius 20 mm, eight 40 mm wide and 20 mm high, 24 waypoints each.  How chosen reachable:
  every pattern combination reaches a 2-D surface of tip positions (two chamber pressures), so a
  path is reachable only where it lies on those surfaces; the vertical plane y = 0 is covered by
  the patterns of fibers f0 and f2 (and the unjammed one), and 20 mm around that centre every
  waypoint is within tolerance (the table's unreachable column shows it; 10 to 40 mm were tried);
* for contrast, a horizontal circle about the base axis through the tip of "f0 on both
  segments" at 3 kPa: it only crosses those surfaces at points: waypoints between them are
  unreachable and the reachable ones switch at almost every step.

    python bench/bench_path.py [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

_ROOT = Path(__file__).resolve().parents[1]
try:
    from jam_controller.solver import ChainSolver
    from jam_controller.solver.path_plan import greedy_path, plan_path
    from jam_model.scene import load_scene
except ImportError:  # source checkout without the workspace environment
    sys.path.insert(0, str(_ROOT / "src" / "jam_model"))
    sys.path.insert(0, str(_ROOT / "src" / "jam_controller"))
    from jam_controller.solver import ChainSolver
    from jam_controller.solver.path_plan import greedy_path, plan_path
    from jam_model.scene import load_scene


def jammed(*fibers):
    """One bool pattern per segment of the arm (4 fibers each)."""
    out = []
    for f in fibers:
        p = np.zeros(4, dtype=bool)
        p[list(f)] = True
        out.append(p)
    return out


def paths(solver) -> dict:
    f0, f1 = jammed((0,), (0,)), jammed((1,), (1,))
    first = np.concatenate([np.linspace(2e3, 12e3, 5), np.linspace(12e3, 1e3, 5)])
    second = np.linspace(1e3, 12e3, 10)
    sweeps = np.array([solver.forward(f0, [p, p])[:3, 3] for p in first]
                      + [solver.forward(f1, [p, 0.6 * p])[:3, 3] for p in second])
    ang = np.linspace(0.0, 2.0 * math.pi, 24, endpoint=False)
    c = solver.forward(f0, [6e3, 6e3])[:3, 3]
    circle = np.stack([c[0] + 0.02 * np.cos(ang), np.zeros_like(ang), c[2] + 0.02 * np.sin(ang)], axis=1)
    eight = np.stack([c[0] + 0.02 * np.sin(ang), np.zeros_like(ang), c[2] + 0.01 * np.sin(2.0 * ang)], axis=1)
    h = solver.forward(f0, [3e3, 3e3])[:3, 3]
    r = float(np.hypot(h[0], h[1]))
    horizontal = np.stack([r * np.cos(ang), r * np.sin(ang), np.full_like(ang, h[2])], axis=1)
    return {"two sweeps": sweeps, "circle, plane y = 0": circle, "figure of eight, plane y = 0": eight,
            "horizontal circle": horizontal}


def best_time(fn, repeat):
    out, best = None, math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, best


def summary(plan) -> dict:
    ok = [w for w in plan.waypoints if w.status.name == "OK"]
    return {"switches": plan.switches, "unreachable": len(plan.unreachable),
            "max_error_mm": 1e3 * max((w.error for w in ok), default=math.nan),
            "execution_s": plan.total_time}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    repeat = 1 if args.quick else 3
    scene = load_scene(_ROOT / "config" / "scenes" / "arm.yaml")
    chain = scene.chains[0]
    solver = ChainSolver(scene.chain_segments(chain), scene.ogden, scene.pressure_max, base=chain.base)
    rows = []
    for name, path in paths(solver).items():
        whole, t_whole = best_time(lambda: plan_path(solver, path), repeat)
        alone, t_alone = best_time(lambda: greedy_path(solver, path), repeat)
        rows.append({"path": name, "waypoints": len(path), "plan_ms": 1e3 * t_whole, "greedy_ms": 1e3 * t_alone,
                     "over_greedy": t_whole / t_alone, "plan": summary(whole), "greedy": summary(alone)})
    data = {"config": {"scene": "arm", "position_tolerance_m": solver.position_tolerance, "switch_penalty": 100.0,
                       "candidates": whole.stats["candidates"], "repeat": repeat,
                       "timing": f"best of {repeat} per path (wall clock, this machine)"},
            "rows": rows}
    text = json.dumps(data, indent=1)
    if args.json:
        Path(args.json).write_text(text, encoding="utf-8")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
