#!/usr/bin/env python3
"""Benchmarks of the jam_model physics library (plain script, no pytest).

Measures, with time.perf_counter and medians over repeats:
  * forward_kinematics for one 2-segment chain (us per call), against a naive per-segment
    loop over the public API (segment_state + arc_transform + a 4x4 product);
  * batched forward_kinematics (segment evaluations per second) for many patterns x 2
    segments in one call, against the same naive loop;
  * stretch_from_pressure vectorized (evaluations per second) against scipy brentq per
    element;
  * fiber_stiffness single (us per call) and jammed_stiffness vectorized (per second),
    against a Python loop of fiber_stiffness.

Usage:  PYTHONPATH=src/jam_model .venv/bin/python bench/bench_model.py [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np
from scipy.optimize import brentq

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src", "jam_model"))

from jam_model import (FiberParams, OgdenParams, SegmentParams, arc_transform, fiber_stiffness,  # noqa: E402
                       forward_kinematics, limit_point, pressure_from_stretch, segment_state,
                       stretch_from_pressure)
from jam_model.fiber import jammed_stiffness  # noqa: E402


CPU_TIMES: dict = {}


def median_time(fn, repeat: int, number: int = 1, key: str | None = None) -> float:
    """Median over ``repeat`` runs of the wall time (perf_counter) of ``number`` calls, per
    call (s).  The median CPU time of this process (process_time) is kept in CPU_TIMES[key]:
    on a shared machine it is the steadier figure."""
    times, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
        cpu.append((time.process_time() - c0) / number)
    if key:
        CPU_TIMES[key] = statistics.median(cpu)
    return statistics.median(times)


def naive_chain(segs, og, pats, pressures):
    """The same computation, one segment at a time through the public per-segment API."""
    T = np.eye(4)
    tips = []
    for sg, p, P in zip(segs, pats, pressures):
        st = segment_state(sg, og, p, P)
        T = T @ arc_transform(st.curvature, st.direction, st.arc_length)
        tips.append(T)
    return tips


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (< 5 s)")
    ap.add_argument("--json", metavar="PATH", help="write results as JSON {name: {value, unit}}")
    args = ap.parse_args(argv)
    q = args.quick
    rng = np.random.default_rng(0)
    og = OgdenParams()
    segs = [SegmentParams(name="s0"), SegmentParams(name="s1")]
    _, p_max = limit_point(og, segs[0].inner_radius, segs[0].wall_thickness)
    res: dict = {}

    def put(name, value, unit):
        res[name] = {"value": float(value), "unit": unit}
        print(f"{name:48s} {value:14.4g} {unit}")

    # ---------------------------------------------------------------- single chain
    n_calls = 200 if q else 2000
    pats1 = [[rng.random(8) < 0.3 for _ in segs] for _ in range(n_calls)]
    pres1 = [rng.uniform(0, 0.9 * p_max, 2) for _ in range(n_calls)]
    forward_kinematics(segs, pats1[0], pres1[0], og)     # warm caches (tables, limit point)
    it = iter(range(10**12))

    def one():
        i = next(it) % n_calls
        forward_kinematics(segs, pats1[i], pres1[i], og)

    def one_naive():
        i = next(it) % n_calls
        naive_chain(segs, og, pats1[i], pres1[i])

    t_fk = median_time(one, repeat=7 if q else 15, number=n_calls // 4, key="fk")
    t_nv = median_time(one_naive, repeat=5 if q else 9, number=n_calls // 4)
    put("fk_single_2seg_median", t_fk * 1e6, "us/call")
    put("fk_single_2seg_median_cpu", CPU_TIMES["fk"] * 1e6, "us/call (process CPU time)")
    put("fk_single_2seg_naive_loop_median", t_nv * 1e6, "us/call")
    put("fk_single_speedup_vs_naive", t_nv / t_fk, "x")
    t_fk0 = median_time(lambda: forward_kinematics(segs, pats1[0], pres1[0], og, samples_per_segment=0),
                        repeat=7 if q else 15, number=n_calls // 4)
    put("fk_single_2seg_no_centreline_median", t_fk0 * 1e6, "us/call")

    # ---------------------------------------------------------------- batched chains
    B = 10_000 if q else 100_000
    patsB = [rng.random((B, 8)) < 0.3 for _ in segs]
    presB = rng.uniform(0, 0.9 * p_max, (B, 2))
    for S in (16, 1, 0):
        t = median_time(lambda: forward_kinematics(segs, patsB, presB, og, samples_per_segment=S),
                        repeat=3 if q else 5, key="fkb")
        put(f"fk_batched_{B}x2_samples{S}", 2 * B / t, "segment evals/s")
        put(f"fk_batched_{B}x2_samples{S}_cpu", 2 * B / CPU_TIMES["fkb"], "segment evals/s (process CPU time)")
        put(f"fk_batched_{B}x2_samples{S}_time", t, "s")
    nb = 300 if q else 3000
    t = median_time(lambda: [naive_chain(segs, og, [patsB[0][i], patsB[1][i]], presB[i]) for i in range(nb)],
                    repeat=3)
    naive_rate = 2 * nb / t
    put("fk_naive_loop", naive_rate, "segment evals/s")
    put("fk_batched_speedup_vs_naive", res[f"fk_batched_{B}x2_samples16"]["value"] / naive_rate,
        "x (16 samples, same output as the naive loop's tips plus a centreline)")

    # ---------------------------------------------------------------- stretch inversion
    R, T = segs[0].inner_radius, segs[0].wall_thickness
    lam_star = limit_point(og, R, T)[0]
    M = 100_000 if q else 1_000_000
    p = rng.uniform(0, p_max * (1 - 1e-9), M)
    t = median_time(lambda: stretch_from_pressure(p, og, R, T), repeat=3 if q else 5, key="st")
    put(f"stretch_from_pressure_vector_{M}", M / t, "evals/s")
    put(f"stretch_from_pressure_vector_{M}_cpu", M / CPU_TIMES["st"], "evals/s (process CPU time)")
    lam = stretch_from_pressure(p, og, R, T)
    put("stretch_from_pressure_max_backward_error", float(np.max(np.abs(pressure_from_stretch(lam, og, R, T) - p))
                                                          / p_max), "relative to P_max")
    t = median_time(lambda: stretch_from_pressure(float(p[0]), og, R, T), repeat=7, number=2000 if not q else 300)
    put("stretch_from_pressure_scalar", t * 1e6, "us/call")
    mu, al = og.mu, og.alphas

    def eq28(x):
        return 2 * T / R * sum(m * (x ** (a - 1) - x ** (-a / 2 - 1)) for m, a in zip(mu, al))
    nb = 300 if q else 3000
    t = median_time(lambda: [brentq(lambda x: eq28(x) - v, 1.0, lam_star, xtol=1e-15, rtol=1e-15) for v in p[:nb]],
                    repeat=3)
    put("stretch_brentq_loop_baseline", nb / t, "evals/s")
    put("stretch_vector_speedup_vs_brentq", res[f"stretch_from_pressure_vector_{M}"]["value"] / (nb / t), "x")

    # ---------------------------------------------------------------- fiber
    fp = FiberParams()
    t = median_time(lambda: fiber_stiffness(fp, vacuum_pa=40e3), repeat=7, number=2000 if not q else 300)
    put("fiber_stiffness_single", t * 1e6, "us/call")
    put("fiber_stiffness_single_rate", 1 / t, "evals/s")
    K = 100_000 if q else 1_000_000
    dp = rng.uniform(0, 0.999 * fp.E, K)
    t = median_time(lambda: jammed_stiffness(fp, dp), repeat=3 if q else 5)
    put(f"jammed_stiffness_vector_{K}", K / t, "evals/s")
    nb = 500 if q else 5000
    t = median_time(lambda: [fiber_stiffness(fp, vacuum_pa=float(v)).jammed for v in dp[:nb]], repeat=3)
    put("fiber_stiffness_loop_baseline", nb / t, "evals/s")
    put("jammed_stiffness_vector_speedup_vs_loop", res[f"jammed_stiffness_vector_{K}"]["value"] / (nb / t), "x")

    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2, sort_keys=True)
        print(f"wrote {args.json}")
    return res


if __name__ == "__main__":
    main()
