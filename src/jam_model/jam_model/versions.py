"""The oldest numpy and scipy jam_model supports, checked on import, and what old scipy cannot do.

The minimums are those of the oldest supported ROS 2 distribution's platform (Humble on Ubuntu
22.04: python3-numpy 1.21.5, python3-scipy 1.8.0); package.xml states the same (version_gte).
The test suite runs on the pinned versions (requirements.txt) and checks that they meet these.

scipy's LSODA (ODEPACK through ``scipy.integrate.ode``) keeps its state in Fortran common blocks
up to scipy 1.16: two LSODA integrations alive in one process fail (IntegratorConcurrencyError).
scipy 1.17 rewrote it in C, re-entrant (scipy PR #23914). ``default_method()`` picks the
simulation's integrator accordingly.
"""

from __future__ import annotations

import re

__all__ = ["LSODA_REENTRANT_SINCE", "MINIMUM", "check_versions", "default_method", "lsoda_is_reentrant",
           "version_tuple"]

MINIMUM = {"numpy": "1.21.5", "scipy": "1.8.0"}
LSODA_REENTRANT_SINCE = "1.17.0"


def version_tuple(text: str) -> tuple[int, ...]:
    """'1.8.0rc1' -> (1, 8, 0): the leading numeric release parts."""
    parts = []
    for piece in text.split(".")[:3]:
        match = re.match(r"\d+", piece)
        if not match:
            break
        parts.append(int(match.group()))
    return tuple(parts)


def check_versions(modules: dict | None = None) -> None:
    """Raise ImportError naming the package and version when numpy or scipy is older than MINIMUM."""
    if modules is None:
        import numpy
        import scipy

        modules = {"numpy": numpy.__version__, "scipy": scipy.__version__}
    for name, minimum in MINIMUM.items():
        found = modules.get(name)
        if found is not None and version_tuple(found) < version_tuple(minimum):
            raise ImportError(f"jam_model needs {name} >= {minimum} (Ubuntu 22.04 / ROS 2 Humble); found {found}")


def lsoda_is_reentrant(scipy_version: str | None = None) -> bool:
    if scipy_version is None:
        import scipy

        scipy_version = scipy.__version__
    return version_tuple(scipy_version) >= version_tuple(LSODA_REENTRANT_SINCE)


def default_method(scipy_version: str | None = None) -> str:
    """The simulation's integrator when none is named: scipy's LSODA where it is re-entrant, else
    this package's own implicit (Rosenbrock) integrator, which any number of boards can share."""
    return "LSODA" if lsoda_is_reentrant(scipy_version) else "implicit"
