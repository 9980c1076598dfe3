"""Feed a recorded ``valve_state`` stream to a model node and compare its outputs with the recording.

    replay out/demo/arm/bag                      # scene from the bag, fresh model in /jam_replay
    replay BAG --scene arm --out replayed_bag    # another scene; write the replayed outputs too

Reads a bag written by ``make demo`` or ``target --record`` (rosbag2, MCAP, through ``rosbags``),
starts a model node as its own process in a namespace of its own (so a running stack is not
disturbed) on the bag's scene, and publishes the recorded states one at a time: each state,
then its outputs (``fiber_stiffness``, ``actuator_state``, ``membrane_state`` as recorded) before
the next. States the model would ignore as stale (``jam_model.stream``) are skipped. Outputs are
matched to the recorded ones by stamp; the tool prints how many matched and the largest
differences, and exits 0 when every matched tip pose agrees within ``--tolerance`` (m), 1 when
not, 2 when it cannot run. The model's ``lock_lengths`` is the recording's (its actuator_state
says which: ``tracked`` follows the locks from the states fed, from the bag's first).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

from .processes import Client, NodeProcess, localhost_env, wait_for

__all__ = ["main", "read_bag", "replay"]

OUTPUTS = ("fiber_stiffness", "actuator_state", "membrane_state")


def _stamp(msg) -> tuple[int, int]:
    return int(msg.header.stamp.sec), int(msg.header.stamp.nanosec)


def read_bag(path: Path):
    """(states as (stamp, raw CDR bytes) in recorded order, {output topic: {stamp: message}}, scene text)."""
    from rosbags.highlevel import AnyReader

    states, outputs = [], {name: {} for name in OUTPUTS}
    import yaml

    metadata = yaml.safe_load(Path(path, "metadata.yaml").read_text(encoding="utf-8")) or {}
    custom = (metadata.get("rosbag2_bagfile_information") or {}).get("custom_data") or {}
    scene = custom.get("scene")
    with AnyReader([Path(path)]) as reader:
        for connection, _, raw in reader.messages():
            leaf = connection.topic.rsplit("/", 1)[-1]
            if leaf == "valve_state":
                states.append((_stamp(reader.deserialize(raw, connection.msgtype)), bytes(raw)))
            elif leaf in outputs:
                msg = reader.deserialize(raw, connection.msgtype)
                outputs[leaf][_stamp(msg)] = msg
    return states, {k: v for k, v in outputs.items() if v}, scene


def lock_lengths_of(recorded: dict) -> str:
    """The model's lock_lengths in a recording: tracked if a recorded ActuatorState says so (bags
    from before the field read as rest)."""
    from jam_interfaces.msg import ActuatorState

    states = recorded.get("actuator_state", {}).values()
    tracked = any(getattr(m, "lock_lengths", ActuatorState.LOCKS_REST) == ActuatorState.LOCKS_TRACKED for m in states)
    return "tracked" if tracked else "rest"


def _position(pose):
    return (pose.position.x, pose.position.y, pose.position.z)


def tip_difference(a, b) -> float:
    """m, the largest distance between the chain tips and segment tips of two ActuatorStates."""
    pairs = list(zip(a.chain_tips, b.chain_tips)) + [(x.tip, y.tip) for x, y in zip(a.segments, b.segments)]
    if len(a.chain_tips) != len(b.chain_tips) or len(a.segments) != len(b.segments):
        return math.inf
    return max((math.dist(_position(x), _position(y)) for x, y in pairs), default=0.0)


def stiffness_difference(a, b) -> float:
    """relative, the largest difference of the fibers' stiffness (N/m) of two FiberStiffnessArrays."""
    if [f.name for f in a.fibers] != [f.name for f in b.fibers]:
        return math.inf
    return max((abs(x.stiffness - y.stiffness) / max(abs(y.stiffness), 1e-300) for x, y in zip(a.fibers, b.fibers)),
               default=0.0)


def curvature_difference(a, b) -> float:
    """1/m, the largest difference of the principal curvatures of two MembraneStates."""
    if a.shape_class != b.shape_class:
        return math.inf
    return max(abs(a.principal_curvature_1 - b.principal_curvature_1),
               abs(a.principal_curvature_2 - b.principal_curvature_2))


