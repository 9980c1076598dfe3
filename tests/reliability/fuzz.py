"""Malformed inputs for every interface of the stack, seeded, each tagged with its category.

Every generator is ``make(rng, k) -> (message or request, category)``; categories cycle with ``k``
so that any count >= len(categories) tries each one. Values come from a fixed list of hostile
floats (NaN, inf, huge, subnormal, negative) and strings (empty, unknown, oversized, control
characters). Nothing here talks to ROS beyond building messages.
"""

from __future__ import annotations

import math
import random
from jam_model.channels import fiber_channel

NAN, INF = math.nan, math.inf
HOSTILE = [NAN, INF, -INF, 1e308, -1e308, 1e300, -1.0, -1e6, 5e-324, 1e20, -0.0]
HUGE_STAMP_SEC = 2**31 - 1
STATE_SENTINEL = -7.25e-300   # supply_vacuum_pressure of every fuzzed valve_state: the checkers skip their own


def hostile(rng: random.Random) -> float:
    return rng.choice(HOSTILE)


def junk_string(rng: random.Random) -> str:
    return rng.choice(["", "world", "jam_base ", "JAM_BASE", "x" * 10_000, "\x00\x01\x7f", "ü/ß/∞", "../..",
                       "seg0/f99", "seg9", "seg0/f-1", "%s%n", "jam_base/../jam_base"])


def _stamp(msg, rng: random.Random, kind: str) -> None:
    if kind == "future":
        msg.header.stamp.sec = HUGE_STAMP_SEC
    elif kind == "past":
        msg.header.stamp.sec = -HUGE_STAMP_SEC - 1
    msg.header.stamp.nanosec = rng.choice([0, 999_999_999])


# ----------------------------------------------------------------- planner targets
DIRECTION_CATEGORIES = ["nan", "inf", "zero", "huge", "subnormal", "negative-huge", "wrong-frame",
                        "oversized-frame", "future-stamp", "past-stamp", "mixed-valid-vector-bad-frame",
                        "mixed-nan-valid-frame"]


def direction(rng: random.Random, k: int):
    from geometry_msgs.msg import Vector3Stamped

    cat = DIRECTION_CATEGORIES[k % len(DIRECTION_CATEGORIES)]
    m = Vector3Stamped()
    v = [rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.2, 1)]
    if cat == "nan":
        v[rng.randrange(3)] = NAN
    elif cat == "inf":
        v[rng.randrange(3)] = rng.choice([INF, -INF])
    elif cat == "zero":
        v = [0.0, 0.0, rng.choice([0.0, -0.0])]
    elif cat == "huge":
        v = [rng.choice([1e308, 1e200]), rng.choice([1e308, -1e308]), 1e308]
    elif cat == "subnormal":
        v = [5e-324, 0.0, 5e-324]
    elif cat == "negative-huge":
        v = [-1e308, -1e308, -1e308]
    elif cat in ("wrong-frame", "mixed-valid-vector-bad-frame"):
        m.header.frame_id = rng.choice(["world", "JAM_BASE", "jam_base ", "\x00", "map"])
    elif cat == "oversized-frame":
        m.header.frame_id = "x" * rng.choice([10_000, 100_000])
        v[0] = hostile(rng)
    elif cat == "future-stamp":
        _stamp(m, rng, "future")
        v[1] = NAN
    elif cat == "past-stamp":
        _stamp(m, rng, "past")
        v = [0.0, 0.0, 0.0]
    elif cat == "mixed-nan-valid-frame":
        m.header.frame_id = "jam_base"
        v[2] = NAN
    m.vector.x, m.vector.y, m.vector.z = (float(x) for x in v)
    return m, cat


POSE_CATEGORIES = ["nan-position", "inf-position", "huge-position", "negative-huge", "wrong-frame",
                   "oversized-frame", "nan-orientation-and-position", "zero-quaternion-nan-position",
                   "future-stamp", "past-stamp", "mixed-valid-position-bad-frame"]


