"""Direction targets: per segment (base first, greedily) the nearest bend direction, then the
stretch whose bend angle is the target's, clamped at pressure_max (docs/planner.md,
"Direction targets")."""

from __future__ import annotations

import math
import time

import numpy as np

from ..plan_status import Status
from .candidates import CLASS_TOLERANCE
from .checks import vector_or_reason
from .result import PlanResult
from .rotations import angle_between, circ_dist, wrap_angle
from .tables import TABLE_NODES, SegmentTable

EYE3 = np.eye(3)
EYE4 = np.eye(4)


def solve_direction(solver, direction, use_nominal_pressure: bool = False, verify: bool = False) -> PlanResult:
    """Plan for a tip direction (3-vector in the planning frame; need not be unit).

    The vector is the direction the tip tangent (tip z axis) should point.  Per segment
    (base first, greedily): the bend direction nearest to the vector's azimuth (its
    projection on the segment's base xy-plane), then the stretch whose bend angle is the
    vector's angle from the segment's z axis projected on that candidate's bending plane
    (exactly the angle from z when the azimuth matches a class), clamped to pressure_max.
    Later segments act only if the earlier ones could not reach the direction (clamped);
    they stay at pressure 0 with no fiber jammed otherwise.  ``use_nominal_pressure``: the
    first segment bends at ``nominal_pressure`` toward the nearest direction and the
    vector's bend angle is ignored (its error is measured against the vector with its bend
    angle replaced by the achieved one, so only the azimuth mismatch counts).

    The predicted tip comes from the spline tables of the kinematics module's transforms
    (``table_error`` bounds their deviation, ~1e-10); ``verify=True`` evaluates it with
    ``forward_kinematics`` instead (about 0.1 ms more).  Either way the stretch is exact
    for the model's bend law (checked at construction; otherwise ``forward_kinematics`` is
    always used, with Newton corrections of the stretch).
    """
    t0 = time.perf_counter()
    v, why = vector_or_reason("direction", direction, 3)
    if why:
        return solver._invalid(why, t0)
    nv = math.sqrt(float(v @ v))
    if not nv > 1e-12:
        return solver._invalid(f"direction has norm {nv:.3g}: a zero vector has no direction", t0)
    v = v / nv if solver._base_identity else solver.base[:3, :3].T @ (v / nv)     # chain base frame
    patterns = [p.copy() for p in solver._empty]
    pressures = [0.0] * solver.n_seg
    stretches = [1.0] * solver.n_seg
    targets = [math.nan] * solver.n_seg           # bend angle aimed at (segments not clamped)
    chosen = [None] * solver.n_seg
    R = EYE3
    compared = 0
    clamped = False
    nominal_target = None
    for i, m in enumerate(solver.tables):
        vl = R.T @ v
        if math.atan2(math.hypot(vl[0], vl[1]), vl[2]) <= 1e-12:
            break
        k, lam, n_cmp, at_max, vt, th = direction_segment(m, vl, use_nominal_pressure)
        compared += n_cmp
        if k is not None:
            chosen[i] = k
            patterns[i] = m.patterns[k].copy()
            stretches[i] = lam
            pressures[i] = m.pressure(lam) if not use_nominal_pressure else solver.nominal_pressure
            if not (at_max or use_nominal_pressure):
                targets[i] = th
            if i + 1 < solver.n_seg:
                R = R @ m.local(np.array([k]), np.array([lam]))[0, :, :3]
        if use_nominal_pressure:
            nominal_target = vt
            break
        if not at_max:
            clamped = False
            break
        clamped = True
    if verify or not solver._theta_linear:
        pose = solver._fk(patterns, pressures)
        # the bend-angle tables are exact for a bend angle linear in the stretch (the model's
        # law); otherwise correct the stretch by Newton steps with the table slope
        aimed = [i for i in range(solver.n_seg) if targets[i] == targets[i]]
        for _ in range(4 if aimed else 0):
            bend = np.asarray(pose.bend_angle, dtype=float).reshape(-1)
            dev = {i: float(bend[i] - targets[i]) for i in aimed}
            fix = [i for i in aimed if abs(dev[i]) > 1e-13]
            if not fix:
                break
            for i in fix:
                m, k = solver.tables[i], chosen[i]
                j = min(max(int((stretches[i] - 1.0) / m.dl), 0), TABLE_NODES - 2)
                slope = (m.theta[k, j + 1] - m.theta[k, j]) / m.dl
                stretches[i] = min(max(stretches[i] - dev[i] / slope, 1.0), m.lam_max)
                pressures[i] = m.pressure(stretches[i])
            pose = solver._fk(patterns, pressures)
        tip_c = np.asarray(pose.tips, dtype=float)[-1]
    else:
        # spline tables of the kinematics module's transforms (error <= solver.table_error)
        tip_c = None
        for i, m in enumerate(solver.tables):
            if chosen[i] is None:
                L = solver._rest_locals[i]
            else:
                L = EYE4.copy()
                L[:3, :] = m.local(np.array([chosen[i]]), np.array([stretches[i]]))[0]
            tip_c = L.copy() if tip_c is None else tip_c @ L
    tip = tip_c if solver._base_identity else solver.base @ tip_c
    zc = tip_c[:3, 2]
    ref = v if nominal_target is None else nominal_target
    err = angle_between(zc, ref)
    status = Status.OK if err <= solver.orientation_tolerance else Status.APPROXIMATE
    if use_nominal_pressure:
        msg = (f"direction at nominal pressure {solver.nominal_pressure:.6g} Pa: azimuth error {err:.3g} rad "
               f"(bend angle not targeted; angle to the raw vector "
               f"{angle_between(zc, v):.3g} rad)")
    else:
        msg = f"direction error {err:.3g} rad"
        if clamped:
            msg += " (bend angle clamped: pressure_max reached on every segment used)"
    return PlanResult(status, patterns, np.array(pressures), tip, 0.0, err, time.perf_counter() - t0,
                      compared, f"{status.name}: {msg}", stretches=np.array(stretches))

