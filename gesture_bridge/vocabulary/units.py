"""Units of vocabulary values: ``150mm``, ``1000mm/s``, ``30deg``, ``200ms``, ``0.15 torso``.

Bare numbers are SI (m, m/s, rad, s). Lengths in posture conditions may also be
body-relative: ``0.15 torso`` (neck to mid-hip) or ``0.5 shoulder`` (shoulder width).
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Iterable
from typing import Any

from gesture_bridge.errors import GestureBridgeError

__all__ = ["QuantityError", "did_you_mean", "fmt", "parse_quantity"]

_UNITS: dict[str, dict[str, float]] = {
    "length": {"m": 1.0, "mm": 1e-3, "cm": 1e-2},
    "body length": {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "torso": 1.0, "shoulder": 1.0},
    "speed": {"m/s": 1.0, "mm/s": 1e-3},
    "angle": {"deg": math.pi / 180.0, "rad": 1.0},
    "duration": {"s": 1.0, "ms": 1e-3},
}
_SI = {"length": "m", "body length": "m", "speed": "m/s", "angle": "rad", "duration": "s"}
_EXAMPLE = {"length": "150mm", "body length": "0.15 torso", "speed": "1000mm/s",
            "angle": "30deg", "duration": "200ms"}
_NUMBER_RE = re.compile(
    r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*([^\s\d.+-][^\s]*)?\s*$")


class QuantityError(GestureBridgeError, ValueError):
    """A value that is not a quantity of the asked kind; the message is the loader's."""


def parse_quantity(value: Any, quantity: str) -> tuple[float, str]:
    """``(SI value, unit)`` of a YAML value: a bare number (SI) or ``"<number><unit>"``.

    ``quantity`` is one of ``length``, ``body length`` (also ``torso``/``shoulder``
    units, value returned in those units), ``speed``, ``angle``, ``duration``.
    Raises ValueError with the message the loader reports.
    """
    units = _UNITS[quantity]
    name = "length" if quantity == "body length" else quantity
    if isinstance(value, bool) or value is None:
        raise QuantityError(f"bad value {value!r} for {name} (a number with a unit, "
                            f"e.g. {_EXAMPLE[quantity]})")
    if isinstance(value, (int, float)):
        try:
            v, unit = float(value), _SI[quantity]
        except OverflowError:
            raise QuantityError(f"bad value {value!r} for {name} (not finite)") from None
    else:
        m = _NUMBER_RE.match(str(value))
        if m is None:
            raise QuantityError(f"bad value {str(value)!r} for {name} (a number with a unit, "
                                f"e.g. {_EXAMPLE[quantity]})")
        v = float(m.group(1))
        unit = m.group(2) or _SI[quantity]
        if unit not in units:
            raise QuantityError(f"bad unit {unit!r} for {name} (use {', '.join(units)})")
    if not math.isfinite(v):
        raise QuantityError(f"bad value {value!r} for {name} (not finite)")
    return v * units[unit], unit


def fmt(v: float, quantity: str) -> str:
    """An SI value as a vocabulary author writes it (``30deg``, ``200ms``, ``150mm``)."""
    if quantity == "angle":
        return f"{math.degrees(v):g}deg"
    if quantity == "duration":
        return f"{v * 1000:g}ms"
    if quantity == "speed":
        return f"{v:g}m/s"
    return f"{v * 1000:g}mm"


def did_you_mean(word: str, options: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``options``, or an empty string."""
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""