def pose(rng: random.Random, k: int):
    from geometry_msgs.msg import PoseStamped

    cat = POSE_CATEGORIES[k % len(POSE_CATEGORIES)]
    m = PoseStamped()
    p = [rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(0.05, 0.2)]
    q = [0.0, 0.0, 0.0, 1.0]
    if cat == "nan-position":
        p[rng.randrange(3)] = NAN
    elif cat == "inf-position":
        p[rng.randrange(3)] = rng.choice([INF, -INF])
    elif cat == "huge-position":
        p = [1e308, 1e308, 1e308]
    elif cat == "negative-huge":
        p = [-1e308, 0.0, -1e300]
    elif cat in ("wrong-frame", "mixed-valid-position-bad-frame"):
        m.header.frame_id = rng.choice(["world", "base_link", "jam_base\n"])
    elif cat == "oversized-frame":
        m.header.frame_id = "f" * 50_000
    elif cat == "nan-orientation-and-position":
        q = [NAN, NAN, NAN, NAN]
        p[0] = NAN
    elif cat == "zero-quaternion-nan-position":
        q = [0.0, 0.0, 0.0, 0.0]
        p[1] = NAN
    elif cat == "future-stamp":
        _stamp(m, rng, "future")
        p[2] = INF
    elif cat == "past-stamp":
        _stamp(m, rng, "past")
        p[2] = NAN
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(x) for x in p)
    m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = (float(x) for x in q)
    return m, cat


# ----------------------------------------------------------------- measured tips (model node, planner)
TIP_CATEGORIES = ["nan-position", "inf-position", "nan-orientation", "wrong-frame", "empty-frame", "oversized-frame",
                  "future-stamp", "huge-future-stamp", "far-past-stamp", "huge-past-stamp", "stamp-before-any-state",
                  "nan-everything-valid-frame"]


def tip(rng: random.Random, k: int, now: float):
    """A measured tip (geometry_msgs/PoseStamped) that must be refused at ``now`` (s, the receiver's
    clock): near the arm's workspace, so that only what is wrong with it makes it wrong. The
    ``stamp-before-any-state`` one is recent, and older than any state the receiver has had only if
    its first state is stamped within 0.1 s before ``now``."""
    from geometry_msgs.msg import PoseStamped

    cat = TIP_CATEGORIES[k % len(TIP_CATEGORIES)]
    m = PoseStamped()
    m.header.frame_id = "jam_base"
    t = now - rng.uniform(0.0, 0.02)
    p = [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.05, 0.24)]
    q = [0.0, 0.0, 0.0, 1.0]
    if cat == "nan-position":
        p[rng.randrange(3)] = NAN
    elif cat == "inf-position":
        p[rng.randrange(3)] = rng.choice([INF, -INF])
    elif cat == "nan-orientation":
        q[rng.randrange(4)] = NAN
    elif cat == "wrong-frame":
        m.header.frame_id = rng.choice(["world", "JAM_BASE", "jam_base ", "map", "\x00", "jam_base/../jam_base"])
    elif cat == "empty-frame":
        m.header.frame_id = ""
    elif cat == "oversized-frame":
        m.header.frame_id = "x" * rng.choice([10_000, 100_000])
    elif cat == "future-stamp":
        t = now + rng.uniform(0.2, 100.0)
    elif cat == "far-past-stamp":
        t = now - rng.uniform(2.0, 1e5)
    elif cat == "stamp-before-any-state":
        t = now - rng.uniform(0.25, 0.45)
    elif cat == "nan-everything-valid-frame":
        p, q = [NAN] * 3, [NAN] * 4
    m.header.stamp.sec = int(math.floor(t))
    m.header.stamp.nanosec = min(int((t - math.floor(t)) * 1e9), 999_999_999)
    if cat == "huge-future-stamp":
        _stamp(m, rng, "future")
    elif cat == "huge-past-stamp":
        _stamp(m, rng, "past")
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(x) for x in p)
    m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = (float(x) for x in q)
    return m, cat


