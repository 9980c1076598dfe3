"""board_conformance: the protocol's conformance checks against a valve board on a serial port.

    ros2 run jam_controller board_conformance --port /dev/ttyACM0 [--out report.md]

Runs every check of docs/valve-board-protocol.md ("Conformance") host-side and prints a pass/fail
table (Markdown) a lab can attach to a firmware release; exit code 0 only when no check failed,
1 when one did, 2 when the port cannot be opened. No ROS: nothing else may use the port meanwhile
(stop the valve driver first). The board's outputs are commanded (up to 60 % of its safe maximum,
the middle of its vacuum range): run it on a bench with the actuator free to vent.
"""

from __future__ import annotations

import argparse
import sys
import time

from .boards import protocol as p
from .boards.conformance import Line, SerialPort, run_checks, table

__all__ = ["main"]


def parse(argv) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="board_conformance", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="The checks, their criteria and what each failure means: "
                                            "docs/valve-board-protocol.md, section Conformance.")
    parser.add_argument("--port", required=True, help="serial device of the board (e.g. /dev/ttyACM0, a virtual "
                                                      "board's link)")
    parser.add_argument("--baud", type=int, default=921600, help="bit/s, UART speed (ignored by USB CDC and ptys; "
                                                                 "default 921600)")
    parser.add_argument("--seconds", type=float, default=1.0, help="s, how long each state rate is measured "
                                                                   "(default 1)")
    parser.add_argument("--out", help="also write the table to this file (Markdown)")
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse(sys.argv[1:] if argv is None else argv)
    if not 0.2 <= args.seconds <= 60:
        print(f"board_conformance: --seconds {args.seconds:g} outside [0.2, 60] s", file=sys.stderr)
        return 2
    try:
        port = SerialPort(args.port, args.baud)
    except Exception as exc:         # pyserial's errors, a missing device, a bad baud rate
        print(f"board_conformance: cannot open {args.port}: {exc}".splitlines()[0], file=sys.stderr)
        return 2
    try:
        results = run_checks(Line(port), seconds=args.seconds)
    except OSError as exc:
        print(f"board_conformance: the link to {args.port} failed during the checks: {exc}", file=sys.stderr)
        return 1
    finally:
        port.close()
    header = (f"Valve board protocol conformance (host speaks versions {', '.join(map(str, p.VERSIONS))}): "
              f"{args.port}, {time.strftime('%Y-%m-%d %H:%M:%S %Z')}")
    text = table(results, header)
    print(text)
    if args.out:
        with open(args.out, "w") as out:
            out.write(text + "\n")
    return 1 if any(r.outcome == "fail" for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
