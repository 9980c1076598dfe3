"""A simulated motion-capture system on the plant's tips, and the names of the tip topics (pure).

A lab measures the tip of a soft arm with motion capture (a marker on the tip, a tracker pose
on ROS 2). The simulation gives the same: every ``1 / rate`` it takes the plant's true tips,
adds white position noise of ``noise_std`` (m, per axis) and hands each measurement out
``latency`` (s) later, stamped with the time the tip was there. The tips are measured in the
scene's base frame, or (``frame``, ``frame_id``) in a motion-capture system's own frame, shifted
and turned from the base as an unregistered tracker's is (``calibrate fit --register``). Orientations are not noised
(what is judged is the tip position). Deterministic for a seed.

The caller's clock drives it (:meth:`SimulatedMotionCapture.sample_due`, ``add``, ``release``): a
measurement is released at the first call at or after its stamp + latency, so the latency a
subscriber sees is ``latency`` plus up to one call period (the driver calls at twice the rate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .errors import ModelError

__all__ = ["SimulatedMotionCapture", "TipMeasurement", "model_error_topic", "mocap_frame", "rigid_transform",
           "tip_topic"]

TIP_TOPIC = "tip_pose_measured"
MODEL_ERROR_TOPIC = "model_error"


def _chain_topic(base: str, chain_names, chain: str) -> str:
    names = list(chain_names)
    if chain not in names:
        raise ModelError(f"unknown chain {chain!r}; the scene has {names}")
    return base if len(names) == 1 else f"{base}/{chain}"


def tip_topic(chain_names, chain: str) -> str:
    """The measured tip's topic of a chain: ``tip_pose_measured`` for a scene with one chain,
    ``tip_pose_measured/<chain>`` with several (relative to the stack's namespace)."""
    return _chain_topic(TIP_TOPIC, chain_names, chain)


def model_error_topic(chain_names, chain: str) -> str:
    """``model_error`` (one chain) or ``model_error/<chain>`` (several)."""
    return _chain_topic(MODEL_ERROR_TOPIC, chain_names, chain)


@dataclass(frozen=True)
class TipMeasurement:
    """One measured tip pose, in the scene's base frame."""

    stamp: float                                     # s, when the tip was there (the plant's time)
    chain: str
    position: tuple[float, float, float]             # m, true position plus noise
    orientation: tuple[float, float, float, float]   # quaternion x, y, z, w (true)


def _check(name: str, value: float, low: float, high: float, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or \
            not low <= value <= high:
        raise ModelError(f"{name} must be a finite number in [{low:g}, {high:g}] {unit}, got {value!r}")
    return float(value)


def rigid_transform(name: str, value) -> np.ndarray:
    """A finite (4, 4) rigid transform (rotation orthonormal with det +1, last row 0 0 0 1), as float."""
    T = np.asarray(value, dtype=float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ModelError(f"{name} must be a finite (4, 4) transform")
    R = T[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-9 or np.linalg.det(R) <= 0 or \
            np.abs(T[3] - [0.0, 0.0, 0.0, 1.0]).max() > 0:
        raise ModelError(f"{name} must be a rigid transform (orthonormal rotation with det +1, last row 0 0 0 1)")
    return T.copy()


def mocap_frame(offset, yaw: float) -> np.ndarray:
    """(4, 4): the mocap frame of a base frame whose origin is at ``offset`` (m, in the mocap frame) and
    which is turned ``yaw`` (rad) about the mocap frame's z: p_mocap = Rz(yaw) p_base + offset."""
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = np.asarray(offset, dtype=float)
    return T


class SimulatedMotionCapture:
    """Samples tips at ``rate`` (Hz), adds ``noise_std`` (m) of position noise per axis and
    releases each sample ``latency`` (s) after its stamp. ``noise_std`` and ``latency`` can be
    changed at any time (live parameters)."""

    def __init__(self, rate: float = 100.0, noise_std: float = 2e-4, latency: float = 0.01,
                 seed: int | tuple[int, ...] = 0, frame=None, frame_id: str = ""):
        self.rate = _check("rate", rate, 1e-3, 1e4, "Hz")
        self.noise_std = noise_std
        self.latency = latency
        self.frame = frame
        self.frame_id = frame_id
        self._rng = np.random.default_rng(seed)
        self._next_sample: float | None = None
        self._queue: list[TipMeasurement] = []

    @property
    def noise_std(self) -> float:
        return self._noise_std

    @noise_std.setter
    def noise_std(self, value: float) -> None:
        self._noise_std = _check("noise_std", value, 0.0, 1.0, "m")

    @property
    def latency(self) -> float:
        return self._latency

    @latency.setter
    def latency(self, value: float) -> None:
        self._latency = _check("latency", value, 0.0, 10.0, "s")

    @property
    def frame(self) -> np.ndarray:
        """(4, 4): the transform from the scene's base frame to the frame the tips are measured in (a
        motion-capture system's own world frame; identity: the base frame)."""
        return self._frame.copy()

    @frame.setter
    def frame(self, value) -> None:
        self._frame = rigid_transform("frame", np.eye(4) if value is None else value)

    @property
    def frame_id(self) -> str:
        """The measurements' frame_id ('': the scene's)."""
        return self._frame_id

    @frame_id.setter
    def frame_id(self, value: str) -> None:
        if not isinstance(value, str):
            raise ModelError(f"frame_id must be a string, got {value!r}")
        self._frame_id = value

    @property
    def period(self) -> float:
        """s between samples."""
        return 1.0 / self.rate

    @property
    def pending(self) -> int:
        """Samples taken and not released yet."""
        return len(self._queue)

    def sample_due(self, now: float) -> bool:
        """Whether a sample is due at ``now`` (s); True moves the schedule on by one period (a
        caller that fell behind by more than a period restarts it from now, no burst of samples).
        A call up to a quarter period early counts: a caller at twice the rate with timer jitter
        (or rounding of its clock) would otherwise skip every other due sample."""
        if self._next_sample is not None and now < self._next_sample - 0.25 * self.period:
            return False
        if self._next_sample is None or now - self._next_sample > self.period:
            self._next_sample = now
        self._next_sample += self.period
        return True

    def add(self, stamp: float, tips: Mapping[str, np.ndarray]) -> None:
        """Measure the true tips (chain name -> (4, 4) transform, m) as they are at ``stamp`` (s)."""
        self._queue.extend(self._measure(stamp, tips))

    def release(self, now: float) -> list[TipMeasurement]:
        """The measurements whose stamp + latency is at or before ``now`` (s), oldest first."""
        due = [m for m in self._queue if m.stamp + self.latency <= now]
        if due:
            self._queue = [m for m in self._queue if m.stamp + self.latency > now]
        return due

    def _measure(self, stamp: float, tips: Mapping[str, np.ndarray]) -> list[TipMeasurement]:
        from .frames import quaternion_from_matrix

        out = []
        for chain in sorted(tips):      # a fixed order of noise draws per sample (deterministic)
            tip = np.asarray(tips[chain], dtype=float)
            if tip.shape != (4, 4) or not np.isfinite(tip).all():
                raise ModelError(f"the tip of chain {chain!r} must be a finite (4, 4) transform")
            tip = self._frame @ tip
            noise = self._rng.normal(0.0, self.noise_std, 3) if self.noise_std > 0 else np.zeros(3)
            position = tuple(float(v) for v in tip[:3, 3] + noise)
            orientation = tuple(float(v) for v in quaternion_from_matrix(tip))
            out.append(TipMeasurement(stamp=stamp, chain=chain, position=position, orientation=orientation))
        return out
