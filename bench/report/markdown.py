"""Markdown pieces of the benchmark report: number formatting, tables whose measured cells
(:class:`M`) are registered and compared with the previous run, images, plot helpers."""

from __future__ import annotations

import math
from pathlib import Path


def isnum(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def fnum(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float) and math.isinf(v):
        return "∞" if v > 0 else "−∞"
    if not isinstance(v, (int, float)):
        return str(v)
    if v == 0:
        return "0"
    a = abs(v)
    if isinstance(v, int) and a < 1e10:
        return f"{v:,d}"
    if 1000 <= a < 1e10:
        return f"{v:,.0f}"
    return f"{v:.3g}"


def fx(r) -> str:
    """A ratio, as ×r."""
    return f"×{fnum(r)}" if isnum(r) else "–"


def esc(s) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


class M:
    """A measured figure in a table: registered in the run's metrics, compared with the previous run."""

    def __init__(self, key: str, value, unit: str = "", text: str | None = None):
        self.key, self.value, self.unit = key, value, unit
        self.text = text if text is not None else fnum(value)


class Report:
    def __init__(self, prev_metrics: dict | None):
        self.prev = prev_metrics
        self.metrics: dict = {}
        self.lines: list[str] = []

    def add(self, *lines: str) -> None:
        self.lines.extend(lines)

    def _prev_cell(self, m: M) -> str:
        old = (self.prev or {}).get(m.key, {})
        old = old.get("value") if isinstance(old, dict) else None
        if old is None:
            return "–"
        if isnum(old) and isnum(m.value) and old != 0:
            return f"{fnum(old)} (×{m.value / old:.3g})"
        return fnum(old)

    def figure(self, m: M) -> str:
        """A measured figure inside a sentence: registered like a table cell's, its text with the
        previous run's value beside it when there is one."""
        if m.value is not None and not (isinstance(m.value, float) and math.isnan(m.value)):
            self.metrics[m.key] = {"value": m.value, "unit": m.unit}
        prev = self._prev_cell(m) if self.prev is not None else "–"
        return f"{m.text}{m.unit}" + ("" if prev == "–" else f" (previous run: {prev})")

    def table(self, headers: list[str], rows: list[list]) -> None:
        metric_cols = {j for j in range(len(headers)) if any(j < len(r) and isinstance(r[j], M) for r in rows)}
        show_prev = self.prev is not None
        hdr = []
        for j, h in enumerate(headers):
            hdr.append(h)
            if show_prev and j in metric_cols:
                hdr.append(f"previous run: {h} (new/old)")
        self.add("| " + " | ".join(esc(h) for h in hdr) + " |", "|" + "---|" * len(hdr))
        for r in rows:
            cells = []
            for j in range(len(headers)):
                c = r[j] if j < len(r) else ""
                if isinstance(c, M):
                    if c.value is not None and not (isinstance(c.value, float) and math.isnan(c.value)):
                        self.metrics[c.key] = {"value": c.value, "unit": c.unit}
                    cells.append(esc(c.text))
                    if show_prev:
                        cells.append(esc(self._prev_cell(c)))
                else:
                    cells.append(esc(fnum(c) if isinstance(c, (int, float)) else c))
                    if show_prev and j in metric_cols:
                        cells.append("")
            self.add("| " + " | ".join(cells) + " |")
        self.add("")


def q(d, *path, default=None):
    """Nested get that never raises."""
    for k in path:
        if isinstance(d, dict) and k in d:
            d = d[k]
        elif isinstance(d, list) and isinstance(k, int) and -len(d) <= k < len(d):
            d = d[k]
        else:
            return default
    return d


def setting_text(s) -> str:
    return ", ".join(f"{k}={v}" for k, v in s.items()) if isinstance(s, dict) else str(s)


def image(rep: Report, rel: str | None, alt: str) -> None:
    if rel:
        rep.add(f"![{alt}]({rel})", "")


def log_barh(plt, path: Path, labels, values, color, row_height: float, pad: float, xlabel: str, title: str,
              vline: float | None = None) -> None:
    """A horizontal bar chart on a log x axis, one bar a row, saved to ``path``."""
    fig, ax = plt.subplots(figsize=(8, row_height * len(labels) + pad))
    ax.barh(labels, values, color=color)
    if vline is not None:
        ax.axvline(vline, color="k", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_title(title)
    ax.grid(True, axis="x", which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plt_agg():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
