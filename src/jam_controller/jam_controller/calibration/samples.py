"""Calibration samples: a measured tip with the pressures it was measured at (pure: no rclpy).

A :class:`Sample` is one settled pose of the actuator: every fiber's and chamber's pressure and
one chain's measured tip (the mean of the measurements of that pose). They come from

- a bag (rosbag2, MCAP, as ``calibrate collect`` and the recorder write it): every measured tip
  (``tip_pose_measured[/<chain>]``) is paired with the measured ``valve_state`` at its stamp (the
  newest state stamped at or before it, after taking off a known or fitted latency). A *hold* is
  a run of states with the same valve command (fiber valves, chamber setpoints, not vented);
  its tips count from ``settle`` seconds after it began, while the chambers are within
  ``pressure_band`` of their setpoints and every fiber is jammed exactly when its valve is open.
  Each hold's tips and paired pressures are averaged into one sample;
- a CSV file, one sample per row (columns: :data:`CSV_COLUMNS`, README "Calibrate your actuator").

Anything that cannot be read is a :class:`SampleError` whose message is one line that names the
file (and the line), never another exception.
"""

from __future__ import annotations

import bisect
import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from jam_model.motion_capture import tip_topic
from jam_model.scene import Scene

__all__ = ["CSV_COLUMNS", "Hold", "Sample", "SampleError", "StateRecord", "TipRecord", "read_bag", "read_csv",
           "samples_from_stream", "settled"]

#: Columns of a calibration CSV: name -> meaning (SI units). ``pressure.<chamber>`` is one column per chamber.
CSV_COLUMNS = {
    "pattern": "the jammed fibers, '+'-separated (seg0/f0+seg1/f1); empty: none jammed (free extension)",
    "vacuum": "Pa gauge (negative), the vacuum of every jammed fiber; 0 when none is jammed",
    "pressure.<chamber>": "Pa gauge, the chamber's measured pressure (one column per chamber of the scene)",
    "x": "m, measured tip position", "y": "m", "z": "m",
    "chain": "optional: the chain whose tip was measured (required when the scene has several)",
    "std": "optional: m, standard deviation of one coordinate of the measured tip (default: unknown)",
}


class SampleError(ValueError):
    """Data a calibration cannot use; the message is one line saying where and why."""


@dataclass(frozen=True)
class Sample:
    """One settled pose: the measured pressures and one chain's measured tip."""

    chain: str
    fiber_pressure: Mapping[str, float]     # Pa gauge, every fiber of the scene (negative: vacuum)
    chamber_pressure: Mapping[str, float]   # Pa gauge, every chamber of the scene
    tip: tuple[float, float, float]         # m, the measured tip (mean), in the tip frame
    tip_std: float = math.nan               # m, standard deviation of one coordinate of ``tip`` (nan: unknown)
    chamber_std: Mapping[str, float] = field(default_factory=dict)   # Pa, standard deviation of each mean
                                            # chamber pressure (the sensors' noise averaged; absent: none)
    count: int = 1                          # measurements averaged into ``tip``
    stamp: float = math.nan                 # s, the first measurement's stamp
    frame_id: str = ""                      # frame of the tip ('': the scene's base frame)
    source: str = ""                        # where it came from, for people (file, hold, line)


@dataclass(frozen=True)
class StateRecord:
    """The fields of one ValveState a calibration reads."""

    stamp: float                            # s
    fiber_names: tuple[str, ...]
    fiber_open: tuple[bool, ...]
    fiber_pressure: tuple[float, ...]       # Pa gauge
    chamber_names: tuple[str, ...]
    chamber_setpoint: tuple[float, ...]     # Pa gauge
    chamber_pressure: tuple[float, ...]     # Pa gauge
    vented: bool = False

    @classmethod
    def from_message(cls, m) -> "StateRecord":
        """From a jam_interfaces/ValveState (an rclpy or a rosbags message)."""
        return cls(_seconds(m.header.stamp), tuple(m.fiber_names), tuple(bool(v) for v in m.fiber_valve_open),
                   tuple(float(v) for v in m.fiber_pressure), tuple(m.chamber_names),
                   tuple(float(v) for v in m.chamber_setpoint), tuple(float(v) for v in m.chamber_pressure),
                   bool(m.vented))

    @property
    def command(self) -> tuple:
        """What the board was told: a change of it starts a new hold."""
        return (self.vented, self.fiber_names, self.fiber_open, self.chamber_names,
                tuple(round(p, 3) for p in self.chamber_setpoint))


@dataclass(frozen=True)
class TipRecord:
    stamp: float                            # s, when the tip was there (as stamped)
    chain: str
    position: tuple[float, float, float]    # m
    frame_id: str = ""


@dataclass
class Hold:
    """A run of states with one command, and the tips paired with its settled states."""

    start: float                            # s, stamp of its first state
    states: list = field(default_factory=list)
    tips: dict = field(default_factory=dict)    # chain -> [(TipRecord, StateRecord)]


def _finite(values) -> bool:
    return all(math.isfinite(float(v)) for v in values)


