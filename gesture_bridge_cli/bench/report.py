"""The benchmarks' tables: a row per metric with its latency summary and goal, and a
plain aligned grid, both through :func:`gesture_bridge_cli.present.table`."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from gesture_bridge.evaluation.stats import Summary
from gesture_bridge_cli import present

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
    body = []
    for r in rows:
        met = "-" if r.met is None else ("yes" if r.met else "no")
        if r.error:
            met += " (failed)"
        s = r.summary
        body.append((r.metric, s.n, fmt_ms(s.p50), fmt_ms(s.p99), fmt_ms(s.p999),
                     fmt_ms(s.max), r.goal, met))
    return "\n".join(present.table(
        ("metric", "samples", "p50 ms", "p99 ms", "p99.9 ms", "max ms", "goal", "met?"), body,
        right={1, 2, 3, 4, 5}))


def format_grid(head: Sequence[str], lines: Sequence[Sequence[str]],
                right: frozenset[int] = frozenset()) -> str:
    """Columns aligned (``right``: right-aligned column indices), a rule under the head."""
    return "\n".join(present.table(head, lines, right=right))
