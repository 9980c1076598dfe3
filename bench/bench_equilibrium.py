"""Kinematic vs equilibrium segment model, and vacuum as a control.

1. Omni natural patterns (single, adjacent pair, adjacent triple) at 10 kPa, fibers at the
   scene's 10 kPa vacuum: bend angle and direction of the paper's rule, of the equilibrium
   model with Table S2 fibers, and of the equilibrium model at k = 1e9 N/m; taut fibers'
   stretch, tension and slip usage; solve time of each model.
2. Single fiber at 10 kPa against its vacuum (bend, stretch, tension, slip tension).
3. 24 azimuths at 10 kPa ('azimuth' direction mode): direction error of binary plans (the
   paper's rule; the equilibrium model at one vacuum level) and of graded per-fiber vacuum
   plans (jam_controller.graded), and their solve times.
4. Arm pose targets (kinematically reachable, like bench_planner.py): the kinematic plan
   evaluated in the equilibrium model, the binary re-solve of its pressures, and the graded
   re-solve of pressures and vacuums.

    PYTHONPATH=src/jam_model:src/jam_controller python bench/bench_equilibrium.py [--quick] [--json PATH]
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

from jam_model.equilibrium import segment_equilibrium, solve_segment
from jam_model.kinematics import Mode, forward_kinematics, pattern_geometry, segment_state
from jam_model.scene import load_scene
from jam_model.slip import fiber_loads, slip_tension
from jam_controller.graded import binary_direction_plan, capability_for, graded_direction_plan, pose_plan
from jam_controller.solver import ChainSolver

REPO = Path(__file__).resolve().parents[1]
OMNI = load_scene(REPO / "config/scenes/omni.yaml")
ARM = load_scene(REPO / "config/scenes/arm.yaml")
SEG = OMNI.segments[0]
P_NOM = 10e3      # Pa
DP = -OMNI.vacuum_pressure


def timed(fn, repeat):
    best = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best.append(time.perf_counter() - t0)
    return out, statistics.median(best)


def natural_patterns():
    out = {}
    for name, idx in (("single", [0]), ("pair", [0, 1]), ("triple", [7, 0, 1])):
        m = np.zeros(8, bool)
        m[idx] = True
        out[name] = m
    return out


def bench_patterns(repeat):
    rows = []
    for name, mask in natural_patterns().items():
        kin, t_kin = timed(lambda: segment_state(SEG, OMNI.ogden, mask, P_NOM), repeat)
        eq, t_eq = timed(lambda: segment_equilibrium(SEG, OMNI.ogden, OMNI.fiber, mask, DP, P_NOM), repeat)
        stiff = solve_segment(SEG, OMNI.ogden, np.where(mask, 1e9, 0.0), P_NOM)
        loads = fiber_loads(OMNI.fiber, mask, DP, eq.fiber_tension)
        taut = eq.taut
        rows.append({
            "pattern": name, "jammed": np.flatnonzero(mask).tolist(),
            "kinematic_bend_deg": math.degrees(kin.bend_angle), "kinematic_direction_deg": math.degrees(kin.direction),
            "equilibrium_bend_deg": math.degrees(eq.bend_angle),
            "equilibrium_direction_deg": math.degrees(eq.direction),
            "stiff_bend_deg": math.degrees(stiff.bend_angle), "stiff_direction_deg": math.degrees(stiff.direction),
            "ratio_to_stiff": eq.bend_angle / stiff.bend_angle, "ratio_to_kinematic": eq.bend_angle / kin.bend_angle,
            "stiff_ratio_to_kinematic": stiff.bend_angle / kin.bend_angle,
            "taut_fibers": np.flatnonzero(taut).tolist(),
            "fiber_stretch_mm": (1e3 * eq.fiber_extension[taut]).tolist(),
            "fiber_tension_n": eq.fiber_tension[taut].tolist(),
            "stiff_fiber_tension_n": stiff.fiber_tension[stiff.taut].tolist(),
            "slip_usage": loads.usage[taut].tolist(), "slip_tension_n": float(slip_tension(OMNI.fiber, DP)),
            "kinematic_us": 1e6 * t_kin, "equilibrium_us": 1e6 * t_eq, "iterations": eq.iterations,
            "residual": eq.residual,
        })
    return rows


def bench_vacuum_sweep():
    mask = natural_patterns()["single"]
    rows = []
    for dp in (2e3, 5e3, 10e3, 20e3, 40e3, 60e3, 73.8e3):
        eq = segment_equilibrium(SEG, OMNI.ogden, OMNI.fiber, mask, dp, P_NOM)
        rows.append({"vacuum_kpa": dp / 1e3, "stiffness_n_per_m": float(eq.fiber_stiffness[0]),
                     "bend_deg": math.degrees(eq.bend_angle), "stretch_mm": 1e3 * float(eq.fiber_extension[0]),
                     "tension_n": float(eq.fiber_tension[0]), "slip_tension_n": float(slip_tension(OMNI.fiber, dp))})
    return rows


def bench_azimuths(quick):
    cap = capability_for(OMNI, per_fiber=True)
    binary_direction_plan(OMNI, 0.0)              # the pattern table (once per scene and pressure)
    angles = np.asarray(SEG.fiber_angles)
    kin_err, bin_err, gr_err, t_bin, t_gr, bend_bin, bend_gr, vac_max = [], [], [], [], [], [], [], []
    ks = range(0, 24, 5) if quick else range(24)
    kin_dirs = []
    for code in range(1, 256):
        m = np.array([(code >> j) & 1 for j in range(8)], bool)
        g = pattern_geometry(angles, m)
        if g.mode == Mode.BEND:
            kin_dirs.append(g.direction)
    kin_dirs = np.array(kin_dirs)
    for k in ks:
        az = math.radians(15.0 * k)
        kin_err.append(float(np.min(np.abs((kin_dirs - az + math.pi) % (2 * math.pi) - math.pi))))
        b = binary_direction_plan(OMNI, az)
        g = graded_direction_plan(OMNI, az, cap)
        bin_err.append(b.error)
        gr_err.append(g.error)
        t_bin.append(b.solve_time)
        t_gr.append(g.solve_time)
        bend_bin.append(math.degrees(b.states[0].bend_angle))
        bend_gr.append(math.degrees(g.states[0].bend_angle))
        vac_max.append(float(max(v.max() for v in g.vacuums)))
    deg = lambda xs: [math.degrees(x) for x in xs]  # noqa: E731
    return {"n": len(bin_err), "kinematic_error_deg": deg(kin_err), "binary_error_deg": deg(bin_err),
            "graded_error_deg": deg(gr_err), "binary_ms": [1e3 * t for t in t_bin],
            "graded_ms": [1e3 * t for t in t_gr], "binary_bend_deg": bend_bin, "graded_bend_deg": bend_gr,
            "graded_vacuum_max_kpa": [v / 1e3 for v in vac_max],
            "capability": {"vacuum_min": cap.vacuum_min, "vacuum_max": cap.vacuum_max}}


def bench_arm(n, seed):
    rng = np.random.default_rng(seed)
    segs = list(ARM.segments)
    solver = ChainSolver(segs, ARM.ogden, pressure_max=ARM.pressure_max)
    cap = capability_for(ARM, per_fiber=True)
    rows = []
    while len(rows) < n:
        pats = [rng.random(4) < 0.4 for _ in segs]
        if all(pattern_geometry(s.fiber_angles, p).mode == Mode.LOCKED for s, p in zip(segs, pats)):
            continue
        P = rng.uniform(0.0, ARM.pressure_max, len(segs))
        target = np.asarray(forward_kinematics(segs, pats, P, ARM.ogden).tips)[-1, :3, 3]
        kin = solver.solve_pose(target)
        from jam_model.equilibrium import equilibrium_chain

        pose, _ = equilibrium_chain(segs, kin.patterns, kin.pressures, [DP, DP], ARM.ogden, ARM.fiber,
                                    samples_per_segment=0)
        kin_in_eq = float(np.linalg.norm(np.asarray(pose.tips)[-1, :3, 3] - target))
        b = pose_plan(ARM, segs, kin.patterns, target, cap, start_pressures=kin.pressures, graded=False)
        g = pose_plan(ARM, segs, kin.patterns, target, cap, start_pressures=b.pressures, graded=True)
        rows.append({"kinematic_ms": 1e3 * kin.solve_time, "kinematic_error_m": kin.position_error,
                     "kinematic_plan_in_equilibrium_m": kin_in_eq, "binary_error_m": b.error, "graded_error_m": g.error,
                     "binary_ms": 1e3 * b.solve_time, "graded_ms": 1e3 * (b.solve_time + g.solve_time),
                     "binary_status": b.status.name, "graded_status": g.status.name})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--seed", type=int, default=16)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    out = {"patterns": bench_patterns(3 if args.quick else 25), "vacuum_sweep": bench_vacuum_sweep(),
           "azimuths": bench_azimuths(args.quick), "arm": bench_arm(4 if args.quick else 20, args.seed),
           "pressure_pa": P_NOM, "vacuum_pa": DP}
    out["wall_s"] = time.perf_counter() - t0
    text = json.dumps(out, indent=1)
    if args.json:
        args.json.write_text(text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
