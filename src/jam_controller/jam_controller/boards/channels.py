"""Scene channel names <-> hardware channel names, and per-sensor calibration (pure).

Parameter file (the driver's section, e.g. ``config/boards/serial-example.yaml``)::

    channels.scene: [seg0/f0, seg0/f1, seg0]     # scene names ...
    channels.board: [V3, V4, P0]                  # ... and the board's names for them
    calibration.sensors: [seg0, seg0/f1]          # scene names (or 'reservoir')
    calibration.gain: [1.02, 0.98]                # 1; measured = gain * reported + offset
    calibration.offset: [-35.0, 12.0]             # Pa

Channels not listed keep their scene name on the board; sensors not listed are used as reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

__all__ = ["Calibration", "ChannelMap", "SUPPLY_SENSOR", "declare_channel_parameters"]

SUPPLY_SENSOR = "reservoir"   # the calibration name of the vacuum reservoir sensor


class ChannelError(ValueError):
    pass


@dataclass(frozen=True)
class ChannelMap:
    """scene name -> board name (identity where not listed)."""

    to_board_names: Mapping[str, str] = field(default_factory=dict)

    @classmethod
    def build(cls, scene_names: Sequence[str], scene: Sequence[str], board: Sequence[str]) -> "ChannelMap":
        if len(scene) != len(board):
            raise ChannelError(f"channels.scene has {len(scene)} names but channels.board has {len(board)}")
        unknown = [n for n in scene if n not in scene_names]
        if unknown:
            raise ChannelError(f"channels.scene names {unknown} the scene does not have (it has {list(scene_names)})")
        if len(set(scene)) != len(scene):
            raise ChannelError("channels.scene lists a name twice")
        mapping = {n: n for n in scene_names}
        mapping.update(zip(scene, board))
        if len(set(mapping.values())) != len(mapping):
            raise ChannelError(f"two scene channels map to one board channel: {mapping}")
        return cls(mapping)

    def board_name(self, scene_name: str) -> str:
        return self.to_board_names.get(scene_name, scene_name)


@dataclass(frozen=True)
class Calibration:
    """measured (Pa) = gain (1) * reported (Pa) + offset (Pa), per scene sensor name."""

    gains: Mapping[str, float] = field(default_factory=dict)
    offsets: Mapping[str, float] = field(default_factory=dict)

    @classmethod
    def build(cls, known: Sequence[str], sensors: Sequence[str], gain: Sequence[float],
              offset: Sequence[float]) -> "Calibration":
        if not len(sensors) == len(gain) == len(offset):
            raise ChannelError(f"calibration.sensors, .gain and .offset must have equal lengths, got "
                               f"{len(sensors)}, {len(gain)}, {len(offset)}")
        unknown = [n for n in sensors if n not in known]
        if unknown:
            raise ChannelError(f"calibration.sensors names {unknown}; known sensors: {list(known)}")
        for name, g, o in zip(sensors, gain, offset):
            if not (math.isfinite(g) and math.isfinite(o) and 0.1 <= g <= 10.0 and abs(o) <= 1e5):
                raise ChannelError(f"calibration of {name!r}: gain {g} must be in [0.1, 10], offset {o} Pa "
                                   f"within +-1e5 Pa")
        return cls(dict(zip(sensors, map(float, gain))), dict(zip(sensors, map(float, offset))))

    def __call__(self, name: str, reported: float) -> float:
        return self.gains.get(name, 1.0) * reported + self.offsets.get(name, 0.0)


def declare_channel_parameters(node, scene_names: Sequence[str]) -> tuple[ChannelMap, Calibration]:
    """Declare channels.* and calibration.* (read-only) on a node; ConfigurationError with the reason."""
    from rclpy.parameter import Parameter
    from rcl_interfaces.msg import ParameterDescriptor

    from jam_model.node_tools import ConfigurationError

    def array(name, kind, description):
        try:
            value = node.declare_parameter(name, kind, ParameterDescriptor(description=description,
                                                                           read_only=True)).value
        except Exception as exc:
            raise ConfigurationError(f"parameter {name!r}: {exc}".splitlines()[0]) from exc
        return list(value) if value is not None else []

    scene = array("channels.scene", Parameter.Type.STRING_ARRAY, "scene channel names with another name on the board")
    board = array("channels.board", Parameter.Type.STRING_ARRAY, "the board's names for channels.scene, same order")
    sensors = array("calibration.sensors", Parameter.Type.STRING_ARRAY,
                    f"scene sensor names (or '{SUPPLY_SENSOR}') with a calibration")
    gain = array("calibration.gain", Parameter.Type.DOUBLE_ARRAY,
                 "1; measured = gain * reported + offset, in [0.1, 10]")
    offset = array("calibration.offset", Parameter.Type.DOUBLE_ARRAY, "Pa; measured = gain * reported + offset")
    try:
        return (ChannelMap.build(scene_names, scene, board),
                Calibration.build([*scene_names, SUPPLY_SENSOR], sensors, gain, offset))
    except ChannelError as exc:
        raise ConfigurationError(str(exc)) from exc