def direction_segment(m: SegmentTable, v: np.ndarray, nominal: bool):
    """Best (candidate, stretch) of one segment for unit vector v (its base frame).

    Returns (k or None for straight, lam, compared, clamped at lam_max, nominal target)."""
    vx, vy, vz = float(v[0]), float(v[1]), float(v[2])
    rho = math.hypot(vx, vy)
    phi = math.atan2(vy, vx)
    b = m.bend
    if b.size == 0:
        return None, 1.0, 1, False, v, 0.0
    if nominal:
        if rho <= 1e-12:
            return None, 1.0, 1, False, v, 0.0
        d = circ_dist(phi, m.direction[b])
        # nearest direction, then fewest fibers, then the tightest taut pair, then candidate
        # order.  Not because it bends most: with the paper's rule theta = L (lam - 1) /
        # (r (1 + cos delta)) the widest pair (delta near 90 deg) bends most at a given
        # pressure.  The tightest is preferred because that rule is least credible for wide
        # pairs (two taut fibers far apart carry the tension of the whole arc between them).
        order = np.lexsort((np.arange(b.size), np.round(m.half_angle[b], 9), m.n_jammed[b],
                            d > d.min() + CLASS_TOLERANCE))
        k = int(b[order[0]])
        th = float(m.theta_nominal[k])
        vt = np.array([math.sin(th) * math.cos(phi), math.sin(th) * math.sin(phi), math.cos(th)])
        return k, m.lam_nominal, int(b.size), False, vt, th
    theta = math.atan2(rho, vz)
    dphi = wrap_angle(phi - m.b_dir)
    cd = np.cos(dphi)
    o = rho * np.sin(dphi)                                # out of the candidate's bending plane
    th_proj = np.arctan2(rho * cd, vz)                    # in-plane angle of the projection
    th = np.minimum(np.maximum(th_proj, 0.0), m.b_tmax)
    ip = np.sqrt(np.maximum(1.0 - o * o, 0.0))
    dl = th - th_proj
    sdl = ip * np.sin(dl)
    err = np.arctan2(np.sqrt(o * o + sdl * sdl), ip * np.cos(dl))
    # straight option (no fiber jammed, zero pressure): error = theta
    e_min = float(err.min())
    n_cmp = int(b.size) + 1
    if theta <= e_min + CLASS_TOLERANCE:
        # straight is as good as any bend (e.g. the target is straight up): pressure 0, empty
        return None, 1.0, n_cmp, False, v, 0.0
    tie = np.flatnonzero(err <= e_min + CLASS_TOLERANCE)
    if tie.size > 1:
        dd = np.abs(dphi[tie])
        tie = tie[dd <= dd.min() + CLASS_TOLERANCE]
        nj = m.b_nj[tie]
        tie = tie[nj == nj.min()]
        if tie.size > 1:
            # the tightest taut pair (smallest covering half-arc), as in nominal mode: the paper's rule
            # is least credible for wide pairs (it bends them most per kPa, while the equilibrium model
            # bends them least and not at all as delta -> 90 deg), so equally exact plans use the pair
            # whose prediction the fuller model bears out best (docs/planner.md, "Direction targets")
            half = m.half_angle[b[tie]]
            tie = tie[half <= half.min() + CLASS_TOLERANCE]
        if tie.size > 1:
            # lowest pressure = lowest stretch (same chamber); exact ties keep the candidate
            # order, which is the lexicographic order of the representatives
            lams = np.array([m.lam_for_theta(int(b[j]), float(th[j])) for j in tie])
            tie = tie[lams <= lams.min() + 1e-12]
    j = int(tie[0])
    k = int(b[j])
    at_max = bool(th_proj[j] >= m.b_tmax[j])
    lam = m.lam_max if at_max else m.lam_for_theta(k, float(th[j]))
    return k, lam, n_cmp, at_max, v, float(th[j])

# ------------------------------------------------------------------ pose targets
