"""Planner core: from a target (tip direction or tip pose) to per-segment jamming patterns and
chamber pressures.  Pure numpy/scipy on top of :mod:`jam_model`; no ROS, no message types.

See ``docs/planner.md``.  The algorithm, one module per step:

* :mod:`.rotations`, :mod:`.checks` -- angles and rotations; input checks (constructor
  arguments raise ``ModelError``, bad targets and budgets give INVALID plans with the reason).
* :mod:`.candidates` -- the 2^q patterns of a segment fall into a few kinematic classes (same
  mode, bend direction and taut half-angle): one *candidate* per class, represented by its
  pattern with the fewest jammed fibers (ties: lexicographically smallest jammed indices).
* :mod:`.tables` -- per segment and candidate, the local tip transform ``T(lam)`` in the
  stretch ``lam`` on the stable branch ``[1, lam(pressure_max)]``, tabulated with the
  kinematics module's own functions and interpolated by a cubic spline (``table_error``).
* :mod:`.direction` -- direction targets: nearest bend direction, bend angle inverted on the
  stable branch, clamped at pressure_max, segments used greedily from the base.
* :mod:`.newton` -- the continuous solve: batched bounded damped Newton in stretch space.
* :mod:`.bound_search` -- pose targets on short chains: coarse grid over all candidate
  combinations, Lipschitz lower bound, rounds of the polish until the bound excludes the rest.
* :mod:`.split_search` -- pose targets on long chains: meet in the middle on the tip position
  (prefix samples x a k-d tree of suffix tips), then the polish of the best few.
* :mod:`.chain` -- :class:`ChainSolver`: construction, requests, the shared choice rule.
* :mod:`.jam_timing` -- direction targets of one segment as sequences of steps that jam fibers
  mid-inflation (lock lengths), against the static plan; not used by the planner node yet.
* :mod:`.path_plan` -- paths of tip positions: a pattern and pressures per waypoint, planned as
  a whole (dynamic programme over (waypoint, pattern) with a switch cost) against each waypoint
  alone; pneumatic ramp and switch times; not used by the planner node yet.
* :mod:`.reference` -- :func:`exhaustive_pose_search` (brute force) and
  :func:`multistart_pose_search` (many random starts), to measure the solver against.

Every pose plan is re-evaluated with ``forward_kinematics``; the errors reported are those.
"""

from ..plan_status import Status
from .candidates import CLASS_TOLERANCE, Candidate, segment_candidates
from .chain import POSE_METHODS, ChainSolver
from .checks import MAX_FIBERS
from .reference import exhaustive_pose_search, multistart_pose_search
from .result import TIE_TOLERANCE, PlanResult
from .rotations import quaternion_to_matrix

__all__ = ["Status", "PlanResult", "Candidate", "ChainSolver", "exhaustive_pose_search",
           "segment_candidates", "quaternion_to_matrix", "CLASS_TOLERANCE", "TIE_TOLERANCE", "MAX_FIBERS",
           "POSE_METHODS", "multistart_pose_search"]
