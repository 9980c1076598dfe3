"""What the solver returns: :class:`PlanResult`, and the tolerances of its choice rule."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..plan_status import Status

#: Two plans whose pose cost differs by less than this (m) are a tie (fibers, then pressure).
TIE_TOLERANCE = 1e-7


@dataclass
class PlanResult:
    """The answer to one target.

    ``tip`` is the predicted tip (4x4) in the planning frame (the frame ``base`` is given in;
    the chain base frame when ``base`` is None), from the kinematics module.  For INVALID
    targets the plan is empty (no fiber jammed, zero pressures), ``tip`` is the rest pose and
    both errors are ``inf``; ``message`` gives the reason.
    """

    status: Status
    patterns: list                  # one bool array per segment
    pressures: np.ndarray           # (n_seg,) Pa gauge, in [0, pressure_max]
    tip: np.ndarray                 # (4, 4)
    position_error: float           # m (0 for direction targets: no position target)
    orientation_error: float        # rad
    solve_time: float               # s, wall time
    candidates: int                 # direction: candidates compared; pose: combinations polished
    message: str
    stretches: np.ndarray | None = None   # (n_seg,) the stretch the plan was solved for
    stats: dict = field(default_factory=dict)

    @property
    def n_jammed(self) -> int:
        return int(sum(int(np.count_nonzero(p)) for p in self.patterns))

