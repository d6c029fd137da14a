"""The benchmarks' tables: a row per metric with its latency summary and goal, and a
plain aligned grid."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from gesture_bridge.evaluation.stats import Summary

__all__ = ["Row", "fmt_ms", "format_grid", "format_table"]


@dataclass(frozen=True)
class Row:
    """One line of the table: a metric, its summary, its goal and whether it is met."""

    metric: str
    summary: Summary
    goal: str = "-"
    met: bool | None = None
    """None: no goal for this row."""
    wanted: int = 0
    """Samples requested; fewer taken means the measurement failed."""
    error: str | None = None


def fmt_ms(v: float) -> str:
    return "-" if math.isnan(v) else f"{v:.3f}"


def format_table(rows: Sequence[Row]) -> str:
    """The table: metric, samples, p50, p99, p99.9, max (ms), goal, met?"""
    head = ("metric", "samples", "p50 ms", "p99 ms", "p99.9 ms", "max ms", "goal", "met?")
    lines = [head]
    for r in rows:
        met = "-" if r.met is None else ("yes" if r.met else "no")
        if r.error:
            met += " (failed)"
        s = r.summary
        lines.append((r.metric, str(s.n), fmt_ms(s.p50), fmt_ms(s.p99), fmt_ms(s.p999),
                      fmt_ms(s.max), r.goal, met))
    widths = [max(len(line[i]) for line in lines) for i in range(len(head))]
    right = {1, 2, 3, 4, 5}
    out = []
    for line in lines:
        cells = [c.rjust(w) if i in right else c.ljust(w)
                 for i, (c, w) in enumerate(zip(line, widths, strict=True))]
        out.append("  ".join(cells).rstrip())
    out.insert(1, "-" * len(out[0]))
    return "\n".join(out)


def format_grid(head: Sequence[str], lines: Sequence[Sequence[str]],
                right: frozenset[int] = frozenset()) -> str:
    """Columns aligned (``right``: right-aligned column indices), a rule under the head."""
    rows = [tuple(head), *(tuple(line) for line in lines)]
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    out = ["  ".join(c.rjust(w) if i in right else c.ljust(w)
                     for i, (c, w) in enumerate(zip(r, widths, strict=True))).rstrip()
           for r in rows]
    out.insert(1, "-" * len(out[0]))
    return "\n".join(out)
