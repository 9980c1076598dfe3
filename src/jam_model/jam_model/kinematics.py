"""Constant-curvature kinematics of jamming-fiber actuators (Note S3) and their chains.

Conventions (``docs/model.md``): each segment's z axis runs along its backbone at the
base; fiber angles and the bend direction phi are measured in the base xy-plane from x,
counterclockwise about z.  A segment's tip frame is its base frame carried along the arc
without twist, ``T = Rz(phi) Bend_y(theta) Rz(-phi)``, tip at
``(rho (1 - cos th) cos phi, rho (1 - cos th) sin phi, rho sin th)``, ``rho = 1/kappa``,
``theta = kappa s``; the next segment's base is the previous segment's tip frame.

Direction rule: jammed fibers are inextensible but go slack in compression, so the
segment bends toward the midpoint of the shortest arc of the circumference that covers
all jammed fibers; the fibers at the two ends of that arc (at phi +- delta) are taut.
If that arc is pi or more the segment neither extends nor bends (LOCKED); with no fiber
jammed it extends freely (EXTEND).  The kinematics is binary: a fiber is jammed
(inextensible) or not.

Lock lengths: a fiber jammed mid-inflation locks at the length it has then (its lock stretch,
that length over L; 1 when jammed at rest, the paper's case). ``segment_state`` and
``forward_kinematics`` take the lock stretches (``lock_stretch``, default: 1 everywhere, which
gives the paper's rule bit for bit) and then follow :mod:`jam_model.lock_kinematics`.

Directions are returned in [-pi, pi).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Sequence

import numpy as np

from .actuator import _check_ogden, _stretch_scalar, stretch_from_pressure
from .errors import ModelError
from .params import OgdenParams, SegmentParams, _as_float_array, _check_int, _check_real, _fmt

__all__ = ["Mode", "PatternGeometry", "bend_direction", "pattern_geometry", "classify_patterns",
           "curvature_and_arc_length", "arc_transform", "SegmentState", "segment_state", "ChainPose",
           "forward_kinematics", "LOCK_TOLERANCE", "fiber_stretches"]

TWO_PI = 2.0 * math.pi
#: A covering arc within this many radians of pi counts as pi (LOCKED): rounding of
#: symmetric fiber sets leaves ~1e-16.
LOCK_TOLERANCE = 1e-9
#: Segments with at most this many fibers classify batches through a table of all 2^q
#: patterns (built once per fiber layout); larger ones are classified directly.
TABLE_MAX_FIBERS = 16
#: Batched chains are evaluated in blocks of this many chains (temporaries stay in cache).
CHUNK = 8192


class Mode(IntEnum):
    EXTEND = 0
    BEND = 1
    LOCKED = 2


@dataclass(frozen=True)
class PatternGeometry:
    mode: Mode
    direction: float     # rad, bend direction phi in [-pi, pi) (0.0 unless BEND)
    half_angle: float    # rad, delta: taut fibers at phi +- delta (0.0 unless BEND), in [0, pi/2)


def _wrap(a: float) -> float:
    w = (a + math.pi) % TWO_PI - math.pi
    return 0.0 if w == 0.0 else w   # no -0.0


# --------------------------------------------------------------------------- validation
@functools.lru_cache(maxsize=256)
def _angles_info(angles: tuple) -> tuple:
    """Validated fiber layout: (angles, normalized sorted angles, sort order)."""
    vals = tuple(_check_real(f"fiber_angles[{i}]", a) for i, a in enumerate(angles))
    norm = np.mod(np.asarray(vals, dtype=float), TWO_PI) if vals else np.zeros(0)
    order = np.argsort(norm, kind="stable")
    srt = norm[order]
    if len(vals) > 1:
        gaps = np.diff(np.concatenate([srt, [srt[0] + TWO_PI]]))
        if gaps.min() < 1e-9:
            raise ModelError(f"fiber_angles must be distinct modulo 2*pi (>= 1e-9 rad apart), got {vals!r}")
    return vals, srt, order


def _layout(fiber_angles) -> tuple:
    if isinstance(fiber_angles, tuple):
        key = fiber_angles
    else:
        try:
            key = tuple(float(a) for a in np.asarray(fiber_angles, dtype=float).ravel())
        except (TypeError, ValueError) as exc:
            raise ModelError(f"fiber_angles must be a sequence of finite angles (rad), got {fiber_angles!r}") from exc
    try:
        return _angles_info(key)
    except TypeError as exc:  # unhashable entries
        raise ModelError(f"fiber_angles must be a sequence of finite angles (rad), got {fiber_angles!r}") from exc


def _pattern_array(name: str, pattern, q: int) -> np.ndarray:
    """A bool array (..., q); integer 0/1 arrays are accepted."""
    arr = np.asarray(pattern)
    if arr.dtype != np.bool_:
        if arr.size == 0 and arr.dtype == np.float64:
            arr = arr.astype(bool)
        elif np.issubdtype(arr.dtype, np.integer) and ((arr == 0) | (arr == 1)).all():
            arr = arr.astype(bool)
        else:
            raise ModelError(f"{name} must be a bool array (True = jammed) of shape (..., {q}), got dtype "
                             f"{arr.dtype}")
    if arr.ndim == 0 or arr.shape[-1] != q:
        raise ModelError(f"{name} must have one entry per fiber: shape (..., {q}), got shape {arr.shape}")
    return arr


# --------------------------------------------------------------------------- direction rule
def _covering_arc(sorted_angles: Sequence[float]) -> PatternGeometry:
    """Shortest arc covering the given angles (sorted, in [0, 2pi))."""
    n = len(sorted_angles)
    if n == 0:
        return PatternGeometry(Mode.EXTEND, 0.0, 0.0)
    if n == 1:
        return PatternGeometry(Mode.BEND, _wrap(sorted_angles[0]), 0.0)
    best_gap = -1.0
    best_i = 0
    for i in range(n):
        nxt = sorted_angles[i + 1] if i + 1 < n else sorted_angles[0] + TWO_PI
        gap = nxt - sorted_angles[i]
        if gap > best_gap:
            best_gap, best_i = gap, i
    arc = TWO_PI - best_gap
    if arc >= math.pi - LOCK_TOLERANCE:
        return PatternGeometry(Mode.LOCKED, 0.0, 0.0)
    # the arc runs from the fiber after the largest gap round to sorted_angles[best_i]
    return PatternGeometry(Mode.BEND, _wrap(sorted_angles[best_i] + 0.5 * best_gap + math.pi), 0.5 * arc)


def pattern_geometry(fiber_angles, jammed) -> PatternGeometry:
    """Mode, bend direction phi and half-angle delta of one jamming pattern."""
    vals, srt, order = _layout(fiber_angles)
    mask = _pattern_array("jammed", jammed, len(vals))
    if mask.ndim != 1:
        raise ModelError(f"jammed must be one pattern of shape ({len(vals)},) here (use classify_patterns for "
                         f"batches), got shape {mask.shape}")
    sel = [float(srt[k]) for k, j in enumerate(order) if mask[j]]
    return _covering_arc(sel)


def bend_direction(fiber_angles, jammed) -> float | None:
    """Bend direction phi (rad, [-pi, pi)) of a pattern, or None if it does not bend
    (no fiber jammed: pure extension; covering arc >= pi: locked)."""
    g = pattern_geometry(fiber_angles, jammed)
    return g.direction if g.mode == Mode.BEND else None


def _classify_direct(srt: np.ndarray, masks_sorted: np.ndarray):
    """Vectorized covering arc. srt (q,) sorted angles, masks_sorted (B, q) in that order."""
    B, q = masks_sorted.shape
    mode = np.zeros(B, dtype=np.int8)
    phi = np.zeros(B)
    delta = np.zeros(B)
    if q == 0 or B == 0:
        return mode, phi, delta
    a2 = np.concatenate([srt, srt + TWO_PI])
    m2 = np.concatenate([masks_sorted, masks_sorted], axis=1)
    big = 4 * q
    pos = np.where(m2, np.arange(2 * q), big)
    suffix = np.minimum.accumulate(pos[:, ::-1], axis=1)[:, ::-1]      # min over pos[j:]
    nxt = np.minimum(suffix[:, 1:q + 1], 2 * q - 1)                     # next jammed after j
    gap = np.where(masks_sorted, a2[nxt] - srt, -1.0)
    i = np.argmax(gap, axis=1)
    rows = np.arange(B)
    G = gap[rows, i]
    count = masks_sorted.sum(axis=1)
    arc = TWO_PI - G
    bend = (count > 0) & (arc < math.pi - LOCK_TOLERANCE)
    locked = (count > 0) & ~bend
    mode[bend] = int(Mode.BEND)
    mode[locked] = int(Mode.LOCKED)
    ph = np.mod(srt[i] + 0.5 * G + 2.0 * math.pi, TWO_PI) - math.pi
    phi[bend] = ph[bend]
    # A single fiber has arc 2 pi - 2 pi, which rounding can leave at -4e-16: clamp to [0, .).
    delta[bend] = np.maximum(0.5 * arc[bend], 0.0)
    phi[phi == 0.0] = 0.0
    return mode, phi, delta


def _geo_columns(mode, phi, delta):
    """Float columns used by the batched kinematics: phi, delta, cos phi, sin phi, cos delta,
    BEND flag, LOCKED flag."""
    return np.stack([phi, delta, np.cos(phi), np.sin(phi), np.cos(delta),
                     (mode == int(Mode.BEND)).astype(float), (mode == int(Mode.LOCKED)).astype(float)], axis=-1)


@functools.lru_cache(maxsize=64)
def _pattern_table(angles: tuple):
    """(mode, geo, weights) for all 2^q patterns; index = sum_j jammed_j << j."""
    vals, srt, order = _angles_info(angles)
    q = len(vals)
    codes = np.arange(1 << q, dtype=np.int64)
    masks = ((codes[:, None] >> np.arange(q)) & 1).astype(bool)
    mode, phi, delta = _classify_direct(srt, masks[:, order])
    geo = _geo_columns(mode, phi, delta)
    for a in (mode, geo):
        a.setflags(write=False)
    weights = (1 << np.arange(q, dtype=np.int64))
    return mode, geo, weights


def _classify_full(fiber_angles, patterns):
    """mode (...) int8 and geo (..., 7) (see _geo_columns) for a batch of patterns."""
    vals, srt, order = _layout(fiber_angles)
    q = len(vals)
    masks = _pattern_array("patterns", patterns, q)
    batch = masks.shape[:-1]
    if q <= TABLE_MAX_FIBERS:
        tmode, tgeo, weights = _pattern_table(vals)
        if q == 0:
            code = np.zeros(batch, dtype=np.intp)
        elif q <= 8:
            code = np.packbits(masks, axis=-1, bitorder="little")[..., 0]
        else:
            code = masks.astype(np.int64) @ weights
        return tmode[code], tgeo[code]
    flat = masks.reshape(-1, q)[:, order]
    mode, phi, delta = _classify_direct(srt, flat)
    return mode.reshape(batch), _geo_columns(mode, phi, delta).reshape(batch + (7,))


def classify_patterns(fiber_angles, patterns):
    """Vectorized pattern_geometry: patterns (..., q) bool -> (mode int8, phi, delta), each (...)."""
    mode, geo = _classify_full(fiber_angles, patterns)
    return mode, geo[..., 0], geo[..., 1]


# --------------------------------------------------------------------------- curvature
def curvature_and_arc_length(stretch, mode, half_angle, length, fiber_radius):
    """Curvature kappa (1/m) and centreline arc length s (m), vectorized (broadcasting).

    EXTEND: (0, lam L); LOCKED: (0, L);
    BEND: kappa = (lam - 1) / (r (1 + lam cos delta)), s = lam L / (1 + kappa r).
    ``stretch`` >= 1 is the free stretch lam of eq 28; delta in [0, pi/2) for BEND.
    """
    lam = _as_float_array("stretch", stretch)
    if lam.size and lam.min() < 1.0:
        raise ModelError(f"stretch must be >= 1 (inflation; 1 = rest), got {_fmt(lam.min())}")
    md = np.asarray(mode)
    if md.dtype == np.bool_ or not np.issubdtype(md.dtype, np.integer):
        raise ModelError(f"mode must be Mode values (0 EXTEND, 1 BEND, 2 LOCKED), got dtype {md.dtype}")
    if md.size and (md.min() < 0 or md.max() > 2):
        raise ModelError(f"mode must be in {{0 EXTEND, 1 BEND, 2 LOCKED}}, got {md.min()}..{md.max()}")
    delta = _as_float_array("half_angle", half_angle)
    L = _as_float_array("length", length)
    r = _as_float_array("fiber_radius", fiber_radius)
    if L.size and not (L > 0).all():
        raise ModelError(f"length must be > 0 m, got {_fmt(L.min())}")
    if r.size and not (r > 0).all():
        raise ModelError(f"fiber_radius must be > 0 m, got {_fmt(r.min())}")
    bad = (delta < 0) | ((delta >= 0.5 * math.pi) & (md == int(Mode.BEND)))
    if np.any(bad):
        raise ModelError(f"half_angle must be in [0, pi/2) rad for BEND (>= 0 otherwise), got "
                         f"{_fmt(np.broadcast_to(delta, bad.shape)[bad].ravel()[0])}")
    return _curvature_core(lam, md, delta, L, r)


def _curvature_core(lam, md, delta, L, r):
    bend = md == int(Mode.BEND)
    cosd = np.cos(np.where(bend, delta, 0.0))
    kappa = np.where(bend, (lam - 1.0) / (r * (1.0 + lam * cosd)), 0.0)
    s_bend = lam * L / (1.0 + kappa * r)
    s = np.where(bend, s_bend, np.where(md == int(Mode.EXTEND), lam * L, L * np.ones_like(lam)))
    return kappa, s


# --------------------------------------------------------------------------- transforms
def _arc_scalar(kappa: float, phi: float, s: float):
    """Pure-Python version of _arc_soa for one segment: (R rows, p)."""
    th = kappa * s
    c, sn = math.cos(phi), math.sin(phi)
    C, S = math.cos(th), math.sin(th)
    h = math.sin(0.5 * th)
    v = 2.0 * h * h
    if abs(th) < 1e-100:                 # straight (kappa == 0 included)
        a, b = 0.0, s
    else:
        a, b = v / kappa, S / kappa      # no cancellation in either form
    R = ((1.0 - v * c * c, -v * c * sn, S * c),
         (-v * c * sn, 1.0 - v * sn * sn, S * sn),
         (-S * c, -S * sn, C))
    return R, (a * c, a * sn, b)


def arc_transform(curvature, direction, arc_length):
    """Homogeneous transform (..., 4, 4) from a segment's base to its tip (broadcasting).

    T = Rz(phi) Bend_y(theta) Rz(-phi), theta = kappa s; exact (no division) as kappa -> 0.
    """
    k = _as_float_array("curvature", curvature)
    phi = _as_float_array("direction", direction)
    s = _as_float_array("arc_length", arc_length)
    if s.size and s.min() < 0:
        raise ModelError(f"arc_length must be >= 0 m, got {_fmt(s.min())}")
    k, phi, s = np.broadcast_arrays(k, phi, s)
    R, p = _arc_soa(k, s, np.cos(phi), np.sin(phi))
    T = np.zeros(k.shape + (4, 4))
    for j in range(9):
        T[..., j // 3, j % 3] = R[j]
    for j in range(3):
        T[..., j, 3] = p[j]
    T[..., 3, 3] = 1.0
    return T


# --------------------------------------------------------------------------- one segment
@dataclass(frozen=True)
class SegmentState:
    name: str
    mode: Mode
    stretch: float       # free stretch lam of eq 28 at this pressure
    curvature: float     # 1/m
    direction: float     # rad, [-pi, pi) (0 unless BEND)
    bend_angle: float    # rad, theta = kappa s
    arc_length: float    # m
    pressure: float      # Pa gauge
    half_angle: float = 0.0   # rad, delta (0 unless BEND)


def _stretch(segment: SegmentParams, ogden: OgdenParams, pressure):
    try:
        return stretch_from_pressure(pressure, ogden, segment.inner_radius, segment.wall_thickness)
    except ModelError as exc:
        raise ModelError(f"segment {segment.name!r}: {exc}") from None


def segment_state(segment: SegmentParams, ogden: OgdenParams | None, jammed, pressure,
                  lock_stretch=None) -> SegmentState:
    """Quasi-static state of one segment for one pattern and one pressure.

    ``lock_stretch``: (q,) each jammed fiber's lock stretch (its length when it jammed over the
    rest length; entries of free fibers are ignored); None or 1 everywhere: the paper's rule."""
    if not isinstance(segment, SegmentParams):
        raise ModelError(f"segment must be a SegmentParams, got {type(segment).__name__}")
    ogden = _check_ogden(ogden)
    g = pattern_geometry(segment.fiber_angles, jammed)
    p = _check_real(f"pressure (segment {segment.name!r})", pressure)
    lam = float(_stretch(segment, ogden, p))
    locks = _check_locks(f"lock_stretch (segment {segment.name!r})", lock_stretch, segment.n_fibers)
    mask = _pattern_array("jammed", jammed, segment.n_fibers)
    if _needs_locks(locks, mask):
        mode, phi, kappa, s = _locked_single(segment, mask, locks, lam)
        return SegmentState(name=segment.name, mode=Mode(mode), stretch=lam, curvature=kappa, direction=phi,
                            bend_angle=kappa * s, arc_length=s, pressure=p, half_angle=0.0)
    kappa, s = _curvature_core(np.float64(lam), np.int8(g.mode), np.float64(g.half_angle),
                               segment.length, segment.fiber_radius)
    kappa, s = float(kappa), float(s)
    return SegmentState(name=segment.name, mode=g.mode, stretch=lam, curvature=kappa, direction=g.direction,
                        bend_angle=kappa * s, arc_length=s, pressure=p, half_angle=g.half_angle)