def replay(bag: Path, scene_file: Path | None = None, namespace: str = "/jam_replay", timeout: float = 2.0,
           out: Path | None = None, restart_threshold: float = 1.0, log_dir: Path | None = None) -> dict:
    """Run the replay; returns a report dict (matched, missing, max differences, ...)."""
    from jam_interfaces.msg import ActuatorState, FiberStiffnessArray, MembraneState, ValveState
    from jam_model.qos import STATE, pub_qos
    from jam_model.stream import StampGate, Verdict

    states, recorded, scene_text = read_bag(bag)
    if not states:
        raise ValueError(f"{bag}: no valve_state in the bag")
    tmp = tempfile.TemporaryDirectory(prefix="jam_replay_")
    if scene_file is None:
        if scene_text is None:
            raise ValueError(f"{bag}: the bag names no scene; give --scene")
        scene_file = Path(tmp.name, "scene.yaml")
        scene_file.write_text(scene_text, encoding="utf-8")
    log_dir = Path(log_dir or Path(tmp.name, "logs"))
    model = NodeProcess("jam_model", "model", ["--ros-args", "--params-file", str(scene_file),
                                               "-r", f"__ns:={namespace}",
                                               "-p", f"restart_threshold:={restart_threshold}",
                                               "-p", f"lock_lengths:={lock_lengths_of(recorded)}"],
                        localhost_env(), log_dir)
    client = None
    recorder = None
    try:
        client = Client("replay", namespace=namespace)
        wanted = [t for t in OUTPUTS if t in recorded] or ["fiber_stiffness"]
        types = {"fiber_stiffness": FiberStiffnessArray, "actuator_state": ActuatorState,
                 "membrane_state": MembraneState}
        replayed = {t: {} for t in wanted}
        for topic in wanted:
            client.node.create_subscription(types[topic], topic,
                                            lambda m, t=topic: replayed[t].__setitem__(_stamp(m), m), STATE)
        if out is not None:
            from .recording import RECORDED_TOPICS, Recorder

            recorder = Recorder(client.node, out, {t: RECORDED_TOPICS[t] for t in wanted}, scene_file=scene_file)
        publisher = client.node.create_publisher(ValveState, "valve_state", pub_qos("valve_state"))
        wait_for(lambda: publisher.get_subscription_count() >= 1 or model.proc.poll() is not None, 30,
                 "the model node's valve_state subscription")
        if model.proc.poll() is not None:
            raise RuntimeError(f"the model node exited with {model.proc.returncode}:\n{model.log()}")
        fq = f"{namespace.rstrip('/')}/{wanted[0]}"
        wait_for(lambda: client.node.count_publishers(fq) >= 1, 30, f"the model's {wanted[0]} publisher")
        gate = StampGate(restart_threshold)
        skipped = unanswered = 0
        t0 = time.monotonic()
        for stamp, raw in states:
            seconds = stamp[0] + 1e-9 * stamp[1]
            if gate.judge(seconds) is Verdict.STALE:
                skipped += 1
                continue
            for _ in range(3):              # best-effort subscriber in the model: resend if lost
                publisher.publish(raw)
                try:
                    wait_for(lambda: all(stamp in replayed[t] for t in wanted), timeout, "the model's outputs",
                             poll=0.0005)
                    break
                except AssertionError:
                    continue
            else:
                unanswered += 1
            gate.accept(seconds)
        elapsed = time.monotonic() - t0
    finally:
        if recorder is not None:
            recorder.close()
        if client is not None:
            client.close()
        code = model.stop()
        tmp.cleanup()
    compare = {"actuator_state": tip_difference, "fiber_stiffness": stiffness_difference,
               "membrane_state": curvature_difference}
    report = {"states": len(states), "skipped_stale": skipped, "unanswered": unanswered,
              "elapsed": elapsed, "model_exit": code, "topics": {}}
    state_stamps = {stamp for stamp, _ in states}
    for topic, messages in recorded.items():
        if topic not in replayed:
            continue
        common = [s for s in messages if s in replayed[topic]]
        diffs = [compare[topic](replayed[topic][s], messages[s]) for s in common]
        # an output whose valve_state the recorder missed cannot be reproduced: counted apart
        report["topics"][topic] = {"recorded": len(messages), "matched": len(common),
                                   "without_state": sum(1 for s in messages if s not in state_stamps),
                                   "max_difference": max(diffs, default=math.nan)}
    return report


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="replay", description=__doc__.splitlines()[0])
    parser.add_argument("bag", help="bag folder (rosbag2, MCAP) with a valve_state stream")
    parser.add_argument("--scene", default=None, help="scene name or file (default: the one kept in the bag)")
    parser.add_argument("--namespace", default="/jam_replay", help="namespace of the replay's model node")
    parser.add_argument("--out", default=None, help="also write the replayed outputs to this new bag folder")
    parser.add_argument("--tolerance", type=float, default=1e-9, help="m; largest tip pose difference accepted")
    parser.add_argument("--timeout", type=float, default=2.0, help="s; wait for the outputs of one state")
    parser.add_argument("--restart-threshold", type=float, default=1.0,
                        help="s; the model's restart_threshold (a state this much older starts a new stream)")
    args = parser.parse_args(argv)
    try:
        scene = None
        if args.scene is not None:
            from .scene_files import resolve_scene

            scene = resolve_scene(args.scene)
        report = replay(Path(args.bag), scene, args.namespace, args.timeout,
                        Path(args.out) if args.out else None, args.restart_threshold)
    except KeyboardInterrupt:
        return 130
    except Exception as exc:
        print(f"replay: {type(exc).__name__}: {exc}".splitlines()[0], file=sys.stderr)
        return 2
    print(f"replay: {report['states']} states fed in {report['elapsed']:.2f} s "
          f"({report['skipped_stale']} stale skipped, {report['unanswered']} without outputs)")
    units = {"actuator_state": "m (tip position)", "fiber_stiffness": "(relative stiffness)",
             "membrane_state": "1/m (principal curvature)"}
    ok = bool(report["topics"]) and report["unanswered"] == 0
    for topic, r in report["topics"].items():
        print(f"  {topic}: {r['matched']}/{r['recorded']} recorded outputs reproduced "
              f"({r['without_state']} without their valve_state in the bag), "
              f"largest difference {r['max_difference']:.3g} {units[topic]}")
        ok = ok and r["matched"] > 0 and r["max_difference"] <= args.tolerance
    print(f"replay: {'reproduced' if ok else 'NOT reproduced'} within {args.tolerance:g}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
