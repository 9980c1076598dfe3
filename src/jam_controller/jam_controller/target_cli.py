"""target: command the stack from a shell (``ros2 run jam_controller target ...``).

    target direction 1 0 0                  # reach_target action: prints feedback and the result
    target pose 0.05 0.02 0.2               # m, base frame
    target mode pinch | target stiffness 900 | target shape dome 5
    target solve pose 0.05 0.02 0.2         # plan only (the solve service), nothing is executed
    target stop | target release            # the planner's services
    target state                            # print the measured and modelled state once
    target --record run_bag pose 0.05 0.02 0.2   # also record the run (rosbag2, MCAP)

Exit code: 0 when the goal ends REACHED or DRY_RUN (or the call succeeded; HELD_APPROXIMATE too
with ``--accept-approximate``), 1 when it ends otherwise, 2 when the stack cannot be reached in
``--timeout``. Ctrl-C cancels a running
goal (what cancel does is the planner's ``cancel_action`` parameter) and prints its result.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from .plan_status import Status, status_name
from .planning.outcomes import outcome_name

__all__ = ["build_parser", "main"]
TARGETS = ("direction", "pose", "mode", "stiffness", "shape")


class Unreachable(Exception):
    """The stack (server, service, topic) did not answer in time."""


# ------------------------------------------------------------------ arguments
def _common() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--namespace", default=argparse.SUPPRESS, help="namespace of the stack (default /jam)")
    common.add_argument("--timeout", type=float, default=argparse.SUPPRESS,
                        help="s; longest wait for the stack and for a goal's result (default 30)")
    common.add_argument("--record", default=argparse.SUPPRESS, metavar="PATH",
                        help="record the run into a new bag folder (rosbag2, MCAP)")
    common.add_argument("--frame", default=argparse.SUPPRESS,
                        help="frame_id of a direction or pose (default empty: the scene's base frame)")
    common.add_argument("--accept-approximate", action="store_true", default=argparse.SUPPRESS,
                        help="exit 0 also when the goal ends HELD_APPROXIMATE (held, but off the target by more "
                             "than the tolerance; the result says by how much)")
    return common


def _add_targets(sub, common, verb: str) -> None:
    p = sub.add_parser("direction", parents=[common], help=f"{verb} a tip direction (unitless vector)",
                       description=f"{verb} a direction the tip should point, in the base frame (unitless; "
                                   f"normalised by the planner).")
    p.add_argument("x", type=float)
    p.add_argument("y", type=float)
    p.add_argument("z", type=float)
    p = sub.add_parser("pose", parents=[common], help=f"{verb} a tip position (m)",
                       description=f"{verb} a tip pose: position in m in the base frame; orientation only "
                                   f"counts with --orientation-weight > 0.")
    p.add_argument("x", type=float, help="m")
    p.add_argument("y", type=float, help="m")
    p.add_argument("z", type=float, help="m")
    p.add_argument("--orientation", type=float, nargs=4, metavar=("QX", "QY", "QZ", "QW"),
                   default=(0.0, 0.0, 0.0, 1.0), help="unit quaternion of the tip")
    p.add_argument("--orientation-weight", type=float, default=0.0, help="m/rad; 0 ignores the orientation")
    p = sub.add_parser("mode", parents=[common], help=f"{verb} a grasp mode",
                       description=f"{verb} a named grasp mode (gripper scene: pinch, hook, twist).")
    p.add_argument("name")
    p = sub.add_parser("stiffness", parents=[common], help=f"{verb} a fiber stiffness (N/m)",
                       description=f"{verb} a fiber stiffness in N/m (fiber scene).")
    p.add_argument("value", type=float, help="N/m")
    p = sub.add_parser("shape", parents=[common], help=f"{verb} a membrane shape",
                       description=f"{verb} a membrane shape class (flat, cylinder, dome, saddle) and a "
                                   f"curvature magnitude in 1/m (0: at the nominal pressure).")
    p.add_argument("shape_class")
    p.add_argument("curvature", type=float, nargs="?", default=0.0, help="1/m")


def build_parser() -> argparse.ArgumentParser:
    common = _common()
    parser = argparse.ArgumentParser(prog="target", parents=[common], description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 1)[1])
    sub = parser.add_subparsers(dest="command", required=True, metavar="command")
    _add_targets(sub, common, "reach")
    solve = sub.add_parser("solve", parents=[common], help="plan a target without executing it (solve service)",
                           description="Call the planner's solve service for a target and print the plan.")
    _add_targets(solve.add_subparsers(dest="target", required=True, metavar="target"), common, "plan for")
    sub.add_parser("stop", parents=[common], help="stop: vent everything (the planner's stop service)",
                   description="Call the planner's stop service (std_srvs/Trigger).")
    sub.add_parser("release", parents=[common], help="release the held plan (the planner's release service)",
                   description="Call the planner's release service (std_srvs/Trigger).")
    sub.add_parser("state", parents=[common], help="print the measured and modelled state once",
                   description="Wait for one valve_state and the model's outputs and print them.")
    return parser


def _fill_target(request, kind: str, args) -> None:
    """Fill a ReachTarget goal or a Solve request (same target fields) from the arguments."""
    types = {name: i for i, name in enumerate(TARGETS)}
    request.target_type = types[kind]
    if kind == "direction":
        request.direction.x, request.direction.y, request.direction.z = args.x, args.y, args.z
    elif kind == "pose":
        p = request.pose
        p.position.x, p.position.y, p.position.z = args.x, args.y, args.z
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = args.orientation
        request.orientation_weight = args.orientation_weight
    elif kind == "mode":
        request.mode = args.name
    elif kind == "stiffness":
        request.stiffness = args.value
    else:
        request.mode, request.magnitude = args.shape_class, args.curvature


# ------------------------------------------------------------------ printing
def _mm(p) -> str:
    return f"({p.x * 1e3:.2f}, {p.y * 1e3:.2f}, {p.z * 1e3:.2f}) mm"


def plan_text(plan) -> str:
    jammed = [n for n, j in zip(plan.command.fiber_names, plan.command.fiber_jammed) if j]
    pressures = " ".join(f"{n}={p / 1e3:.2f}kPa" for n, p in zip(plan.command.chamber_names,
                                                                 plan.command.chamber_pressure))
    tip = f", predicted tip {_mm(plan.predicted_tip.position)}" if hasattr(plan, "predicted_tip") else ""
    return (f"plan {status_name(plan.status)}: jammed {','.join(jammed) or '-'}; "
            f"{pressures or 'no chamber'}{tip}; position error {plan.position_error * 1e3:.3g} mm, "
            f"orientation error {math.degrees(plan.orientation_error):.3g} deg, solve {plan.solve_time * 1e3:.2f} ms"
            + (f"; {plan.message}" if plan.message else ""))


def feedback_text(fb) -> str:
    error = "n/a" if math.isnan(fb.predicted_error) else f"{fb.predicted_error * 1e3:.3f} mm"
    spread = "" if math.isnan(fb.predicted_error_std) else f" +- {fb.predicted_error_std * 1e3:.3f}"
    measured = "" if math.isnan(fb.measured_error) else f", measured tip error {fb.measured_error * 1e3:.3f} mm"
    stale = ", tip measurements stale" if fb.tip_status == fb.TIP_STALE else ""
    return (f"feedback: {fb.phase}, {fb.trims} trims, predicted error {error}{spread}{measured}{stale}, "
            f"tip {_mm(fb.measured_tip.position)}")


# ------------------------------------------------------------------ ROS
class _Session:
    """One rclpy node for the command, spun on this thread; optional recorder."""

    def __init__(self, namespace: str, record: str | None):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("target_cli", namespace=namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.recorder = None
        if record:
            from .recording import Recorder

            self.recorder = Recorder(self.node, record)

    def spin_until(self, future, timeout: float, what: str):
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        if not future.done():
            raise Unreachable(f"no answer from {what} within {timeout:g} s")
        return future.result()

    def spin_briefly(self, future, seconds: float) -> None:
        """Spin until ``future`` (None: nothing) is done or ``seconds`` are over."""
        if future is None:
            self.spin_for(seconds)
        else:
            self.executor.spin_until_future_complete(future, timeout_sec=seconds)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def close(self) -> None:
        if self.recorder is not None:
            counts = self.recorder.close()
            print(f"bag: {self.recorder.path} ({', '.join(f'{t} {n}' for t, n in sorted(counts.items())) or 'empty'})")
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()


def _wait_service(session, client, name: str, timeout: float) -> None:
    if not client.wait_for_service(timeout_sec=timeout):
        raise Unreachable(f"service {name} is not available after {timeout:g} s (is the planner running in "
                          f"namespace {session.node.get_namespace()}?)")
    _wait_seen_by_server(session, session.node.resolve_service_name(client.srv_name), timeout)


def _wait_seen_by_server(session, service: str, timeout: float) -> None:
    """The server's process has discovered this tool's clients, so its first reply is not lost."""
    from .discovery import seen_by, server_of

    deadline = time.monotonic() + timeout
    server = server_of(session.node, service)
    while server is None and time.monotonic() < deadline:     # the node graph lags the service's matching
        session.spin_for(0.05)
        server = server_of(session.node, service)
    if server is None:
        raise Unreachable(f"{service} is available, but no node in the graph offers it after {timeout:g} s")
    if not seen_by(session.node, server, timeout, session.spin_briefly):
        raise Unreachable(f"{server} offers {service} but did not answer within {timeout:g} s")


def _record_the_scene(session, action: str, timeout: float) -> None:
    """The planner's scene (the ``scene`` parameter of the node serving ``action``, an installed scene's
    name) into the bag, so that ``replay`` needs no --scene; said and skipped when that node does not
    answer or the scene is not installed under that name."""
    from rcl_interfaces.srv import GetParameters

    from .discovery import server_of
    from .scene_files import SceneNotFound, resolve_scene

    server = server_of(session.node, f"{action}/_action/send_goal") or \
        f"{session.node.get_namespace().rstrip('/')}/planner"
    client = session.node.create_client(GetParameters, f"{server}/get_parameters")
    try:
        if not client.wait_for_service(timeout_sec=min(timeout, 5.0)):
            raise Unreachable(f"{server}/get_parameters is not available")
        answer = session.spin_until(client.call_async(GetParameters.Request(names=["scene"])), min(timeout, 5.0),
                                    f"{server}/get_parameters")
        name = answer.values[0].string_value if answer.values else ""
        session.recorder.set_scene(resolve_scene(name))
    except (Unreachable, SceneNotFound) as exc:
        print(f"target: the bag keeps no scene ({exc}); replay it with --scene", file=sys.stderr)
    finally:
        session.node.destroy_client(client)


def run_goal(session, kind: str, args, timeout: float) -> int:
    from jam_interfaces.action import ReachTarget
    from rclpy.action import ActionClient

    client = ActionClient(session.node, ReachTarget, "reach_target")
    name = f"{session.node.get_namespace().rstrip('/')}/reach_target"
    if not client.wait_for_server(timeout_sec=timeout):
        raise Unreachable(f"action server {name} is not available after {timeout:g} s")
    _wait_seen_by_server(session, f"{name}/_action/send_goal", timeout)
    if session.recorder is not None:
        _record_the_scene(session, name, timeout)
        session.spin_for(0.5)          # let the recorder's subscriptions match before the goal
    goal = ReachTarget.Goal()
    _fill_target(goal, kind, args)
    goal.header.frame_id = getattr(args, "frame", "")
    goal.header.stamp = session.node.get_clock().now().to_msg()
    handle = session.spin_until(client.send_goal_async(goal, feedback_callback=lambda m: print(
        feedback_text(m.feedback), flush=True)), timeout, name)
    if not handle.accepted:
        print(f"goal rejected by {name}")
        return 1
    print(f"goal accepted by {name}", flush=True)
    result_future = handle.get_result_async()
    try:
        response = session.spin_until(result_future, timeout, f"{name} (result)")
    except KeyboardInterrupt:
        print("canceling the goal", flush=True)
        session.spin_until(handle.cancel_goal_async(), 5.0, f"{name} (cancel)")
        response = session.spin_until(result_future, 10.0, f"{name} (result after cancel)")
    result = response.result
    outcome = outcome_name(result.outcome)
    print(plan_text(result.plan))
    print(f"result: {outcome}" + (f": {result.message}" if result.message else ""))
    R = ReachTarget.Result
    success = (R.REACHED, R.DRY_RUN, R.HELD_APPROXIMATE) if getattr(args, "accept_approximate", False) else \
        (R.REACHED, R.DRY_RUN)
    return 0 if result.outcome in success else 1


def run_solve(session, kind: str, args, timeout: float) -> int:
    from jam_interfaces.srv import Solve

    client = session.node.create_client(Solve, "solve")
    _wait_service(session, client, "solve", timeout)
    request = Solve.Request()
    _fill_target(request, kind, args)
    request.frame_id = getattr(args, "frame", "")
    response = session.spin_until(client.call_async(request), timeout, "the solve service")
    print(plan_text(response.plan))
    return 0 if response.plan.status in (Status.OK, Status.APPROXIMATE) else 1


def run_trigger(session, name: str, timeout: float) -> int:
    from std_srvs.srv import Trigger

    client = session.node.create_client(Trigger, name)
    _wait_service(session, client, name, timeout)
    response = session.spin_until(client.call_async(Trigger.Request()), timeout, f"the {name} service")
    print(f"{name}: {'ok' if response.success else 'refused'}" + (f": {response.message}" if response.message else ""))
    return 0 if response.success else 1


def run_state(session, timeout: float) -> int:
    from jam_interfaces.msg import ActuatorState, FiberStiffnessArray, MembraneState, Plan, ValveState
    from jam_model.qos import sub_qos

    got: dict[str, object] = {}
    for topic, kind in (("valve_state", ValveState), ("actuator_state", ActuatorState),
                        ("fiber_stiffness", FiberStiffnessArray), ("membrane_state", MembraneState), ("plan", Plan)):
        session.node.create_subscription(kind, topic, lambda m, t=topic: got.setdefault(t, m), sub_qos(topic))
    end = time.monotonic() + timeout
    while "valve_state" not in got and time.monotonic() < end:
        session.executor.spin_once(timeout_sec=0.05)
    if "valve_state" not in got:
        raise Unreachable(f"no valve_state on {session.node.get_namespace().rstrip('/')}/valve_state "
                          f"within {timeout:g} s")
    session.spin_for(0.5)     # the model's outputs of the same state, and a latched plan
    vs = got["valve_state"]
    print(f"valve_state at {vs.header.stamp.sec}.{vs.header.stamp.nanosec:09d} s: last command "
          f"{vs.last_sequence}, {'VENTED' if vs.vented else 'not vented'}, supply vacuum "
          f"{vs.supply_vacuum_pressure / 1e3:.2f} kPa, faults: {', '.join(vs.faults) or 'none'}")
    for n, open_, p in zip(vs.fiber_names, vs.fiber_valve_open, vs.fiber_pressure):
        print(f"  fiber {n}: {'vacuum' if open_ else 'vented'}, {p / 1e3:.2f} kPa")
    for n, s, p in zip(vs.chamber_names, vs.chamber_setpoint, vs.chamber_pressure):
        print(f"  chamber {n}: {p / 1e3:.2f} kPa (setpoint {s / 1e3:.2f} kPa)")
    if "actuator_state" in got:
        for i, tip in enumerate(got["actuator_state"].chain_tips):
            print(f"  chain {i} tip {_mm(tip.position)}")
    if "fiber_stiffness" in got:
        for f in got["fiber_stiffness"].fibers:
            print(f"  {f.name}: {'jammed' if f.jammed else 'unjammed'}, stiffness {f.stiffness:.1f} N/m")
    if "membrane_state" in got:
        m = got["membrane_state"]
        print(f"  membrane {m.shape_class}: k1 {m.principal_curvature_1:+.2f} k2 {m.principal_curvature_2:+.2f} 1/m")
    print(f"  last {plan_text(got['plan'])}" if "plan" in got else "  no plan received")
    return 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    namespace = getattr(args, "namespace", "/jam")
    timeout = getattr(args, "timeout", 30.0)
    session = None
    try:
        session = _Session(namespace, getattr(args, "record", None))
        if args.command in TARGETS:
            return run_goal(session, args.command, args, timeout)
        if args.command == "solve":
            return run_solve(session, args.target, args, timeout)
        if args.command in ("stop", "release"):
            return run_trigger(session, args.command, timeout)
        return run_state(session, timeout)
    except Unreachable as exc:
        print(f"target: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except FileExistsError as exc:
        print(f"target: {exc}", file=sys.stderr)
        return 2
    finally:
        if session is not None:
            session.close()


if __name__ == "__main__":
    sys.exit(main())