# ----------------------------------------------------------------- solve / reach_target
SOLVE_CATEGORIES = ["unknown-target-type", "nan-direction", "zero-direction", "inf-pose", "huge-pose",
                    "nan-orientation-weight", "negative-orientation-weight", "huge-orientation-weight-nan-quat",
                    "unknown-mode", "oversized-mode", "stiffness-on-omni", "shape-on-omni", "wrong-frame",
                    "oversized-frame"]


def _fill_target(req, rng: random.Random, cat: str, set_frame) -> None:
    req.target_type = 0
    req.direction.x, req.direction.y, req.direction.z = 0.3, 0.1, 1.0
    if cat == "unknown-target-type":
        req.target_type = rng.choice([5, 17, 200, 255])
    elif cat == "nan-direction":
        req.direction.x = NAN
    elif cat == "zero-direction":
        req.direction.x = req.direction.y = req.direction.z = 0.0
    elif cat == "inf-pose":
        req.target_type = 1
        req.pose.position.x = INF
    elif cat == "huge-pose":
        req.target_type = 1
        req.pose.position.x = req.pose.position.z = 1e308
    elif cat == "nan-orientation-weight":
        req.target_type = 1
        req.pose.position.z = NAN
        req.orientation_weight = NAN
    elif cat == "negative-orientation-weight":
        req.target_type = 1
        req.pose.position.z = 0.1
        req.orientation_weight = rng.choice([-1.0, -1e308, -INF])
    elif cat == "huge-orientation-weight-nan-quat":
        req.target_type = 1
        req.pose.position.z = 0.1
        req.orientation_weight = 1e308
        req.pose.orientation.x = req.pose.orientation.w = NAN
    elif cat == "unknown-mode":
        req.target_type = 2
        req.mode = rng.choice(["", "PINCH", "grab", "pinch ", "\x00"])
    elif cat == "oversized-mode":
        req.target_type = rng.choice([2, 4])
        req.mode = "m" * 100_000
        req.magnitude = NAN
    elif cat == "stiffness-on-omni":
        req.target_type = 3
        req.stiffness = hostile(rng)
    elif cat == "shape-on-omni":
        req.target_type = 4
        req.mode = rng.choice(["dome", "flat", "?"])
        req.magnitude = hostile(rng)
    elif cat == "wrong-frame":
        set_frame(rng.choice(["world", "odom"]))
    elif cat == "oversized-frame":
        set_frame("z" * 20_000)
        req.direction.y = NAN


def solve(rng: random.Random, k: int):
    from jam_interfaces.srv import Solve

    cat = SOLVE_CATEGORIES[k % len(SOLVE_CATEGORIES)]
    req = Solve.Request()
    _fill_target(req, rng, cat, lambda f: setattr(req, "frame_id", f))
    return req, cat


def goal(rng: random.Random, k: int):
    from jam_interfaces.action import ReachTarget

    cat = SOLVE_CATEGORIES[k % len(SOLVE_CATEGORIES)]
    g = ReachTarget.Goal()
    _fill_target(g, rng, cat, lambda f: setattr(g.header, "frame_id", f))
    if k % 5 == 0:
        _stamp(g, rng, rng.choice(["future", "past"]))
    return g, cat


# ----------------------------------------------------------------- valve_command (driver)
COMMAND_CATEGORIES = ["nan-pressure", "inf-pressure", "negative-pressure", "over-max-pressure", "huge-pressure",
                      "nan-vacuum", "vacuum-past-E", "positive-vacuum", "zero-vacuum-with-jam", "unknown-fiber",
                      "unknown-chamber", "duplicate-fiber", "duplicate-chamber", "mismatched-fibers",
                      "mismatched-chambers", "empty-names-with-values", "oversized-arrays",
                      "mixed-valid-fibers-bad-chamber", "mixed-valid-chamber-bad-vacuum", "oversized-name"]