# --------------------------------------------------------------------------- lock lengths
def _check_locks(name: str, lock_stretch, q: int):
    """None (1 everywhere) or a float array (..., q) of finite lock stretches."""
    if lock_stretch is None:
        return None
    arr = _as_float_array(name, lock_stretch)
    if arr.ndim == 0 or arr.shape[-1] != q:
        raise ModelError(f"{name} must have one entry per fiber: shape (..., {q}), got shape {arr.shape}")
    return arr


def _needs_locks(locks, mask) -> bool:
    """Whether a jammed fiber is locked at a stretch other than 1 (else the paper's rule applies as is)."""
    if locks is None:
        return False
    off = locks != 1.0
    if not off.any():
        return False
    jammed_off = off & mask
    if not jammed_off.any():
        return False
    bad = jammed_off & ~(locks > 0.0)
    if bad.any():
        raise ModelError(f"lock stretch of a jammed fiber must be > 0 (its length over the rest length), got "
                         f"{_fmt(np.broadcast_to(locks, bad.shape)[bad].ravel()[0])}")
    return True


def _wrap_direction(cx, cy):
    phi = np.arctan2(cy, cx)
    phi = np.where(phi >= math.pi, phi - TWO_PI, phi)
    return np.where(phi == 0.0, 0.0, phi)