def settled(scene: Scene, state: StateRecord, band: float) -> bool:
    """Whether a state is settled: not vented, every chamber within ``band`` Pa of its setpoint, every
    fiber jammed (its vacuum beyond the scene's jam_threshold) exactly when its valve is open."""
    if state.vented or not _finite(state.chamber_pressure) or not _finite(state.fiber_pressure):
        return False
    if any(abs(p - s) > band for p, s in zip(state.chamber_pressure, state.chamber_setpoint)):
        return False
    return all((-p > scene.jam_threshold) == bool(o) for p, o in zip(state.fiber_pressure, state.fiber_open))


def samples_from_stream(scene: Scene, states: Sequence[StateRecord], tips: Sequence[TipRecord], *,
                        latency: float = 0.0, settle: float = 0.3, pressure_band: float = 300.0,
                        max_gap: float = 0.1, min_count: int = 5, source: str = "") -> list[Sample]:
    """Samples from a stream of states and measured tips (module docstring): each tip stamped
    ``t`` pairs with the newest state stamped at or before ``t - latency`` (s), at most ``max_gap``
    s before; a hold's tips count from ``settle`` s after its first state, while it is settled
    (chambers within ``pressure_band`` Pa of their setpoints, fibers jammed as their valves say);
    holds with fewer than ``min_count`` such tips of a chain give no sample of it."""
    states = sorted(states, key=lambda s: s.stamp)
    if not states:
        raise SampleError(f"{source or 'the data'}: no valve_state")
    holds: list[Hold] = []
    index_hold: list[int] = []
    for state in states:
        if not holds or state.command != holds[-1].states[-1].command:
            holds.append(Hold(start=state.stamp))
        holds[-1].states.append(state)
        index_hold.append(len(holds) - 1)
    stamps = [s.stamp for s in states]
    for tip in tips:
        t = tip.stamp - latency
        i = bisect.bisect_right(stamps, t) - 1
        if i < 0 or t - stamps[i] > max_gap or not _finite(tip.position):
            continue
        hold = holds[index_hold[i]]
        if t - hold.start < settle or not settled(scene, states[i], pressure_band):
            continue
        hold.tips.setdefault(tip.chain, []).append((tip, states[i]))
    out = []
    for k, hold in enumerate(holds):
        for chain, pairs in sorted(hold.tips.items()):
            if len(pairs) < min_count:
                continue
            positions = np.array([p.position for p, _ in pairs], dtype=float)
            fibers = np.mean([s.fiber_pressure for _, s in pairs], axis=0)
            chamber_values = np.array([s.chamber_pressure for _, s in pairs], dtype=float)
            chambers = chamber_values.mean(axis=0)
            chamber_std = chamber_values.std(axis=0, ddof=1) / math.sqrt(len(pairs))
            first = pairs[0][1]
            std = float(np.sqrt(np.mean(positions.var(axis=0, ddof=1)) / len(pairs)))
            out.append(Sample(chain=chain, fiber_pressure=dict(zip(first.fiber_names, map(float, fibers))),
                              chamber_pressure=dict(zip(first.chamber_names, map(float, chambers))),
                              tip=tuple(float(v) for v in positions.mean(axis=0)), tip_std=std,
                              chamber_std=dict(zip(first.chamber_names, map(float, chamber_std))),
                              count=len(pairs), stamp=pairs[0][0].stamp, frame_id=pairs[0][0].frame_id,
                              source=f"{source} hold {k} at {hold.start:.3f} s".strip()))
    return out


# ------------------------------------------------------------------ bags
def _seconds(stamp) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def _chain_of_topic(scene: Scene, topic: str) -> str | None:
    chains = [c.name for c in scene.chains]
    for chain in chains:
        name = tip_topic(chains, chain)
        if topic == name or topic.endswith("/" + name):
            return chain
    return None


def read_bag(path: str | Path, scene: Scene) -> tuple[list[StateRecord], list[TipRecord], str | None]:
    """(states, measured tips, the scene text kept in the bag or None) of a rosbag2 bag (MCAP, as
    the recorder writes it). Raises SampleError when the bag cannot be read, has no valve_state
    or no tip measurement of the scene's chains."""
    path = Path(path)
    if not (path / "metadata.yaml").is_file():
        raise SampleError(f"bag {str(path)!r}: not a rosbag2 bag folder (no metadata.yaml)")
    try:
        import yaml
        from rosbags.highlevel import AnyReader

        metadata = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8")) or {}
        custom = (metadata.get("rosbag2_bagfile_information") or {}).get("custom_data") or {}
        states: list[StateRecord] = []
        tips: list[TipRecord] = []
        topics: set[str] = set()
        with AnyReader([path]) as reader:
            for connection, _, raw in reader.messages():
                topics.add(connection.topic)
                leaf = connection.topic.rsplit("/", 1)[-1]
                if leaf == "valve_state":
                    states.append(StateRecord.from_message(reader.deserialize(raw, connection.msgtype)))
                    continue
                chain = _chain_of_topic(scene, connection.topic)
                if chain is not None and connection.msgtype == "geometry_msgs/msg/PoseStamped":
                    m = reader.deserialize(raw, connection.msgtype)
                    p = m.pose.position
                    tips.append(TipRecord(_seconds(m.header.stamp), chain, (float(p.x), float(p.y), float(p.z)),
                                          str(m.header.frame_id)))
    except SampleError:
        raise
    except Exception as exc:    # rosbags raises its own types for a damaged bag
        raise SampleError(f"bag {str(path)!r} cannot be read: {type(exc).__name__}: {exc}".splitlines()[0]) from None
    chains = [c.name for c in scene.chains]
    if not tips:
        expected = ", ".join(tip_topic(chains, c) for c in chains)
        raise SampleError(f"bag {str(path)!r} has no tip measurements ({expected}); its topics: "
                          f"{', '.join(sorted(topics)) or 'none'}")
    if not states:
        raise SampleError(f"bag {str(path)!r} has no valve_state; its topics: {', '.join(sorted(topics))}")
    return states, tips, custom.get("scene")


