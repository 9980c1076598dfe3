"""calibrate: fit the model's constants to an actuator (``ros2 run jam_controller calibrate ...``).

    calibrate collect --scene arm --out cal_bag [--count 24] [--seed 0] [--direct]
    calibrate fit --bag cal_bag --out arm_calibrated.yaml [--params ogden.unit,seg0.fiber_radius]
    calibrate fit --scene arm --csv tips.csv --out arm_calibrated.yaml [--register]

``collect`` drives an identifying excitation against a running stack and records valve_state and
the measured tips into a bag; ``fit`` fits the constants to a bag or a CSV file (README,
"Calibrate your actuator"; docs/calibration.md), writes the calibrated scene, a report and a
plot. Exit code: 0 done, 1 collect held no pose, 2 bad input or a refusal (one line on stderr),
130 interrupted (collect vents first).
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["build_parser", "main"]


class Refused(Exception):
    """Bad input: one line, exit 2."""


def _fraction(text: str) -> float:
    value = float(text)
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1], got {text}")
    return value


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text}")
    return value


def _seconds(text: str) -> float:
    value = float(text)
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds >= 0, got {text}")
    return value


def _latency(text: str) -> float | str:
    return "fit" if text == "fit" else _seconds(text)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="calibrate", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 1)[1])
    sub = parser.add_subparsers(dest="command", required=True, metavar="command")
    c = sub.add_parser("collect", help="drive an identifying excitation and record it into a bag",
                       description="Against a running stack: hold an excitation that identifies the model's "
                                   "constants (free extension at several pressures, single fibers and adjacent "
                                   "pairs), each pose until it settled, and record valve_state and the measured "
                                   "tips into a new bag (rosbag2, MCAP). Vents at the end and on Ctrl-C.")
    c.add_argument("--scene", required=True, help="scene name or file: the stack's")
    c.add_argument("--out", required=True, help="new bag folder")
    c.add_argument("--count", type=_positive_int, default=24, help="poses to hold (default 24)")
    c.add_argument("--seed", type=int, default=0, help="seed of the excitation (default 0)")
    c.add_argument("--direct", action="store_true",
                   help="release the planner and publish valve commands from this tool (exact patterns and "
                        "pressures); default: reach_target pose goals through the planner")
    c.add_argument("--dwell", type=_seconds, default=0.6,
                   help="s; hold each settled pose this long (the fit counts tips from 0.3 s after a command)")
    c.add_argument("--low", type=_fraction, default=0.3, help="lowest pressure, x pressure_max (default 0.3)")
    c.add_argument("--high", type=_fraction, default=1.0, help="highest pressure, x pressure_max (default 1)")
    c.add_argument("--chain", default=None, help="chain of the pose goals (default: the first; the planner's "
                                                  "target_chain)")
    c.add_argument("--namespace", default="/jam", help="namespace of the stack (default /jam)")
    c.add_argument("--timeout", type=_seconds, default=30.0, help="s; longest wait for the stack and a goal")
    c.add_argument("--settle-timeout", type=_seconds, default=5.0,
                   help="s; --direct: a pose not settled after this is skipped")
    f = sub.add_parser("fit", help="fit the constants to a bag or CSV and write the calibrated scene",
                       description="Fit the model's constants to measured tips (a bag of collect's or the "
                                   "recorder's, and/or a CSV file: README 'Calibrate your actuator') by bounded "
                                   "robust least squares; write the calibrated scene, a report (residuals before "
                                   "and after, constants with standard errors, correlations) and a plot.")
    f.add_argument("--scene", default=None, help="scene name or file (default: the scene kept in the bag)")
    f.add_argument("--bag", action="append", default=[], help="bag folder (repeatable)")
    f.add_argument("--csv", action="append", default=[], help="CSV file, one sample per row (repeatable)")
    f.add_argument("--out", required=True, help="the calibrated scene file to write")
    f.add_argument("--params", default=None,
                   help="comma-separated constants: ogden.unit, fiber_radius, length_scale, <seg>.fiber_radius, "
                        "<seg>.length (default: ogden.unit and every <seg>.fiber_radius)")
    f.add_argument("--register", action="store_true",
                   help="also fit the rigid transform from the base frame to the tips' (mocap) frame")
    f.add_argument("--latency", type=_latency, default=0.0,
                   help="s the tip stamps lag the instants they show (default 0: stamped as the stack "
                        "expects), or 'fit' to fit it from the transients")
    f.add_argument("--settle", type=_seconds, default=0.3, help="s; a hold's tips count from this long after its "
                                                                "command (default 0.3)")
    f.add_argument("--report", default=None, help="report file (default: OUT with .report.txt)")
    f.add_argument("--plot", default=None, help="plot file (default: OUT with .png)")
    return parser


# ------------------------------------------------------------------ fit
def _scene_source(scene_arg: str | None, bag_scenes: list[str]) -> tuple[str, str]:
    """(the scene file's text, where it came from)."""
    from .scene_files import SceneNotFound, resolve_scene

    if scene_arg is not None:
        try:
            path = resolve_scene(scene_arg)
        except SceneNotFound as exc:
            raise Refused(str(exc)) from None
        return path.read_text(encoding="utf-8"), str(path)
    if not bag_scenes:
        raise Refused("give --scene (a CSV carries no scene, and the bag keeps none)")
    return bag_scenes[0], "the bag"


def _load_scene_text(text: str, name: str):
    from jam_model.errors import ModelError
    from jam_model.scene import load_scene

    with tempfile.TemporaryDirectory(prefix="calibrate_") as folder:
        path = Path(folder, "scene.yaml")
        path.write_text(text, encoding="utf-8")
        try:
            return load_scene(path)
        except ModelError as exc:
            raise Refused(f"scene {name}: {exc}") from None


def run_fit(args) -> int:
    from jam_model.errors import ModelError
    from jam_model.model_constants import parse_constants

    from .calibration import samples as sampling
    from .calibration.fit import fit
    from .calibration.report import plot, report_text
    from .calibration.scene_file import utc_now, write_calibrated_scene

    if not args.bag and not args.csv:
        raise Refused("give the data: --bag BAG and/or --csv FILE")
    out = Path(args.out)
    if out.suffix not in (".yaml", ".yml"):
        raise Refused(f"--out {args.out!r}: a scene file ends in .yaml")
    bag_scenes = []
    for bag in args.bag:
        metadata = Path(bag, "metadata.yaml")
        if metadata.is_file():
            import yaml

            custom = ((yaml.safe_load(metadata.read_text()) or {}).get("rosbag2_bagfile_information") or {})
            text = (custom.get("custom_data") or {}).get("scene")
            if text:
                bag_scenes.append(text)
    text, scene_name = _scene_source(args.scene, bag_scenes)
    scene = _load_scene_text(text, scene_name)
    names = args.params.split(",") if args.params else \
        ["ogden.unit", *(f"{s.name}.fiber_radius" for s in scene.segments)]
    try:
        parse_constants(names, [s.name for s in scene.segments])
    except ModelError as exc:
        raise Refused(f"--params: {exc}") from None
    samples, data = [], []
    for bag in args.bag:
        states, tips, _ = sampling.read_bag(bag, scene)
        latency = args.latency
        if latency == "fit":
            from .calibration.latency import estimate_latency

            latency = estimate_latency(scene, states, tips)
            print(f"calibrate fit: {bag}: latency fitted {latency * 1e3:.0f} ms", flush=True)
        found = sampling.samples_from_stream(scene, states, tips, latency=latency, settle=args.settle,
                                             source=f"bag {bag}")
        if not found:
            raise Refused(f"bag {bag!r}: no settled pose ({len(states)} states, {len(tips)} tips; a hold counts "
                          f"from --settle {args.settle:g} s after its command, with at least 5 tips)")
        samples.extend(found)
        data.append(f"bag {bag} ({len(found)} holds, latency {latency * 1e3:.0f} ms)")
    for path in args.csv:
        found = sampling.read_csv(path, scene)
        samples.extend(found)
        data.append(f"CSV {path} ({len(found)} rows)")
    result = fit(scene, samples, names, register=args.register)
    description = "; ".join(data)
    written = write_calibrated_scene(out, text, result, description, utc_now())
    report = report_text(result, scene.name, description)
    report_path = Path(args.report) if args.report else out.with_suffix(".report.txt")
    plot_path = Path(args.plot) if args.plot else out.with_suffix(".png")
    report_path.write_text(report, encoding="utf-8")
    plot(result, plot_path, title=f"calibrate fit: {scene.name}, {len(samples)} samples")
    print(report, end="")
    print(f"calibrated scene: {out} ({written.name}, {len(written.calibration.parameters)} constants); "
          f"report: {report_path}; plot: {plot_path}")
    return 0


# ------------------------------------------------------------------ collect
def run_collect(args) -> int:
    from jam_model.errors import ModelError
    from jam_model.scene import load_scene

    from .calibration.collect import CollectError, Collector, elapsed_text
    from .calibration.excitation import design
    from .scene_files import SceneNotFound, resolve_scene
    from .target_cli import Unreachable, _Session

    try:
        scene_file = resolve_scene(args.scene)
        scene = load_scene(scene_file)
    except (SceneNotFound, ModelError) as exc:
        raise Refused(str(exc)) from None
    if not scene.segments:
        raise Refused(f"scene {scene.name!r} has no actuator segment to calibrate")
    out = Path(args.out)
    if out.exists():
        raise Refused(f"{out} exists: a bag is written to a new folder")
    if args.low > args.high:
        raise Refused(f"--low {args.low:g} is above --high {args.high:g}")
    excitations = design(scene, args.count, args.seed, args.low, args.high)

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    # Ctrl-C and SIGTERM end the collection the same way: vent, finish the bag (also where the shell that
    # started this tool ignores SIGINT, as a non-interactive one does for background jobs).
    previous = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    session = _Session(args.namespace, None)
    collector = None
    code = 0
    started = time.monotonic()
    try:
        collector = Collector(session, scene, scene_file, out, direct=args.direct, timeout=args.timeout,
                              dwell=args.dwell, settle_timeout=args.settle_timeout, chain=args.chain)
        collector.start()
        print(f"calibrate collect: {len(excitations)} poses on scene {scene.name!r} "
              f"({'direct valve commands' if args.direct else 'through the planner'}), recording into {out}",
              file=sys.stderr, flush=True)
        held, skipped = collector.run(excitations, interactive=sys.stderr.isatty())
        code = 0 if held else 1
        print(f"calibrate collect: {held}/{len(excitations)} poses held in "
              f"{elapsed_text(time.monotonic() - started)}" + (f"; skipped: {'; '.join(skipped)}" if skipped else ""))
    except KeyboardInterrupt:
        code = 130
        print("\ncalibrate collect: interrupted", file=sys.stderr, flush=True)
    except (CollectError, Unreachable) as exc:
        raise Refused(str(exc)) from None
    finally:
        for sig in previous:            # a second signal must not interrupt the vent
            signal.signal(sig, signal.SIG_IGN)
        if collector is not None:
            try:
                print(f"calibrate collect: {collector.vent()}", file=sys.stderr, flush=True)
            finally:
                counts = collector.close()
                if counts:
                    print(f"bag: {out} ({', '.join(f'{t} {n}' for t, n in sorted(counts.items()))})")
        session.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from .calibration.fit import FitError
    from .calibration.samples import SampleError

    try:
        return run_collect(args) if args.command == "collect" else run_fit(args)
    except (Refused, FitError, SampleError, FileExistsError) as exc:
        print(f"calibrate {args.command}: {exc}".splitlines()[0], file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