def _locked_single(seg: SegmentParams, mask, locks, lam: float):
    """(mode, phi, kappa, s) of one segment with lock stretches (lock_kinematics)."""
    from .lock_kinematics import section_scalar

    nx, ny = _normals(seg.fiber_angles)
    lk = [float(v) if m else math.inf for v, m in zip(np.asarray(locks, dtype=float).tolist(), mask.tolist())]
    mode, a, cx, cy = section_scalar(lam, lk, nx, ny)
    c = math.hypot(cx, cy)
    phi = math.atan2(cy, cx) if c > 0.0 else 0.0
    if phi >= math.pi:
        phi -= TWO_PI
    return mode, phi + 0.0, c / (seg.fiber_radius * a), a * seg.length


@functools.lru_cache(maxsize=256)
def _normals(angles: tuple):
    return [math.cos(a) for a in angles], [math.sin(a) for a in angles]


def _locked_batched(seg: SegmentParams, mask, locks, lam):
    """(mode, phi, kappa, s) arrays of one segment over a batch (lock_kinematics)."""
    from .lock_kinematics import locked_section

    sec = locked_section(lam, np.where(mask, locks, math.inf), seg.fiber_angles)
    c = sec.bend
    phi = np.where(c > 0.0, _wrap_direction(sec.bend_x, sec.bend_y), 0.0)
    return sec.mode, phi, c / (seg.fiber_radius * sec.stretch), sec.stretch * seg.length


