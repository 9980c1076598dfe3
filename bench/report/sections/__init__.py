"""One module per report section, found by discovery: adding a section is adding one file.

A *section* module defines ``NUMBER``, ``NAME`` (the part name, also the plot name
``img/bench_<NAME>.png``), ``TITLE``, ``SCRIPT`` (the benchmark it runs, in bench/),
``HEADLINE_LABEL``, ``render(rep, data, ctx)`` and ``headline(data) -> str``; optionally
``plot(data, path)`` when its script has no ``--plot`` of its own.

A *subsection* module defines ``PARENT`` (a section's NAME), ``ORDER``, ``KEY``, ``SCRIPT``
and ``render(rep, data, ctx)``; optionally ``headline_clause(data) -> str``.  Its script runs
within the parent's part, its JSON lands in the parent's data under ``KEY``, its plot is
``img/bench_<PARENT>_<KEY>.png`` and it is rendered after the parent's own tables.
"""

from __future__ import annotations

import importlib
import pkgutil


def _modules():
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        yield importlib.import_module(f"{__name__}.{info.name}")


def discover():
    """(sections sorted by NUMBER, {parent name: subsections sorted by ORDER})."""
    mods = list(_modules())
    sections = sorted((m for m in mods if hasattr(m, "NUMBER")), key=lambda m: m.NUMBER)
    subs: dict = {}
    for m in sorted((m for m in mods if hasattr(m, "PARENT")), key=lambda m: m.ORDER):
        subs.setdefault(m.PARENT, []).append(m)
    return sections, subs
