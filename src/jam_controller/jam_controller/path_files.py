"""Path files: tip waypoints ``x y z [t]`` (m, m, m, s) from CSV or YAML, for path planning.

CSV (``.csv``, ``.txt``): one waypoint a line, values separated by commas or white space;
``#`` starts a comment; a first line that is not numbers is a header and skipped.  YAML
(``.yaml``, ``.yml``): a list of ``[x, y, z]`` or ``[x, y, z, t]``, or a mapping with that list
under ``waypoints``.  Every waypoint has 3 values or every one has 4 (then the last is its time,
s, relative to the first).  Returns what :func:`jam_controller.solver.path_plan.plan_path` takes;
anything else raises ``PathInvalid`` (a ValueError) with the line or item at fault.  Pure: no ROS.
"""

from __future__ import annotations

import os
import re

import numpy as np
import yaml

from .solver.path_plan import PathInvalid, check_waypoints

__all__ = ["read_path", "parse_csv", "parse_yaml"]

_SPLIT = re.compile(r"[,\s]+")


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads exponents without a dot (``1e-3``) as floats, as YAML 1.2 does
    (PyYAML's YAML 1.1 rules make them strings)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"), list("-+0123456789"))


def _rows_to_path(rows: list, where: list):
    widths = {len(r) for r in rows}
    if not rows:
        raise PathInvalid("the path file holds no waypoint")
    if not widths <= {3, 4} or len(widths) != 1:
        bad = next(k for k, r in enumerate(rows) if len(r) != len(rows[0]) or len(r) not in (3, 4))
        raise PathInvalid(f"{where[bad]}: {len(rows[bad])} values; every waypoint needs x y z (m) or x y z t "
                          f"(m, s), all alike")
    arr = np.array(rows, dtype=float)
    times = arr[:, 3] if arr.shape[1] == 4 else None
    return check_waypoints(arr[:, :3], times)


def parse_csv(text: str):
    """(positions (N, 3) m, times (N,) s or None) from CSV text."""
    rows, where = [], []
    first = True
    for n, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        try:
            rows.append([float(f) for f in _SPLIT.split(body) if f])
            where.append(f"line {n}")
        except ValueError:
            if not first:
                raise PathInvalid(f"line {n}: {body!r} is not numbers (x y z [t])") from None
        first = False
    return _rows_to_path(rows, where)


def parse_yaml(text: str):
    """(positions (N, 3) m, times (N,) s or None) from YAML text."""
    try:
        doc = yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise PathInvalid(f"not YAML: {exc}") from None
    if isinstance(doc, dict):
        if "waypoints" not in doc:
            raise PathInvalid(f"a YAML mapping needs the key 'waypoints', got {sorted(map(str, doc))}")
        doc = doc["waypoints"]
    if not isinstance(doc, list):
        raise PathInvalid("YAML must be a list of [x, y, z] or [x, y, z, t], or a mapping with 'waypoints'")
    rows = []
    for k, item in enumerate(doc):
        if not isinstance(item, list) or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in item):
            raise PathInvalid(f"waypoint {k}: {item!r} is not a list of numbers (x y z [t])")
        rows.append([float(v) for v in item])
    return _rows_to_path(rows, [f"waypoint {k}" for k in range(len(rows))])


def read_path(path: str | os.PathLike):
    """Read a path file (by its extension: .csv/.txt or .yaml/.yml)."""
    name = os.fspath(path)
    ext = os.path.splitext(name)[1].lower()
    if ext not in (".csv", ".txt", ".yaml", ".yml"):
        raise PathInvalid(f"{name!r}: a path file ends in .csv, .txt, .yaml or .yml")
    try:
        with open(name, encoding="utf-8") as f:
            text = f.read()
    except OSError as exc:
        raise PathInvalid(f"cannot read {name!r}: {exc.strerror}") from None
    return parse_yaml(text) if ext in (".yaml", ".yml") else parse_csv(text)
