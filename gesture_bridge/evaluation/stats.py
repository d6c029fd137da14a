"""Percentiles, latency summaries and period statistics of measured samples (pure).

Percentiles are ``numpy.percentile`` (linear interpolation) everywhere; ``max`` is
``max(x)``. Period jitter of tick k is ``j_k = (t_{k+1} - t_k) - T`` with ``t`` the tick
start times (or bus stamps) and ``T`` the configured period.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Summary", "jitter", "json_plain", "percentile", "percentiles_text",
           "period_stats", "wilson"]


def percentile(values: Sequence[float], q: float) -> float:
    """``numpy.percentile`` (linear interpolation); NaN for no values."""
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else math.nan


@dataclass(frozen=True)
class Summary:
    """Percentiles of a sample, milliseconds."""

    n: int
    p50: float
    p99: float
    p999: float
    max: float

    @classmethod
    def of(cls, values_ms: Sequence[float] | np.ndarray) -> Summary:
        """Summary of ``values_ms``; all NaN when empty."""
        x = np.asarray(values_ms, dtype=np.float64)
        if x.size == 0:
            nan = float("nan")
            return cls(0, nan, nan, nan, nan)
        p50, p99, p999 = np.percentile(x, [50.0, 99.0, 99.9])
        return cls(int(x.size), float(p50), float(p99), float(p999), float(x.max()))


def percentiles_text(values_ms: Sequence[float]) -> str:
    """``p50 … p99 … max … ms (n=N)`` of a latency sample in ms; ``n/a`` when empty."""
    if not len(values_ms):
        return "n/a"
    s = Summary.of(values_ms)
    return f"p50 {s.p50:.2f}  p99 {s.p99:.2f}  max {s.max:.2f} ms  (n={s.n})"


def jitter(tick_starts: np.ndarray, period: float) -> np.ndarray:
    """Period jitter ``(t[k+1] - t[k]) - period`` of consecutive tick starts, seconds."""
    return np.diff(np.asarray(tick_starts, dtype=np.float64)) - period


def period_stats(stamps: np.ndarray, period: float) -> tuple[float, Summary, int]:
    """(rate Hz, |jitter| summary ms, periods > 2T) of consecutive time stamps (s)."""
    if len(stamps) < 2:
        return float("nan"), Summary.of([]), 0
    j = jitter(stamps, period)
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    return float(rate), Summary.of(np.abs(j) * 1e3), int(np.count_nonzero(j > period))


def json_plain(obj: Any) -> Any:
    """``obj`` as strict JSON values: mappings with string keys, tuples as lists, numpy
    scalars as Python numbers, NaN and infinities as null."""
    if isinstance(obj, Mapping):
        return {str(k): json_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_plain(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k/n`` (95 % for z = 1.96); (nan, nan) for n = 0."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    d = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)
