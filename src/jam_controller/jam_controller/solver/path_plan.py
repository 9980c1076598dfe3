"""Path planning: a pattern and chamber pressures for every waypoint of a tip path, planned as a
whole so that the path is followed within tolerance with the fewest pattern switches.

Formulation: a shortest path over the states (waypoint, pattern), solved by dynamic programming
(Viterbi).  Per waypoint, every pose pattern combination of the chain is a candidate; its
pressures are the solver's per-pattern optimum (:meth:`ChainSolver.solve_pressures`, warm
started from the same pattern's pressures at the previous waypoint); a candidate is a state only
when its error is within the position tolerance.  The path cost is::

    J = switch_penalty * switches + sum_i error_i / position_tolerance      (dimensionless)

with ties in J (within ``COST_RESOLUTION``) broken by the earliest arrival at the last waypoint.
Why this formulation: a switch (vent, unjam, re-jam) couples consecutive waypoints only through
the pattern, so the problem is a chain of stages with a pairwise cost; on a chain the dynamic
programme is exact (no search heuristics) and costs waypoints x patterns^2 comparisons, tiny
next to the per-pattern solves.  Every feasible waypoint adds at most 1 to the error term, so a
``switch_penalty`` above the number of waypoints gives the fewest switches first, then the
smallest summed error, then the least time; ``switch_penalty = 0`` decouples the waypoints and
gives each its per-waypoint optimum error.  Arrival times are monotone in the predecessor's
arrival (``a_i = max(a_{i-1} + d, scheduled_i)``), so keeping the earliest arrival per state is
exact too.

Waypoints no pattern reaches within tolerance are UNREACHABLE: reported with their best error
(and that best plan) and skipped, the path goes on from the previous planned waypoint to the next.

Timing model (static patterns: fibers jam at rest, so a segment whose pattern changes returns to
zero pressure first).  Rates from the simulated board's settle times (docs/pneumatics.md,
"Settle times", default board): a chamber rises 0 -> 20 kPa to within 100 Pa in 106 ms (189
kPa/s on average) and falls 20 kPa -> 1 kPa in 0.21 s (90 kPa/s); a fiber line evacuates in
64 ms and vents in 38 ms, after the 4 ms valve delay.  Ramps are planned at about half those
averages (``INFLATE_RATE``, ``VENT_RATE``) so that the regulator's proportional band can follow
them (on the simulated board: a lag of 0.7 kPa up, 1.4 kPa down, under the 2 kPa band).
Per segment, a transition takes its ramp time ``|dp| / rate`` when its pattern stays,
else ``p_from / VENT_RATE + valve delay + fiber time + p_to / INFLATE_RATE``; segments move at
once, so the transition takes the slowest segment's time.

Pure numpy on top of :class:`ChainSolver`; no ROS.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..plan_status import Status
from .chain import ChainSolver
from .checks import PoseTarget
from .newton import bounded_newton, chain_eval

#: Pa/s, chamber pressure ramp up (half the board's 189 kPa/s average rise 0 -> 20 kPa)
INFLATE_RATE = 100e3
#: Pa/s, chamber pressure ramp down (about half the board's 90 kPa/s fall 20 kPa -> 1 kPa)
VENT_RATE = 50e3
#: s, a commanded valve change takes effect after this (PneumaticConfig.valve_delay)
VALVE_DELAY = 4e-3
#: s, a fiber line to vacuum, within 10 Pa of the reservoir (docs/pneumatics.md)
FIBER_JAM_TIME = 64e-3
#: s, a fiber line vented, within 100 Pa of atmosphere (docs/pneumatics.md)
FIBER_VENT_TIME = 38e-3
#: path costs J closer than this (dimensionless) are a tie, broken by the arrival time
COST_RESOLUTION = 1e-6
#: s, default slack within which a timed waypoint counts as on time
TIME_TOLERANCE = 0.2
#: largest number of waypoints accepted in one path
MAX_WAYPOINTS = 10_000


class PathInvalid(ValueError):
    """A path refused before planning (nothing planned); ``status`` is Status.INVALID."""

    status = Status.INVALID

    def __init__(self, reason: str):
        super().__init__(f"INVALID: {reason}; nothing planned")
        self.reason = reason


@dataclass
class WaypointPlan:
    """The plan of one waypoint."""

    index: int                      # position in the path
    status: Status                  # OK (planned within tolerance) or UNREACHABLE (skipped)
    combination: tuple              # candidate index per segment (ChainSolver.tables[i].patterns)
    patterns: list                  # one bool array per segment
    pressures: np.ndarray           # (n_seg,) Pa gauge
    tip: np.ndarray                 # (3,) m, predicted tip position in the planning frame
    error: float                    # m, predicted position error of this plan
    best_error: float               # m, the smallest error any pattern reaches here
    switch: bool = False            # the pattern differs from the previous planned waypoint's
    transition_time: float = 0.0    # s, from the previous planned waypoint (from rest for the first)
    arrival: float = math.nan       # s after the start at rest (nan: skipped)
    scheduled: float | None = None  # s after the start at rest (None: untimed path or skipped)
    behind: float = 0.0             # s, arrival - scheduled when late, else 0
    ramp_fits: bool | None = None   # the transition fits in the time given (None: untimed or skipped)


@dataclass
class PathPlan:
    """A planned path: per waypoint plans, switch count, times."""

    waypoints: list                 # WaypointPlan per waypoint, in path order
    switches: int                   # pattern changes between consecutive planned waypoints
    total_time: float               # s, from rest to the arrival at the last planned waypoint
    solve_time: float               # s, wall time of the planning
    cost: float                     # J (dimensionless, module docstring); nan for the greedy baseline
    method: str                     # "path" (dynamic programme) or "greedy" (each waypoint alone)
    stats: dict = field(default_factory=dict)

    @property
    def unreachable(self) -> list:
        return [w.index for w in self.waypoints if w.status == Status.UNREACHABLE]

    @property
    def max_behind(self) -> float:
        """s, the largest lateness of a timed waypoint (0 when on time or untimed)."""
        return max((w.behind for w in self.waypoints), default=0.0)


# ---------------------------------------------------------------------------- input checks
def check_waypoints(waypoints, times=None):
    """(positions (N, 3) m, times (N,) s or None); raises PathInvalid with the reason."""
    try:
        p = np.asarray(waypoints, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PathInvalid(f"waypoints must be an (N, 3) array of tip positions in m ({exc})") from None
    if p.ndim != 2 or p.shape[1] != 3:
        raise PathInvalid(f"waypoints must have shape (N, 3) (tip positions, m), got {p.shape}")
    if p.shape[0] == 0:
        raise PathInvalid("the path is empty")
    if p.shape[0] > MAX_WAYPOINTS:
        raise PathInvalid(f"the path has {p.shape[0]} waypoints, more than {MAX_WAYPOINTS}")
    bad = np.nonzero(~np.isfinite(p).all(axis=1))[0]
    if bad.size:
        raise PathInvalid(f"waypoint {int(bad[0])} is not finite: {p[bad[0]].tolist()}")
    if times is None:
        return p, None
    try:
        t = np.asarray(times, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PathInvalid(f"times must be N numbers of seconds ({exc})") from None
    if t.shape != (p.shape[0],):
        raise PathInvalid(f"times must have shape ({p.shape[0]},), one per waypoint, got {t.shape}")
    if not np.isfinite(t).all():
        raise PathInvalid(f"time {int(np.nonzero(~np.isfinite(t))[0][0])} is not finite")
    if np.any(np.diff(t) < 0.0):
        k = int(np.nonzero(np.diff(t) < 0.0)[0][0])
        raise PathInvalid(f"times must not decrease: t[{k + 1}] = {t[k + 1]:.6g} s < t[{k}] = {t[k]:.6g} s")
    return p, t - t[0]


def _check_positive(name: str, value, allow_zero: bool) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise PathInvalid(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        raise PathInvalid(f"{name} must be finite and {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return v


# ---------------------------------------------------------------------------- timing model
def transition_times(same: np.ndarray, p_from: np.ndarray, p_to: np.ndarray,
                     jam_change: np.ndarray, vent_change: np.ndarray) -> np.ndarray:
    """s, the time of each transition (broadcast over leading axes; the last axis is the segment).

    ``same``: the segment keeps its pattern; ``jam_change`` / ``vent_change``: a fiber of the
    segment jams / is released (only read where the pattern changes)."""
    dp = p_to - p_from
    ramp = np.where(dp >= 0.0, dp / INFLATE_RATE, -dp / VENT_RATE)
    fiber = np.maximum(np.where(jam_change, FIBER_JAM_TIME, 0.0), np.where(vent_change, FIBER_VENT_TIME, 0.0))
    valves = np.where(jam_change | vent_change, VALVE_DELAY + fiber, 0.0)
    switch = p_from / VENT_RATE + valves + p_to / INFLATE_RATE
    return np.where(same, ramp, switch).max(axis=-1)


def _pair_times(solver: ChainSolver, combos_a, p_a, combos_b, p_b):
    """(Ka, Kb) transition times between every state of one waypoint and every state of the next."""
    n = solver.n_seg
    ca = np.asarray(combos_a, dtype=np.intp).reshape(-1, n)
    cb = np.asarray(combos_b, dtype=np.intp).reshape(-1, n)
    jam_a = np.stack([_jam_matrix(solver, i)[ca[:, i]] for i in range(n)], axis=1)   # (Ka, n, q)
    jam_b = np.stack([_jam_matrix(solver, i)[cb[:, i]] for i in range(n)], axis=1)
    A, B = jam_a[:, None], jam_b[None, :]
    jam_change = np.any(B & ~A, axis=-1)
    vent_change = np.any(A & ~B, axis=-1)
    same = ca[:, None, :] == cb[None, :, :]
    return transition_times(same, np.asarray(p_a)[:, None, :], np.asarray(p_b)[None, :, :],
                            jam_change, vent_change)


def _jam_matrix(solver: ChainSolver, i: int) -> np.ndarray:
    return np.array(solver.tables[i].patterns, dtype=bool)


def _rest(solver: ChainSolver):
    """The start state: every segment unjammed (EXTEND candidate) at zero pressure."""
    return tuple(int(m.extend) for m in solver.tables), np.zeros(solver.n_seg)


# ---------------------------------------------------------------------------- candidates
def pose_combinations(solver: ChainSolver) -> list:
    """Every pose candidate combination of the chain (one candidate index per segment)."""
    return [tuple(int(k) for k in c) for c in itertools.product(*[m.pose for m in solver.tables])]


def waypoint_candidates(solver: ChainSolver, positions: np.ndarray, combos=None):
    """Per waypoint and combination: (errors (N, K) m, pressures (N, K, n_seg) Pa, tips (N, K, 3) m).

    The per-pattern optimum of :meth:`ChainSolver.solve_pressures`, batched over the
    combinations: starts at the best node of the coarse stretch grid and at the same
    combination's optimum of the previous waypoint, one bounded Newton polish of all starts,
    the better per combination; pressures from the stretches and the tip and error re-evaluated
    with ``forward_kinematics`` (``ChainSolver.forward``), as every solver plan is."""
    combos = pose_combinations(solver) if combos is None else combos
    N, K, n = positions.shape[0], len(combos), solver.n_seg
    ci = np.array(combos, dtype=np.intp).reshape(K, n)
    grids = [np.linspace(1.0, m.lam_max, solver.grid_points) for m in solver.tables]
    X = np.stack([g.ravel() for g in np.meshgrid(*grids, indexing="ij")], axis=1)       # (G^n, n)
    M = X.shape[0]
    _, grid_tips = chain_eval(solver.tables, np.repeat(ci, M, axis=0), np.tile(X, (K, 1)))
    grid_tips = grid_tips.reshape(K, M, 3)                                             # chain base frame
    Rb, tb = solver.base[:3, :3], solver.base[:3, 3]
    patterns = [_patterns(solver, c) for c in combos]
    err = np.empty((N, K))
    pres = np.empty((N, K, n))
    tips = np.empty((N, K, 3))
    lam_prev = None
    for i in range(N):
        local = Rb.T @ (positions[i] - tb)
        tgt = PoseTarget(local, None, 0.0)
        d2 = np.sum((grid_tips - local) ** 2, axis=-1)                                 # (K, M)
        starts = [X[np.argmin(d2, axis=1)]]
        if lam_prev is not None:
            starts.append(lam_prev)
        x0 = np.concatenate(starts)
        x, cost, _ = bounded_newton(solver.tables, np.tile(ci, (len(starts), 1)), x0, tgt)
        pick = np.argmin(cost.reshape(len(starts), K), axis=0)
        lam = x.reshape(len(starts), K, n)[pick, np.arange(K)]
        lam_prev = lam
        for k in range(K):
            pres[i, k] = [solver.tables[s].pressure(lam[k, s]) for s in range(n)]
            tips[i, k] = solver.forward(patterns[k], pres[i, k])[:3, 3]
        err[i] = np.linalg.norm(tips[i] - positions[i], axis=1)
    return err, pres, tips


# ---------------------------------------------------------------------------- the planners
def plan_path(solver: ChainSolver, waypoints, times=None, position_tolerance=None, switch_penalty=100.0,
              time_tolerance=TIME_TOLERANCE) -> PathPlan:
    """Plan a path of tip positions (N, 3) m in the solver's planning frame as a whole.

    ``times`` (N,) s, optional, the waypoints' times relative to the first; the schedule starts
    when the first waypoint is reached.  ``position_tolerance`` (m, default the solver's);
    ``switch_penalty`` (dimensionless, >= 0): one switch costs as much as this many waypoints at
    the edge of tolerance (module docstring); ``time_tolerance`` (s): slack within which a timed
    waypoint is on time (``PathPlan.stats["on_time"]``).  Raises :class:`PathInvalid` (a
    ValueError) for an empty path, a non-finite waypoint or time, decreasing times, bad tolerances.
    """
    t0 = time.perf_counter()
    positions, sched = check_waypoints(waypoints, times)
    tol = solver.position_tolerance if position_tolerance is None else \
        _check_positive("position_tolerance (m)", position_tolerance, False)
    penalty = _check_positive("switch_penalty", switch_penalty, True)
    ttol = _check_positive("time_tolerance (s)", time_tolerance, True)
    combos = pose_combinations(solver)
    err, pres, tips = waypoint_candidates(solver, positions, combos)
    feasible = err <= tol
    planned = [i for i in range(len(positions)) if feasible[i].any()]
    carray = np.array(combos, dtype=np.intp)

    # Viterbi over the planned waypoints; value per state = (J, time), lexicographic.  Time: the
    # arrival after the start at rest (untimed), or after the first waypoint's arrival (timed: the
    # schedule starts there, so a_i = max(a_{i-1} + d, sched_i) with a_first = 0).
    rest_c, rest_p = _rest(solver)
    back: list = []
    states: list = []
    prev_idx = prev_J = prev_a = None
    for step, i in enumerate(planned):
        ks = np.nonzero(feasible[i])[0]
        node = err[i, ks] / tol
        if step == 0:
            d = _pair_times(solver, [rest_c], rest_p[None, :], carray[ks], pres[i, ks])[0]
            J, a, b = node.copy(), (d if sched is None else np.zeros(ks.size)), np.full(ks.size, -1)
        else:
            d = _pair_times(solver, carray[prev_idx], pres[planned[step - 1], prev_idx], carray[ks], pres[i, ks])
            sw = np.any(carray[prev_idx][:, None, :] != carray[ks][None, :, :], axis=-1)
            Jc = prev_J[:, None] + penalty * sw + node[None, :]                # (Kp, K)
            ac = prev_a[:, None] + d
            if sched is not None:
                ac = np.maximum(ac, sched[i] - sched[planned[0]])
            order = np.lexsort((ac, np.round(Jc / COST_RESOLUTION)), axis=0)[0]   # best predecessor per state
            cols = np.arange(ks.size)
            J, a, b = Jc[order, cols], ac[order, cols], order
        states.append(ks)
        back.append(b)
        prev_idx, prev_J, prev_a = ks, J, a

    chosen: dict = {}
    J_best = math.nan
    if planned:
        last = int(np.lexsort((prev_a, np.round(prev_J / COST_RESOLUTION)))[0])
        J_best = float(prev_J[last])
        s = last
        for step in range(len(planned) - 1, -1, -1):
            chosen[planned[step]] = int(states[step][s])
            s = int(back[step][s])
    choices = []
    for i in range(len(positions)):
        k = chosen.get(i, int(np.argmin(err[i])))
        choices.append((Status.OK if i in chosen else Status.UNREACHABLE, combos[k], pres[i, k], tips[i, k],
                        float(err[i, k]), float(err[i].min())))
    plan = _assemble(solver, sched, choices, tol, ttol)
    plan.cost = J_best
    plan.solve_time = time.perf_counter() - t0
    plan.stats.update(candidates=len(combos), switch_penalty=penalty)
    return plan


def greedy_path(solver: ChainSolver, waypoints, times=None, position_tolerance=None,
                time_tolerance=TIME_TOLERANCE) -> PathPlan:
    """Baseline: each waypoint planned alone with ``solve_pose`` (what the planner does for one
    pose target); waypoints beyond tolerance are UNREACHABLE and skipped, as in :func:`plan_path`."""
    t0 = time.perf_counter()
    positions, sched = check_waypoints(waypoints, times)
    tol = solver.position_tolerance if position_tolerance is None else \
        _check_positive("position_tolerance (m)", position_tolerance, False)
    ttol = _check_positive("time_tolerance (s)", time_tolerance, True)
    choices = []
    for p in positions:
        r = solver.solve_pose(p)
        combo = tuple(next(k for k, cand in enumerate(m.patterns) if np.array_equal(cand, r.patterns[i]))
                      for i, m in enumerate(solver.tables))
        status = Status.OK if r.position_error <= tol else Status.UNREACHABLE
        choices.append((status, combo, r.pressures, r.tip[:3, 3], r.position_error, r.position_error))
    plan = _assemble(solver, sched, choices, tol, ttol)
    plan.method = "greedy"
    plan.solve_time = time.perf_counter() - t0
    return plan


def _assemble(solver, sched, choices, tol, ttol) -> PathPlan:
    """PathPlan from one (status, combination, pressures, tip, error, best error) per waypoint:
    switches and times along the OK ones, from rest."""
    prev_c, prev_p = _rest(solver)
    clock = 0.0
    first_arrival = first_sched = None
    switches = 0
    started = False
    out = []
    for i, (status, c, p, tip, error, best) in enumerate(choices):
        w = WaypointPlan(i, status, tuple(c), _patterns(solver, c), np.array(p, dtype=float),
                         np.array(tip, dtype=float), float(error), float(best))
        out.append(w)
        if status != Status.OK:
            continue
        w.transition_time = float(_pair_times(solver, [prev_c], prev_p[None, :], [c], w.pressures[None, :])[0, 0])
        w.switch = bool(started and tuple(c) != tuple(prev_c))
        switches += int(w.switch)
        ready = clock + w.transition_time
        if sched is not None:
            if first_arrival is None:
                first_arrival, first_sched = ready, sched[i]
            w.scheduled = first_arrival + float(sched[i] - first_sched)
            w.ramp_fits = bool(ready <= w.scheduled + 1e-12)
            w.behind = max(0.0, ready - w.scheduled)
            clock = max(ready, w.scheduled)
        else:
            clock = ready
        w.arrival = clock
        prev_c, prev_p, started = tuple(c), w.pressures, True
    behind = max((w.behind for w in out), default=0.0)
    stats = {"tolerance": tol, "max_behind": behind,
             "on_time": None if sched is None else bool(behind <= ttol)}
    return PathPlan(out, switches, clock, 0.0, math.nan, "path", stats)


def _patterns(solver: ChainSolver, combo) -> list:
    return [solver.tables[i].patterns[k].copy() for i, k in enumerate(combo)]
