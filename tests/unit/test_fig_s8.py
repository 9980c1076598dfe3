"""Fig S8 as the model predicts it (24 natural patterns of 8 fibers) and the binary direction limit."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from jam_model.fig_s8 import binary_direction_error, fig_s8_points, natural_patterns
from jam_model.params import OgdenParams, SegmentParams

SCENES = Path(__file__).resolve().parents[2] / "config" / "scenes"

OG = OgdenParams()
R, T, L, r = 11.3e-3, 1.2e-3, 0.12, 12.5e-3   # m, Note S5


def free_stretch(p):
    mu = [c * OG.unit for c in OG.coefficients]
    return brentq(lambda x: 2 * T / R * sum(m * (x ** (a - 1) - x ** (-a / 2 - 1)) for m, a in zip(mu, OG.alphas))
                  - p, 1.0, 4.0, xtol=1e-15)


def tip_of_taut_pair(phi, delta, lam):
    """Constant curvature with the taut fibers at phi +- delta (docs/model.md), written out."""
    kappa = (lam - 1) / (r * (1 + lam * math.cos(delta)))
    s = L * (1 + lam * math.cos(delta)) / (1 + math.cos(delta))   # taut fibers keep their length L
    th, rho = kappa * s, 1 / kappa
    return np.array([rho * (1 - math.cos(th)) * math.cos(phi), rho * (1 - math.cos(th)) * math.sin(phi),
                     rho * math.sin(th)])


def test_eight_fibers_give_24_natural_patterns_of_adjacent_runs():
    pats = natural_patterns(8)
    assert len(pats) == 24 and len({p.jammed for p in pats}) == 24
    sizes = [sum(p.jammed) for p in pats]
    assert sizes == [1] * 8 + [2] * 8 + [3] * 8
    for p in pats:
        on = [j for j, v in enumerate(p.jammed) if v]
        start = next(j for j in on if (j - 1) % 8 not in on)       # the run's first fiber
        assert sorted(on) == sorted((start + k) % 8 for k in range(len(on)))


def test_end_effector_positions_at_10_kpa_are_the_constant_curvature_closed_forms():
    lam = free_stretch(10e3)
    pts = fig_s8_points(SegmentParams(), 10e3, OG)
    step = math.pi / 4
    for p in pts:
        on = [j for j, v in enumerate(p.jammed) if v]
        n = len(on)
        first = next(j for j in on if (j - 1) % 8 not in on)
        phi = (first + (n - 1) / 2) * step                           # midpoint of the run
        delta = (n - 1) / 2 * step                                   # the run's end fibers are taut
        np.testing.assert_allclose(p.tip, tip_of_taut_pair(phi, delta, lam), atol=1e-12)
    single = pts[0].tip
    assert math.degrees(math.atan2(single[2], single[0])) == pytest.approx(44.75, abs=1.0)  # ~90 deg bend
    heights = sorted({round(p.tip[2], 9) for p in pts})
    assert len(heights) == 3          # three rings, as the runs of 1, 2, 3 bend by different angles


def test_binary_model_direction_error_for_24_azimuths_is_a_7_5_degree_limit():
    angles = [j * math.pi / 4 for j in range(8)]
    e = binary_direction_error(angles, 24)
    grid = [k * 22.5 for k in range(16)]                            # bend azimuths of 8 fibers, deg
    expect = [min(abs((15 * i - g + 180) % 360 - 180) for g in grid) for i in range(24)]
    np.testing.assert_allclose(np.degrees(e.errors), expect, atol=1e-9)
    assert math.degrees(e.worst) == pytest.approx(7.5, abs=1e-9)
    assert math.degrees(e.median) == pytest.approx(7.5, abs=1e-9)
    assert sum(x < 1e-9 for x in expect) == 8
    assert len(e.reachable) == 16


def test_the_two_readings_of_fig_s8_give_24_points_with_16_and_24_directions():
    """Closed form: q evenly spaced fibers bend toward multiples of 360/(2q) deg (a single fiber away
    from itself, a pair away from their midpoint); triples bend where singles do. So 8 fibers' 24
    natural patterns point in 16 directions (22.5 deg apart) and 12 fibers' singles and pairs in 24
    (15 deg apart)."""
    import math

    from jam_model.fig_s8 import FIG_S8_ASSUMED, fig_s8_reading
    from jam_model.scene import load_scene

    readings = {}
    for name in ("omni", "omni12"):
        scene = load_scene(SCENES / f"{name}.yaml")
        readings[name] = r = fig_s8_reading(scene.segments[0], scene.nominal_pressure, scene.ogden)
        assert len(r.points) == 24
        step = 360.0 / (2 * r.fiber_count)
        azimuths = sorted({round(math.degrees(p.bend_direction) % 360.0, 6) for p in r.points})
        assert all(abs(a / step - round(a / step)) < 1e-6 for a in azimuths), azimuths
    assert (readings["omni"].fiber_count, readings["omni"].runs, readings["omni"].directions) == (8, (1, 2, 3), 16)
    assert (readings["omni12"].fiber_count, readings["omni12"].runs, readings["omni12"].directions) == (12, (1, 2), 24)
    assert FIG_S8_ASSUMED == readings["omni"].fiber_count