def fiber_stretches(segment: SegmentParams, curvature, direction, arc_length) -> np.ndarray:
    """Each fiber's stretch (length over the rest length) in a constant-curvature state of the
    segment, ``s / L (1 - kappa r cos(theta_j - phi))`` (Note S3); (..., q) over the state's batch.
    A fiber jammed in this state locks at this stretch."""
    from .lock_kinematics import fiber_stretch

    return fiber_stretch(segment.fiber_angles, curvature, direction, arc_length, segment.length,
                         segment.fiber_radius)


# --------------------------------------------------------------------------- chains
@dataclass(frozen=True)
class ChainPose:
    tips: np.ndarray          # (..., n_seg, 4, 4) each segment's tip in the chain base frame
    centreline: np.ndarray    # (..., n_seg * samples_per_segment + 1, 3)
    stretch: np.ndarray       # (..., n_seg) free stretch of eq 28
    curvature: np.ndarray     # (..., n_seg) 1/m
    direction: np.ndarray     # (..., n_seg) rad
    bend_angle: np.ndarray    # (..., n_seg) rad
    arc_length: np.ndarray    # (..., n_seg) m
    mode: np.ndarray | None = None        # (..., n_seg) int8 Mode values
    half_angle: np.ndarray | None = None  # (..., n_seg) rad

    @property
    def tip(self) -> np.ndarray:
        """(..., 4, 4) the last segment's tip."""
        return self.tips[..., -1, :, :]