def command(rng: random.Random, k: int, fibers: list, chambers: list, pressure_max: float, vacuum_limit: float,
            sequence: int):
    """A command the driver must reject whole (every category breaks the validation rules)."""
    from jam_interfaces.msg import ValveCommand

    cat = COMMAND_CATEGORIES[k % len(COMMAND_CATEGORIES)]
    m = ValveCommand(sequence=sequence)
    m.header.frame_id = rng.choice(["", "jam_base", "x" * 1000])
    if rng.random() < 0.2:
        _stamp(m, rng, rng.choice(["future", "past"]))
    f = list(fibers)
    m.fiber_names = f
    m.fiber_jammed = [rng.random() < 0.5 for _ in f]
    m.fiber_jammed[0] = True
    m.vacuum_pressure = -0.5 * vacuum_limit
    m.chamber_names = list(chambers)
    m.chamber_pressure = [rng.uniform(0, pressure_max) for _ in chambers]
    c = rng.randrange(len(chambers))
    if cat == "nan-pressure":
        m.chamber_pressure[c] = NAN
    elif cat == "inf-pressure":
        m.chamber_pressure[c] = rng.choice([INF, -INF])
    elif cat == "negative-pressure":
        m.chamber_pressure[c] = rng.choice([-1e-9, -1.0, -1e5])
    elif cat == "over-max-pressure":
        m.chamber_pressure[c] = pressure_max * (1 + rng.choice([1e-12, 1e-3, 1.0]))
    elif cat == "huge-pressure":
        m.chamber_pressure[c] = rng.choice([1e308, 1e20])
    elif cat == "nan-vacuum":
        m.vacuum_pressure = rng.choice([NAN, -INF, INF])
    elif cat == "vacuum-past-E":
        m.vacuum_pressure = -vacuum_limit * rng.choice([1.0, 1.0001, 2.0, 1e300])
    elif cat == "positive-vacuum":
        m.vacuum_pressure = rng.choice([1.0, 1e5, 5e-324])
    elif cat == "zero-vacuum-with-jam":
        m.vacuum_pressure = rng.choice([0.0, -0.0])
    elif cat == "unknown-fiber":
        m.fiber_names[rng.randrange(len(f))] = rng.choice(["seg0/f99", "seg7/f0", "", "SEG0/F0", "seg0/f0 "])
    elif cat == "unknown-chamber":
        m.chamber_names[c] = rng.choice(["seg9", "", "Seg0", "seg0/f0"])
    elif cat == "duplicate-fiber":
        m.fiber_names = f + [f[0]]
        m.fiber_jammed = list(m.fiber_jammed) + [False]
    elif cat == "duplicate-chamber":
        m.chamber_names = list(chambers) + [chambers[0]]
        m.chamber_pressure = list(m.chamber_pressure) + [0.0]
    elif cat == "mismatched-fibers":
        m.fiber_jammed = list(m.fiber_jammed)[:-1] if rng.random() < 0.5 else list(m.fiber_jammed) + [True]
    elif cat == "mismatched-chambers":
        m.chamber_pressure = [] if rng.random() < 0.5 else list(m.chamber_pressure) + [1.0]
    elif cat == "empty-names-with-values":
        m.fiber_names, m.chamber_names = [], []
        m.chamber_pressure = [1000.0]
    elif cat == "oversized-arrays":
        m.fiber_names = [fiber_channel("seg0", j) for j in range(5000)]
        m.fiber_jammed = [True] * 5000
    elif cat == "mixed-valid-fibers-bad-chamber":
        m.chamber_pressure[c] = rng.choice([NAN, -5.0, pressure_max + 1.0])
    elif cat == "mixed-valid-chamber-bad-vacuum":
        m.vacuum_pressure = rng.choice([-vacuum_limit, 10.0, NAN])
    elif cat == "oversized-name":
        m.chamber_names[c] = "c" * 100_000
    return m, cat