# ------------------------------------------------------------------ CSV
def _number(text: str, column: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise SampleError(f"{where}: column {column!r} must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise SampleError(f"{where}: column {column!r} is {text.strip()!r}, not a finite number")
    return value


def _csv_header(header: list[str], scene: Scene, where: str) -> list[str]:
    names = [h.strip() for h in header]
    required = ["pattern", "vacuum", *(f"pressure.{c}" for c in scene.chamber_names), "x", "y", "z"]
    if len(scene.chains) > 1:
        required.append("chain")
    allowed = set(required) | {"chain", "std"}
    missing = [c for c in required if c not in names]
    if missing:
        raise SampleError(f"{where}: missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                          f"(the columns are {', '.join(required)}[, chain][, std])")
    unknown = [c for c in names if c not in allowed]
    if unknown:
        raise SampleError(f"{where}: unknown column {unknown[0]!r} (the columns are {', '.join(required)}"
                          f"[, chain][, std])")
    if len(set(names)) != len(names):
        raise SampleError(f"{where}: a column is named twice: {names}")
    return names


def _csv_row(values: dict, scene: Scene, where: str) -> Sample:
    chains = [c.name for c in scene.chains]
    chain = values.get("chain", "").strip() or (chains[0] if len(chains) == 1 else "")
    if chain not in chains:
        raise SampleError(f"{where}: chain {chain!r} is not one of the scene's {chains}")
    vacuum = _number(values["vacuum"], "vacuum", where)
    pattern = [f for f in values["pattern"].replace("+", " ").split()]
    for name in pattern:
        if name not in scene.fiber_names:
            raise SampleError(f"{where}: fiber {name!r} in the pattern is not one of the scene's "
                              f"{list(scene.fiber_names)}")
    if len(set(pattern)) != len(pattern):
        raise SampleError(f"{where}: the pattern names a fiber twice: {values['pattern']!r}")
    if pattern and not -vacuum > scene.jam_threshold:
        raise SampleError(f"{where}: vacuum {vacuum:g} Pa does not jam the fibers of the pattern (a jammed fiber "
                          f"needs more than jam_threshold = {scene.jam_threshold:g} Pa of vacuum: vacuum < "
                          f"{-scene.jam_threshold:g})")
    chambers = {c: _number(values[f"pressure.{c}"], f"pressure.{c}", where) for c in scene.chamber_names}
    tip = tuple(_number(values[a], a, where) for a in "xyz")
    std = math.nan
    if values.get("std", "").strip():
        std = _number(values["std"], "std", where)
        if std < 0:
            raise SampleError(f"{where}: column 'std' must be >= 0 m, got {std:g}")
    fibers = {f: (vacuum if f in pattern else 0.0) for f in scene.fiber_names}
    return Sample(chain=chain, fiber_pressure=fibers, chamber_pressure=chambers, tip=tip, tip_std=std,
                  source=where)


def read_csv(path: str | Path, scene: Scene) -> list[Sample]:
    """Samples from a CSV file, one per row (:data:`CSV_COLUMNS`; lines starting with '#' are
    comments). Raises SampleError on the first problem, naming the line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SampleError(f"CSV {str(path)!r} cannot be read: {exc}".splitlines()[0]) from None
    return parse_csv(text, scene, str(path))


def parse_csv(text: str, scene: Scene, name: str = "CSV") -> list[Sample]:
    """:func:`read_csv` on the file's text."""
    if "\x00" in text:
        raise SampleError(f"{name}: not a text file (NUL byte)")
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    header: list[str] | None = None
    out: list[Sample] = []
    try:
        for row in reader:
            where = f"{name}:{reader.line_num}"
            if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
                continue
            if header is None:
                header = _csv_header(row, scene, where)
                continue
            if len(row) != len(header):
                raise SampleError(f"{where}: {len(row)} fields, the header has {len(header)}")
            out.append(_csv_row(dict(zip(header, row)), scene, where))
    except csv.Error as exc:
        raise SampleError(f"{name}:{reader.line_num}: {exc}") from None
    if header is None:
        raise SampleError(f"{name}: no header row (the columns are {', '.join(CSV_COLUMNS)})")
    if not out:
        raise SampleError(f"{name}: no sample rows after the header")
    return out
