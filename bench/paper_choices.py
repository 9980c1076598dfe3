"""What the paper does not fix: the single-fiber bend and the arm's tip at 10 kPa for each choice
the supplement leaves open, against the project's default (docs/model.md, "What the paper does not
fix"). Prints a Markdown table; `--json PATH` writes the numbers too.

Cases (each changes one thing from the defaults; SI units throughout):

* default: Ogden unit u = 20.22 kPa (matched to Note S5's Mooney-Rivlin mu0 = 63.6 kPa), fibers at
  the outer radius r = 12.5 mm, the uniaxial wall law of eq 28, unjammed fibers free (k = 0);
* u +-10 %, +-20 % (Table S3 states no unit for its coefficients);
* r = R = 11.3 mm (Note S3's "r = R" of the radially constrained tube);
* the constrained wall law (the radius held by the radial fibers, lam_2 = 1, lam_3 = 1/lam, so
  sigma_1 = sum mu_p (lam^a_p - lam^-a_p) and P = (2T/R) sum mu_p (lam^(a_p-1) - lam^(-a_p-1)))
  instead of eq 28's uniaxial (lam, lam^-1/2, lam^-1/2);
* unjammed fibers at eq 9's N k_s + k_m = 35.3 N/m instead of free (equilibrium model only: the
  kinematic rule has no fiber stiffness).

The single fiber: one segment (Note S5 geometry), fiber 0 jammed at 10 kPa of vacuum, 10 kPa in the
chamber; bend = L (lam - 1) / (2 r) (eq 29) in the kinematic model, kappa s in the equilibrium model.
The arm: the arm scene (two segments, 4 fibers each), fiber 0 of both jammed, 10 kPa in both; its tip
(x, z) in mm. The constrained wall law is ``OgdenParams(wall_law="constrained")`` (scene key ``ogden.wall_law``) in
the equilibrium model; its kinematic bend is inverted here from the closed form, independently of
``jam_model.actuator``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "src" / "jam_model"), str(ROOT / "src" / "jam_controller")]

from jam_model import SegmentParams  # noqa: E402
from jam_model import equilibrium as eq  # noqa: E402
from jam_model.actuator import stretch_from_pressure  # noqa: E402
from jam_model.fiber import fiber_stiffness  # noqa: E402
from jam_model.kinematics import arc_transform  # noqa: E402
from jam_model.scene import load_scene  # noqa: E402

P, DP = 10e3, 10e3          # Pa: chamber pressure and vacuum magnitude
ARM = load_scene(ROOT / "src" / "jam_controller" / "config" / "scenes" / "arm.yaml")


def _lam_uniaxial(og, seg):
    return float(stretch_from_pressure(P, og, seg.inner_radius, seg.wall_thickness))


def _lam_constrained(og, seg):
    def p_of(lam):
        return 2 * seg.wall_thickness / seg.inner_radius * sum(
            m * (lam ** (a - 1) - lam ** (-a - 1)) for m, a in zip(og.mu, og.alphas))
    # the stable branch: P rises from 0 at lam = 1; bracket below the first maximum
    grid = np.linspace(1.0, 6.0, 2001)
    vals = np.array([p_of(x) for x in grid])
    top = int(np.argmax(vals))
    return float(brentq(lambda x: p_of(x) - P, 1.0, float(grid[top])))


def _kinematic_single(og, seg, lam_of):
    lam = lam_of(og, seg)
    return math.degrees(seg.length * (lam - 1) / (2 * seg.fiber_radius))


def _kinematic_arm_tip(og, segs, lam_of):
    T = np.eye(4)
    for seg in segs:
        lam = lam_of(og, seg)
        kappa = (lam - 1) / (seg.fiber_radius * (lam + 1))          # eq 29, fiber 0 at phi = 0
        T = T @ arc_transform(kappa, 0.0, seg.length * (lam + 1) / 2)
    return T[:3, 3]


def _stiffness(seg, fiber, unjammed, factor=1.0):
    mask = np.zeros(seg.n_fibers, bool)
    mask[0] = True
    k = factor * eq.taut_fiber_stiffness(fiber, mask, DP, seg.length)
    if unjammed:
        k[~mask] = fiber_stiffness(fiber, vacuum_pa=0.0).unjammed * fiber.L / seg.length
    return k


def _equilibrium_single(og, seg, fiber, unjammed, factor=1.0):
    st = eq.solve_segment(seg, og, _stiffness(seg, fiber, unjammed, factor), P)
    return math.degrees(st.bend_angle)


def _equilibrium_arm_tip(og, segs, fiber, unjammed, factor=1.0):
    T = np.eye(4)
    for seg in segs:
        st = eq.solve_segment(seg, og, _stiffness(seg, fiber, unjammed, factor), P)
        T = T @ arc_transform(st.curvature, st.direction, st.arc_length)
    return T[:3, 3]


def cases():
    og0 = ARM.ogden
    seg0 = SegmentParams()
    arm = list(ARM.segments)
    out = [("default (u 20.22 kPa, r 12.5 mm, uniaxial wall, unjammed free)", og0, seg0, arm, "uniaxial", False)]
    for f in (0.8, 0.9, 1.1, 1.2):
        og = replace(og0, unit=og0.unit * f)
        out.append((f"Ogden unit x{f:g} ({og.unit / 1e3:.2f} kPa)", og, seg0, arm, "uniaxial", False))
    for f in (0.8, 0.9, 1.1, 1.2):
        r = seg0.fiber_radius * f
        out.append((f"fiber radius x{f:g} ({r * 1e3:.2f} mm)", og0, replace(seg0, fiber_radius=r),
                    [replace(s, fiber_radius=r) for s in arm], "uniaxial", False))
    for f in (0.8, 0.9, 1.1, 1.2):
        out.append((f"jammed fiber stiffness x{f:g}", og0, seg0, arm, "uniaxial", False, f))
    R = seg0.inner_radius
    out.append(("fibers at r = R = 11.3 mm (Note S3)", og0, replace(seg0, fiber_radius=R),
                [replace(s, fiber_radius=R) for s in arm], "uniaxial", False))
    out.append(("constrained wall law (radius held: lam_3 = 1/lam)", replace(og0, wall_law="constrained"), seg0, arm,
                "constrained", False))
    out.append(("unjammed fibers at eq 9's 35.3 N/m", og0, seg0, arm, "uniaxial", True))
    return out


def evaluate():
    rows = []
    for case in cases():
        name, og, seg, arm, wall, unjammed = case[:6]
        fib, factor = ARM.fiber, (case[6] if len(case) > 6 else 1.0)
        lam_of = _lam_uniaxial if wall == "uniaxial" else _lam_constrained
        kin = None if unjammed else _kinematic_single(og, seg, lam_of)
        kin_tip = None if unjammed else _kinematic_arm_tip(og, arm, lam_of)
        e1 = _equilibrium_single(og, seg, fib, unjammed, factor)
        e_tip = _equilibrium_arm_tip(og, arm, fib, unjammed, factor)
        if name.startswith("jammed fiber stiffness"):
            kin, kin_tip = None, None          # the kinematic rule has no fiber stiffness
        rows.append({"case": name, "kinematic_bend_deg": kin,
                     "kinematic_arm_tip_mm": None if kin_tip is None else [1e3 * kin_tip[0], 1e3 * kin_tip[2]],
                     "equilibrium_bend_deg": e1, "equilibrium_arm_tip_mm": [1e3 * e_tip[0], 1e3 * e_tip[2]],
                     "jammed_k_N_per_m": float(_stiffness(seg, fib, False, factor)[0])})
    return rows


def table(rows) -> str:
    def f(v, fmt="{:.1f}"):
        return "n/a" if v is None else fmt.format(v)

    def tip(v):
        return "n/a" if v is None else f"({v[0]:.1f}, {v[1]:.1f})"

    lines = ["| choice | single fiber, kinematic (deg) | single fiber, equilibrium (deg) | arm tip (x, z), kinematic "
             "(mm) | arm tip (x, z), equilibrium (mm) |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {f(r['kinematic_bend_deg'])} | {f(r['equilibrium_bend_deg'])} | "
                     f"{tip(r['kinematic_arm_tip_mm'])} | {tip(r['equilibrium_arm_tip_mm'])} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the numbers as JSON here")
    ap.add_argument("--quick", action="store_true", help="accepted for make bench; every case is cheap (~1 s)")
    args = ap.parse_args(argv)
    rows = evaluate()
    print(table(rows))
    if args.json:
        Path(args.json).write_text(json.dumps({"pressure_pa": P, "vacuum_pa": DP, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