def _check_base(base):
    if base is None:
        return None
    B = _as_float_array("base", base)
    if B.ndim < 2 or B.shape[-2:] != (4, 4):
        raise ModelError(f"base must be a (..., 4, 4) homogeneous transform, got shape {B.shape}")
    if B.size == 0:
        return B
    R = B[..., :3, :3]
    err = float(np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max())
    if err > 1e-9 or (np.linalg.det(R) <= 0).any():
        raise ModelError(f"base rotation must be orthonormal with det +1 (|R^T R - I| <= 1e-9), got error {err:.3g}")
    if np.abs(B[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max() > 0:
        raise ModelError("base last row must be [0, 0, 0, 1]")
    return B


def forward_kinematics(segments: Sequence[SegmentParams], patterns, pressures, ogden: OgdenParams | None = None,
                       base=None, samples_per_segment: int = 16, lock_stretch=None) -> ChainPose:
    """Pose of a chain of constant-curvature segments, vectorized over batch dims.

    patterns: one bool array per segment, shape (..., q_i); pressures: (..., n_seg) Pa gauge;
    all batch shapes broadcast.  base: optional (4, 4) (or (..., 4, 4)) transform of the
    chain base.  lock_stretch: None (every jammed fiber locked at its rest length: the paper's
    rule) or one entry per segment, each None or an array (..., q_i) of the jammed fibers' lock
    stretches (entries of free fibers are ignored).  Returns a ChainPose whose arrays carry the
    broadcast batch shape; a segment with a lock stretch other than 1 has ``half_angle`` 0.
    """
    segs = [segments] if isinstance(segments, SegmentParams) else list(segments)
    n = len(segs)
    if n == 0:
        raise ModelError("segments must contain at least one SegmentParams")
    for i, sg in enumerate(segs):
        if not isinstance(sg, SegmentParams):
            raise ModelError(f"segments[{i}] must be a SegmentParams, got {type(sg).__name__}")
    ogden = _check_ogden(ogden)
    S = _check_int("samples_per_segment", samples_per_segment, 0)
    if isinstance(patterns, np.ndarray) and patterns.dtype != object:
        raise ModelError("patterns must be a sequence with one bool array per segment (segments may have "
                         "different fiber counts), not a single array")
    try:
        pats = list(patterns)
    except TypeError:
        raise ModelError("patterns must be a sequence with one bool array per segment") from None
    if len(pats) != n:
        raise ModelError(f"patterns must have one entry per segment: expected {n}, got {len(pats)}")
    if type(pressures) is np.ndarray and pressures.dtype == np.float64 and pressures.ndim == 1 \
            and all(math.isfinite(v) for v in pressures.tolist()):
        P = pressures
    else:
        P = _as_float_array("pressures", pressures)
    if P.ndim == 0 or P.shape[-1] != n:
        raise ModelError(f"pressures must have shape (..., {n}) (one per segment), got shape {P.shape}")
    B = _check_base(base)
    locks = _chain_locks(segs, lock_stretch)

    if P.ndim == 1 and (B is None or B.ndim == 2) and all(np.ndim(p_) == 1 for p_ in pats) \
            and all(lk is None or lk.ndim == 1 for lk in locks):
        return _fk_single(segs, pats, P, ogden, B, S, locks)
    try:
        shapes = [np.shape(p_)[:-1] for p_ in pats] + [P.shape[:-1]] + ([B.shape[:-2]] if B is not None else []) \
            + [lk.shape[:-1] for lk in locks if lk is not None]
        batch = np.broadcast_shapes(*shapes)
    except ValueError:
        raise ModelError(f"batch shapes of patterns, pressures, base and lock stretches do not broadcast: "
                         f"{shapes}") from None
    total = math.prod(batch)
    if total <= 2 * CHUNK:
        return _fk_batched(segs, pats, P, ogden, B, S, locks)
    # Large batches: flatten and evaluate in chunks that keep temporaries in cache.
    flat_pats = []
    for i, (sg, p_) in enumerate(zip(segs, pats)):
        arr = np.asarray(p_)
        if arr.ndim == 0 or arr.shape[-1] != sg.n_fibers:
            _pattern_array(f"patterns[{i}] (segment {sg.name!r})", arr, sg.n_fibers)   # raises
        flat_pats.append(np.broadcast_to(arr, batch + arr.shape[-1:]).reshape(total, arr.shape[-1]))
    Pf = np.broadcast_to(P, batch + (n,)).reshape(total, n)
    Bf = None if B is None else np.broadcast_to(B, batch + (4, 4)).reshape(total, 4, 4)
    Lf = [None if lk is None else np.broadcast_to(lk, batch + lk.shape[-1:]).reshape(total, lk.shape[-1])
          for lk in locks]
    parts = [_fk_batched(segs, [fp[a:a + CHUNK] for fp in flat_pats], Pf[a:a + CHUNK], ogden,
                         None if Bf is None else Bf[a:a + CHUNK], S,
                         [None if lk is None else lk[a:a + CHUNK] for lk in Lf]) for a in range(0, total, CHUNK)]
    fields = ("tips", "centreline", "stretch", "curvature", "direction", "bend_angle", "arc_length", "mode",
              "half_angle")
    merged = {}
    for f in fields:
        x = np.concatenate([getattr(pt, f) for pt in parts], axis=0)
        merged[f] = x.reshape(batch + x.shape[1:])
    return ChainPose(**merged)


def _chain_locks(segs, lock_stretch) -> list:
    """One entry per segment: None or its lock stretches (..., q_i)."""
    if lock_stretch is None:
        return [None] * len(segs)
    if isinstance(lock_stretch, np.ndarray) and lock_stretch.dtype != object:
        raise ModelError("lock_stretch must be a sequence with one entry per segment (None or an array), not a "
                         "single array")
    try:
        items = list(lock_stretch)
    except TypeError:
        raise ModelError("lock_stretch must be a sequence with one entry per segment (None or an array)") from None
    if len(items) != len(segs):
        raise ModelError(f"lock_stretch must have one entry per segment: expected {len(segs)}, got {len(items)}")
    return [_check_locks(f"lock_stretch[{i}] (segment {sg.name!r})", lk, sg.n_fibers)
            for i, (sg, lk) in enumerate(zip(segs, items))]


def _fk_batched(segs, pats, P, ogden, B, S, locks=None) -> ChainPose:
    n = len(segs)
    modes, geos = [], []
    for i, sg in enumerate(segs):
        try:
            m, geo = _classify_full(sg.fiber_angles, pats[i])
        except ModelError as exc:
            raise ModelError(f"patterns[{i}] (segment {sg.name!r}): {exc}") from None
        modes.append(m)
        geos.append(geo)
    batch = np.broadcast_shapes(P.shape[:-1], *[m.shape for m in modes])
    if B is not None:
        batch = np.broadcast_shapes(batch, B.shape[:-2])

    # stretch per segment (segments sharing R, T share one call)
    lam = np.empty((n,) + P.shape[:-1])
    groups: dict = {}
    for i, sg in enumerate(segs):
        groups.setdefault((sg.inner_radius, sg.wall_thickness), []).append(i)
    for (R_in, T_w), idx in groups.items():
        try:
            if len(idx) == 1:
                lam[idx[0]] = stretch_from_pressure(P[..., idx[0]], ogden, R_in, T_w)
            else:
                lam[idx] = np.moveaxis(stretch_from_pressure(P[..., idx], ogden, R_in, T_w), -1, 0)
        except ModelError as exc:
            names = ", ".join(repr(segs[i].name) for i in idx)
            raise ModelError(f"pressures for segment(s) {names}: {exc}") from None

    # segment-major (n, *batch) contiguous arrays: each segment's data is one block
    full = (n,) + batch
    mode = np.empty(full, dtype=np.int8)
    geo = np.empty(full + (7,))
    for i in range(n):
        mode[i] = modes[i]
        geo[i] = geos[i]
    lam_sm = np.empty(full)
    lam_sm[...] = lam
    kappa = np.empty(full)
    s = np.empty(full)
    for i, sg in enumerate(segs):
        g = geo[i]
        lam_e = np.where(g[..., 6] > 0, 1.0, lam_sm[i])              # LOCKED: no extension
        kappa[i] = g[..., 5] * (lam_e - 1.0) / (sg.fiber_radius * (1.0 + lam_e * g[..., 4]))
        s[i] = lam_e * sg.length / (1.0 + kappa[i] * sg.fiber_radius)
        lk = None if locks is None else locks[i]
        if lk is not None:
            mask = np.broadcast_to(np.asarray(pats[i], dtype=bool), batch + (sg.n_fibers,))
            lk = np.broadcast_to(lk, batch + (sg.n_fibers,))
            if _needs_locks(lk, mask):
                m_l, phi_l, k_l, s_l = _locked_batched(sg, mask, lk, lam_sm[i])
                mode[i], kappa[i], s[i] = m_l, k_l, s_l
                g[..., 0], g[..., 1], g[..., 2], g[..., 3] = phi_l, 0.0, np.cos(phi_l), np.sin(phi_l)

    tips = np.zeros(batch + (n, 4, 4))
    tips[..., 3, 3] = 1.0
    centre = np.empty(batch + (n * S + 1, 3))
    if B is None:
        Rc = None
        pc = (0.0, 0.0, 0.0)
        centre[..., 0, :] = 0.0
    else:
        Bb = np.broadcast_to(B, batch + (4, 4))
        Rc = [[Bb[..., r, c] for c in range(3)] for r in range(3)]
        pc = tuple(Bb[..., r, 3] for r in range(3))
        centre[..., 0, :] = Bb[..., :3, 3]
    if S:
        # centreline of segment i in the chain frame at sample u_j = j / S, with half angle
        # x_j = th u_j / 2: a = rho (1 - cos th_u) = 2 sin^2(x_j) / kappa, b = rho sin th_u
        # = 2 sin x_j cos x_j / kappa (s u when straight), point = a d + b e + pc with
        # d = c Rc e_x + sn Rc e_y, e = Rc e_z.  Arrays are sample-major (S, *batch).
        # sin/cos x_j for j = m q + r (r = 1..m, q = 0..K-1): sin/cos of the m angles x_r
        # (row q = 0), then row q from row q - 1 by the addition theorem with x_m
        # (error ~q ulp), instead of 2 S sines.
        m_ = max(1, math.isqrt(S - 1) + 1) if S > 1 else 1
        K_ = -(-S // m_)
        nb = len(batch)
        ex = (1,) * nb
        fr = (np.arange(1, m_ + 1) / S).reshape((-1,) + ex)
        uc = _unit_samples(S).reshape((S,) + ex)
        ang = np.empty((m_,) + batch)
        sx = np.empty((K_, m_) + batch)
        cx = np.empty_like(sx)
        t1 = np.empty((m_,) + batch)
        sxf = sx.reshape((K_ * m_,) + batch)[:S]
        cxf = cx.reshape((K_ * m_,) + batch)[:S]
        # final sum as one (S, 4) @ (4, 3) product per chain: features sin^2 x, sin x cos x,
        # u, 1 (chain-major), weights 2/kappa d, 2/kappa e, (s if straight) e, pc
        F = np.empty(batch + (4, S))
        F[..., 2, :] = _unit_samples(S)
        F[..., 3, :] = 1.0
        Fv = np.moveaxis(F[..., :2, :], (-2, -1), (0, 1))      # (2, S, *batch) view
        Ft = np.swapaxes(F, -1, -2)
        M = np.empty(batch + (4, 3))
    for i in range(n):
        c, sn = geo[i, ..., 2], geo[i, ..., 3]
        (r00, r01, r02, r10, r11, r12, r20, r21, r22), (px, py, pz) = _arc_soa(kappa[i], s[i], c, sn)
        Rl = ((r00, r01, r02), (r10, r11, r12), (r20, r21, r22))
        if S:
            ki = kappa[i]
            th = ki * s[i]
            tiny = np.abs(th) < 1e-100
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = np.where(tiny, 0.0, 1.0 / ki)
            zeta = np.where(tiny, s[i], 0.0)
            np.multiply(fr, 0.5 * th, out=ang)
            sB, cB = sx[0], cx[0]
            np.sin(ang, out=sB)
            np.cos(ang, out=cB)
            for q in range(1, K_):
                sA, cA = sx[q - 1, m_ - 1], cx[q - 1, m_ - 1]      # x_{m q}
                np.multiply(sA, cB, out=sx[q])
                np.multiply(cA, sB, out=t1)
                sx[q] += t1
                np.multiply(cA, cB, out=cx[q])
                np.multiply(sA, sB, out=t1)
                cx[q] -= t1
            np.multiply(sxf, cxf, out=cxf)          # sin x cos x
            np.multiply(sxf, sxf, out=sxf)          # sin^2 x
            Fv[0] = sxf
            Fv[1] = cxf
            alpha = inv + inv
            if Rc is None:
                M[..., 0, 0] = alpha * c
                M[..., 0, 1] = alpha * sn
                M[..., 0, 2] = 0.0
                M[..., 1:3, :2] = 0.0
                M[..., 1, 2] = alpha
                M[..., 2, 2] = zeta
                M[..., 3, :] = 0.0
            else:
                for r in range(3):
                    M[..., 0, r] = alpha * (c * Rc[r][0] + sn * Rc[r][1])
                    M[..., 1, r] = alpha * Rc[r][2]
                    M[..., 2, r] = zeta * Rc[r][2]
                    M[..., 3, r] = pc[r]
            np.matmul(Ft, M, out=centre[..., 1 + i * S:1 + (i + 1) * S, :])
        # compose: p <- pc + Rc pl, R <- Rc Rl
        if Rc is None:
            pc = (px, py, pz)
            Rc = [list(row) for row in Rl]
        else:
            pl = (px, py, pz)
            pc = tuple(pc[r] + Rc[r][0] * pl[0] + Rc[r][1] * pl[1] + Rc[r][2] * pl[2] for r in range(3))
            Rc = [[Rc[r][0] * Rl[0][k] + Rc[r][1] * Rl[1][k] + Rc[r][2] * Rl[2][k] for k in range(3)]
                  for r in range(3)]
        for r in range(3):
            for k in range(3):
                tips[..., i, r, k] = Rc[r][k]
            tips[..., i, r, 3] = pc[r]

    def out(x):
        return np.ascontiguousarray(np.moveaxis(x, 0, -1))
    return ChainPose(tips=tips, centreline=centre, stretch=out(lam_sm), curvature=out(kappa),
                     direction=out(geo[..., 0]), bend_angle=out(kappa * s), arc_length=out(s), mode=out(mode),
                     half_angle=out(geo[..., 1]))


def _arc_soa(kappa, s, c, sn):
    """Components of the arc transform for cos/sin of phi given: 9 rotation entries
    (row-major) and the translation."""
    th = kappa * s
    hh = 0.5 * th
    h = np.sin(hh)
    v = 2.0 * h * h                              # 1 - cos th without cancellation
    S_ = 2.0 * h * np.cos(hh)                    # sin th
    C = 1.0 - v
    tiny = np.abs(th) < 1e-100
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(tiny, 0.0, 1.0 / kappa)
    a = v * inv                                  # rho (1 - cos th)
    b = np.where(tiny, s, S_ * inv)              # rho sin th
    vc = v * c
    r01 = -vc * sn
    r02 = S_ * c
    r12 = S_ * sn
    R = (1.0 - vc * c, r01, r02, r01, 1.0 - v * sn * sn, r12, -r02, -r12, C)
    return R, (a * c, a * sn, b)


_SINGLE_CACHE: dict = {}


def _single_geometry(sg: SegmentParams, i: int, pattern):
    """(mode, phi, delta) of one 1-D pattern, memoized per (layout, pattern bytes)."""
    vals = sg.fiber_angles
    arr = np.asarray(pattern)
    key = (vals, arr.dtype.str, arr.shape, arr.tobytes())
    hit = _SINGLE_CACHE.get(key)
    if hit is not None:
        return hit
    try:
        mask = _pattern_array("pattern", arr, len(vals))
        g = pattern_geometry(vals, mask)
    except ModelError as exc:
        raise ModelError(f"patterns[{i}] (segment {sg.name!r}): {exc}") from None
    hit = (int(g.mode), g.direction, g.half_angle)
    if len(_SINGLE_CACHE) > 100_000:
        _SINGLE_CACHE.clear()
    _SINGLE_CACHE[key] = hit
    return hit


def _fk_single(segs, pats, P, ogden, B, S, locks=None):
    """forward_kinematics for one chain (no batch dims): scalar math, one numpy pass for
    the centreline.  Same formulas as the batched path."""
    n = len(segs)
    lam, kap, arc, phi, dl, md = [], [], [], [], [], []
    for i, (sg, pv) in enumerate(zip(segs, P.tolist())):
        m, ph, de = _single_geometry(sg, i, pats[i])
        try:
            lm = _stretch_scalar(pv, ogden, sg.inner_radius, sg.wall_thickness)
        except ModelError as exc:
            raise ModelError(f"segment {sg.name!r}: {exc}") from None
        lk = None if locks is None else locks[i]
        mask = None if lk is None else _pattern_array(f"patterns[{i}] (segment {sg.name!r})", pats[i], sg.n_fibers)
        if lk is not None and _needs_locks(lk, mask):
            m, ph, k, s = _locked_single(sg, mask, lk, lm)
            de = 0.0
        elif m == 1:
            k = (lm - 1.0) / (sg.fiber_radius * (1.0 + lm * math.cos(de)))
            s = lm * sg.length / (1.0 + k * sg.fiber_radius)
        elif m == 0:
            k, s = 0.0, lm * sg.length
        else:
            k, s = 0.0, sg.length
        lam.append(lm)
        kap.append(k)
        arc.append(s)
        phi.append(ph)
        dl.append(de)
        md.append(m)
    if B is None:
        Rc = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
        pc = (0.0, 0.0, 0.0)
    else:
        Rc = tuple(tuple(r) for r in B[:3, :3].tolist())
        pc = tuple(B[:3, 3].tolist())
    # everything goes into one flat list -> one array conversion, then views
    buf = []
    ext = buf.extend
    ident = B is None
    for i in range(n):
        c, sn = math.cos(phi[i]), math.sin(phi[i])
        k, sv = kap[i], arc[i]
        Rl, pl = _arc_scalar(k, phi[i], sv)
        # centreline weights of segment i (see _single_centreline): point =
        # sin^2 x (2/k) d + sin 2x (1/k) e + u (s if straight) e + p0, frame rows d, e, p0
        if abs(k * sv) >= 1e-100:
            al, be, ze = 2.0 / k, 1.0 / k, 0.0
        else:
            al, be, ze = 0.0, 0.0, sv
        if ident:            # base = identity: the first tip is the local transform itself
            ext((al * c, al * sn, 0.0, 0.0, 0.0, be, 0.0, 0.0, ze, 0.0, 0.0, 0.0))
            Rc, pc = Rl, pl
            ext(Rc[0] + (pc[0],) + Rc[1] + (pc[1],) + Rc[2] + (pc[2], 0.0, 0.0, 0.0, 1.0))
            ident = False
            continue
        (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = Rc
        d0, d1, d2 = a0 * c + a1 * sn, b0 * c + b1 * sn, c0 * c + c1 * sn
        ext((al * d0, al * d1, al * d2, be * a2, be * b2, be * c2, ze * a2, ze * b2, ze * c2) + pc)
        pc = (pc[0] + a0 * pl[0] + a1 * pl[1] + a2 * pl[2],
              pc[1] + b0 * pl[0] + b1 * pl[1] + b2 * pl[2],
              pc[2] + c0 * pl[0] + c1 * pl[1] + c2 * pl[2])
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = Rl
        Rc = ((a0 * r00 + a1 * r10 + a2 * r20, a0 * r01 + a1 * r11 + a2 * r21, a0 * r02 + a1 * r12 + a2 * r22),
              (b0 * r00 + b1 * r10 + b2 * r20, b0 * r01 + b1 * r11 + b2 * r21, b0 * r02 + b1 * r12 + b2 * r22),
              (c0 * r00 + c1 * r10 + c2 * r20, c0 * r01 + c1 * r11 + c2 * r21, c0 * r02 + c1 * r12 + c2 * r22))
        ext(Rc[0] + (pc[0],) + Rc[1] + (pc[1],) + Rc[2] + (pc[2], 0.0, 0.0, 0.0, 1.0))
    # half bend angles for the centreline (0 if straight), then the ChainPose arrays
    ext([0.5 * k * sv if abs(k * sv) >= 1e-100 else 0.0 for k, sv in zip(kap, arc)])
    ext(kap)
    ext(arc)
    ext(lam)
    ext(phi)
    ext(dl)
    ext([k * sv for k, sv in zip(kap, arc)])
    ext(md)
    flat = np.array(buf)
    per = flat[:28 * n].reshape(n, 28)
    tips = per[:, 12:].reshape(n, 4, 4)
    hh = flat[28 * n:29 * n]
    sc = flat[29 * n:].reshape(7, n)
    centre = np.empty((n * S + 1, 3))
    centre[0] = (0.0, 0.0, 0.0) if B is None else B[:3, 3]
    if S:
        _single_centreline(centre, hh, per, n, S)
    return ChainPose(tips=tips, centreline=centre, stretch=sc[2], curvature=sc[0], direction=sc[3],
                     bend_angle=sc[5], arc_length=sc[1], mode=sc[6].astype(np.int8), half_angle=sc[4])


def _single_centreline(centre, hh, per, n, S):
    # point(u) = sin^2 x (2/k) d + sin 2x (1/k) e + u (s if straight) e + p0 with x = th u / 2:
    # (a, b) = (rho (1 - cos th_u), rho sin th_u) without cancellation; kappa == 0 exactly
    # gives a = 0, b = s u.  One sin call and one (S, 4) @ (4, 3) product per segment.
    U2, tmpl = _single_tables(n, S)
    F = tmpl.copy()
    np.sin(hh[:, None, None] * U2, out=F[:, :2])
    f0 = F[:, 0]
    np.multiply(f0, f0, out=f0)
    np.matmul(F.swapaxes(1, 2), per[:, :12].reshape(n, 4, 3), out=centre[1:].reshape(n, S, 3))


@functools.lru_cache(maxsize=64)
def _single_tables(n: int, S: int):
    """((2, S) sample factors u, 2u; (n, 4, S) feature template with rows u, 1 filled)."""
    u = _unit_samples(S)
    U2 = np.stack([u, u + u])
    tmpl = np.empty((n, 4, S))
    tmpl[:, :2] = 0.0
    tmpl[:, 2] = u
    tmpl[:, 3] = 1.0
    for a in (U2, tmpl):
        a.setflags(write=False)
    return U2, tmpl


@functools.lru_cache(maxsize=32)
def _unit_samples(S: int) -> np.ndarray:
    u = np.arange(1, S + 1) / S
    u.setflags(write=False)
    return u
