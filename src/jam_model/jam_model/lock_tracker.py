"""Which fibers are locked, since when and at which stretch, from a stream of states (pure).

A fiber locks when it jams (its vacuum passes the scene's ``jam_threshold``) at the length it has
at that instant: its lock stretch, that length over the rest length (docs/model.md, "Lock
lengths"). Unjamming (the vacuum released below the threshold) clears the lock; the next jam
takes the length of that moment. :class:`LockState` is an immutable record of that history: the
model node and the simulated actuator each keep one, advance it with every state they accept and
read the lock stretches the segment model needs from it.

Where the stream starts with fibers already jammed (a model started mid-hold, a restarted
stream), their lock stretch was never seen: they are marked ``assumed`` and take an assumed
stretch (1, the paper's: jammed at rest, unless the caller knows better).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping, Sequence

import numpy as np
from .channels import fiber_channel

__all__ = ["LOCK_LENGTHS", "FiberLock", "LockState", "follow_state", "lock_arrays"]

#: How the lock lengths are known: ``rest`` (every jammed fiber locked at its rest length, the
#: paper's assumption) or ``tracked`` (each fiber's length when it jammed, from the state history).
LOCK_LENGTHS = ("rest", "tracked")


@dataclass(frozen=True)
class FiberLock:
    stretch: float      # 1, the fiber's length when it jammed over its rest length
    assumed: bool       # True: already jammed when the stream started; the stretch is assumed, not seen
    since: float        # s, time of the state in which it was first seen jammed (nan when assumed)


class LockState:
    """The locks after the states seen so far (immutable: :meth:`advance` returns a new one)."""

    __slots__ = ("_jammed", "_locks")

    def __init__(self, jammed: Mapping[str, bool] | None = None, locks: Mapping[str, FiberLock] | None = None):
        self._jammed = None if jammed is None else MappingProxyType(dict(jammed))
        self._locks = MappingProxyType(dict(locks or {}))

    @property
    def started(self) -> bool:
        """Whether a state has been seen (before: every jammed fiber of the next one is assumed)."""
        return self._jammed is not None

    @property
    def locks(self) -> Mapping[str, FiberLock]:
        """Jammed fiber name -> its lock."""
        return self._locks

    @property
    def assumed(self) -> tuple[str, ...]:
        """The locked fibers whose lock stretch is assumed (sorted)."""
        return tuple(sorted(n for n, lk in self._locks.items() if lk.assumed))

    def newly_jammed(self, jammed: Mapping[str, bool]) -> tuple[str, ...]:
        """Fibers jammed in ``jammed`` that were free in the last state seen (none before the first:
        those are assumed), in the order of ``jammed``."""
        if self._jammed is None:
            return ()
        return tuple(n for n, j in jammed.items() if j and not self._jammed.get(n, False))

    def advance(self, jammed: Mapping[str, bool], stretches: Mapping[str, float], time: float,
                assumed_stretch: float | Mapping[str, float] = 1.0) -> "LockState":
        """The locks after a state with pattern ``jammed`` (fiber name -> jammed) at ``time`` (s).

        ``stretches``: the stretch at which each of :meth:`newly_jammed` locks (its length at this
        instant over the rest length). Fibers that are free now lose their lock. Before the first
        state every jammed fiber is assumed locked at ``assumed_stretch`` (one value, or per fiber
        with 1 for the ones not named). Raises ValueError for a missing or non-positive stretch.
        """
        locks = {}
        if self._jammed is None:
            for name, on in jammed.items():
                if on:
                    value = assumed_stretch.get(name, 1.0) if isinstance(assumed_stretch, Mapping) \
                        else assumed_stretch
                    locks[name] = FiberLock(_positive(name, value), True, math.nan)
            return LockState(jammed, locks)
        for name, on in jammed.items():
            if not on:
                continue
            old = self._locks.get(name)
            if old is not None and self._jammed.get(name, False):
                locks[name] = old
            else:
                if name not in stretches:
                    raise ValueError(f"fiber {name!r} jammed at {time:.6f} s: its stretch at that instant is needed")
                locks[name] = FiberLock(_positive(name, stretches[name]), False, float(time))
        return LockState(jammed, locks)

    def stretch(self, name: str, default: float = 1.0) -> float:
        """The lock stretch of a fiber (``default`` when it is not locked)."""
        lk = self._locks.get(name)
        return default if lk is None else lk.stretch


def _positive(name: str, value) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"lock stretch of fiber {name!r} must be finite and > 0, got {value!r}")
    return v


def lock_arrays(segments: Sequence, state: LockState) -> list[np.ndarray]:
    """Per segment (each with ``name`` and ``fiber_angles``), its fibers' lock stretches (q,):
    the lock of ``<segment>/f<j>``, 1 where it has none (the segment models ignore free fibers)."""
    return [np.array([state.stretch(fiber_channel(s.name, j)) for j in range(len(s.fiber_angles))]) for s in segments]


def follow_state(locks: LockState, scene, fibers: Mapping[str, tuple], chambers: Mapping[str, float],
                 time: float) -> LockState:
    """The locks after a measured state at ``time`` (s) as the model sees it: ``fibers`` maps every
    fiber of the scene to (jammed, vacuum magnitude in Pa) (``measurement.measured_inputs``),
    ``chambers`` every chamber to its pressure (Pa gauge). A fiber jammed now and free in the last
    state locks at its stretch in the model's state of this instant with it still free (the scene's
    segment model, the locks so far); fibers of no segment lock at 1. Raises ModelError when the
    model has no state there."""
    jammed = {name: bool(j) for name, (j, _) in fibers.items()}
    new = locks.newly_jammed(jammed)
    stretches: dict[str, float] = {}
    if new:
        from .chain_model import segment_fiber_stretch

        for seg in scene.segments:
            names = [fiber_channel(seg.name, j) for j in range(len(seg.fiber_angles))]
            mine = [n for n in names if n in new]
            if not mine:
                continue
            before = np.array([jammed[n] and n not in new for n in names])
            vacuum = np.array([fibers[n][1] if before[i] else 0.0 for i, n in enumerate(names)])
            lock = np.array([locks.stretch(n) for n in names])
            stretch = segment_fiber_stretch(scene, seg, before, chambers[seg.name], vacuum, lock)
            stretches.update({n: float(stretch[names.index(n)]) for n in mine})
        stretches.update({n: 1.0 for n in new if n not in stretches})
    return locks.advance(jammed, stretches, time)