# ----------------------------------------------------------------- valve_state (planner, model)
STATE_CATEGORIES = ["nan-fiber-pressure", "inf-chamber-pressure-bad-fiber", "mismatched-arrays", "empty",
                    "unknown-names", "duplicate-names", "oversized-arrays", "future-stamp-nan",
                    "past-stamp-mismatched", "bad-command-timeout-nan", "oversized-frame-unknown"]


def state(rng: random.Random, k: int, fibers: list, chambers: list):
    """A ValveState no reader may use: every category breaks the fiber or chamber arrays (names, lengths or
    finiteness of the fiber pressures), so both the model and the planner's closed loop must ignore it."""
    from jam_interfaces.msg import ValveState

    cat = STATE_CATEGORIES[k % len(STATE_CATEGORIES)]
    m = ValveState(last_sequence=rng.choice([0, 1, 2**32 - 1]), vented=False, command_timeout=1.0,
                   supply_vacuum_pressure=STATE_SENTINEL)
    m.fiber_names = list(fibers)
    m.fiber_valve_open = [False] * len(fibers)
    m.fiber_pressure = [rng.uniform(-100, 0) for _ in fibers]
    m.chamber_names = list(chambers)
    m.chamber_setpoint = [0.0] * len(chambers)
    m.chamber_pressure = [rng.uniform(0, 100) for _ in chambers]
    if cat == "nan-fiber-pressure":
        m.fiber_pressure[rng.randrange(len(fibers))] = NAN
    elif cat == "inf-chamber-pressure-bad-fiber":
        m.chamber_pressure[0] = INF
        m.fiber_pressure[0] = -INF
    elif cat == "mismatched-arrays":
        m.fiber_pressure = list(m.fiber_pressure)[:-1]
        m.chamber_pressure = []
    elif cat == "empty":
        m.fiber_names, m.fiber_pressure, m.fiber_valve_open = [], [], []
        m.chamber_names, m.chamber_pressure, m.chamber_setpoint = [], [], []
    elif cat == "unknown-names":
        m.fiber_names[0] = rng.choice(["seg0/f99", "", "x" * 1000])
    elif cat == "duplicate-names":
        m.fiber_names = list(fibers) + [fibers[0]]
        m.fiber_pressure = list(m.fiber_pressure) + [0.0]
    elif cat == "oversized-arrays":
        m.fiber_names = [fiber_channel("seg0", j) for j in range(3000)]
        m.fiber_pressure = [-1e308] * 3000
    elif cat == "future-stamp-nan":
        _stamp(m, rng, "future")
        m.fiber_pressure[0] = NAN
    elif cat == "past-stamp-mismatched":
        _stamp(m, rng, "past")
        m.fiber_names = list(fibers)[1:]
    elif cat == "bad-command-timeout-nan":
        m.command_timeout = rng.choice([NAN, -1.0, INF, 0.0])
        m.fiber_pressure[0] = NAN
    elif cat == "oversized-frame-unknown":
        m.header.frame_id = "s" * 50_000
        m.chamber_names = ["seg9"] * len(chambers)
    return m, cat


# ----------------------------------------------------------------- parameter services
PARAMETER_CATEGORIES = ["wrong-type", "nan", "inf", "negative", "huge", "unknown-name", "read-only",
                        "empty-name", "oversized-name", "not-set-type", "array-for-scalar", "mixed-valid-invalid"]


