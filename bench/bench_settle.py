#!/usr/bin/env python3
"""Settle times of the simulated board's chamber, pattern-aware volume vs the old pattern-blind one.

The omni scene's board (one chamber, 8 fiber lines) as ``board:=sim`` builds it: the chamber's
volume is pi R^2 s with the arc length s of the pattern its fiber valves make. The
"pattern-blind" board is the same chamber with a fixed volume (``ChamberSpec(name,
inner_radius, length)``: the volume follows the free stretch whatever the fibers do), measured in
the same run. For each pattern (free, one fiber, adjacent pair, locked: all 8): the fibers are
switched and given 0.5 s to evacuate, then the chamber is commanded 0 -> 10 kPa and the time
until it stays within 100 Pa and 10 Pa of the setpoint is read from the true state at 1 ms steps (no sensor;
from the command, so the 4 ms valve delay is included).

    python bench/bench_settle.py [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PATTERNS = {"free": (), "one fiber": (0,), "adjacent pair": (0, 1), "locked": tuple(range(8))}
SETPOINT = 10e3    # Pa gauge
STEP = 1e-3        # s


def settle_times(sim, chamber: str, fibers: list[str], jammed: tuple) -> dict:
    sim.command(fibers_jammed={f: j in jammed for j, f in enumerate(fibers)})
    sim.advance(0.5)
    sim.command(chamber_setpoints={chamber: SETPOINT})
    t, inside = 0.0, {100.0: None, 10.0: None}
    while t < 2.0:
        sim.advance(STEP)
        t += STEP
        p = sim.true_state().chamber_pressure[chamber]     # the true pressure (the sensor samples at 100 Hz)
        for band in inside:
            if abs(p - SETPOINT) <= band:
                inside[band] = inside[band] if inside[band] is not None else t
            else:
                inside[band] = None                 # left the band again: not settled yet
    return {"within_100_pa_s": inside[100.0], "within_10_pa_s": inside[10.0]}


def boards():
    from dataclasses import replace

    from jam_controller.boards.sim import SimulatedBoard
    from jam_controller.scene_files import resolve_scene
    from jam_model.pneumatics import ChamberSpec, PneumaticSim
    from jam_model.scene import load_scene

    scene = load_scene(resolve_scene("omni"))
    aware = SimulatedBoard(scene, noise_std=0.0).sim
    seg = scene.segments[0]
    blind_config = replace(aware.config, chambers=(ChamberSpec(name=seg.name, inner_radius=seg.inner_radius,
                                                               length=seg.length),))
    return seg.name, list(scene.fiber_names), {"pattern-aware": lambda: SimulatedBoard(scene, noise_std=0.0).sim,
                                                "pattern-blind (before)": lambda: PneumaticSim(blind_config)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the same measurement (it takes seconds)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    chamber, fibers, makers = boards()
    rows = []
    for pattern, jammed in PATTERNS.items():
        row = {"pattern": pattern}
        for board, make in makers.items():
            row[board] = settle_times(make(), chamber, fibers, jammed)
        rows.append(row)
        print(pattern, {b: row[b] for b in makers}, flush=True)
    data = {"config": {"scene": "omni", "setpoint_pa": SETPOINT, "step_s": STEP, "noise_std_pa": 0.0},
            "rows": rows}
    if args.json:
        Path(args.json).write_text(json.dumps(data, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
