"""The RViz config and the Foxglove layout for a stack in any namespace.

The installed ``config/jam.rviz`` and ``config/foxglove_layout.json`` name the topics of the
default namespace ``/jam``; a stack started with ``namespace:=/left_arm`` publishes them under
``/left_arm``. ``for_namespace`` rewrites each topic name (the ``/jam/`` prefix of a topic, nothing
else) so the display shows that stack; ``display_config`` writes the result for a user:

    ros2 run jam_controller display_config rviz --namespace /left_arm --out left_arm.rviz
    rviz2 -d left_arm.rviz

The launch file writes one the same way when started with ``rviz:=true``.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from .scene_files import share_directory

__all__ = ["DEFAULT_NAMESPACE", "FILES", "NamespaceError", "for_namespace", "installed_config", "main",
           "normal_namespace"]

DEFAULT_NAMESPACE = "/jam"
FILES = {"rviz": "jam.rviz", "foxglove": "foxglove_layout.json"}
_NAME = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")
# the default namespace at the start of a topic name: "/jam/<name>" (not "/jam_controller", not ".../jam/")
_TOPIC = re.compile(r"(?<![A-Za-z0-9_/.])/jam(?=/[a-z_])")


class NamespaceError(ValueError):
    pass


def normal_namespace(namespace: str) -> str:
    """``namespace`` as ROS names it (leading slash, no trailing one), or NamespaceError."""
    ns = "/" + namespace.strip().strip("/")
    if ns != "/" and not _NAME.match(ns):
        raise NamespaceError(f"namespace {namespace!r} is not a ROS namespace (letters, digits and _ between "
                             f"slashes, not starting with a digit)")
    return ns


def for_namespace(text: str, namespace: str) -> str:
    """``text`` (an installed display config) with every ``/jam/<topic>`` moved to ``<namespace>/<topic>``."""
    ns = normal_namespace(namespace)
    return _TOPIC.sub("" if ns == "/" else ns, text)


def installed_config(kind: str) -> str:
    if kind not in FILES:
        raise NamespaceError(f"unknown display config {kind!r}: use {' or '.join(FILES)}")
    return (share_directory() / "config" / FILES[kind]).read_text()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="display_config", description=__doc__.splitlines()[0])
    parser.add_argument("kind", choices=sorted(FILES), help="rviz (jam.rviz) or foxglove (foxglove_layout.json)")
    parser.add_argument("--namespace", default=DEFAULT_NAMESPACE, help="the stack's namespace (default /jam)")
    parser.add_argument("--out", default=None, help="file to write (default: standard output)")
    args = parser.parse_args(argv)
    try:
        text = for_namespace(installed_config(args.kind), args.namespace)
    except NamespaceError as exc:
        print(f"display_config: {exc}", file=sys.stderr)
        return 2
    if args.out:
        Path(args.out).write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