def parameter_request(rng: random.Random, k: int, writable: dict):
    """A SetParameters request that must be refused whole or per parameter and change nothing.
    ``writable``: name -> (type letter 'd'|'b'|'s', a valid value, low, high) of the node's live parameters."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    cat = PARAMETER_CATEGORIES[k % len(PARAMETER_CATEGORIES)]
    names = sorted(writable)
    name = rng.choice(names)
    kind, _valid, low, high = writable[name]
    T = ParameterType

    def value(t, v):
        pv = ParameterValue(type=t)
        field = {T.PARAMETER_DOUBLE: "double_value", T.PARAMETER_INTEGER: "integer_value",
                 T.PARAMETER_BOOL: "bool_value", T.PARAMETER_STRING: "string_value",
                 T.PARAMETER_DOUBLE_ARRAY: "double_array_value", T.PARAMETER_BYTE_ARRAY: "byte_array_value",
                 T.PARAMETER_STRING_ARRAY: "string_array_value"}.get(t)
        if field:
            setattr(pv, field, v)
        return pv

    dbl = kind == "d"
    if cat == "wrong-type":
        pv = value(T.PARAMETER_STRING, "1.0") if kind != "s" else value(T.PARAMETER_DOUBLE, 1.0)
        if kind == "b":
            pv = rng.choice([value(T.PARAMETER_STRING, "true"), value(T.PARAMETER_INTEGER, 1)])
    elif cat == "nan":
        pv = value(T.PARAMETER_DOUBLE, NAN) if dbl else value(T.PARAMETER_DOUBLE_ARRAY, [NAN])
    elif cat == "inf":
        pv = value(T.PARAMETER_DOUBLE, rng.choice([INF, -INF])) if dbl else value(T.PARAMETER_BYTE_ARRAY, [b"\x00"])
    elif cat == "negative":
        pv = value(T.PARAMETER_DOUBLE, -abs(high or 1.0) - 1.0) if dbl else value(T.PARAMETER_INTEGER, -1)
    elif cat == "huge":
        pv = value(T.PARAMETER_DOUBLE, 1e308) if dbl else value(T.PARAMETER_STRING, "y" * 100_000)
        if kind == "s":
            pv = value(T.PARAMETER_DOUBLE, 1e308)
    elif cat == "unknown-name":
        name = rng.choice(["no_such_parameter", "dry_run ", "sim.fault.nothing", "use_sim_timex"])
        pv = value(T.PARAMETER_DOUBLE, 1.0)
    elif cat == "read-only":
        name = rng.choice(["scene_file", "publish_rate", "trim_headroom", "cancel_action", "board",
                           "samples_per_segment", "direction_mode", "target_chain"])
        pv = value(T.PARAMETER_DOUBLE, 3.0)
    elif cat == "empty-name":
        name = ""
        pv = value(T.PARAMETER_BOOL, True)
    elif cat == "oversized-name":
        name = "p" * 50_000
        pv = value(T.PARAMETER_BOOL, True)
    elif cat == "not-set-type":
        pv = ParameterValue(type=T.PARAMETER_NOT_SET)
    elif cat == "array-for-scalar":
        pv = value(T.PARAMETER_DOUBLE_ARRAY, [1.0, NAN]) if kind != "s" else value(T.PARAMETER_STRING_ARRAY, ["a"])
    else:   # mixed: one good-looking value (out of range or wrong type) beside a bad one
        other = rng.choice(names)
        bad = value(T.PARAMETER_STRING, "nope")
        pv = value(T.PARAMETER_DOUBLE, NAN) if dbl else value(T.PARAMETER_INTEGER, 7)
        return SetParameters.Request(parameters=[Parameter(name=name, value=pv), Parameter(name=other, value=bad)]), cat
    return SetParameters.Request(parameters=[Parameter(name=name, value=pv)]), cat


def get_parameters_request(rng: random.Random, k: int):
    """GetParameters / DescribeParameters / ListParameters with names no node has (served, nothing changes)."""
    return [rng.choice(["", "x" * 20_000, "no.such", "\x00", "scene_file", "dry_run", "a.b.c.d.e"])
            for _ in range(rng.randrange(0, 50))]
